"""controller.sensing.rates: wingbeat — the body's net rotation over the last wingbeat as
its rate estimate (docs/control.md)."""

import math

import numpy as np
import pytest

from flycore.rotations import exp_so3, log_so3
from flycore.scenario import load
from flycore.simulation import Simulation


def test_wingbeat_rates_of_a_constant_body_rate_rotation_are_that_rate():
    """A body turning at constant body-frame rates (roll 1, pitch −2, yaw 3 rad/s,
    prescribed) rotates by exp(ω T) in each wingbeat, so the estimate is ω exactly once a
    wingbeat of attitudes is held (hand values)."""
    sc = load("hover", ["sensors.halteres=false", "controller.sensing.rates=wingbeat",
                        "body_motion.kind=prescribed", "body_motion.roll_rate=1.0",
                        "body_motion.pitch_rate=-2.0", "body_motion.yaw_rate=3.0",
                        "duration=0.02"])
    r = Simulation(sc).run().as_dict()
    late = r["t"] > 0.006
    for name, rate in (("roll", 1.0), ("pitch", -2.0), ("yaw", 3.0)):
        got = r[f"estimate_{name}_rate"][late]
        print(f"{name}: {got.min():.9f}..{got.max():.9f} rad/s (hand value {rate})")
        np.testing.assert_allclose(got, rate, atol=1e-6)


def test_coning_turns_the_body_with_no_mean_rate_and_the_net_rotation_sees_it():
    """Why the net rotation and not the mean rate: body rates a(cos Ωt, sin Ωt, 0) have a
    zero mean over a period, yet the body turns about z at a²/(2Ω) (the coning rate of
    strapdown navigation, ½∫α × ω dt to second order in a/Ω). The wingbeat's ripple
    cones like this in asymmetric (steering) strokes; a rate law on the mean rate cannot
    see the turn."""
    a, omega = 5.0, 2 * math.pi * 200.0
    period, n = 2 * math.pi / omega, 20000
    h = period / n
    r = np.eye(3)
    for k in range(n):
        t = (k + 0.5) * h
        r = r @ exp_so3(np.array([a * math.cos(omega * t), a * math.sin(omega * t), 0.0]) * h)
    net = log_so3(r) / period
    print(f"net rotation rate {net} rad/s; closed form z: {a * a / (2 * omega):.6f}")
    assert net[2] == pytest.approx(a * a / (2 * omega), rel=1e-3)
    # The mean-rate axes keep only the third-order remainder, a³/Ω² ≈ 8e-5 rad/s.
    assert abs(net[0]) < 0.01 * net[2] and abs(net[1]) < 0.01 * net[2]
