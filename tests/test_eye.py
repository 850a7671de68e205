"""Compound-eye geometry, Gaussian acceptance and the weight map (flycore.eye)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flycore.eye import CompoundEye, acceptance, icosphere, mesh_edges
from flycore.render import CubemapRenderer
from flycore.scene import CheckerTexture, PlanePrimitive, Scene, Sky


@pytest.fixture(scope="module")
def eye() -> CompoundEye:
    return CompoundEye(face_size=32)


def test_eye_has_642_unit_axes_and_1920_adjacent_pairs(eye: CompoundEye) -> None:
    print(f"\nommatidia {eye.n_ommatidia}, edges (EMD pairs) {len(eye.edges)}")
    assert eye.axes.shape == (642, 3)
    assert np.allclose(np.linalg.norm(eye.axes, axis=1), 1.0, atol=1e-12)
    assert len(eye.edges) == 1920  # Euler: E = 3V − 6 for a closed triangulation
    assert len(eye.faces) == 1280
    assert len(np.unique(eye.axes.round(9), axis=0)) == 642
    degree = np.bincount(eye.edges.ravel(), minlength=642)
    assert sorted(set(degree)) == [5, 6] and np.sum(degree == 5) == 12  # 12 pentagons


def test_neighbour_angles_span_the_papers_range(eye: CompoundEye) -> None:
    a = np.degrees(eye.neighbour_angles)
    print(f"\nneighbour angles: min {a.min():.2f}°, mean {a.mean():.2f}°, max {a.max():.2f}°")
    assert a.min() == pytest.approx(6.8, abs=0.1)  # paper §II.C.1: 6.8°–9.3°
    assert a.max() < 9.5
    # docs/sensors.md at its two decimals: 6.85°–9.44°, mean 8.61°.
    assert (a.min(), a.mean(), a.max()) == pytest.approx((6.85, 8.61, 9.44), abs=0.005)
    # Projecting onto the sphere at every subdivision level instead evens the spacing
    # (the paper's 6.8° minimum comes from subdividing flat and projecting once).
    v, f = icosphere(3, project_each_level=True)
    e = mesh_edges(f)
    b = np.degrees(np.arccos(np.sum(v[e[:, 0]] * v[e[:, 1]], axis=1)))
    print(f"re-projected at each level: {b.min():.2f}°–{b.max():.2f}° (mean {b.mean():.2f}°)")
    assert len(e) == 1920 and b.min() > a.min() + 1.0
    assert b.max() / b.min() < a.max() / a.min()


def test_eye_is_left_right_mirror_symmetric(eye: CompoundEye) -> None:
    mirrored = eye.axes * np.array([1.0, -1.0, 1.0])
    d = np.abs(mirrored @ eye.axes.T - 1.0).min(axis=1)
    assert d.max() < 1e-12
    assert np.any(np.all(np.isclose(eye.axes, (1.0, 0.0, 0.0)), axis=1))  # one looks ahead


def test_weight_map_rows_sum_to_one_within_the_cutoff(eye: CompoundEye) -> None:
    w = eye.weights
    sums = np.asarray(w.sum(axis=1)).ravel()
    print(
        f"\nweight map {w.shape}, {w.nnz} non-zeros ({w.dtype}), row-sum error "
        f"{np.abs(sums - 1).max():.1e}"
    )
    assert w.dtype == np.float32 and w.shape == (642, 6 * 32 * 32)
    assert np.allclose(sums, 1.0, atol=1e-5)
    assert w.data.min() >= 0.0
    dirs = CubemapRenderer(Scene(), 32).directions.reshape(-1, 3)
    rows = np.repeat(np.arange(642), np.diff(w.indptr))
    zeta = np.arccos(np.clip(np.sum(dirs[w.indices] * eye.axes[rows], axis=1), -1, 1))
    assert zeta.max() <= eye.cutoff * eye.delta_rho + 1e-9


def test_weight_map_reproduces_the_gaussian_acceptance_width() -> None:
    # Eq. 13 on the sphere: E[ζ²] = 2 s², s² = Δρ²/(8 ln 2); the 2Δρ cut-off removes ~1e-5.
    eye = CompoundEye(face_size=64)
    dirs = CubemapRenderer(Scene(), 64).directions.reshape(-1, 3)
    w = eye.weights
    rows = np.repeat(np.arange(642), np.diff(w.indptr))
    zeta = np.arccos(np.clip(np.sum(dirs[w.indices] * eye.axes[rows], axis=1), -1, 1))
    second = np.bincount(rows, weights=w.data * zeta**2)
    expected = 2 * eye.delta_rho**2 / (8 * math.log(2))
    ratio = second / expected
    print(
        f"\nΔρ = {math.degrees(eye.delta_rho):.2f}°; E[ζ²] / 2s² over ommatidia: "
        f"{ratio.min():.3f}–{ratio.max():.3f}"
    )
    assert np.all(np.abs(ratio - 1) < 0.02)
    print(f"face 64: {w.nnz} non-zeros")
    assert w.nnz / 1e3 == pytest.approx(266, abs=0.5)  # docs/sensors.md: 266 k
    assert acceptance(np.array([eye.delta_rho / 2]), eye.delta_rho)[0] == pytest.approx(0.5)


def test_uniform_scene_gives_its_colour_on_every_ommatidium(eye: CompoundEye) -> None:
    colour = (0.2, 0.55, 0.9)
    r = CubemapRenderer(Scene(sky=Sky(color=colour)), 32)
    rgb = eye.sample(r.render(np.zeros(3), np.eye(3)))
    err = np.abs(rgb - np.asarray(colour)).max()
    print(f"\nuniform scene: max error {err:.1e}")
    assert rgb.shape == (642, 3) and err < 1e-5


def test_sample_matches_the_sparse_product_per_channel(eye: CompoundEye) -> None:
    scene = Scene(primitives=[PlanePrimitive(texture=CheckerTexture(size=0.05))])
    cube = CubemapRenderer(scene, 32).render(np.array([0, 0, 0.1]), np.eye(3))
    flat = cube.reshape(-1, 3).astype(np.float64)
    ref = np.stack([eye.weights.astype(np.float64) @ flat[:, c] for c in range(3)], axis=1)
    assert np.abs(eye.sample(cube) - ref).max() < 1e-5


def test_mercator_image_shape_and_orientation(eye: CompoundEye) -> None:
    img = eye.mercator_image(eye.axes[:, 1] * 0.5 + 0.5, width=120, height=60)
    print(f"\nmercator image {img.shape} {img.dtype}")
    assert img.shape == (60, 120, 3) and img.dtype == np.uint8
    # left half of the image is the fly's left (+y): brighter for values = y
    assert img[30, 30, 0] > 200 and img[30, 90, 0] < 55
    rgb = np.zeros((642, 3))
    rgb[:, 2] = eye.axes[:, 2] > 0.5  # blue dorsal cap
    cap = eye.mercator_image(rgb, width=120, height=60)
    assert cap[0, :, 2].min() == 255 and cap[-1, :, 2].max() == 0
