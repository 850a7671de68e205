"""Each deformation mode moves the cycle-averaged wrench of the tethered fly in the
direction documented in docs/conventions.md."""

import math

import pytest
from test_plant import cycle_mean

from flycore.kinematics import ModeCommands
from flycore.plant import Plant
from flycore.scenario import Scenario


@pytest.fixture(scope="module")
def baseline():
    return cycle_mean(Plant(Scenario(tethered=True)))


def change(baseline, **modes):
    plant = Plant(Scenario(tethered=True))
    plant.set_modes(ModeCommands(**modes))
    mean = cycle_mean(plant)
    return {k: mean[k] - baseline[k] for k in mean}


def test_pitch_mode_forward_stroke_pitches_the_nose_up(baseline):
    d = change(baseline, stroke_mean=math.radians(10))
    print(f"Δ pitch torque {d['pitch_torque']:.3e} N·m")
    assert d["pitch_torque"] > 1e-9
    assert change(baseline, stroke_mean=-math.radians(10))["pitch_torque"] < -1e-9


def test_yaw_mode_wider_left_stroke_turns_the_nose_right(baseline):
    d = change(baseline, stroke_amplitude_difference=math.radians(10))
    print(f"Δ yaw torque {d['yaw_torque']:.3e}, Δ roll torque {d['roll_torque']:.3e} N·m")
    assert d["yaw_torque"] < -5e-10
    assert d["roll_torque"] > 5e-10  # more lift on the left: right wing down


def test_roll_mode_forward_left_stroke_plane_lowers_the_left_wing(baseline):
    d = change(baseline, stroke_plane_difference=math.radians(10))
    print(f"Δ roll torque {d['roll_torque']:.3e}, Δ yaw torque {d['yaw_torque']:.3e} N·m")
    assert d["roll_torque"] < -5e-10
    # Orthogonal to the yaw mode's torque (see docs/conventions.md).
    y = change(baseline, stroke_amplitude_difference=math.radians(10))
    dot = d["roll_torque"] * y["roll_torque"] + d["yaw_torque"] * y["yaw_torque"]
    norm = math.hypot(d["roll_torque"], d["yaw_torque"]) * math.hypot(
        y["roll_torque"], y["yaw_torque"])
    print(f"cosine between the roll and yaw modes' torques {dot / norm:.3f}")
    assert abs(dot / norm) < 0.2


@pytest.mark.parametrize("modes", [{"frequency_change": 10.0},
                                   {"amplitude_change": math.radians(10)}])
def test_throttle_mode_raises_the_vertical_force(baseline, modes):
    d = change(baseline, **modes)
    weight = Plant(Scenario()).model.total_mass * 9.81
    print(f"{modes}: Δ vertical force {d['force_z'] / weight:.3f} × weight")
    assert d["force_z"] > 0.05 * weight


def test_frequency_change_keeps_the_wingbeat_phase_continuous():
    plant = Plant(Scenario(tethered=True))
    plant.step(100)
    before = plant.phase
    plant.set_modes(ModeCommands(frequency_change=30.0))
    plant.step(1)
    assert plant.phase - before == pytest.approx((200.0 + 30.0) * plant.dt, rel=1e-12)


# docs/conventions.md, "Measured effect on the cycle-averaged wrench": per +10° (+10 Hz),
# torques in nN·m to one decimal ("0" and "≈ 0" both read as 0.0 at that precision) and
# the vertical force in % of the weight to whole per cent.
MODE_TABLE = {
    "stroke_mean": (0.0, 2.2, 0.0, 0),
    "stroke_amplitude_difference": (1.2, 0.0, -1.3, 0),
    "stroke_plane_difference": (-1.0, 0.0, -1.0, 0),
    "frequency_change": (0.0, 0.0, 0.0, 10),
    "amplitude_change": (0.0, -0.1, 0.0, 26),
}


@pytest.mark.parametrize("mode", list(MODE_TABLE))
def test_mode_wrench_table_of_docs_conventions_md(baseline, mode):
    value = 10.0 if mode == "frequency_change" else math.radians(10)
    d = change(baseline, **{mode: value})
    weight = Plant(Scenario()).skel.getMass() * 9.81
    got = (d["roll_torque"] * 1e9, d["pitch_torque"] * 1e9, d["yaw_torque"] * 1e9,
           d["force_z"] / weight * 100)
    print(f"{mode}: roll {got[0]:+.3f}, pitch {got[1]:+.3f}, yaw {got[2]:+.3f} nN·m, "
          f"vertical {got[3]:+.2f} % of weight")
    roll, pitch, yaw, lift = MODE_TABLE[mode]
    assert got[:3] == pytest.approx((roll, pitch, yaw), abs=0.05)
    assert got[3] == pytest.approx(lift, abs=0.5)
