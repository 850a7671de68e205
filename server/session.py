"""The live session: one `Simulation` owned by one process of its own.

DART and the numba kernels hold the GIL, so a simulation in a thread beside the web
server makes every request wait for it (ARCHITECTURE.md: `/state` p99 156 ms in a thread,
3 ms from a process). Here the session process runs the simulation, paced to a chosen
speed, and publishes a snapshot into shared memory after every chunk (`board.Board`);
everything else sends it commands over a pipe and gets an answer — ok, or an error with
an HTTP status and the field it names.

`Session` is the server-side handle; `SessionLoop` runs inside the session process.
"""

from __future__ import annotations

import copy
import math
import multiprocessing as mp
import threading
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from . import board as bd

# Wall-clock seconds of simulation between two looks at the command pipe (and two
# snapshots) while running: 60 snapshots a second keeps a 60 Hz viewer fed.
CHUNK_WALL = 1 / 60
MAX_CHUNK_SIM = 0.02  # s of simulated time per chunk at most, so commands stay prompt
RTF_WINDOW = 1.0  # s of wall time over which the achieved real-time factor is averaged
DISPLAY_EYE_PERIOD = 1 / 20  # s wall: the eye rendered for display when not in the loop
MAX_CHANGES = 10_000  # live changes logged for a recording's provenance (≈ 2 kB each at most)


class CommandError(Exception):
    """A command the session refused: HTTP status, message, and the field it names."""

    def __init__(self, status: int, message: str, field: str | None = None):
        super().__init__(message)
        self.status, self.message, self.field = status, message, field

    def as_dict(self) -> dict:
        return {"status": self.status, "error": self.message, "field": self.field}


def error_field(err: Exception) -> str | None:
    """The dotted field a ScenarioError names (its `field`, or its message's first path)."""
    field = getattr(err, "field", None)
    if field:
        return field
    text = str(err).removeprefix("invalid scenario:").strip()
    head = text.split(":", 1)[0].strip()
    return head if head and " " not in head else None


def scenario_error(err: Exception, prefix: str = "") -> CommandError:
    field = error_field(err)
    if field and prefix and not field.startswith(prefix):
        field = f"{prefix}.{field}" if field != "(root)" else prefix
    return CommandError(422, str(err), field)


# --- inside the session process -------------------------------------------------------

class SessionLoop:
    """Owns the live Simulation: paces it, answers commands, publishes snapshots."""

    def __init__(self, conn, board_name: str, window: float, data_dir: Path):
        self.conn, self.board = conn, bd.Board.attach(board_name)
        self.window, self.data_dir = window, data_dir
        self.sim = None
        self.status, self.reason, self.diverged_at = "paused", None, None
        self.speed: float | None = 1.0  # None: as fast as possible
        self.revision = self.epoch = 0
        self.preset: str | None = None
        self.gust_ids: list[int] = []
        self.next_gust = 1
        self.rtf, self.behind = 0.0, False
        self._rtf_samples: list[tuple[float, float]] = []
        self._eye_at = 0.0
        self._display_eye = None
        self.quit = False

    # --- the loop ------------------------------------------------------------------
    def serve(self) -> None:
        self.publish(meta=True)
        clock_wall = clock_sim = None  # the pacing reference: sim time due = speed × wall
        wait = 0.05
        while not self.quit:
            running = self.status == "running"
            if self.conn.poll(wait if running else 0.05):
                self.handle(self.conn.recv())
                clock_wall = None
                wait = 0.0
                continue
            wait = 0.0
            if not running:
                continue
            now = time.perf_counter()
            if clock_wall is None:
                clock_wall, clock_sim = now, self.sim.t
            if self.speed is None:
                self.behind = False
                self.run_chunk(MAX_CHUNK_SIM)
                continue
            dt = self.sim.plant.dt
            chunk = clock_sim + (now - clock_wall) * self.speed - self.sim.t
            least = max(dt, CHUNK_WALL * self.speed)  # a frame's worth, at least a step
            most = min(MAX_CHUNK_SIM, 4 * CHUNK_WALL * self.speed)
            if chunk < least:
                wait = min(CHUNK_WALL, (least - chunk) / self.speed)
                continue
            self.behind = chunk > most
            if self.behind:  # cannot keep up: run flat out and say so, never queue lag
                chunk = most
                clock_wall, clock_sim = now, self.sim.t
            self.run_chunk(chunk)

    def run_chunk(self, duration: float) -> None:
        from flycore.plant import Divergence

        try:
            self.sim.advance(duration)
        except Divergence as err:
            self.status, self.reason, self.diverged_at = "diverged", str(err), self.sim.t
            self.publish(meta=True)
            return
        now = time.perf_counter()
        samples = self._rtf_samples
        samples.append((now, self.sim.t))
        while len(samples) > 2 and now - samples[1][0] > RTF_WINDOW:
            samples.pop(0)
        (w0, t0), (w1, t1) = samples[0], samples[-1]
        self.rtf = (t1 - t0) / (w1 - w0) if w1 > w0 else 0.0
        self.publish()

    # --- commands --------------------------------------------------------------------
    def handle(self, message: dict) -> None:
        op, args = message["op"], message.get("args", {})
        try:
            method = getattr(self, f"op_{op}", None)
            if method is None:
                raise CommandError(400, f"unknown command {op!r}")
            if self.sim is None and op not in ("load", "shutdown"):
                raise CommandError(409, "no scenario is loaded")
            reply = {"ok": True, "result": method(**args)}
        except CommandError as err:
            reply = {"ok": False, **err.as_dict()}
        except Exception as err:  # a bug must not take the session down: report it
            traceback.print_exc()
            reply = {"ok": False, "status": 500, "error": f"{type(err).__name__}: {err}",
                     "field": None}
        self.publish(meta=True)
        self.conn.send(reply)

    def op_load(self, document: dict, preset: str | None = None) -> dict:
        from flycore.scenario import ScenarioError, validate
        from flycore.simulation import Simulation

        try:
            scenario = validate(document)
        except ScenarioError as err:
            raise scenario_error(err) from None
        before, self.status = self.status, "loading"
        self.publish(meta=True)
        try:
            rows = max(1, round(self.window / scenario.record.interval))
            sim = Simulation(scenario, window=rows)
        except ScenarioError as err:
            self.status = before
            raise scenario_error(err) from None
        except (ValueError, OSError) as err:  # what a user's mesh or table files can cause
            self.status = before
            raise CommandError(422, f"the scenario does not build: {err}") from None
        self.sim, self.preset = sim, preset
        self.initial = sim.snapshot()
        # Provenance of the live recording: the document as loaded and every live change
        # since, at the physics step it was made (flycore.provenance.replay redoes them).
        self.loaded_document = scenario.model_dump(mode="json")
        self.changes, self.changes_dropped = [], 0
        self.gust_ids = list(range(1, len(scenario.wind.gusts) + 1))
        self.next_gust = len(self.gust_ids) + 1
        self._display_eye = None
        if scenario.scene is not None and sim.vision is None:
            from flycore.motion_vision import Vision

            self._display_eye = Vision(scenario.build_scene(), scenario.vision)
        self._after_jump()
        self.revision += 1
        return self.op_scenario()

    def _after_jump(self) -> None:
        self.status, self.reason, self.diverged_at = "paused", None, None
        self.epoch += 1
        self._rtf_samples.clear()
        self.rtf, self.behind = 0.0, False

    def op_scenario(self) -> dict:
        return self.sim.scenario.model_dump(mode="json")

    def op_start(self) -> None:
        if self.status == "diverged":
            raise CommandError(409, f"the simulation diverged ({self.reason}); reset first")
        self.status = "running"

    def op_pause(self) -> None:
        if self.status == "running":
            self.status = "paused"

    def op_reset(self) -> None:
        """Back to t = 0 with the live scenario as it now stands (gains, wind, gusts)."""
        self._log({"step": self.sim.plant.steps, "t": self.sim.t, "op": "reset"})
        self.sim.restore(self.initial)
        self._after_jump()

    def op_advance(self, duration: float) -> None:
        if self.status == "diverged":
            raise CommandError(409, f"the simulation diverged ({self.reason}); reset first")
        self.status = "running"
        end = self.sim.t + duration
        while self.status == "running" and self.sim.t < end - self.sim.plant.dt / 2:
            self.run_chunk(min(MAX_CHUNK_SIM, end - self.sim.t))
        if self.status == "running":
            self.status = "paused"

    def op_speed(self, speed: float | None) -> None:
        self.speed = speed
        self._rtf_samples.clear()

    def _set(self, path: str, value: Any) -> None:
        from flycore.scenario import ScenarioError

        try:
            self.sim.set(path, value)
        except ScenarioError as err:
            raise scenario_error(err, path) from None
        self._log({"step": self.sim.plant.steps, "t": self.sim.t, "op": "set", "path": path,
                   "value": copy.deepcopy(value)})
        self.revision += 1

    def _log(self, change: dict) -> None:
        """Log a live change for the recording's provenance; past MAX_CHANGES (an
        hours-long demo) they are counted, not kept, and the log says it is incomplete."""
        if len(self.changes) < MAX_CHANGES:
            self.changes.append(change)
        else:
            self.changes_dropped += 1

    def op_gains(self) -> dict:
        if self.sim.scenario.controller is None:
            raise CommandError(409, "the loaded scenario has no controller")
        return self.sim.scenario.controller.model_dump(mode="json")

    def op_patch_gains(self, patch: dict) -> dict:
        from pydantic import ValidationError

        from flycore.control import ControllerConfig
        from flycore.scenario import ScenarioError

        current = self.op_gains()
        merged = merge_patch(current, patch)
        try:  # validate the whole section first, so nothing is half-applied
            ControllerConfig.model_validate(merged)
        except ValidationError as err:
            raise scenario_error(ScenarioError.from_validation(err, ("controller",)),
                                 "controller") from None
        self._set("controller", merged)
        return self.op_gains()

    def op_gusts(self) -> list[dict]:
        gusts = self.sim.scenario.wind.gusts
        return [{"id": i, "gust": g.model_dump(mode="json")}
                for i, g in zip(self.gust_ids, gusts, strict=True)]

    def op_add_gust(self, gust: dict) -> dict:
        gust = dict(gust)
        if gust.get("kind") != "spatial":
            gust.setdefault("start", self.sim.t)
        gusts = [g.model_dump(mode="json") for g in self.sim.scenario.wind.gusts]
        ids = list(self.gust_ids)
        if len(gusts) >= 64:  # the schema's limit: forget the oldest bumps that are over
            keep = [k for k, g in enumerate(gusts) if not _gust_over(g, self.sim.t)]
            gusts, ids = [gusts[k] for k in keep], [ids[k] for k in keep]
        self._set("wind.gusts", gusts + [gust])
        self.gust_ids = ids + [self.next_gust]
        self.next_gust += 1
        return self.op_gusts()[-1]

    def op_delete_gust(self, gust_id: int | None = None) -> None:
        gusts = [g.model_dump(mode="json") for g in self.sim.scenario.wind.gusts]
        if gust_id is None:
            keep = []
        elif gust_id not in self.gust_ids:
            raise CommandError(404, f"no gust with id {gust_id}")
        else:
            keep = [k for k, i in enumerate(self.gust_ids) if i != gust_id]
        self._set("wind.gusts", [gusts[k] for k in keep])
        self.gust_ids = [self.gust_ids[k] for k in keep]

    def op_wind(self) -> dict:
        return {"steady": list(self.sim.scenario.wind.steady)}

    def op_set_wind(self, steady: list[float]) -> dict:
        self._set("wind.steady", tuple(steady))
        return self.op_wind()

    def op_perturb(self, axis: str, torque: float, duration: float) -> dict:
        t = self.sim.t
        pulses = [p.model_dump(mode="json") for p in self.sim.scenario.perturbations]
        if len(pulses) >= 64:  # the schema's limit: forget the pulses that are over
            pulses = [p for p in pulses if p["start"] + p["duration"] > t]
        pulse = {"axis": axis, "torque": torque, "start": t, "duration": duration}
        self._set("perturbations", pulses + [pulse])
        return pulse

    def op_provenance(self, since: float | None = None) -> dict:
        """The live recording's provenance (flycore.provenance): the live scenario now,
        the document as loaded, the changes since with their steps, and the step reached."""
        from flycore import provenance

        return provenance.make(self.sim.scenario, "server session",
                               initial_scenario=self.loaded_document,
                               changes=copy.deepcopy(self.changes),
                               changes_dropped=self.changes_dropped,
                               steps=self.sim.plant.steps, since=since)

    def op_recording(self, path: str, since: float | None = None) -> dict:
        rows = self.sim.recorder.save(Path(path), since=since,
                                      provenance=self.op_provenance(since))
        return {"rows": rows, "path": path}

    def op_shutdown(self) -> dict | None:
        self.quit = True
        if self.sim is None:
            return None
        out = self.data_dir / "session" / time.strftime("recording-%Y%m%d-%H%M%S.parquet")
        out.parent.mkdir(parents=True, exist_ok=True)
        return self.op_recording(str(out))

    # --- publishing ----------------------------------------------------------------------
    def publish(self, meta: bool = False) -> None:
        fields: dict[str, Any] = {
            "status": bd.STATUS.index(self.status),
            "speed": -1.0 if self.speed is None else self.speed,
            "rtf": self.rtf, "behind": float(self.behind),
            "revision": self.revision, "epoch": self.epoch,
        }
        sim = self.sim
        if sim is not None:
            fields.update(self._pose(sim))
        self.board.write(fields, self._meta() if meta else None)

    def _meta(self) -> dict:
        sim = self.sim
        return {
            "status": self.status, "reason": self.reason, "diverged_at": self.diverged_at,
            "preset": self.preset, "revision": self.revision, "epoch": self.epoch,
            "scenario": sim.scenario.name if sim else None,
            "wing_names": [w.name for w in sim.plant.model.wings] if sim else [],
            "has_controller": bool(sim and sim.controller is not None),
            "has_vision": bool(sim and sim.vision is not None),
            "has_scene": bool(sim and sim.scenario.scene is not None),
            "frequency": sim.plant.f0 if sim else None,
        }

    def _pose(self, sim) -> dict[str, Any]:
        from flycore.rotations import exp_so3
        from flycore.wind import wind_velocity

        s = sim.signals()
        q = sim.plant.skel.getPositions()
        r_body = exp_so3(q[0:3])
        wings = np.full(4 * bd.MAX_WINGS, np.nan)
        for k, r in enumerate(sim.plant.wing_rotations()):
            wings[4 * k:4 * k + 4] = quaternion_wxyz(r)
        pulses = sim.plant.pulse_table
        active = (pulses[:, 0] <= sim.t) & (sim.t < pulses[:, 1])
        torque = pulses[active, 2:5].sum(axis=0)
        out = {
            "t": sim.t,
            "signals": [s.get(c, math.nan) for c in bd.SIGNALS],
            "body_quaternion": quaternion_wxyz(r_body), "body_position": q[3:6],
            "n_wings": len(sim.plant.model.wings), "wing_quaternions": wings,
            "wind": wind_velocity(sim.plant.wind_table, sim.t, q[3:6]),
            "external_torque": (torque[0], -torque[1], torque[2]),
        }
        if not np.all(np.isfinite(q)):
            out["eye_valid"] = 0.0
        elif sim.vision is not None and sim.vision.eye.n_ommatidia == bd.N_OMMATIDIA:
            out["eye"], out["eye_valid"] = sim.vision.ommatidia.ravel(), 1.0
        elif sim.vision is not None:  # another eye map: the board holds the paper's eye
            out["eye_valid"] = 0.0
        elif self._display_eye is not None:
            now = time.perf_counter()
            if now - self._eye_at >= DISPLAY_EYE_PERIOD:
                self._eye_at = now
                eye = q[3:6] + r_body @ sim.plant.model.eye
                out["eye"], out["eye_valid"] = self._display_eye.look(eye, r_body).ravel(), 1.0
        else:
            out["eye_valid"] = 0.0
        return out


def _gust_over(gust: dict, t: float) -> bool:
    return (gust.get("kind") == "one_minus_cosine" and gust.get("shape") == "bump"
            and gust["start"] + gust["duration"] < t)


def quaternion_wxyz(r: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix."""
    from scipy.spatial.transform import Rotation

    if not np.all(np.isfinite(r)):  # a diverged state: nothing to pose
        return np.full(4, np.nan)
    x, y, z, w = Rotation.from_matrix(r).as_quat()
    return np.array([w, x, y, z])


def merge_patch(target: Any, patch: Any) -> Any:
    """RFC 7396 JSON merge patch: objects merge key by key, null deletes (→ default)."""
    if not isinstance(patch, dict):
        return copy.deepcopy(patch)
    out = dict(target) if isinstance(target, dict) else {}
    for key, value in patch.items():
        if value is None:
            out.pop(key, None)
        else:
            out[key] = merge_patch(out.get(key), value)
    return out


def session_main(conn, board_name: str, window: float, data_dir: str) -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the server process decides when to stop
    loop = SessionLoop(conn, board_name, window, Path(data_dir))
    try:
        loop.serve()
    finally:
        loop.board.close()


# --- in the server process ---------------------------------------------------------------

class Session:
    """The server's handle on the session process: commands and the latest snapshot.

    Parameters
    ----------
    data_dir : where the session's recordings go on shutdown
    window : seconds of live recording kept (a ring), so a day-long demo stays bounded
    """

    def __init__(self, data_dir: Path, window: float = 180.0):
        self.data_dir, self.window = Path(data_dir), window
        self.board = bd.Board.create()
        ctx = mp.get_context("spawn")
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=session_main, name="flycore-session", daemon=True,
                                   args=(child, self.board.name, window, str(self.data_dir)))
        self.process.start()
        self._lock = threading.Lock()

    def command(self, op: str, timeout: float = 600.0, **args) -> Any:
        """Send one command; its result, or CommandError as the session answered it."""
        with self._lock:
            if not self.process.is_alive():
                raise CommandError(503, "the session process has stopped")
            try:
                self.conn.send({"op": op, "args": args})
                if not self.conn.poll(timeout):
                    raise CommandError(504, f"the session did not answer {op!r} in {timeout} s")
                reply = self.conn.recv()
            except (EOFError, OSError):
                raise CommandError(503, "the session process has stopped") from None
        if not reply["ok"]:
            raise CommandError(reply["status"], reply["error"], reply.get("field"))
        return reply["result"]

    def read(self) -> tuple[np.ndarray, dict]:
        """The latest published snapshot (values laid out by board.LAYOUT, meta)."""
        return self.board.read()

    def close(self) -> dict | None:
        """Stop the session process; its live recording is saved under data_dir/session."""
        saved = None
        if self.process.is_alive():
            try:
                saved = self.command("shutdown", timeout=60)
            except CommandError:
                pass
            self.process.join(10)
            if self.process.is_alive():
                self.process.kill()
                self.process.join()
        self.conn.close()
        self.board.close()
        return saved
