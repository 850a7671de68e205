"""Compound-eye optics: ommatidial axes, Gaussian acceptance and the cubemap weight map.

Paper §II.C.1: the optical axes are the vertices of a regular icosahedron whose triangles are
each divided into four, three times over, with the new vertices projected to the unit sphere
— 642 ommatidia "arranged nearly uniformly around the unit sphere". Each ommatidium low-pass
filters the scene with the Gaussian acceptance function of Eq. 13,
``G(ζ) = exp(−4 ln 2 ζ²/Δρ²)``, with the acceptance angle ``Δρ = k Δφ``, ``k = 1.1``
(Buchner, paper ref. 41) and ``Δφ = 6.8°``; its intensity is the pre-computed weight map times
the environment cubemap (paper Fig. 7 caption).

Frames. Axes are unit vectors in the head frame (FLU: x forward, y left, z dorsal). The
icosahedron is in its standard orientation (vertices at cyclic permutations of (0, ±1, ±φ)),
which is symmetric under y → −y, so the eye is left–right mirror-symmetric, and a subdivision
vertex lies straight ahead (+x).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
from numba import njit
from scipy.spatial import cKDTree

from flycore.eye_map import EyeLattice
from flycore.render import cubemap_directions, cubemap_solid_angles

DELTA_PHI = math.radians(6.8)  # inter-ommatidial angle for the optics, paper §II.C.1
ACCEPTANCE_K = 1.1  # Δρ = k Δφ, Buchner (paper ref. 41) for Drosophila, paper §II.C.1
CUTOFF = 2.0  # weight-map cut-off radius in units of Δρ; see CompoundEye


def icosphere(subdivisions: int = 3, project_each_level: bool = False):
    """Vertices and triangles of a subdivided regular icosahedron, projected to the unit sphere.

    Each triangle is split into four at its edge midpoints, ``subdivisions`` times. By default
    the midpoints are taken on the flat triangles and every vertex is projected to the sphere
    at the end; the adjacent-axis angles then span 6.85°–9.44° for three subdivisions, which
    matches the paper's "6.8°–9.3°" (§II.C.1) at the low end, where Δφ = 6.8° comes from.
    With ``project_each_level`` the midpoints are re-projected after every level (a more
    uniform 7.9°–9.4°).

    Returns
    -------
    vertices : (10·4ⁿ + 2, 3) float64 unit vectors (642 for n = 3)
    faces : (20·4ⁿ, 3) int64 vertex indices
    """
    phi = (1.0 + math.sqrt(5.0)) / 2.0
    base = []
    for a in (-1.0, 1.0):
        for b in (-phi, phi):
            base += [(0.0, a, b), (a, b, 0.0), (b, 0.0, a)]
    verts = [np.asarray(v) / math.hypot(*v) for v in base]
    v0 = np.asarray(verts)
    d = np.linalg.norm(v0[:, None] - v0[None], axis=-1)
    edge = d[d > 1e-9].min()
    adj = np.abs(d - edge) < 1e-6
    faces = [
        (i, j, k)
        for i in range(12)
        for j in range(i + 1, 12)
        for k in range(j + 1, 12)
        if adj[i, j] and adj[j, k] and adj[i, k]
    ]

    def midpoint(i: int, j: int, cache: dict[tuple[int, int], int]) -> int:
        key = (min(i, j), max(i, j))  # each edge's midpoint is made once per level
        if key not in cache:
            m = 0.5 * (verts[i] + verts[j])
            verts.append(m / np.linalg.norm(m) if project_each_level else m)
            cache[key] = len(verts) - 1
        return cache[key]

    for _ in range(subdivisions):
        cache: dict[tuple[int, int], int] = {}
        new = []
        for i, j, k in faces:
            a, b, c = midpoint(i, j, cache), midpoint(j, k, cache), midpoint(k, i, cache)
            new += [(i, a, c), (j, b, a), (k, c, b), (a, b, c)]
        faces = new
    v = np.asarray(verts)
    return v / np.linalg.norm(v, axis=1, keepdims=True), np.asarray(faces, dtype=np.int64)


def mesh_edges(faces: np.ndarray) -> np.ndarray:
    """Unique undirected edges ``(E, 2)`` (i < j, sorted) of a triangle mesh."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e.sort(axis=1)
    return np.unique(e, axis=0)


def acceptance(zeta: np.ndarray, delta_rho: float) -> np.ndarray:
    """Gaussian acceptance ``G(ζ) = exp(−4 ln 2 ζ²/Δρ²)`` (paper Eq. 13); ζ, Δρ in rad."""
    return np.exp(-4.0 * math.log(2.0) * np.square(zeta) / delta_rho**2)


@njit(cache=True, fastmath=True, error_model="numpy")
def _sample_runs(run_ptr, run_start, run_len, run_w, weights, pixels, out) -> None:
    """``out[o, c] = Σ_j W[o, j] pixels[c, j]``, the weight map stored as runs of columns.

    A row's non-zeros are runs of consecutive pixels (the acceptance disc crosses each face
    row once), so each run is a dense dot product that vectorises. Indices are unsigned: no
    negative-index wraparound checks in the inner loop.
    """
    r_px, g_px, b_px = pixels[0], pixels[1], pixels[2]
    for o in range(out.shape[0]):
        acc_r = np.float32(0.0)
        acc_g = np.float32(0.0)
        acc_b = np.float32(0.0)
        for r in range(run_ptr[o], run_ptr[o + 1]):
            s = run_start[r]
            w0 = run_w[r]
            for j in range(run_len[r]):
                w = weights[w0 + j]
                acc_r += w * r_px[s + j]
                acc_g += w * g_px[s + j]
                acc_b += w * b_px[s + j]
        out[o, 0] = acc_r
        out[o, 1] = acc_g
        out[o, 2] = acc_b


class CompoundEye:
    """642 ommatidia (or a measured eye map's) with Gaussian acceptance, sampling a
    head-aligned cubemap.

    Parameters
    ----------
    face_size : int
        Cubemap face edge N (pixels), as rendered by :class:`flycore.render.CubemapRenderer`.
    delta_phi : float, rad
        Inter-ommatidial angle used for the optics, Δφ = 6.8° (paper §II.C.1).
    k : float
        Acceptance factor, Δρ = k Δφ, k = 1.1 (paper §II.C.1, ref. 41).
    cutoff : float
        Radius, in units of Δρ, beyond which the weight map is truncated. The default 2Δρ
        (15°) keeps all but G(2Δρ) = 2⁻¹⁶ ≈ 1.5e-5 of each ommatidium's acceptance: on the
        sphere the Gaussian's mass outside radius ζ is ≈ G(ζ) itself. 1.5Δρ would halve the
        non-zeros and the cost but drop 2⁻⁹ ≈ 0.2 % of the weight.
    subdivisions : int
        Icosahedron subdivisions; 3 gives the paper's 642 ommatidia.
    project_each_level : bool
        Subdivision variant, see :func:`icosphere` (default: the paper's angle range).
    lattice : flycore.eye_map.EyeLattice or None
        A measured eye map instead of the icosphere (``delta_phi`` and ``subdivisions``
        are then unused): its axes and neighbours, Δρ_i = k Δφ_i per ommatidium.

    Attributes
    ----------
    axes : (n, 3) float64
        Unit optical axes, head frame.
    edges : (E, 2) int64
        Adjacent ommatidium pairs of the subdivided mesh (E = 1920 for 642 ommatidia).
    neighbour_angles : (E,) float64, rad
        Angle between the axes of each adjacent pair.
    weights : scipy.sparse.csr_matrix, float32, (n, 6N²)
        Row o: G(ζ) × pixel solid angle over the pixels within the cut-off, normalised to sum
        to 1. Columns follow the renderer's flat pixel index.
    """

    def __init__(
        self,
        face_size: int = 64,
        delta_phi: float = DELTA_PHI,
        k: float = ACCEPTANCE_K,
        cutoff: float = CUTOFF,
        subdivisions: int = 3,
        project_each_level: bool = False,
        lattice: EyeLattice | None = None,
    ) -> None:
        if not (delta_phi > 0 and k > 0 and cutoff > 0):
            raise ValueError("delta_phi, k and cutoff must be positive")
        self.face_size = int(face_size)
        self.cutoff = float(cutoff)
        if lattice is None:
            self.delta_phi = float(delta_phi)
            self.delta_rho = float(k * delta_phi)
            self.axes, self.faces = icosphere(subdivisions, project_each_level)
            self.edges = mesh_edges(self.faces)
        else:  # a measured eye map: its own axes, neighbours and Δφ per ommatidium
            self.delta_phi = np.asarray(lattice.delta_phi)
            self.delta_rho = k * self.delta_phi
            self.axes, self.edges, self.faces = lattice.axes, lattice.edges, None
        a, b = self.axes[self.edges[:, 0]], self.axes[self.edges[:, 1]]
        self.neighbour_angles = np.arccos(np.clip(np.sum(a * b, axis=1), -1.0, 1.0))
        self.weights = self._weight_map()
        self._compile_runs()
        self._tree: cKDTree | None = None
        self._planar = np.empty((3, self.weights.shape[1]), dtype=np.float32)

    @property
    def n_ommatidia(self) -> int:
        """Number of ommatidia (642 for three subdivisions)."""
        return self.axes.shape[0]

    def _weight_map(self) -> sp.csr_matrix:
        dirs = cubemap_directions(self.face_size).reshape(-1, 3)
        omega = cubemap_solid_angles(self.face_size).reshape(-1)
        rho = np.broadcast_to(self.delta_rho, len(self.axes))  # one Δρ, or one per ommatidium
        chord = [2.0 * math.sin(self.cutoff * float(r) / 2.0) for r in rho]
        tree = cKDTree(dirs)
        rows, cols, vals = [], [], []
        for o, axis in enumerate(self.axes):
            idx = np.sort(np.asarray(tree.query_ball_point(axis, chord[o]), dtype=np.int64))
            zeta = np.arccos(np.clip(dirs[idx] @ axis, -1.0, 1.0))
            w = acceptance(zeta, rho[o]) * omega[idx]
            rows.append(np.full(idx.size, o))
            cols.append(idx)
            vals.append(w / w.sum())
        w = sp.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(self.axes.shape[0], dirs.shape[0]),
        )
        w.sort_indices()
        return w.astype(np.float32)

    def _compile_runs(self) -> None:
        """Split each CSR row into runs of consecutive pixel indices for :func:`_sample_runs`."""
        w = self.weights
        idx = w.indices.astype(np.int64)
        new_run = np.ones(idx.size, dtype=bool)
        new_run[1:] = idx[1:] != idx[:-1] + 1
        new_run[w.indptr[:-1][np.diff(w.indptr) > 0]] = True  # a row always starts a run
        starts = np.flatnonzero(new_run)
        lengths = np.diff(np.append(starts, idx.size))
        row_of_run = np.searchsorted(w.indptr, starts, side="right") - 1
        ptr = np.zeros(w.shape[0] + 1, dtype=np.int64)
        np.add.at(ptr, row_of_run + 1, 1)
        u32 = np.uint32  # unsigned (no wraparound checks) and small (the frame fits in L2)
        self._run_ptr = np.cumsum(ptr).astype(u32)
        self._run_start = idx[starts].astype(u32)
        self._run_len = lengths.astype(u32)
        self._run_w = starts.astype(u32)
        self._run_weights = np.ascontiguousarray(w.data, dtype=np.float32)

    @property
    def n_runs(self) -> int:
        """Runs of consecutive pixels in the weight map (for the benchmark's report)."""
        return int(self._run_start.size)

    def sample_planar_into(self, pixels: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Ommatidium RGB from a planar cubemap ``(3, 6N²)`` float32 into ``out`` (n, 3)."""
        _sample_runs(
            self._run_ptr,
            self._run_start,
            self._run_len,
            self._run_w,
            self._run_weights,
            pixels,
            out,
        )
        return out

    def sample(self, cubemap: np.ndarray) -> np.ndarray:
        """Intensity on each ommatidium: the weight map times the cubemap, per channel.

        Parameters
        ----------
        cubemap : (6, N, N, C) or (6N², C) array
            As returned by :meth:`flycore.render.CubemapRenderer.render` (C = 3, RGB).

        Returns
        -------
        (n, 3) float32 array
            RGB on each ommatidium (0..1 for a 0..1 cubemap).
        """
        c = np.asarray(cubemap)
        n_pix = self.weights.shape[1]
        if c.size != n_pix * 3:
            raise ValueError(f"cubemap has {c.size} values; expected 6·{self.face_size}²·3")
        self._planar[...] = c.reshape(n_pix, 3).T
        out = np.empty((self.n_ommatidia, 3), dtype=np.float32)
        return self.sample_planar_into(self._planar, out)

    def _nearest(self) -> cKDTree:
        if self._tree is None:
            self._tree = cKDTree(self.axes)
        return self._tree

    def mercator_image(
        self,
        values: np.ndarray,
        width: int = 360,
        height: int = 180,
        max_elevation: float = math.radians(80.0),
        vmin: float = 0.0,
        vmax: float = 1.0,
    ) -> np.ndarray:
        """Ommatidium values in a Mercator projection, as in the paper's Figure 7.

        Column → azimuth from +180° (left edge: behind, via the fly's left) through 0° (centre:
        straight ahead) to −180° (right edge), so the fly's left field is on the left. Row →
        elevation, Mercator-spaced from +``max_elevation`` (top) to −``max_elevation``. Each
        pixel takes the value of its nearest ommatidium.

        Parameters
        ----------
        values : (n,) or (n, 3) array
            Grey or RGB value per ommatidium, mapped from [vmin, vmax] to 0..255.
        width, height : int
            Image size (pixels).
        max_elevation : float, rad
            Elevation of the top and bottom rows (Mercator diverges at ±90°).

        Returns
        -------
        (height, width, 3) uint8 array
        """
        v = np.asarray(values, dtype=np.float64)
        if v.shape[0] != self.n_ommatidia:
            raise ValueError(f"values must have {self.n_ommatidia} rows, got {v.shape[0]}")
        if v.ndim == 1:
            v = np.repeat(v[:, None], 3, axis=1)
        az = math.pi - 2.0 * math.pi * (np.arange(width) + 0.5) / width
        y_max = math.log(math.tan(math.pi / 4.0 + max_elevation / 2.0))
        y = y_max - 2.0 * y_max * (np.arange(height) + 0.5) / height
        el = 2.0 * np.arctan(np.exp(y)) - math.pi / 2.0
        ce = np.cos(el)[:, None]
        d = np.stack(
            [
                ce * np.cos(az)[None, :],
                ce * np.sin(az)[None, :],
                np.repeat(np.sin(el)[:, None], width, 1),
            ],
            axis=-1,
        )
        _, nearest = self._nearest().query(d.reshape(-1, 3))
        scaled = (v[nearest] - vmin) / (vmax - vmin)
        img = np.clip(np.rint(255.0 * scaled), 0, 255).astype(np.uint8)
        return img.reshape(height, width, 3)


def luminance(rgb: np.ndarray) -> np.ndarray:
    """Luminance for the motion pathway: the mean of R, G and B.

    Fly motion vision is fed by the broad-band outer photoreceptors R1–6 (sensitive from UV
    to green), so an equal-weight mean stands in for their spectral sensitivity; a grey scene
    keeps its grey level.
    """
    return np.asarray(rgb, dtype=np.float32).mean(axis=-1)
