"""Eye maps: which ommatidia the compound eye has, and where each one looks.

Two maps, chosen by a scenario's ``eye.map``:

* ``paper2006`` (default) — the seed paper's 642 axes of a subdivided icosahedron
  (:func:`flycore.eye.icosphere`), one acceptance angle Δρ = 1.1 × 6.8° for all.
* ``buchner1971`` — *Drosophila*'s measured eye: the 2 × 699 viewing directions of Buchner
  (1971, diploma thesis, Tübingen; the map in Heisenberg & Wolf 1984, *Vision in
  Drosophila*, p. 11, Fig. 2) as digitised by A. D. Straw (strawlab/drosophila_eye_map, BSD
  licence) and used by the authors' next model (Dickson, Straw & Dickinson 2008, AIAA J.
  46:2150, simulator fsee). The table is package data
  (``flycore/data/buchner1971_receptor_directions.csv``, its source and licence in its
  header and beside it); rows 0–698 are the left eye, 699–1397 its mirror image. Both eyes,
  their binocular overlap in front and the blind region behind are as the map gives them.

The measured map comes as directions only; what is built on it here:

* Neighbours: each eye's lattice is the Delaunay triangulation of its directions in a
  stereographic projection about the eye's lateral axis (+y for the left eye), the plane
  Buchner's map is drawn in; a stereographic projection keeps circles circles, so this is
  the spherical Delaunay triangulation. Its outer triangles join ommatidia across the
  eye's rim; an edge longer than 1.5 × the median edge of either end is dropped (48 of
  2,059 per eye). EMDs sit on the remaining edges, within each eye, never across eyes.
* Acceptance: Δρ_i = 1.1 × Δφ_i, Δφ_i the mean angle to ommatidium i's neighbours — the
  rule fsee used (k = 1.1 after Buchner; the paper's ref. 41), with the Gaussian weighting
  G(ζ) = exp(−4 ln 2 ζ²/Δρ²) of Eq. 13 that fsee took from Neumann (2002, BMCV, LNCS
  2525:360).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from importlib import resources
from typing import Literal

import numpy as np
from scipy.spatial import Delaunay

EyeMap = Literal["paper2006", "buchner1971"]
EYE_MAPS: tuple[str, ...] = ("paper2006", "buchner1971")
BUCHNER_PER_EYE = 699  # ommatidia per eye in Buchner's map (strawlab/drosophila_eye_map)
RIM_EDGE_FACTOR = 1.5  # drop lattice edges longer than this × either end's median edge


@dataclass(frozen=True)
class EyeLattice:
    """An eye map as :class:`flycore.eye.CompoundEye` uses it.

    Attributes
    ----------
    axes : (n, 3) float64 unit viewing directions, head frame (FLU)
    edges : (E, 2) int64 neighbour pairs (i < j), within one eye
    side : (n,) int8, +1 left eye, −1 right eye
    delta_phi : (n,) float64 rad, mean angle to each ommatidium's neighbours
    """

    axes: np.ndarray
    edges: np.ndarray
    side: np.ndarray
    delta_phi: np.ndarray


@cache
def buchner1971_directions() -> np.ndarray:
    """The table's 1,398 unit viewing directions (head frame FLU; read-only array)."""
    path = resources.files("flycore") / "data" / "buchner1971_receptor_directions.csv"
    with path.open() as f:
        d = np.loadtxt(f, delimiter=",", comments="#", dtype=np.float64)
    d /= np.linalg.norm(d, axis=1, keepdims=True)  # unit to 1e-12 in the file already
    d.setflags(write=False)
    return d


def stereographic(directions: np.ndarray, pole: np.ndarray) -> np.ndarray:
    """Plane coordinates (n, 2) of unit directions projected stereographically about
    ``pole`` (the pole maps to the origin, its antipode to infinity)."""
    pole = np.asarray(pole, dtype=np.float64)
    u = np.cross(pole, [0.0, 0.0, 1.0] if abs(pole[2]) < 0.9 else [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    w = np.cross(pole, u)
    c = directions @ pole
    scale = 2.0 / (1.0 + c)  # r = 2 tan(colatitude/2), the colatitude from the pole
    return np.stack([scale * (directions @ u), scale * (directions @ w)], axis=1)


def lattice_edges(directions: np.ndarray, pole: np.ndarray,
                  factor: float = RIM_EDGE_FACTOR) -> np.ndarray:
    """Neighbour pairs (E, 2) of one eye: the Delaunay triangulation in the stereographic
    projection about ``pole``, less the rim's long edges (see the module docstring)."""
    tri = Delaunay(stereographic(directions, pole))
    s = tri.simplices
    e = np.sort(np.concatenate([s[:, [0, 1]], s[:, [1, 2]], s[:, [2, 0]]]), axis=1)
    e = np.unique(e, axis=0)
    angle = np.arccos(np.clip(np.sum(directions[e[:, 0]] * directions[e[:, 1]], 1), -1, 1))
    n = len(directions)
    median = np.array([np.median(angle[(e[:, 0] == i) | (e[:, 1] == i)]) for i in range(n)])
    keep = angle <= factor * np.minimum(median[e[:, 0]], median[e[:, 1]])
    return e[keep].astype(np.int64)


def mean_neighbour_angles(axes: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Δφ_i (rad): the mean angle between ommatidium i's axis and its neighbours'."""
    angle = np.arccos(np.clip(np.sum(axes[edges[:, 0]] * axes[edges[:, 1]], 1), -1.0, 1.0))
    n = len(axes)
    total = np.bincount(edges.ravel(), weights=np.repeat(angle, 2), minlength=n)
    count = np.bincount(edges.ravel(), minlength=n)
    return total / np.maximum(count, 1)


@cache
def buchner1971() -> EyeLattice:
    """Buchner's map with its lattice and per-ommatidium Δφ (cached; arrays read-only)."""
    d = buchner1971_directions()
    n = BUCHNER_PER_EYE
    left = lattice_edges(d[:n], np.array([0.0, 1.0, 0.0]))
    edges = np.concatenate([left, left + n])  # the right eye is the left's mirror image
    side = np.concatenate([np.ones(n, np.int8), -np.ones(len(d) - n, np.int8)])
    lattice = EyeLattice(d, edges, side, mean_neighbour_angles(d, edges))
    for a in (lattice.edges, lattice.side, lattice.delta_phi):
        a.setflags(write=False)
    return lattice


def lattice_for(eye_map: str) -> EyeLattice | None:
    """The measured lattice of ``eye_map``, or None for the paper's icosphere."""
    if eye_map == "paper2006":
        return None
    if eye_map == "buchner1971":
        return buchner1971()
    raise ValueError(f"unknown eye map {eye_map!r}; known: {', '.join(EYE_MAPS)}")


def side_of(axes: np.ndarray, lattice: EyeLattice | None) -> np.ndarray:
    """+1/−1 per ommatidium: its eye (a measured map) or the sign of y (the icosphere, 0 on
    the mid-sagittal plane)."""
    if lattice is not None:
        return lattice.side.astype(np.float64)
    return np.sign(np.round(axes[:, 1], 9))

