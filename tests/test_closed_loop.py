"""The paper's demonstrations (§II.E, Figs. 10–13) reproduced by the presets."""

from types import SimpleNamespace

import numpy as np
import pytest
from conftest import preset_run

from flycore.analysis import settled_mean, wingbeat_average
from flycore.scenario import load
from flycore.simulation import Simulation

WALL_CLEARANCE = 0.025 - 2.9e-3  # tunnel half-width minus the wing tip's reach (m)


def run(name, *overrides, **fields):
    """(object with .plant.f0, read-only recording) of a preset run, shared for the
    session with tests/test_documented_figures.py (tests/conftest.py)."""
    f0, r = preset_run(name, *overrides, **fields)
    return SimpleNamespace(plant=SimpleNamespace(f0=f0)), r


def test_pitch_rate_follows_a_sinusoidal_command():  # Fig. 10
    sim, r = run("pitch_rate_sine")
    t = r["t"]
    q = wingbeat_average(t, r["pitch_rate"], sim.plant.f0)
    c = r["setpoint_pitch_rate"]
    sel = (t > 0.05) & (t < t[-1] - 1 / sim.plant.f0)
    corr = np.corrcoef(q[sel], c[sel])[0, 1]
    gain = np.std(q[sel]) / np.std(c[sel])
    print(f"correlation {corr:.3f}, amplitude ratio {gain:.3f}")
    assert corr >= 0.9
    assert 0.75 <= gain <= 1.25


def test_forward_step_reaches_the_setpoint():  # Fig. 11
    sim, r = run("forward_step")
    speed = settled_mean(r["t"], r["vx"], 0.5)
    pitch = np.degrees(r["pitch"])
    print(f"settled speed {speed:.3f} m/s (set-point 0.3), body angle "
          f"{pitch[0]:.1f}° → min {pitch.min():.1f}° → {settled_mean(r['t'], pitch, 0.5):.1f}°")
    assert speed == pytest.approx(0.3, rel=0.1)
    # It pitches forward to accelerate, then back up to a steady angle.
    assert pitch.min() < settled_mean(r["t"], pitch, 0.5) < pitch[0]


# The body angle at each forward speed, all six points at their stated values (hence
# falling with speed): tests/test_documented_figures.py.


def test_vertical_velocity_step_without_steady_error():  # Fig. 12
    sim, r = run("vertical_velocity_step")
    t, vz = r["t"], wingbeat_average(r["t"], r["vz"], sim.plant.f0)
    settled = (t > 0.8) & (t < t[-1] - 0.01)
    print(f"vertical speed after settling {vz[settled].mean():.4f} ± {vz[settled].std():.4f} m/s")
    assert vz[settled].mean() == pytest.approx(0.1, rel=0.1)
    assert np.all(np.abs(vz[settled] - 0.1) < 0.01)


def test_hover_stays_within_3_mm_for_2_s():
    _, r = run("hover")
    dev = np.sqrt(r["x"] ** 2 + r["y"] ** 2 + r["z"] ** 2)
    print(f"max distance from start over {r['t'][-1]:.1f} s: {dev.max() * 1e3:.2f} mm")
    assert r["t"][-1] >= 2.0
    assert dev.max() < 3e-3  # 1.9 mm measured (docs/control.md, asserted to 0.1 mm there)


def test_hover_recovers_from_a_lateral_step_gust():
    sim, r = run("gust_rejection")
    t = r["t"]
    v = np.hypot(wingbeat_average(t, r["vx"], 200), wingbeat_average(t, r["vy"], 200))
    late = t > t[-1] - 0.3
    print(f"altitude min {r['z'].min() * 1e3:.2f} mm; ground speed in the last 0.3 s "
          f"≤ {v[late].max():.3f} m/s; peak after the gust {v[t > 0.5].max():.3f} m/s")
    assert r["z"].min() > -0.010
    assert v[late].max() < 0.05  # back to hovering against the 0.3 m/s wind
    assert np.degrees(np.abs(r["roll"][late])).max() < 15


def test_tunnel_flight_with_visual_estimates():  # Fig. 13
    _, r = run("tunnel")
    travelled = r["x"][-1] - r["x"][0]
    ok = np.isfinite(r["stripe_angle"]) & np.isfinite(r["estimate_lateral_position"])
    ok &= r["t"] > 0.1
    r_sigma = np.corrcoef(r["stripe_angle"][ok], -r["yaw"][ok])[0, 1]
    r_p = np.corrcoef(r["estimate_lateral_position"][ok], r["y"][ok])[0, 1]
    print(f"travelled {travelled:.3f} m, max |y| {np.abs(r['y']).max() * 1e3:.1f} mm, "
          f"r(σ) = {r_sigma:.3f}, r(p) = {r_p:.3f}")
    assert travelled >= 0.2
    assert np.abs(r["y"]).max() < WALL_CLEARANCE
    assert r_sigma >= 0.8 and r_p >= 0.8


def test_same_scenario_and_seed_give_the_same_trajectory_bit_for_bit():
    a = Simulation(load("hover", duration=0.05, seed=3))
    b = Simulation(load("hover", duration=0.05, seed=3))
    a.run()
    b.run()
    np.testing.assert_array_equal(a.recorder.array(), b.recorder.array())


def test_drum_rotation_drives_a_syndirectional_optomotor_torque():
    torques = {}
    for rate in (2.0, -2.0):
        _, r = run("drum", f"scene_motion.yaw_rate={rate}", duration=0.5)
        late = r["t"] > 0.25
        torques[rate] = r["yaw_torque"][late].mean()
        print(f"drum at {rate:+.0f} rad/s: wfi {r['wfi'][late].mean():+.4f}, "
              f"yaw torque {torques[rate]:+.3e} N·m")
        assert np.all(r["x"] == 0.0)  # tethered
    assert torques[2.0] > 0 > torques[-2.0]  # the fly turns with the drum


def test_hover_on_haltere_estimates_stays_within_10_mm():
    """Rates from the Coriolis estimator (Eqs. 17–26) through a 7 ms response. 10 mm: the
    issue-10 bound for hover on haltere estimates (5 mm held only with the haltere 81° off
    antiphase, whose ripple bias happened to help)."""
    _, r = run("hover_halteres")
    dev = np.sqrt(r["x"] ** 2 + r["y"] ** 2 + r["z"] ** 2)
    bias = np.mean(r["haltere_pitch_rate"][r["t"] > 0.5] - r["pitch_rate"][r["t"] > 0.5])
    print(f"max distance {dev.max() * 1e3:.2f} mm; haltere pitch-rate bias {bias:+.2f} rad/s")
    assert dev.max() <= 10e-3
    assert np.degrees(np.abs(r["roll"])).max() < 2


@pytest.mark.parametrize("preset", ["hover", "tunnel"])  # halteres; vision and control
def test_snapshot_restore_repeats_the_run_bit_for_bit(preset):
    sim = Simulation(load(preset, duration=0.1))
    sim.advance(0.02)
    snap = sim.snapshot()
    sim.advance(0.02)
    first = sim.recorder.array()
    sim.restore(snap)
    sim.advance(0.02)
    np.testing.assert_array_equal(sim.recorder.array(), first)


def test_tunnel_flight_centres_and_holds_its_altitude_over_6_s():
    """Issue 10's tunnel targets over a 6 s run, after 2 s: |y| ≤ 5 mm from the mid-line
    and the altitude within 1 mm of its set-point, steering on the visual estimates
    (Eqs. 37–38). Real flies and bees balance the image motion on the two eyes and fly
    near the mid-line (Srinivasan et al. 1996, J. Exp. Biol. 199:237)."""
    scenario = load("tunnel")
    _, r = run("tunnel")  # the preset's 6 s, shared with test_documented_figures
    late = r["t"] > 2.0
    error = r["z"][late] - r["setpoint_altitude"][late]
    y_max = np.abs(r["y"][late]).max()
    print(f"after 2 s: max |y| {y_max * 1e3:.2f} mm, altitude error max |.| "
          f"{np.abs(error).max() * 1e3:.3f} mm; x {r['x'][-1]:.3f} m at {r['t'][-1]:.1f} s")
    assert scenario.controller.tunnel.enabled and scenario.controller.tunnel.position_gain
    assert r["t"][-1] == pytest.approx(6.0)
    assert r["x"][-1] < scenario.scene.options["length"]  # still in the tunnel
    assert y_max <= 5e-3
    assert np.abs(error).max() <= 1e-3
