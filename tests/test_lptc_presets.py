"""drum_lptc and tunnel_lptc: the optomotor and tunnel laws flown on the HS cells of the
measured eye (issue 25's acceptance)."""

from __future__ import annotations

import numpy as np

from flycore.lptc import COLUMNS
from flycore.scenario import load
from flycore.simulation import Simulation

WALL_CLEARANCE = 0.025  # the tunnel is 50 mm wide


def run(name, **fields):
    sim = Simulation(load(name, **fields))
    sim.run()
    return sim.recorder


def test_drum_lptc_turns_the_yaw_command_with_the_drum() -> None:
    # scene_motion.yaw_rate > 0 turns the drum counter-clockwise seen from above; the
    # syndirectional optomotor response turns the fly the same way: yaw_rate* > 0 (left).
    for rate in (2.0, -2.0):
        r = run("drum_lptc", duration=0.5, scene_motion={"yaw_rate": rate})
        late = r["t"] > 0.25
        command, torque = r["setpoint_yaw_rate"][late].mean(), r["yaw_torque"][late].mean()
        print(f"drum {rate:+.0f} rad/s: yaw-rate set-point {command:+.2f} rad/s, yaw torque "
              f"{torque:+.2e} N·m, HSE left {r['lptc_hse_left'][late].mean():+.4f}, "
              f"right {r['lptc_hse_right'][late].mean():+.4f}")
        assert np.sign(command) == np.sign(rate) and np.sign(torque) == np.sign(rate)
        assert abs(command) > 0.5  # a real response, not a rounding
        for c in COLUMNS:
            assert np.all(np.isfinite(r[c]))


def test_tunnel_lptc_centres_within_5_mm_after_2_s() -> None:
    r = run("tunnel_lptc", duration=3.0)
    t, y = r["t"], r["y"]
    print(f"y: {y[0] * 1e3:+.1f} mm at start, {np.interp(2.0, t, y) * 1e3:+.2f} mm at 2 s, "
          f"max |y| after 2 s {np.abs(y[t >= 2.0]).max() * 1e3:.2f} mm; "
          f"travelled {r['x'][-1] - r['x'][0]:.2f} m")
    assert abs(y[0]) > 0.01  # starts 12 mm off the mid-line
    assert np.abs(y[t >= 2.0]).max() <= 5e-3
    assert np.abs(y).max() < WALL_CLEARANCE
    ok = np.isfinite(r["estimate_lateral_position"]) & (t > 0.1)
    assert np.corrcoef(r["estimate_lateral_position"][ok], y[ok])[0, 1] > 0.8  # p̂ from HS


def test_gym_observes_the_bank_on_the_measured_eye() -> None:
    import flycore.gym

    env = flycore.gym.TunnelEnv(duration=0.02, ommatidia=True, scenario="tunnel_lptc")
    obs, _ = env.reset(seed=0)
    names = env.observations
    assert names[-len(COLUMNS):] == COLUMNS
    assert obs.shape == (len(names) + 1398 * 3,)
    for _ in range(10):
        obs, *_ = env.step(np.zeros(5))
    cells = obs[names.index(COLUMNS[0]):len(names)]
    assert np.all(np.isfinite(cells)) and np.any(cells != 0)
    rgb = obs[len(names):].reshape(1398, 3)
    assert np.all((rgb >= 0) & (rgb <= 1)) and rgb.std() > 0.05
