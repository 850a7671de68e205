"""Steady wind and the temporal and spatial gusts of paper §II.D.2."""

import math

import numpy as np
import pytest

from flycore.plant import Plant
from flycore.scenario import Scenario, ScenarioError, validate
from flycore.wind import Wind


def test_step_gust_switches_on_at_its_onset():  # paper Eq. 28
    w = Wind(gusts=[{"kind": "step", "start": 0.1, "velocity": (0.3, 0, 0)}])
    np.testing.assert_array_equal(w.velocity(0.0999), [0, 0, 0])
    np.testing.assert_array_equal(w.velocity(0.1), [0.3, 0, 0])


def test_one_minus_cosine_ramp_and_bump():
    ramp = Wind(gusts=[{"kind": "one_minus_cosine", "start": 0.1, "duration": 0.02,
                        "velocity": (0, 0.4, 0)}])
    assert ramp.velocity(0.11)[1] == pytest.approx(0.2)  # half-way: ½ V_g
    assert ramp.velocity(0.5)[1] == pytest.approx(0.4)
    bump = Wind(gusts=[{"kind": "one_minus_cosine", "shape": "bump", "start": 0.0,
                        "duration": 0.02, "velocity": (0, 0, 1.0)}])
    assert bump.velocity(0.01)[2] == pytest.approx(1.0)
    assert bump.velocity(0.03)[2] == 0.0


def test_sine_gust_along_its_direction():
    w = Wind(gusts=[{"kind": "sine", "direction": (0, 3, 4), "amplitude": 0.5,
                     "frequency": 5.0}])
    np.testing.assert_allclose(w.velocity(0.05), [0, 0.3, 0.4], atol=1e-12)  # sin(π/2)


def test_spatial_gust_abrupt_and_gradual():
    abrupt = Wind(gusts=[{"kind": "spatial", "point": (0.1, 0, 0), "velocity": (0, 0.5, 0)}])
    assert abrupt.velocity(0, (0.0999, 0, 0))[1] == 0.0
    assert abrupt.velocity(0, (0.1, 0, 0))[1] == 0.5
    gradual = Wind(gusts=[{"kind": "spatial", "point": (0.1, 0, 0), "width": 0.02,
                           "velocity": (0, 0.5, 0)}])
    assert gradual.velocity(0, (0.1, 0, 0))[1] == pytest.approx(0.25)
    assert gradual.velocity(0, (0.09, 0, 0))[1] == pytest.approx(0.0)
    assert gradual.velocity(0, (0.111, 0, 0))[1] == pytest.approx(0.5)


def test_gusts_add_to_the_steady_wind():
    w = Wind(steady=(0.1, 0, 0), gusts=[{"kind": "step", "velocity": (0, 0, -0.2)},
                                        {"kind": "step", "start": 1.0, "velocity": (1, 1, 1)}])
    np.testing.assert_allclose(w.velocity(0.5), [0.1, 0, -0.2])


def test_a_side_wind_pushes_the_tethered_fly_downwind():
    def mean_side_force(wind):
        plant = Plant(Scenario(tethered=True, wind={"steady": wind}))
        period = 1 / plant.frequency
        plant.step(round(period / plant.dt))
        n = round(2 * period / plant.dt)
        total = 0.0
        for _ in range(n):
            plant.step(1)
            total += plant.state()["force_y"]
        return total / n

    f = mean_side_force((0.0, 0.5, 0.0))
    print(f"mean side force in a 0.5 m/s wind from the right: {f:.3e} N")
    assert f > 1e-7 and mean_side_force((0.0, -0.5, 0.0)) == pytest.approx(-f, rel=1e-6)


def test_bad_gust_names_the_field():
    with pytest.raises(ScenarioError, match=r"wind\.gusts\.0\.duration: must be > 0"):
        validate({"wind": {"gusts": [{"kind": "one_minus_cosine", "velocity": (1, 0, 0),
                                      "duration": -1}]}})
    with pytest.raises(ScenarioError, match=r"wind\.steady"):
        validate({"wind": {"steady": (math.nan, 0, 0)}})


# --- each gust kind's geometry in all three axes, each temporal shape's phase and sign -------

AXES = [(1, 0, 0), (0, 1, 0), (0, 0, 1), (-1, 0, 0), (0, -1, 0), (0, 0, -1)]


@pytest.mark.parametrize("normal", AXES)
def test_a_spatial_front_sits_at_its_point_along_its_normal(normal):
    """Still air on the side the normal points away from, the stream beyond, the front
    through `point`: a front with normal +z at height 30 mm leaves the air below 30 mm
    still; directions across the normal do not matter."""
    n = np.array(normal, float)
    point = np.array([0.01, -0.02, 0.03])
    stream = (0.2, -0.3, 0.4)
    w = Wind(gusts=[{"kind": "spatial", "point": tuple(point), "normal": normal,
                     "velocity": stream}])
    across = np.cross(n, [1.0, 1.0, 1.0])  # any offset in the front's plane
    for d, want in ((-1e-4, (0, 0, 0)), (1e-4, stream), (0.5, stream), (-0.5, (0, 0, 0))):
        p = point + d * n + 0.7 * across
        np.testing.assert_array_equal(w.velocity(3.0, p), want, err_msg=f"{normal} {d}")


@pytest.mark.parametrize("normal", AXES)
def test_a_gradual_front_rises_as_one_minus_cosine_across_its_width(normal):
    n = np.array(normal, float)
    point, width = np.array([0.0, 0.0, 0.05]), 0.02
    w = Wind(gusts=[{"kind": "spatial", "point": tuple(point), "normal": normal,
                     "width": width, "velocity": (0, 0, -1.0)}])
    for d in (-0.011, -0.01, -0.005, 0.0, 0.005, 0.01, 0.02):
        x = min(1.0, max(0.0, d / width + 0.5))  # by hand: centred on the point
        want = -0.5 * (1 - math.cos(math.pi * x))
        assert w.velocity(0.0, point + d * n)[2] == pytest.approx(want, abs=1e-12), d


AWAY = (0.01, -0.02, 0.05)  # m: a body position off the world origin


def _mean_side_force(wind: dict) -> float:
    """Mean force_y (N) on the fly, tethered at AWAY, over its second and third
    wingbeats."""
    plant = Plant(Scenario(tethered=True, wind=wind, initial={"position": AWAY}))
    period = 1 / plant.frequency
    plant.step(round(period / plant.dt))
    n = round(2 * period / plant.dt)
    total = 0.0
    for _ in range(n):
        plant.step(1)
        total += plant.state()["force_y"]
    return total / n


def test_the_plant_feels_a_spatial_front_where_its_body_is():
    """The loop evaluates the field at the body's centre of mass: with a horizontal front
    (normal +z) 1 mm above the fly it flies in still air; 1 mm below, in the stream — the
    same side force as a steady wind of the stream's velocity."""
    z = AWAY[2]
    still, steady = _mean_side_force({}), _mean_side_force({"steady": (0, 0.5, 0)})
    assert abs(steady - still) > 1e-7  # a 0.5 m/s side wind is felt

    def front(offset):
        return _mean_side_force({"gusts": [{"kind": "spatial", "point": (0, 0, z + offset),
                                            "normal": (0, 0, 1), "velocity": (0, 0.5, 0)}]})

    assert front(1e-3) == pytest.approx(still, rel=1e-9, abs=1e-15)
    assert front(-1e-3) == pytest.approx(steady, rel=1e-9)


@pytest.mark.parametrize("velocity", [(0.3, 0, 0), (0, -0.4, 0), (0, 0, 0.5), (-0.1, 0.2, -0.3)])
def test_temporal_gusts_keep_each_components_sign(velocity):
    v = np.array(velocity)
    step = Wind(gusts=[{"kind": "step", "start": 0.2, "velocity": velocity}])
    np.testing.assert_array_equal(step.velocity(0.19), 0 * v)
    np.testing.assert_array_equal(step.velocity(0.21), v)
    ramp = Wind(gusts=[{"kind": "one_minus_cosine", "start": 0.2, "duration": 0.04,
                        "velocity": velocity}])
    bump = Wind(gusts=[{"kind": "one_minus_cosine", "shape": "bump", "start": 0.2,
                        "duration": 0.04, "velocity": velocity}])
    for tau in (-0.01, 0.0, 0.01, 0.02, 0.03, 0.04, 0.06):
        t = 0.2 + tau
        x = min(max(tau, 0) / 0.04, 1.0)
        on = tau >= 0
        np.testing.assert_allclose(ramp.velocity(t), on * 0.5 * (1 - math.cos(math.pi * x)) * v,
                                   atol=1e-12, err_msg=f"ramp τ={tau}")
        np.testing.assert_allclose(bump.velocity(t),
                                   on * 0.5 * (1 - math.cos(2 * math.pi * x)) * v,
                                   atol=1e-12, err_msg=f"bump τ={tau}")


@pytest.mark.parametrize("phase", [0.0, math.pi / 2, -math.pi / 3, math.pi])
def test_a_sine_gust_starts_at_its_onset_with_its_phase(phase):
    w = Wind(gusts=[{"kind": "sine", "start": 0.1, "direction": (0, 0, -2), "amplitude": 0.4,
                     "frequency": 10.0, "phase": phase}])
    np.testing.assert_array_equal(w.velocity(0.0999), [0, 0, 0])  # nothing before t_g
    for tau in (0.0, 0.0125, 0.025, 0.05, 0.075):
        want = 0.4 * math.sin(2 * math.pi * 10.0 * tau + phase)  # along −z: sign flipped
        np.testing.assert_allclose(w.velocity(0.1 + tau), [0, 0, -want], atol=1e-12)
