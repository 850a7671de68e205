"""Gains scheduled by forward airspeed (controller.schedule, docs/control.md "The flight
envelope"): interpolation, validation, and that the controller and the linear analysis
fly the gains the schedule gives at the speed."""

import pytest
from controller_inputs import LIMITS, ZERO

from flycore.control import ControllerConfig, FlightController
from flycore.scenario import ScenarioError, load

SCHEDULE = {"speeds": [0.0, 0.4, 0.8],
            "gains": {"forward_velocity.gain_p": [-10.0, -10.0, -20.0],
                      "angular_rate.gain_pitch": [0.004, 0.006, 0.010]}}


def test_schedule_interpolates_linearly_and_holds_its_end_values():
    cfg = ControllerConfig(schedule=SCHEDULE)
    at = cfg.schedule.at
    # hand values: halfway from 0.4 to 0.8 m/s, and a quarter of the way from 0 to 0.4
    assert at(0.6)["forward_velocity.gain_p"] == pytest.approx(-15.0)
    assert at(0.1)["angular_rate.gain_pitch"] == pytest.approx(0.0045)
    assert at(-0.3)["angular_rate.gain_pitch"] == pytest.approx(0.004)
    assert at(1.5)["forward_velocity.gain_p"] == pytest.approx(-20.0)
    fixed = cfg.at_speed(0.6)
    assert fixed.schedule is None and fixed.forward_velocity.gain_p == pytest.approx(-15.0)
    assert cfg.forward_velocity.gain_p == 0.0  # the config itself is left alone


@pytest.mark.parametrize(("schedule", "message"), [
    ({"speeds": [0.0, 0.5], "gains": {"forward_velocity.setpoint": [0.0, 0.1]}},
     "not a schedulable field"),
    ({"speeds": [0.0, 0.5], "gains": {"forward_velocity.gain_p": [-1.0]}}, "1 values for 2"),
    ({"speeds": [0.5, 0.5], "gains": {"forward_velocity.gain_p": [-1.0, -2.0]}}, "increase"),
    ({"speeds": [0.0, 0.5], "gains": {"angular_rate.gain_pitch": [0.004, 5.0]}},
     "gains.angular_rate.gain_pitch at 0.5 m/s: Input should be less than or equal to 1"),
])
def test_a_bad_schedule_is_refused_with_the_field_named(schedule, message):
    with pytest.raises(ScenarioError, match="controller.schedule") as err:
        load("hover", **{"controller": load("hover").controller.model_dump()
                         | {"schedule": schedule}})
    assert message in str(err.value)


def test_the_controller_flies_the_gains_at_the_low_passed_forward_velocity():
    cfg = ControllerConfig(forward_velocity={"enabled": True, "setpoint": 1.0},
                           schedule=SCHEDULE | {"time_constant": 1e-9})
    scheduled = FlightController(cfg, LIMITS)
    fixed = FlightController(ControllerConfig(
        forward_velocity={"enabled": True, "setpoint": 1.0, "gain_p": -15.0},
        angular_rate={"gain_pitch": 0.008}), LIMITS)
    est = ZERO | {"forward_velocity": 0.6}
    a, b = scheduled.step(0.0, est, 1e-3), fixed.step(0.0, est, 1e-3)
    # ω*_pitch = −15 · 0.4 = −6 rad/s, ⟨φ⟩ = 0.008 · (−6) (the estimate's rate is 0)
    assert scheduled.signals["setpoint_pitch_rate"] == pytest.approx(-6.0)
    assert a.stroke_mean == pytest.approx(b.stroke_mean) == pytest.approx(-0.048)
    assert cfg.forward_velocity.gain_p == 0.0


def test_the_scheduling_speed_is_low_passed():
    cfg = ControllerConfig(forward_velocity={"enabled": True}, schedule=SCHEDULE)
    c = FlightController(cfg, LIMITS)
    c.step(0.0, ZERO, 1e-3)
    for k in range(20):  # 20 ms at 0.8 m/s through a 20 ms low-pass: 1 − e⁻¹ of the way
        c.step(1e-3 * (k + 1), ZERO | {"forward_velocity": 0.8}, 1e-3)
    assert c.schedule_speed == pytest.approx(0.8 * (1 - 2.718281828 ** -1), rel=1e-3)


def test_choose_gains_refuses_to_tune_a_scheduled_gain():
    from flycore.analysis import choose_gains

    scenario = load("hover")
    scenario.controller.schedule = SCHEDULE
    with pytest.raises(ValueError, match="forward_velocity.gain_p"):
        choose_gains([], scenario, ["forward_velocity.gain_p"])


def test_a_turn_rate_is_resolved_about_the_vertical_at_the_sensed_body_pitch():
    import math

    c = FlightController(ControllerConfig(angular_rate={"setpoint_turn_rate": 2.0}), LIMITS)
    c.step(0.0, ZERO | {"pitch_attitude": math.radians(30.0)}, 1e-3)
    # the vertical in the body frame at 30° nose-up: (sin 30°, 0, cos 30°) = roll, yaw
    assert c.signals["setpoint_roll_rate"] == pytest.approx(1.0)
    assert c.signals["setpoint_yaw_rate"] == pytest.approx(math.sqrt(3.0))


def test_a_scheduled_bank_angle_turns_the_banking_axis():
    import math

    schedule = {"speeds": [0.0, 1.0], "gains": {"lateral_velocity.body_angle_deg": [60.0, 0.0]}}
    cfg = ControllerConfig(lateral_velocity={"enabled": True, "axis": "bank", "gain_p": -1.0,
                                             "setpoint": 1.0},
                           schedule=schedule | {"time_constant": 1e-9})
    c = FlightController(cfg, LIMITS)
    c.step(0.0, ZERO | {"forward_velocity": 0.5}, 1e-3)
    # β = 30° at 0.5 m/s: roll cos 30°, yaw −sin 30° of the loop's −1 rad/s
    assert c.signals["setpoint_roll_rate"] == pytest.approx(-math.cos(math.radians(30.0)))
    assert c.signals["setpoint_yaw_rate"] == pytest.approx(math.sin(math.radians(30.0)))
