"""Figures of docs/plant.md asserted at the precision written there: the morphology
table, the hinge's pitch trim and the lift at flybody's wingbeat frequency. (The weight
support table is asserted, term by term, by tests/test_lift_terms.py.)"""

import numpy as np
import pytest
from test_plant import cycle_mean

from flycore import morphology as morph
from flycore.plant import FlyModel, Plant
from flycore.scenario import Scenario


def test_morphology_table():
    model = FlyModel.build(Scenario())
    pf = morph.Planform()
    r = np.linspace(0.0, pf.length, 20001)
    area = np.trapezoid(pf.chord(r), r)
    print(f"body {model.body.mass * 1e6:.4f} mg, wing {model.wings[0].mass.mass * 1e9:.3f} µg, "
          f"wing area {area * 1e6:.4f} mm²")
    assert model.body.mass * 1e6 == pytest.approx(0.951, abs=0.0005)
    assert model.wings[0].mass.mass * 1e9 == pytest.approx(6.11, abs=0.005)
    assert area * 1e6 == pytest.approx(1.75, abs=0.005)


def test_baseline_wingbeat_is_in_pitch_trim_and_lift_grows_with_frequency():
    """0.03 nN·m cycle-mean pitch torque at the default hinge; 1.17 × weight at 218 Hz."""
    base = cycle_mean(Plant(Scenario(tethered=True)))
    fast = Plant(Scenario(tethered=True, kinematics={"frequency": 218.0}))
    lift_218 = cycle_mean(fast)["force_z"] / (fast.skel.getMass() * 9.81)
    print(f"pitch torque {base['pitch_torque'] * 1e9:.4f} nN·m; lift at 218 Hz "
          f"{lift_218:.4f} × weight")
    assert base["pitch_torque"] * 1e9 == pytest.approx(0.03, abs=0.005)
    assert lift_218 == pytest.approx(1.17, abs=0.005)
