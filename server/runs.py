"""Headless runs for scripts: each a scenario document run to its end in a worker process
of its own — never in the interactive session's process — with its recording and status
on disk under the data directory, so runs outlive a restart of the server.

A run's folder holds ``scenario.json`` (the validated document it ran), ``status.json``
and ``recording.parquet`` (every recorded row, float64: exact) once it has ended, and the
videos asked for (``video-<speed>x-<fps>fps.mp4``, made by `RunManager.video`). While
it runs, rows are appended to ``recording.f64`` (raw float64, columns in
``columns.json``) every chunk, so a worker that is killed or crashes leaves a partial
recording that is still read back (`read_recording`).
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import shutil
import sys
import threading
import time
import traceback
import uuid
from pathlib import Path

import numpy as np

STATUSES = ("queued", "running", "done", "diverged", "failed", "cancelled")
FINISHED = {"done", "diverged", "failed", "cancelled"}


def _write_json(path: Path, data: dict) -> None:
    """Atomically and durably: a reader, a crash or a power loss never leaves half a
    status (temporary file, fsync, rename)."""
    from flycore.recorder import replace_synced

    tmp = path.with_suffix(".tmp")
    try:
        tmp.write_text(json.dumps(data, indent=1))
        replace_synced(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


class CorruptRun(Exception):
    """A run folder whose files cannot be read (a crash mid-write, a full disk, a hand
    edit): reported as such, never a 500."""


def read_status(folder: Path) -> dict:
    """A run's status.json; CorruptRun when it does not parse as a status."""
    try:
        status = json.loads((folder / "status.json").read_text())
    except (OSError, ValueError) as err:
        raise CorruptRun(f"status.json: {type(err).__name__}: {err}") from None
    if not (isinstance(status, dict) and status.get("status") in STATUSES
            and status.get("id") == folder.name):
        raise CorruptRun("status.json: not the status of this run")
    return status


def corrupt_status(folder: Path, why: str) -> dict:
    """The status a corrupt run folder is listed with."""
    try:
        created = folder.stat().st_mtime
    except OSError:
        created = 0.0
    return {"id": folder.name, "status": "failed", "label": None, "scenario": None,
            "duration": None, "created": created, "progress": 0.0,
            "error": f"this run's folder is corrupt and was skipped: {why}",
            "wall_time": None, "corrupt": True}


CHUNK = 0.05  # s of simulated time between two appends to the raw recording


def run_job(run_dir: str, progress) -> None:
    """The worker process: run the scenario in `run_dir`, appending its recording as it
    goes, then save it as Parquet and write the outcome. Whatever happens, what was
    recorded is kept."""
    from flycore.plant import Divergence
    from flycore.scenario import validate
    from flycore.simulation import Simulation

    folder = Path(run_dir)
    status = read_status(folder)
    started = time.time()
    sim = None
    try:
        scenario = validate(json.loads((folder / "scenario.json").read_text()))
        sim = Simulation(scenario)
        duration = scenario.duration
        (folder / "columns.json").write_text(json.dumps(sim.columns))
        written = 0
        with open(folder / "recording.f64", "ab") as raw:
            while sim.t < duration - scenario.dt / 2:
                try:
                    sim.advance(min(CHUNK, duration - sim.t))
                finally:
                    rows = sim.recorder.rows_since(written)
                    raw.write(rows.tobytes())
                    raw.flush()
                    written += rows.shape[0]
                progress.value = sim.t / duration
        status.update(status="done", error=None)
    except Divergence as err:
        status.update(status="diverged", error=str(err))
    except Exception as err:  # reported, never lost
        traceback.print_exc()
        status.update(status="failed", error=f"{type(err).__name__}: {err}")
    finally:
        if sim is not None:
            from flycore import provenance

            try:  # atomic (Recorder.save); on failure the raw rows stay for a salvage
                sim.recorder.save(folder / "recording.parquet", provenance=provenance.make(
                    sim.scenario, "server run", run_id=folder.name))
                (folder / "recording.f64").unlink(missing_ok=True)
            except OSError as err:
                traceback.print_exc()
                status.update(status="failed", error=f"the recording could not be saved: "
                              f"{err}")
            status["rows"] = len(sim.recorder)
            status["t"] = sim.t
        status.update(progress=progress.value, wall_time=time.time() - started,
                      finished=time.time())
        _write_json(folder / "status.json", status)


def salvage(folder: Path) -> None:
    """recording.parquet from the raw rows a worker appended before it died, with the
    provenance of the scenario it ran (marked ``salvaged``; the versions are this
    process's, the server's own)."""
    from flycore import provenance
    from flycore.recorder import Recorder
    from flycore.scenario import validate

    raw, cols = folder / "recording.f64", folder / "columns.json"
    if not (raw.exists() and cols.exists()):
        return
    columns = json.loads(cols.read_text())
    data = np.fromfile(raw, dtype=np.float64)
    whole = data.size // len(columns) * len(columns)  # a row cut by the kill is dropped
    try:
        record = provenance.make(validate(json.loads((folder / "scenario.json").read_text())),
                                 "server run", run_id=folder.name, salvaged=True)
    except (OSError, ValueError):  # no document to vouch for: rows only
        record = None
    Recorder.from_array(columns, data[:whole].reshape(-1, len(columns))).save(
        folder / "recording.parquet", provenance=record)


def _readable(parquet: Path) -> bool:
    import pyarrow.parquet as pq

    try:
        pq.read_metadata(parquet)
    except (OSError, ValueError):
        return False
    return True


def video_job(run_dir: str, out: str, speed: float, fps: float) -> None:
    """A worker process: the run's recording as an MP4 (flycore.video), written to a
    temporary name and renamed, so a reader never gets half a video; an error is left in
    ``video.err`` for the manager to report."""
    from flycore.scenario import validate
    from flycore.video import render_video

    from .replay import read_recording

    folder, out = Path(run_dir), Path(out)
    part = out.with_name(out.stem + ".part.mp4")
    try:
        scenario = validate(json.loads((folder / "scenario.json").read_text()))
        render_video(scenario, read_recording(folder / "recording.parquet"), part,
                     speed=speed, fps=fps)
        os.replace(part, out)
    except Exception as err:
        (folder / "video.err").write_text(f"{type(err).__name__}: {err}")
        part.unlink(missing_ok=True)
        raise


class RunManager:
    """Queue and workers for headless runs.

    Parameters
    ----------
    root : folder of the runs (one sub-folder each)
    workers : runs at once, each in its own process
    max_queued : runs waiting at most; past it `submit` refuses (HTTP 429)
    """

    def __init__(self, root: Path, workers: int = 1, max_queued: int = 100):
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.workers, self.max_queued = workers, max_queued
        self._ctx = mp.get_context("spawn")
        self._lock = threading.Lock()
        self._running: dict[str, tuple] = {}  # id → (process, progress value)
        self._queue: list[str] = []
        self._video_locks: dict[str, threading.Lock] = {}
        self._stop = threading.Event()
        self._recover()
        self._thread = threading.Thread(target=self._schedule, name="flycore-runs",
                                        daemon=True)
        self._thread.start()

    def _recover(self) -> None:
        """Runs left by an earlier server: queued ones wait again, running ones failed; a
        corrupt folder is reported and skipped (it is listed as such)."""
        for folder in sorted(self.root.iterdir(), key=lambda p: p.stat().st_mtime):
            path = folder / "status.json"
            if not path.exists():
                continue
            try:
                status = read_status(folder)
            except CorruptRun as err:
                print(f"flycore: skipped the corrupt run folder {folder}: {err}",
                      file=sys.stderr, flush=True)
                continue
            if status["status"] == "queued":
                self._queue.append(status["id"])
            elif status["status"] == "running":
                status.update(status="failed",
                              error="interrupted: the server stopped while it ran")
                _write_json(path, status)

    # --- the API's side ----------------------------------------------------------
    def submit(self, document: dict, label: str | None = None) -> dict:
        """Queue a validated scenario document; returns its status. Raises OverflowError
        when the queue is full."""
        with self._lock:
            if len(self._queue) >= self.max_queued:
                raise OverflowError(f"{len(self._queue)} runs are already queued (the limit "
                                    f"is {self.max_queued}); wait or cancel some")
            run_id = time.strftime("%Y%m%d-%H%M%S-") + uuid.uuid4().hex[:6]
            folder = self.root / run_id
            folder.mkdir()
            _write_json(folder / "scenario.json", document)
            status = {"id": run_id, "status": "queued", "label": label,
                      "scenario": document.get("name"), "duration": document.get("duration"),
                      "created": time.time(), "progress": 0.0, "error": None,
                      "wall_time": None}
            _write_json(folder / "status.json", status)
            self._queue.append(run_id)
        return status

    def get(self, run_id: str) -> dict:
        """A run's status (KeyError if unknown)."""
        folder = self.root / run_id
        path = folder / "status.json"
        if "/" in run_id or run_id.startswith(".") or not path.exists():
            raise KeyError(run_id)
        try:
            status = read_status(folder)
        except CorruptRun as err:
            return corrupt_status(folder, str(err))
        running = self._running.get(run_id)
        if running is not None and status["status"] == "running":
            status["progress"] = running[1].value
            status["wall_time"] = time.time() - status["started"]
        return status

    def list(self) -> list[dict]:
        """Every run, newest first."""
        ids = [p.name for p in self.root.iterdir() if (p / "status.json").exists()]
        return [self.get(i) for i in sorted(ids, reverse=True)]

    def scenario(self, run_id: str) -> dict:
        """The document the run ran (CorruptRun when its scenario.json cannot be read)."""
        self.get(run_id)
        try:
            return json.loads((self.root / run_id / "scenario.json").read_text())
        except (OSError, ValueError) as err:
            raise CorruptRun(f"run {run_id}'s scenario.json cannot be read: "
                             f"{type(err).__name__}: {err}") from None

    def recording(self, run_id: str) -> Path:
        """The run's Parquet recording — for a run that was killed or crashed, made from
        the rows it had appended (FileNotFoundError while it has none)."""
        status = self.get(run_id)
        folder = self.root / run_id
        path = folder / "recording.parquet"
        if path.exists() and not _readable(path):  # cut by a crash: the raw rows, if kept
            if not (folder / "recording.f64").exists():
                raise CorruptRun(f"run {run_id}'s recording.parquet cannot be read and no "
                                 "raw rows are kept to rebuild it")
            path.unlink()
        if not path.exists() and status["status"] in FINISHED:
            with self._lock:  # two first downloads salvage once
                if not path.exists():
                    salvage(folder)
        if not path.exists():
            raise FileNotFoundError(run_id)
        return path

    def video(self, run_id: str, speed: float, fps: float) -> Path:
        """The finished run's MP4 at `speed` × real time and `fps` frames/s, made once in a
        worker process (never this process) and cached in the run's folder. Raises
        ValueError naming speed or fps for too many frames, RuntimeError if the worker
        fails."""
        from flycore.video import frame_times

        status = self.get(run_id)
        self.recording(run_id)  # FileNotFoundError while it has none
        frame_times(0.0, float(status.get("t") or 0.0), speed, fps)
        folder = self.root / run_id
        out = folder / f"video-{speed:g}x-{fps:g}fps.mp4"
        with self._lock:
            lock = self._video_locks.setdefault(out.name + run_id, threading.Lock())
        with lock:  # one worker per file; a second request waits for the first's video
            if not out.exists():
                (folder / "video.err").unlink(missing_ok=True)
                process = self._ctx.Process(target=video_job, name=f"flycore-video-{run_id}",
                                            args=(str(folder), str(out), speed, fps),
                                            daemon=True)
                process.start()
                process.join()
                if process.exitcode != 0 or not out.exists():
                    err = folder / "video.err"
                    raise RuntimeError(err.read_text() if err.exists() else
                                       f"the video worker ended with exit code "
                                       f"{process.exitcode}")
        return out

    def cancel(self, run_id: str) -> dict:
        """Cancel a queued or running run (a finished one is left as it is)."""
        with self._lock:
            status = self.get(run_id)
            if status["status"] == "queued":
                self._queue.remove(run_id)
                status.update(status="cancelled", error="cancelled before it ran")
                _write_json(self.root / run_id / "status.json", status)
                return status
            running = self._running.get(run_id)
        if running is not None:
            running[0].terminate()
            running[0].join(10)
            self._reap()
        return self.get(run_id)

    def delete(self, run_id: str) -> None:
        self.get(run_id)
        shutil.rmtree(self.root / run_id)

    # --- the workers ---------------------------------------------------------------
    def _schedule(self) -> None:
        while not self._stop.is_set():
            self._reap()
            with self._lock:
                while self._queue and len(self._running) < self.workers:
                    self._start(self._queue.pop(0))
            self._stop.wait(0.05)

    def _start(self, run_id: str) -> None:
        folder = self.root / run_id
        try:
            status = read_status(folder)
        except CorruptRun as err:
            print(f"flycore: skipped the corrupt run folder {folder}: {err}", file=sys.stderr,
                  flush=True)
            return
        status.update(status="running", started=time.time())
        _write_json(folder / "status.json", status)
        progress = self._ctx.Value("d", 0.0, lock=False)
        process = self._ctx.Process(target=run_job, args=(str(folder), progress),
                                    name=f"flycore-run-{run_id}", daemon=True)
        process.start()
        self._running[run_id] = (process, progress)

    def _reap(self) -> None:
        with self._lock:
            for run_id, (process, progress) in list(self._running.items()):
                if process.is_alive():
                    continue
                process.join()
                del self._running[run_id]
                path = self.root / run_id / "status.json"
                try:
                    status = read_status(path.parent)
                except CorruptRun:
                    continue
                if status["status"] == "running":  # the worker died before reporting
                    cause = ("cancelled" if process.exitcode == -15 else
                             f"the worker process ended with exit code {process.exitcode}")
                    status.update(status="cancelled" if process.exitcode == -15 else "failed",
                                  error=cause, progress=progress.value,
                                  wall_time=time.time() - status["started"])
                    _write_json(path, status)

    def close(self) -> None:
        """Stop scheduling; running workers are stopped and marked failed (interrupted)."""
        self._stop.set()
        self._thread.join(5)
        with self._lock:
            running = list(self._running.items())
        for run_id, (process, _) in running:
            process.terminate()
            process.join(10)
            path = self.root / run_id / "status.json"
            try:
                status = read_status(path.parent)
            except CorruptRun:
                continue
            if status["status"] == "running":
                status.update(status="failed",
                              error="interrupted: the server stopped while it ran")
                _write_json(path, status)
        with self._lock:
            self._running.clear()
