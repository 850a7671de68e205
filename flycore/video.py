"""`flycore video`: a recorded flight as an MP4, made with no display, no GPU and no browser.

Each frame is a third-person view of the fly in its scene, with two side panels: the
compound eye's Mercator map (the paper's Fig. 7) and two plots (body rates and altitude)
with a cursor at the frame's time.

- The scene is ray cast by the eye's own kernel (`flycore.render.render_kernel`), given
  one ray per pixel of a pinhole camera instead of a cubemap's: the camera sees what the
  fly sees.
- The fly is drawn from its own meshes (the ones its mass properties come from,
  `flycore.plant.FlyModel`) by a z-buffered rasteriser (`flycore.raster`).
- A recording holds the body's pose (x, y, z, roll, pitch, yaw), the wingbeat phase and
  the mode commands, not the wings' joint angles: the wings are posed from those by the
  scenario's kinematics (`flycore.kinematics`), the law the plant's wings follow.
- The eye's map is recomputed at each frame's pose: the cubemap at the eye, sampled by
  the scenario's ommatidia (`flycore.eye.CompoundEye`: the paper's 642, or the 1,398 of
  `eye.map: buchner1971`).
- Columns are interpolated linearly to each frame's time, so slow motion shows the
  wingbeat smoothly between recorded rows.

A scenario without a scene (`hover`) is drawn over a checkered floor 30 mm below its
start, so the motion can be seen; the caption says so (the simulated fly saw nothing).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from flycore.kinematics import MODE_NAMES, Baseline
from flycore.rotations import rotation_from_euler
from flycore.scenario import Scenario

DEFAULT_SPEED = 0.02  # × real time: a 200 Hz wingbeat beats 4 times a second
DEFAULT_FPS = 30.0
MAX_FRAMES = 20_000  # ≈ 11 min at 30 frames/s
FOV_DEG = 40.0  # horizontal field of view of the third-person camera
# Camera offset from the fly (m), in a world frame turned by the fly's initial heading:
# behind, to its right and above, so the stroke and the body angle are both seen.
CAMERA_OFFSET = np.array([-8e-3, -10e-3, 5e-3])
FLOOR_DEPTH = 0.03  # m below the start: the reference floor of a scene-less scenario
BODY_COLOUR = (0.59, 0.43, 0.24)
WING_COLOUR = (0.80, 0.86, 0.95)
WING_ALPHA = 0.6
RATE_COLUMNS = ("roll_rate", "pitch_rate", "yaw_rate")


def frame_times(start: float, end: float, speed: float, fps: float) -> np.ndarray:
    """Simulated time (s) of each frame: `speed` × real time at `fps` frames per second.

    Raises ValueError naming `speed` or `fps` when out of range or too many frames."""
    if not (math.isfinite(speed) and 1e-4 <= speed <= 100):
        raise ValueError(f"speed: must be within 0.0001 … 100 × real time (got {speed:g})")
    if not (math.isfinite(fps) and 1 <= fps <= 120):
        raise ValueError(f"fps: must be within 1 … 120 frames/s (got {fps:g})")
    span = max(0.0, end - start)
    n = int(span * fps / speed + 1e-9) + 1
    if n > MAX_FRAMES:
        raise ValueError(f"speed: {span:.3g} s at {speed:g}× and {fps:g} frames/s is {n} "
                         f"frames (at most {MAX_FRAMES}): raise the speed or lower the fps")
    return start + np.arange(n) * (speed / fps)


def check_size(width: int, height: int) -> None:
    """Raise ValueError naming `width` or `height` unless the frame can be encoded: H.264's
    4:2:0 colour needs even sides (the panels add width/2, so width is a multiple of 4)."""
    if not (isinstance(width, int) and 64 <= width <= 3840 and width % 4 == 0):
        raise ValueError(f"width: must be a multiple of 4 within 64 … 3840 pixels (got {width})")
    if not (isinstance(height, int) and 48 <= height <= 2160 and height % 2 == 0):
        raise ValueError(f"height: must be even, within 48 … 2160 pixels (got {height})")


def look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """R_world_from_camera of a camera at `eye` looking at `target` (m, world), its image
    upright (camera frame FLU: x along the optical axis, z up)."""
    x = np.asarray(target, float) - np.asarray(eye, float)
    x /= np.linalg.norm(x)
    y = np.cross([0.0, 0.0, 1.0], x)
    y /= np.linalg.norm(y)
    return np.column_stack([x, y, np.cross(x, y)])


class PinholeCamera:
    """The scene ray cast for a pinhole camera by the eye's renderer kernel.

    Parameters
    ----------
    width, height : pixels
    fov_deg : horizontal field of view (degrees)
    """

    def __init__(self, width: int, height: int, fov_deg: float = FOV_DEG):
        from flycore.render import _BLOCK

        self.width, self.height = int(width), int(height)
        self.focal = 0.5 * width / math.tan(math.radians(fov_deg) / 2)  # pixels
        j, i = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
        d = np.stack([np.full(i.shape, self.focal), width / 2 - j, height / 2 - i], -1)
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        self._dirs = np.ascontiguousarray(d.reshape(-1, 3).T, dtype=np.float32)
        self._scratch = np.empty((4, _BLOCK), dtype=np.float32)
        self._hit = np.empty(_BLOCK, dtype=np.int32)
        self._out = np.empty((3, width * height), dtype=np.float32)

    def render(self, compiled, position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        """Planar (3, H, W) float32 RGB of `compiled` (a CompiledScene) seen from
        `position` (m) with R_world_from_camera `rotation` (a view of a buffer reused by
        the next call)."""
        from flycore.render import render_kernel

        cs = compiled
        render_kernel(self._dirs, np.ascontiguousarray(rotation, dtype=np.float64),
                      np.ascontiguousarray(position, dtype=np.float64), cs.prim_kind,
                      cs.geom, cs.tex_kind, cs.tex_param, cs.tex_color, cs.sky,
                      self._scratch, self._hit, self._out)
        return self._out.reshape(3, self.height, self.width)


def reference_floor(z: float):
    """A checkered floor at height z (m) under a plain sky: a scene-less scenario's backdrop."""
    from flycore.scene import GROUND_COLORS, CheckerTexture, PlanePrimitive, Scene, Sky

    return Scene(sky=Sky(color=(0.35, 0.55, 0.90), horizon_color=(0.85, 0.88, 0.92)),
                 primitives=[PlanePrimitive(point=(0.0, 0.0, z),
                                            texture=CheckerTexture(size=0.005,
                                                                   colors=GROUND_COLORS))])


class _Plots:
    """Two plots drawn once by matplotlib (Agg), then a cursor per frame by numpy."""

    def __init__(self, columns: dict[str, np.ndarray], frequency: float, width: int,
                 height: int):
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from flycore.analysis import wingbeat_average

        t = columns["t"]
        long = len(t) > 1 and t[-1] - t[0] >= 2.0 / frequency  # else too short to average
        smooth = (lambda v: wingbeat_average(t, v, frequency)) if long else np.asarray
        dpi = 100
        self.images, self.x_of_t = [], []
        specs = (("body rates (rad/s), wingbeat mean",
                  [(c, c.split("_")[0]) for c in RATE_COLUMNS], 1.0),
                 ("altitude z (mm)", [("z", None)], 1e3))
        for title, series, scale in specs:
            fig = plt.figure(figsize=(width / dpi, height / dpi), dpi=dpi)
            ax = fig.add_axes((0.16, 0.2, 0.8, 0.64))
            for name, label in series:
                ax.plot(t, scale * smooth(columns[name]), lw=0.9, label=label)
            ax.set_title(title if long else title.replace(", wingbeat mean", ""), fontsize=6,
                         pad=2)
            ax.tick_params(labelsize=5, pad=1, length=2)
            ax.set_xlim(t[0], max(t[-1], t[0] + 1e-6))
            if len(series) > 1:
                ax.legend(fontsize=4, loc="upper right", ncol=3, frameon=False)
            fig.canvas.draw()
            self.images.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
            # Pixel column of time t: the axes' x transform (display y is irrelevant).
            (x0, _), (x1, _) = ax.transData.transform([(t[0], 0.0), (t[0] + 1.0, 0.0)])
            top, bottom = height - ax.bbox.y1, height - ax.bbox.y0
            self.x_of_t.append((x0, x1 - x0, t[0], int(top), int(bottom)))
            plt.close(fig)

    def draw(self, out: np.ndarray, t: float) -> None:
        """Both plots stacked into `out` (2·h, w, 3) uint8, with a cursor at t."""
        h = self.images[0].shape[0]
        for k, (img, (x0, per_s, t0, top, bottom)) in enumerate(
                zip(self.images, self.x_of_t, strict=True)):
            panel = out[k * h:(k + 1) * h]
            panel[...] = img
            x = int(round(x0 + per_s * (t - t0)))
            # Two pixels wide, on even columns: a one-pixel line is lost in H.264's
            # half-resolution colour.
            x -= x % 2
            if 0 <= x < panel.shape[1] - 1:
                panel[max(top, 0):min(bottom, h), x:x + 2] = (214, 39, 40)


class VideoRenderer:
    """Frames of one recording of one scenario.

    Parameters
    ----------
    scenario : the validated scenario the recording ran
    columns : its recorded columns (README: the recorded columns), SI units; needs at
        least t, x, y, z, roll, pitch, yaw, wing_phase and the body rates
    width, height : pixels of the third-person view; the panels add width/2 on the right
        (both even, as H.264's 4:2:0 colour needs)
    """

    def __init__(self, scenario: Scenario, columns: dict[str, np.ndarray], width: int = 640,
                 height: int = 360):
        from flycore.eye import CompoundEye
        from flycore.eye_map import lattice_for
        from flycore.plant import FlyModel
        from flycore.render import CubemapRenderer
        from flycore.scene import compile_scene

        needed = ("t", "x", "y", "z", "roll", "pitch", "yaw", "wing_phase", *RATE_COLUMNS)
        missing = [c for c in needed if c not in columns]
        if missing:
            raise ValueError(f"recording: no column {', '.join(missing)} (a recording of "
                             "`flycore run` has them)")
        check_size(width, height)
        self.scenario, self.columns = scenario, columns
        self.t = np.asarray(columns["t"], dtype=float)
        self._yaw = np.unwrap(columns["yaw"])  # interpolated without a jump at ±π
        self.width, self.height = width, height
        self.panel = width // 2
        model = FlyModel.build(scenario)
        self.body_vertices = np.asarray(model.body_mesh.vertices)
        self.body_faces = np.asarray(model.body_mesh.faces)
        self.wings = [(np.asarray(w.mesh.vertices), np.asarray(w.mesh.faces), w.hinge, w.side)
                      for w in model.wings]
        self.eye_offset = model.eye
        self.baseline = Baseline.of(scenario.kinematics)
        self.stroke_plane = math.radians(scenario.morphology.stroke_plane_angle_deg)
        start = np.array([columns[c][0] for c in ("x", "y", "z")])
        scene = scenario.build_scene()
        self.note = ""
        if scene is None or not scene.primitives:
            scene = reference_floor(float(start[2]) - FLOOR_DEPTH)
            self.note = "no scene: a floor 30 mm below is drawn for reference"
        self.compiled = compile_scene(scene)
        c, s = math.cos(columns["yaw"][0]), math.sin(columns["yaw"][0])
        self.offset = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]) @ CAMERA_OFFSET
        self.camera = PinholeCamera(width, height)
        vp = scenario.vision
        self.cubemap = CubemapRenderer(self.compiled, vp.face_size)
        self.eye = CompoundEye(vp.face_size, vp.delta_phi, vp.acceptance_k, vp.cutoff,
                               lattice=lattice_for(scenario.eye.map))  # either eye map
        self._pixels = np.empty((3, self.cubemap.n_pixels), dtype=np.float32)
        self._rgb = np.empty((self.eye.n_ommatidia, 3), dtype=np.float32)
        self.map_height = self.panel // 2
        n = self.eye.n_ommatidia  # nearest ommatidium per map pixel, found once
        code = np.stack([np.arange(n) // 256, np.arange(n) % 256, np.zeros(n)], 1)
        img = self.eye.mercator_image(code, self.panel, self.map_height, vmin=0.0, vmax=255.0)
        self._nearest = img[..., 0].astype(np.int64) * 256 + img[..., 1]
        plot_h = (height - self.map_height) // 2
        self.plots = _Plots(columns, scenario.kinematics.frequency, self.panel, plot_h)
        self.size = (width + self.panel, height)  # (W, H) of a frame
        from PIL import ImageFont

        self._font = ImageFont.load_default(size=max(8, height // 30))
        self._labels = [((4, height - 4 - self._font.size - 4), self._text(self.note)),
                        ((width + 3, 3), self._text("eye (Mercator, Fig. 7)"))]

    def _text(self, text: str) -> np.ndarray | None:
        """`text` in black on a white box, (h, w, 3) uint8 (None for no text)."""
        from PIL import Image, ImageDraw

        if not text:
            return None
        box = self._font.getbbox(text)
        img = Image.new("RGB", (box[2] + 4, box[3] + 3), (255, 255, 255))
        ImageDraw.Draw(img).text((2, 1), text, fill=(0, 0, 0), font=self._font)
        return np.asarray(img)

    def _at(self, t: float, name: str) -> float:
        col = self._yaw if name == "yaw" else self.columns[name]
        return float(np.interp(t, self.t, col))

    def wing_rotations(self, phase: float, modes: np.ndarray) -> list[np.ndarray]:
        """Wing → body rotation of each wing at `phase` (cycles) under `modes` (5,)."""
        return self.baseline.wing_rotations(phase, modes, [w[3] for w in self.wings],
                                            self.stroke_plane)

    def frame(self, t: float, speed: float | None = None) -> np.ndarray:
        """The frame at simulated time t (s): (H, W + W/2, 3) uint8."""
        from flycore.raster import draw_mesh, planar_to_rgb8

        at = self._at
        position = np.array([at(t, "x"), at(t, "y"), at(t, "z")])
        r_body = rotation_from_euler(at(t, "roll"), at(t, "pitch"), at(t, "yaw"))
        modes = np.array([at(t, m) if m in self.columns else 0.0 for m in MODE_NAMES])
        modes = np.nan_to_num(modes)
        spin = self.scenario.scene_motion.yaw_rate * t
        if spin:  # a scene turning by +spin is the fly turned by −spin in a still scene
            c, s = math.cos(spin), math.sin(spin)
            undo = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
            position, r_body = undo @ position, undo @ r_body
        cam_pos = position + self.offset
        r_cam = look_at(cam_pos, position)
        view = self.camera.render(self.compiled, cam_pos, r_cam)
        zbuf = np.full((self.height, self.width), np.inf)
        focal = self.camera.focal

        def to_camera(points_world: np.ndarray) -> np.ndarray:
            return (points_world - cam_pos) @ r_cam

        draw_mesh(view, zbuf, to_camera(position + self.body_vertices @ r_body.T),
                  self.body_faces, focal, BODY_COLOUR)
        for (verts, faces, hinge, _), r_wing in zip(
                self.wings, self.wing_rotations(at(t, "wing_phase"), modes), strict=True):
            body_pts = hinge + verts @ r_wing.T
            draw_mesh(view, zbuf, to_camera(position + body_pts @ r_body.T), faces, focal,
                      WING_COLOUR, WING_ALPHA)
        out = np.zeros((self.height, self.width + self.panel, 3), dtype=np.uint8)
        planar_to_rgb8(view, out[:, :self.width])
        # The eye's map at this pose (the head frame is the body frame).
        self.cubemap.render_into(position + r_body @ self.eye_offset, r_body, self._pixels)
        self.eye.sample_planar_into(self._pixels, self._rgb)
        rgb = np.clip(self._rgb, 0.0, 1.0)
        out[:self.map_height, self.width:] = np.rint(255 * rgb[self._nearest])
        plot_h = self.plots.images[0].shape[0]
        self.plots.draw(out[self.map_height:self.map_height + 2 * plot_h, self.width:], t)
        caption = f"t = {t:.4f} s" + (f"   ({speed:g}x real time)" if speed else "")
        for (x, y), patch in [((4, 3), self._text(caption)), *self._labels]:
            if patch is not None:
                h, w = patch.shape[:2]
                h, w = min(h, out.shape[0] - y), min(w, out.shape[1] - x)
                out[y:y + h, x:x + w] = patch[:h, :w]
        return out


def render_video(scenario: Scenario, columns: dict[str, np.ndarray], out: str | Path,
                 speed: float = DEFAULT_SPEED, fps: float = DEFAULT_FPS, width: int = 640,
                 height: int = 360, progress: Callable[[int, int], None] | None = None
                 ) -> dict:
    """Write the recording `columns` of `scenario` to `out` as an H.264 MP4.

    Parameters
    ----------
    speed : playback speed, × real time (0.02: a 1 s flight lasts 50 s)
    fps : frames per second of the video
    width, height : pixels of the third-person view (the panels add width/2)
    progress : called with (frames done, frames) after each frame

    Returns
    -------
    dict with frames, the video's width and height (pixels), its duration (s) and bytes
    """
    import imageio.v2 as imageio

    t = np.asarray(columns["t"], dtype=float)
    if len(t) == 0:
        raise ValueError("recording: no rows")
    times = frame_times(float(t[0]), float(t[-1]), speed, fps)
    video = VideoRenderer(scenario, columns, width, height)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    writer = imageio.get_writer(out, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                                quality=7, pixelformat="yuv420p", macro_block_size=2,
                                ffmpeg_log_level="error")
    try:
        for k, tk in enumerate(times):
            writer.append_data(video.frame(float(tk), speed))
            if progress:
                progress(k + 1, len(times))
    finally:
        writer.close()
    w, h = video.size
    return {"frames": len(times), "width": w, "height": h, "duration": len(times) / fps,
            "bytes": out.stat().st_size}
