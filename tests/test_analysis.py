"""The linear analysis (flycore.analysis, `flycore analyse`) against hand values and
against nonlinear runs of the same plant."""

from __future__ import annotations

import copy
import itertools
import math

import numpy as np
import pytest
from conftest import preset_run

from flycore import analysis
from flycore.analysis import wingbeat_average
from flycore.cli import main
from flycore.scenario import load

G = 9.81


@pytest.fixture(scope="module")
def hover_model():
    return analysis.linearize(load("hover"))


def test_tilting_the_trimmed_force_gives_g_times_the_tilt(hover_model):
    """At trim the mean aerodynamic force carries the weight, vertically. Turning the body
    turns it: nose-up by θ gives a_x = −g θ; a roll φ about the body's long axis, pitched
    up by β = 45°, tilts it sideways by φ cos β (a_y = −g cos β φ), a yaw ψ about the
    body's dorsal axis by ψ sin β (a_y = +g sin β ψ). 3 %: the trim leaves the horizontal
    force ≈ 2 % of the weight."""
    a, beta = hover_model.A, hover_model.body_angle
    row = {n: i for i, n in enumerate(analysis.STATE_NAMES)}
    got = (a[row["vx"], row["pitch"]], a[row["vy"], row["roll"]], a[row["vy"], row["yaw"]])
    hand = (-G, -G * math.cos(beta), G * math.sin(beta))
    print("a_x/θ, a_y/φ, a_y/ψ:", np.round(got, 3), "hand", np.round(hand, 3))
    np.testing.assert_allclose(got, hand, rtol=0.03)


def test_linear_pitch_mode_matches_a_nonlinear_open_loop_run(hover_model):
    """Acceptance: the model's unstable pitch eigenvalue against the growing oscillation
    fitted to the wingbeat-averaged pitch rate of the free fly, open loop at the trim,
    over 20–170 ms (before the swing leaves the linear range): within 25 % in λ and in
    the growth rate."""
    lin = analysis.pitch_mode(hover_model)
    lin = complex(lin.real, abs(lin.imag))
    t, q = analysis.open_loop_pitch_rate(load("hover"), hover_model.trim)
    keep = (t >= 0.02) & (t <= 0.17)
    fit = analysis.fit_growing_oscillation(t[keep], q[keep])
    print(f"pitch mode: linear {lin.real:+.2f} ± {lin.imag:.2f}i /s, nonlinear run "
          f"{fit.real:+.2f} ± {fit.imag:.2f}i /s; |Δλ|/|λ| = {abs(fit - lin) / abs(lin):.3f}, "
          f"growth rate ratio {fit.real / lin.real:.3f}")
    assert lin.real > 0 and fit.real > 0
    assert abs(fit - lin) / abs(lin) <= 0.25
    assert abs(fit.real / lin.real - 1.0) <= 0.25
    # docs/control.md at its precision: +12.8 ± 34.9i, 13 % in λ, 5 % in growth rate.
    assert (fit.real, fit.imag) == pytest.approx((12.8, 34.9), abs=0.05)
    assert abs(fit - lin) / abs(lin) == pytest.approx(0.13, abs=0.005)
    assert abs(fit.real / lin.real - 1.0) == pytest.approx(0.05, abs=0.005)


def test_analyse_command_prints_modes_and_margins(hover_model, capsys):
    """The printed figures are the model's and consistent by hand: each mode's |λ|, f and
    ζ from its printed real and imaginary parts, the pitch mode's doubling time ln 2 / σ,
    and the minimum damping ratio that of the least damped closed-loop mode."""
    import re

    assert main(["analyse", "hover"]) == 0
    out = capsys.readouterr().out
    assert "phase margin" in out
    modes = re.findall(r"^ +(-?[\d.]+) +([+-][\d.]+)i +\|λ\| +([\d.]+)/s +f +([\d.]+) Hz +"
                       r"ζ +(-?[\d.]+)$", out, flags=re.M)
    assert len(modes) >= 14
    for re_, im, mag, f, zeta in (tuple(map(float, m)) for m in modes):
        assert mag == pytest.approx(math.hypot(re_, im), abs=0.01)
        assert f == pytest.approx(abs(im) / (2 * math.pi), abs=0.01)
        assert zeta == pytest.approx(-re_ / math.hypot(re_, im), abs=1e-3)
    sigma, _, ms = map(float, re.search(
        r"pitch mode \+([\d.]+) ± ([\d.]+)i /s: doubling in (\d+) ms", out).groups())
    assert ms == pytest.approx(1e3 * math.log(2) / sigma, abs=1)
    closed = out.split("closed-loop modes")[1].split("loop margins")[0]
    zetas = [float(z) for z in re.findall(r"ζ +(-?[\d.]+)$", closed, flags=re.M)]
    stated = float(re.search(r"minimum damping ratio ζ = ([\d.]+)", out).group(1))
    assert stated == min(zetas)
    ev = analysis.closed_loop(hover_model, load("hover")).eigenvalues
    ev = ev[np.abs(ev) > 1e-6]
    assert stated == pytest.approx(min(-ev.real / np.abs(ev)), abs=5e-4)


# The P law of Eq. 30 with the gains the `*_paper` presets had before the rate lead
# (docs/control.md, "Damping"): the figures of the P-law analysis are stated for these.
P_LAW = ["controller.angular_rate.derivative_pitch=0", "controller.angular_rate.derivative_yaw=0",
         "controller.angular_rate.derivative_roll=0", "controller.sensing.rate_window=0",
         "controller.angular_rate.gain_yaw=-0.008", "controller.angular_rate.gain_roll=-0.016",
         "controller.angular_rate.integral_yaw=-0.4", "controller.angular_rate.integral_roll=-0.8",
         "controller.lateral_velocity.gain_p=-4", "controller.lateral_velocity.gain_d=-2",
         "controller.lateral_velocity.gain_i=-0.5", "controller.lateral_velocity.axis=roll",
         "controller.angular_rate.integral_pitch=0",
         "controller.angular_rate.pitch_integral=rate",
         "controller.forward_velocity.rate_limit=null"]
P_LAW_FORWARD = ["controller.angular_rate.gain_pitch=0.008",
                 "controller.forward_velocity.gain_p=-8", "controller.forward_velocity.gain_d=-0.2"]


def p_law_overrides(name: str) -> list[str]:
    """The former P-law gains of a `*_paper` preset (forward integral: −300 in hover,
    −100 in the steps; G_p 0.016 in pitch_rate_sine_paper)."""
    if name == "pitch_rate_sine_paper":
        return P_LAW + ["controller.angular_rate.gain_pitch=0.016"]
    return P_LAW + P_LAW_FORWARD + [
        f"controller.forward_velocity.gain_i={-300 if name == 'hover_paper' else -100}"]


def p_law(name: str, *extra: str):
    return load(name, p_law_overrides(name) + list(extra))


def test_rate_tracking_through_g_tends_to_the_inverse_filter_and_the_set_point_filter_undoes_it(
        hover_model):
    """A P law closed through G(s) at high gain drives ω → ω*/Ĝ(jω), Ĝ = G/G(0); hand
    value from Eq. 27's printed coefficients at 3 Hz: 1/Ĝ = 0.910 ∠ +45.7°. With the
    set-point through the same Ĝ (angular_rate.command_filter: paper) ω → ω*. Then the
    docs/control.md figures of the tracking response against the pitch gain."""
    s = 2j * math.pi * 3.0
    g_hat = (1.873 * s + 10.08) / (s * s + 20.5 * s + 134.3) / (10.08 / 134.3)
    high = ["controller.angular_rate.gain_pitch=1.0"]
    raw = analysis.rate_tracking(
        hover_model, p_law("pitch_rate_sine_paper", *high,
            "controller.angular_rate.command_filter=none"), 3.0)
    filtered = analysis.rate_tracking(hover_model, p_law("pitch_rate_sine_paper", *high), 3.0)
    print(f"G_p = 1: T = {abs(raw):.4f} ∠ {math.degrees(np.angle(raw)):+.2f}° (hand 1/Ĝ "
          f"{abs(1 / g_hat):.4f} ∠ {math.degrees(np.angle(1 / g_hat)):+.2f}°); filtered "
          f"{abs(filtered):.4f} ∠ {math.degrees(np.angle(filtered)):+.2f}°")
    assert raw == pytest.approx(1 / g_hat, rel=0.01)
    assert filtered == pytest.approx(1.0, abs=0.01)
    stated = {0.004: (1.26, 56), 0.008: (1.26, 25), 0.012: (1.19, 15), 0.016: (1.14, 11),
              0.024: (1.10, 7)}
    zeta = {}
    for gain, (ratio, phase) in stated.items():
        scenario = p_law("pitch_rate_sine_paper", f"controller.angular_rate.gain_pitch={gain}")
        t = analysis.rate_tracking(hover_model, scenario, 3.0)
        zeta[gain] = analysis.closed_loop(hover_model, scenario).damping().min()
        print(f"G_p = {gain}: |T| {abs(t):.4f}, phase {math.degrees(np.angle(t)):+.2f}°, "
              f"least damping ratio {zeta[gain]:.4f}")
        assert abs(t) == pytest.approx(ratio, abs=0.005)
        assert math.degrees(np.angle(t)) == pytest.approx(phase, abs=0.5)
    assert (zeta[0.016], zeta[0.024]) == pytest.approx((0.092, 0.080), abs=0.0005)
    # A velocity loop's output adds to the scheduled set-point, so the loop is closed
    # around the command: `hover_paper`'s stiff forward loop holds the body against it.
    forward = analysis.rate_tracking(hover_model, load("hover_paper"), 3.0)
    print(f"hover_paper (forward loop on): |T| {abs(forward):.4f}")
    assert abs(forward) == pytest.approx(0.36, abs=0.005)  # docs/control.md


def test_trim_about_forward_flight_predicts_the_steady_body_angle_of_the_forward_step():
    """linearize(forward_speed=v) trims the body angle until the mean forward force
    vanishes. Independent reference: the nonlinear `forward_step` run (ideal sensors),
    settled at 0.309 m/s over its last 0.5 s. 1°: the run flies 3 % faster than the
    trim (the body angle falls by ≈ 0.23° per 0.01 m/s there, docs/control.md) and the
    averaged model leaves out the wings' gyroscopic terms."""
    _, r = preset_run("forward_step")
    speed = analysis.settled_mean(r["t"], r["vx"], 0.5)
    flown = math.degrees(analysis.settled_mean(r["t"], r["pitch"], 0.5))
    model = analysis.linearize(load("hover"), forward_speed=0.3)
    trimmed = math.degrees(model.body_angle)
    print(f"forward flight at 0.3 m/s: trimmed body angle {trimmed:.2f}°, trim "
          f"{np.round(model.trim, 4)}; nonlinear forward_step {flown:.2f}° at {speed:.4f} m/s")
    assert np.abs(model.residual[3:]).max() < 0.01 * G  # the force balance it trimmed to
    assert trimmed == pytest.approx(flown, abs=1.0)


def test_a_turn_about_the_dorsal_axis_turns_the_heading_by_one_over_cos_beta(hover_model):
    """The controller's velocities are resolved in the heading (ZYX yaw). Turning the
    body by ψ about its dorsal axis, pitched up by β = 45°, swings the long axis sideways
    by ψ, whose horizontal projection is cos β long: the heading turns by ψ / cos β;
    a roll about the long axis leaves it (hand values 0 and √2)."""
    row = hover_model.heading_row()
    print("∂heading/∂(roll, pitch, yaw):", row)
    assert row == pytest.approx((0.0, 0.0, 1 / math.cos(math.radians(45))), abs=1e-6)


# docs/control.md, "Sideslip in the haltere estimates": a small yaw kick seeds the lateral
# modes; without the sideslip correction they grow, at a rate the linear model predicts
# once it carries the estimators' rectified ripple (analysis.haltere_feedthrough).
NO_SIDESLIP_CORRECTION = ("controller.sensing.sideslip_roll=0",
                          "controller.sensing.sideslip_yaw=0")


def _kick(start: float) -> str:
    return f"perturbations=[{{axis: yaw, torque: 2e-11, start: {start}, duration: 0.005}}]"


def _growth_rate(f0: float, r: dict, after: float) -> float:
    """Growth rate (1/s) of the wingbeat-averaged heading while 0.005 < |ψ| < 0.1 rad
    (grown out of the kick's transient, still in the linear range)."""
    t = r["t"]
    yaw = np.abs(wingbeat_average(t, r["yaw"], f0))
    keep = (t > after) & (yaw > 0.005) & (yaw < 0.1)
    return float(np.polyfit(t[keep], np.log(yaw[keep]), 1)[0])


def _largest_real(model, scenario) -> complex:
    lam = analysis.closed_loop(model, scenario).eigenvalues
    lam = lam[np.abs(lam) > 1e-6]  # positions, heading and unused integrators: λ = 0
    return complex(lam[np.argmax(lam.real)])


@pytest.fixture(scope="module")
def hover_model_with_feedthrough(hover_model):
    model = copy.deepcopy(hover_model)
    model.feedthrough = analysis.haltere_feedthrough(load("hover_paper"), model)
    return model


def test_the_rectified_sideslip_predicts_how_fast_hover_paper_turns_away(
        hover_model_with_feedthrough):
    """Acceptance-style check of the feedthrough against a nonlinear run: the uncorrected
    `hover_paper` after a 2e-11 N·m yaw kick at 0.5 s. 25 %, as for the pitch mode."""
    model = hover_model_with_feedthrough
    k = model.feedthrough[:, analysis.STATE_NAMES.index("vy")]
    lam = _largest_real(model, p_law("hover_paper", *NO_SIDESLIP_CORRECTION))
    corrected = _largest_real(model, p_law("hover_paper"))
    f0, r = preset_run("hover_paper", _kick(0.5), "duration=1.5", *NO_SIDESLIP_CORRECTION,
                       *p_law_overrides("hover_paper"))
    grown = _growth_rate(f0, r, 0.5)
    print(f"sideslip feedthrough (roll, yaw) {k[0]:+.2f}, {k[2]:+.2f} rad/s per m/s; "
          f"uncorrected hover_paper: linear {lam.real:+.3f} /s, nonlinear {grown:+.3f} /s; "
          f"corrected: largest Re λ {corrected.real:+.3f} /s")
    assert lam.imag == 0 and abs(grown / lam.real - 1.0) <= 0.25
    assert corrected.real < 0
    # docs/control.md at its precision
    assert (k[0], k[2]) == pytest.approx((10.4, -13.1), abs=0.05)
    assert (lam.real, grown) == pytest.approx((4.6, 4.2), abs=0.05)


@pytest.fixture(scope="module")
def forward_model_with_feedthrough():
    model = analysis.linearize(load("forward_step_paper"), forward_speed=0.3)
    model.feedthrough = analysis.haltere_feedthrough(load("forward_step_paper"), model)
    return model


def test_the_rectified_sideslip_predicts_the_forward_step_s_sideways_departure(
        forward_model_with_feedthrough):
    """The same about forward flight at 0.3 m/s: `forward_step_paper` without the
    correction, kicked at 1.0 s in steady flight, departs sideways (docs/control.md: this
    was Fig. 11's failure on the paper chain); with it the slowest real mode decays."""
    model = forward_model_with_feedthrough
    lam = _largest_real(model, p_law("forward_step_paper", *NO_SIDESLIP_CORRECTION))
    corrected = _largest_real(model, p_law("forward_step_paper"))
    f0, r = preset_run("forward_step_paper", _kick(1.0), *NO_SIDESLIP_CORRECTION,
                       *p_law_overrides("forward_step_paper"))
    grown = _growth_rate(f0, r, 1.0)
    k = model.feedthrough[:, analysis.STATE_NAMES.index("vy")]
    print(f"at 0.3 m/s: sideslip feedthrough (roll, yaw) {k[0]:+.2f}, {k[2]:+.2f}; "
          f"uncorrected: linear {lam.real:+.3f} /s, nonlinear {grown:+.3f} /s; corrected: "
          f"{corrected.real:+.3f} /s")
    assert lam.imag == 0 and abs(grown / lam.real - 1.0) <= 0.25
    assert (k[0], k[2]) == pytest.approx((12.9, -16.1), abs=0.05)
    assert (lam.real, grown) == pytest.approx((6.6, 7.5), abs=0.05)
    assert corrected.real == pytest.approx(-0.07, abs=0.005)


def _least_damped(model, name: str) -> complex:
    return _least_damped_of(model, load(name))


def _least_damped_of(model, scenario) -> complex:
    lam = analysis.closed_loop(model, scenario).eigenvalues
    lam = lam[np.abs(lam) > 1e-6]
    worst = lam[np.argmin(-lam.real / np.abs(lam))]
    return complex(worst.real, abs(worst.imag))


def test_linear_figures_of_docs_control_md(hover_model, hover_model_with_feedthrough):
    """docs/control.md, "Linear analysis" and "Damping", at the precision stated there."""
    m = hover_model
    longitudinal = np.sort_complex(m.modes(list(analysis.LONGITUDINAL)))
    lateral = np.sort_complex(m.modes(list(analysis.LATERAL)))
    print("trim", np.round(m.trim, 5), "longitudinal", np.round(longitudinal, 2),
          "lateral", np.round(lateral, 2))
    assert (m.trim[0], m.trim[4]) == pytest.approx((-0.0017, 0.0123), abs=0.00005)
    assert (longitudinal[3].real, longitudinal[3].imag) == pytest.approx((13.5, 30.6), abs=0.05)
    assert (longitudinal[0].real, longitudinal[1].real) == pytest.approx((-37.6, -7.4), abs=0.05)
    assert lateral[-1].real == pytest.approx(32.0, abs=0.05)  # the unstable real mode
    assert abs(lateral[-2]) < 1e-9  # neutral: the heading (turn_invariant)
    assert (lateral[2].real, lateral[2].imag) == pytest.approx((-42.1, 10.2), abs=0.05)
    assert lateral[0].real == pytest.approx(-172, abs=0.5)
    row = {n: i for i, n in enumerate(analysis.STATE_NAMES)}
    tilt = (m.A[row["vx"], row["pitch"]], m.A[row["vy"], row["roll"]], m.A[row["vy"], row["yaw"]])
    assert tilt == pytest.approx((-9.81, -6.94, 6.94), abs=0.005)
    stated = {  # preset: (ζ, decimals, eigenvalue, its decimals)
        "hover": (0.526, 3, -6.16 + 9.97j, 2), "altitude_hold": (0.526, 3, None, 0),
        "lateral_step": (0.526, 3, None, 0), "gust_rejection": (0.526, 3, None, 0),
        "forward_step": (0.526, 3, None, 0), "pitch_rate_sine": (0.526, 3, None, 0),
        "vertical_velocity_step": (0.526, 3, None, 0),
        "hover_paper": (0.538, 3, -171 + 267j, 0),
        "vertical_velocity_step_paper": (0.538, 3, None, 0),
        "forward_step_paper": (0.538, 3, None, 0),
        "hover_halteres": (0.566, 3, -21.6 + 31.4j, 1),
        "pitch_rate_sine_paper": (0.532, 3, -77 + 123j, 0)}
    for name, (zeta, dz, lam, dl) in stated.items():
        # The presets on the halteres as `flycore analyse` models them: with the Coriolis
        # estimators' rectified ripple (haltere_feedthrough).
        coriolis = analysis.uses_coriolis_estimates(load(name))
        got = _least_damped(hover_model_with_feedthrough if coriolis else m, name)
        print(f"{name}: least damped {got:.2f}, ζ {-got.real / abs(got):.4f}")
        assert -got.real / abs(got) == pytest.approx(zeta, abs=0.5 * 10.0**-dz)
        if lam is not None:
            assert (got.real, got.imag) == pytest.approx((lam.real, lam.imag),
                                                         abs=0.5 * 10.0**-dl)
    # hover_halteres without its sideslip correction: a real lateral mode grows.
    uncorrected = analysis.closed_loop(hover_model_with_feedthrough, load(
        "hover_halteres", list(NO_SIDESLIP_CORRECTION))).eigenvalues
    assert uncorrected.real.max() == pytest.approx(4.19, abs=0.005)
    # The shared gains were chosen about hover and 0.3 m/s forward flight together.
    forward = analysis.linearize(load("forward_step"), forward_speed=0.3)
    got = _least_damped(forward, "forward_step")
    print(f"forward_step about 0.3 m/s: least damped {got:.2f}, ζ {-got.real / abs(got):.4f}")
    assert -got.real / abs(got) == pytest.approx(0.532, abs=0.0005)


def test_a_turn_about_the_vertical_leaves_the_model_unchanged(hover_model):
    """docs/control.md, "A turn about the vertical": a body pitched up by β sees the
    vertical as sin β of its roll axis and cos β of its dorsal axis (hand value), and
    turn_invariant changes only the attitude columns, along that turn, until a turn at a
    fixed world velocity equals a sideslip of −U per rad."""
    rng = np.random.default_rng(1)
    m = rng.standard_normal((3, 14))
    for beta, speed in ((math.radians(30), 0.3), (math.radians(45), 0.0)):
        h = np.array([math.sin(beta), 0.0, math.cos(beta)])
        out = analysis.turn_invariant(m, beta, speed)
        change = out - m
        assert np.abs(out[:, 6:9] @ h + speed * out[:, 1]).max() < 1e-12
        assert np.abs(np.delete(change, [6, 7, 8], axis=1)).max() == 0.0
        assert np.abs(np.cross(change[:, 6:9], h)).max() < 1e-12  # along h: the least change
    # the hovering model: a turn neither accelerates nor torques the body
    h = np.array([math.sqrt(0.5), 0.0, math.sqrt(0.5)])
    assert np.abs(hover_model.A[:6, 6:9] @ h).max() < 1e-9


def test_drift_of_a_pitch_rate_bias_with_and_without_the_forward_integral(hover_model):
    """docs/control.md: a −0.7 rad/s pitch-rate bias (the Eq. 22 estimate's) moves
    `hover_paper` 3.3 mm over 2 s on the linear model with its forward integral gain
    −300, and 49 mm with the hover preset's −2."""
    bias = (0.0, -0.7, 0.0)
    paper = analysis.bias_drift(hover_model, p_law("hover_paper"), bias)
    weak = analysis.bias_drift(hover_model, p_law(
        "hover_paper", "controller.forward_velocity.gain_i=-2"), bias)
    steps = analysis.bias_drift(hover_model, p_law(
        "hover_paper", "controller.forward_velocity.gain_i=-100"), bias)
    print(f"drift over 2 s: gain_i −300 {paper * 1e3:.2f} mm, −100 {steps * 1e3:.2f} mm, "
          f"−2 {weak * 1e3:.1f} mm")
    assert paper * 1e3 == pytest.approx(3.3, abs=0.05)
    assert steps * 1e3 == pytest.approx(7.0, abs=0.05)
    assert weak * 1e3 == pytest.approx(49, abs=0.5)


def test_analyse_about_forward_flight_includes_the_estimators_feedthrough(
        forward_model_with_feedthrough, monkeypatch, capsys):
    """`flycore analyse SCENARIO --forward-speed V` linearises about V and, for a rate loop
    on the Coriolis estimates, measures their feedthrough (both replaced here by the
    fixture's, which the other tests check)."""
    asked = {}

    def linearize(scenario, forward_speed=0.0):
        asked["speed"] = forward_speed
        return copy.deepcopy(forward_model_with_feedthrough)

    monkeypatch.setattr(analysis, "linearize", linearize)
    monkeypatch.setattr(analysis, "haltere_feedthrough",
                        lambda scenario, lp: forward_model_with_feedthrough.feedthrough)
    assert main(["analyse", "forward_step_paper", "--forward-speed", "0.3"]) == 0
    out = capsys.readouterr().out
    assert asked["speed"] == 0.3
    assert "about forward flight at 0.3 m/s" in out
    assert "roll +12.9, yaw -16.1 rad/s per m/s of sideslip" in out
    assert "minimum damping ratio ζ = 0.539" in out  # docs/control.md
    assert analysis.uses_coriolis_estimates(load("forward_step_paper"))
    assert not analysis.uses_coriolis_estimates(load("forward_step"))  # ideal rates


def _mode_near(model, scenario, frequency: float) -> complex:
    """The closed-loop mode (upper half plane) nearest ``frequency`` rad/s in |Im λ|."""
    lam = analysis.closed_loop(model, scenario).eigenvalues
    lam = lam[lam.imag > 0]
    return complex(lam[np.argmin(np.abs(lam.imag - frequency))])


def test_why_the_paper_chain_stays_lightly_damped(hover_model_with_feedthrough):
    """docs/control.md, "Damping": the phase the P pitch law has at its crossover, the
    best ζ over a grid of the longitudinal gains, and the 2 Hz velocity-loop mode against
    the forward integral gain."""
    model = hover_model_with_feedthrough
    worst = _least_damped_of(model, p_law("hover_paper"))
    print(f"P law: least damped {worst:.3f}, ζ {-worst.real / abs(worst):.4f}")
    assert -worst.real / abs(worst) == pytest.approx(0.070, abs=0.0005)
    assert (worst.real, worst.imag) == pytest.approx((-5.3, 74.4), abs=0.05)
    s = 74.5j
    g_hat = (1.873 * s + 10.08) / (s * s + 20.5 * s + 134.3)  # Eq. 27 (DC gain: no phase)
    margins = analysis.loop_margins(model, p_law("hover_paper"), 0)  # stroke_mean
    print(f"Ĝ(74.5 rad/s) phase {math.degrees(np.angle(g_hat)):+.2f}°; pitch loop: "
          f"crossover {margins['crossover']:.2f} rad/s, phase margin "
          f"{margins['phase_margin']:.2f}°")
    assert math.degrees(np.angle(g_hat)) == pytest.approx(-78.4, abs=0.05)
    assert margins["crossover"] == pytest.approx(74.5, abs=0.05)
    assert margins["phase_margin"] == pytest.approx(7.9, abs=0.05)
    scenario = p_law("hover_paper")
    c = scenario.controller
    best = (-math.inf, None)
    for gains in itertools.product((0.004, 0.008, 0.016, 0.032), (-0.2, -1.0, -5.0),
                                   (-2.0, -8.0, -30.0), (-30.0, -100.0, -300.0)):
        (c.angular_rate.gain_pitch, c.forward_velocity.gain_d, c.forward_velocity.gain_p,
         c.forward_velocity.gain_i) = gains
        best = max(best, (analysis.closed_loop(model, scenario).damping().min(), gains))
    print(f"best least damping ratio over the grid {best[0]:.4f} at {best[1]}")
    assert best[0] == pytest.approx(0.078, abs=0.0005)
    assert best[1] == (0.008, -0.2, -2.0, -100.0)
    stated_modes = {-300: (-1.25, 2, 14.2, 0.088, 3), -100: (-3.1, 1, 11.2, 0.27, 2)}
    for gain_i, (re, d_re, im, zeta, d_zeta) in stated_modes.items():
        got = _mode_near(model, p_law(
            "hover_paper", f"controller.forward_velocity.gain_i={gain_i}"), im)
        print(f"forward integral {gain_i}: 2 Hz mode {got:.3f}, ζ {-got.real / abs(got):.4f}")
        assert got.real == pytest.approx(re, abs=0.5 * 10.0**-d_re)
        assert got.imag == pytest.approx(im, abs=0.05)
        assert -got.real / abs(got) == pytest.approx(zeta, abs=0.5 * 10.0**-d_zeta)


def test_the_rate_derivative_is_modelled_as_its_lead_filter(hover_model):
    """angular_rate.derivative_pitch in the linear model: the rate law from the body's
    pitch rate to ⟨φ⟩ (ideal rates through Plant.smoothed's 1/(τs + 1), no velocity loop)
    is −[G_p + G_d jω/(τ_d jω + 1)]/(τ jω + 1); hand values at 10, 75 and 300 rad/s."""
    g_p, g_d, tau_d, tau = 0.01, 1e-4, 0.002, 0.005
    scenario = load("hover", ["controller.sensing.rates=ideal",
                              f"controller.sensing.time_constant={tau}",
                              "controller.forward_velocity.enabled=false",
                              f"controller.angular_rate.gain_pitch={g_p}",
                              "controller.angular_rate.integral_pitch=0",
                              f"controller.angular_rate.derivative_pitch={g_d}",
                              f"controller.angular_rate.derivative_time_constant={tau_d}"])
    loop = analysis._Loop(hover_model, scenario)
    states = [loop.i_rate + loop.nf, loop.i_lead + 1]  # pitch filter, pitch lead state
    eye = np.eye(loop.n)
    a = np.array([[loop.derivative(eye[j])[0][i] for j in states] for i in states])
    c = np.array([loop.commands(eye[j])[0][0] for j in states])
    b = np.array([loop.derivative(eye[4])[0][i] for i in states])  # from the pitch rate
    d = loop.commands(eye[4])[0][0]
    for w in (10.0, 75.0, 300.0):
        s = 1j * w
        got = c @ np.linalg.solve(s * np.eye(2) - a, b) + d
        hand = -(g_p + g_d * s / (tau_d * s + 1)) / (tau * s + 1)
        print(f"{w} rad/s: model {got:.6f}, hand {hand:.6f}")
        assert got == pytest.approx(hand, rel=1e-9)


def test_the_rate_lead_restores_phase_at_the_pitch_crossover(hover_model_with_feedthrough):
    """docs/control.md, "Damping": with the derivative (lead) terms and the presets'
    gains `hover_paper`'s pitch loop crosses over at 140.3 rad/s with a 29.7° phase margin
    (the P law: 7.9°), the bias drift is 0.5 mm over 2 s, and Fig. 10's linear tracking
    at 3 Hz (`pitch_rate_sine_paper`, pitch integral on the attitude) is 0.80 ∠ −1.1°."""
    model = hover_model_with_feedthrough
    margins = analysis.loop_margins(model, load("hover_paper"), 0)
    drift = analysis.bias_drift(model, load("hover_paper"), (0.0, -0.7, 0.0))
    t = analysis.rate_tracking(model, load("pitch_rate_sine_paper"), 3.0)
    print(f"lead: crossover {margins['crossover']:.2f} rad/s, phase margin "
          f"{margins['phase_margin']:.2f}°; drift {drift * 1e3:.2f} mm; tracking "
          f"{abs(t):.3f} ∠ {math.degrees(np.angle(t)):+.2f}°")
    assert margins["crossover"] == pytest.approx(140.3, abs=0.05)
    assert margins["phase_margin"] == pytest.approx(29.7, abs=0.05)
    assert drift * 1e3 == pytest.approx(0.5, abs=0.05)
    assert abs(t) == pytest.approx(0.80, abs=0.005)
    assert math.degrees(np.angle(t)) == pytest.approx(-1.1, abs=0.05)


def test_forward_step_paper_modes_about_forward_flight(forward_model_with_feedthrough):
    """docs/control.md, "Damping": about 0.3 m/s every mode of `forward_step_paper` decays
    (the slowest real one at −0.10 /s) and the least-damped oscillation is at ζ = 0.539."""
    lam = analysis.closed_loop(forward_model_with_feedthrough,
                               load("forward_step_paper")).eigenvalues
    lam = lam[np.abs(lam) > 1e-6]
    real = lam[np.argmax(lam.real)]
    oscillating = lam[np.abs(lam.imag) > 1e-6]
    zeta = (-oscillating.real / np.abs(oscillating)).min()
    print(f"forward_step_paper at 0.3 m/s: largest real {real:.3f}, least ζ oscillating "
          f"{zeta:.4f}")
    assert real.imag == 0 and real.real == pytest.approx(-0.10, abs=0.005)
    assert zeta == pytest.approx(0.539, abs=0.0005)
