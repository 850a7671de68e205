"""Parameter sweeps for REST clients: `flycore.sweep.run_sweep` on one shared Dask client
(a LocalCluster of worker processes on loopback, started with the first sweep), each
sweep in a thread of the server process that only waits on Dask — never in the session
process. Results go to DATA_DIR/sweeps/ID as `flycore sweep` writes them.

A sweep from the network is a sweep file's document with three limits: its base is a
preset or an inline scenario (no file paths), its metrics come from the library (no
``module:function`` — that would import code on the server), and it has at most
MAX_POINTS points, each a run the server would accept (`api.check_cost`).
"""

from __future__ import annotations

import json
import os
import shutil
import threading
import time
import traceback
import uuid
from pathlib import Path

from flycore import metrics as met
from flycore import sweep as sw

from .session import CommandError

MAX_POINTS = 1000
MAX_RUNNING = 2  # sweeps running at once (each holds a thread and the Dask workers)
MAX_KEPT = 200  # sweep folders kept on disk (DELETE /sweeps/{id} frees them)
# The work of one sweep: the sum of its points' physics steps (as `check_cost` counts
# them) — 20 of the largest runs a server accepts (≈ 3 CPU-hours at 1.7× real time).
MAX_SWEEP_STEPS = 1e9


class Cancelled(Exception):
    """Raised in a sweep's progress callback once DELETE /sweeps/{id} asked it to stop."""


class SweepManager:
    """Sweeps under `root`, on `workers` Dask worker processes."""

    def __init__(self, root: Path, workers: int = 1):
        self.root, self.workers = Path(root), workers
        self.root.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._client = self._cluster = None
        self._live: dict[str, dict] = {}  # id → progress of the sweeps running now
        self._cancel: dict[str, threading.Event] = {}
        # A sweep that an earlier server left running was interrupted (F24).
        for path in self.root.glob("*/status.json"):
            try:
                state = json.loads(path.read_text())
            except (OSError, ValueError):
                continue
            if state.get("status") == "running":
                state.update(status="failed", error="interrupted: the server stopped "
                             "while it ran")
                _write_json(path, state)

    def _dask(self):
        with self._lock:
            if self._client is None:
                from distributed import Client

                self._cluster = sw.local_cluster(self.workers)
                self._client = Client(self._cluster)
            return self._client

    def submit(self, document: dict, check, check_files=None) -> dict:
        """Validate a sweep document (`check(scenario_document)` vets each point's
        validated scenario and returns its cost in physics steps, `check_files(document)`
        each raw one before validation reads the files it names) and start it; returns
        its status."""
        # Refused on the raw document, before anything is loaded or imported (F2).
        metrics = document.get("metrics")
        if isinstance(metrics, dict):
            for name, spec in metrics.items():
                kind = spec.get("kind") if isinstance(spec, dict) else None
                if kind not in met.LIBRARY:
                    raise CommandError(422, f"metrics.{name}: a sweep sent to the server "
                                       f"uses the metric library {sorted(met.LIBRARY)}",
                                       f"metrics.{name}.kind")
        try:
            sweep = sw.load_sweep(document, library_only=True)
            if isinstance(sweep.base, str) and sweep.base not in _presets():
                raise CommandError(422, "base: a sweep sent to the server starts from a "
                                   "preset name or an inline scenario document", "base")
            total = sw.count_points(sweep)  # before planning (F7)
            if total > MAX_POINTS:
                raise CommandError(422, f"axes: {total} points; a sweep sent to the server "
                                   f"may have at most {MAX_POINTS}", "axes")
            with self._lock:
                if len(self._live) >= MAX_RUNNING:
                    raise CommandError(429, f"{len(self._live)} sweeps are running (the "
                                       f"limit is {MAX_RUNNING}); wait or cancel one")
                if sum(1 for _ in self.root.iterdir()) >= MAX_KEPT:
                    raise CommandError(507, f"{MAX_KEPT} sweeps are kept; delete some "
                                       "(DELETE /sweeps/{id})")
            points = sw.plan(sweep, check_files)
        except sw.SweepError as err:
            raise CommandError(422, str(err), _field(str(err))) from None
        steps = sum(check(p.document) or 0 for p in points if p.document is not None)
        if steps > MAX_SWEEP_STEPS:
            raise CommandError(422, f"axes: the sweep's points take {steps:.3g} physics "
                               f"steps together; a sweep may take at most "
                               f"{MAX_SWEEP_STEPS:.3g}", "axes")
        sweep_id = time.strftime("%Y%m%d-%H%M%S-") + uuid.uuid4().hex[:6]
        out = self.root / sweep_id
        out.mkdir()
        state = {"id": sweep_id, "status": "running", "name": sweep.name,
                 "total": len(points), "done": 0, "failed": 0, "error": None,
                 "created": time.time()}
        with self._lock:
            if len(self._live) >= MAX_RUNNING:  # another request got there first
                out.rmdir()
                raise CommandError(429, f"the limit of {MAX_RUNNING} running sweeps is "
                                   "reached; wait or cancel one")
            self._live[sweep_id] = state
            self._cancel[sweep_id] = threading.Event()
        _write_json(out / "status.json", state)  # known after a restart (F24)
        threading.Thread(target=self._run, args=(sweep, out, state), daemon=True,
                         name=f"flycore-sweep-{sweep_id}").start()
        return dict(state)

    def _run(self, sweep, out: Path, state: dict) -> None:
        cancel = self._cancel[state["id"]]

        def progress(done: int, total: int, failed: int) -> None:
            state.update(done=done, total=total, failed=failed)
            if cancel.is_set():
                raise Cancelled
        try:
            result = sw.run_sweep(sweep, out, client=self._dask(), progress=progress)
            state.update(status="done", done=result.total, failed=result.failed)
        except Cancelled:
            state.update(status="cancelled", error="cancelled (DELETE /sweeps/{id})")
        except Exception as err:  # reported on the sweep, never lost in a thread
            traceback.print_exc()
            state.update(status="failed", error=f"{type(err).__name__}: {err}")
        with self._lock:
            self._live.pop(state["id"], None)
            self._cancel.pop(state["id"], None)
        if state.get("deleted"):  # DELETE removed it; what run_sweep wrote since goes too
            shutil.rmtree(out, ignore_errors=True)
            return
        try:
            _write_json(out / "status.json", state)
        except OSError:
            traceback.print_exc()

    def get(self, sweep_id: str) -> dict:
        with self._lock:
            if sweep_id in self._live:
                return dict(self._live[sweep_id])
        path = self.root / sweep_id / "status.json"
        if "/" in sweep_id or sweep_id.startswith(".") or not path.exists():
            raise CommandError(404, f"no sweep with id {sweep_id!r}", "sweep_id")
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError):
            raise CommandError(409, f"sweep {sweep_id}: its status file cannot be read"
                               ) from None

    def results(self, sweep_id: str) -> Path:
        self.get(sweep_id)
        path = self.root / sweep_id / "results.parquet"
        if not path.exists():
            raise CommandError(409, f"sweep {sweep_id} has no results yet")
        return path

    def delete(self, sweep_id: str) -> None:
        """Stop a running sweep (its points in flight finish on the workers and are
        dropped) and remove its folder."""
        self.get(sweep_id)
        with self._lock:
            event = self._cancel.get(sweep_id)
            if event is not None:
                self._live[sweep_id]["deleted"] = True
                event.set()
            self._live.pop(sweep_id, None)
        shutil.rmtree(self.root / sweep_id, ignore_errors=True)

    def close(self) -> None:
        with self._lock:
            if self._client is not None:
                self._client.close()
                self._cluster.close()
                self._client = self._cluster = None


def _presets() -> set[str]:
    from flycore.scenario import preset_paths

    return set(preset_paths())


def _field(message: str) -> str | None:
    text = message.removeprefix("invalid sweep:").strip()
    head = text.split(":", 1)[0].strip()
    return head if head and " " not in head else None


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data))
    os.replace(tmp, path)
