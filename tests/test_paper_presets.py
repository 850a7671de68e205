"""Demonstrations flown on the paper's own sensor chain: haltere Coriolis estimates
through G(s) (Eq. 27) into the P pitch-rate law (Eq. 30). Acceptance numbers of issue
10, each printed (hover, Figs. 10–12)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import preset_run

from flycore.analysis import wingbeat_average
from flycore.scenario import load


@pytest.mark.parametrize("name", ["hover_paper", "pitch_rate_sine_paper",
                                  "vertical_velocity_step_paper", "forward_step_paper"])
def test_paper_presets_close_the_rate_loop_on_halteres_through_g(name):
    s = load(name)
    assert s.sensors.halteres and s.controller.sensing.rates == "halteres"
    assert s.halteres.response == "paper" and not s.halteres.ideal
    # Eq. 30 is P; pitch_rate_sine_paper's integral is on the sensed attitude, so the
    # estimate's bias does not ramp it (docs/control.md).
    rate = s.controller.angular_rate
    assert rate.integral_pitch == 0.0 or rate.pitch_integral == "attitude"


def test_hover_paper_holds_position_within_10_mm_for_2_s():
    f0, r = preset_run("hover_paper")
    dev = np.sqrt((r["x"] - r["x"][0]) ** 2 + (r["y"] - r["y"][0]) ** 2 + (r["z"] - r["z"][0]) ** 2)
    t = r["t"]
    pitch = np.degrees(wingbeat_average(t, r["pitch"], f0))
    print(f"hover_paper: max distance {dev.max() * 1e3:.2f} mm over {t[-1]:.1f} s; "
          f"wingbeat-averaged pitch after 0.5 s spans {np.ptp(pitch[t > 0.5]):.2f}°")
    assert dev.max() <= 10e-3


def _settled(name: str, signal: str, after: float) -> np.ndarray:
    """The wingbeat-averaged `signal` of preset `name` from `after` s to the end."""
    f0, r = preset_run(name)
    t, v = r["t"], wingbeat_average(r["t"], r[signal], f0)
    return v[(t > after) & (t < t[-1] - 0.01)]


def test_vertical_velocity_step_paper_settles_within_10_percent():  # Fig. 12
    vz = _settled("vertical_velocity_step_paper", "vz", 0.8)
    print(f"vertical_velocity_step_paper: {vz.mean():.4f} ± {vz.std():.4f} m/s (set-point 0.1)")
    assert vz.mean() == pytest.approx(0.1, rel=0.1)
    assert np.all(np.abs(vz - 0.1) < 0.01)


def test_forward_step_paper_settles_within_10_percent():  # Fig. 11
    vx = _settled("forward_step_paper", "vx", 1.0)
    print(f"forward_step_paper: {vx.mean():.4f} m/s, {vx.min():.4f}–{vx.max():.4f} after 1 s "
          f"(set-point 0.3)")
    assert np.all(np.abs(vx - 0.3) <= 0.03)


# A small yaw kick in hover, 2e-11 N·m for 5 ms (≈ 0.07 rad/s of yaw rate), seeds the
# lateral modes that a perfectly symmetric run never excites (docs/control.md).
YAW_KICK = "perturbations=[{axis: yaw, torque: 2e-11, start: 0.5, duration: 0.005}]"
NO_SIDESLIP_CORRECTION = ("controller.sensing.sideslip_roll=0",
                          "controller.sensing.sideslip_yaw=0")


def test_with_the_sideslip_correction_hover_paper_rides_out_a_yaw_kick():
    """Issue 10: after a perturbation the yaw rate returns within 1 °/s of its set-point.
    Without the correction the same kick grows into a turn (tests/test_analysis.py
    measures its growth rate against the linear model)."""
    f0, r = preset_run("hover_paper", YAW_KICK)
    _, free = preset_run("hover_paper", YAW_KICK, *NO_SIDESLIP_CORRECTION)
    t = r["t"]
    late = (t > t[-1] - 0.5) & (t < t[-1] - 0.005)
    rate = np.degrees(np.polyfit(t[late], r["yaw"][late], 1)[0])
    uncorrected = np.degrees(np.polyfit(t[late], free["yaw"][late], 1)[0])
    yaw = np.degrees(wingbeat_average(t, r["yaw"], f0))
    print(f"hover_paper after a yaw kick: heading {yaw[-1]:+.3f}°, turning at {rate:+.3f} °/s "
          f"over the last 0.5 s (without the sideslip correction {uncorrected:+.2f} °/s); "
          f"|y| ≤ {np.abs(r['y']).max() * 1e3:.2f} mm")
    assert abs(rate) <= 1.0
    assert abs(uncorrected) > 1.0  # and growing
    assert rate == pytest.approx(0.00, abs=0.005)  # docs/control.md, at its precision
    assert uncorrected == pytest.approx(4.2, abs=0.05)


def pitch_rate_tracking(f0: float, r: dict) -> tuple[float, float]:
    """(correlation, amplitude ratio) of the wingbeat-averaged pitch rate against the
    recorded (unfiltered) command, skipping the first 50 ms and the last wingbeat."""
    t = r["t"]
    q = wingbeat_average(t, r["pitch_rate"], f0)
    c = r["setpoint_pitch_rate"]
    sel = (t > 0.05) & (t < t[-1] - 1 / f0)
    return float(np.corrcoef(q[sel], c[sel])[0, 1]), float(np.std(q[sel]) / np.std(c[sel]))


def test_pitch_rate_sine_paper_tracks_the_command():  # Fig. 10
    f0, r = preset_run("pitch_rate_sine_paper")
    corr, ratio = pitch_rate_tracking(f0, r)
    c = r["setpoint_pitch_rate"]
    print(f"pitch_rate_sine_paper: r = {corr:.6f}, amplitude ratio {ratio:.6f} (acceptance "
          f"r ≥ 0.85, 0.75–1.25); command {c.min():+.2f}..{c.max():+.2f} rad/s")
    assert c.max() == pytest.approx(6.0, abs=0.01)  # the command itself, not the filtered
    pitch = np.degrees(r["pitch"])
    print(f"body angle {pitch.min():.2f}°–{pitch.max():.2f}° (no forward-velocity loop)")
    # The sine's own ±18° about the start: the attitude-based pitch integral holds the
    # mean (with the P law alone it wandered over 24°–79°).
    assert (pitch.min(), pitch.max()) == pytest.approx((33.8, 72.1), abs=0.05)  # docs
    assert corr >= 0.85
    assert 0.75 <= ratio <= 1.25


def test_without_the_command_filter_the_rate_leads_the_command():
    """The P law (Eq. 30, no pitch integral) through G(s) alone drives ω towards ω*/Ĝ,
    46° ahead of a 3 Hz command (docs/control.md): r stays below cos 46° = 0.69."""
    f0, r = preset_run("pitch_rate_sine_paper", "controller.angular_rate.command_filter=none",
                       "controller.angular_rate.integral_pitch=0")
    corr, ratio = pitch_rate_tracking(f0, r)
    print(f"pitch_rate_sine_paper, no set-point filter: r = {corr:.4f}, amplitude ratio "
          f"{ratio:.4f}")
    assert corr < math.cos(math.radians(46))
    assert corr == pytest.approx(0.60, abs=0.005)
