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
