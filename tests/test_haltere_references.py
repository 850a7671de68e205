"""The haltere block against references that share nothing with flycore.halteres: G(s)'s
step response in closed form from the paper's printed coefficients, the settled
estimates at the precision docs/sensors.md states, and — in the closed loop — the
body-frame rates the halteres are handed when the body is pitched."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_halteres import run

from flycore.halteres import HaltereParams, Halteres
from flycore.scenario import load
from flycore.simulation import Simulation

# Eq. 27 as printed: G(s) = (1.873 s + 10.08) / (s² + 20.5 s + 134.3).
B1, B0, A1, A0 = 1.873, 10.08, 20.5, 134.3


def g_step(t: np.ndarray, normalised: bool = True) -> np.ndarray:
    """Unit-step response of G(s) (÷ G(0) when normalised), by hand: with poles
    −σ ± iω_d (σ = A1/2, ω_d = √(A0 − σ²)) and y(0) = 0, y'(0⁺) = K·B1,
    y(t) = y(∞) (1 − e^(−σt) [cos ω_d t + (σ − K·B1)/ω_d · sin ω_d t]), K = A0/B0."""
    sigma = A1 / 2
    omega_d = math.sqrt(A0 - sigma**2)
    k = A0 / B0
    y = 1 - np.exp(-sigma * t) * (np.cos(omega_d * t)
                                  + (sigma - k * B1) / omega_d * np.sin(omega_d * t))
    return y if normalised else y * B0 / A0


def test_the_papers_poles_follow_from_its_printed_denominator():
    # The paper quotes −10.26 ± 5.41i; s² + 20.5 s + 134.3 has −10.25 ± 5.407i (a rounding
    # slip in the paper's real part). The closed form above uses the polynomial.
    poles = np.roots([1.0, A1, A0])
    np.testing.assert_allclose(sorted(poles.imag), [-5.41, 5.41], atol=0.005)
    np.testing.assert_allclose(poles.real, -10.26, atol=0.015)


@pytest.mark.parametrize("normalised", [True, False], ids=["dc-normalised", "paper-units"])
def test_filter_step_response_equals_the_closed_form(normalised):
    """The ideal sensor through G(s): ZOH discretisation is exact for a step that starts
    on a sample, so each output equals the continuous response one sample later."""
    amp, k_step = 3.0, 37
    h = Halteres(HaltereParams(ideal=True, ideal_filter=True, normalize_dc=normalised))
    dt = 1.0 / h.params.rate
    t, est, _, _ = run(h, lambda t: np.array([0.0, 0.0, amp]) if t >= k_step * dt - 1e-12
                       else np.zeros(3), 0.8)
    after = np.arange(len(t)) >= k_step
    expected = amp * g_step((np.arange(after.sum()) + 1) * dt, normalised)
    err = np.abs(est[after, 2] - expected).max() / amp
    final = est[-1, 2] / amp
    print(f"max |est − closed form| / Ω = {err:.2e}; at 0.8 s {final:.6f} "
          f"(G(0) {'÷ G(0) = 1' if normalised else f'= {B0 / A0:.6f}'})")
    assert err < 1e-9
    assert np.all(est[~after] == 0.0)
    assert final == pytest.approx(1.0 if normalised else 10.08 / 134.3, rel=1e-3)


@pytest.mark.parametrize("axis", [0, 1, 2], ids=["roll", "pitch", "yaw"])
def test_coriolis_estimate_step_follows_the_closed_form_within_2_1_percent(axis):
    """docs/sensors.md: "the filtered step response matches G(s)'s within 2.1 %" — here
    against the closed form (the estimator's 4 ms window accounts for the difference;
    scipy's `signal.step` on a time grid that starts half a sample after the step reads
    0.2 % less)."""
    amp, t_step = 4.0, 0.02005  # rad/s; mid-sample, after the window has filled
    om = np.zeros(3)
    om[axis] = -amp if axis == 1 else amp  # pitch: ω_y < 0 is nose-up, pitch_rate +amp
    h = Halteres()
    t, est, _, _ = run(h, lambda t: om if t >= t_step else np.zeros(3), 0.6)
    after = t >= t_step
    err = np.abs(est[after, axis] - amp * g_step(t[after] - t_step)).max() / amp
    print(f"axis {axis}: max |est − Ω·step| / Ω = {err:.4f}")
    assert err < 0.021


ROTATIONS = [np.array(v) for v in (
    [1.0, 0, 0], [-10.0, 0, 0], [0, 1.0, 0], [0, -10.0, 0], [0, 0, 1.0], [0, 0, -10.0],
    [2.0, 0.0, -8.0], [0.0, 3.0, 1.0], [1.0, -10.0, 4.0], [-6.0, 5.0, 7.0])]


@pytest.mark.parametrize("method", ["lstsq", "eq22"])
def test_constant_rotations_are_estimated_within_0_011_percent_after_1_s(method):
    """docs/sensors.md: every axis and combinations, 1–10 rad/s, error relative to the
    largest rate. G(s)'s own residual at 1 s is e^(−10.25) ≈ 4e-5 of the step."""
    worst = 0.0
    for om in ROTATIONS:
        h = Halteres(HaltereParams(pitch_method=method))
        t, est, _, true = run(h, lambda t, om=om: om, 1.0)
        mean = est[t >= 0.98].mean(axis=0)  # four wingbeats
        worst = max(worst, np.abs(mean - true[-1]).max() / np.abs(true[-1]).max())
    print(f"{method}: worst settled error {worst * 100:.4f} % of the largest rate")
    assert worst < 1.15e-4  # 0.011 % at its two figures


def test_closed_loop_hands_the_halteres_body_frame_rates_when_the_body_is_pitched():
    """With the body pitched 47.5° and imposed body-frame rates, the world-frame angular
    velocity mixes roll and yaw; the halteres (ideal, unfiltered: output = input) must see
    the body-frame rates themselves."""
    rates = {"roll_rate": 2.0, "pitch_rate": -1.5, "yaw_rate": 5.0}
    sim = Simulation(load("hover", controller=None, duration=0.02, halteres={"ideal": True},
                          body_motion={"kind": "prescribed", **rates}))
    sim.run()
    r = sim.recorder.as_dict()
    assert abs(np.degrees(r["pitch"][0]) - 45.0) < 1e-9  # hover starts at 45°
    for name, value in rates.items():
        got = r[f"haltere_{name}"][1:]
        print(f"{name}: imposed {value:+.1f}, halteres {got.min():+.12f}…{got.max():+.12f}")
        np.testing.assert_allclose(got, value, atol=1e-9)


def test_dc_normalised_filter_is_3_db_down_at_5_3_hz():
    """docs/control.md: G(s)/G(0) has its −3 dB point at 5.30 Hz (|G(iω)/G(0)|² = ½ is a
    quadratic in ω², solved by hand) and its poles at |s| = √134.3 = 11.6 rad/s."""
    g0 = B0 / A0
    # (B0² + B1² x) = ½ g0² ((A0 − x)² + A1² x), x = ω²
    x = max(np.roots([0.5 * g0**2, 0.5 * g0**2 * (A1**2 - 2 * A0) - B1**2,
                      0.5 * g0**2 * A0**2 - B0**2]).real)
    f3 = math.sqrt(x) / (2 * math.pi)
    h = Halteres(HaltereParams(ideal=True, ideal_filter=True))
    t, est, _, _ = run(h, lambda t: np.array([math.sin(2 * math.pi * f3 * t), 0.0, 0.0]),
                       2.0)
    late = t >= 2.0 - 2 / f3  # two whole periods after the transient (e^(−10.25·1.6))
    gain = math.sqrt(2 * np.mean(est[late, 0] ** 2))
    print(f"f(−3 dB) = {f3:.4f} Hz; measured gain there {gain:.5f} (1/√2 = {2**-0.5:.5f})")
    assert f3 == pytest.approx(5.30, abs=0.005)
    assert gain == pytest.approx(2**-0.5, rel=1e-3)
    assert math.sqrt(A0) == pytest.approx(11.6, abs=0.05)


def test_default_knob_mass_and_stalk_are_calliphoras_scaled_to_drosophila():
    """docs/sensors.md: m = 32 ng, d = 0.21 mm — Calliphora's 5.89 µg and 1.2 mm
    (willdickson/haltere-forces) scaled isometrically by body length, 3/17."""
    p = HaltereParams()
    assert p.knob_mass * 1e12 == pytest.approx(32, abs=0.5)
    assert p.stalk_length * 1e3 == pytest.approx(0.21, abs=0.005)
    assert p.knob_mass == pytest.approx(5.89e-9 * (3 / 17) ** 3, rel=1e-12)
