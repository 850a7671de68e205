"""The measured eye map of Buchner (1971) (flycore.eye_map) and the eye built on it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flycore.eye import CompoundEye
from flycore.eye_map import buchner1971, buchner1971_directions, lattice_for, stereographic
from flycore.render import CubemapRenderer
from flycore.scene import Scene, Sky

# Rows of strawlab/drosophila_eye_map's receptor_directions_buchner71.csv (A. D. Straw's
# digitisation of Buchner 1971), copied from that file as the independent reference:
# {row: (x, y, z)}. Its frame (its README): +x frontal, +y left, +z dorsal, as flycore's.
SOURCE_ROWS = {
    0: (0.937241062496, -0.135374983931, 0.321329744184),
    1: (0.959646465053, -0.123130578319, 0.252819150372),
    100: (0.827935169438, 0.131122376215, -0.545279999324),
    350: (0.605279694019, 0.306546373461, 0.734619502141),
    500: (0.630573696938, 0.741931264718, -0.227848219578),
    698: (-0.501049905323, 0.393688669234, -0.77068685216),
    699: (0.937241062496, 0.135374983931, 0.321329744184),
    1000: (-0.00111107505927, -0.914038811817, 0.405625216185),
    1397: (-0.501049905323, -0.393688669234, -0.77068685216),
}


def test_table_directions_are_the_sources_values() -> None:
    d = buchner1971_directions()
    assert d.shape == (1398, 3)
    for row, xyz in SOURCE_ROWS.items():
        np.testing.assert_allclose(d[row], xyz, atol=1e-11, err_msg=f"row {row}")
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)


def test_the_frame_by_hand_from_buchners_stereographic_map() -> None:
    # Ommatidium 0 as hand-clicked on Heisenberg & Wolf's Fig. 2 (a stereographic map,
    # unit sphere, drawn about the eye's lateral axis): (X, Y) = (2.16797119, 0.743281164)
    # (precompute_buchner71_optics.py, first entries of x and y). By hand: ρ = 2.29175,
    # colatitude 2 atan(ρ/2) = 97.79° from the map's pole, at θ = atan2(Y, X) = 18.92°:
    # (sin c cos θ, sin c sin θ, cos c) = (0.93724, 0.32133, −0.13537) with the map's
    # X forward, Y up and its pole lateral (left). So flycore's (x, y, z) = (map X,
    # map pole, map Y) = (0.93724, −0.13537, 0.32133): the table's row 0, looking 8°
    # to the fly's right — the left eye's binocular overlap, as the map shows it.
    X, Y = 2.16797119, 0.743281164
    rho, theta = math.hypot(X, Y), math.atan2(Y, X)
    c = 2.0 * math.atan(rho / 2.0)
    map_xyz = (math.sin(c) * math.cos(theta), math.sin(c) * math.sin(theta), math.cos(c))
    flu = (map_xyz[0], map_xyz[2], map_xyz[1])
    np.testing.assert_allclose(flu, (0.93724, -0.13537, 0.32133), atol=1e-5)
    np.testing.assert_allclose(buchner1971_directions()[0], flu, atol=1e-8)
    # The projection flycore triangulates in is that map's (left pole): X, Y back.
    xy = stereographic(buchner1971_directions()[:1], np.array([0.0, 1.0, 0.0]))[0]
    assert math.hypot(*xy) == pytest.approx(rho, rel=1e-7)


def test_two_mirror_eyes_with_overlap_in_front_and_a_blind_region_behind() -> None:
    lat = buchner1971()
    d, side = lat.axes, lat.side
    left, right = d[side > 0], d[side < 0]
    assert len(left) == len(right) == 699
    np.testing.assert_allclose(right, left * [1, -1, 1], atol=1e-12)
    az = np.degrees(np.arctan2(left[:, 1], left[:, 0]))
    # The left eye looks across the midline in front (binocular overlap) ...
    looking_right = az < 0
    assert looking_right.sum() > 30 and np.all(np.abs(az[looking_right]) < 20)
    # ... and leaves a blind region behind: nothing within 20° of straight back.
    assert np.degrees(np.arccos(d @ [-1.0, 0.0, 0.0])).min() > 20


def test_lattice_is_hexagonal_and_neighbours_are_near() -> None:
    lat = buchner1971()
    degree = np.bincount(lat.edges.ravel(), minlength=len(lat.axes))
    assert np.all(degree >= 3)
    assert np.mean(degree == 6) > 0.75  # a hexagonal lattice, with the rim's fewer
    assert np.all(lat.side[lat.edges[:, 0]] == lat.side[lat.edges[:, 1]])  # within an eye
    angle = np.degrees(np.arccos(np.sum(lat.axes[lat.edges[:, 0]] * lat.axes[lat.edges[:, 1]],
                                        1)))
    assert 2 < angle.min() and angle.max() < 12
    # Δφ_i, the mean angle to the neighbours (reported; the map gives ≈ 5.8° on average)
    print(f"\nΔφ {np.degrees(lat.delta_phi).min():.2f}–{np.degrees(lat.delta_phi).max():.2f}°,"
          f" mean {np.degrees(lat.delta_phi).mean():.2f}°")
    assert 4.5 < np.degrees(lat.delta_phi).mean() < 7


def test_measured_eye_weights_each_ommatidium_with_its_own_acceptance() -> None:
    # Eq. 13 with Δρ_i = 1.1 Δφ_i: centred on the axis, E[ζ²] = 2 Δρ_i²/(8 ln 2).
    eye = CompoundEye(face_size=64, lattice=lattice_for("buchner1971"))
    assert eye.n_ommatidia == 1398
    dirs = CubemapRenderer(Scene(), 64).directions.reshape(-1, 3)
    w = eye.weights
    rows = np.repeat(np.arange(eye.n_ommatidia), np.diff(w.indptr))
    np.testing.assert_allclose(np.bincount(rows, weights=w.data), 1.0, atol=1e-5)
    centroid = np.stack([np.bincount(rows, weights=w.data * dirs[w.indices, i])
                         for i in range(3)], axis=1)
    off = np.degrees(np.arccos(np.clip(np.sum(
        centroid / np.linalg.norm(centroid, axis=1, keepdims=True) * eye.axes, 1), -1, 1)))
    assert off.max() < 0.2
    zeta = np.arccos(np.clip(np.sum(dirs[w.indices] * eye.axes[rows], axis=1), -1, 1))
    ratio = np.bincount(rows, weights=w.data * zeta**2) / (
        2 * (1.1 * buchner1971().delta_phi) ** 2 / (8 * math.log(2)))
    print(f"\nE[ζ²] / 2s²: {ratio.min():.3f}–{ratio.max():.3f}")
    assert np.all(np.abs(ratio - 1) < 0.03)


def test_uniform_scene_is_uniform_on_the_measured_eye() -> None:
    eye = CompoundEye(face_size=16, lattice=lattice_for("buchner1971"))
    cube = CubemapRenderer(Scene(sky=Sky(color=(0.3, 0.6, 0.9))), 16).render(
        np.zeros(3), np.eye(3))
    np.testing.assert_allclose(eye.sample(cube), np.tile([0.3, 0.6, 0.9], (1398, 1)),
                               atol=1e-5)


def test_unknown_eye_map_is_refused() -> None:
    with pytest.raises(ValueError, match="buchner1971"):
        lattice_for("nope")
