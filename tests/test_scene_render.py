"""Scene data and cubemap ray casting (flycore.scene, flycore.render)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError
from scipy.spatial import cKDTree

from flycore.render import FACE_AXES, CubemapRenderer
from flycore.rotations import rotation_from_euler
from flycore.scene import (
    BoxPrimitive,
    CheckerTexture,
    CylinderPrimitive,
    PlanePrimitive,
    Scene,
    SineGratingTexture,
    Sky,
    compile_scene,
    drum,
    open_field,
    tunnel,
)

N = 32  # faces in these tests: enough pixels, fast


def rot_z(a: float) -> np.ndarray:
    """Rotation about world z by a (rad): a yaw (flycore.rotations)."""
    return rotation_from_euler(0.0, 0.0, a)


def rot_y(a: float) -> np.ndarray:
    """Rotation about y by a (rad): nose-down for a > 0, so pitch = −a."""
    return rotation_from_euler(0.0, -a, 0.0)


SKY = (0.3, 0.5, 0.9)
WHITE, BLACK = (1.0, 1.0, 1.0), (0.0, 0.0, 0.0)


def checker_ground(size: float = 0.1) -> Scene:
    return Scene(
        sky=Sky(color=SKY),
        primitives=[
            PlanePrimitive(
                point=(0, 0, 0),
                normal=(0, 0, 1),
                texture=CheckerTexture(size=size, colors=(BLACK, WHITE)),
            )
        ],
    )


@pytest.mark.parametrize(
    "R",
    [np.eye(3), rot_z(0.6) @ rot_y(-0.4)],
    ids=["level", "yawed-and-pitched"],
)
def test_checkerboard_plane_gives_the_expected_colours_and_sky(R: np.ndarray) -> None:
    size = 0.1
    origin = np.array([0.03, -0.07, 0.5])
    r = CubemapRenderer(checker_ground(size), N)
    img = r.render(origin, R).reshape(-1, 3)
    d = r.directions.reshape(-1, 3) @ R.T  # world directions of the pixels
    down = d[:, 2] < -0.05
    t = -origin[2] / d[down, 2]
    q = origin[None, :] + t[:, None] * d[down]
    cell = q[:, :2] / size
    parity = (np.floor(cell[:, 0]) + np.floor(cell[:, 1])) % 2
    # leave out pixels within 1e-3 of a cell edge (float32 rays)
    clear = np.min(np.abs(cell - np.rint(cell)), axis=1) > 1e-3
    expected = np.where(parity[:, None] == 0, BLACK, WHITE)
    err = np.abs(img[down][clear] - expected[clear]).max()
    print(f"\nchecker pixels compared: {clear.sum()}, max colour error {err:.2e}")
    assert clear.sum() > 1000
    assert err < 1e-6
    # nothing above the horizon: the sky colour (no gradient given)
    up = d[:, 2] > 0.01
    sky_err = np.abs(img[up] - np.asarray(SKY)).max()
    print(f"sky pixels: {up.sum()}, max error {sky_err:.2e}")
    assert sky_err < 1e-6


def test_sky_gradient_and_ground_colour() -> None:
    sky = Sky(color=(0.2, 0.4, 1.0), horizon_color=(0.9, 0.9, 0.9), ground_color=(0.3, 0.2, 0.1))
    r = CubemapRenderer(Scene(sky=sky), N)
    img = r.render(np.zeros(3), np.eye(3)).reshape(-1, 3)
    dz = r.directions.reshape(-1, 3)[:, 2]
    zen, hor = np.asarray(sky.color), np.asarray(sky.horizon_color)
    above = dz >= 0
    expected = hor + dz[above, None] * (zen - hor)
    print(f"\ngradient error {np.abs(img[above] - expected).max():.2e}")
    assert np.allclose(img[above], expected, atol=1e-6)
    assert np.allclose(img[~above], sky.ground_color, atol=1e-6)


def test_face_order_and_pixel_mapping_follow_the_documented_convention() -> None:
    r = CubemapRenderer(Scene(), N)
    d = r.directions
    for f in range(6):
        axis, right, up = FACE_AXES[f]
        centre = d[f].reshape(-1, 3).mean(axis=0)
        assert np.dot(centre / np.linalg.norm(centre), axis) > 0.95
        # right edge of the image leans to `right`, top row to `up`
        assert np.dot(d[f, N // 2, -1] - d[f, N // 2, 0], right) > 1.0
        assert np.dot(d[f, 0, N // 2] - d[f, -1, N // 2], up) > 1.0
        assert np.allclose(np.cross(right, up), -axis)  # a camera image, not mirrored
    # +x face, left column looks to the fly's left (+y), top row up (+z)
    assert d[0, N // 2, 0, 1] > 0.5 and d[0, 0, N // 2, 2] > 0.5
    assert math.isclose(r.solid_angles.sum(), 4 * math.pi, rel_tol=1e-12)
    assert np.allclose(np.linalg.norm(d, axis=-1), 1.0)


def test_cubemap_faces_are_continuous_at_the_seams() -> None:
    # A smooth scene: a two-period sine grating on a drum, and a sky gradient.
    scene = Scene(
        sky=Sky(color=(0.1, 0.3, 0.8), horizon_color=(0.8, 0.8, 0.8)),
        primitives=[
            CylinderPrimitive(
                radius=0.2,
                z_min=-0.1,
                z_max=0.1,
                texture=SineGratingTexture(period=math.pi * 0.2, colors=(BLACK, WHITE)),
            )
        ],
    )
    r = CubemapRenderer(scene, N)
    img = r.render(np.array([0.01, 0.02, 0.0]), rot_z(0.3))
    d = r.directions
    border = np.zeros((6, N, N), dtype=bool)
    border[:, 0, :] = border[:, -1, :] = border[:, :, 0] = border[:, :, -1] = True
    face = np.broadcast_to(np.arange(6)[:, None, None], (6, N, N))[border]
    dirs, cols = d[border], img[border]
    tree = cKDTree(dirs)
    _, nn = tree.query(dirs, k=8)
    pixel = math.pi / 2 / N  # face-centre pixel angle; edge pixels are smaller
    worst_angle, worst_colour, pairs = 0.0, 0.0, set()
    for i in range(len(dirs)):
        other = [j for j in nn[i] if face[j] != face[i]]
        j = other[0]
        ang = math.acos(min(1.0, float(dirs[i] @ dirs[j])))
        worst_angle = max(worst_angle, ang)
        worst_colour = max(worst_colour, float(np.abs(cols[i] - cols[j]).max()))
        pairs.add(tuple(sorted((int(face[i]), int(face[j])))))
    print(
        f"\nseams: {len(pairs)} face pairs, max angle across a seam "
        f"{math.degrees(worst_angle):.3f}° (centre pixel {math.degrees(pixel):.3f}°), "
        f"max colour step {worst_colour:.4f}"
    )
    assert len(pairs) == 12
    assert worst_angle < pixel
    assert worst_colour < 0.06  # one pixel (≤ 2.8°) of a 180°-period grating: ≤ 0.025


def test_box_is_seen_from_the_side_it_is_declared_for() -> None:
    room = BoxPrimitive(half_sizes=(1.0, 1.0, 1.0), texture=CheckerTexture(size=0.25), inside=True)
    inside_view = CubemapRenderer(Scene(sky=Sky(color=(0, 0, 1)), primitives=[room]), 16)
    img = inside_view.render(np.array([0.1, 0.2, -0.3]), np.eye(3))
    assert np.all(img[..., 2] == img[..., 0])  # no blue sky: every ray hits a wall
    solid = BoxPrimitive(half_sizes=(1.0, 1.0, 1.0), texture=CheckerTexture(size=0.25))
    view = CubemapRenderer(Scene(sky=Sky(color=(0, 0, 1)), primitives=[solid]), 16)
    back = view.render(np.array([3.0, 0.0, 0.0]), np.eye(3))
    assert np.any(back[1, ..., 2] < 1)  # looking back (−x face) at the object
    from_inside = view.render(np.array([0.1, 0.2, -0.3]), np.eye(3))
    assert np.allclose(from_inside, (0, 0, 1))  # an object's faces are culled from inside


def test_demo_factories_validate_round_trip_and_render() -> None:
    for scene in (open_field(), drum(), drum(pattern="checker"), tunnel()):
        dumped = scene.model_dump(mode="json")
        assert Scene.model_validate(dumped) == scene
        compile_scene(scene)
    # drum: every horizontal pixel hits the stripes (black or white, never the grey sky)
    r = CubemapRenderer(drum(), N)
    img = r.render(np.zeros(3), np.eye(3))
    eq = np.abs(r.directions[..., 2]) < 0.2
    vals = img[eq]
    assert np.all((vals < 1e-6) | (vals > 1 - 1e-6))
    # tunnel: straight up from the midline is the blue stripe, left and right are walls
    r = CubemapRenderer(tunnel(), N)
    img = r.render(np.array([0.5, 0.0, 0.025]), np.eye(3))
    d = r.directions.reshape(-1, 3)
    flat = img.reshape(-1, 3)
    assert np.allclose(flat[np.argmax(d[:, 2])], (0, 0, 1))
    for side in (1, -1):
        c = flat[np.argmax(side * d[:, 1])]
        assert np.allclose(c, c[0])  # a grey level: black or white checker
    assert np.allclose(flat[np.argmax(d[:, 0])], 0.8)  # ahead: the open end, pale sky


@pytest.mark.parametrize(
    ("data", "field"),
    [
        ({"primitives": [{"kind": "cylinder", "radius": -1, "z_min": 0, "z_max": 1}]}, "radius"),
        ({"primitives": [{"kind": "cylinder", "radius": 1, "z_min": 1, "z_max": 0}]}, "z_max"),
        ({"primitives": [{"kind": "plane", "normal": [0, 0, 0]}]}, "normal"),
        ({"primitives": [{"kind": "plane", "colour": [1, 0, 0]}]}, "colour"),
        ({"sky": {"color": [1.5, 0, 0]}}, "sky.color"),
        (
            {"primitives": [{"kind": "plane", "texture": {"kind": "stripes", "n_stripes": 4}}]},
            "texture",
        ),
        ({"primitives": [{"kind": "plane", "texture": {"kind": "checker", "size": 0}}]}, "size"),
        ({"primitives": [{"kind": "sphere"}]}, "primitives.0"),
        (
            {
                "primitives": [
                    {
                        "kind": "plane",
                        "extent": {"centre": [0, 0, 1], "half_sizes": [1, 1]},
                    }
                ]
            },
            "extent",
        ),
    ],
)
def test_malformed_scene_gives_an_error_naming_the_field(data: dict, field: str) -> None:
    with pytest.raises(ValidationError) as err:
        Scene.model_validate(data)
    print(f"\n{field}: {str(err.value).splitlines()[1:3]}")
    assert field in str(err.value)
