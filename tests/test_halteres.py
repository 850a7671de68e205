"""Tests of the haltere model (paper §II.C.2, Eqs. 17–27)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError
from scipy import signal

from flycore.halteres import (
    HaltereParams,
    Halteres,
    haltere_angle,
    lateral_coriolis_forces,
    response_filter,
)

F0 = 200.0  # Hz, wingbeat (paper §II.C.2 reference value)


def named(omega_flu: np.ndarray) -> np.ndarray:
    """FLU ω → (roll_rate, pitch_rate, yaw_rate) = (ω_x, −ω_y, ω_z) (docs/conventions.md)."""
    return np.array([omega_flu[0], -omega_flu[1], omega_flu[2]])


def run(
    h: Halteres, omega_of_t, t_end: float, freq_of_t=lambda t: F0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Step ``h`` at its rate with a phase integrated from f(t); returns t, est, raw, true."""
    dt = 1.0 / h.params.rate
    n = int(round(t_end / dt))
    t = np.arange(n) * dt
    est, raw, true = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    phase = 0.0
    for i in range(n):
        om = np.asarray(omega_of_t(t[i]), dtype=float)
        f = freq_of_t(t[i])
        est[i] = h.step(t[i], om, phase, f)
        raw[i] = h.raw_estimate
        true[i] = named(om)
        phase += f * dt  # continuous phase across frequency changes
    return t, est, raw, true


def eq20_21(om: np.ndarray, psi: float, psi_dot: float, m: float, d: float, th: float):
    """Eqs. 20–21 as printed; ``om`` in the paper frame (pitch, yaw, roll)."""
    wx, wy, wz = om
    c, s = math.cos(psi), math.sin(psi)
    f_l = -2 * m * psi_dot * d * (wx * math.cos(th) * c - wy * s + wz * math.sin(th) * c)
    f_r = -2 * m * psi_dot * d * (wx * math.cos(th) * c + wy * s - wz * math.sin(th) * c)
    return f_l, f_r


def test_eq17_lateral_force_equals_eq20_21():
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(500):
        om = rng.uniform(-10, 10, 3)
        psi, psi_dot = rng.uniform(-math.pi / 2, math.pi / 2), rng.uniform(-1e4, 1e4)
        m, d, th = rng.uniform(3e-11, 1.9e-9), rng.uniform(2e-4, 3.4e-4), rng.uniform(0, 1.2)
        got = lateral_coriolis_forces(om, psi, psi_dot, m, d, th)
        ref = eq20_21(om, psi, psi_dot, m, d, th)
        scale = 2 * m * abs(psi_dot) * d * np.abs(om).sum()
        worst = max(worst, np.abs(np.subtract(got, ref)).max() / scale)
    # The block's scalar twin, driven through step() with FLU input.
    h = Halteres()
    p = h.params
    for i in range(200):
        om_flu = rng.uniform(-10, 10, 3)
        phase = rng.uniform(0, 1)
        h.step(i / p.rate, om_flu, phase, F0)
        psi, psi_dot = haltere_angle(phase, F0, p.amplitude)
        om_paper = om_flu[[1, 2, 0]]
        ref = eq20_21(om_paper, psi, psi_dot, p.knob_mass, p.stalk_length, p.tilt)
        scale = 2 * p.knob_mass * abs(psi_dot) * p.stalk_length * np.abs(om_flu).sum() + 1e-30
        worst = max(worst, np.abs(np.subtract((h.F_L, h.F_R), ref)).max() / scale)
    print(f"max |Eq.17 lateral − Eqs.20–21| / (2mψ̇d·Σ|ω|) = {worst:.2e}")
    assert worst < 1e-12


CASES = {
    "roll": [5.0, 0.0, 0.0],
    "pitch": [0.0, -5.0, 0.0],  # ω_y < 0: nose-up, pitch_rate = +5
    "yaw": [0.0, 0.0, 5.0],
    "roll+yaw": [2.0, 0.0, -8.0],
    "pitch+yaw": [0.0, 3.0, 1.0],
    "all": [1.0, -10.0, 4.0],
}


@pytest.mark.parametrize("method", ["lstsq", "eq22"])
@pytest.mark.parametrize("case", list(CASES))
def test_constant_rotation_settles_within_5_percent(case, method):
    om = np.array(CASES[case])
    h = Halteres(HaltereParams(pitch_method=method))
    # G settles in ~0.5 s (poles −10.25 ± 5.41i; unit-step residual 0.15 % at 0.6 s); average
    # over 4 wingbeats after that.
    t, est, raw, true = run(h, lambda t: om, 0.62)
    mean = est[t >= 0.6].mean(axis=0)
    err = (mean - true[-1]) / np.abs(true[-1]).max()  # relative to the largest rate
    print(f"{case:10s} {method}: true {true[-1]}, est {mean.round(4)}, err/|ω|max {err.round(5)}")
    assert np.all(np.abs(err) < 0.05)
    assert np.abs(raw[t >= 0.01] - true[t >= 0.01]).max() < 1e-9  # Eqs. 22–26 exact here


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_step_response_matches_G(axis):
    """Step in one true rate vs the DC-normalised G(s) step response (scipy, continuous).

    Tolerance: the filtered error is G applied to the estimator's transient e(t) (raw − ideal
    step, incl. the ≤ 1-sample alignment), so |error| ≤ max|g|·∫|e| dt with g the impulse
    response of G/G(0) (max |g| = g(0+) = 1.873/G(0) ≈ 25 s⁻¹). The linear fit over δt = 4 ms
    gives ∫|e| ≈ 0.3 δt·Ω, i.e. a bound of ≈ 3 % of the step; we assert that bound (computed)
    and a fixed 3 %.
    """
    amp, t_s = 4.0, 0.02005  # rad/s; step mid-sample, after the window has filled
    om = np.zeros(3)
    om[axis] = amp if axis != 1 else -amp  # pitch: nose-up
    h = Halteres()
    dt = 1.0 / h.params.rate
    t, est, raw, true = run(h, lambda t: om if t >= t_s else np.zeros(3), 0.6)
    j = axis  # named index equals the FLU index
    after = t >= t_s
    _, y_ref = signal.step(signal.lti(*response_filter(True)), T=t[after] - t_s)
    err = np.abs(est[after, j] - amp * y_ref).max() / amp
    e_int = (np.abs(raw[after, j] - amp).sum() * dt + amp * dt) / amp  # ∫|e| dt / Ω (s)
    _, g = signal.impulse(signal.lti(*response_filter(True)), T=np.linspace(0, 0.5, 5001))
    bound = np.abs(g).max() * e_int
    cross = np.abs(np.delete(est[after], j, axis=1)).max() / amp
    print(
        f"axis {j}: max |est − Ω·step_G| / Ω = {err:.4f} (bound {bound:.4f}); "
        f"∫|raw − Ω| / Ω = {e_int * 1e3:.2f} ms; cross-talk {cross:.4f}"
    )
    assert err <= bound + 1e-9
    assert err < 0.03
    assert cross < 0.05  # transient coupling of the 4-unknown fit while ω changes in-window


@pytest.mark.parametrize("method", ["lstsq", "eq22"])
def test_raw_pitch_finite_at_stroke_reversal(method):
    h = Halteres(HaltereParams(pitch_method=method))
    om = np.array([1.0, -3.0, 2.0])
    # f = 250 Hz at 10 kHz puts samples exactly on the reversals (phase 0.25, 0.75).
    t, est, raw, true = run(h, lambda t: om, 0.05, freq_of_t=lambda t: 250.0)
    # ...and the wings stopped (ψ̇ ≡ 0: Eq. 22 is 0/0 everywhere): estimates are held.
    t2, est2, raw2, _ = run(h, lambda t: om, 0.01, freq_of_t=lambda t: 0.0)
    allraw = np.vstack((raw, raw2))
    print(
        f"{method}: all finite {np.isfinite(allraw).all()}, "
        f"max |raw pitch − true| = {np.abs(raw[t >= 0.01, 1] - 3.0).max():.2e} (beating), "
        f"{np.abs(raw2[:, 1] - 3.0).max():.2e} (stopped, held)"
    )
    assert np.isfinite(allraw).all() and np.isfinite(est2).all()
    assert np.abs(raw[t >= 0.01, 1] - 3.0).max() < 1e-9
    assert np.abs(raw2[:, 1] - 3.0).max() < 1e-8  # round-off while the window empties


def test_ideal_sensor():
    om = np.array([0.5, -2.0, 1.5])
    h = Halteres(HaltereParams(ideal=True))
    t, est, raw, true = run(h, lambda t: om, 0.01)
    print("ideal: est", est[-1], "true", true[-1])
    np.testing.assert_array_equal(est, true)
    hf = Halteres(HaltereParams(ideal=True, ideal_filter=True))
    t, est_f, _, _ = run(hf, lambda t: om, 0.62)
    hc = Halteres()
    _, est_c, _, _ = run(hc, lambda t: om, 0.62)
    print("ideal+filter settled", est_f[-1], "vs Coriolis estimator", est_c[-1])
    np.testing.assert_allclose(est_f[-1], true[-1], rtol=5e-3)
    np.testing.assert_allclose(est_f[-200:].mean(0), est_c[-200:].mean(0), rtol=5e-3)


def test_frequency_change_mid_run():
    om = np.array([-2.0, 4.0, 6.0])

    def freq(t):  # step 200 → 150 Hz at 0.2 s, then ramp to 240 Hz by 0.5 s
        return F0 if t < 0.2 else 150.0 + 300.0 * max(0.0, t - 0.3)

    h = Halteres()
    t, est, raw, true = run(h, lambda t: om, 0.62, freq_of_t=freq)
    raw_err = np.abs(raw[t >= 0.01] - true[t >= 0.01]).max()
    err = (est[t >= 0.6].mean(0) - true[-1]) / np.abs(true[-1]).max()
    print(f"frequency change: max raw error {raw_err:.2e} rad/s, settled err {err.round(5)}")
    assert raw_err < 1e-9
    assert np.all(np.abs(err) < 0.05)


def test_state_dict_roundtrip():
    rng = np.random.default_rng(1)
    omegas = rng.uniform(-5, 5, (400, 3))
    a = Halteres()
    dt = 1.0 / a.params.rate
    for i in range(200):
        a.step(i * dt, omegas[i], F0 * i * dt, F0)
    snap = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in a.state_dict().items()}
    b = Halteres()
    b.load_state_dict(snap)
    for i in range(200, 400):
        ya = a.step(i * dt, omegas[i], F0 * i * dt, F0)
        yb = b.step(i * dt, omegas[i], F0 * i * dt, F0)
        np.testing.assert_array_equal(ya, yb)
    print("state_dict: 200 steps after restore identical")
    with pytest.raises(ValueError):
        Halteres(HaltereParams(window=6e-3)).load_state_dict(snap)


def test_params_validated():
    with pytest.raises(ValidationError):
        HaltereParams(window=5e-3)  # δt/N = 2.5 samples at 10 kHz: not a whole lag
    with pytest.raises(ValidationError):
        HaltereParams(knob_mass=-1.0)
    with pytest.raises(ValidationError):
        HaltereParams(bogus=1)
    p = HaltereParams()
    print(f"defaults: stride {p.stride} samples, m {p.knob_mass:.3g} kg, d {p.stalk_length:.3g} m")
    assert p.stride == 2
