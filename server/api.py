"""The REST API (FastAPI): the live session's scenario, clock, gains, wind, gusts and
perturbations; its state as JSON or a server-sent-event stream; its recording; and
headless runs in worker processes. docs/api.md describes every endpoint.

Handlers never touch a simulation: they send the session commands (`Session.command`)
and read its published snapshot (`Session.read`). Errors have one shape,
``{"detail": message, "field": dotted.path or null}``: 404 unknown name, 409 a command
the state forbids, 422 a bad value, 429 a full run queue.
"""

from __future__ import annotations

import asyncio
import errno
import json
import math
import os
import shutil
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Literal

import numpy as np
from fastapi import APIRouter, FastAPI, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, StreamingResponse
from fastapi.staticfiles import StaticFiles
from starlette.background import BackgroundTask

import flycore
from flycore import provenance
from flycore import scenario as scn
from flycore.kinematics import MODE_NAMES
from flycore.lptc import COLUMNS as LPTC_COLUMNS
from flycore.wind import Gust

from . import board as bd
from . import intake
from . import schemas as sc
from .access import Access, HostPolicy
from .runs import FINISHED, CorruptRun, RunManager
from .session import CommandError, Session
from .sweeps import SweepManager
from .viewer_proxy import mount_viewer_proxy

# Every status an endpoint can answer besides its success: 400 a body that is not JSON,
# 401/403 access (server/access.py), 404 unknown name, 409 refused by the state, 413 body
# too large, 421 a Host the server does not answer to, 422 bad value, 429 full queue or
# too many at once, 503/504 the session process gone or silent, 507 the disk full or the
# data directory's quota reached.
ERRORS = {code: {"model": sc.Error}
          for code in (400, 401, 403, 404, 409, 413, 421, 422, 429, 503, 504, 507)}


def _clean(x: float) -> float | None:
    return None if not math.isfinite(x) else x


# --- scenario documents from the network (server/intake.py) -----------------------------

def build_document(req: sc.ScenarioRequest, files_dir: Path,
                   duration: float | None = None, run: bool = False) -> dict:
    """The validated scenario document a request describes (preset or document, with its
    overrides), as plain JSON data: `intake.admit` (paths checked before validation reads
    them; `run`: its cost bounded as a headless run's)."""
    return intake.admit(intake.FilePolicy(files_dir), req.preset, req.scenario,
                        req.overrides, run=run or duration is not None, duration=duration)


check_cost = intake.check_cost


# --- disk, temporary files and heavy work ---------------------------------------------

def free_space(data_dir: Path, min_free: int, needed: int = 0) -> None:
    """507 unless the data directory's disk keeps `min_free` bytes after `needed` (F13)."""
    try:
        free = shutil.disk_usage(data_dir).free
    except OSError:
        return
    if free - needed < min_free:
        raise CommandError(507, f"the server's disk has {free // 2**20} MiB free; it keeps "
                           f"at least {min_free // 2**20} MiB (delete runs, uploads or "
                           "sweeps)")


# --- the state as JSON -----------------------------------------------------------------

def state_document(session: Session) -> dict:
    values, meta = session.read()
    if not session.alive:  # the last snapshot of a session that died: say so
        meta = {**meta, "status": "stopped", "reason": session.health()["detail"]}
    s = bd.signals(values)
    speed = float(bd.field(values, "speed")[0])
    c = {k: _clean(v) for k, v in s.items()}

    def pick(names):
        return {n: c[n] for n in names}

    return {
        "t": float(bd.field(values, "t")[0]) if meta.get("scenario") else 0.0,
        "status": meta.get("status", "loading"), "reason": meta.get("reason"),
        "diverged_at": meta.get("diverged_at"),
        "speed": "max" if speed < 0 else speed,
        "rtf": float(bd.field(values, "rtf")[0]), "behind": bool(bd.field(values, "behind")[0]),
        "preset": meta.get("preset"), "scenario": meta.get("scenario"),
        "revision": int(meta.get("revision", 0)),
        "position": [c["x"], c["y"], c["z"]], "velocity": [c["vx"], c["vy"], c["vz"]],
        "attitude": pick(["roll", "pitch", "yaw"]),
        "rates": pick(["roll_rate", "pitch_rate", "yaw_rate"]),
        "force": [c["force_x"], c["force_y"], c["force_z"]],
        "torque": pick(["roll_torque", "pitch_torque", "yaw_torque"]),
        "wind": [_clean(float(x)) for x in bd.field(values, "wind")],
        "sensors": pick(["haltere_roll_rate", "haltere_pitch_rate", "haltere_yaw_rate",
                         "wfi", "stripe_angle", "forward_flow"]),
        "estimates": {k.removeprefix("estimate_"): v for k, v in c.items()
                      if k.startswith("estimate_")},
        "setpoints": {k.removeprefix("setpoint_"): v for k, v in c.items()
                      if k.startswith("setpoint_")},
        "modes": pick(MODE_NAMES),
        "lptc": pick(LPTC_COLUMNS),
    }


# --- the app -----------------------------------------------------------------------------

def create_app(session: Session, runs: RunManager, data_dir: Path,
               web_dir: Path | None = None, token: str | None = None,
               sweeps: SweepManager | None = None, hosts: HostPolicy | None = None,
               min_free: int = sc.MIN_FREE) -> FastAPI:
    """The API over one live session and a run manager; `token`, when given, is needed
    by every request, and `hosts` are the Host names it answers to (server/access.py);
    `min_free` bytes of the data directory's disk are kept free (507 past that)."""
    app = FastAPI(title="flycore", version=flycore.__version__,
                  description="An integrative model of insect flight control — live "
                  "session, gains, gusts, perturbations and headless runs.")
    files_dir = data_dir / "files"
    tmp_dir = data_dir / "tmp"
    shutil.rmtree(tmp_dir, ignore_errors=True)  # what a killed server left (F5)
    tmp_dir.mkdir(parents=True, exist_ok=True)
    policy = intake.FilePolicy(files_dir)
    heavy = threading.BoundedSemaphore(sc.MAX_HEAVY)  # conversions, exports, videos (F12)
    streams = threading.BoundedSemaphore(sc.MAX_STREAMS)  # SSE clients (F15)
    uploading = threading.Lock()  # quota check and write of an upload, one at a time

    @contextmanager
    def temporary(suffix: str):
        """A fresh path under DATA_DIR/tmp (its descriptor closed, F5), removed if what
        follows fails; on success the caller owns it."""
        fd, name = tempfile.mkstemp(suffix=suffix, dir=tmp_dir)
        os.close(fd)
        path = Path(name)
        try:
            yield path
        except BaseException:
            path.unlink(missing_ok=True)
            raise

    @contextmanager
    def heavy_work(what: str):
        if not heavy.acquire(blocking=False):
            raise CommandError(429, f"{sc.MAX_HEAVY} conversions, exports or videos are "
                               f"being made; retry when one is done ({what})")
        try:
            yield
        finally:
            heavy.release()

    @app.exception_handler(CommandError)
    async def _command_error(request: Request, err: CommandError):
        return JSONResponse(status_code=err.status,
                            content={"detail": err.message, "field": err.field})

    @app.exception_handler(OSError)
    async def _disk_error(request: Request, err: OSError):
        if err.errno in (errno.ENOSPC, errno.EDQUOT, errno.EROFS):
            return JSONResponse(status_code=507, content={
                "detail": f"the server cannot write its data directory: {err.strerror}",
                "field": None})
        raise err

    @app.exception_handler(CorruptRun)
    async def _corrupt_run(request: Request, err: CorruptRun):
        return JSONResponse(status_code=409, content={"detail": str(err), "field": None})

    @app.exception_handler(RequestValidationError)
    async def _validation_error(request: Request, err: RequestValidationError):
        errors = err.errors()
        first = errors[0] if errors else {"loc": (), "msg": "invalid request"}
        loc = [str(x) for x in first["loc"] if x not in ("body", "query", "path")]
        field = ".".join(loc) or None
        msg = "; ".join(f"{'.'.join(str(x) for x in e['loc'][1:]) or 'body'}: {e['msg']}"
                        for e in errors)
        return JSONResponse(status_code=422, content={"detail": msg, "field": field})

    sim = APIRouter(tags=["session"], responses=ERRORS)
    meta = APIRouter(tags=["presets"], responses=ERRORS)
    headless = APIRouter(tags=["runs"], responses=ERRORS)
    files = APIRouter(tags=["files"], responses=ERRORS)

    @meta.get("/health", response_model=sc.Health, responses={503: {"model": sc.Health}})
    def health():
        """Liveness and version: 200 ``ok`` while the session process is alive (running,
        paused or diverged), 503 ``degraded`` while it is down (``restarting``, or
        ``stopped`` when it cannot be restarted), with why."""
        report = session.health()
        ok = report["session"] == "alive"
        body = {"status": "ok" if ok else "degraded", "version": flycore.__version__,
                **report}
        return body if ok else JSONResponse(body, status_code=503)

    @meta.get("/presets", response_model=list[sc.Preset])
    def presets():
        """The shipped preset scenarios, with a one-line summary each."""
        return [{"name": n, "summary": scn.preset_summary(p)}
                for n, p in sorted(scn.preset_paths().items())]

    @meta.get("/presets/{name}")
    def preset(name: str) -> dict[str, Any]:
        """A preset's scenario document (every field, defaults filled in)."""
        if name not in scn.preset_paths():
            raise CommandError(404, f"no preset named {name!r}", "name")
        return scn.load(name).model_dump(mode="json")

    # --- the live session ----------------------------------------------------------
    @sim.post("/scenario")
    def load_scenario(req: sc.ScenarioRequest) -> dict[str, Any]:
        """Load a preset or a scenario document (with overrides) paused at t = 0."""
        document = build_document(req, files_dir)
        return session.command("load", document=document, preset=req.preset)

    @sim.get("/scenario")
    def live_scenario() -> dict[str, Any]:
        """The live scenario, with every change made since it was loaded."""
        return session.command("scenario")

    @sim.post("/sim/start", response_model=sc.State)
    def start():
        session.command("start")
        return state_document(session)

    @sim.post("/sim/pause", response_model=sc.State)
    def pause():
        session.command("pause")
        return state_document(session)

    @sim.post("/sim/reset", response_model=sc.State)
    def reset():
        """Back to t = 0, paused, with the live scenario as it stands (gains, gusts)."""
        session.command("reset")
        return state_document(session)

    @sim.post("/sim/advance", response_model=sc.State)
    def advance(req: sc.AdvanceRequest):
        """Advance this much simulated time as fast as possible, then pause."""
        session.command("advance", duration=req.duration)
        return state_document(session)

    @sim.put("/sim/speed", response_model=sc.State)
    def speed(req: sc.SpeedRequest):
        session.command("speed", speed=None if req.speed == "max" else req.speed)
        return state_document(session)

    @sim.get("/state", response_model=sc.State)
    def state():
        """The latest snapshot the session published (never waits for the simulation)."""
        return state_document(session)

    @sim.get("/state/stream", responses={200: {"content": {"text/event-stream": {}}}})
    async def state_stream(request: Request,
                           rate: float = Query(20.0, gt=0, le=100, description="Hz"),
                           duration: float | None = Query(None, gt=0, le=86400,
                                                          description="s, then close")):
        """The state as server-sent events (``data: {json}``) at `rate` per second; at
        most MAX_STREAMS clients at once (429 past that)."""
        if not streams.acquire(blocking=False):
            raise CommandError(429, f"{sc.MAX_STREAMS} clients already follow the state "
                               "stream; poll GET /state, or retry later")

        async def events():
            try:
                loop = asyncio.get_running_loop()
                end = None if duration is None else loop.time() + duration
                while end is None or loop.time() < end:
                    if await request.is_disconnected():
                        break
                    yield f"data: {json.dumps(state_document(session))}\n\n"
                    await asyncio.sleep(1.0 / rate)
            finally:
                streams.release()
        return StreamingResponse(events(), media_type="text/event-stream",
                                 headers={"Cache-Control": "no-cache"})

    @sim.get("/gains")
    def gains() -> dict[str, Any]:
        """The live controller section (gains and set-points of every loop)."""
        return session.command("gains")

    @sim.patch("/gains")
    def patch_gains(patch: dict[str, Any]) -> dict[str, Any]:
        """A JSON merge patch over the controller section, validated whole and applied
        at once (e.g. ``{"forward_velocity": {"setpoint": 0.3}}``)."""
        intake.check_depth(patch)
        return session.command("patch_gains", patch=patch)

    @sim.get("/gusts", response_model=list[sc.GustEntry])
    def gusts():
        return session.command("gusts")

    @sim.post("/gusts", response_model=sc.GustEntry, status_code=201)
    def add_gust(gust: Gust):
        """Add one gust of the scenario's wind schema; `start` omitted means now."""
        doc = gust.model_dump(mode="json", exclude_unset=False)
        if "start" not in gust.model_fields_set:
            doc.pop("start", None)
        return session.command("add_gust", gust=doc)

    @sim.delete("/gusts/{gust_id}", status_code=204)
    def delete_gust(gust_id: int):
        session.command("delete_gust", gust_id=gust_id)

    @sim.delete("/gusts", status_code=204)
    def delete_gusts():
        session.command("delete_gust")

    @sim.get("/wind", response_model=sc.WindRequest)
    def wind():
        return session.command("wind")

    @sim.put("/wind", response_model=sc.WindRequest)
    def set_wind(req: sc.WindRequest):
        return session.command("set_wind", steady=list(req.steady))

    @sim.post("/perturbations", status_code=201)
    def perturb(req: sc.PerturbationRequest) -> dict[str, Any]:
        """A torque pulse about a body axis, starting now (a magnetic-pulse experiment)."""
        return session.command("perturb", axis=req.axis, torque=req.torque,
                               duration=req.duration)

    @sim.get("/recording", responses={200: {"content": {"text/csv": {},
                                                        "application/octet-stream": {}}}})
    def recording(format: Literal["csv", "parquet"] = "csv",
                  since: float | None = Query(None, ge=0, description="s")):
        """The live session's recorded time series (the columns of `flycore run`)."""
        free_space(data_dir, min_free)
        with heavy_work("recording"), temporary(".parquet") as path:
            # The session writes Parquet (fast, beside its loop); the CSV is made here, so
            # a large one never stops the live simulation (F12).
            session.command("recording", path=str(path), since=since)
            if format == "parquet":
                return _file(path, format, "recording", delete=True)
            try:
                with temporary(".csv") as out:
                    parquet_to_csv(path, out)
            finally:
                path.unlink(missing_ok=True)
            return _file(out, format, "recording", delete=True)

    @sim.get("/recording/provenance")
    def recording_provenance(since: float | None = Query(None, ge=0, description="s")
                             ) -> dict[str, Any]:
        """The live recording's provenance (the sidecar of a CSV download): versions, the
        live scenario, the document as loaded and the live changes with their steps."""
        return session.command("provenance", since=since)

    @sim.get("/recording/export.viser",
             responses={200: {"content": {"application/octet-stream": {}}}})
    def recording_export(speed: float = Query(0.05, ge=1e-3, le=10, description="×"),
                         fps: float = Query(40.0, ge=1, le=120)):
        """The live recording as a `.viser` 3-D recording (see `/runs/{id}/export.viser`)."""
        free_space(data_dir, min_free)
        with heavy_work("export"), temporary(".parquet") as path:
            try:
                session.command("recording", path=str(path))
                return _viser_file(session.command("scenario"), path, "recording", speed,
                                   fps)
            finally:
                path.unlink(missing_ok=True)

    def _viser_file(document: dict, recording: Path, stem: str, speed: float, fps: float):
        from .export import export_viser
        from .replay import read_recording

        with temporary(".viser") as out:
            try:
                export_viser(intake.validate(document), read_recording(recording), out,
                             speed, fps)
            except ValueError as err:  # too many frames, or an empty recording
                raise CommandError(422, str(err), "speed" if "frames" in str(err) else None) \
                    from None
        return FileResponse(out, media_type="application/octet-stream",
                            filename=f"{stem}.viser", background=BackgroundTask(out.unlink))

    # --- headless runs -------------------------------------------------------------
    @headless.post("/runs", response_model=sc.RunStatus, status_code=202)
    def submit_run(req: sc.RunRequest):
        """Queue a headless run (a worker process, never the live session)."""
        document = build_document(req, files_dir, req.duration, run=True)
        free_space(data_dir, min_free)
        kept = sum(1 for p in runs.root.iterdir() if p.is_dir())
        if kept >= sc.MAX_RUNS_KEPT:
            raise CommandError(507, f"{kept} runs are kept (the limit is "
                               f"{sc.MAX_RUNS_KEPT}); delete finished ones "
                               "(DELETE /runs/{id})")
        try:
            return runs.submit(document, req.label)
        except OverflowError as err:
            raise CommandError(429, str(err)) from None

    @headless.get("/runs", response_model=list[sc.RunStatus])
    def list_runs():
        return runs.list()

    def _run(run_id: str) -> dict:
        try:
            return runs.get(run_id)
        except KeyError:
            raise CommandError(404, f"no run with id {run_id!r}", "run_id") from None

    @headless.get("/runs/{run_id}", response_model=sc.RunStatus)
    def get_run(run_id: str):
        return _run(run_id)

    @headless.get("/runs/{run_id}/scenario")
    def run_scenario(run_id: str) -> dict[str, Any]:
        _run(run_id)
        return runs.scenario(run_id)

    @headless.get("/runs/{run_id}/recording",
                  responses={200: {"content": {"text/csv": {}, "application/octet-stream": {}}}})
    def run_recording(run_id: str, format: Literal["csv", "parquet"] = "csv"):
        _run(run_id)
        try:
            path = runs.recording(run_id)
        except FileNotFoundError:
            raise CommandError(409, f"run {run_id} has no recording yet") from None
        if format == "parquet":
            return _file(path, format, run_id)
        free_space(data_dir, min_free)
        with heavy_work("CSV"), temporary(".csv") as out:
            parquet_to_csv(path, out)
        return _file(out, format, run_id, delete=True)

    @headless.get("/runs/{run_id}/provenance")
    def run_provenance(run_id: str) -> dict[str, Any]:
        """The run's recording's provenance (its Parquet metadata; a CSV's sidecar)."""
        _run(run_id)
        try:
            return provenance.read(runs.recording(run_id))
        except FileNotFoundError:
            raise CommandError(409, f"run {run_id} has no recording yet") from None
        except provenance.ProvenanceError as err:
            raise CommandError(409, str(err)) from None

    @headless.get("/runs/{run_id}/export.viser",
                  responses={200: {"content": {"application/octet-stream": {}}}})
    def run_export(run_id: str, speed: float = Query(0.05, ge=1e-3, le=10, description="×"),
                   fps: float = Query(40.0, ge=1, le=120)):
        """The run as a `.viser` 3-D recording; play it in viser's static client at
        ``/replay/?playbackPath=/runs/{id}/export.viser`` (docs/viewer.md)."""
        _run(run_id)
        try:
            path = runs.recording(run_id)
        except FileNotFoundError:
            raise CommandError(409, f"run {run_id} has no recording yet") from None
        document = runs.scenario(run_id)
        free_space(data_dir, min_free)
        with heavy_work("export"):
            return _viser_file(document, path, run_id, speed, fps)

    @headless.get("/runs/{run_id}/video.mp4", responses={200: {"content": {"video/mp4": {}}}})
    def run_video(run_id: str,
                  speed: float = Query(0.02, ge=1e-3, le=10, description="× real time"),
                  fps: float = Query(30.0, ge=1, le=60, description="frames per second")):
        """The finished run as an MP4 (`flycore video`: the fly, its eye's Mercator map and
        plots), made in a worker process the first time and kept beside the run."""
        status = _run(run_id)
        if status["status"] not in FINISHED:
            raise CommandError(409, f"run {run_id} is {status['status']}; a video is made "
                               "of a finished run")
        free_space(data_dir, min_free)
        try:
            with heavy_work("video"):
                path = runs.video(run_id, speed, fps)
                _keep_videos(path)
        except FileNotFoundError:
            raise CommandError(409, f"run {run_id} has no recording") from None
        except ValueError as err:  # too many frames
            raise CommandError(422, str(err), str(err).partition(":")[0]) from None
        except RuntimeError as err:
            raise CommandError(500, f"the video failed: {err}") from None
        return FileResponse(path, media_type="video/mp4", filename=f"{run_id}.mp4")

    def _keep_videos(current: Path) -> None:
        """At most MAX_VIDEOS cached videos per run, the oldest dropped (F12, F13)."""
        others = sorted((p for p in current.parent.glob("video-*.mp4") if p != current),
                        key=lambda p: p.stat().st_mtime)
        for old in others[:max(0, len(others) - sc.MAX_VIDEOS + 1)]:
            old.unlink(missing_ok=True)

    @headless.delete("/runs/{run_id}", response_model=sc.RunStatus)
    def cancel_run(run_id: str, remove: bool = Query(
            False, description="also delete the run's folder (recording, videos); a "
            "queued or running run is cancelled first")):
        """Cancel a queued or running run (its status becomes `cancelled`); with
        ``remove=true`` the run and its files are deleted too (it is then 404)."""
        _run(run_id)
        status = runs.cancel(run_id)
        if remove:
            try:
                runs.delete(run_id)
            except KeyError:
                pass  # removed meanwhile
        return status

    def vet(document: dict) -> float:
        """A sweep point as a run the server would accept; its cost in physics steps."""
        from .cost import work

        scenario = intake.validate(document)
        policy.guard(document)
        check_cost(scenario)
        return work(scenario, scenario.duration)[0]

    @headless.post("/sweeps", status_code=202)
    def submit_sweep(document: dict[str, Any]) -> dict[str, Any]:
        """Start a parameter sweep (a sweep file's document, docs/sweeps.md) on the
        server's Dask workers; poll GET /sweeps/{id}."""
        if sweeps is None:
            raise CommandError(409, "this server runs no sweeps")
        intake.check_depth(document)
        free_space(data_dir, min_free)
        return sweeps.submit(document, vet, policy.guard)

    @headless.get("/sweeps/{sweep_id}")
    def get_sweep(sweep_id: str) -> dict[str, Any]:
        """A sweep's progress: status (running/done/failed), total, done, failed."""
        if sweeps is None:
            raise CommandError(404, f"no sweep with id {sweep_id!r}", "sweep_id")
        return sweeps.get(sweep_id)

    @headless.get("/sweeps/{sweep_id}/results",
                  responses={200: {"content": {"text/csv": {}, "application/octet-stream": {}}}})
    def sweep_results(sweep_id: str, format: Literal["csv", "parquet"] = "csv"):
        """One row per point: parameters, metrics, status, wall time."""
        if sweeps is None:
            raise CommandError(404, f"no sweep with id {sweep_id!r}", "sweep_id")
        path = sweeps.results(sweep_id)
        if format == "parquet":
            return _file(path, format, f"sweep-{sweep_id}")
        import pyarrow.csv as pacsv
        import pyarrow.parquet as pq

        with heavy_work("CSV"), temporary(".csv") as out:
            pacsv.write_csv(pq.read_table(path), out)
        return _file(out, format, f"sweep-{sweep_id}", delete=True)

    @headless.delete("/sweeps/{sweep_id}", status_code=204)
    def delete_sweep(sweep_id: str):
        """Stop a running sweep and delete its folder (points, results)."""
        if sweeps is None:
            raise CommandError(404, f"no sweep with id {sweep_id!r}", "sweep_id")
        sweeps.delete(sweep_id)

    @files.put("/files/{name}", status_code=201)
    async def upload(name: str, request: Request) -> dict[str, Any]:
        """Upload a file (a kinematics or trajectory table, a mesh) that scenarios may
        then name by the returned path: at most MAX_FILE bytes, a plain file name with a
        data file's suffix, never over an existing upload (DELETE it first)."""
        if not sc.FILE_NAME.fullmatch(name):
            raise CommandError(422, "name: letters, digits, '.', '_' and '-' only "
                               "(1–100 characters, not starting with '.')", "name")
        if not name.lower().endswith(sc.UPLOAD_SUFFIXES):
            raise CommandError(422, f"name: an upload is a data file "
                               f"({', '.join(sc.UPLOAD_SUFFIXES)}); never code", "name")
        data = bytearray()
        async for chunk in request.stream():
            data += chunk
            if len(data) > sc.MAX_FILE:
                raise CommandError(413, f"a file may have at most {sc.MAX_FILE} bytes")
        return await asyncio.to_thread(_store, name, bytes(data))

    def _store(name: str, data: bytes) -> dict[str, Any]:
        with uploading:
            files_dir.mkdir(parents=True, exist_ok=True)
            path = files_dir / name
            if os.path.lexists(path):
                raise CommandError(409, f"name: {name!r} is uploaded already (a scenario "
                                   "may name it); DELETE /files/{name} first", "name")
            present = [p for p in files_dir.iterdir() if not p.name.startswith(".")]
            total = sum(p.lstat().st_size for p in present)
            if len(present) >= sc.MAX_UPLOADS or total + len(data) > sc.MAX_UPLOAD_BYTES:
                raise CommandError(507, f"uploads are limited to {sc.MAX_UPLOADS} files and "
                                   f"{sc.MAX_UPLOAD_BYTES // 2**20} MiB together; delete "
                                   "some (DELETE /files/{name})")
            free_space(data_dir, min_free, len(data))
            # Written whole beside it, then renamed: a reader never sees half a file, and
            # a symlink planted under that name is replaced, never followed (F23).
            fd, tmp = tempfile.mkstemp(prefix=".upload-", dir=files_dir)
            try:
                with os.fdopen(fd, "wb") as f:
                    f.write(data)
                    f.flush()
                    os.fsync(f.fileno())
                os.replace(tmp, path)
            except BaseException:
                Path(tmp).unlink(missing_ok=True)
                raise
        return {"name": name, "path": str(path), "bytes": len(data)}

    @files.get("/files")
    def list_files() -> list[dict[str, Any]]:
        """The uploaded files, with the paths scenarios name them by."""
        if not files_dir.exists():
            return []
        return [{"name": p.name, "path": str(p), "bytes": p.stat().st_size}
                for p in sorted(files_dir.iterdir())
                if p.is_file() and not p.is_symlink() and not p.name.startswith(".")]

    @files.delete("/files/{name}", status_code=204)
    def delete_file(name: str):
        """Delete an upload (a scenario that names it can no longer be loaded)."""
        path = files_dir / name
        if not sc.FILE_NAME.fullmatch(name) or not os.path.lexists(path):
            raise CommandError(404, f"no uploaded file {name!r}", "name")
        path.unlink()

    @meta.get("/viewer")
    def viewer() -> dict[str, Any]:
        """Where the 3-D viewer is: `path` on this server (relayed, behind the API's
        checks), null without a viewer; `port` (viser's own) is null: viser listens on
        loopback and admits only the relay (SECURITY.md, F3)."""
        port = getattr(app.state, "viewer_port", None)
        direct = port is not None and getattr(app.state, "viewer_direct", True)
        return {"port": port if direct else None, "path": "/viewer/" if port else None}

    app.include_router(meta)
    app.include_router(sim)
    app.include_router(headless)
    app.include_router(files)
    app.add_middleware(Access, token=token, hosts=hosts)
    mount_replay_client(app)  # before the front page's catch-all /
    mount_viewer_proxy(app)
    if web_dir is not None:  # the front page at /, after the API's own paths
        app.mount("/", StaticFiles(directory=web_dir, html=True), name="web")
    return app


def mount_replay_client(app: FastAPI) -> None:
    """viser's bundled static client at `/replay/`, which plays a `.viser` file named by
    `?playbackPath=` (no Node, no viser server needed)."""
    import viser
    from fastapi.staticfiles import StaticFiles

    build = Path(viser.__file__).parent / "client" / "build"
    if (build / "index.html").exists():
        app.mount("/replay", StaticFiles(directory=build, html=True), name="replay")


def parquet_to_csv(parquet: Path, csv: Path) -> None:
    """A Parquet recording as `flycore run` writes CSV (through the same Recorder)."""
    import pyarrow.parquet as pq

    from flycore.recorder import Recorder

    table = pq.read_table(parquet)
    data = np.column_stack([c.to_numpy() for c in table.columns])
    Recorder.from_array(table.column_names, data).save(csv)


def _file(path: Path, fmt: str, stem: str, delete: bool = False) -> FileResponse:
    media = "text/csv" if fmt == "csv" else "application/octet-stream"
    return FileResponse(path, media_type=media, filename=f"{stem}.{fmt}",
                        background=BackgroundTask(path.unlink) if delete else None)
