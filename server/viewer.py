"""The browser viewer (viser), in the server process, drawing from the session's
published snapshots: the fly and its world in 3-D, the compound eye as the paper's
Mercator map (Figure 7), live plots, and controls that send the session the same
commands as the REST API — so the two share one state. docs/viewer.md describes it.

One thread polls `Session.read()` (never waits on the simulation) and poses the fly at
`POSE_HZ`; meshes are sent once per loaded scenario, then only poses, inside
`server.atomic()` so each frame arrives whole. GUI values follow the session: when the
snapshot's revision changes, the live gains and wind are read back into the sliders.
Setting a GUI value from code runs its callbacks at once in this thread, with no client:
callbacks ignore events without a client, so a programmatic update is never echoed back
as a command, and no lock is held while setting values.

viser applies a client's values with no more than a type cast (any dropdown value, any
slider value, NaN included), so every callback checks its value as the REST endpoint it
mirrors does — the same request models (`schemas`), the picker's own options — and an
invalid value becomes a notification and the control is set back, never a command. viser
listens on loopback and admits only the API's relay (`viewer_proxy.gate_viser`).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import threading
import time
import traceback
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from flycore import scenario as scn
from flycore.kinematics import MODE_NAMES

from . import board as bd
from . import scene3d as s3
from . import schemas as sc
from .gain_panel import gain_specs, get_path, patch_for
from .runs import CorruptRun
from .session import CommandError, Session

POSE_HZ = 40.0  # poses per second (≥ 30)
EYE_HZ = 10.0
PLOT_HZ = 5.0
STATUS_HZ = 5.0
TRAIL_HZ = 10.0
PLOT_WINDOW = 4.0  # s of simulated time on the plots
TRAIL_POINTS = 400
EXACT_SPEED = 0.05  # × real time: at or below it the wings are posed exactly
SPEEDS = ("0.001", "0.01", "0.05", "0.1", "0.25", "0.5", "1", "2", "max")
REPLAY_SPEEDS = ("0.01", "0.05", "0.1", "0.25", "0.5", "1", "2")
GUST_KINDS = ("1−cos bump 50 ms", "step")
GUST_RANGE, TORQUE_RANGE, WIND_RANGE = (0.0, 2.0), (-20.0, 20.0), (-2.0, 2.0)  # m/s, nN·m
LIVE = "live recording"
ROOT = "/root"  # the scene's root node (the follow camera moves it)


class EyeMap:
    """An eye map's ommatidia → a Mercator image (paper Fig. 7) by one indexing per frame:
    the nearest ommatidium of each pixel is found once, by `CompoundEye.mercator_image`
    itself (fed each ommatidium's index, base 256, as its colour)."""

    def __init__(self, eye_map: str = "paper2006", width: int = 360, height: int = 180):
        from flycore.eye import CompoundEye
        from flycore.eye_map import lattice_for

        # the axes do not depend on the cubemap
        eye = CompoundEye(face_size=2, lattice=lattice_for(eye_map))
        n = eye.n_ommatidia
        code = np.stack([np.arange(n) // 256, np.arange(n) % 256, np.zeros(n)], 1)
        img = eye.mercator_image(code, width, height, vmin=0.0, vmax=255.0)
        self.nearest = img[..., 0].astype(np.int64) * 256 + img[..., 1]
        self.n = n

    def image(self, rgb: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8 from ommatidium RGB (n, 3) in 0..1."""
        v = np.clip(np.nan_to_num(np.asarray(rgb, dtype=np.float64)), 0.0, 1.0)
        return np.rint(255.0 * v[self.nearest]).astype(np.uint8)


# Plots: (title, [(column, label, colour, dashed)]).
PLOTS = (
    ("Body rates (rad/s)", [
        ("roll_rate", "roll", "#d62728", False), ("pitch_rate", "pitch", "#2ca02c", False),
        ("yaw_rate", "yaw", "#1f77b4", False),
        ("setpoint_roll_rate", "roll*", "#d62728", True),
        ("setpoint_pitch_rate", "pitch*", "#2ca02c", True),
        ("setpoint_yaw_rate", "yaw*", "#1f77b4", True)]),
    ("Velocities (m/s)", [
        ("estimate_forward_velocity", "forward", "#2ca02c", False),
        ("estimate_lateral_velocity", "lateral", "#1f77b4", False),
        ("estimate_vertical_velocity", "vertical", "#9467bd", False),
        ("setpoint_forward_velocity", "forward*", "#2ca02c", True),
        ("setpoint_lateral_velocity", "lateral*", "#1f77b4", True),
        ("setpoint_vertical_velocity", "vertical*", "#9467bd", True)]),
    ("Altitude (mm)", [("z", "z", "#8c564b", False),
                       ("setpoint_altitude", "z*", "#8c564b", True)]),
    ("HS cells (motion_vision.lptc)", [
        (f"lptc_{c}_{side}", f"{c.upper()} {side[0].upper()}", colour, side == "right")
        for c, colour in (("hsn", "#1f77b4"), ("hse", "#2ca02c"), ("hss", "#d62728"))
        for side in ("left", "right")]),
    ("Mode commands (rad, Hz)", [
        (m, m.replace("_", " "), c, False) for m, c in zip(
            MODE_NAMES, ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd"), strict=True)]),
)
WORLD_VELOCITY = {"estimate_forward_velocity": "vx", "estimate_lateral_velocity": "vy",
                  "estimate_vertical_velocity": "vz"}  # without a controller: world axes
MM_COLUMNS = {"z", "setpoint_altitude"}


def _frame_from_snapshot(values: np.ndarray) -> tuple[s3.Frame, dict[str, float]]:
    s = bd.signals(values)
    n = int(bd.field(values, "n_wings")[0])
    wq = bd.field(values, "wing_quaternions")
    import viser.transforms as vtf

    wings = [vtf.SO3(wq[4 * k:4 * k + 4]).as_matrix() for k in range(n)]
    q = bd.field(values, "body_quaternion")
    frame = s3.Frame(
        t=float(bd.field(values, "t")[0]),
        position=bd.field(values, "body_position").copy(),
        rotation=vtf.SO3(q).as_matrix(), phase=s.get("wing_phase", 0.0),
        modes=np.array([s[m] for m in MODE_NAMES]), wings=wings,
        force=np.array([s["force_x"], s["force_y"], s["force_z"]]),
        wind=bd.field(values, "wind").copy(), torque=bd.field(values, "external_torque"))
    return frame, s


def _in_range(slider, name: str, lo: float, hi: float) -> float:
    """A slider's value, refused (ValueError) unless finite and within lo…hi, the range it
    was built with: viser takes any number from a client, and any range (its props)."""
    v = float(slider.value)
    if not (math.isfinite(v) and lo <= v <= hi):
        raise ValueError(f"{name}: {v} is outside {lo:g}…{hi:g}")
    return v


def _fmt(x: float, unit: str = "") -> str:
    return "—" if not math.isfinite(x) else f"{x:.4g}{unit}"


class Viewer:
    """The viser viewer of one live session.

    Parameters
    ----------
    session : the live session (commands and snapshots)
    host, port : where viser listens (a busy port becomes the next free one: see `url`)
    runs : the server's RunManager, for replaying finished runs (None: live only)
    """

    def __init__(self, session: Session, host: str = "127.0.0.1", port: int = 8080,
                 runs=None, relay_key: str | None = None, files_dir: Path | None = None):
        import viser

        from .viewer_proxy import gate_viser

        self.session, self.runs, self.files_dir = session, runs, files_dir
        with contextlib.redirect_stdout(io.StringIO()):  # viser's banner: ours names it
            self.server = viser.ViserServer(host=host, port=port, label="flycore",
                                            verbose=False)
        if relay_key is not None:  # only the API's /viewer relay gets in
            gate_viser(self.server, relay_key)
        self.port = self.server.get_port()  # the requested one, or the next free one
        self.url = f"http://{host}:{self.port}/"
        self.server.scene.set_up_direction("+z")
        cam = self.server.initial_camera
        cam.position, cam.look_at = (9.0, -9.0, 5.0), (0.0, 0.0, 0.0)
        cam.near, cam.far = s3.NEAR, s3.FAR
        self.server.scene.configure_default_lights(True, cast_shadow=False)
        self.eye_maps: dict[int, EyeMap] = {}  # by number of ommatidia, built when first seen
        self._key = None  # what the drawn fly and world were built from
        self._seen = None  # (epoch, revision) last synced
        self._epoch = None
        self.fly: s3.FlyScene | None = None
        self._world: list = []
        self.doc: dict | None = None
        self.replay = None
        self._replay_t = 0.0
        self._replay_playing = False
        self._history: deque = deque()
        self._trail: deque = deque(maxlen=TRAIL_POINTS)
        self._last = {"eye": 0.0, "plot": 0.0, "status": 0.0, "trail": 0.0}
        self._gain_handles: dict[str, Any] = {}
        self._gain_paths: tuple = ()
        self._stop = threading.Event()
        self.frames = 0  # poses sent (the benchmark reads it)
        self._build_gui()
        self._thread = threading.Thread(target=self._run, name="flycore-viewer", daemon=True)
        self._thread.start()

    # --- GUI ----------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self.server.gui
        gui.configure_theme(control_width="large", dark_mode=False, show_logo=False,
                            show_share_button=False, brand_color=(60, 110, 170))
        self.status = gui.add_markdown("**flycore** — connecting to the session…")
        tabs = gui.add_tab_group()
        with tabs.add_tab("Fly"):
            self._build_sim_controls()
            with gui.add_folder("Compound eye (Mercator map, Fig. 7)"):
                self.eye_image = gui.add_image(np.zeros((180, 360, 3), np.uint8),
                                               format="jpeg", jpeg_quality=90)
                self.eye_text = gui.add_markdown("")
            self._plot_folder = gui.add_folder(f"Plots (last {PLOT_WINDOW:g} s)")
            self.plots: list = []
        with tabs.add_tab("Perturb"):
            self._build_perturbations()
        with tabs.add_tab("Controller"):
            self.gains_note = gui.add_markdown("")
            self._gains_folder = gui.add_folder("gains and set-points")
        with tabs.add_tab("View"):
            self._build_view_toggles()
        with tabs.add_tab("Replay"):
            self._build_replay()

    def _build_sim_controls(self) -> None:
        gui = self.server.gui
        self.preset = gui.add_dropdown("Preset", self._scenario_names(), initial_value="hover")
        self.preset.on_update(self._on_preset)
        self.b_start = gui.add_button("Start", color="green")
        self.b_pause = gui.add_button("Pause")
        self.b_reset = gui.add_button("Reset")
        self.b_step = gui.add_button("Step one wingbeat")
        self.b_start.on_click(lambda e: self._command(e, "start"))
        self.b_pause.on_click(lambda e: self._command(e, "pause"))
        self.b_reset.on_click(lambda e: self._command(e, "reset"))
        self.b_step.on_click(self._on_step)
        self.speed = gui.add_dropdown("Speed (× real time)", SPEEDS, initial_value="1")
        self.speed.on_update(self._on_speed)
        self.wings_note = gui.add_markdown("")

    def _build_perturbations(self) -> None:
        gui = self.server.gui
        with gui.add_folder("Gusts (world frame, relative to the heading)"):
            self.gust_amp = gui.add_slider("Amplitude (m/s)", *GUST_RANGE, 0.05, 0.3)
            self.gust_kind = gui.add_dropdown("Shape", GUST_KINDS, initial_value=GUST_KINDS[0])
            for name in ("lateral", "frontal", "vertical"):
                b = gui.add_button(f"{name.capitalize()} gust")
                b.on_click(lambda e, n=name: self._on_gust(e, n))
            b = gui.add_button("Clear gusts")
            b.on_click(lambda e: self._command(e, "delete_gust"))
        with gui.add_folder("Torque pulse (5 ms, like a magnetic pulse)"):
            self.torque = gui.add_slider("Torque (nN·m)", *TORQUE_RANGE, 0.5, 5.0)
            for axis in ("pitch", "roll", "yaw"):
                b = gui.add_button(f"{axis.capitalize()} pulse")
                b.on_click(lambda e, a=axis: self._on_perturb(e, a))
        with gui.add_folder("Steady wind (m/s, world)"):
            self.wind_sliders = [gui.add_slider(a, *WIND_RANGE, 0.01, 0.0) for a in "xyz"]
            for s in self.wind_sliders:
                s.on_update(self._on_wind)

    def _build_view_toggles(self) -> None:
        gui = self.server.gui
        self.show_force = gui.add_checkbox("Aerodynamic force arrow", True)
        self.show_wind = gui.add_checkbox("Wind / gust arrow", False)
        self.show_axes = gui.add_checkbox("Body axes (x fwd red, y left green, z up blue)",
                                          False)
        self.show_trail = gui.add_checkbox("Trail", True)
        self.follow = gui.add_checkbox("Follow camera", True)
        gui.add_markdown("Units: millimetres. Force arrow: 3 mm per body weight; wind "
                         "arrow: 10 mm per m/s, pointing where the air goes.")
        for box in (self.show_force, self.show_wind, self.show_axes):
            box.on_update(lambda e: self._apply_toggles())

    def _build_replay(self) -> None:
        gui = self.server.gui
        gui.add_markdown("Open the live recording or a finished run from `/runs`, then "
                         "scrub the timeline; the plots follow the cursor.")
        self.replay_source = gui.add_dropdown("Recording", (LIVE,), initial_value=LIVE)
        b = gui.add_button("Refresh list")
        b.on_click(lambda e: self._refresh_runs())
        self.b_open = gui.add_button("Open")
        self.b_open.on_click(self._on_open_replay)
        self.timeline = gui.add_slider("Time (s)", 0.0, 1.0, 0.001, 0.0, disabled=True)
        self.timeline.on_update(self._on_timeline)
        self.b_play = gui.add_button("Play / pause", disabled=True)
        self.b_play.on_click(self._on_play)
        self.replay_speed = gui.add_dropdown("Replay speed (×)", REPLAY_SPEEDS,
                                             initial_value="0.05")
        self.replay_speed.on_update(self._on_replay_speed)
        self.b_live = gui.add_button("Back to live", disabled=True)
        self.b_live.on_click(self._on_close_replay)
        self.replay_note = gui.add_markdown("")
        self._refresh_runs()

    # --- callbacks (a client's action → a session command) -----------------------------
    def _notify(self, event, title: str, body: str) -> None:
        if event is not None and event.client is not None:
            event.client.add_notification(title, body, color="red", auto_close_seconds=6.0)

    def _command(self, event, op: str, **args) -> Any:
        if event is not None and event.client is None:
            return None  # set from code: not a user's action
        try:
            return self.session.command(op, **args)
        except CommandError as err:
            self._notify(event, f"{op} refused", err.message)
            return None

    def _refuse(self, event, title: str, err: Exception, handle=None, value=None) -> None:
        """A client's invalid value: a notification, and the control set back."""
        text = err.message if isinstance(err, CommandError) else str(err)
        self._notify(event, f"{title} refused", text)
        if handle is not None:
            handle.value = value  # no client: not echoed back as a command

    def _scenario_names(self) -> tuple[str, ...]:
        """What the Preset picker offers: the presets GET /presets lists, then the scenario
        files uploaded to the server (PUT /files)."""
        names = sorted(scn.preset_paths())
        if self.files_dir is not None and self.files_dir.is_dir():
            names += sorted(p.name for p in self.files_dir.iterdir() if p.is_file()
                            and p.suffix in (".yaml", ".yml", ".json")
                            and sc.FILE_NAME.fullmatch(p.name))
        return tuple(names)

    def _scenario_for(self, name: str) -> tuple[dict, str | None]:
        """The validated, path-checked document the picker's `name` loads, and its preset
        name: through the API's own intake (POST /scenario's), so the viewer can load
        nothing the API would refuse. Raises CommandError."""
        from .api import build_document

        if name in scn.preset_paths():
            return build_document(sc.ScenarioRequest(preset=name), self._files()), name
        path = self._files() / name
        if not (sc.FILE_NAME.fullmatch(name) and path.suffix in (".yaml", ".yml", ".json")
                and path.is_file() and not path.is_symlink()
                and path.stat().st_size <= sc.MAX_FILE):
            raise CommandError(422, f"preset: {name!r} is neither a preset nor a scenario "
                               "file uploaded to the server", "preset")
        try:
            raw = scn.read(path, name)
        except scn.ScenarioError as err:
            raise CommandError(422, str(err), "preset") from None
        if not isinstance(raw, dict):
            raise CommandError(422, f"preset: {name} holds no scenario document", "preset")
        return build_document(sc.ScenarioRequest(scenario=raw), self._files()), None

    def _files(self) -> Path:
        return self.files_dir if self.files_dir is not None else Path("/nonexistent")

    def _on_preset(self, event) -> None:
        if event.client is None:
            return
        name = self.preset.value
        try:
            if not isinstance(name, str) or name not in self._scenario_names():
                raise CommandError(422, f"preset: {name!r} is not one of the picker's "
                                   "scenarios", "preset")
            doc, preset = self._scenario_for(name)
        except (CommandError, ValueError) as err:
            values, meta = self.session.read()
            self._refuse(event, "preset", err, self.preset, meta.get("preset") or "hover")
            return
        self._command(event, "load", document=doc, preset=preset)

    def _on_step(self, event) -> None:
        values, meta = self.session.read()
        f = meta.get("frequency") or 200.0
        self._command(event, "advance", duration=1.0 / f)

    def _on_speed(self, event) -> None:
        if event.client is None:
            return
        v = self.speed.value
        try:  # PUT /sim/speed's own check, after the picker's options
            if v not in SPEEDS:
                raise ValueError(f"speed: {v!r} is not one of {', '.join(SPEEDS)}")
            req = sc.SpeedRequest(speed=v if v == "max" else float(v))
        except ValueError as err:
            values, _ = self.session.read()
            now = float(bd.field(values, "speed")[0])
            self._refuse(event, "speed", err, self.speed, "max" if now < 0 else f"{now:g}")
            return
        self._command(event, "speed", speed=None if req.speed == "max" else req.speed)

    def _on_gust(self, event, name: str) -> None:
        from pydantic import TypeAdapter

        from flycore.wind import Gust

        if event.client is None:
            return
        values, _ = self.session.read()
        yaw = bd.signals(values).get("yaw", 0.0)
        yaw = 0.0 if not math.isfinite(yaw) else yaw
        try:
            a = _in_range(self.gust_amp, "gust amplitude", *GUST_RANGE)
            if self.gust_kind.value not in GUST_KINDS:
                raise ValueError(f"gust shape {self.gust_kind.value!r} is not one of "
                                 f"{', '.join(GUST_KINDS)}")
            heading = np.array([math.cos(yaw), math.sin(yaw), 0.0])
            left = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
            velocity = {"lateral": a * left, "frontal": -a * heading,
                        "vertical": np.array([0.0, 0.0, a])}[name]
            if self.gust_kind.value == "step":
                gust = {"kind": "step", "velocity": velocity.tolist()}
            else:
                gust = {"kind": "one_minus_cosine", "shape": "bump", "duration": 0.05,
                        "velocity": velocity.tolist()}
            TypeAdapter(Gust).validate_python(gust)  # POST /gusts's model
        except ValueError as err:
            self._refuse(event, "gust", err)
            return
        self._command(event, "add_gust", gust=gust)

    def _on_perturb(self, event, axis: str) -> None:
        if event.client is None:
            return
        try:  # POST /perturbations's model
            req = sc.PerturbationRequest(axis=axis, duration=5e-3, torque=_in_range(
                self.torque, "torque", *TORQUE_RANGE) * 1e-9)
        except ValueError as err:
            self._refuse(event, "pulse", err)
            return
        self._command(event, "perturb", axis=req.axis, torque=req.torque,
                      duration=req.duration)

    def _on_wind(self, event) -> None:
        if event.client is None:
            return
        try:  # PUT /wind's model
            req = sc.WindRequest(steady=[_in_range(s, f"wind {s.label}", *WIND_RANGE)
                                         for s in self.wind_sliders])
        except ValueError as err:
            self._refuse(event, "wind", err)
            self._seen = None  # read the session's wind back into the sliders
            return
        self._command(event, "set_wind", steady=list(req.steady))

    def _on_gain(self, event, path: str) -> None:
        if event.client is None:
            return
        handle = self._gain_handles.get(path)
        if handle is None:
            return
        value = bool(handle.value) if isinstance(handle.value, bool) else float(handle.value)
        # PATCH /gains's check: the session validates the merged controller section whole
        if self._command(event, "patch_gains", patch=patch_for(path, value)) is None:
            self._seen = None  # refused: read the session's value back into the slider

    def _apply_toggles(self) -> None:
        if self.fly is None:
            return
        self.fly.force.visible = self.show_force.value
        self.fly.wind.visible = self.show_wind.value
        self.fly.axes.visible = self.show_axes.value

    # --- replay -------------------------------------------------------------------------
    def _refresh_runs(self) -> None:
        options = [LIVE]
        if self.runs is not None:
            options += [r["id"] for r in self.runs.list()
                        if r["status"] in ("done", "diverged")]
        self.replay_source.options = tuple(options)

    def _on_open_replay(self, event) -> None:
        if event.client is None:
            return
        source = self.replay_source.value
        try:
            if not self._replayable(source):  # (a client may set the options too)
                raise ValueError(f"{source!r} is neither the live recording nor a finished "
                                 "run (GET /runs)")
            self.open_replay(source)
        except (CommandError, ValueError, OSError, KeyError, CorruptRun) as err:
            self._refuse(event, "replay", err, self.replay_source, LIVE)

    def _replayable(self, source: str) -> bool:
        if source == LIVE:
            return True
        if self.runs is None or not sc.FILE_NAME.fullmatch(source):
            return False
        try:
            return self.runs.get(source)["status"] in ("done", "diverged")
        except KeyError:
            return False

    def open_replay(self, source: str) -> None:
        """Show a recording instead of the live session: `LIVE` or a run id."""
        import tempfile

        from .replay import Replay, read_recording

        if source == LIVE:
            doc = self.session.command("scenario")
            with tempfile.TemporaryDirectory() as tmp:
                path = Path(tmp) / "live.parquet"
                self.session.command("recording", path=str(path))
                cols = read_recording(path)
        else:
            doc = self.runs.scenario(source)
            cols = read_recording(self.runs.recording(source))
        replay = Replay(scn.validate(doc), cols, source)
        self._replay_playing = False
        self._history.clear()
        self._trail.clear()
        self.replay, self.replay_doc = replay, doc
        self._replay_t = replay.start
        step = float(np.median(np.diff(replay.t))) if len(replay.t) > 1 else 1e-3
        self.timeline.min, self.timeline.max = replay.start, max(replay.end,
                                                                 replay.start + step)
        self.timeline.step = step
        self.timeline.value = replay.start
        self.timeline.disabled = self.b_play.disabled = self.b_live.disabled = False
        self.replay_note.content = (f"Replaying **{source}**: {len(replay.t)} rows, "
                                    f"t = {replay.start:.3f}–{replay.end:.3f} s.")

    def _on_timeline(self, event) -> None:
        if event.client is not None and self.replay is not None:
            t = float(self.timeline.value)
            if not math.isfinite(t):
                self._refuse(event, "time", ValueError(f"time: {t} is not a number"),
                             self.timeline, self._replay_t)
                return
            self._replay_t = float(np.clip(t, self.replay.start, self.replay.end))

    def _on_replay_speed(self, event) -> None:
        if event.client is not None and self.replay_speed.value not in REPLAY_SPEEDS:
            self._refuse(event, "replay speed", ValueError(
                f"replay speed: {self.replay_speed.value!r} is not one of "
                f"{', '.join(REPLAY_SPEEDS)}"), self.replay_speed, "0.05")

    def _on_play(self, event) -> None:
        if event.client is not None and self.replay is not None:
            if self._replay_t >= self.replay.end:
                self._replay_t = self.replay.start
            self._replay_playing = not self._replay_playing

    def _on_close_replay(self, event) -> None:
        if event.client is None:
            return
        self.close_replay()

    def close_replay(self) -> None:
        self.replay = None
        self._replay_playing = False
        self._history.clear()
        self._trail.clear()
        self._key = self._seen = None  # redraw the live scenario
        self.timeline.disabled = self.b_play.disabled = self.b_live.disabled = True
        self.replay_note.content = "Showing the live session."

    # --- the loop -------------------------------------------------------------------------
    def _run(self) -> None:
        period = 1.0 / POSE_HZ
        last_error = None
        while not self._stop.is_set():
            start = time.perf_counter()
            try:
                if self.replay is not None:
                    self._tick_replay(period)
                else:
                    self._tick_live()
                last_error = None
            except Exception as err:  # keep drawing; report a new error once
                if repr(err) != last_error:
                    traceback.print_exc()
                    last_error = repr(err)
            self._stop.wait(max(0.0, period - (time.perf_counter() - start)))

    def _due(self, what: str, hz: float) -> bool:
        now = time.perf_counter()
        if now - self._last[what] >= 1.0 / hz:
            self._last[what] = now
            return True
        return False

    def _tick_live(self) -> None:
        values, meta = self.session.read()
        if not meta.get("scenario") or meta.get("status") == "loading":
            return
        if (meta["epoch"], meta["revision"]) != self._seen:
            self._sync(meta)
        frame, sig = _frame_from_snapshot(values)
        speed = float(bd.field(values, "speed")[0])
        running = meta["status"] == "running"
        exact = not running or 0 < speed <= EXACT_SPEED
        self._draw(frame, exact)
        self._remember(frame, sig)
        if self._due("eye", EYE_HZ) and bd.field(values, "eye_valid")[0] == 1.0:
            n = int(bd.field(values, "eye_n")[0])
            rgb = bd.field(values, "eye")[:3 * n].reshape(-1, 3)
            self._show_eye(rgb, sig)
        if self._due("plot", PLOT_HZ):
            self._update_plots(self._window())
        if self._due("status", STATUS_HZ):
            rtf = float(bd.field(values, "rtf")[0])
            behind = bool(bd.field(values, "behind")[0])
            text = (f"**t = {frame.t:.3f} s** · **{meta['status']}** · speed "
                    f"{'max' if speed < 0 else f'{speed:g}×'} · achieved "
                    f"{rtf:.2f}× real time" + (" (the machine cannot keep up)" if behind
                                               else ""))
            if meta["status"] == "diverged":
                text += f"  \n⚠ diverged at t = {meta['diverged_at']:.4f} s: {meta['reason']}"
            text += f"  \nscenario **{meta['scenario']}**"
            self.status.content = text
            self._wings_note(exact, speed, running)
            label = "max" if speed < 0 else f"{speed:g}"
            if label in SPEEDS and self.speed.value != label:
                self.speed.value = label  # a `PUT /sim/speed` moves the picker

    def _wings_note(self, exact: bool, speed: float, running: bool) -> None:
        if exact:
            text = ("Wings: **exact pose** " + ("(paused)" if not running else
                                               f"(≤ {EXACT_SPEED}× real time)"))
        else:
            text = (f"Wings: **stroke envelope** — faster than {EXACT_SPEED}× a 200 Hz "
                    "wingbeat would alias at screen rates; slow to ≤ 0.05× to see it beat")
        if self.wings_note.content != text:
            self.wings_note.content = text

    def _sync(self, meta: dict) -> None:
        """Follow a change of the live scenario: redraw the fly and world when their data
        changed, clear the history on a reset or load, read gains and wind back. It is
        marked done first: a sync that fails is reported once, not retried every tick."""
        self._seen = (meta["epoch"], meta["revision"])
        doc = self.session.command("scenario")
        self.doc = doc
        self._rebuild(doc)
        if meta["epoch"] != self._epoch:
            self._epoch = meta["epoch"]
            self._history.clear()
            self._trail.clear()
        if meta.get("preset") and meta["preset"] != self.preset.value:
            self.preset.value = meta["preset"]  # no client: not echoed back as a load
        self._sync_gains(doc.get("controller"))
        steady = doc["wind"]["steady"]
        for s, v in zip(self.wind_sliders, steady, strict=True):
            if abs(s.value - v) > 1e-12:
                s.value = float(np.clip(v, s.min, s.max))

    def _rebuild(self, doc: dict) -> None:
        key = json.dumps({k: doc.get(k) for k in ("morphology", "kinematics", "scene",
                                                  "initial", "name")}, sort_keys=True)
        if key == self._key:
            return
        scenario = scn.validate(doc)
        with self.server.atomic():
            self.server.scene.reset()
            geometry = s3.FlyGeometry.build(scenario)
            from flycore.plant import FlyModel

            weight = FlyModel.build(scenario).total_mass * max(scenario.gravity, 9.81)
            # Everything hangs under /root, which the follow camera shifts so the fly
            # stays at the origin the camera orbits (moving the world, not the camera,
            # leaves each browser's own orbit and zoom alone).
            self.root = self.server.scene.add_frame(ROOT, show_axes=False)
            self.fly = s3.FlyScene(self.server.scene, geometry, weight, root=ROOT)
            self._world = s3.add_world(self.server.scene, scenario, root=ROOT)
            self.trail = self.server.scene.add_line_segments(
                f"{ROOT}/trail", np.zeros((1, 2, 3)), (230, 140, 30), thickness=0.15)
            world = scenario.build_scene()
            if world is not None:
                self.server.scene.set_background_image(s3.sky_image(world))
            else:
                self.server.scene.set_background_image(None)
        self._apply_toggles()
        self._build_plots(scenario)
        has_scene = world is not None
        self.eye_text.content = "" if has_scene else (
            "This scenario has **no visual scene**, so the eye sees nothing: load `drum`, "
            "`tunnel` or another preset with a scene.")
        if not has_scene:
            self.eye_image.image = np.full((180, 360, 3), 230, np.uint8)
        self._key = key

    def _sync_gains(self, gains: dict | None) -> None:
        gui = self.server.gui
        specs = gain_specs(gains) if gains else []
        paths = tuple(s.path for s in specs)
        if paths != self._gain_paths:
            for h in self._gain_handles.values():
                h.remove()
            self._gain_handles = {}
            for folder in getattr(self, "_gain_folders", []):
                folder.remove()
            self._gain_folders = []
            loop = None
            for spec in specs:
                name = spec.path.split(".")[0]
                if name != loop:
                    loop = name
                    with self._gains_folder:
                        folder = gui.add_folder(name.replace("_", " "),
                                                expand_by_default=name == "angular_rate")
                    self._gain_folders.append(folder)
                value = get_path(gains, spec.path)
                with folder:
                    if spec.kind == "flag":
                        h = gui.add_checkbox(spec.label, bool(value))
                    else:
                        v = float(np.clip(value, spec.lo, spec.hi))
                        h = gui.add_slider(spec.label, spec.lo, spec.hi, spec.step, v,
                                           hint=spec.unit or None)
                h.on_update(lambda e, p=spec.path: self._on_gain(e, p))
                self._gain_handles[spec.path] = h
            self._gain_paths = paths
            self.gains_note.content = (
                "No controller in this scenario (open loop)." if not specs else
                "Sliders from the controller schema (flycore.control): changes go to the "
                "session at once, as `PATCH /gains` does; API changes move them.")
            return
        for spec in specs:
            h, value = self._gain_handles[spec.path], get_path(gains, spec.path)
            if spec.kind == "flag":
                if h.value != bool(value):
                    h.value = bool(value)
            elif value is not None and abs(h.value - value) > 1e-12:
                if not spec.lo <= value <= spec.hi:  # widen to show an API's value
                    h.min, h.max = min(h.min, value), max(h.max, value)
                h.value = float(value)

    # --- drawing --------------------------------------------------------------------------
    def _draw(self, frame: s3.Frame, exact: bool) -> None:
        fly = self.fly
        if fly is None:
            return
        with self.server.atomic():
            fly.show_exact(exact)
            fly.pose(frame)
            if self._due("trail", TRAIL_HZ):
                self._trail.append(np.asarray(frame.position) * s3.MM)
                self.trail.visible = self.show_trail.value
                if len(self._trail) > 1 and self.show_trail.value:
                    pts = np.array(self._trail)
                    self.trail.points = np.stack([pts[:-1], pts[1:]], 1)
            shift = -np.asarray(frame.position) * s3.MM if self.follow.value else np.zeros(3)
            self.root.position = shift
        self.frames += 1

    def _show_eye(self, rgb: np.ndarray, sig: dict) -> None:
        n = len(rgb)
        if n not in self.eye_maps:
            self.eye_maps[n] = EyeMap(bd.EYE_MAPS_BY_SIZE[n])
        self.eye_image.image = self.eye_maps[n].image(rgb)
        parts = ["Left field on the left, ahead in the centre; elevation ±80° (Mercator)."]
        if math.isfinite(sig.get("wfi", math.nan)):
            parts.append(f"wide-field neuron **{sig['wfi']:.3g}**")
        if math.isfinite(sig.get("stripe_angle", math.nan)):
            parts.append(f"stripe angle **{math.degrees(sig['stripe_angle']):.1f}°**")
        if math.isfinite(sig.get("forward_flow", math.nan)):
            parts.append(f"forward flow **{sig['forward_flow']:.3g}**")
        self.eye_text.content = " · ".join(parts)

    def _remember(self, frame: s3.Frame, sig: dict) -> None:
        h = self._history
        if h and frame.t <= h[-1][0]:
            return
        h.append((frame.t, sig))
        while h and h[0][0] < frame.t - PLOT_WINDOW:
            h.popleft()

    def _window(self) -> dict[str, np.ndarray]:
        if not self._history:
            return {}
        cols = {"t": np.array([t for t, _ in self._history])}
        for name in self._plot_columns:
            cols[name] = np.array([s.get(name, math.nan) for _, s in self._history])
        return cols

    def _build_plots(self, scenario: scn.Scenario) -> None:
        from viser import uplot

        gui = self.server.gui
        for p in self.plots:
            p.remove()
        self.plots = []
        has_controller = scenario.controller is not None
        self._plot_columns = set()
        self._plot_series = []
        for title, series in PLOTS:
            chosen = []
            for col, label, colour, dashed in series:
                if col.startswith("setpoint_") and not has_controller:
                    continue
                if col in WORLD_VELOCITY and not has_controller:
                    col, label = WORLD_VELOCITY[col], label + " (world " + \
                        WORLD_VELOCITY[col][1] + ")"
                if col in MODE_NAMES and not has_controller:
                    continue
                if col.startswith("lptc_") and not scenario.motion_vision.lptc:
                    continue
                chosen.append((col, label, colour, dashed))
            if not chosen:
                continue
            self._plot_columns |= {c for c, *_ in chosen}
            specs = [uplot.Series(label="t (s)")] + [
                uplot.Series(label=label, stroke=colour, width=1.5,
                             **({"dash": [6, 4]} if dashed else {}))
                for _, label, colour, dashed in chosen]
            data = tuple(np.zeros(2) for _ in range(len(chosen) + 1))
            with self._plot_folder:
                handle = gui.add_uplot(data, tuple(specs), title=title, aspect=2.2,
                                       scales={"x": uplot.Scale(time=False, auto=True)},
                                       legend=uplot.Legend(show=True))
            self.plots.append(handle)
            self._plot_series.append([c for c, *_ in chosen])

    def _update_plots(self, cols: dict[str, np.ndarray]) -> None:
        if not cols or len(cols.get("t", ())) < 2:
            return
        t = cols["t"]
        for handle, names in zip(self.plots, self._plot_series, strict=True):
            ys = []
            for n in names:
                y = cols.get(n, np.full(len(t), math.nan))
                y = np.where(np.isfinite(y), y, 0.0)
                ys.append(y * s3.MM if n in MM_COLUMNS else y)
            handle.data = (t, *ys)

    def _tick_replay(self, period: float) -> None:
        r = self.replay
        if self._key != ("replay", r.label):
            self._rebuild(self.replay_doc)
            self._key = ("replay", r.label)
        if self._replay_playing:
            self._replay_t += period * float(self.replay_speed.value)
            if self._replay_t >= r.end:
                self._replay_t, self._replay_playing = r.end, False
            self.timeline.value = float(np.clip(self._replay_t, self.timeline.min,
                                                self.timeline.max))
        i = r.index(self._replay_t)
        frame = r.frame(i)
        speed = float(self.replay_speed.value)
        exact = not self._replay_playing or speed <= EXACT_SPEED
        self._draw(frame, exact)
        if self._due("plot", PLOT_HZ):
            self._update_plots(r.window(i, PLOT_WINDOW))
        if self._due("eye", EYE_HZ):
            self._replay_eye(frame, i)
        if self._due("status", STATUS_HZ):
            self.status.content = (f"**Replay** of {r.label} · **t = {frame.t:.3f} s** of "
                                   f"{r.end:.3f} s · "
                                   + ("playing" if self._replay_playing else "paused"))
            self._wings_note(exact, speed, self._replay_playing)

    def _replay_eye(self, frame: s3.Frame, i: int) -> None:
        """The eye at the recorded pose, rendered here (a recording keeps no images)."""
        if getattr(self, "_replay_vision_key", None) != self.replay.label:
            from flycore.motion_vision import Vision

            world = self.replay.scenario.build_scene()
            self._replay_vision = None if world is None else Vision(
                world, self.replay.scenario.vision)
            self._replay_vision_key = self.replay.label
        if self._replay_vision is None:
            return
        eye = frame.position + frame.rotation @ (self.fly.geometry.eye / s3.MM)
        rgb = self._replay_vision.look(eye, frame.rotation)
        sig = {n: self.replay.value(n, i) for n in ("wfi", "stripe_angle", "forward_flow")}
        self._show_eye(rgb, sig)

    # --- lifetime ---------------------------------------------------------------------
    def close(self) -> None:
        """Stop drawing and the viser server (its port is released)."""
        self._stop.set()
        self._thread.join(5)
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()
