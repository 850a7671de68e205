"""A bank of lobula-plate tangential cells (LPTCs): HS and VS cells as matched filters.

Krapp & Hengstenberg (1996, Nature 384:463) mapped the local preferred directions and
motion sensitivities of blowfly HS and VS cells over the eye: each cell's map resembles
the optic flow of one self-rotation, so a cell sums its elementary motion detectors
weighted by how well each matches that flow — a matched filter (Franz & Krapp 2000, Biol.
Cybern. 83:185). Here each cell, on one eye:

* has a receptive-field window w(d) over its own eye's EMDs (a Gaussian in azimuth and
  elevation about a centre);
* has a design axis ``a`` (unit, head frame): the self-rotation of the fly that excites
  it most. Its response to a self-rotation Ω is, while the EMDs answer linearly (image
  speeds well below the EMD's temporal-frequency optimum), R ∝ Ω · a: a cosine of the
  angle between Ω and a;
* weights EMD e (pair A → B, mid-direction d_e, baseline b_e = B − A) by
  c_e = −w(d_e) k_e·u with k_e = d_e × b_e and u = M⁻¹a, M = Σ_e w(d_e) k_e k_eᵀ. A
  linear EMD answers the image flow −Ω × d with ∝ (−Ω × d_e)·b_e = −Ω·k_e, so
  R ∝ Σ c_e (−Ω·k_e) = Ωᵀ M u = Ω · a exactly. The local preferred directions are the
  flow of self-rotation about u — a rotation, as Krapp & Hengstenberg found — with u
  tilted from a just enough that the cell's window and the eye's uneven lattice do not
  tilt its preferred axis. Weights are scaled to Σ|c_e| = 1 (a weighted mean of EMDs,
  the wide-field neuron's units).

Both eyes carry the same cells, mirror images of each other (``_left``/``_right``).

Which cells, and where (sources; what is chosen rather than measured is marked):

* VS1–VS10 respond to downward motion in their receptive fields (Hengstenberg 1982;
  Krapp & Hengstenberg 1996), whose centres run from the front of the eye (VS1) to its
  side and back (VS10), so their preferred self-rotations lie about horizontal axes —
  VS1 near pitch, the lateral cells near roll (Krapp, Hengstenberg & Hengstenberg 1998,
  J. Neurophysiol. 79:1902). *Chosen:* left VS k's window is centred at azimuth
  15°·(k − 1) (0° to 135°) on the equator, σ 25° in azimuth and 60° in elevation (a tall
  strip); its axis is the horizontal axis at azimuth 15°·(k − 1) − 90° — the self-rotation
  that moves the window's centre straight down.
* HSN, HSE, HSS (north, equatorial, south) respond to front-to-back horizontal motion on
  their own eye (Hausen 1982; Krapp & Hengstenberg 1996): the left cells to the fly
  yawing right. *Chosen:* windows centred at azimuth 60°, elevation +35°, 0°, −35°,
  σ 45° in azimuth and 20° in elevation; axis −z (left), +z (right) — pure yaw, so they do
  not answer pitch or roll in the linear range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SIDES = ("left", "right")
HS_CELLS = ("hsn", "hse", "hss")
VS_CELLS = tuple(f"vs{k}" for k in range(1, 11))

# Receptive fields, left eye (azimuth, elevation of the centre; σ_azimuth, σ_elevation),
# degrees. Chosen, see the module docstring.
HS_FIELDS = {"hsn": (60.0, 35.0, 45.0, 20.0), "hse": (60.0, 0.0, 45.0, 20.0),
             "hss": (60.0, -35.0, 45.0, 20.0)}
VS_FIELDS = {f"vs{k}": (15.0 * (k - 1), 0.0, 25.0, 60.0) for k in range(1, 11)}


def column(cell: str, side: str) -> str:
    """Recorded column of a cell: ``lptc_hsn_left``, ``lptc_vs3_right``, …"""
    return f"lptc_{cell}_{side}"


COLUMNS = [column(c, s) for c in HS_CELLS + VS_CELLS for s in SIDES]


@dataclass(frozen=True)
class CellDesign:
    """One cell: its eye (+1 left, −1 right), receptive-field window (rad) and design axis
    (the fly's self-rotation, head frame, that excites it most)."""

    name: str
    side: int
    azimuth: float
    elevation: float
    width_azimuth: float
    width_elevation: float
    axis: tuple[float, float, float]

    @property
    def column(self) -> str:
        return column(self.name, SIDES[0] if self.side > 0 else SIDES[1])


def designs() -> list[CellDesign]:
    """All cells in `COLUMNS` order; the right eye's are the left's mirror images."""
    out = []
    for name in HS_CELLS + VS_CELLS:
        az, el, s_az, s_el = map(math.radians, (HS_FIELDS | VS_FIELDS)[name])
        if name in HS_FIELDS:
            axis = np.array([0.0, 0.0, -1.0])  # the fly yawing right (clockwise from above)
        else:
            axis = np.array([math.cos(az - math.pi / 2), math.sin(az - math.pi / 2), 0.0])
        for side in (1, -1):
            # Mirror y → −y: a direction's y flips; a rotation axis (a pseudovector) is
            # mirrored and negated.
            a = axis if side > 0 else -axis * np.array([1.0, -1.0, 1.0])
            out.append(CellDesign(name, side, side * az, el, s_az, s_el,
                                  tuple(float(x) for x in a + 0.0)))
    return out


def _window(d: np.ndarray, cell: CellDesign) -> np.ndarray:
    """Gaussian receptive-field window at unit directions d (n, 3)."""
    az = np.arctan2(d[:, 1], d[:, 0])
    el = np.arcsin(np.clip(d[:, 2], -1.0, 1.0))
    daz = np.angle(np.exp(1j * (az - cell.azimuth)))  # wrapped to (−π, π]
    return np.exp(-0.5 * ((daz / cell.width_azimuth) ** 2
                          + ((el - cell.elevation) / cell.width_elevation) ** 2))


class LPTCBank:
    """HS and VS cells (see the module docstring) on an eye's EMDs.

    Parameters
    ----------
    axes : (n, 3) ommatidium axes, head frame
    edges : (E, 2) EMD pairs (A, B), as :class:`flycore.motion_vision.EMDArray`
    side : (n,) +1 left eye, −1 right eye (0: on the mid-sagittal plane, in neither)

    Attributes
    ----------
    cells : list of CellDesign, in `COLUMNS` order
    weights : (n_cells, E) float32, c_e of each cell
    local_axes : (n_cells, 3) u of each cell (its local preferred directions are the flow
        of self-rotation about u)
    """

    def __init__(self, axes: np.ndarray, edges: np.ndarray, side: np.ndarray) -> None:
        axes = np.asarray(axes, dtype=np.float64)
        edges = np.asarray(edges, dtype=np.int64)
        a, b = axes[edges[:, 0]], axes[edges[:, 1]]
        mid = (a + b) / np.linalg.norm(a + b, axis=1, keepdims=True)
        k = np.cross(mid, b - a)
        edge_side = np.where(side[edges[:, 0]] == side[edges[:, 1]], side[edges[:, 0]], 0)
        self.cells = designs()
        self.weights = np.zeros((len(self.cells), len(edges)), dtype=np.float32)
        self.local_axes = np.zeros((len(self.cells), 3))
        for i, cell in enumerate(self.cells):
            w = _window(mid, cell) * (edge_side == cell.side)
            m = (k * w[:, None]).T @ k
            u = np.linalg.solve(m, np.asarray(cell.axis))
            c = -w * (k @ u)
            self.weights[i] = c / np.abs(c).sum()
            self.local_axes[i] = u / np.linalg.norm(u)
        self.columns = [c.column for c in self.cells]

    def __call__(self, emd: np.ndarray) -> np.ndarray:
        """All cells' outputs (n_cells,) from the EMD outputs (E,)."""
        return self.weights @ np.asarray(emd, dtype=np.float32)

    def outputs(self, emd: np.ndarray) -> dict[str, float]:
        """{column: output} from the EMD outputs (E,)."""
        return dict(zip(self.columns, map(float, self(emd)), strict=True))


def hs_yaw_signal(outputs: dict[str, float]) -> float:
    """The bank's yaw signal for Eqs. 37–38: the mean of the left HS cells minus that of the
    right, halved. It has the wide-field neuron's sign (> 0 for image motion counter-
    clockwise seen from above, the fly turning right; > 0 nearer the left wall in forward
    flight, where the left eye's front-to-back motion is faster)."""
    left = [outputs[column(c, "left")] for c in HS_CELLS]
    right = [outputs[column(c, "right")] for c in HS_CELLS]
    return 0.5 * (sum(left) - sum(right)) / len(HS_CELLS)
