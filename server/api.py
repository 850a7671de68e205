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
import json
import math
import tempfile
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
from . import schemas as sc
from .access import Access
from .runs import FINISHED, CorruptRun, RunManager
from .session import CommandError, Session, scenario_error
from .sweeps import SweepManager
from .viewer_proxy import mount_viewer_proxy

PATH_FIELDS = ("kinematics.table", "body_motion.table", "morphology.body_mesh")
# Every status an endpoint can answer besides its success: 400 a body that is not JSON,
# 401/403 access (server/access.py), 404 unknown name, 409 refused by the state, 413 body
# too large, 422 bad value, 429 full queue, 503/504 the session process gone or silent.
ERRORS = {code: {"model": sc.Error}
          for code in (400, 401, 403, 404, 409, 413, 422, 429, 503, 504)}


def _clean(x: float) -> float | None:
    return None if not math.isfinite(x) else x


# --- scenario documents from the network ----------------------------------------------

def check_paths(scenario: scn.Scenario, files_dir: Path) -> None:
    """A scenario from a client may name files only inside the server's files folder
    (uploads), never elsewhere on the machine."""
    for field, value in scenario.files().items():  # body_motion.table too (trajectories)
        _check_path(field, value, files_dir)


def _check_path(field: str, value: str, files_dir: Path) -> None:
    root = files_dir.resolve()
    # The tables shipped with the presets (e.g. saccade_and_glide.csv) are public data.
    shipped = scn.presets_dir().resolve()
    where = Path(value).resolve()
    if not (where.is_relative_to(root) or where.is_relative_to(shipped)):
        raise CommandError(422, f"{field}: a scenario sent to the server may only name "
                           f"files uploaded to it ({root})", field)


def check_tables(document: dict, overrides: dict, files_dir: Path) -> None:
    """`check_paths` for the tables, before validation: validating a scenario reads its
    tables (a bad file is an error of the scenario), so a path from the network is
    checked first."""
    raw = json.loads(json.dumps(document))
    for key, value in overrides.items():
        try:
            scn.set_path(raw, key, value)
        except scn.ScenarioError:
            pass  # validation names it
    for field in ("kinematics.table", "body_motion.table"):
        section, key = field.split(".")
        part = raw.get(section)
        value = part.get(key) if isinstance(part, dict) else None
        if isinstance(value, str):
            _check_path(field, value, files_dir)


def check_cost(scenario: scn.Scenario) -> None:
    """A headless run from a client may not ask for more work or memory than a server
    can give: its work (physics steps and vision frames) and recorded rows are bounded
    (server/cost.py, the same estimate as for live loads)."""
    from .cost import CostError, check_run

    try:
        check_run(scenario)
    except CostError as err:
        raise CommandError(422, str(err), err.field) from None


def build_document(req: sc.ScenarioRequest, files_dir: Path,
                   duration: float | None = None) -> dict:
    """The validated scenario document a request describes (preset or document, with its
    overrides), as plain JSON data."""
    fields = dict(req.overrides)
    if duration is not None:
        fields["duration"] = duration
    # A preset's own tables are the shipped ones; a document's and every override's are
    # checked before validation reads them.
    check_tables(req.scenario if req.preset is None else {}, fields, files_dir)
    try:
        if req.preset is not None:
            if req.preset not in scn.preset_paths():
                raise CommandError(404, f"no preset named {req.preset!r}", "preset")
            scenario = scn.load(req.preset, [], **fields)
        else:
            full = scn.validate(req.scenario).model_dump(mode="json")
            for key, value in fields.items():
                scn.set_path(full, key, value)
            scenario = scn.validate(full)
    except scn.ScenarioError as err:
        raise scenario_error(err) from None
    check_paths(scenario, files_dir)
    return scenario.model_dump(mode="json")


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
               sweeps: SweepManager | None = None) -> FastAPI:
    """The API over one live session and a run manager; `token`, when given, is needed
    by every request (server/access.py)."""
    app = FastAPI(title="flycore", version=flycore.__version__,
                  description="An integrative model of insect flight control — live "
                  "session, gains, gusts, perturbations and headless runs.")
    files_dir = data_dir / "files"
    tmp_dir = data_dir / "tmp"
    tmp_dir.mkdir(parents=True, exist_ok=True)

    @app.exception_handler(CommandError)
    async def _command_error(request: Request, err: CommandError):
        return JSONResponse(status_code=err.status,
                            content={"detail": err.message, "field": err.field})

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
        """The state as server-sent events (``data: {json}``) at `rate` per second."""
        async def events():
            loop = asyncio.get_running_loop()
            end = None if duration is None else loop.time() + duration
            while end is None or loop.time() < end:
                if await request.is_disconnected():
                    break
                yield f"data: {json.dumps(state_document(session))}\n\n"
                await asyncio.sleep(1.0 / rate)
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
        path = Path(tempfile.mkstemp(suffix=f".{format}", dir=tmp_dir)[1])
        session.command("recording", path=str(path), since=since)
        # A Parquet file carries its provenance; a CSV's sidecar is /recording/provenance.
        provenance.sidecar(path).unlink(missing_ok=True)
        return _file(path, format, "recording", delete=True)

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
        path = Path(tempfile.mkstemp(suffix=".parquet", dir=tmp_dir)[1])
        try:
            session.command("recording", path=str(path))
            return _viser_file(session.command("scenario"), path, "recording", speed, fps)
        finally:
            path.unlink(missing_ok=True)

    def _viser_file(document: dict, recording: Path, stem: str, speed: float, fps: float):
        from .export import export_viser
        from .replay import read_recording

        out = Path(tempfile.mkstemp(suffix=".viser", dir=tmp_dir)[1])
        try:
            export_viser(scn.validate(document), read_recording(recording), out, speed, fps)
        except ValueError as err:  # too many frames, or an empty recording
            out.unlink(missing_ok=True)
            raise CommandError(422, str(err), "speed" if "frames" in str(err) else None) \
                from None
        return FileResponse(out, media_type="application/octet-stream",
                            filename=f"{stem}.viser", background=BackgroundTask(out.unlink))

    # --- headless runs -------------------------------------------------------------
    @headless.post("/runs", response_model=sc.RunStatus, status_code=202)
    def submit_run(req: sc.RunRequest):
        """Queue a headless run (a worker process, never the live session)."""
        document = build_document(req, files_dir, req.duration)
        check_cost(scn.validate(document))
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

    @headless.get("/runs/{run_id}/recording")
    def run_recording(run_id: str, format: Literal["csv", "parquet"] = "csv"):
        _run(run_id)
        try:
            path = runs.recording(run_id)
        except FileNotFoundError:
            raise CommandError(409, f"run {run_id} has no recording yet") from None
        if format == "parquet":
            return _file(path, format, run_id)
        out = Path(tempfile.mkstemp(suffix=".csv", dir=tmp_dir)[1])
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
        return _viser_file(runs.scenario(run_id), path, run_id, speed, fps)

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
        try:
            path = runs.video(run_id, speed, fps)
        except FileNotFoundError:
            raise CommandError(409, f"run {run_id} has no recording") from None
        except ValueError as err:  # too many frames
            raise CommandError(422, str(err), str(err).partition(":")[0]) from None
        except RuntimeError as err:
            raise CommandError(500, f"the video failed: {err}") from None
        return FileResponse(path, media_type="video/mp4", filename=f"{run_id}.mp4")

    @headless.delete("/runs/{run_id}", response_model=sc.RunStatus)
    def cancel_run(run_id: str):
        """Cancel a queued or running run (its status becomes `cancelled`)."""
        _run(run_id)
        return runs.cancel(run_id)

    def vet(document: dict) -> None:
        scenario = scn.validate(document)
        check_paths(scenario, files_dir)
        check_cost(scenario)

    @headless.post("/sweeps", status_code=202)
    def submit_sweep(document: dict[str, Any]) -> dict[str, Any]:
        """Start a parameter sweep (a sweep file's document, docs/sweeps.md) on the
        server's Dask workers; poll GET /sweeps/{id}."""
        if sweeps is None:
            raise CommandError(409, "this server runs no sweeps")
        return sweeps.submit(document, vet, lambda doc: check_tables(doc, {}, files_dir))

    @headless.get("/sweeps/{sweep_id}")
    def get_sweep(sweep_id: str) -> dict[str, Any]:
        """A sweep's progress: status (running/done/failed), total, done, failed."""
        if sweeps is None:
            raise CommandError(404, f"no sweep with id {sweep_id!r}", "sweep_id")
        return sweeps.get(sweep_id)

    @headless.get("/sweeps/{sweep_id}/results")
    def sweep_results(sweep_id: str, format: Literal["csv", "parquet"] = "csv"):
        """One row per point: parameters, metrics, status, wall time."""
        if sweeps is None:
            raise CommandError(404, f"no sweep with id {sweep_id!r}", "sweep_id")
        path = sweeps.results(sweep_id)
        if format == "parquet":
            return _file(path, format, f"sweep-{sweep_id}")
        import pyarrow.csv as pacsv
        import pyarrow.parquet as pq

        out = Path(tempfile.mkstemp(suffix=".csv", dir=tmp_dir)[1])
        pacsv.write_csv(pq.read_table(path), out)
        return _file(out, format, f"sweep-{sweep_id}", delete=True)

    @files.put("/files/{name}", status_code=201)
    async def upload(name: str, request: Request) -> dict[str, Any]:
        """Upload a file (a kinematics table, a mesh) that scenarios may then name by the
        returned path; at most MAX_FILE bytes, a plain file name."""
        if not sc.FILE_NAME.fullmatch(name):
            raise CommandError(422, "name: letters, digits, '.', '_' and '-' only "
                               "(1–100 characters, not starting with '.')", "name")
        data = bytearray()
        async for chunk in request.stream():
            data += chunk
            if len(data) > sc.MAX_FILE:
                raise CommandError(413, f"a file may have at most {sc.MAX_FILE} bytes")
        files_dir.mkdir(parents=True, exist_ok=True)
        path = files_dir / name
        path.write_bytes(bytes(data))
        return {"name": name, "path": str(path), "bytes": len(data)}

    @files.get("/files")
    def list_files() -> list[dict[str, Any]]:
        """The uploaded files, with the paths scenarios name them by."""
        if not files_dir.exists():
            return []
        return [{"name": p.name, "path": str(p), "bytes": p.stat().st_size}
                for p in sorted(files_dir.iterdir()) if p.is_file()]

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
    app.add_middleware(Access, token=token)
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
