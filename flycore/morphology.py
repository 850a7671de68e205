"""Polygonal models of the fly and their mass properties (paper §II.A.2).

The body is a closed surface of revolution whose radius profile joins three
ellipsoids (head, thorax, abdomen); each wing is a thin flat plate whose planform
follows a beta-distribution chord profile (Ellington 1984, J. Exp. Biol. 305 — the
usual description of insect wing shape). Mass, centre of mass and inertia come from
the mesh at uniform density (paper: water) by trimesh's volume integration, which is
Mirtich's algorithm in Eberly's form — the paper's method (its ref. 30).

All lengths in metres. Body mesh frame = body frame FLU (docs/conventions.md), origin
at the thorax centre. Wing mesh frame (left wing): span along +y from the hinge, chord
along x with the leading edge at +x, plate normal z.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from scipy.special import beta as beta_function

WATER_DENSITY = 1000.0  # kg/m³ — paper §II.A.2 ("uniform density equal to that of water")


@dataclass(frozen=True)
class MassProperties:
    """Mass (kg), centre of mass (m, mesh frame) and inertia about the COM (kg·m², mesh axes)."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray


def mass_properties(mesh: trimesh.Trimesh, density: float = WATER_DENSITY) -> MassProperties:
    """Mass properties of a closed mesh at uniform density (Mirtich's algorithm)."""
    if not mesh.is_watertight:
        raise ValueError("mesh is not closed (watertight); its volume is undefined")
    mp = mesh.mass_properties
    scale = density / mp["density"]
    return MassProperties(
        mass=float(mp["mass"] * scale),
        com=np.asarray(mp["center_mass"], dtype=float),
        inertia=np.asarray(mp["inertia"], dtype=float) * scale,
    )


# --- body ------------------------------------------------------------------------

@dataclass(frozen=True)
class BodySegment:
    """An ellipsoidal segment: centre on the long axis (m), semi-axes (long, lateral, dorsal)."""

    x: float
    semi_long: float
    semi_width: float
    semi_height: float


# Drosophila melanogaster female, lengths read off lateral and dorsal photographs in the
# literature: total length ≈ 2.5 mm (fmech body_ref_length 2.5 mm), thorax ≈ 1.0 mm
# long and ≈ 1.0 mm wide. Radii tuned so the body mass is ≈ 1.0 mg at water density
# (measured 1.10 ± 0.15 mg; fmech body.stl 0.93 mg; flybody 0.98 mg).
DEFAULT_BODY = (
    BodySegment(x=0.80e-3, semi_long=0.25e-3, semi_width=0.38e-3, semi_height=0.30e-3),  # head
    BodySegment(x=0.10e-3, semi_long=0.50e-3, semi_width=0.48e-3, semi_height=0.45e-3),  # thorax
    BodySegment(x=-0.95e-3, semi_long=0.65e-3, semi_width=0.40e-3, semi_height=0.36e-3),  # abdomen
)


def body_mesh(segments=DEFAULT_BODY, rings: int = 96, sectors: int = 32) -> trimesh.Trimesh:
    """Closed surface of revolution enveloping the ellipsoidal segments.

    Each cross-section is an ellipse whose semi-axes are the largest of the segments'
    at that station, so the outline is the union of the segments' outlines.
    """
    x_min = min(s.x - s.semi_long for s in segments)
    x_max = max(s.x + s.semi_long for s in segments)
    # Cosine spacing puts rings densely at the rounded ends.
    xs = x_min + (x_max - x_min) * 0.5 * (1 - np.cos(np.linspace(0, np.pi, rings)))
    wy = np.zeros(rings)
    wz = np.zeros(rings)
    for s in segments:
        u = np.clip(1 - ((xs - s.x) / s.semi_long) ** 2, 0, None)
        wy = np.maximum(wy, s.semi_width * np.sqrt(u))
        wz = np.maximum(wz, s.semi_height * np.sqrt(u))
    inner = slice(1, rings - 1)  # the end stations have zero radius: they become the poles
    ang = np.linspace(0, 2 * np.pi, sectors, endpoint=False)
    ring_pts = np.stack(
        [
            np.repeat(xs[inner], sectors),
            (wy[inner, None] * np.cos(ang)).ravel(),
            (wz[inner, None] * np.sin(ang)).ravel(),
        ],
        axis=1,
    )
    verts = np.vstack([[x_min, 0, 0], ring_pts, [x_max, 0, 0]])
    n_ring = rings - 2
    faces = []
    idx = lambda i, j: 1 + i * sectors + (j % sectors)  # noqa: E731
    for j in range(sectors):
        faces.append([0, idx(0, j + 1), idx(0, j)])
    for i in range(n_ring - 1):
        for j in range(sectors):
            a, b, c, d = idx(i, j), idx(i, j + 1), idx(i + 1, j + 1), idx(i + 1, j)
            faces += [[a, b, c], [a, c, d]]
    top = len(verts) - 1
    for j in range(sectors):
        faces.append([top, idx(n_ring - 1, j), idx(n_ring - 1, j + 1)])
    mesh = trimesh.Trimesh(verts, np.array(faces), process=True)
    return _outward(mesh)


# --- wing ------------------------------------------------------------------------

@dataclass(frozen=True)
class Planform:
    """Wing planform: chord c(r) = c̄ · r̂^(p−1) (1−r̂)^(q−1) / B(p, q), r̂ = r/R.

    Attributes
    ----------
    length : wing length R (m)
    mean_chord : c̄ (m)
    p, q : beta-distribution shape (dimensionless)
    axis_fraction : chordwise position of the span (rotation) axis behind the leading
        edge, as a fraction of the local chord
    thickness : plate thickness (m), sets the wing mass
    """

    # R = 2.5 mm, c̄ = 0.699 mm: fmech wing_info.txt (measured 2.41 ± 0.16 mm).
    length: float = 2.5e-3
    mean_chord: float = 0.699e-3
    # p, q from Ellington's relations r̂₁ = p/(p+q), r̂₂² = p(p+1)/((p+q)(p+q+1)) with
    # r̂₂ = 0.585 (fmech and flybody wing meshes) and r̂₁ = 0.54.
    p: float = 2.12
    q: float = 1.81
    # 1/4 chord: the axis for which Cr = 1.55 holds (paper §II.B.1, after Fung).
    axis_fraction: float = 0.25
    # Gives a wing mass of ≈ 6 µg at water density (fmech mesh, flybody: 5–8 µg).
    thickness: float = 3.5e-6

    def chord(self, r: np.ndarray) -> np.ndarray:
        """Chord length (m) at span position r (m)."""
        rh = np.clip(np.asarray(r, dtype=float) / self.length, 0.0, 1.0)
        return (
            self.mean_chord
            * rh ** (self.p - 1)
            * (1 - rh) ** (self.q - 1)
            / beta_function(self.p, self.q)
        )

    @property
    def area(self) -> float:
        """Planform area of one wing (m²)."""
        return self.mean_chord * self.length


def wing_mesh(planform: Planform = Planform(), stations: int = 60) -> trimesh.Trimesh:
    """Closed thin plate of the planform (left-wing mesh frame)."""
    r = planform.length * 0.5 * (1 - np.cos(np.linspace(0, np.pi, stations)))
    # A finite chord (2 % of c̄) at root and tip keeps the plate a proper solid.
    c = np.maximum(planform.chord(r), 0.02 * planform.mean_chord)
    x_le = planform.axis_fraction * c
    x_te = x_le - c
    h = planform.thickness / 2
    # A ring of outline points (leading edge root→tip, trailing edge tip→root) at
    # z = ±h; top and bottom are strips of quads between matching LE/TE points.
    n = stations
    le = np.stack([x_le, r], 1)
    te = np.stack([x_te, r], 1)
    verts = np.vstack([np.c_[le, np.full(n, h)], np.c_[te, np.full(n, h)],
                       np.c_[le, np.full(n, -h)], np.c_[te, np.full(n, -h)]])
    LT, TT, LB, TB = 0, n, 2 * n, 3 * n  # index offsets: LE/TE × top/bottom
    faces = []
    for i in range(n - 1):
        faces += [[LT + i, TT + i, TT + i + 1], [LT + i, TT + i + 1, LT + i + 1]]  # top
        faces += [[LB + i, TB + i + 1, TB + i], [LB + i, LB + i + 1, TB + i + 1]]  # bottom
        faces += [[LT + i, LT + i + 1, LB + i + 1], [LT + i, LB + i + 1, LB + i]]  # LE side
        faces += [[TT + i, TB + i + 1, TT + i + 1], [TT + i, TB + i, TB + i + 1]]  # TE side
    faces += [[LT, LB, TB], [LT, TB, TT]]  # root cap
    t = n - 1
    faces += [[LT + t, TB + t, LB + t], [LT + t, TT + t, TB + t]]  # tip cap
    mesh = trimesh.Trimesh(verts, np.array(faces), process=True)
    return _outward(mesh)


def _outward(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Faces wound consistently outward (positive volume)."""
    if not mesh.is_winding_consistent:
        raise ValueError("generated mesh has inconsistent winding")
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def mirror_mesh(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The mesh mirrored through the body's sagittal (x–z) plane: left wing → right wing."""
    m = mesh.copy()
    m.apply_transform(np.diag([1.0, -1.0, 1.0, 1.0]))  # trimesh flips winding for det < 0
    return m


def load_mesh(path: str | Path, scale: float = 1.0) -> trimesh.Trimesh:
    """A user's STL/OBJ mesh, scaled to metres (e.g. scale=1e-3 for a file in mm)."""
    mesh = trimesh.load_mesh(str(path), force="mesh")
    mesh.apply_scale(scale)
    return mesh
