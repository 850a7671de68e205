"""The flight envelope (issue 22; docs/control.md, "The flight envelope"): forward
set-points to 1.0 m/s on the gain schedule, the body angle falling with speed, lateral
and vertical set-points of ±0.3 m/s, and a steady coordinated turn.

Closed-loop figures differ across CPUs in the third digit: each is asserted at its
acceptance bound (10 % of the set-point, 2 mm), or at two significant digits."""

import math

import numpy as np
import pytest
from conftest import preset_run

from flycore.analysis import settled_mean, wingbeat_average

# The scheduled speeds above the fixed gains' range; 0.1-0.4 m/s are
# tests/test_documented_figures.py's. A small roll kick at 1 s (2e-10 N·m for 5 ms, a
# fiftieth of the reflex pulses) excites the lateral modes, which a symmetric run never
# would.
FORWARD = (0.6, 0.8, 1.0)
KICK = "perturbations=[{axis: roll, torque: 2.0e-10, start: 1.0, duration: 0.005}]"
LAST = 0.5  # s: "after settling", the last 0.5 s of the 2 s runs


def averaged(r, f, key, last=LAST):
    t = r["t"]
    return wingbeat_average(t, r[key], f)[t >= t[-1] - last]


def forward_run(v):
    return preset_run("forward_step", f"controller.forward_velocity.setpoint.after={v}", KICK)


@pytest.mark.parametrize("v", FORWARD)
def test_forward_set_point_is_held_within_10_percent(v):
    f, r = forward_run(v)
    vx, roll = averaged(r, f, "vx"), np.degrees(averaged(r, f, "roll"))
    print(f"{v} m/s: wingbeat-averaged {vx.min():.3f}-{vx.max():.3f} m/s over the last "
          f"{LAST} s, roll within ±{np.abs(roll).max():.2f}° after the kick")
    assert np.all(np.abs(vx - v) <= 0.1 * v)
    assert np.abs(averaged(r, f, "vy")).max() <= 0.1 * v  # no sideslip
    assert np.abs(roll).max() < 5.0  # the kick's roll died out: no tumble, no swing


def test_body_angle_falls_with_speed_and_matches_the_models_trim():
    """Flies fly faster with the body flatter: David (1978, Physiol. Entomol. 3:191) filmed
    free-flying Drosophila in a wind tunnel, the body angle falling as airspeed rose. The
    model's trim (the wingbeat-averaged forward force zero, flycore.analysis.linearize) is
    the independent reference for the settled angle."""
    from flycore.analysis import linearize
    from flycore.scenario import load

    angles = {}
    for v in FORWARD:
        f, r = forward_run(v)
        angles[v] = math.degrees(settled_mean(r["t"], r["pitch"], LAST))
    trims = {v: math.degrees(linearize(load("forward_step"), forward_speed=v).body_angle)
             for v in (0.6, 1.0)}
    print("settled body angle", {v: round(a, 1) for v, a in angles.items()}, "model trim",
          {v: round(a, 1) for v, a in trims.items()})
    # 37.55° at 0.4 m/s (docs/control.md) and falling on
    assert 37.55 > angles[0.6] > angles[0.8] > angles[1.0]
    for v, trim in trims.items():
        assert angles[v] == pytest.approx(trim, abs=1.0)


@pytest.mark.parametrize("v", (0.3, -0.3))
def test_lateral_set_point_is_held_within_10_percent(v):
    f, r = preset_run("lateral_step", f"controller.lateral_velocity.setpoint.after={v}")
    vy = averaged(r, f, "vy")
    print(f"{v} m/s sideways: {vy.min():.3f} to {vy.max():.3f} m/s over the last {LAST} s")
    assert np.all(np.abs(vy - v) <= 0.1 * abs(v))


@pytest.mark.parametrize("v", (0.3, -0.3))
def test_vertical_set_point_is_held_within_10_percent(v):
    f, r = preset_run("vertical_velocity_step",
                      f"controller.vertical_velocity.setpoint.after={v}")
    vz = averaged(r, f, "vz")
    print(f"{v} m/s climb: {vz.min():.3f} to {vz.max():.3f} m/s over the last {LAST} s")
    assert np.all(np.abs(vz - v) <= 0.1 * abs(v))


@pytest.mark.parametrize("rate", (1.0, 5.0))
def test_a_steady_coordinated_turn_holds_altitude_within_2_mm(rate):
    f, r = preset_run("coordinated_turn",
                      f"controller.angular_rate.setpoint_turn_rate.after={rate}")
    t = r["t"]
    steady = t >= 1.0  # the turn starts at 0.6 s
    z = wingbeat_average(t, r["z"], f)[steady]
    heading = wingbeat_average(t, np.unwrap(r["yaw"]), f)[steady]
    turn = np.polyfit(t[steady], heading, 1)[0]
    # sideslip: the velocity across the heading (the heading frame's lateral velocity)
    yaw = r["yaw"][steady]
    slip = wingbeat_average(t[steady], -np.sin(yaw) * r["vx"][steady]
                            + np.cos(yaw) * r["vy"][steady], f)
    print(f"{rate} rad/s: turning at {turn:.2f} rad/s, |z| ≤ {1e3 * np.abs(z).max():.2f} mm, "
          f"sideslip ≤ {np.abs(slip).max():.3f} m/s (mean {slip.mean():+.3f})")
    assert np.abs(z).max() <= 2e-3
    assert turn == pytest.approx(rate, rel=0.1)
    assert np.abs(slip).max() <= 0.3  # slower sideways than the 0.3 m/s forward: no spin-out


def test_analyse_reports_the_damping_target_at_each_scheduled_speed():
    from flycore.analysis import schedule_report
    from flycore.scenario import load

    text = schedule_report(load("forward_step"))
    print(text)
    rows = [line.split() for line in text.splitlines()[2:]]
    assert [float(row[0]) for row in rows] == [0.0, 0.3, 0.6, 0.8, 1.0]
    assert all(float(row[2]) >= 0.5 for row in rows)
    assert "below" not in text
