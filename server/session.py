"""The live session: one `Simulation` owned by one process of its own.

DART and the numba kernels hold the GIL, so a simulation in a thread beside the web
server makes every request wait for it (ARCHITECTURE.md: `/state` p99 156 ms in a thread,
3 ms from a process). Here the session process runs the simulation, paced to a chosen
speed, and publishes a snapshot into shared memory after every chunk (`board.Board`);
everything else sends it typed commands (`commands`) over a pipe, each with a request id,
and gets the answer to that request — ok, or an error with an HTTP status and the field
it names.

`Session` is the server-side handle; `SessionLoop` runs inside the session process. The
handle supervises the process: when it dies, `/health` and `/state` say so and the
handle starts a new one from the live scenario as it stood (the document loaded and
every change since); the recording up to the last checkpoint is kept on disk.
"""

from __future__ import annotations

import copy
import itertools
import math
import multiprocessing as mp
import multiprocessing.connection as mpc
import os
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from . import board as bd
from . import commands as cm

# Wall-clock seconds of simulation between two looks at the command pipe (and two
# snapshots) while running: 60 snapshots a second keeps a 60 Hz viewer fed.
CHUNK_WALL = 1 / 60
MAX_CHUNK_SIM = 0.02  # s of simulated time per chunk at most, so commands stay prompt
RTF_WINDOW = 1.0  # s of wall time over which the achieved real-time factor is averaged
DISPLAY_EYE_PERIOD = 1 / 20  # s wall: the eye rendered for display when not in the loop
MAX_CHANGES = 10_000  # live changes logged for a recording's provenance (≈ 2 kB each at most)
CHECKPOINT_PERIOD = 10.0  # s of wall time between two checkpoints of the live recording
CHECKPOINT = "checkpoint.parquet"  # under data_dir/session, replaced atomically
COMMAND_TIMEOUT = 120.0  # s a command may take (a load builds meshes and kernels)
RESTART_DELAY = 1.0  # s between a session's death and its restart
MAX_RESTARTS = 5  # restarts within RESTART_WINDOW; past it the session stays stopped
RESTART_WINDOW = 300.0  # s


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
        # A restarted session counts on from its predecessor's board, so readers (the
        # viewer) see its first load as a change.
        before = self.board.values
        self.revision, self.epoch = (int(before[bd.OFFSETS[k]][0]) + 1
                                     if math.isfinite(before[bd.OFFSETS[k]][0]) else 0
                                     for k in ("revision", "epoch"))
        self.advancing = False
        self.note: str | None = None
        self._checkpoint_at, self._checkpoint_rows = time.perf_counter(), 0
        self._checkpoint_failed = False
        self._checkpointing: threading.Thread | None = None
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
            self.maybe_checkpoint()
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
        except Exception as err:  # a bug must not take the session down: it stops here
            traceback.print_exc()
            self.status, self.reason = "failed", f"{type(err).__name__}: {err}"
            self.diverged_at = self.sim.t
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
    def handle(self, request: cm.Request) -> None:
        command = request.command
        revision = self.revision
        try:
            if not isinstance(command, cm.Command):
                raise CommandError(400, f"not a command: {type(command).__name__}")
            if self.sim is None and not isinstance(command, cm.Load | cm.Shutdown):
                raise CommandError(409, "no scenario is loaded")
            method = getattr(self, f"op_{command.op}")
            args = {k: getattr(command, k) for k in type(command).model_fields}
            reply = cm.Reply(request.id, True, method(**args))
        except CommandError as err:
            reply = cm.Reply(request.id, False, None, err.status, err.message, err.field)
        except Exception as err:  # a bug must not take the session down: report it
            traceback.print_exc()
            reply = cm.Reply(request.id, False, None, 500, f"{type(err).__name__}: {err}")
        if self.revision != revision and self.sim is not None:  # kept for a restart
            reply = cm.Reply(**{**reply.__dict__, "live": (
                self.sim.scenario.model_dump(mode="json"), self.preset)})
        self.publish(meta=True)
        self.conn.send(reply)

    def op_load(self, document: dict, preset: str | None = None,
                note: str | None = None) -> dict:
        from flycore.scenario import ScenarioError, validate
        from flycore.simulation import Simulation

        from .cost import CostError, check_live

        try:
            scenario = validate(document)
        except ScenarioError as err:
            raise scenario_error(err) from None
        try:  # every live load, from any way in, is bounded like a run (F8, F11)
            check_live(scenario, self.window)
        except CostError as err:
            raise CommandError(422, str(err), err.field) from None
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
        self.sim, self.preset, self.note = sim, preset, note
        self.initial = sim.snapshot()
        self._checkpoint_rows = 0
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

    def _refuse_stopped(self) -> None:
        if self.status in ("diverged", "failed"):
            raise CommandError(409, f"the simulation {self.status} ({self.reason}); "
                               "reset first")

    def op_start(self) -> None:
        self._refuse_stopped()
        self.status = "running"

    def op_pause(self) -> None:
        if self.status == "running":
            self.status = "paused"

    def op_reset(self) -> None:
        """Back to t = 0 with the live scenario as it now stands (gains, wind, gusts)."""
        self._log({"step": self.sim.plant.steps, "t": self.sim.t, "op": "reset"})
        self.sim.restore(self.initial)
        self._after_jump()

    def op_advance(self, duration: float, wall: float) -> dict:
        """Run `duration` s flat out, then pause. Commands that arrive meanwhile are
        answered between chunks: a pause, reset or load ends the advance there, as does
        `wall` seconds of work. Returns how far it got and why it stopped."""
        if self.advancing:
            raise CommandError(409, "an advance is already in progress")
        self._refuse_stopped()
        self.status, self.advancing = "running", True
        end, give_up = self.sim.t + duration, time.perf_counter() + wall
        stopped = None
        try:
            while self.sim.t < end - self.sim.plant.dt / 2:
                if self.conn.poll(0):
                    self.handle(self.conn.recv())
                if self.quit or self.status != "running":
                    stopped = "quit" if self.quit else self.status
                    break
                if time.perf_counter() > give_up:
                    stopped = "wall"
                    break
                self.run_chunk(min(MAX_CHUNK_SIM, end - self.sim.t))
                self.maybe_checkpoint()
        finally:
            self.advancing = False
        if self.status == "running":
            self.status = "paused"
        if stopped == "wall":
            raise CommandError(504, f"advance: stopped at t = {self.sim.t:.6g} s after "
                               f"{wall:g} s of wall time (asked for {duration:g} s)",
                               "duration")
        return {"t": self.sim.t, "stopped": stopped}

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

        extra = {"note": self.note} if self.note else {}
        return provenance.make(self.sim.scenario, "server session", **extra,
                               initial_scenario=self.loaded_document,
                               changes=copy.deepcopy(self.changes),
                               changes_dropped=self.changes_dropped,
                               steps=self.sim.plant.steps, since=since)

    def op_recording(self, path: str, since: float | None = None) -> dict:
        rows = self.sim.recorder.save(Path(path), since=since,
                                      provenance=self.op_provenance(since))
        return {"rows": rows, "path": path}

    def maybe_checkpoint(self) -> None:
        """Every CHECKPOINT_PERIOD of wall time, if rows were recorded since the last one,
        save the live recording to data_dir/session/checkpoint.parquet (atomically: a
        crash leaves the previous checkpoint whole). The rows are copied here and written
        by a thread (encoding a full ring takes seconds on a busy machine; the copy
        ≈ 0.1 s), so the pacing does not stall. A failure is printed once and the
        session goes on; the last good checkpoint stays."""
        now = time.perf_counter()
        if self.sim is None or now - self._checkpoint_at < CHECKPOINT_PERIOD:
            return
        if self._checkpointing is not None and self._checkpointing.is_alive():
            return
        self._checkpoint_at = now
        rows = self.sim.recorder._n
        if rows == self._checkpoint_rows:
            return
        self._checkpoint_rows = rows
        self._checkpointing = threading.Thread(
            target=self._write_checkpoint, name="flycore-checkpoint", daemon=True,
            args=(list(self.sim.columns), self.sim.recorder.array(), self.op_provenance()))
        self._checkpointing.start()

    def _write_checkpoint(self, columns: list[str], data: np.ndarray, record: dict) -> None:
        from flycore.recorder import Recorder

        out = self.data_dir / "session" / CHECKPOINT
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            Recorder.from_array(columns, data).save(out, provenance=record)
        except OSError as err:
            if not self._checkpoint_failed:
                print(f"flycore session: the checkpoint {out} failed: {err}", file=sys.stderr,
                      flush=True)
            self._checkpoint_failed = True
            self._checkpoint_rows = -1  # try again at the next period
            return
        self._checkpoint_failed = False

    def op_shutdown(self) -> dict | None:
        """Save the live recording (atomically) and stop; the checkpoint is then removed.
        A save that fails answers 507 and leaves the last checkpoint in place."""
        self.quit = True
        if self._checkpointing is not None:
            self._checkpointing.join()
        if self.sim is None:
            return None
        folder = self.data_dir / "session"
        out = folder / time.strftime("recording-%Y%m%d-%H%M%S.parquet")
        try:
            folder.mkdir(parents=True, exist_ok=True)
            saved = self.op_recording(str(out))
        except OSError as err:
            kept = folder / CHECKPOINT
            raise CommandError(507, f"the live recording could not be saved to {out}: "
                               f"{err}" + (f"; the last checkpoint is kept at {kept}"
                                           if kept.exists() else "")) from None
        (folder / CHECKPOINT).unlink(missing_ok=True)
        return saved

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
        elif sim.vision is not None:
            out["eye"], out["eye_valid"] = sim.vision.ommatidia.ravel(), 1.0
            out["eye_n"] = sim.vision.eye.n_ommatidia
        elif self._display_eye is not None:
            now = time.perf_counter()
            if now - self._eye_at >= DISPLAY_EYE_PERIOD:
                self._eye_at = now
                eye = q[3:6] + r_body @ sim.plant.model.eye
                rgb = self._display_eye.look(eye, r_body)
                out["eye"], out["eye_n"], out["eye_valid"] = rgb.ravel(), len(rgb), 1.0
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

    # The server process decides when to stop: a Ctrl-C or a SIGTERM to the whole process
    # group (systemd, docker stop) reaches it too, and it then asks for the save.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    loop = SessionLoop(conn, board_name, window, Path(data_dir))
    try:
        loop.serve()
    finally:
        loop.board.close()


# --- in the server process ---------------------------------------------------------------

class Session:
    """The server's handle on the session process: commands, the latest snapshot, and
    the supervision that restarts a session that died.

    Parameters
    ----------
    data_dir : where the session's recordings go (its checkpoint, and on shutdown)
    window : seconds of live recording kept (a ring), so a day-long demo stays bounded
    restart : start a new session process when this one dies
    """

    def __init__(self, data_dir: Path, window: float = 180.0, restart: bool = True):
        self.data_dir, self.window, self.restart = Path(data_dir), window, restart
        self.board = bd.Board.create()
        self._ctx = mp.get_context("spawn")
        self._ids = itertools.count(1)
        self._pending: dict[int, list] = {}  # request id → [event, reply]
        self._send_lock = threading.Lock()
        self._closing = threading.Event()
        self.state = "alive"  # alive · restarting · stopped (health reads it)
        self.detail: str | None = None  # why it is not alive
        self.restarts: list[float] = []  # times of the restarts so far
        self.recovered: list[str] = []  # recordings kept from sessions that died
        self.live: tuple[dict, str | None] | None = None  # the scenario as it stands
        self._recover_checkpoint("an earlier server stopped without saving it")
        self._spawn()
        self._supervisor = threading.Thread(target=self._supervise, daemon=True,
                                            name="flycore-session-supervisor")
        self._supervisor.start()

    @property
    def alive(self) -> bool:
        return self.state == "alive" and self.process.is_alive()

    def health(self) -> dict:
        """The session's part of /health: alive, restarting or stopped, and why."""
        state = self.state if self.state != "alive" or self.process.is_alive() else \
            "restarting" if self.restart and not self._closing.is_set() else "stopped"
        detail = self.detail if state != "alive" else None
        if state != "alive" and detail is None:
            detail = f"the session process ended (exit code {self.process.exitcode})"
        return {"session": state, "detail": detail, "restarts": len(self.restarts),
                "recovered": list(self.recovered)}

    # --- the process and its pipe ----------------------------------------------------
    def _spawn(self) -> None:
        self.conn, child = self._ctx.Pipe()
        self.process = self._ctx.Process(
            target=session_main, name="flycore-session", daemon=True,
            args=(child, self.board.name, self.window, str(self.data_dir)))
        self.process.start()
        child.close()
        reader = threading.Thread(target=self._read, args=(self.conn,), daemon=True,
                                  name="flycore-session-replies")
        reader.start()

    def _read(self, conn) -> None:
        """Hand each reply to the request waiting for it; drop late ones (their request
        gave up). When the pipe ends, every waiting request is answered 503."""
        while True:
            try:
                reply = conn.recv()
            except (EOFError, OSError):
                break
            if reply.live is not None:
                self.live = reply.live
            slot = self._pending.pop(reply.id, None)
            if slot is not None:
                slot[1] = reply
                slot[0].set()
        for rid, slot in list(self._pending.items()):
            if slot[2] is conn:
                self._pending.pop(rid, None)
                slot[0].set()  # no reply: the process has stopped

    def _supervise(self) -> None:
        while not self._closing.is_set():
            mpc.wait([self.process.sentinel], timeout=0.5)
            if self._closing.is_set() or self.process.is_alive():
                continue
            code = self.process.exitcode
            self.detail = f"the session process ended (exit code {code})"
            print(f"flycore: {self.detail}", file=sys.stderr, flush=True)
            now = time.time()
            self.restarts = [t for t in self.restarts if now - t < RESTART_WINDOW]
            if not self.restart or len(self.restarts) >= MAX_RESTARTS:
                self.state = "stopped"
                self.detail += ("" if not self.restart else
                                f"; not restarted ({MAX_RESTARTS} restarts in "
                                f"{RESTART_WINDOW:g} s)")
                return
            self.state = "restarting"
            self._closing.wait(RESTART_DELAY)
            if self._closing.is_set():
                return
            self._recover_checkpoint(f"the session process ended (exit code {code})")
            self.restarts.append(now)
            self._spawn()
            if self.live is not None:
                document, preset = self.live
                try:
                    self._send(cm.Load(document=document, preset=preset, note=(
                        f"restarted after {self.detail}, from the live scenario as it "
                        "stood (the document loaded and every change since), at t = 0")),
                        restarting=True)
                except CommandError as err:
                    self.state, self.detail = "stopped", f"{self.detail}; the restart " \
                        f"failed: {err.message}"
                    print(f"flycore: {self.detail}", file=sys.stderr, flush=True)
                    return
            self.state, self.detail = "alive", None
            print("flycore: the session was restarted", file=sys.stderr, flush=True)

    def _recover_checkpoint(self, why: str) -> None:
        """Keep the checkpoint of a session that died as a recording of its own."""
        kept = self.data_dir / "session" / CHECKPOINT
        if not kept.exists():
            return
        out = kept.with_name(time.strftime("recording-%Y%m%d-%H%M%S-recovered.parquet"))
        os.replace(kept, out)
        self.recovered.append(str(out))
        print(f"flycore: {why}; its recording up to the last checkpoint is kept at {out}",
              file=sys.stderr, flush=True)

    # --- commands ------------------------------------------------------------------------
    def command(self, op: str | cm.Command, timeout: float | None = None, **args) -> Any:
        """Send one command (a `commands` model, or its op name and arguments); its
        result, or CommandError as the session answered it (422 for a bad argument,
        503 while the session process is down, 504 when it does not answer in time)."""
        if isinstance(op, str):
            try:
                op = cm.build(op, **args)
            except cm.CommandValueError as err:
                raise CommandError(422, str(err), err.field) from None
        return self._send(op, timeout)

    def _send(self, command: cm.Command, timeout: float | None = None,
              restarting: bool = False) -> Any:
        if timeout is None:
            timeout = COMMAND_TIMEOUT + (command.wall if isinstance(command, cm.Advance)
                                         else 0.0)
        if not self.process.is_alive() or (self.state != "alive" and not restarting):
            raise CommandError(503, self.health()["detail"] or
                               "the session process has stopped")
        rid = next(self._ids)
        conn = self.conn
        slot = [threading.Event(), None, conn]
        self._pending[rid] = slot
        try:
            with self._send_lock:
                conn.send(cm.Request(rid, command))
        except (OSError, ValueError, RecursionError) as err:
            self._pending.pop(rid, None)
            if isinstance(err, RecursionError):
                raise CommandError(422, "the request is nested too deeply") from None
            raise CommandError(503, "the session process has stopped") from None
        if not slot[0].wait(timeout):
            self._pending.pop(rid, None)  # its reply, if it ever comes, is dropped
            raise CommandError(504, f"the session did not answer {command.op!r} in "
                               f"{timeout:g} s")
        reply = slot[1]
        if reply is None:
            raise CommandError(503, self.health()["detail"] or
                               "the session process has stopped")
        if not reply.ok:
            raise CommandError(reply.status, reply.error, reply.field)
        return reply.result

    def read(self) -> tuple[np.ndarray, dict]:
        """The latest published snapshot (values laid out by board.LAYOUT, meta)."""
        return self.board.read()

    def close(self) -> dict | None:
        """Stop the session process; its live recording is saved under data_dir/session.
        Raises CommandError when the save failed (the message says what is kept)."""
        self._closing.set()
        saved, error = None, None
        if self.process.is_alive():
            try:
                saved = self._send(cm.Shutdown(), timeout=60)
            except CommandError as err:
                error = err
            self.process.join(10)
            if self.process.is_alive():
                self.process.kill()
                self.process.join()
        self._supervisor.join(5)
        self.conn.close()
        self.board.close()
        if error is not None:
            raise error
        return saved
