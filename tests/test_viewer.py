"""The viewer's pieces without a browser: the drawn world against the eye's renderer, the
wings posed from the kinematics against DART's joints, the Mercator lookup, the
schema-generated sliders, and the `.viser` export."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flycore import scenario as scn
from flycore.eye import CompoundEye
from flycore.render import CubemapRenderer
from flycore.scene import CheckerTexture, compile_scene, tunnel

pytest.importorskip("viser")  # a dependency: present wherever the server is installed

from flycore.eye_map import lattice_for  # noqa: E402
from flycore_server import scene3d as s3  # noqa: E402
from flycore_server.gain_panel import gain_specs, slider_range  # noqa: E402
from flycore_server.viewer import EyeMap  # noqa: E402


def test_checker_texture_image_has_the_parity_of_its_squares():
    size = 0.01
    tex = CheckerTexture(size=size, colors=((0.0, 0.0, 0.0), (1.0, 1.0, 1.0)))
    from flycore.scene import PlanePrimitive, Scene

    cs = compile_scene(Scene(primitives=[PlanePrimitive(texture=tex)]))
    u = np.linspace(-0.0349, 0.0349, 41)
    v = np.linspace(-0.0249, 0.0249, 31)
    img = s3.texture_image(int(cs.tex_kind[0]), cs.tex_param[0], cs.tex_color[0], u, v)
    # By hand: colours[0] (black) where ⌊u/s⌋ + ⌊v/s⌋ is even; the top row is the largest v.
    parity = (np.floor(u[None, :] / size) + np.floor(v[::-1, None] / size)) % 2
    assert np.array_equal(img[..., 0] > 127, parity == 1)


def _mesh_colour(mesh, point):
    """The colour a textured quad shows at a point on it (its UV map, bilinear)."""
    verts, uv = mesh.vertices, mesh.visual.uv
    a, b, d = verts[0], verts[1], verts[3]
    e1, e2 = b - a, d - a
    s = (point - a) @ e1 / (e1 @ e1)
    t = (point - a) @ e2 / (e2 @ e2)
    st = uv[0] + s * (uv[1] - uv[0]) + t * (uv[3] - uv[0])
    img = np.asarray(mesh.visual.material.baseColorTexture)
    h, w = img.shape[:2]
    col = min(int(st[0] * w), w - 1)
    row = min(int((1 - st[1]) * h), h - 1)  # UV v runs up, image rows down
    return img[row, col, :3] / 255.0


def test_drawn_tunnel_walls_show_what_the_eye_renderer_sees_there():
    """Each point of a drawn wall has the colour the fly's ray caster gives a ray that
    hits it: the texture, its orientation and its placement are the eye's."""
    scene = tunnel()
    start = np.array([0.1, 0.0, 0.02])
    pieces = {p.name: p.mesh for p in s3.world_pieces(scene, start, 1.0)}
    renderer = CubemapRenderer(scene, face_size=256)
    dirs = renderer.directions.reshape(-1, 3)
    rng = np.random.default_rng(3)
    agree = total = 0
    eye = np.array([0.13, 0.0, 0.025])
    cube = renderer.render(eye, np.eye(3)).reshape(-1, 3)  # head frame = world
    for name, y in (("rect1", 0.025), ("rect2", -0.025)):
        for _ in range(40):
            p = np.array([rng.uniform(0.11, 0.16), y, rng.uniform(0.005, 0.045)])
            ray = (p - eye) / np.linalg.norm(p - eye)
            seen = cube[np.argmax(dirs @ ray)]
            drawn = _mesh_colour(pieces[name], p * s3.MM)
            agree += np.allclose(seen, drawn, atol=0.05)
            total += 1
    # A pixel of the 256² cubemap is 0.35°, 0.15 mm at 25 mm: points within that of a
    # square's edge may fall either side, 2 × 0.15 / 5 mm ≈ 6 % of them.
    print(f"{agree}/{total} points agree")
    assert agree >= 0.85 * total


def test_drum_is_drawn_from_inside_and_tunnel_walls_from_the_flys_side():
    drum = scn.load("drum").build_scene()
    (piece,) = s3.world_pieces(drum, np.zeros(3), 1.0)
    m = piece.mesh
    centres = m.triangles_center[:, :2]
    # Front faces point at the axis (the fly inside sees them; a camera outside sees
    # through the near side into the far side).
    assert np.all(np.sum(m.face_normals[:, :2] * centres, axis=1) < 0)
    pieces = {p.name: p.mesh for p in s3.world_pieces(tunnel(), np.array([0.1, 0, 0.02]),
                                                     1.0)}
    assert pieces["rect1"].face_normals[0][1] < 0  # the +y wall faces −y, the fly
    assert pieces["rect2"].face_normals[0][1] > 0


def test_wings_posed_from_phase_and_modes_match_darts_joints():
    """Replay poses the wings from the recorded phase and modes by the kinematics law;
    DART's ball joints, driven step by step, must be at the same rotations."""
    from flycore.simulation import Simulation

    scenario = scn.load("hover", duration=0.01)
    sim = Simulation(scenario)
    sim.advance(0.0123)
    geometry = s3.FlyGeometry.build(scenario)
    plant = sim.plant
    want = plant.wing_rotations()
    got = geometry.kinematics.rotations(plant.phase, plant.modes)
    angle = [math.acos(np.clip((np.trace(a.T @ b) - 1) / 2, -1, 1)) for a, b in
             zip(want, got, strict=True)]
    print("wing pose error (rad)", angle)
    # The velocity-actuated joints reach the rotation prescribed for the end of each step
    # (ARCHITECTURE.md), which is the phase and modes the plant holds after it.
    assert max(angle) < 1e-6


def test_stroke_envelope_spans_the_strokes_amplitude():
    scenario = scn.load("hover")
    g = s3.FlyGeometry.build(scenario)
    verts, faces = g.kinematics.envelope(np.zeros(5))
    tips = verts[0][5::6]  # the tip station of each phase sample (left wing)
    # The tip's sweep seen from the hinge spans the baseline's peak-to-peak stroke 2Φ.
    b = g.kinematics.baseline
    u = tips / np.linalg.norm(tips, axis=1, keepdims=True)
    spread = max(math.acos(np.clip(a @ c, -1, 1)) for a in u for c in u)
    print(f"envelope spread {math.degrees(spread):.1f}°, 2Φ "
          f"{math.degrees(2 * b.stroke_amplitude):.1f}°")
    assert spread == pytest.approx(2 * b.stroke_amplitude, rel=0.05)  # 48 phase samples
    assert faces.max() < len(verts[0])


@pytest.mark.parametrize("eye_map", ["paper2006", "buchner1971"])
def test_mercator_lookup_is_the_eyes_own_projection(eye_map):
    eye = CompoundEye(face_size=2, lattice=lattice_for(eye_map))
    rgb = np.random.default_rng(0).uniform(size=(eye.n_ommatidia, 3))
    assert np.array_equal(EyeMap(eye_map).image(rgb), eye.mercator_image(rgb))


def test_the_measured_eyes_panel_shows_the_left_eye_on_the_left():
    """Buchner's map lists the left eye's 699 ommatidia first (flycore/data): painted red,
    the right eye's blue, the panel is red at azimuth +90° (left) and blue at −90°."""
    rgb = np.zeros((1398, 3))
    rgb[:699, 0] = rgb[699:, 2] = 1.0
    img = EyeMap("buchner1971").image(rgb)  # 360 × 180: azimuth +180° … −180°, 1° a column
    assert tuple(img[90, 90]) == (255, 0, 0) and tuple(img[90, 270]) == (0, 0, 255)


def test_sliders_come_from_the_schema_with_its_bounds_or_a_span_around_the_value():
    gains = scn.load("tunnel").controller.model_dump(mode="json")
    specs = {s.path: s for s in gain_specs(gains)}
    assert "angular_rate.gain_pitch" in specs and "forward_velocity.setpoint" in specs
    assert specs["angular_rate.enabled"].kind == "flag"
    assert "rate" not in specs and "angular_rate.mixing" not in specs
    # angle_threshold: Field(gt=0, le=π/2) is a usable span, so the slider is the schema's.
    a = specs["tunnel.angle_threshold"]
    assert a.lo > 0 and a.hi == pytest.approx(math.pi / 2)
    # a field bounded only by ±1e4 gets ±3× its value (0.008 → −0.016 … 0.032); one with
    # a documented span (±1, a usable slider) gets that span.
    from pydantic import BaseModel, Field

    class Gains(BaseModel):
        wide: float = Field(0.0, ge=-1e4, le=1e4)
        documented: float = Field(0.0, ge=-1.0, le=1.0)

    lo, hi, _ = slider_range(0.008, Gains.model_fields["wide"])
    assert (lo, hi) == pytest.approx((-0.016, 0.032))
    lo, hi, _ = slider_range(0.008, Gains.model_fields["documented"])
    assert (lo, hi) == (-1.0, 1.0)
    for s in specs.values():
        if s.kind == "number":
            from flycore_server.gain_panel import get_path

            assert s.lo <= get_path(gains, s.path) <= s.hi


def viser_frames(path, fps: float) -> tuple[float, list[dict[str, dict]]]:
    """Decode a `.viser` file (viser's format: an 8-byte size, then zstd of an 8-byte
    msgpack length, the msgpack {durationSeconds, messages: [(time, message)]}, and
    binary buffers) into the scene nodes' position and wxyz at each frame: the last value
    set at or before frame k's time k / fps, as the player shows it (nodes never moved are
    left out)."""
    import msgspec
    import zstandard

    raw = path.read_bytes()
    inner = zstandard.ZstdDecompressor().decompress(
        raw[8:], max_output_size=int.from_bytes(raw[:8], "little"))
    n = int.from_bytes(inner[:8], "little")
    doc = msgspec.msgpack.decode(inner[8:8 + n])
    frames, state = [], {}
    count = round(doc["durationSeconds"] * fps)
    messages = sorted(doc["messages"], key=lambda m: m[0])
    j = 0
    for k in range(count):
        while j < len(messages) and messages[j][0] <= (k + 0.5) / fps:
            msg = messages[j][1]
            key = {"SetPositionMessage": "position", "SetOrientationMessage": "wxyz"}.get(
                msg["type"])
            if key:  # a new node sits at the origin, unrotated (viser's defaults)
                node = state.setdefault(msg["name"], {"position": np.zeros(3),
                                                      "wxyz": np.array([1.0, 0, 0, 0])})
                node[key] = np.array(msg[key])
            j += 1
        frames.append({name: dict(v) for name, v in state.items()})
    return doc["durationSeconds"], frames


def _matrix(wxyz) -> np.ndarray:
    """Rotation matrix of a unit quaternion (w, x, y, z), by the textbook formula."""
    w, x, y, z = wxyz / np.linalg.norm(wxyz)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def test_flycore_export_draws_each_recorded_row_at_its_frame(tmp_path, capsys):
    """The `.viser` file, decoded: frame k shows row k of the recording (0.01 s at 0.01×
    and 20 frames/s is one 0.5 ms row a frame) — the body at the recorded position (mm)
    with its nose at the recorded pitch (elevation of body x) and yaw (its heading) and
    its left axis at the recorded roll, and each wing at the kinematics' rotation for
    the recorded phase and modes."""
    from flycore import cli
    from flycore.kinematics import MODE_NAMES
    from flycore_server.replay import read_recording

    rec = tmp_path / "hover.parquet"
    assert cli.main(["run", "hover", "--duration", "0.01", "--out", str(rec)]) == 0
    rows = read_recording(rec)
    out = tmp_path / "hover.viser"
    capsys.readouterr()
    assert cli.main(["export", str(rec), "--viser", str(out), "--speed", "0.01",
                     "--fps", "20"]) == 0
    assert "wrote 21 frames" in capsys.readouterr().err
    duration, frames = viser_frames(out, fps=20)
    assert len(frames) == 21 == len(rows["t"])
    kinematics = s3.FlyGeometry.build(scn.load("hover")).kinematics
    wing_moved = []
    for k, shown in enumerate(frames):
        fly = shown["/fly"]
        np.testing.assert_allclose(fly["position"], 1e3 * np.array(
            [rows["x"][k], rows["y"][k], rows["z"][k]]), atol=1e-9, err_msg=f"frame {k}")
        r = _matrix(fly["wxyz"])
        nose, left = r[:, 0], r[:, 1]
        assert math.asin(nose[2]) == pytest.approx(rows["pitch"][k], abs=1e-9), k
        assert math.atan2(nose[1], nose[0]) == pytest.approx(rows["yaw"][k], abs=1e-9), k
        # roll: the left axis' elevation, sin(roll)·cos(pitch) for z-y-x angles
        assert left[2] == pytest.approx(math.sin(rows["roll"][k]) * math.cos(
            rows["pitch"][k]), abs=1e-9), k
        modes = np.array([rows[m][k] for m in MODE_NAMES])
        want = kinematics.rotations(rows["wing_phase"][k], modes)
        for w in (0, 1):
            got = _matrix(shown[f"/fly/wing{w}"]["wxyz"])
            np.testing.assert_allclose(got, want[w], atol=1e-9, err_msg=f"frame {k} wing {w}")
        wing_moved.append(shown["/fly/wing0"]["wxyz"])
    # a wingbeat is 5 ms: ten frames; the wings are not drawn still
    assert np.ptp(np.array(wing_moved), axis=0).max() > 0.5
    assert cli.main(["export", str(rec), "--viser", str(tmp_path / "x.mp4")]) == 2
    assert "--viser" in capsys.readouterr().err
