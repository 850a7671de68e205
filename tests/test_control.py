"""The controller blocks alone, fed made-up estimates (paper Eqs. 29–38)."""

import math

import numpy as np
import pytest
from controller_inputs import LIMITS, ZERO

from flycore.control import ControllerConfig, FlightController
from flycore.scenario import ScenarioError, load
from flycore.signals import Sine, Step, Table, evaluate
from flycore.simulation import Simulation


def controller(**sections) -> FlightController:
    return FlightController(ControllerConfig(**sections), LIMITS)


def test_angular_rate_law_is_proportional_to_the_rate_errors():  # Eqs. 30–31
    c = controller(angular_rate={"gain_pitch": 0.01, "gain_yaw": -0.02, "gain_roll": -0.03,
                                 "setpoint_pitch_rate": 2.0})
    m = c.step(0.0, ZERO | {"pitch_rate": 0.5, "yaw_rate": 1.0, "roll_rate": -2.0}, 1e-3)
    assert m.stroke_mean == pytest.approx(0.01 * 1.5)
    assert m.stroke_amplitude_difference == pytest.approx(-0.02 * -1.0)
    assert m.stroke_plane_difference == pytest.approx(-0.03 * 2.0)


def test_forward_velocity_sets_the_pitch_rate_setpoint():  # Eq. 32
    c = controller(forward_velocity={"enabled": True, "gain_p": -2.0, "gain_d": -0.5,
                                     "setpoint": 0.3},
                   angular_rate={"gain_pitch": 1.0})
    c.step(0.0, ZERO | {"forward_velocity": 0.1}, 0.01)
    c.step(0.01, ZERO | {"forward_velocity": 0.12}, 0.01)
    # e = 0.18, ė = (0.18 − 0.2)/0.01 = −2: ω* = −2·0.18 − 0.5·(−2) = 0.64
    assert c.signals["setpoint_pitch_rate"] == pytest.approx(0.64)


def climb(gain_i: float) -> float:
    """Vertical speed after 2 s of a first-order climb under the PI law:
    dv/dt = 0.1 m/s² per Hz of Δf − v/0.05 s − 2 m/s² (a constant load)."""
    c = controller(vertical_velocity={"enabled": True, "gain_frequency_p": 50.0,
                                      "gain_frequency_i": gain_i, "setpoint": 0.1})
    v, dt = 0.0, 1e-3
    for i in range(2000):
        m = c.step(i * dt, ZERO | {"vertical_velocity": v}, dt)
        v += dt * (0.1 * m.frequency_change - v / 0.05 - 2.0)
    return v


def test_vertical_velocity_integral_removes_the_steady_error():  # Eqs. 33–34
    with_i, p_only = climb(2000.0), climb(0.0)
    print(f"v after 2 s: PI {with_i:.5f}, P only {p_only:.5f} m/s (set-point 0.1)")
    assert with_i == pytest.approx(0.1, abs=1e-4)
    assert abs(p_only - 0.1) > 0.05


def test_throttle_is_clamped_and_the_integral_does_not_wind_up():
    c = controller(vertical_velocity={"enabled": True, "gain_frequency_p": 100.0,
                                      "gain_frequency_i": 1000.0, "setpoint": 1.0})
    for i in range(1000):
        m = c.step(i * 1e-3, ZERO, 1e-3)
        assert m.frequency_change <= 40.0
    assert m.frequency_change == 40.0
    # Saturated from the start: the integral stayed where the output first hit the clamp.
    assert c.vertical.integral * 1000.0 + 100.0 <= 40.0 + 1e-9 + 100.0


def test_altitude_law_is_proportional_derivative():  # Eqs. 35–36
    c = controller(altitude={"enabled": True, "gain_amplitude_p": 2.0,
                             "gain_amplitude_d": 0.1, "setpoint": 0.01})
    c.step(0.0, ZERO, 1e-3)
    m = c.step(1e-3, ZERO | {"altitude": 0.001}, 1e-3)
    # e = 0.009, ė = −1 m/s: Δφ = 2·0.009 + 0.1·(−1) = −0.082
    assert m.amplitude_change == pytest.approx(-0.082)


def test_tunnel_law_follows_the_wide_field_output_and_switches_past_the_threshold():
    c = controller(tunnel={"enabled": True, "gain": -2.0, "angle_threshold": 0.3,
                           "rotation_gain": 0.0},
                   angular_rate={"gain_yaw": 1.0})
    c.step(0.0, ZERO | {"wfi": 0.5, "stripe_angle": 0.1}, 1e-3)  # Eq. 38
    assert c.signals["setpoint_yaw_rate"] == pytest.approx(-1.0)
    # |σ| > threshold and a right turn (ω* < 0) would turn further from the axis (σ > 0
    # means a left turn reduces σ): the command reverses.
    c.step(0.0, ZERO | {"wfi": 0.5, "stripe_angle": 0.5}, 1e-3)
    assert c.signals["setpoint_yaw_rate"] == pytest.approx(1.0)
    c.step(0.0, ZERO | {"wfi": -0.5, "stripe_angle": 0.5}, 1e-3)  # already turning back
    assert c.signals["setpoint_yaw_rate"] == pytest.approx(1.0)


def test_setpoint_signals():
    assert evaluate(0.3, 5.0) == 0.3
    sine = Sine(amplitude=2.0, frequency=5.0, start=0.1)
    assert sine(0.05) == 0.0 and sine(0.15) == pytest.approx(2.0)
    assert Step(before=0.0, after=0.3, time=0.1)(0.1) == 0.3
    assert Table(t=[0, 1], value=[0, 2])(0.25) == pytest.approx(0.5)
    with pytest.raises(ValueError, match="same length"):
        Table(t=[0, 1], value=[0])


def test_gains_and_setpoints_change_while_running():
    sim = Simulation(load("hover", **{"controller.forward_velocity.enabled": True}))
    sim.advance(0.005)
    sim.set("controller.forward_velocity.setpoint", 0.4)
    sim.set("controller.angular_rate.gain_pitch", 0.003)
    sim.advance(0.005)
    assert sim.controller.signals["setpoint_forward_velocity"] == 0.4
    assert sim.controller.config.angular_rate.gain_pitch == 0.003
    with pytest.raises(ScenarioError, match=r"controller\.angular_rate\.gain_pitch"):
        sim.set("controller.angular_rate.gain_pitch", math.nan)
    with pytest.raises(ScenarioError, match="no such field"):
        sim.set("controller.forward_velocity.setpont", 0.4)
    assert sim.controller.config.angular_rate.gain_pitch == 0.003
    n = len(sim.recorder)
    sim.set("wind.steady", [0.2, 0.0, 0.0])
    sim.advance(0.005)
    assert len(sim.recorder) == n + 10


def test_a_user_controller_plugs_in_without_touching_the_core():
    from flycore.kinematics import ModeCommands

    class HoldPitchRate:
        """A user's P controller on the haltere pitch-rate estimate alone."""

        def __init__(self):
            self.seen = []

        def step(self, t, estimates, dt):
            self.seen.append(estimates["pitch_rate"])
            return ModeCommands(stroke_mean=0.001 * (0.0 - estimates["pitch_rate"]))

    user = HoldPitchRate()
    sim = Simulation(load("hover", **{"controller": None, "duration": 0.02}), controller=user)
    sim.run()
    assert len(user.seen) == 21  # 1 kHz for 20 ms, plus t = 0
    np.testing.assert_allclose(sim.recorder["stroke_mean"][1:],
                               -0.001 * sim.recorder["estimate_pitch_rate"][1:], atol=1e-12)
    # A stateless user controller without state_dict(): a snapshot still repeats the run.
    snap = sim.snapshot()
    sim.advance(0.005)
    first = sim.recorder.array()
    sim.restore(snap)
    assert len(sim.recorder) == len(first) - 10
    sim.advance(0.005)
    np.testing.assert_array_equal(sim.recorder.array(), first)


@pytest.mark.parametrize("beta_deg", [30.0, 45.0, 60.0])
def test_bank_axis_is_the_horizontal_forward_axis_of_a_pitched_body(beta_deg):
    """lateral_velocity.axis: bank drives body roll and yaw rates whose rotation axis,
    with the body pitched up by β (docs/conventions.md: named roll, yaw = FLU x, z), is
    the world's horizontal forward axis: a banking turn that leaves the heading alone.
    axis: roll instead tilts the axis β out of the horizontal, turning the heading by
    sin β of the command (hand values)."""
    from flycore.rotations import rotation_from_euler

    beta = math.radians(beta_deg)
    r = rotation_from_euler(0.0, beta, 0.0)
    world = {}
    for axis in ("bank", "roll"):
        c = controller(lateral_velocity={"enabled": True, "axis": axis, "gain_p": -1.0,
                                         "body_angle_deg": beta_deg})
        c.step(0.0, ZERO | {"lateral_velocity": 0.5}, 1e-3)  # ω* = −1·(0 − 0.5) = 0.5
        s = c.signals
        body = np.array([s["setpoint_roll_rate"], -s["setpoint_pitch_rate"],
                         s["setpoint_yaw_rate"]])
        world[axis] = r @ body
    np.testing.assert_allclose(world["bank"], [0.5, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(world["roll"], [0.5 * math.cos(beta), 0.0,
                                               0.5 * math.sin(beta)], atol=1e-12)


def test_sideslip_correction_removes_its_term_from_the_roll_and_yaw_estimates():
    """sensing.sideslip_*: an estimate that carries k·v of a steady sideslip v reads as
    no rate once G(s)/G(0) has settled (unit DC gain; after 2 s its poles, −10.25 ± 5.41i
    /s, have decayed by e^−20); at the first sample the filter's output is still 0 (G(s)
    is strictly proper), so the full error reaches the law."""
    c = controller(sensing={"sideslip_roll": 10.0, "sideslip_yaw": -13.0},
                   angular_rate={"gain_yaw": -0.02, "gain_roll": -0.03})
    est = ZERO | {"lateral_velocity": 0.1, "roll_rate": 1.0, "yaw_rate": -1.3}
    first = c.step(0.0, est, 1e-3)
    assert first.stroke_amplitude_difference == pytest.approx(-0.02 * 1.3)
    for i in range(1, 2001):
        m = c.step(i * 1e-3, est, 1e-3)
    assert (m.stroke_amplitude_difference, m.stroke_plane_difference) == pytest.approx(
        (0.0, 0.0), abs=1e-6)
    state = c.state_dict()
    fresh = controller(sensing={"sideslip_roll": 10.0, "sideslip_yaw": -13.0},
                       angular_rate={"gain_yaw": -0.02, "gain_roll": -0.03})
    fresh.load_state_dict(state)
    assert fresh.sideslip.x == pytest.approx(c.sideslip.x)


def test_a_banking_lateral_loop_adds_its_yaw_part_to_the_yaw_set_point():
    """A yaw-rate command (a saccade) survives a lateral loop with axis: bank: the yaw
    set-point is the command plus −sin β of the bank; the roll set-point is cos β of it
    (hand values, β = 45°, bank output −1·(0 − 0.5) = 0.5 rad/s)."""
    c = controller(angular_rate={"setpoint_yaw_rate": 2.0},
                   lateral_velocity={"enabled": True, "axis": "bank", "gain_p": -1.0})
    c.step(0.0, ZERO | {"lateral_velocity": 0.5}, 1e-3)
    h = math.sqrt(0.5)
    assert c.signals["setpoint_yaw_rate"] == pytest.approx(2.0 - 0.5 * h)
    assert c.signals["setpoint_roll_rate"] == pytest.approx(0.5 * h)
def test_rate_derivative_is_the_low_passed_slope_of_the_estimate_without_a_kick():
    """angular_rate.derivative_*: G_d s/(τ_d s + 1) on the estimate. A ramp ω̂ = a t gives
    −G_d a once the low-pass has settled (a discrete first-order low-pass follows a ramp
    with a constant lag, so its per-sample change is exactly a·dt); a step of the
    scheduled set-point moves only the P term (no derivative kick)."""
    a, g_d, dt = 100.0, 1e-4, 1e-3
    c = controller(angular_rate={"gain_pitch": 0.0, "derivative_pitch": g_d,
                                 "derivative_time_constant": 0.002})
    for i in range(100):  # 50 τ_d
        m = c.step(i * dt, ZERO | {"pitch_rate": a * i * dt}, dt)
    assert m.stroke_mean == pytest.approx(-g_d * a, rel=1e-9)
    c = controller(angular_rate={"gain_pitch": 0.01, "derivative_pitch": g_d,
                                 "setpoint_pitch_rate": {"kind": "step", "before": 0.0,
                                                         "after": 2.0, "time": 0.0105}})
    before = c.step(0.010, ZERO, dt).stroke_mean
    after = c.step(0.011, ZERO, dt).stroke_mean
    assert (before, after) == pytest.approx((0.0, 0.01 * 2.0), abs=1e-15)
    fresh = controller(angular_rate={"gain_pitch": 0.01, "derivative_pitch": g_d})
    fresh.load_state_dict(c.state_dict())
    assert fresh.rate_lowpass == c.rate_lowpass


def test_with_the_command_filter_the_derivative_acts_on_the_filtered_error():
    """With command_filter: paper the filtered scheduled set-point is smooth and enters the
    derivative too: an estimate that equals the filtered command leaves no P and no D
    term, while a steady estimate under the same command gets the derivative of the
    filtered command (non-zero while G(s) settles)."""
    from flycore.control import SetpointFilter

    section = {"gain_pitch": 0.01, "derivative_pitch": 1e-4, "command_filter": "paper",
               "setpoint_pitch_rate": 3.0}
    c, still, ref = controller(angular_rate=section), controller(angular_rate=section), \
        SetpointFilter()
    worst, moved = 0.0, 0.0
    for i in range(200):
        w = ref.step([3.0, 0.0, 0.0], 1e-3)[0]
        worst = max(worst, abs(c.step(i * 1e-3, ZERO | {"pitch_rate": w}, 1e-3).stroke_mean))
        moved = max(moved, abs(still.step(i * 1e-3, ZERO, 1e-3).stroke_mean - 0.01 * w))
    assert worst < 1e-12
    assert moved > 1e-3  # 1e-4 × the filtered command's slope (tens of rad/s²)


def test_the_rate_limit_clamps_the_velocity_loop_and_stops_its_integral():
    """velocity.rate_limit: a 0.3 m/s error at 124 rad/s per m/s asks 37.2 rad/s; the
    set-point stays at the 6 rad/s clamp and the integral does not wind up while it is
    held there (conditional integration), so the law leaves the clamp as soon as the error
    falls below 6/124 m/s."""
    law = {"enabled": True, "gain_p": -124.0, "gain_i": -1360.0, "setpoint": 0.3,
           "rate_limit": 6.0}
    c = controller(forward_velocity=law)
    for i in range(200):
        c.step(i * 1e-3, ZERO, 1e-3)
        assert c.signals["setpoint_pitch_rate"] == -6.0
    assert c.forward.integral == 0.0
    c.step(0.2, ZERO | {"forward_velocity": 0.29}, 1e-3)  # e = 0.01: −1.24 − 0.0136
    assert c.signals["setpoint_pitch_rate"] == pytest.approx(-124 * 0.01 - 1360 * 1e-5)
    unclamped = controller(forward_velocity=law | {"rate_limit": None})
    unclamped.step(0.0, ZERO, 1e-3)
    assert unclamped.signals["setpoint_pitch_rate"] == pytest.approx(-124 * 0.3 - 1360 * 3e-4)


def test_a_velocity_loop_adds_to_the_scheduled_rate_set_point():
    """The forward loop's output adds to a scheduled pitch-rate command (hand value:
    2 + (−2)·(0.3 − 0.1) = 1.6 rad/s)."""
    c = controller(angular_rate={"setpoint_pitch_rate": 2.0},
                   forward_velocity={"enabled": True, "gain_p": -2.0, "setpoint": 0.3})
    c.step(0.0, ZERO | {"forward_velocity": 0.1}, 1e-3)
    assert c.signals["setpoint_pitch_rate"] == pytest.approx(1.6)


def test_the_attitude_pitch_integral_ignores_the_rate_estimate_s_bias():
    """angular_rate.pitch_integral: attitude. With the body held still (pitch 0.8 rad,
    rate 0) and a −0.7 rad/s bias on the rate estimate, the rate integral ramps at 0.7
    rad/s (0.7 rad after 1 s) while the attitude integral stays ∫ω* dt − Δθ = 0; after
    the body pitches up by 0.1 rad it is −0.1 rad."""
    est = ZERO | {"pitch_rate": -0.7, "pitch_attitude": 0.8}
    law = {"gain_pitch": 0.0, "integral_pitch": 1.0}
    ramp, held = controller(angular_rate=law), controller(angular_rate=law | {
        "pitch_integral": "attitude"})
    for i in range(1000):
        m_ramp, m_held = ramp.step(i * 1e-3, est, 1e-3), held.step(i * 1e-3, est, 1e-3)
    assert m_ramp.stroke_mean == pytest.approx(0.7, rel=1e-9)
    assert m_held.stroke_mean == 0.0
    m = held.step(1.0, est | {"pitch_attitude": 0.9}, 1e-3)
    assert m.stroke_mean == pytest.approx(-0.1, abs=1e-12)
    fresh = controller(angular_rate=law | {"pitch_integral": "attitude"})
    fresh.load_state_dict(held.state_dict())
    assert (fresh.pitch_command, fresh.pitch_start) == (held.pitch_command, held.pitch_start)
