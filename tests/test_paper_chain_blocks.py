"""Blocks added for the paper's sensor chain: the wingbeat windows on the translational
and rate estimates (controller.sensing.translation_window, rate_window) and the set-point
filter (controller.angular_rate.command_filter)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flycore.control import ControllerConfig, FlightController
from flycore.kinematics import ModeCommands
from flycore.signals import evaluate

LIMITS = {"frequency_change": (-50.0, 50.0), "amplitude_change": (-1.0, 1.0)}


def _estimates(v: float) -> dict:
    return {"roll_rate": 0.0, "pitch_rate": 0.0, "yaw_rate": 0.0, "forward_velocity": v,
            "lateral_velocity": 0.0, "vertical_velocity": 0.0, "altitude": 0.0,
            "wfi": math.nan, "stripe_angle": math.nan, "forward_flow": math.nan}


def _pitch_commands(window: float, velocity) -> np.ndarray:
    cfg = ControllerConfig.model_validate({
        "sensing": {"rates": "ideal", "translation_window": window},
        "angular_rate": {"gain_pitch": 1.0},
        "forward_velocity": {"enabled": True, "gain_p": 0.0, "gain_d": -1.0}})
    ctl = FlightController(cfg, LIMITS)
    dt = 1e-3
    out = []
    for k in range(200):
        modes: ModeCommands = ctl.step(k * dt, _estimates(velocity(k * dt)), dt)
        out.append(modes.stroke_mean)
    return np.array(out)


def test_one_wingbeat_window_removes_the_wingbeat_ripple_from_the_derivative_term():
    """A forward velocity 0.1 t + 0.01 sin(2π·200 t) + 0.005 sin(2π·400 t) sampled at
    1 kHz: the one-wingbeat (5 ms) boxcar passes the ramp and nulls both harmonics, so
    Eq. 32's derivative term sees exactly the ramp's slope (hand value −G₁·0.1 = 0.1
    rad/s, ⟨φ⟩ = G_p·(0.1)); without the window the ripple's derivative (±2π·200·0.01
    = ±12.6 m/s²) dominates."""
    def v(t):
        return 0.1 * t + 0.01 * math.sin(2 * math.pi * 200 * t) + 0.005 * math.sin(
            2 * math.pi * 400 * t)

    windowed = _pitch_commands(0.005, v)[10:]
    raw = _pitch_commands(0.0, v)[10:]
    print(f"stroke mean: windowed {windowed.min():.5f}..{windowed.max():.5f}, "
          f"raw {raw.min():.3f}..{raw.max():.3f} (hand value 0.1)")
    np.testing.assert_allclose(windowed, 0.1, atol=1e-9)
    assert np.ptp(raw) > 5.0


def test_one_wingbeat_rate_window_passes_the_wingbeat_mean_of_the_pitch_rate():
    """sensing.rate_window: a pitch rate 2 + 16 sin(2π·200 t) + 4 cos(2π·400 t) rad/s
    (the hovering ripple is ≈ 16 rad/s rms, docs/control.md) sampled at 1 kHz; a unit P
    law with no set-point commands ⟨φ⟩ = −(the estimate). The 5 ms boxcar leaves the
    mean, −2 exactly; without it ⟨φ⟩ swings with the ripple."""
    def run(window: float) -> np.ndarray:
        cfg = ControllerConfig.model_validate({
            "sensing": {"rates": "ideal", "rate_window": window},
            "angular_rate": {"gain_pitch": 1.0}})
        ctl = FlightController(cfg, LIMITS)
        dt, out = 1e-3, []
        for k in range(100):
            t = k * dt
            est = {**_estimates(0.0), "pitch_rate": 2.0 + 16.0 * math.sin(
                2 * math.pi * 200 * t) + 4.0 * math.cos(2 * math.pi * 400 * t)}
            out.append(ctl.step(t, est, dt).stroke_mean)
        return np.array(out[5:])

    windowed, raw = run(0.005), run(0.0)
    print(f"stroke mean: windowed {windowed.min():.6f}..{windowed.max():.6f}, raw "
          f"{raw.min():.2f}..{raw.max():.2f} (hand value -2)")
    np.testing.assert_allclose(windowed, -2.0, atol=1e-9)
    assert np.ptp(raw) > 20.0


def _filtered_pitch_setpoint(setpoint: dict, n: int, dt: float = 1e-3) -> np.ndarray:
    """⟨φ⟩ of a unit-gain P pitch law with a zero estimate: the filtered set-point."""
    cfg = ControllerConfig.model_validate({
        "sensing": {"rates": "ideal"},
        "angular_rate": {"gain_pitch": 1.0, "setpoint_pitch_rate": setpoint,
                         "command_filter": "paper"}})
    ctl = FlightController(cfg, LIMITS)
    out = np.empty(n)
    for k in range(n):
        out[k] = ctl.step(k * dt, _estimates(0.0), dt).stroke_mean
        assert ctl.signals["setpoint_pitch_rate"] == pytest.approx(
            evaluate(cfg.angular_rate.setpoint_pitch_rate, k * dt))  # recorded unfiltered
    return out


def test_command_filter_is_the_papers_g_normalised_to_unit_dc_gain():
    """angular_rate.command_filter: paper. Hand values from Eq. 27's coefficients as
    printed, G(s) = (1.873 s + 10.08)/(s² + 20.5 s + 134.3): a step settles at 1
    (G/G(0)), and a 3 Hz sine comes out with |G(j6π)/G(0)| and its phase."""
    step = _filtered_pitch_setpoint({"kind": "step", "before": 0.0, "after": 1.0,
                                     "time": 0.0}, 2000)
    s = 2j * math.pi * 3.0
    g = (1.873 * s + 10.08) / (s * s + 20.5 * s + 134.3) / (10.08 / 134.3)
    t = np.arange(3000) * 1e-3
    sine = _filtered_pitch_setpoint({"kind": "sine", "amplitude": 1.0, "frequency": 3.0},
                                    3000)
    late = t >= 2.0  # the poles decay as e^{−10.26 t}: gone after 2 s
    fit = np.linalg.lstsq(np.column_stack([np.sin(2 * math.pi * 3 * t[late]),
                                           np.cos(2 * math.pi * 3 * t[late])]),
                          sine[late], rcond=None)[0]
    gain, phase = math.hypot(*fit), math.degrees(math.atan2(fit[1], fit[0]))
    print(f"step → {step[-1]:.6f}; 3 Hz: gain {gain:.4f} (hand {abs(g):.4f}), phase "
          f"{phase:+.2f}° (hand {math.degrees(np.angle(g)):+.2f}°)")
    assert step[-1] == pytest.approx(1.0, abs=1e-6)
    # Zero-order hold at 1 kHz: a half-sample delay, 0.54° at 3 Hz, and ~1e-4 in gain.
    assert gain == pytest.approx(abs(g), rel=1e-3)
    assert phase == pytest.approx(math.degrees(np.angle(g)) - 0.54, abs=0.1)
