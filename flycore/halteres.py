"""Haltere sensory model: body rates from the Coriolis forces on the halteres (paper §II.C.2).

Pipeline, one call of :meth:`Halteres.step` per block sample (rate ``params.rate``):

1. Kinematics. Each haltere beats in its stroke plane with angle
   ``ψ = A sin(2π·phase + δ + π)``, antiphase (§II.C.2) with the fundamental of the wing
   stroke, ``φ₁ ∝ sin(2π·phase + δ)``, where ``phase`` (cycles, continuous) and ``f`` (Hz)
   are the wingbeat phase and frequency given each call and ``δ`` (rad) is the phase of the
   baseline stroke's fundamental (:func:`stroke_fundamental_phase`; −81.2° for the default
   kinematics, whose stroke is ≈ −cos); ``ψ̇ = 2π f A cos(2π·phase + δ + π)``.
2. Forces. ``F = −2m (ω × v)`` (Eq. 17) with the knob velocities of Eqs. 18–19; the lateral
   components ``F_L, F_R`` are the components along the normal of each haltere's stroke
   plane, ``n_L = (−sin θ, 0, cos θ)``, ``n_R = (sin θ, 0, cos θ)`` (paper frame) — the
   orientation for which Eq. 17 reproduces Eqs. 20–21 exactly (checked in the tests).
3. Estimation. Pitch from the sum ``F_L + F_R`` (Eq. 22); yaw and roll from the difference
   ``F_L − F_R`` (Eq. 23) by the lagged least-squares fit of Eqs. 24–26 (window ``δt``,
   ``N + 1`` samples, polynomials of order ``k``, estimate at the newest sample ``t0``).
   Eq. 22 divides by ``ψ̇ cos ψ``, which vanishes at every stroke reversal (and, for
   ``A = 90°``, doubly so). ``pitch_method="eq22"`` (default) evaluates Eq. 22 pointwise and
   holds the last good value while ``|ψ̇ cos ψ| < eq22_guard · 2π f A``. With
   ``pitch_method="lstsq"`` the pitch rate is fitted from Eq. 22 in its multiplied-out form
   ``F_L + F_R = −4 m d ψ̇ cos θ cos ψ · ω_x`` over the same lagged window as yaw and roll,
   so it never divides by ~0 and equals Eq. 22 wherever Eq. 22 is defined and the rate is
   constant — but it weights each sample by ``(ψ̇ cos ψ)²``, which beats at twice the
   wingbeat, and so rectifies the body's wingbeat ripple into a pitch-rate bias (≈ −3.8
   rad/s hovering, against ≈ −0.7 rad/s for Eq. 22: docs/control.md).
   Either fit holds its last value while its normal matrix is near singular (wings stopped,
   buffer not yet filled): see ``fit_guard``.
4. Response filter ``G(s)`` (Eq. 27) on each of the three estimates, ZOH-discretised at the
   block rate and stepped as a 2-state system per axis.

Units and frames. Inputs and outputs are SI, body frame FLU (``docs/conventions.md``). The
paper names the pitch, yaw and roll axes its x, y, z; we take paper x = FLU +y (left),
paper y = FLU +z (dorsal), paper z = FLU +x (forward), which is right-handed, so
``ω_paper = (ω_y, ω_z, ω_x)`` of FLU. The conversion happens only in :meth:`Halteres.step`;
everything in between is in the paper frame. (With this mapping the "left" stalk of Eq. 18
points to paper −x at ``ψ = 0``, i.e. to the fly's right; that only relabels the two
halteres — Eqs. 22–23 invert Eqs. 20–21 exactly either way.)

DC gain. ``G(0) = 10.08/134.3 ≈ 0.075``: the paper's filter turns 1 rad/s into 0.075 units.
Controllers compare the estimates with set-points in rad/s, so by default
(``normalize_dc=True``) the filter is divided by ``G(0)`` and the settled estimates are in
rad/s; the dynamics (poles −10.25 ± 5.41i, zero −5.38) are unchanged. With
``normalize_dc=False`` the output is the paper's ``G(s)`` applied to rad/s.

The estimate does not depend on ``m`` and ``d`` (they cancel in Eqs. 22–23); the forces do.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numba import njit
from pydantic import BaseModel, ConfigDict, Field, model_validator
from scipy import signal

# Eq. 27: G(s) = (1.873 s + 10.08) / (s² + 20.5 s + 134.3), fitted to Drosophila
# haltere-mediated responses (paper ref. 51).
G_NUM: tuple[float, float] = (1.873, 10.08)
G_DEN: tuple[float, float, float] = (1.0, 20.5, 134.3)
G_DC: float = G_NUM[1] / G_DEN[2]  # ≈ 0.0751


class HaltereParams(BaseModel):
    """Parameters of the haltere block (SI units, angles in rad).

    Attributes
    ----------
    knob_mass : float
        End-knob mass ``m`` (kg), Eq. 17. Uncertain, 0.03–1.9 µg; default 3.24e-11 kg is the
        Calliphora value 5.89e-9 kg scaled isometrically by (3/17)³ (willdickson/haltere-forces,
        examples/parameters.py). Scales the forces only, not the estimates.
    stalk_length : float
        Stalk length ``d`` (m), Eqs. 18–19. 0.2–0.34 mm; default 1.2 mm·(3/17) = 0.212 mm
        (same source). Scales the forces only.
    tilt : float
        Stroke-plane tilt ``θ`` (rad), Eqs. 18–21: ≈ 30° (paper §II.C.2).
    amplitude : float
        Beat amplitude ``A`` (rad), ``ψ ∈ [−A, A]``: ±90° (willdickson/haltere-forces).
    rate : float
        Block sample rate (Hz). 10 kHz = 50 samples per 200 Hz beat, so ψ(t) and the
        Coriolis waveform (harmonics of f) are resolved and the lag spacing ``δt/N`` is a
        whole number of samples.
    window : float
        Estimator window ``δt`` (s), Eq. 24. 4 ms ≈ 0.8 wingbeat at 200 Hz: long enough to span
        a reversal and a mid-stroke, where the regressors ``ψ̇ sin ψ`` and ``ψ̇ cos ψ`` peak (a
        well-conditioned fit), short against the body dynamics and against G(s), whose poles
        are at |s| ≈ 12 rad/s. ``window·rate/n_lags`` must be an integer.
    n_lags : int
        ``N`` (Eq. 24): N + 1 samples in the window. Paper: 20.
    order : int
        Polynomial order ``k`` (Eqs. 25–26). Paper: 1.
    pitch_method : {"lstsq", "eq22"}
        Pitch estimator: Eq. 22 pointwise (default; the paper's) or its lagged least squares.
    eq22_guard : float
        ``eq22`` only: hold the last pitch estimate while ``|ψ̇ cos ψ| < eq22_guard·2πfA``
        (the peak of ``|ψ̇ cos ψ|``). 0.05 leaves ~95 % of the beat usable.
    fit_guard : float
        Hold a fit's last value while the determinant of its Jacobi-scaled normal matrix
        (1 for orthogonal regressors, 0 when singular) is below this. Default 1e-6; a full
        window at 200 Hz gives ~1e-2 (measured), an empty or stopped one 0.
    normalize_dc : bool
        Divide G(s) by G(0) so the settled estimates are in rad/s (module docstring).
    response, response_time_constant : the response filter: the paper's G(s) (default)
        or a first-order low-pass of time constant τ (s), unit DC gain.
    ideal : bool
        Ideal sensor: the raw estimates are the true rates (forces still computed).
    ideal_filter : bool
        With ``ideal``, still pass the true rates through G(s) (sensor delay without the
        Coriolis estimator); otherwise the ideal output is the true rates, unfiltered.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    knob_mass: float = Field(5.89e-9 * (3.0 / 17.0) ** 3, gt=0.0, le=1e-8)
    stalk_length: float = Field(1.2e-3 * 3.0 / 17.0, gt=0.0, le=2e-3)
    tilt: float = Field(math.radians(30.0), ge=0.0, le=math.radians(80.0))
    amplitude: float = Field(math.radians(90.0), gt=0.0, lt=math.pi)
    rate: float = Field(10_000.0, ge=1_000.0, le=1e6)
    window: float = Field(4e-3, gt=0.0, le=0.05)
    n_lags: int = Field(20, ge=2, le=200)
    order: int = Field(1, ge=0, le=3)
    pitch_method: Literal["lstsq", "eq22"] = "eq22"
    eq22_guard: float = Field(0.05, gt=0.0, lt=1.0)
    fit_guard: float = Field(1e-6, gt=0.0, lt=1.0)
    normalize_dc: bool = True
    # "paper": G(s) of Eq. 27. "first_order": 1/(τs + 1) instead — a faster neural
    # response (≈ τ), an option for loops that G(s) (poles at |s| ≈ 11.6 rad/s) cannot hold.
    response: Literal["paper", "first_order"] = "paper"
    response_time_constant: float = Field(0.01, gt=0.0, le=1.0)
    ideal: bool = False
    ideal_filter: bool = False

    def response_tf(self) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator of the response filter the estimates pass."""
        if self.response == "paper":
            return response_filter(self.normalize_dc)
        return np.array([1.0]), np.array([self.response_time_constant, 1.0])

    @model_validator(mode="after")
    def _check_window(self) -> HaltereParams:
        stride = self.window * self.rate / self.n_lags
        if stride < 1.0 - 1e-9 or abs(stride - round(stride)) > 1e-6:
            raise ValueError(
                f"window*rate/n_lags = {stride:g} must be a positive integer (lag spacing "
                "δt/N in block samples)"
            )
        if self.n_lags + 1 < 2 * (self.order + 1):
            raise ValueError("need N + 1 >= 2(k + 1) samples for the yaw/roll fit")
        return self

    @property
    def stride(self) -> int:
        """Lag spacing ``δt/N`` in block samples."""
        return round(self.window * self.rate / self.n_lags)


# ---------------------------------------------------------------- physics (paper frame)


def haltere_angle(
    phase: float, frequency: float, amplitude: float, stroke_phase: float = 0.0
) -> tuple[float, float]:
    """Haltere stroke angle ψ (rad) and rate ψ̇ (rad/s) from the wingbeat phase (cycles).

    ``ψ = A sin(2π·phase + δ + π)``: antiphase (§II.C.2) with a wing stroke whose
    fundamental is ``∝ sin(2π·phase + δ)``, ``δ = stroke_phase`` (rad).
    """
    u = 2.0 * math.pi * phase + stroke_phase + math.pi
    return amplitude * math.sin(u), 2.0 * math.pi * frequency * amplitude * math.cos(u)


def stroke_fundamental_phase(stroke: np.ndarray) -> float:
    """Phase δ (rad) of the fundamental of one wingbeat of stroke position.

    Parameters
    ----------
    stroke : (n,) array, rad
        φ sampled at the uniform phases ``k/n`` (cycles), k = 0..n−1, over one wingbeat.

    Returns
    -------
    float
        δ with ``φ₁(phase) = R sin(2π·phase + δ)``, R > 0 (the first Fourier harmonic).
    """
    stroke = np.asarray(stroke, dtype=float)
    if stroke.ndim != 1 or stroke.size < 3:
        raise ValueError("stroke must be one wingbeat of at least 3 samples")
    u = 2.0 * math.pi * np.arange(stroke.size) / stroke.size
    a1 = 2.0 * float(np.mean(stroke * np.cos(u)))  # φ₁ = a1 cos u + b1 sin u
    b1 = 2.0 * float(np.mean(stroke * np.sin(u)))
    if math.hypot(a1, b1) < 1e-9:
        raise ValueError("the stroke has no fundamental: its haltere phase is undefined")
    return math.atan2(a1, b1)


def knob_velocities(
    psi: float, psi_dot: float, d: float, theta: float
) -> tuple[np.ndarray, np.ndarray]:
    """Left and right knob velocities relative to the body (m/s, paper frame), Eqs. 18–19."""
    s, c = math.sin(psi), math.cos(psi)
    v_l = psi_dot * d * np.array([math.cos(theta) * s, c, math.sin(theta) * s])
    v_r = psi_dot * d * np.array([-math.cos(theta) * s, c, math.sin(theta) * s])
    return v_l, v_r


def lateral_normals(theta: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals of the left and right stroke planes (paper frame): the "lateral" axes."""
    st, ct = math.sin(theta), math.cos(theta)
    return np.array([-st, 0.0, ct]), np.array([st, 0.0, ct])


def coriolis_force(m: float, omega: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Coriolis force ``F = −2m (ω × v)`` (N), Eq. 17, in the frame of ``omega`` and ``v``."""
    return -2.0 * m * np.cross(omega, v)


def lateral_coriolis_forces(
    omega: np.ndarray, psi: float, psi_dot: float, m: float, d: float, theta: float
) -> tuple[float, float]:
    """Lateral Coriolis forces ``(F_L, F_R)`` (N) from Eq. 17 with Eqs. 18–19.

    ``omega`` is the body angular velocity (rad/s) in the **paper** frame (pitch, yaw, roll).
    Reference implementation (vector form); :meth:`Halteres.step` uses a scalar twin.
    """
    v_l, v_r = knob_velocities(psi, psi_dot, d, theta)
    n_l, n_r = lateral_normals(theta)
    return (
        float(coriolis_force(m, omega, v_l) @ n_l),
        float(coriolis_force(m, omega, v_r) @ n_r),
    )


def response_filter(normalize_dc: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator of G(s) (Eq. 27), optionally divided by G(0)."""
    num = np.array(G_NUM) / (G_DC if normalize_dc else 1.0)
    return num, np.array(G_DEN)


# ---------------------------------------------------------------- lagged fit (Eqs. 22–26)
# A 21×4 fit per sample, 10^4 samples per simulated second: numpy's per-call overhead
# (~50 µs/step with det + solve) dominated, so the fit is one small compiled kernel.


@njit(cache=True)
def _solve_normal(cols: np.ndarray, y: np.ndarray, guard: float, out: np.ndarray) -> bool:
    """Least squares ``cols.T @ x ≈ y`` by Jacobi-scaled normal equations.

    Writes x to ``out`` and returns True, or returns False (``out`` untouched) when the
    scaled normal matrix (SPD, unit diagonal) has determinant < ``guard``.
    """
    n, m = cols.shape
    a = np.empty((n, n + 1))
    for i in range(n):
        for j in range(i, n):
            s = 0.0
            for r in range(m):
                s += cols[i, r] * cols[j, r]
            a[i, j] = s
            a[j, i] = s
        s = 0.0
        for r in range(m):
            s += cols[i, r] * y[r]
        a[i, n] = s
    dg = np.empty(n)
    for i in range(n):
        if not a[i, i] > 0.0:
            return False
        dg[i] = math.sqrt(a[i, i])
    for i in range(n):
        for j in range(n):
            a[i, j] /= dg[i] * dg[j]
        a[i, n] /= dg[i]
    det = 1.0  # Gaussian elimination; no pivoting needed for an SPD matrix
    for c in range(n):
        if not a[c, c] > 0.0:
            return False
        det *= a[c, c]
        for r in range(c + 1, n):
            f = a[r, c] / a[c, c]
            for j in range(c, n + 1):
                a[r, j] -= f * a[c, j]
    if det < guard:
        return False
    for i in range(n - 1, -1, -1):
        s = a[i, n]
        for j in range(i + 1, n):
            s -= a[i, j] * a[j, n]
        a[i, n] = s / a[i, i]
    for i in range(n):
        out[i] = a[i, n] / dg[i]
    return True


@njit(cache=True)
def _fit_window(
    w: np.ndarray,
    t0: float,
    window: float,
    order: int,
    st: float,
    ct: float,
    guard: float,
    lstsq_pitch: bool,
    est: np.ndarray,
) -> None:
    """Fit the lagged window ``w`` (rows t, ψ̇cosψ, ψ̇sinψ, S/4md, D/4md) and update ``est``.

    ``est`` is the raw estimate in the paper frame ``(ω_x, ω_y, ω_z)``; each fit that is
    singular leaves its components as they were (hold).
    """
    nk = order + 1
    m = w.shape[1]
    tau = np.empty(m)
    for r in range(m):
        tau[r] = (w[0, r] - t0) / window  # ∈ [−1, 0], 0 at t0: estimate = constant term
    # Eq. 23 with Eqs. 25–26: D/4md = ψ̇ sinψ · Σ a_j τ^j − sinθ ψ̇ cosψ · Σ b_j τ^j
    cols = np.empty((2 * nk, m))
    for r in range(m):
        tj = 1.0
        for j in range(nk):
            cols[j, r] = w[2, r] * tj
            cols[nk + j, r] = -st * w[1, r] * tj
            tj *= tau[r]
    sol = np.empty(2 * nk)
    if _solve_normal(cols, w[4], guard, sol):
        est[1] = sol[0]
        est[2] = sol[nk]
    if lstsq_pitch:
        # Eq. 22 multiplied out: S/4md = −cosθ ψ̇ cosψ · Σ c_j τ^j
        pc = np.empty((nk, m))
        for r in range(m):
            tj = 1.0
            for j in range(nk):
                pc[j, r] = -ct * w[1, r] * tj
                tj *= tau[r]
        if _solve_normal(pc, w[3], guard, sol):
            est[0] = sol[0]


@njit(cache=True)
def _sample(buf, k, n_len, stride, col, t, window, order, st, ct, guard, lstsq_pitch,
            eq22_ref, fit, raw_p, x, ad, bd, cd, dd, filtered, raw_out, est_out):
    """One block sample after the forces: store ``col`` in the ring, fit the lagged
    window (Eqs. 22–26), then the response filter (Eq. 27). One compiled call instead of
    a dozen small numpy operations (≈ 8 → 3 µs per sample at 10 kHz).

    eq22_ref > 0 selects the pointwise Eq. 22 for pitch, held while |ψ̇ cos ψ| < eq22_ref.
    """
    for r in range(5):
        buf[r, k] = col[r]
        buf[r, k + n_len] = col[r]
    if fit:
        w = buf[:, k + 1: k + n_len + 1: stride]  # N+1 lagged samples, Eq. 24
        _fit_window(w, t, window, order, st, ct, guard, lstsq_pitch, raw_p)
        if eq22_ref > 0.0 and abs(col[1]) >= eq22_ref:
            # Eq. 22 pointwise at t0: ω_x = −(F_L + F_R) / (4 m d ψ̇ cosθ cosψ).
            raw_p[0] = -col[3] / (ct * col[1])
    raw_out[0], raw_out[1], raw_out[2] = raw_p[2], -raw_p[0], raw_p[1]  # → roll, pitch, yaw
    if not filtered:
        for a in range(3):
            est_out[a] = raw_out[a]
        return
    # x ← A x + B u; y = C x + D u (u held over the last sample), per axis.
    n = x.shape[0]
    new = np.empty((n, 3))
    for i in range(n):
        for a in range(3):
            acc = bd[i, 0] * raw_out[a]
            for j in range(n):
                acc += ad[i, j] * x[j, a]
            new[i, a] = acc
    for a in range(3):
        acc = dd * raw_out[a]
        for i in range(n):
            x[i, a] = new[i, a]
            acc += cd[i] * new[i, a]
        est_out[a] = acc


# Packed block parameters of `_run_samples` (`Halteres._prm`).
P_AMPLITUDE, P_STROKE_PHASE, P_ST, P_CT, P_MASS, P_LENGTH, P_MD4, P_WINDOW = range(8)
P_ORDER, P_FIT_GUARD, P_LSTSQ, P_EQ22_GUARD, P_IDEAL, P_FILTERED, P_STRIDE, P_LEN = range(8, 16)
# The last sample's scalars (`Halteres._last`): ring head, frequency, F_L, F_R, ψ, ψ̇.
L_HEAD, L_F, L_FL, L_FR, L_PSI, L_PSI_DOT = range(6)


@njit(cache=True)
def _run_samples(samples, prm, buf, last, raw_p, col, x, ad, bd, cd, dd, raw_out, est_out):
    """Block samples, oldest first: rows [t (s), ω_x, ω_y, ω_z (rad/s, body FLU), wing
    phase (cycles), wing frequency (Hz)] (:meth:`Halteres.step`), one compiled call for
    a batch of them, so a batch costs no Python per sample."""
    amplitude, st, ct = prm[P_AMPLITUDE], prm[P_ST], prm[P_CT]
    n_len, stride = int(prm[P_LEN]), int(prm[P_STRIDE])
    lstsq, ideal = prm[P_LSTSQ] != 0.0, prm[P_IDEAL] != 0.0
    for i in range(samples.shape[0]):
        t, wing_phase, wing_frequency = samples[i, 0], samples[i, 4], samples[i, 5]
        ox, oy, oz = samples[i, 2], samples[i, 3], samples[i, 1]  # FLU → paper
        last[L_F] = wing_frequency
        # ψ, ψ̇ as haltere_angle
        u = 2.0 * math.pi * wing_phase + prm[P_STROKE_PHASE] + math.pi
        psi = amplitude * math.sin(u)
        psi_dot = 2.0 * math.pi * wing_frequency * amplitude * math.cos(u)
        sp, cp = math.sin(psi), math.cos(psi)
        # Eq. 17 with Eqs. 18–19, lateral component F·n (scalar twin of
        # lateral_coriolis_forces): F·n = −2m (ω × v)·n.
        g = -2.0 * prm[P_MASS] * psi_dot * prm[P_LENGTH]
        vx, vy, vz = ct * sp, cp, st * sp  # left knob, ÷ ψ̇d; right knob has −vx
        f_l = g * (-st * (oy * vz - oz * vy) + ct * (ox * vy - oy * vx))
        f_r = g * (st * (oy * vz - oz * vy) + ct * (ox * vy + oy * vx))
        last[L_FL], last[L_FR], last[L_PSI], last[L_PSI_DOT] = f_l, f_r, psi, psi_dot
        k = (int(last[L_HEAD]) + 1) % n_len
        last[L_HEAD] = k
        col[0], col[1], col[2] = t, psi_dot * cp, psi_dot * sp
        col[3] = (f_l + f_r) / prm[P_MD4]
        col[4] = (f_l - f_r) / prm[P_MD4]
        if ideal:
            raw_p[0], raw_p[1], raw_p[2] = ox, oy, oz
        eq22_ref = 0.0 if lstsq else (prm[P_EQ22_GUARD] * 2.0 * math.pi * wing_frequency
                                      * amplitude)
        _sample(buf, k, n_len, stride, col, t, prm[P_WINDOW], int(prm[P_ORDER]), st, ct,
                prm[P_FIT_GUARD], lstsq, eq22_ref, not ideal, raw_p, x, ad, bd, cd, dd,
                prm[P_FILTERED] != 0.0, raw_out, est_out)


# ---------------------------------------------------------------- block


class Halteres:
    """Haltere block: true body rates + wingbeat phase → filtered rate estimates.

    Call :meth:`step` once per block sample, i.e. at ``params.rate`` (the lagged samples
    of Eq. 24 are taken every ``params.stride`` calls; the fits use the sample times actually
    passed, so small timing jitter is harmless).

    Attributes
    ----------
    estimate : np.ndarray, shape (3,)
        Last filtered estimate (roll_rate, pitch_rate, yaw_rate), rad/s if ``normalize_dc``.
    raw_estimate : np.ndarray, shape (3,)
        Last unfiltered estimate (roll_rate, pitch_rate, yaw_rate), rad/s.
    F_L, F_R : float
        Last lateral Coriolis forces on the left and right knobs (N), Eqs. 20–21.
    psi, psi_dot : float
        Last haltere angle (rad) and rate (rad/s).
    """

    def __init__(self, params: HaltereParams | None = None, stroke_phase: float = 0.0) -> None:
        """``stroke_phase``: δ (rad) of the wing stroke's fundamental, for ψ's antiphase
        (:func:`stroke_fundamental_phase`); 0 for a stroke ``∝ sin(2π·phase)``."""
        self.params = p = params if params is not None else HaltereParams()
        stroke_phase = float(stroke_phase)
        self._st, self._ct = math.sin(p.tilt), math.cos(p.tilt)
        self._md4 = 4.0 * p.knob_mass * p.stalk_length
        self._s = p.stride
        self._len = p.n_lags * self._s + 1  # ring length: newest .. N·stride samples back
        # ZOH is exact for the staircase the block feeds the filter (one estimate per sample)
        # and keeps G(0); at 10 kHz vs |s| ≈ 12 rad/s it is indistinguishable from Tustin.
        a, b, c, d = signal.tf2ss(*p.response_tf())
        ad, bd, cd, dd, _ = signal.cont2discrete((a, b, c, d), 1.0 / p.rate, method="zoh")
        self._Ad, self._Bd = np.ascontiguousarray(ad), np.ascontiguousarray(bd)
        self._Cd, self._Dd = np.ascontiguousarray(cd).ravel(), float(dd[0, 0])
        prm = np.zeros(16)
        prm[[P_AMPLITUDE, P_STROKE_PHASE, P_ST, P_CT, P_MASS, P_LENGTH, P_MD4, P_WINDOW]] = (
            p.amplitude, stroke_phase, self._st, self._ct, p.knob_mass, p.stalk_length,
            self._md4, p.window)
        prm[[P_ORDER, P_FIT_GUARD, P_LSTSQ, P_EQ22_GUARD, P_IDEAL, P_FILTERED, P_STRIDE,
             P_LEN]] = (p.order, p.fit_guard, p.pitch_method == "lstsq", p.eq22_guard,
                        p.ideal, not p.ideal or p.ideal_filter, self._s, self._len)
        self._prm = prm
        self._one = np.zeros((1, 6))  # one sample's row, for `step`
        self.reset()

    def reset(self) -> None:
        """Clear the sample buffer, the fits and the filter state (estimates 0)."""
        # Rows t, p = ψ̇cosψ, q = ψ̇sinψ, S = (F_L+F_R)/4md, D = (F_L−F_R)/4md. Each sample is
        # written twice (k and k+len) so every window is one strided view, no gather.
        self._buf = np.zeros((5, 2 * self._len))
        self._x = np.zeros((self._Ad.shape[0], 3))  # filter state per axis (roll, pitch, yaw)
        self._raw_p = np.zeros(3)  # last raw estimate, paper frame (ω_x, ω_y, ω_z)
        self._col = np.zeros(5)  # this sample's column of the ring buffer
        # The last sample's ring head, wing frequency (Hz, for the Eq. 22 guard), F_L, F_R,
        # ψ, ψ̇ (L_*).
        self._last = np.zeros(6)
        self._last[L_HEAD] = -1
        self.raw_estimate = np.zeros(3)
        self.estimate = np.zeros(3)

    @property
    def stroke_phase(self) -> float:
        """δ (rad) of the wing stroke's fundamental (settable: the packed parameters
        follow)."""
        return float(self._prm[P_STROKE_PHASE])

    @stroke_phase.setter
    def stroke_phase(self, value: float) -> None:
        self._prm[P_STROKE_PHASE] = value

    # The last sample's lateral Coriolis forces (N), haltere angle (rad) and rate (rad/s).
    F_L = property(lambda self: float(self._last[L_FL]))
    F_R = property(lambda self: float(self._last[L_FR]))
    psi = property(lambda self: float(self._last[L_PSI]))
    psi_dot = property(lambda self: float(self._last[L_PSI_DOT]))

    # ---------------------------------------------------------------- step

    def step(
        self, t: float, omega_body: np.ndarray, wing_phase: float, wing_frequency: float
    ) -> np.ndarray:
        """Advance one block sample.

        Parameters
        ----------
        t : float
            Time (s) of this sample; consecutive calls ``1/params.rate`` apart.
        omega_body : array_like, shape (3,)
            True body angular velocity (rad/s), body frame FLU ``(ω_x, ω_y, ω_z)``.
        wing_phase : float
            Wingbeat phase (cycles, continuous so frequency changes keep phase).
        wing_frequency : float
            Wingbeat frequency f (Hz), ≥ 0; the halteres beat at the same frequency.

        Returns
        -------
        np.ndarray, shape (3,)
            Filtered estimates ``(roll_rate, pitch_rate, yaw_rate)`` (rad/s with
            ``normalize_dc``), ``= (ω_x, −ω_y, ω_z)`` of FLU when settled.
        """
        row = self._one[0]
        row[0], row[4], row[5] = t, wing_phase, wing_frequency
        row[1:4] = omega_body
        self.run(self._one)
        return self.estimate.copy()

    def run(self, samples: np.ndarray) -> None:
        """Advance one block sample per row of ``samples``, oldest first: rows
        ``[t (s), ω_x, ω_y, ω_z (rad/s, body FLU), wing phase (cycles), wing frequency
        (Hz)]``, as the arguments of :meth:`step` (the same result, sample by sample).
        `estimate` is then the newest sample's."""
        _run_samples(samples, self._prm, self._buf, self._last, self._raw_p, self._col,
                     self._x, self._Ad, self._Bd, self._Cd, self._Dd, self.raw_estimate,
                     self.estimate)

    # ---------------------------------------------------------------- snapshots

    def state_dict(self) -> dict:
        """Snapshot of the mutable state (plain numpy arrays and floats)."""
        return {
            "params": self.params.model_dump(),
            "buf": self._buf.copy(),
            "head": int(self._last[L_HEAD]),
            "f": float(self._last[L_F]),
            "x": self._x.copy(),
            "raw_paper": self._raw_p.copy(),
            "raw_estimate": self.raw_estimate.copy(),
            "estimate": self.estimate.copy(),
            "F_L": self.F_L,
            "F_R": self.F_R,
            "psi": self.psi,
            "psi_dot": self.psi_dot,
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore a :meth:`state_dict` snapshot (arrays or lists); params must match."""
        if state["params"] != self.params.model_dump():
            raise ValueError("state_dict was taken with different HaltereParams")
        buf = np.array(state["buf"], dtype=float)
        x = np.array(state["x"], dtype=float)
        if buf.shape != self._buf.shape or x.shape != self._x.shape:
            raise ValueError("state_dict buffer shapes do not match these params")
        self._buf, self._x = buf, x
        self._raw_p = np.array(state["raw_paper"], dtype=float)
        self.raw_estimate = np.array(state["raw_estimate"], dtype=float)
        self.estimate = np.array(state["estimate"], dtype=float)
        self._last[:] = (int(state["head"]), float(state["f"]), float(state["F_L"]),
                         float(state["F_R"]), float(state["psi"]), float(state["psi_dot"]))
