"""Motion vision: photoreceptors, Hassenstein–Reichardt EMDs, a wide-field neuron and an
overhead-stripe orientation detector (paper §II.C.1 and §II.E.5).

Pipeline per vision sample (rate ``VisionParams.rate``), in :class:`Vision`:

1. render the cubemap at the head pose (:mod:`flycore.render`);
2. optics: the weight map gives RGB on 642 ommatidia (:mod:`flycore.eye`, Eq. 13);
3. photoreceptors: the luminance of each ommatidium through the log-normal filter (Eq. 14);
4. EMDs on every adjacent pair: ``V'_A V_B − V_A V'_B`` (Eq. 16), ``'`` = first-order
   low-pass delay (Eq. 15);
5. the wide-field neuron: the mean of the 500 EMDs most sensitive to horizontal motion,
   signed so that it follows the paper's Eq. 37 (see :class:`WideFieldNeuron`);
6. the stripe detector: the angle σ between heading and a blue overhead stripe
   (see :class:`StripeDetector`);
7. the translation neuron: the same EMDs with the right hemisphere sign-flipped, > 0 for
   forward translation (see :class:`TranslationNeuron`).

Sign conventions (body frame FLU, ``docs/conventions.md``; yaw_rate = ω_z > 0 turns left):

* ``wfi`` > 0 for image motion counter-clockwise seen from above — what a fly turning right
  (yaw_rate < 0) sees. In forward flight down a tunnel it is > 0 nearer the left wall
  (p > 0), < 0 nearer the right: ``wfi ∝ −yaw_rate + c·p`` as in Eq. 37. A tunnel controller
  steering back to the midline sets ``yaw_rate* = −G·wfi`` (G > 0; paper Eq. 38 with the
  sign of our axes).
* ``stripe_angle`` σ in (−π/2, π/2]: the angle from the heading (head x projected on the
  horizontal plane) to the stripe's long axis, counter-clockwise seen from above. σ > 0:
  the stripe runs to the fly's left of its heading, i.e. the fly is yawed to the right of the
  stripe (σ = −ψ for a head yawed by ψ from the stripe); ``yaw_rate* = +G·σ`` turns it back.

Vision rate. The default 500 Hz gives 7.5 samples per photoreceptor time-to-peak
(t_p = 15 ms) and 17.5 per EMD time constant (τ = 35 ms), and its Nyquist frequency
(250 Hz) is above the ≈200 Hz wingbeat, so the body's wingbeat-frequency wobble is not
aliased into the slow visual signals (strawlab/fsee ran vision at 200 Hz, which would fold a
200 Hz wobble onto DC). Every filter is discretised from its continuous form at the chosen
rate, so any rate works.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from pydantic import BaseModel, ConfigDict, Field
from scipy import signal, special

from flycore.eye import ACCEPTANCE_K, CUTOFF, DELTA_PHI, CompoundEye
from flycore.eye_map import lattice_for, side_of
from flycore.lptc import LPTCBank
from flycore.render import CubemapRenderer
from flycore.scene import CompiledScene, Scene

T_P = 0.015  # s, photoreceptor time to peak, paper Eq. 14 (faster than measured, paper)
SIGMA = 0.32  # photoreceptor log-normal width, paper Eq. 14
TAU = 0.035  # s, EMD delay low-pass time constant, paper Eq. 15
N_WIDE_FIELD = 500  # EMDs pooled by the wide-field neuron, paper §II.C.1
VISION_RATE = 500.0  # Hz; see the module docstring

# Motion-detector parameter sets (`motion_vision.preset` of a scenario). fsee2008: the
# authors' next model (Dickson, Straw & Dickinson 2008, AIAA J. 46:2150; its eye simulator
# fsee): photoreceptor time to peak 20 ms and width 0.355 as measured in Drosophila
# (Juusola & Hardie 2001, J. Gen. Physiol. 117:3), EMD delay τ = 35 ms.
DETECTOR_PRESETS: dict[str, dict[str, float]] = {
    "paper2006": {"t_p": T_P, "sigma": SIGMA, "tau": TAU},
    "fsee2008": {"t_p": 0.020, "sigma": 0.355, "tau": 0.035},
}


class VisionParams(BaseModel):
    """Parameters of :class:`Vision` (SI units; sources in the module constants)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    rate: float = Field(VISION_RATE, gt=10.0, le=20_000.0, description="vision rate (Hz)")
    face_size: int = Field(64, ge=4, le=512, description="cubemap face edge (pixels)")
    delta_phi: float = Field(DELTA_PHI, gt=0.0, lt=0.5, description="Δφ for the optics (rad)")
    acceptance_k: float = Field(ACCEPTANCE_K, gt=0.0, le=5.0, description="Δρ = k Δφ")
    cutoff: float = Field(CUTOFF, gt=0.5, le=5.0, description="weight-map cut-off (× Δρ)")
    t_p: float = Field(T_P, gt=0.0, le=1.0, description="photoreceptor time to peak (s)")
    sigma: float = Field(SIGMA, gt=0.0, le=2.0, description="photoreceptor log-normal width")
    tau: float = Field(TAU, gt=0.0, le=1.0, description="EMD delay time constant (s)")
    n_wide_field: int = Field(N_WIDE_FIELD, ge=1, le=1920, description="EMDs pooled")
    stripe_threshold: float = Field(
        0.1, ge=0.0, lt=1.0, description="blue dominance b − (r + g)/2 below which it is ignored"
    )
    stripe_min_elevation: float = Field(
        math.radians(15.0), ge=0.0, lt=math.pi / 2, description="dorsal field of the detector"
    )
    stripe_uses_attitude: bool = Field(
        True,
        description="measure σ in the world-horizontal plane (gravity from the head attitude) "
        "rather than the head's x–y plane",
    )


# --------------------------------------------------------------------------- photoreceptors


def lognormal_impulse(t: np.ndarray, t_p: float = T_P, sigma: float = SIGMA) -> np.ndarray:
    """Photoreceptor impulse response ``V(t) = exp(−(ln(t/t_p))²/(2σ²))`` (paper Eq. 14).

    Zero for t ≤ 0; peaks (value 1) at t = t_p (s).
    """
    t = np.asarray(t, dtype=np.float64)
    out = np.zeros_like(t)
    pos = t > 0
    out[pos] = np.exp(-(np.log(t[pos] / t_p) ** 2) / (2.0 * sigma**2))
    return out


def lognormal_support(t_p: float = T_P, sigma: float = SIGMA, coverage: float = 0.999) -> float:
    """Time (s) by which V(t) has delivered ``coverage`` of its area.

    With u = ln(t/t_p), V dt ∝ exp(−(u − σ²)²/(2σ²)) du, a Gaussian in u of mean σ², so the
    area up to t is Φ((ln(t/t_p) − σ²)/σ).
    """
    return t_p * math.exp(sigma**2 + sigma * float(special.ndtri(coverage)))


@njit(cache=True, fastmath=True, error_model="numpy")
def _fir_step(x, history, pos, taps, out) -> None:
    """Write x into row ``pos`` of the ring buffer ``history`` (K, n); out = Σ_k taps[k] x[n−k]."""
    n_taps = taps.shape[0]
    history[pos, :] = x
    out[:] = 0.0
    for k in range(n_taps):
        row = history[(pos - k) % n_taps]
        w = taps[k]
        for i in range(out.shape[0]):
            out[i] += w * row[i]


class Photoreceptors:
    """The log-normal photoreceptor filter (paper Eq. 14) on n inputs, as an FIR at ``rate``.

    The taps are the impulse response sampled at the vision sample times t = k/rate,
    k = 0 … K−1, with K covering ≥ 99.9 % of its area (:func:`lognormal_support`), and
    normalised to unit DC gain (a steady luminance passes unchanged). The state (the last K
    inputs) is carried across steps; the first step fills it with its input, so a steady
    scene starts in steady state.

    Parameters
    ----------
    n : int
        Number of receptors.
    rate : float, Hz
        Sample rate.
    t_p, sigma : float
        Time to peak (s) and width of Eq. 14.
    """

    def __init__(self, n: int, rate: float, t_p: float = T_P, sigma: float = SIGMA) -> None:
        self.rate = float(rate)
        dt = 1.0 / self.rate
        n_taps = int(math.ceil(lognormal_support(t_p, sigma) / dt)) + 1
        self.times = np.arange(n_taps) * dt
        h = lognormal_impulse(self.times, t_p, sigma)
        self.taps = (h / h.sum()).astype(np.float32)
        self._history = np.zeros((n_taps, n), dtype=np.float32)
        self._pos = 0
        self._started = False
        self._out = np.zeros(n, dtype=np.float32)

    def reset(self) -> None:
        """Forget the input history (the next step re-initialises it)."""
        self._started = False

    def state_dict(self) -> dict:
        return {"history": self._history.copy(), "pos": self._pos, "started": self._started}

    def load_state_dict(self, s: dict) -> None:
        self._history[:] = s["history"]
        self._pos, self._started = s["pos"], s["started"]

    def step(self, luminance: np.ndarray) -> np.ndarray:
        """Advance one sample; returns the (n,) float32 output (an internal buffer)."""
        x = np.asarray(luminance, dtype=np.float32)
        if not self._started:
            self._history[:] = x
            self._started = True
        self._pos = (self._pos + 1) % self.taps.size
        _fir_step(x, self._history, self._pos, self.taps, self._out)
        return self._out


# --------------------------------------------------------------------------- EMDs


def delay_filter(tau: float, rate: float) -> tuple[float, float, float, float]:
    """The EMD delay low-pass ``f_τ(t) = e^(−t/τ)/τ`` (paper Eq. 15), H(s) = 1/(τs + 1),
    discretised exactly (zero-order hold) at ``rate`` with scipy's ``cont2discrete``.

    Returns (a, b, c, d) of ``s[n+1] = a s[n] + b x[n]``, ``y[n] = c s[n] + d x[n]``
    (a = e^(−Δt/τ), b = 1 − a, c = 1, d = 0).
    """
    ad, bd, cd, dd, _ = signal.cont2discrete(
        (np.array([[-1.0 / tau]]), np.array([[1.0 / tau]]), np.array([[1.0]]), np.array([[0.0]])),
        1.0 / rate,
        method="zoh",
    )
    return float(ad[0, 0]), float(bd[0, 0]), float(cd[0, 0]), float(dd[0, 0])


@njit(cache=True, fastmath=True, error_model="numpy")
def _emd_step(v, state, a, b, c, d, edge_a, edge_b, delayed, out) -> None:
    """Delay each input (first-order low-pass, carried ``state``), then Eq. 16 per edge."""
    for i in range(v.shape[0]):
        delayed[i] = c * state[i] + d * v[i]
        state[i] = a * state[i] + b * v[i]
    for e in range(edge_a.shape[0]):
        ia = edge_a[e]
        ib = edge_b[e]
        out[e] = delayed[ia] * v[ib] - v[ia] * delayed[ib]


class EMDArray:
    """Hassenstein–Reichardt EMDs on the pairs ``edges`` (paper Eqs. 15–16).

    For the pair (A, B) = ``edges[e]`` the output is ``V'_A V_B − V_A V'_B``, where V are the
    photoreceptor outputs and V' their low-pass-delayed copies (τ = 35 ms); it is positive for
    motion from A towards B. The delay state is carried across steps and starts at the first
    input (steady state).

    Parameters
    ----------
    edges : (E, 2) int array
        Receptor indices (A, B) of each EMD.
    rate : float, Hz
    tau : float, s
    """

    def __init__(self, edges: np.ndarray, rate: float, tau: float = TAU) -> None:
        edges = np.asarray(edges, dtype=np.int64)
        self.edge_a = np.ascontiguousarray(edges[:, 0])
        self.edge_b = np.ascontiguousarray(edges[:, 1])
        self.coefficients = delay_filter(tau, rate)
        n = int(edges.max()) + 1
        self._state = np.zeros(n, dtype=np.float32)
        self._delayed = np.zeros(n, dtype=np.float32)
        self._out = np.zeros(edges.shape[0], dtype=np.float32)
        self._started = False

    def reset(self) -> None:
        """Forget the delay state (the next step re-initialises it)."""
        self._started = False

    def state_dict(self) -> dict:
        return {"state": self._state.copy(), "delayed": self._delayed.copy(),
                "started": self._started}

    def load_state_dict(self, s: dict) -> None:
        self._state[:], self._delayed[:] = s["state"], s["delayed"]
        self._started = s["started"]

    def step(self, v: np.ndarray) -> np.ndarray:
        """Advance one sample with photoreceptor outputs ``v`` (n,); returns (E,) float32
        EMD outputs (an internal buffer)."""
        v = np.asarray(v, dtype=np.float32)
        if not self._started:
            self._state[: v.size] = v
            self._started = True
        a, b, c, d = self.coefficients
        _emd_step(v, self._state, a, b, c, d, self.edge_a, self.edge_b, self._delayed, self._out)
        return self._out


# --------------------------------------------------------------------------- wide field


def yaw_sensitivity(axes: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Signed sensitivity of each EMD (A, B) to yaw rotation of the image (head frame).

    ``(b · ê_az) cos(el)`` at the pair's mid-direction, where b = axis_B − axis_A (the
    baseline), ê_az the horizontal unit vector of increasing azimuth (counter-clockwise seen
    from above) and el the elevation: the baseline's component along the local horizontal
    times the yaw-rotation flow magnitude, which goes as cos(el). Positive when A → B runs
    counter-clockwise.
    """
    a, b = axes[edges[:, 0]], axes[edges[:, 1]]
    m = a + b
    m /= np.linalg.norm(m, axis=1, keepdims=True)
    horiz = np.hypot(m[:, 0], m[:, 1])
    e_az = (
        np.stack([-m[:, 1], m[:, 0], np.zeros(len(m))], axis=1) / np.maximum(horiz, 1e-12)[:, None]
    )
    return np.sum((b - a) * e_az, axis=1) * horiz


def _pair_directions(axes: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Unit mid-direction (E, 3) of each EMD pair, head frame."""
    mid = axes[edges[:, 0]] + axes[edges[:, 1]]
    return mid / np.linalg.norm(mid, axis=1, keepdims=True)


def select_yaw_sensitive(sensitivity: np.ndarray, mid: np.ndarray, n: int) -> np.ndarray:
    """Indices (sorted) of the ≤ ``n`` EMDs most sensitive to yaw, in whole symmetry groups.

    Ranked by |sensitivity|, ties broken towards the equator (smaller |elevation|) and then
    the front (smaller |azimuth|); see :class:`WideFieldNeuron`.
    """
    # Rounded so that symmetric partners (equal to ~1e-16) tie exactly.
    mag = np.round(np.abs(sensitivity), 9)
    el = np.round(np.abs(np.arcsin(np.clip(mid[:, 2], -1.0, 1.0))), 9)
    az = np.round(np.abs(np.arctan2(mid[:, 1], mid[:, 0])), 9)
    order = np.lexsort((az, el, -mag))
    key = np.stack([mag, el, az], axis=1)[order]
    new_group = np.ones(len(order), dtype=bool)
    new_group[1:] = np.any(key[1:] != key[:-1], axis=1)
    group_end = np.append(np.flatnonzero(new_group)[1:], len(order))  # exclusive ends
    fits = group_end[group_end <= n]
    count = int(fits[-1]) if fits.size else 0
    return np.sort(order[:count])


class WideFieldNeuron:
    """One lobula-plate-like wide-field cell: the mean of the EMDs most sensitive to yaw.

    Selection (paper §II.C.1: "the 500 EMDs most sensitive to horizontal motion"): rank every
    EMD by |:func:`yaw_sensitivity`|, ties broken towards the equator (smaller |elevation|)
    and then the front (smaller |azimuth|), and keep the first ``n``. The eye's symmetries
    (y → −y, z → −z) make EMDs come in groups of up to four with the same sensitivity,
    |elevation| and |azimuth|; groups are taken whole, so the neuron stays left–right
    symmetric and ``n_selected`` ≤ ``n`` (exactly 500 for the 642-ommatidium eye). Each
    selected EMD is signed by its sensitivity's sign, so every term is positive for
    counter-clockwise image motion (seen from above): ``wfi > 0`` when the fly turns right,
    following Eq. 37.

    Attributes
    ----------
    selected : (n_selected,) int indices into the EMD array
    signs : (n_selected,) ±1 (0 for a pair :meth:`_signs` leaves out)
    weights : (E,) float32, ``signs / n_selected`` on the selected EMDs, 0 elsewhere
    """

    def __init__(self, axes: np.ndarray, edges: np.ndarray, n: int = N_WIDE_FIELD) -> None:
        s = yaw_sensitivity(axes, edges)
        mid = _pair_directions(axes, edges)
        self.selected = select_yaw_sensitive(s, mid, n)
        self.sensitivity = s
        self.signs = self._signs(s[self.selected], mid[self.selected])
        self.weights = np.zeros(len(edges), dtype=np.float32)
        if self.selected.size:
            self.weights[self.selected] = self.signs / self.selected.size

    @staticmethod
    def _signs(sensitivity: np.ndarray, mid: np.ndarray) -> np.ndarray:
        """Sign of each selected EMD: counter-clockwise image motion positive."""
        return np.sign(sensitivity)

    @property
    def n_selected(self) -> int:
        """Number of EMDs pooled."""
        return int(self.selected.size)

    def __call__(self, emd: np.ndarray) -> float:
        """The neuron's output from all EMD outputs (E,)."""
        return float(self.weights @ emd)


class TranslationNeuron(WideFieldNeuron):
    """A wide-field cell tuned to forward translation: ``forward_flow``.

    The same EMDs as :class:`WideFieldNeuron`, but those on the fly's right (pair
    mid-direction y < 0, head frame) sign-flipped, so front-to-back image motion counts
    positive on both sides — the flow field of forward translation — while a yaw rotation
    (the same sense of motion on both sides) cancels between the hemispheres. Like the
    translation-selective (front-to-back on both eyes) responses found in fly lobula-plate
    and descending neurons (Krapp & Hengstenberg 1996, Nature 384:463). Pairs on the
    mid-sagittal plane (y = 0: straight ahead or behind, where translational flow is
    expansion, not horizontal motion) get weight 0; the mean is still over ``n_selected``.
    The output grows with forward speed only below the EMD's temporal-frequency optimum
    (docs/sensors.md).
    """

    @staticmethod
    def _signs(sensitivity: np.ndarray, mid: np.ndarray) -> np.ndarray:
        # Left (y > 0): front-to-back is counter-clockwise, as in the yaw cell; right: flip.
        return np.sign(sensitivity) * np.sign(np.round(mid[:, 1], 9))


# --------------------------------------------------------------------------- stripe detector


@njit(cache=True, error_model="numpy")
def _stripe_angle(axes, rgb, up, threshold, sin_min_elevation, weights) -> float:
    """Kernel of :meth:`StripeDetector.step`; writes the per-ommatidium weights."""
    un = math.sqrt(up[0] ** 2 + up[1] ** 2 + up[2] ** 2)
    ux, uy, uz = up[0] / un, up[1] / un, up[2] / un
    hx, hy, hz = 1.0 - ux * ux, -ux * uy, -ux * uz  # head x minus its component along up
    hn = math.sqrt(hx * hx + hy * hy + hz * hz)
    if hn < 1e-9:
        weights[:] = 0.0
        return math.nan  # head x vertical: no heading
    hx, hy, hz = hx / hn, hy / hn, hz / hn
    lx, ly, lz = uy * hz - uz * hy, uz * hx - ux * hz, ux * hy - uy * hx  # left = up × heading
    sw = swx = swy = sxx = syy = sxy = 0.0
    for i in range(axes.shape[0]):
        ax, ay, az = axes[i, 0], axes[i, 1], axes[i, 2]
        w = rgb[i, 2] - 0.5 * (rgb[i, 0] + rgb[i, 1]) - threshold
        if w <= 0.0 or ax * ux + ay * uy + az * uz <= sin_min_elevation:
            weights[i] = 0.0
            continue
        weights[i] = w
        px = ax * hx + ay * hy + az * hz
        py = ax * lx + ay * ly + az * lz
        sw += w
        swx += w * px
        swy += w * py
        sxx += w * px * px
        syy += w * py * py
        sxy += w * px * py
    if sw <= 1e-12:
        return math.nan
    mx, my = swx / sw, swy / sw
    cxx = sxx / sw - mx * mx
    cyy = syy / sw - my * my
    cxy = sxy / sw - mx * my
    sigma = 0.5 * math.atan2(2.0 * cxy, cxx - cyy)
    return sigma if sigma > -0.5 * math.pi else sigma + math.pi


class StripeDetector:
    """Angle σ between the heading and a blue overhead stripe (paper §II.E.5).

    The paper gives no algorithm ("a blue-sensitive overhead stripe orientation detector");
    this one: weight each dorsal ommatidium (elevation above ``min_elevation``) by its blue
    dominance ``b − (r + g)/2`` in excess of ``threshold``, project the axes onto the
    horizontal plane (basis: heading = head x projected, left = up × heading) and take the
    principal axis of their weighted covariance. A straight stripe overhead projects to half
    an ellipse whose major axis is the stripe's direction and which is symmetric about it, so
    the principal axis is the stripe's direction whatever the lateral offset.

    σ in (−π/2, π/2] is the angle from the heading to that axis, counter-clockwise seen from
    above: σ > 0 when the stripe runs to the fly's left of its heading (the fly is yawed to the
    right of it). NaN when no ommatidium passes the threshold.

    Parameters
    ----------
    axes : (n, 3) ommatidium axes, head frame
    threshold : float, blue dominance (0..1) ignored below this
    min_elevation : float, rad, lower edge of the dorsal field
    """

    def __init__(
        self, axes: np.ndarray, threshold: float = 0.1, min_elevation: float = math.radians(15.0)
    ) -> None:
        self.axes = np.ascontiguousarray(axes, dtype=np.float64)
        self.threshold = float(threshold)
        self.min_elevation = float(min_elevation)
        self.last_weights = np.zeros(len(self.axes))
        self._up = np.array([0.0, 0.0, 1.0])

    def step(self, rgb: np.ndarray, up: np.ndarray | None = None) -> float:
        """σ (rad) from ommatidium RGB (n, 3) in 0..1.

        ``up`` is world up in the head frame (R_world_from_head[2]); default head +z, exact
        for a level head. The weights used are left in ``last_weights``.
        """
        up_h = self._up if up is None else np.ascontiguousarray(up, dtype=np.float64)
        return _stripe_angle(
            self.axes,
            np.asarray(rgb, dtype=np.float32),
            up_h,
            self.threshold,
            math.sin(self.min_elevation),
            self.last_weights,
        )


# --------------------------------------------------------------------------- the chain


@njit(cache=True, fastmath=True)
def _luminance(rgb, out) -> None:
    """Mean of R, G, B per ommatidium (as :func:`flycore.eye.luminance`)."""
    third = np.float32(1.0 / 3.0)
    for i in range(rgb.shape[0]):
        out[i] = (rgb[i, 0] + rgb[i, 1] + rgb[i, 2]) * third


class Vision:
    """Render → optics → photoreceptors → EMDs → wide-field neuron + stripe angle.

    Call :meth:`step` once per vision sample (every 1/``params.rate`` s of simulated time).

    Parameters
    ----------
    scene : Scene or CompiledScene
    params : VisionParams
    eye_map : ``paper2006`` (the icosphere) or ``buchner1971`` (:mod:`flycore.eye_map`)
    lptc : also run the HS/VS bank (:mod:`flycore.lptc`); its outputs join `step`'s
    """

    def __init__(self, scene: Scene | CompiledScene, params: VisionParams | None = None,
                 eye_map: str = "paper2006", lptc: bool = False) -> None:
        p = params or VisionParams()
        self.params = p
        self.renderer = CubemapRenderer(scene, p.face_size)
        lattice = lattice_for(eye_map)
        self.eye = CompoundEye(p.face_size, p.delta_phi, p.acceptance_k, p.cutoff,
                               lattice=lattice)
        self.lptc = (LPTCBank(self.eye.axes, self.eye.edges, side_of(self.eye.axes, lattice))
                     if lptc else None)
        n = self.eye.n_ommatidia
        self.photoreceptors = Photoreceptors(n, p.rate, p.t_p, p.sigma)
        self.emds = EMDArray(self.eye.edges, p.rate, p.tau)
        self.wide_field = WideFieldNeuron(self.eye.axes, self.eye.edges, p.n_wide_field)
        self.translation = TranslationNeuron(self.eye.axes, self.eye.edges, p.n_wide_field)
        self.stripe = StripeDetector(self.eye.axes, p.stripe_threshold, p.stripe_min_elevation)
        self._pixels = np.empty((3, self.renderer.n_pixels), dtype=np.float32)
        self._rgb = np.zeros((n, 3), dtype=np.float32)
        self._lum = np.zeros(n, dtype=np.float32)
        self._emd = np.zeros(len(self.eye.edges), dtype=np.float32)

    @property
    def dt(self) -> float:
        """Vision sample period (s)."""
        return 1.0 / self.params.rate

    def reset(self) -> None:
        """Forget the filter states (photoreceptors, EMD delays)."""
        self.photoreceptors.reset()
        self.emds.reset()

    def state_dict(self) -> dict:
        """The filter states, for a simulation snapshot."""
        return {"photoreceptors": self.photoreceptors.state_dict(),
                "emds": self.emds.state_dict(), "rgb": self._rgb.copy()}

    def load_state_dict(self, s: dict) -> None:
        self.photoreceptors.load_state_dict(s["photoreceptors"])
        self.emds.load_state_dict(s["emds"])
        self._rgb[:] = s["rgb"]

    def step(self, position: np.ndarray, R_world_from_head: np.ndarray,
             luminance_noise: np.ndarray | None = None) -> dict[str, float]:
        """One vision sample at a head pose.

        Parameters
        ----------
        position : (3,) array, m, world frame
        R_world_from_head : (3, 3) array, head (FLU) → world rotation
        luminance_noise : (n_ommatidia,) array or None, added to each ommatidium's
            luminance (0–1 scale) before the photoreceptors (sensor noise)

        Returns
        -------
        dict
            ``wfi``: the wide-field neuron (arbitrary units, luminance² scale; sign as in
            the module docstring); ``stripe_angle``: σ (rad), NaN if no stripe is seen;
            ``forward_flow``: the translation neuron (same units, > 0 for forward
            translation; :class:`TranslationNeuron`); with the bank on, each HS/VS cell
            by its column name (:data:`flycore.lptc.COLUMNS`).
        """
        R = np.asarray(R_world_from_head, dtype=np.float64)
        self._look_into(position, R)
        _luminance(self._rgb, self._lum)
        if luminance_noise is not None:
            self._lum += np.asarray(luminance_noise, dtype=np.float32)
        v = self.photoreceptors.step(self._lum)
        self._emd = self.emds.step(v)
        wfi = self.wide_field(self._emd)
        up = R[2] if self.params.stripe_uses_attitude else None  # world z in the head frame
        out = {"wfi": wfi, "stripe_angle": self.stripe.step(self._rgb, up),
               "forward_flow": self.translation(self._emd)}
        if self.lptc is not None:
            out.update(self.lptc.outputs(self._emd))
        return out

    def _look_into(self, position: np.ndarray, R: np.ndarray) -> None:
        self.renderer.render_into(position, R, self._pixels)
        self.eye.sample_planar_into(self._pixels, self._rgb)

    def look(self, position: np.ndarray, R_world_from_head: np.ndarray) -> np.ndarray:
        """The ommatidia's RGB (n, 3) at a head pose (as in `step`), without advancing the
        photoreceptors or EMDs — a view for display, not a sample of the motion pathway."""
        self._look_into(position, np.asarray(R_world_from_head, dtype=np.float64))
        return self._rgb.copy()

    @property
    def ommatidia(self) -> np.ndarray:
        """RGB (n, 3) on the ommatidia at the last step (a copy)."""
        return self._rgb.copy()

    @property
    def emd_outputs(self) -> np.ndarray:
        """All EMD outputs (E,) at the last step (a copy)."""
        return self._emd.copy()

    def cubemap(self) -> np.ndarray:
        """The last rendered cubemap, (6, N, N, 3) float32."""
        n = self.params.face_size
        return np.ascontiguousarray(self._pixels.T).reshape(6, n, n, 3)
