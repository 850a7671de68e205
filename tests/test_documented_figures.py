"""Every closed-loop figure stated in docs/control.md (and the closed-loop figures of
docs/sensors.md), asserted at the precision it is stated with: a value written with n
decimals must round to it. The runs are shared with tests/test_closed_loop.py through
tests/conftest.py, so each preset is flown once per session.

A change that moves one of these numbers must change the docs in the same commit.

Figures of a loop with vision in it (`tunnel`, `tunnel_visual_speed`) are stated to the
precision that holds across machines (docs/conventions.md, "Reproducibility"): the eye's
fastmath kernels and BLAS products differ in their last bits by CPU, and the visual loop
carries that into the third digit within seconds. Those are asserted with `across_machines`
and against the acceptance bound they stand for."""

import numpy as np
import pytest
from conftest import preset_run

from flycore.analysis import settled_mean, wingbeat_average
from flycore.kinematics import ModeCommands
from flycore.plant import Plant
from flycore.scenario import load


def stated(value: float, decimals: int) -> dict:
    """pytest.approx arguments for a figure written with `decimals` decimals."""
    return {"expected": value, "abs": 0.5 * 10.0**-decimals + 1e-12}


def across_machines(value: float, decimals: int) -> dict:
    """pytest.approx arguments for a figure of a visual closed loop written with `decimals`
    decimals: it rounds to the written value on one machine and the machines we tried
    (docs/conventions.md) differ by less than half a unit more, so within one unit."""
    return {"expected": value, "abs": 10.0**-decimals + 1e-12}


def max_distance(r) -> float:
    return float(np.sqrt(r["x"] ** 2 + r["y"] ** 2 + r["z"] ** 2).max())


def test_hover_presets_stay_within_the_stated_distance():
    _, hover = preset_run("hover")
    _, halteres = preset_run("hover_halteres")
    late = halteres["t"] > 0.5
    bias = np.mean(halteres["haltere_pitch_rate"][late] - halteres["pitch_rate"][late])
    print(f"hover {max_distance(hover) * 1e3:.3f} mm, hover_halteres "
          f"{max_distance(halteres) * 1e3:.3f} mm over 2 s; haltere pitch bias {bias:+.3f} rad/s")
    assert hover["t"][-1] == pytest.approx(2.0) and halteres["t"][-1] == pytest.approx(2.0)
    assert max_distance(hover) * 1e3 == pytest.approx(**stated(1.9, 1))
    assert max_distance(halteres) * 1e3 == pytest.approx(**stated(5.5, 1))
    assert bias == pytest.approx(**stated(-0.74, 2))


def test_paper_chain_presets_figures():
    """The `*_paper` rows: rates from the halteres through G(s) into the P pitch law with
    the rate lead (angular_rate.derivative_*)."""
    _, hover = preset_run("hover_paper")
    f, r = preset_run("vertical_velocity_step_paper")
    t, vz = r["t"], wingbeat_average(r["t"], r["vz"], f)
    settled = (t > 0.8) & (t < t[-1] - 0.01)
    print(f"hover_paper {max_distance(hover) * 1e3:.3f} mm over {hover['t'][-1]:.1f} s; "
          f"vertical_velocity_step_paper {vz[settled].mean():.5f} ± {vz[settled].std():.5f} m/s")
    assert hover["t"][-1] == pytest.approx(2.0)
    assert max_distance(hover) * 1e3 == pytest.approx(**stated(1.7, 1))
    assert vz[settled].mean() == pytest.approx(**stated(0.1000, 4))
    assert vz[settled].std() == pytest.approx(**stated(0.0002, 4))


@pytest.mark.parametrize(("name", "r_stated", "ratio_stated"),
                         [("pitch_rate_sine", 0.95, 0.95), ("pitch_rate_sine_paper", 0.99, 0.81)])
def test_pitch_rate_tracking_correlation_and_gain(name, r_stated, ratio_stated):  # Fig. 10
    f, r = preset_run(name)
    t = r["t"]
    q = wingbeat_average(t, r["pitch_rate"], f)
    c = r["setpoint_pitch_rate"]
    sel = (t > 0.05) & (t < t[-1] - 1 / f)
    corr = np.corrcoef(q[sel], c[sel])[0, 1]
    gain = np.std(q[sel]) / np.std(c[sel])
    print(f"{name}: r = {corr:.4f}, amplitude ratio {gain:.4f}")
    assert corr == pytest.approx(**stated(r_stated, 2))
    assert gain == pytest.approx(**stated(ratio_stated, 2))


def test_forward_step_speed_and_body_angles():  # Fig. 11
    _, r = preset_run("forward_step")
    pitch = np.degrees(r["pitch"])
    speed = settled_mean(r["t"], r["vx"], 0.5)
    print(f"{speed:.4f} m/s; body angle {pitch[0]:.2f}° → {pitch.min():.2f}° → "
          f"{settled_mean(r['t'], pitch, 0.5):.2f}°")
    assert speed == pytest.approx(**stated(0.301, 3))
    assert pitch[0] == pytest.approx(**stated(45, 0))
    assert pitch.min() == pytest.approx(**stated(31, 0))
    assert settled_mean(r["t"], pitch, 0.5) == pytest.approx(**stated(39.8, 1))


def test_forward_step_paper_speed_body_angles_and_pitch_swing():  # Fig. 11, paper chain
    f, r = preset_run("forward_step_paper")
    t, pitch = r["t"], np.degrees(r["pitch"])
    speed = settled_mean(t, r["vx"], 0.5)
    vx = wingbeat_average(t, r["vx"], f)
    outside = t[(np.abs(vx - 0.3) > 0.03) & (t < t[-1] - 0.01)]
    swing = np.degrees(np.ptp(wingbeat_average(t, r["pitch"], f)[(t > 1.0) & (t < t[-1] - 0.01)]))
    print(f"forward_step_paper {speed:.4f} m/s, within ±10 % from {outside[-1]:.3f} s; body "
          f"angle {pitch[0]:.2f}° → {pitch.min():.2f}° → {settled_mean(t, pitch, 0.5):.2f}°; "
          f"pitch swing after 1 s {swing:.3f}° peak to peak")
    assert speed == pytest.approx(**stated(0.300, 3))
    assert outside[-1] == pytest.approx(**stated(0.22, 2))
    assert (pitch[0], pitch.min()) == pytest.approx((45, 24), abs=0.5)
    assert settled_mean(t, pitch, 0.5) == pytest.approx(**stated(39.8, 1))
    assert swing == pytest.approx(**stated(0.6, 1))


# docs/control.md: steady body angle at 0.1–0.4 m/s (`forward_step`, last 0.5 s).
BODY_ANGLES = {0.1: 44.0, 0.2: 41.9, 0.3: 39.8, 0.4: 37.55}


@pytest.mark.parametrize("v", sorted(BODY_ANGLES))  # one run each: spread over workers
def test_steady_body_angle_at_each_forward_speed(v):
    angle = BODY_ANGLES[v]
    overrides = () if v == 0.3 else (f"controller.forward_velocity.setpoint.after={v}",)
    _, r = preset_run("forward_step", *overrides)
    got = np.degrees(settled_mean(r["t"], r["pitch"], 0.5))
    speed = settled_mean(r["t"], r["vx"], 0.5)
    print(f"{v:.1f} m/s: speed {speed:.3f} m/s, body angle {got:.2f}° (stated {angle}°)")
    assert got == pytest.approx(**stated(angle, 1))
    assert speed == pytest.approx(v, rel=0.05)


def test_vertical_step_settles_at_the_stated_speed():  # Fig. 12
    f, r = preset_run("vertical_velocity_step")
    t, vz = r["t"], wingbeat_average(r["t"], r["vz"], f)
    settled = (t > 0.8) & (t < t[-1] - 0.01)
    print(f"{vz[settled].mean():.5f} ± {vz[settled].std():.5f} m/s")
    assert vz[settled].mean() == pytest.approx(**stated(0.1000, 4))
    assert vz[settled].std() == pytest.approx(**stated(0.0002, 4))


def test_altitude_hold_rises_to_its_step_with_the_stated_steady_error():
    f, r = preset_run("altitude_hold")
    t = r["t"]
    z = wingbeat_average(t, r["z"], f)
    last = (t > t[-1] - 0.5) & (t < t[-1] - 0.01)
    error = 0.010 - z[last].mean()
    print(f"set-point 10 mm from 0.1 s; last 0.5 s: z {z[last].mean() * 1e3:.3f} ± "
          f"{z[last].std() * 1e3:.3f} mm, steady error {error * 1e3:.3f} mm; "
          f"peak {z.max() * 1e3:.2f} mm")
    assert r["setpoint_altitude"][-1] == 0.010
    assert error * 1e3 == pytest.approx(**stated(1.3, 1))  # PD: a steady error remains
    assert z[last].std() < 0.1e-3  # settled
    assert z.max() < 0.010  # rises without overshooting the set-point


def test_lateral_step_banks_and_reaches_the_stated_speed():
    f, r = preset_run("lateral_step")
    t = r["t"]
    vy = wingbeat_average(t, r["vy"], f)
    roll = wingbeat_average(t, np.degrees(r["roll"]), f)
    last = (t > t[-1] - 0.5) & (t < t[-1] - 0.01)
    reach = t[np.argmax(vy >= 0.1)]
    accelerating = (t > 0.2) & (t < reach)
    after = t > 0.8
    print(f"0.1 m/s to the left from 0.1 s: reached at {reach:.3f} s, banked "
          f"{roll[accelerating].mean():+.2f}° on average ({roll[accelerating].max():+.2f}…"
          f"{roll[accelerating].min():+.2f}°) on the way; "
          f"after 0.8 s roll within ±{np.abs(np.degrees(r['roll'][after])).max():.2f}°, "
          f"speed {vy[after & (t < t[-1] - 0.01)].min():.3f}–{vy[after].max():.3f} m/s; "
          f"last 0.5 s {vy[last].mean():.4f} m/s; heading {np.degrees(r['yaw'][-1]):+.2f}°")
    assert reach == pytest.approx(**stated(0.27, 2))
    # Left wing down (roll < 0) while it accelerates: on average, and at the deepest.
    assert roll[accelerating].mean() == pytest.approx(**stated(-7.0, 1))
    assert roll[accelerating].min() == pytest.approx(**stated(-7.3, 1))
    assert vy[last].mean() == pytest.approx(**stated(0.100, 3))
    assert np.abs(np.degrees(r["roll"][after])).max() == pytest.approx(**stated(1.8, 1))
    assert np.degrees(r["yaw"][-1]) == pytest.approx(**stated(-3.1, 1))


def test_gust_rejection_altitude_loss_and_recovery():
    f, r = preset_run("gust_rejection")
    t = r["t"]
    v = np.hypot(wingbeat_average(t, r["vx"], f), wingbeat_average(t, r["vy"], f))
    late = t > t[-1] - 0.3
    print(f"altitude loss {-r['z'].min() * 1e3:.3f} mm; ground speed in the last 0.3 s "
          f"≤ {v[late].max():.4f} m/s")
    assert -r["z"].min() * 1e3 == pytest.approx(**stated(2.3, 1))
    assert v[late].max() == pytest.approx(**stated(0.0046, 4))


def tunnel_figures(r):
    ok = np.isfinite(r["stripe_angle"]) & np.isfinite(r["estimate_lateral_position"])
    ok &= r["t"] > 0.1
    return (r["x"][-1] - r["x"][0], np.abs(r["y"]).max(),
            np.corrcoef(r["stripe_angle"][ok], -r["yaw"][ok])[0, 1],
            np.corrcoef(r["estimate_lateral_position"][ok], r["y"][ok])[0, 1])


def test_tunnel_flight_figures():  # Fig. 13
    _, r = preset_run("tunnel")
    travelled, y_max, r_sigma, r_p = tunnel_figures(r)
    late = r["t"] > 2.0
    y_late = np.abs(r["y"][late]).max()
    z_late = np.abs(r["z"][late] - r["setpoint_altitude"][late]).max()
    print(f"{travelled:.4f} m in {r['t'][-1]:.1f} s, max |y| {y_max * 1e3:.2f} mm, "
          f"r(σ) {r_sigma:.4f}, r(p) {r_p:.4f}; after 2 s: max |y| {y_late * 1e3:.3f} mm, "
          f"altitude error ≤ {z_late * 1e3:.3f} mm")
    assert r["t"][-1] == pytest.approx(6.0)
    assert travelled == pytest.approx(**stated(1.20, 2))
    assert y_max * 1e3 == pytest.approx(**stated(12.7, 1))
    assert r_sigma == pytest.approx(**stated(0.96, 2))
    assert r_p == pytest.approx(**stated(0.95, 2))
    assert y_late <= 5e-3 and z_late <= 1e-3  # issue 10's targets: centred, altitude held
    assert y_late * 1e3 == pytest.approx(**across_machines(3.0, 1))  # 2.93–3.01 measured
    assert z_late * 1e3 == pytest.approx(**stated(0.05, 2))


def test_tunnel_on_the_visual_speed_estimate_figures():
    _, r = preset_run("tunnel_visual_speed")
    travelled, y_max, _, _ = tunnel_figures(r)
    late = r["t"] > r["t"][-1] - 0.5
    est = r["estimate_forward_velocity"][late]
    print(f"{travelled:.4f} m in {r['t'][-1]:.1f} s, max |y| {y_max * 1e3:.2f} mm; last 0.5 s "
          f"{r['vx'][late].mean():.4f} m/s, estimate {est.mean():.4f} ± {est.std():.4f}")
    assert r["t"][-1] == pytest.approx(2.5)
    # Across machines (docs/conventions.md): 0.505–0.507 m, 0.219–0.222 m/s, estimate
    # 0.2066–0.2079 m/s with a standard deviation of 0.022–0.027 m/s.
    assert travelled == pytest.approx(**across_machines(0.51, 2))
    assert y_max * 1e3 == pytest.approx(**stated(12.0, 1))  # the start, 12 mm off the mid-line
    assert r["vx"][late].mean() == pytest.approx(**across_machines(0.22, 2))
    assert est.mean() == pytest.approx(**across_machines(0.21, 2))
    assert est.std() == pytest.approx(0.025, abs=0.005)


def yaw_torque_per_yaw_mode(delta: float) -> float:
    """Cycle-mean yaw torque (N·m) of the tethered drum fly (body level) with the yaw
    mode Δφ_LR = delta (rad) set by hand, open loop, less that of the plain wingbeat."""
    def mean_torque(modes):
        plant = Plant(load("drum", controller=None, sensors={"vision": False}))
        plant.set_modes(modes)
        period = round(1 / (plant.f0 * plant.dt))
        plant.step(period)  # one wingbeat to settle
        total = 0.0
        for _ in range(2 * period):
            plant.step(1)
            total += plant.state()["yaw_torque"]
        return total / (2 * period)

    return mean_torque(ModeCommands(stroke_amplitude_difference=delta)) - mean_torque(
        ModeCommands())


def test_drum_torque_follows_the_drum_with_the_magnitude_of_the_control_chain():
    """Independent estimate: the controller's chain, Δφ_LR = G_yaw (G_WFI · wfi − ω̂_yaw)
    (Eqs. 30, 38), times the open-loop yaw torque of that mode command."""
    scenario = load("drum")
    g_yaw = scenario.controller.angular_rate.gain_yaw
    g_wfi = scenario.controller.tunnel.gain
    for rate in (2.0, -2.0):
        _, r = preset_run("drum", f"scene_motion.yaw_rate={rate}", duration=0.5)
        late = r["t"] > 0.25
        command = g_yaw * (g_wfi * r["wfi"][late].mean() - r["haltere_yaw_rate"][late].mean())
        expected = yaw_torque_per_yaw_mode(command)
        torque = r["yaw_torque"][late].mean()
        print(f"drum {rate:+.0f} rad/s: wfi {r['wfi'][late].mean():+.4f}, Δφ_LR "
              f"{command:+.5f} rad (recorded {r['stroke_amplitude_difference'][late].mean():+.5f})"
              f", torque {torque:+.4e} N·m, open-loop estimate {expected:+.4e} N·m")
        assert np.sign(torque) == np.sign(rate)  # turns with the drum
        # The command swings as the stripes pass (≈ 4 Hz) and the torque lags it: the mean
        # torque is within 1.6 % of the torque of the mean command (measured).
        assert torque == pytest.approx(expected, rel=0.03)
        assert abs(torque) * 1e10 == pytest.approx(**stated(1.3, 1))


def test_loop_rates_of_docs_control_md():
    """The plant every 25 µs; halteres 10 kHz, vision 500 Hz, controller 1 kHz, recorder
    every 0.5 ms — each a whole number of physics steps."""
    from flycore.simulation import Simulation

    sim = Simulation(load("tunnel", duration=0.001, **{"sensors.halteres": True,
                                                       "vision.face_size": 8}))
    periods = {name: steps * sim.plant.dt for name, steps in sim.periods().items()}
    print(f"dt {sim.plant.dt} s; task periods {periods}")
    assert sim.plant.dt == 25e-6
    assert periods == pytest.approx({"halteres": 1e-4, "vision": 2e-3, "control": 1e-3,
                                     "record": 5e-4}, rel=1e-12)


def test_hover_settles_at_the_body_angle_of_docs_conventions_md():
    """docs/conventions.md: the hovering presets start at 45° and `hover` settles at ≈ 46°
    (last 0.5 s, whole degrees)."""
    _, r = preset_run("hover")
    pitch = np.degrees(r["pitch"])
    print(f"hover body angle {pitch[0]:.2f}° → {settled_mean(r['t'], pitch, 0.5):.2f}°")
    assert pitch[0] == pytest.approx(45.0, abs=1e-9)
    assert settled_mean(r["t"], pitch, 0.5) == pytest.approx(**stated(46, 0))


# docs/control.md, "Flight quality": the wingbeat-averaged pitch swing (peak to peak)
# from a time on (after 0.5 s; the step and gust presets also once their transient has
# passed), against issue 10's target of 0.5° amplitude (1.0° peak to peak), and the
# heading rate over the last 0.5 s (target: within 1 °/s of the set-point, 0, after a
# lateral disturbance).
PITCH_SWING = {("hover", 0.5): 0.10, ("hover_halteres", 0.5): 0.39, ("hover_paper", 0.5): 0.6,
               ("vertical_velocity_step_paper", 0.5): 0.3, ("altitude_hold", 0.5): 0.285,
               ("vertical_velocity_step", 0.5): 0.21, ("lateral_step", 0.5): 0.25,
               ("forward_step", 1.0): 0.18, ("gust_rejection", 0.5): 4.75,
               ("gust_rejection", 1.5): 0.095}
# The visual loops' swings, stated to one digit: 0.327–0.359° and 0.880–0.962° measured
# across machines (docs/conventions.md).
PITCH_SWING_VISUAL = {"tunnel": 0.3, "tunnel_visual_speed": 0.9}
HEADING_RATE = {"gust_rejection": -0.1, "lateral_step": 0.4, "hover": 0.0, "hover_paper": 0.0}


def pitch_swing(name: str, after: float) -> float:
    """Wingbeat-averaged pitch swing of a preset's run after `after` s, degrees peak to peak."""
    f, r = preset_run(name)
    t = r["t"]
    sel = (t > after) & (t < t[-1] - 0.01)
    got = np.degrees(np.ptp(wingbeat_average(t, r["pitch"], f)[sel]))
    print(f"{name}: wingbeat-averaged pitch swings {got:.3f}° peak to peak after {after} s")
    return got


def test_pitch_swing_and_heading_rate_figures():
    for (name, after), swing in PITCH_SWING.items():
        got = pitch_swing(name, after)
        assert got == pytest.approx(**stated(swing, len(str(swing).split(".")[1])))
    for name, swing in PITCH_SWING_VISUAL.items():
        got = pitch_swing(name, 0.5)
        assert got < 1.0  # issue 10's target: 0.5° amplitude
        assert got == pytest.approx(**across_machines(swing, 1))
    for name, rate in HEADING_RATE.items():
        _, r = preset_run(name)
        t = r["t"]
        late = (t > t[-1] - 0.5) & (t < t[-1] - 0.005)
        got = np.degrees(np.polyfit(t[late], r["yaw"][late], 1)[0])
        print(f"{name}: heading turns at {got:+.3f} °/s over the last 0.5 s")
        assert got == pytest.approx(**stated(rate, 1))
        if name in ("gust_rejection", "lateral_step"):  # issue 10: within 1 °/s of 0
            assert abs(got) <= 1.0
