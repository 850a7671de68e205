"""Cubemap rendering of a :class:`~flycore.scene.Scene` by ray casting (paper §II.D.1).

The paper's engine (Open Scene Graph) renders "six images such that a cube of snapshots is
formed around the simulated fly's position and orientation". Here the scene is analytic, so
each cubemap pixel is a ray cast in a compiled kernel on the CPU: nearest hit among the
primitives, its texture colour, or the sky if nothing is hit. Each pixel's unit direction in
the head frame is computed once; per frame it is rotated to the world frame.

Faces (index, axis of the head frame, FLU: x forward, y left, z dorsal):

====  =====  ========================  ==========================
face  axis   image right (+a)          image up (+b)
====  =====  ========================  ==========================
0     +x     −y (fly's right)          +z
1     −x     +y                        +z
2     +y     +x                        +z
3     −y     −x                        +z
4     +z     +y                        +x (forward at the top)
5     −z     −y                        +x
====  =====  ========================  ==========================

Pixel ``[face, i, j]`` (row ``i`` from the top, column ``j`` from the left, ``N = face_size``)
looks along ``normalize(axis + a·right + b·up)`` with ``a = (2j + 1)/N − 1`` and
``b = 1 − (2i + 1)/N``: each face is what a pinhole camera with a 90° field of view sees
looking along its axis (right × up = −axis), so the image is never mirrored. The flat pixel
index used by :attr:`CubemapRenderer.directions` and the eye's weight map is
``face·N² + i·N + j``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from flycore.scene import (
    PRIM_RECT,
    TEX_CHECKER,
    TEX_RANDOM,
    TEX_RANDOM_GREY,
    TEX_SINE,
    TEX_SOLID,
    TEX_SQUARE,
    CompiledScene,
    Scene,
    compile_scene,
)

# (axis, image right, image up) per face, head frame; see the module docstring.
FACE_AXES = np.array(
    [
        [[1, 0, 0], [0, -1, 0], [0, 0, 1]],
        [[-1, 0, 0], [0, 1, 0], [0, 0, 1]],
        [[0, 1, 0], [1, 0, 0], [0, 0, 1]],
        [[0, -1, 0], [-1, 0, 0], [0, 0, 1]],
        [[0, 0, 1], [0, 1, 0], [1, 0, 0]],
        [[0, 0, -1], [0, -1, 0], [1, 0, 0]],
    ],
    dtype=np.float64,
)
FACE_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z")

# No nnan/ninf: the kernel compares against large finite sentinels and must keep NaN semantics.
_FASTMATH = {"contract", "arcp", "nsz", "afn", "reassoc"}
_T_MIN = 1e-9  # m; hits nearer than this are ignored (the eye is not inside a surface)
_NO_HIT = 1e30


def cubemap_directions(face_size: int) -> np.ndarray:
    """Unit direction of every pixel, head frame, shape ``(6, N, N, 3)`` float64."""
    n = face_size
    c = (2.0 * np.arange(n) + 1.0) / n - 1.0
    a = c[None, :]  # columns → image right
    b = -c[:, None]  # rows (top first) → image up
    axis, right, up = FACE_AXES[:, 0], FACE_AXES[:, 1], FACE_AXES[:, 2]
    d = (
        axis[:, None, None, :]
        + a[None, :, :, None] * right[:, None, None, :]
        + b[None, :, :, None] * up[:, None, None, :]
    )
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def cubemap_solid_angles(face_size: int) -> np.ndarray:
    """Exact solid angle (sr) of every pixel, shape ``(6, N, N)``; they sum to 4π.

    A rectangle ``[a0, a1] × [b0, b1]`` on the face plane at unit distance subtends
    ``F(a1, b1) − F(a0, b1) − F(a1, b0) + F(a0, b0)`` with ``F(a, b) = atan(ab / √(1 + a² + b²))``.
    """
    n = face_size
    e = 2.0 * np.arange(n + 1) / n - 1.0
    f = np.arctan(e[:, None] * e[None, :] / np.sqrt(1.0 + e[:, None] ** 2 + e[None, :] ** 2))
    omega = f[1:, 1:] - f[:-1, 1:] - f[1:, :-1] + f[:-1, :-1]
    return np.broadcast_to(omega, (6, n, n)).copy()


_JIT = {"cache": True, "fastmath": _FASTMATH, "error_model": "numpy"}
# error_model="numpy": x/0 gives ±inf instead of raising; the ZeroDivisionError check
# otherwise blocks vectorisation (measured ~20× slower loops here).


@njit(**_JIT, inline="always")
def _hash01(i: int, j: int, seed: int) -> float:
    """A uniform value in [0, 1) from integer cell coordinates (lowbias32 mixing, mod 2³²)."""
    m = 0xFFFFFFFF
    x = (i * 0x27D4EB2F + j * 0x165667B1 + seed * 0x9E3779B9) & m
    x ^= x >> 16
    x = (x * 0x7FEB352D) & m
    x ^= x >> 15
    x = (x * 0x846CA68B) & m
    x ^= x >> 16
    return x * (1.0 / 4294967296.0)


_TAN_PI_8 = np.float32(math.sqrt(2.0) - 1.0)
# Taylor coefficients of atan w = Σ (−1)^k w^(2k+1)/(2k+1), k = 0..6, float32.
_ATAN_C = tuple(np.float32((-1.0) ** k / (2 * k + 1)) for k in range(7))
_PI = np.float32(math.pi)


@njit(**_JIT, inline="always")
def _azimuth(y, x):
    """atan2(y, x) mapped to [0, 2π), float32, branch-free (vectorisable; no libm call).

    Octant reduction to z = min/max in [0, 1]; for z > tan(π/8),
    atan z = π/4 + atan((z − 1)/(z + 1)), so the series runs on |w| ≤ tan(π/8) ≈ 0.414; its
    first omitted term, 0.414¹⁵/15 ≈ 1.2e-7, is at float32 resolution (measured max error
    5.6e-7 rad, one ulp near 2π).
    """
    ax = abs(x)
    ay = abs(y)
    z = min(ax, ay) / max(max(ax, ay), np.float32(1e-30))
    reduce = z > _TAN_PI_8
    w = (z - np.float32(1.0)) / (z + np.float32(1.0)) if reduce else z
    w2 = w * w
    c = _ATAN_C
    p = c[6]
    p = c[5] + w2 * p
    p = c[4] + w2 * p
    p = c[3] + w2 * p
    p = c[2] + w2 * p
    p = c[1] + w2 * p
    p = c[0] + w2 * p
    a = w * p + (np.float32(0.25) * _PI if reduce else np.float32(0.0))
    a = np.float32(0.5) * _PI - a if ay > ax else a
    a = _PI - a if x < np.float32(0.0) else a
    return np.float32(2.0) * _PI - a if y < np.float32(0.0) else a


# Every pass below works on pixels lo:hi of planar per-pixel arrays and touches only a few
# arrays, so LLVM vectorises it; the caller walks the cubemap in blocks of _BLOCK pixels, whose
# arrays stay in L1.
_BLOCK = 512


@njit(**_JIT)
def _rect_pass(lo, hi, hx, hy, hz, an, au, av, num, eu, ev, hu, hv, sided, k, t_best, hit):
    """Nearest-hit update for one rectangle (or plane).

    ``an, au, av`` (3,) are Rᵀn̂, Rᵀû, Rᵀv̂, so d·n̂ = an·h for a head direction h; ``num`` is
    (point − o)·n̂ (m); ``eu, ev`` the eye's (u, v) relative to the extent centre (m).
    """
    an0, an1, an2 = an[0], an[1], an[2]
    au0, au1, au2 = au[0], au[1], au[2]
    av0, av1, av2 = av[0], av[1], av[2]
    t_min = np.float32(_T_MIN)
    zero = np.float32(0.0)
    base = np.uint64(lo)
    for j in range(np.uint64(hi - lo)):  # unsigned: no wraparound check
        i = base + j
        x, y, z = hx[i], hy[i], hz[i]
        den = an0 * x + an1 * y + an2 * z
        t = num / den
        u = eu + t * (au0 * x + au1 * y + au2 * z)
        v = ev + t * (av0 * x + av1 * y + av2 * z)
        if (t > t_min) & (t < t_best[j]) & (abs(u) <= hu) & (abs(v) <= hv) & (den * sided <= zero):
            t_best[j] = t
            hit[j] = k


@njit(**_JIT)
def _cylinder_pass(lo, hi, hx, hy, hz, r0, r1, r2, fx, fy, c, oz, z_lo, z_hi, k, t_best, hit):
    """Nearest-hit update for one vertical cylinder.

    ``r0, r1, r2`` (3,) are the rows of R_world_from_head; ``fx, fy`` the eye's offset from the
    axis (m); ``c = fx² + fy² − radius²``; ``z_lo, z_hi`` the wall's z-range (m).
    """
    t_min = np.float32(_T_MIN)
    zero = np.float32(0.0)
    base = np.uint64(lo)
    for j in range(np.uint64(hi - lo)):  # unsigned: no wraparound check
        i = base + j
        x, y, z = hx[i], hy[i], hz[i]
        dx = r0[0] * x + r0[1] * y + r0[2] * z
        dy = r1[0] * x + r1[1] * y + r1[2] * z
        dz = r2[0] * x + r2[1] * y + r2[2] * z
        a = dx * dx + dy * dy
        b = fx * dx + fy * dy
        disc = b * b - a * c
        sq = math.sqrt(max(disc, zero))
        t0 = (-b - sq) / a  # near root, then the far one (the wall seen from inside)
        t1 = (-b + sq) / a
        z0 = oz + t0 * dz
        z1 = oz + t1 * dz
        ok0 = (t0 > t_min) & (z0 >= z_lo) & (z0 <= z_hi)
        ok1 = (t1 > t_min) & (z1 >= z_lo) & (z1 <= z_hi)
        t = t0 if ok0 else t1
        if (disc >= zero) & (ok0 | ok1) & (t < t_best[j]):
            t_best[j] = t
            hit[j] = k


@njit(**_JIT)
def _rect_uv(lo, hi, hx, hy, hz, t_best, au, av, u0, v0, uu, vv) -> None:
    """Texture coordinates (m) of the nearest-hit points on a rectangle; (u0, v0) = the eye's."""
    base = np.uint64(lo)
    for j in range(np.uint64(hi - lo)):  # unsigned: no wraparound check
        i = base + j
        x, y, z = hx[i], hy[i], hz[i]
        t = t_best[j]
        uu[j] = u0 + t * (au[0] * x + au[1] * y + au[2] * z)
        vv[j] = v0 + t * (av[0] * x + av[1] * y + av[2] * z)


@njit(**_JIT)
def _cylinder_uv(lo, hi, hx, hy, hz, t_best, r0, r1, r2, fx, fy, oz, radius, uu, vv) -> None:
    """Texture coordinates on a cylinder: u = radius·azimuth, v = z (m)."""
    base = np.uint64(lo)
    for j in range(np.uint64(hi - lo)):  # unsigned: no wraparound check
        i = base + j
        x, y, z = hx[i], hy[i], hz[i]
        t = t_best[j]
        px = fx + t * (r0[0] * x + r0[1] * y + r0[2] * z)
        py = fy + t * (r1[0] * x + r1[1] * y + r1[2] * z)
        uu[j] = radius * _azimuth(py, px)
        vv[j] = oz + t * (r2[0] * x + r2[1] * y + r2[2] * z)


@njit(**_JIT)
def _texture_pass(lo, hi, kind, tp, uu, vv, hit, k, mix) -> None:
    """Blend factor m in [0, 1] between primitive k's two colours, where k was hit.

    ``tp`` = (1/scale (1/m), cos orientation, sin orientation, phase in cycles or seed). One
    loop per texture kind, so each is branch-free and vectorised (the sine calls libm).
    """
    inv, c, s, ph = tp[0], tp[1], tp[2], tp[3]
    one = np.float32(1.0)
    half = np.float32(0.5)
    if kind == TEX_CHECKER:
        for j in range(np.uint64(hi - lo)):
            f = np.floor(uu[j] * inv) + np.floor(vv[j] * inv)
            m = f - np.float32(2.0) * np.floor(half * f)  # parity of the cell, 0 or 1
            mix[j] = m if hit[j] == k else mix[j]
    elif kind == TEX_SQUARE:
        for j in range(np.uint64(hi - lo)):
            cyc = (uu[j] * c + vv[j] * s) * inv + ph
            m = one if cyc - np.floor(cyc) >= half else np.float32(0.0)
            mix[j] = m if hit[j] == k else mix[j]
    elif kind == TEX_SINE:
        for j in range(np.uint64(hi - lo)):
            if hit[j] == k:
                cyc = (uu[j] * c + vv[j] * s) * inv + ph
                mix[j] = half + half * math.sin(np.float32(2.0 * math.pi) * cyc)
    elif kind == TEX_RANDOM or kind == TEX_RANDOM_GREY:
        grey = kind == TEX_RANDOM_GREY
        seed = int(ph)
        for j in range(np.uint64(hi - lo)):
            h = _hash01(int(math.floor(uu[j] * inv)), int(math.floor(vv[j] * inv)), seed)
            m = np.float32(h) if grey else (one if h >= 0.5 else np.float32(0.0))
            mix[j] = m if hit[j] == k else mix[j]


@njit(**_JIT)
def _colour_pass(lo, hi, hit, k, mix, c0, dc, solid, out) -> None:
    """RGB of the pixels that hit primitive k: c0 + m·dc per channel (m = 0 when solid)."""
    for ch in range(3):
        a, d = c0[ch], dc[ch]
        o = out[ch]
        if solid:
            base = np.uint64(lo)
            for j in range(np.uint64(hi - lo)):  # unsigned: no wraparound check
                i = base + j
                o[i] = a if hit[j] == k else o[i]
        else:
            base = np.uint64(lo)
            for j in range(np.uint64(hi - lo)):  # unsigned: no wraparound check
                i = base + j
                o[i] = a + mix[j] * d if hit[j] == k else o[i]


@njit(**_JIT)
def _sky_pass(lo, hi, hx, hy, hz, r2, hit, sky, out) -> None:
    """RGB of the pixels that hit nothing, from the world elevation of their ray (d_z)."""
    has_ground = sky[9] != 0.0
    for ch in range(3):
        zen, hor, gnd = sky[ch], sky[3 + ch], sky[6 + ch]
        o = out[ch]
        base = np.uint64(lo)
        for j in range(np.uint64(hi - lo)):  # unsigned: no wraparound check
            i = base + j
            dz = r2[0] * hx[i] + r2[1] * hy[i] + r2[2] * hz[i]
            col = gnd if (has_ground & (dz < 0.0)) else hor + abs(dz) * (zen - hor)
            o[i] = col if hit[j] < 0 else o[i]


@njit(cache=True, error_model="numpy")
def render_kernel(
    dirs_head: np.ndarray,
    rot: np.ndarray,
    origin: np.ndarray,
    prim_kind: np.ndarray,
    geom: np.ndarray,
    tex_kind: np.ndarray,
    tex_param: np.ndarray,
    tex_color: np.ndarray,
    sky: np.ndarray,
    scratch: np.ndarray,
    hit: np.ndarray,
    out: np.ndarray,
) -> None:
    """Cast one ray per pixel and write its RGB, planar, to ``out`` (3, P) float32.

    Parameters
    ----------
    dirs_head : (3, P) float32
        Unit pixel directions, head frame, planar.
    rot : (3, 3) float64
        R_world_from_head.
    origin : (3,) float64, m, world frame
        The eye position.
    prim_kind, geom, tex_kind, tex_param, tex_color, sky
        The arrays of :class:`~flycore.scene.CompiledScene`.
    scratch : (4, _BLOCK) float32, hit : (_BLOCK,) int32
        Work space for one block: nearest-hit distance (m), texture u, v (m), blend; the hit
        primitive. Per-pixel arrays (``dirs_head``, ``out``) are indexed i = lo + j, the
        block's scratch j.
    out : (3, P) float32
        RGB in 0..1.

    Notes
    -----
    Per block of pixels: a nearest-hit pass per primitive, then per primitive its texture
    coordinates, blend and colours, then the sky. Per-pixel arithmetic is float32 (relative
    error 1e-7 on distances and texture coordinates: scenes are metres, textures
    millimetres). A ray parallel to a plane (or vertical, for a cylinder) divides by zero to
    ±inf/NaN, which fails every comparison and so never hits.
    """
    f32 = np.float32
    n_pix = dirs_head.shape[1]
    hx, hy, hz = dirs_head[0], dirs_head[1], dirs_head[2]
    t_best, uu, vv, mix = scratch[0], scratch[1], scratch[2], scratch[3]
    n_prim = prim_kind.shape[0]
    o = origin
    rt = np.ascontiguousarray(rot.T)
    r0 = rot[0].astype(np.float32)
    r1 = rot[1].astype(np.float32)
    r2 = rot[2].astype(np.float32)
    # Per-primitive constants of this pose, float32 (see each pass for their meaning).
    basis = np.zeros((max(n_prim, 1), 3, 3), dtype=np.float32)  # an, au, av
    cst = np.zeros((max(n_prim, 1), 10), dtype=np.float32)
    tpf = np.zeros((max(n_prim, 1), 4), dtype=np.float32)
    c0 = np.zeros((max(n_prim, 1), 3), dtype=np.float32)
    dc = np.zeros((max(n_prim, 1), 3), dtype=np.float32)
    for k in range(n_prim):
        g = geom[k]
        if prim_kind[k] == PRIM_RECT:
            rel = o - g[0:3]  # eye relative to the plane's point (m)
            for j in range(3):
                basis[k, 0, j] = rt[j] @ g[3:6]
                basis[k, 1, j] = rt[j] @ g[6:9]
                basis[k, 2, j] = rt[j] @ g[9:12]
            eu, ev = rel @ g[6:9], rel @ g[9:12]
            cst[k, 0] = -(rel @ g[3:6])  # num
            cst[k, 1], cst[k, 2] = eu - g[12], ev - g[13]
            cst[k, 3], cst[k, 4], cst[k, 5] = g[14], g[15], g[16]
            cst[k, 6], cst[k, 7] = eu, ev
        else:
            fx, fy = o[0] - g[0], o[1] - g[1]
            cst[k, 0], cst[k, 1] = fx, fy
            cst[k, 2] = fx * fx + fy * fy - g[2] * g[2]
            cst[k, 3], cst[k, 4], cst[k, 5] = o[2], g[3], g[4]
        tp = tex_param[k]
        tpf[k, 0], tpf[k, 1], tpf[k, 2] = 1.0 / tp[0], tp[1], tp[2]
        kind = tex_kind[k]
        random = kind == TEX_RANDOM or kind == TEX_RANDOM_GREY
        tpf[k, 3] = tp[3] if random else tp[3] / (2.0 * math.pi)  # seed, or phase in cycles
        for ch in range(3):
            c0[k, ch] = tex_color[k, 0, ch]
            dc[k, ch] = tex_color[k, 1, ch] - tex_color[k, 0, ch]
    skyf = sky.astype(np.float32)
    seen = np.zeros(max(n_prim, 1), dtype=np.int32)
    for lo in range(0, n_pix, _BLOCK):
        hi = min(lo + _BLOCK, n_pix)
        for j in range(np.uint64(hi - lo)):  # unsigned: no wraparound check
            t_best[j] = f32(_NO_HIT)
            hit[j] = -1
        for k in range(n_prim):
            q = cst[k]
            if prim_kind[k] == PRIM_RECT:
                _rect_pass(
                    lo, hi, hx, hy, hz, basis[k, 0], basis[k, 1], basis[k, 2],
                    q[0], q[1], q[2], q[3], q[4], q[5], k, t_best, hit,
                )  # fmt: skip
            else:
                _cylinder_pass(
                    lo, hi, hx, hy, hz, r0, r1, r2, q[0], q[1], q[2], q[3], q[4], q[5],
                    k, t_best, hit,
                )  # fmt: skip
        seen[:] = 0
        for j in range(np.uint64(hi - lo)):
            if hit[j] >= 0:
                seen[hit[j]] = 1
        for k in range(n_prim):
            if seen[k] == 0:
                continue  # primitive k is nowhere the nearest in this block
            q = cst[k]
            solid = tex_kind[k] == TEX_SOLID
            if not solid:
                if prim_kind[k] == PRIM_RECT:
                    _rect_uv(
                        lo, hi, hx, hy, hz, t_best, basis[k, 1], basis[k, 2], q[6], q[7],
                        uu, vv,
                    )  # fmt: skip
                else:
                    _cylinder_uv(
                        lo, hi, hx, hy, hz, t_best, r0, r1, r2, q[0], q[1], q[3],
                        f32(geom[k, 2]), uu, vv,
                    )  # fmt: skip
                _texture_pass(lo, hi, tex_kind[k], tpf[k], uu, vv, hit, k, mix)
            _colour_pass(lo, hi, hit, k, mix, c0[k], dc[k], solid, out)
        _sky_pass(lo, hi, hx, hy, hz, r2, hit, skyf, out)


class CubemapRenderer:
    """Render six head-aligned faces of ``face_size``² pixels around the eye.

    Parameters
    ----------
    scene : Scene or CompiledScene
        What to draw.
    face_size : int
        Pixels per face edge, N. 64 as in strawlab/fsee: 90°/64 = 1.4° at the face centre,
        five pixels across the acceptance angle Δρ = 1.1 × 6.8° = 7.5° (paper §II.C.1).
    """

    def __init__(self, scene: Scene | CompiledScene, face_size: int = 64) -> None:
        if face_size < 2:
            raise ValueError("face_size must be at least 2")
        self.face_size = int(face_size)
        self.compiled = scene if isinstance(scene, CompiledScene) else compile_scene(scene)
        self._dirs = cubemap_directions(self.face_size)
        self._dirs_planar = np.ascontiguousarray(self._dirs.reshape(-1, 3).T, dtype=np.float32)
        self._omega = cubemap_solid_angles(self.face_size)
        n_pix = self._dirs_planar.shape[1]
        # Scratch for one block of pixels only: the whole frame's working set must stay in L2
        # next to the eye's weight map.
        self._scratch = np.empty((4, _BLOCK), dtype=np.float32)
        self._hit = np.empty(_BLOCK, dtype=np.int32)
        self._out = np.empty((3, n_pix), dtype=np.float32)

    @property
    def directions(self) -> np.ndarray:
        """Unit pixel directions, head frame, ``(6, N, N, 3)`` float64 (read-only view)."""
        v = self._dirs.view()
        v.flags.writeable = False
        return v

    @property
    def solid_angles(self) -> np.ndarray:
        """Pixel solid angles (sr), ``(6, N, N)`` (read-only view); they sum to 4π."""
        v = self._omega.view()
        v.flags.writeable = False
        return v

    @property
    def n_pixels(self) -> int:
        """Pixels in the cubemap, 6 N²."""
        return self._dirs_planar.shape[1]

    def render_into(
        self, position: np.ndarray, R_world_from_head: np.ndarray, out: np.ndarray
    ) -> np.ndarray:
        """Render into ``out``, a C-contiguous planar ``(3, 6 N²)`` float32 array (R, G, B
        rows; flat pixel index as in the module docstring) and return it. No allocation."""
        cs = self.compiled
        render_kernel(
            self._dirs_planar,
            np.ascontiguousarray(R_world_from_head, dtype=np.float64),
            np.ascontiguousarray(position, dtype=np.float64),
            cs.prim_kind,
            cs.geom,
            cs.tex_kind,
            cs.tex_param,
            cs.tex_color,
            cs.sky,
            self._scratch,
            self._hit,
            out,
        )
        return out

    def render(self, position: np.ndarray, R_world_from_head: np.ndarray) -> np.ndarray:
        """The cubemap seen from ``position`` with head attitude ``R_world_from_head``.

        Parameters
        ----------
        position : (3,) array, m, world frame
            The eye (head) position.
        R_world_from_head : (3, 3) array
            Rotation taking head-frame (FLU) vectors to the world frame.

        Returns
        -------
        (6, N, N, 3) float32 array
            RGB in 0..1, faces in the order of :data:`FACE_NAMES`.
        """
        self.render_into(position, R_world_from_head, self._out)
        n = self.face_size
        return np.ascontiguousarray(self._out.T).reshape(6, n, n, 3)
