"""Parameter sweeps: many independent runs of one scenario on Dask distributed.

A sweep document (YAML or the same data as a dict) names a base scenario, the axes to
vary and the metrics to compute per run (docs/sweeps.md)::

    name: gust_robustness
    base: hover                      # preset, scenario file, or an inline document
    set: {duration: 0.6}             # fixed overrides (dotted scenario fields)
    axes:
      - {name: amplitude, values: [0.1, 0.2, 0.3]}                 # grid
      - {field: controller.angular_rate.gain_pitch, uniform: [0.004, 0.012]}  # random
    samples: 4                       # random draws per grid point
    seed: 1
    derived:                         # fields computed from the axes' values
      wind.gusts: "[{'kind': 'step', 'start': 0.1, 'velocity': [0, amplitude, 0]}]"
    points: []                       # extra points, {column: value}
    metrics:
      altitude_loss: {kind: max_deviation, signal: z, after: 0.1, direction: below}

Each point becomes a complete scenario document (plain JSON data) that a worker
validates and runs; a point is never a live object. A point's identity is a hash of its
document and metrics, so a rerun into the same output folder skips every point whose
result is already there (resume), and a changed sweep file reruns what changed.

Output folder: ``sweep.json`` (the sweep as run), ``points/<id>.json`` (one result per
finished point, written atomically), ``results.parquet`` (every point: parameters,
metrics, ``status`` ok|diverged|failed, ``error``, ``wall_s``), and with
``keep_recordings`` ``recordings/<id>.parquet``.
"""

from __future__ import annotations

import ast
import hashlib
import inspect
import io
import itertools
import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from flycore import metrics as met
from flycore import scenario as scn

RESERVED = ("point", "index", "status", "error", "wall_s")
RANDOM_KINDS = ("uniform", "log_uniform", "normal", "choice")


class SweepError(ValueError):
    """A sweep document that cannot run; the message names the field."""


# --- the sweep document ----------------------------------------------------------

class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class Axis(_Strict):
    """One swept quantity: a scenario `field` (dotted path) or a `name` used by
    `derived` expressions; a grid (`values`) or one random distribution."""

    field: str | None = Field(None, description="dotted scenario field, e.g. wind.steady")
    name: str | None = Field(None, description="column name (default: the field)")
    values: list[Any] | None = Field(None, min_length=1, description="grid values")
    uniform: tuple[float, float] | None = Field(None, description="[low, high)")
    log_uniform: tuple[float, float] | None = Field(None, description="[low, high), > 0")
    normal: tuple[float, float] | None = Field(None, description="[mean, standard deviation]")
    choice: list[Any] | None = Field(None, min_length=1, description="random pick")

    @model_validator(mode="after")
    def _one_kind(self) -> Axis:
        if self.field is None and self.name is None:
            raise ValueError("an axis needs a field or a name")
        kinds = [k for k in ("values", *RANDOM_KINDS) if getattr(self, k) is not None]
        if len(kinds) != 1:
            raise ValueError(f"an axis has exactly one of values, {', '.join(RANDOM_KINDS)}; "
                             f"got {kinds or 'none'}")
        lo_hi = self.uniform or self.log_uniform
        if lo_hi and not lo_hi[0] < lo_hi[1]:
            raise ValueError(f"low {lo_hi[0]} must be below high {lo_hi[1]}")
        if self.log_uniform and self.log_uniform[0] <= 0:
            raise ValueError("log_uniform bounds must be positive")
        if self.normal and self.normal[1] < 0:
            raise ValueError("normal standard deviation must be ≥ 0")
        return self

    @property
    def column(self) -> str:
        return self.name or self.field

    @property
    def random(self) -> bool:
        return self.values is None

    def draw(self, rng: np.random.Generator) -> Any:
        if self.uniform:
            return float(rng.uniform(*self.uniform))
        if self.log_uniform:
            lo, hi = np.log(self.log_uniform)
            return float(np.exp(rng.uniform(lo, hi)))
        if self.normal:
            return float(rng.normal(*self.normal))
        return self.choice[int(rng.integers(len(self.choice)))]


class Sweep(_Strict):
    name: str = "sweep"
    description: str = ""
    base: str | dict[str, Any] = Field(description="preset name, scenario file, or document")
    set: dict[str, Any] = Field(default_factory=dict, description="fixed overrides")
    axes: list[Axis] = Field(default_factory=list)
    samples: int = Field(1, ge=1, le=1_000_000, description="random draws per grid point")
    seed: int = Field(0, ge=0)
    derived: dict[str, str] = Field(default_factory=dict,
                                    description="field → expression in the axes' names")
    points: list[dict[str, Any]] = Field(default_factory=list, description="extra points")
    metrics: dict[str, dict[str, Any]] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _names(self) -> Sweep:
        columns = [a.column for a in self.axes]
        dup = {c for c in columns if columns.count(c) > 1}
        if dup:
            raise ValueError(f"axes: duplicate column {sorted(dup)}")
        taken = sorted(set(columns) & set(RESERVED))
        if taken:  # it would overwrite that column of results.parquet
            raise ValueError(f"axes: {taken} is a column of the results table; name the "
                             "axis otherwise")
        for name, spec in self.metrics.items():
            if name in RESERVED or name in columns:
                raise ValueError(f"metrics.{name}: the name is taken by a column")
            if "kind" not in spec:
                raise ValueError(f"metrics.{name}: needs a kind")
        return self


def _check_metric(name: str, spec: dict, library_only: bool = False) -> None:
    """Resolve the metric and check its parameters against its signature; with
    `library_only` a ``module:function`` kind is refused before anything is imported."""
    if library_only and spec["kind"] not in met.LIBRARY:
        raise SweepError(f"metrics.{name}: kind {spec['kind']!r} is not one of the metric "
                         f"library {sorted(met.LIBRARY)}")
    try:
        func = met.resolve(spec["kind"])
    except met.MetricError as err:
        raise SweepError(f"metrics.{name}: {err}") from None
    params = {k: v for k, v in spec.items() if k != "kind"}
    try:
        inspect.signature(func).bind(None, **params)
    except TypeError as err:
        raise SweepError(f"metrics.{name} ({spec['kind']}): {err}") from None


def _format(err: ValidationError) -> str:
    lines = []
    for e in err.errors():
        loc = ".".join(str(x) for x in e["loc"]) or "(root)"
        lines.append(f"{loc}: {e['msg']}")
    return "invalid sweep:\n  " + "\n  ".join(lines)


def load_sweep(source: str | Path | dict, library_only: bool = False) -> Sweep:
    """A validated sweep from a YAML/JSON file or a dict; raises SweepError naming the
    bad field. A relative `base` file is relative to the sweep file. `library_only`: the
    metrics must come from the library (a server never imports a module a client names)."""
    if isinstance(source, dict):
        data, folder = dict(source), None
    else:
        path = Path(source)
        if not path.exists():
            raise SweepError(f"no sweep file {path}")
        data = yaml.safe_load(path.read_text()) or {}
        folder = path.parent
        if not isinstance(data, dict):
            raise SweepError(f"{path}: a sweep is a mapping of fields")
    base = data.get("base")
    if folder is not None and isinstance(base, str) and base.endswith((".yaml", ".yml",
                                                                        ".json")):
        candidate = folder / base
        if candidate.exists():
            data["base"] = str(candidate)
    try:
        sweep = Sweep.model_validate(data)
    except ValidationError as err:
        raise SweepError(_format(err)) from None
    for name, spec in sweep.metrics.items():
        _check_metric(name, spec, library_only)
    return sweep


# --- derived expressions -----------------------------------------------------------

_FUNCTIONS = {f: getattr(math, f) for f in ("sin", "cos", "tan", "radians", "degrees",
                                            "sqrt", "exp", "log", "hypot", "atan2")}
_FUNCTIONS.update(abs=abs, min=min, max=max)
# The evaluator's bounds: an expression is short, and every number stays within a
# float's range, so no expression can take the CPU or memory of a big-integer power or a
# repeated string ("7**10**8", "'x'*10**10").
MAX_EXPRESSION = 1000  # characters
MAX_BITS = 1024  # an integer result's size (a float's range is 2**1024)


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _mult(a: Any, b: Any) -> Any:
    if not (_number(a) and _number(b)):
        raise TypeError("* multiplies numbers only")
    return a * b


def _pow(a: Any, b: Any) -> Any:
    if not (_number(a) and _number(b)):
        raise TypeError("** takes numbers only")
    if a not in (0, 1, -1) and abs(b) * math.log2(abs(a)) > MAX_BITS:
        raise OverflowError(f"{a!r} ** {b!r} is beyond a float's range")
    return a ** b


_OPERATORS = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b,
              ast.Mult: _mult, ast.Div: lambda a, b: a / b,
              ast.Pow: _pow, ast.USub: lambda a: -a, ast.UAdd: lambda a: a}


def evaluate(expression: str, names: dict[str, Any]) -> Any:
    """Evaluate an arithmetic expression over `names` (numbers, lists, dicts, + − * / **,
    math functions, ``pi``); nothing else is allowed (no attribute access, no imports).
    Bounded: at most MAX_EXPRESSION characters, numbers within a float's range, ``*`` and
    ``**`` on numbers only; any arithmetic error is a SweepError naming the expression."""
    if not isinstance(expression, str) or len(expression) > MAX_EXPRESSION:
        raise SweepError(f"derived: an expression has at most {MAX_EXPRESSION} characters")
    scope = {"pi": math.pi, **names}

    def ev(node: ast.AST) -> Any:
        value = _ev(node)
        if isinstance(value, int) and value.bit_length() > MAX_BITS:
            raise OverflowError("a number beyond a float's range")
        return value

    def _ev(node: ast.AST) -> Any:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, int | float | str):
            return node.value
        if isinstance(node, ast.Name):
            if node.id not in scope:
                raise SweepError(f"derived: {expression!r} uses {node.id!r}, which is no "
                                 f"axis or point value; known: {sorted(scope)}")
            return scope[node.id]
        if isinstance(node, ast.BinOp) and type(node.op) in _OPERATORS:
            return _OPERATORS[type(node.op)](ev(node.left), ev(node.right))
        if isinstance(node, ast.UnaryOp) and type(node.op) in _OPERATORS:
            return _OPERATORS[type(node.op)](ev(node.operand))
        if isinstance(node, ast.List | ast.Tuple):
            return [ev(e) for e in node.elts]
        if isinstance(node, ast.Dict):
            return {ev(k): ev(v) for k, v in zip(node.keys, node.values, strict=True)}
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                and node.func.id in _FUNCTIONS and not node.keywords):
            return _FUNCTIONS[node.func.id](*[ev(a) for a in node.args])
        raise SweepError(f"derived: {expression!r}: {ast.dump(node)[:60]} is not allowed")

    try:
        return ev(ast.parse(expression, mode="eval"))
    except SyntaxError as err:
        raise SweepError(f"derived: {expression!r}: {err.msg}") from None
    except (ArithmeticError, ValueError, TypeError, RecursionError, MemoryError) as err:
        if isinstance(err, SweepError):
            raise
        raise SweepError(f"derived: {expression!r}: {type(err).__name__}: {err}") from None


# --- points ----------------------------------------------------------------------

@dataclass
class Point:
    """One run of the sweep: its parameters (column → value) and scenario document."""

    index: int
    params: dict[str, Any]
    document: dict[str, Any] | None  # None when the point's scenario does not validate
    error: str | None
    id: str


def _base_document(sweep: Sweep, before=None) -> dict:
    try:
        if isinstance(sweep.base, dict) and before is not None:
            before(sweep.base)
        base = (scn.validate(sweep.base) if isinstance(sweep.base, dict)
                else scn.load(sweep.base))
    except scn.ScenarioError as err:
        raise SweepError(f"base: {err}") from None
    return base.model_dump(mode="json")


def parameter_sets(sweep: Sweep) -> list[dict[str, Any]]:
    """Every point's parameters, in order: the grid's product (first axis slowest),
    each with `samples` random draws (seeded), then the explicit `points`."""
    grid = [a for a in sweep.axes if not a.random]
    rand = [a for a in sweep.axes if a.random]
    rng = np.random.default_rng(sweep.seed)
    out = []
    for combo in itertools.product(*(a.values for a in grid)):
        for _ in range(sweep.samples if rand else 1):
            params = {a.column: v for a, v in zip(grid, combo, strict=True)}
            params.update({a.column: a.draw(rng) for a in rand})
            out.append(params)
    if not sweep.axes:
        out = []
    return out + [dict(p) for p in sweep.points]


def count_points(sweep: Sweep) -> int:
    """How many points `parameter_sets` makes, computed without making them."""
    grid = math.prod(len(a.values) for a in sweep.axes if not a.random)
    random = any(a.random for a in sweep.axes)
    return (grid * (sweep.samples if random else 1) if sweep.axes else 0) + len(sweep.points)


def _point_id(document: dict | None, params: dict, metrics: dict) -> str:
    key = json.dumps({"scenario": document, "params": params, "metrics": metrics},
                     sort_keys=True, default=str)
    return hashlib.sha256(key.encode()).hexdigest()[:16]


def plan(sweep: Sweep, before=None) -> list[Point]:
    """The sweep's points with their scenario documents. A point whose scenario does
    not validate carries the error (it is recorded as failed, not run); if every point
    fails so, the sweep itself is wrong and SweepError says why. `before(document)`, when
    given, sees each scenario document before validation reads the files it names (the
    server's path guard); what it raises propagates."""
    base = _base_document(sweep, before)
    axes = {a.column: a for a in sweep.axes}
    points = []
    for i, params in enumerate(parameter_sets(sweep)):
        doc = json.loads(json.dumps(base))
        error = None
        try:
            for path, value in sweep.set.items():
                scn.set_path(doc, path, value)
            for column, value in params.items():
                # An axis sets its field (a named axis only feeds `derived`); an
                # explicit point's other columns are scenario fields.
                path = axes[column].field if column in axes else column
                if path is not None:
                    scn.set_path(doc, path, value)
            for path, expression in sweep.derived.items():
                scn.set_path(doc, path, evaluate(expression, params))
            if before is not None:
                before(doc)
            doc = scn.validate(doc).model_dump(mode="json")
        except scn.ScenarioError as err:
            doc, error = None, str(err)
        points.append(Point(i, params, doc, error, _point_id(doc, params, sweep.metrics)))
    if not points:
        raise SweepError("the sweep has no points: give axes or points")
    if all(p.error for p in points):
        raise SweepError(f"no point of the sweep validates; the first: {points[0].error}")
    return points


# --- one job (runs on a worker) ---------------------------------------------------

def run_point(document: dict, metrics: dict[str, dict], keep_recording: bool = False) -> dict:
    """Run one scenario document and summarise it: ``{status, error, wall_s, metrics,
    recording}``. Never raises: an error is the point's result (status ``failed``); a
    non-finite state or the `diverged` criterion gives status ``diverged``. `recording`
    is the Parquet bytes of the time series when asked (None otherwise)."""
    from flycore.plant import Divergence
    from flycore.simulation import Simulation

    start = time.perf_counter()
    result: dict[str, Any] = {"status": "ok", "error": None, "metrics": {},
                              "recording": None}
    try:
        scenario = scn.validate(document)
        sim = Simulation(scenario)
        try:
            sim.run()
        except Divergence:
            pass  # sim.error holds the message; the recording so far is kept
        run = met.Run(sim.recorder.as_dict(), scenario.kinematics.frequency,
                      scenario.duration, sim.error)
        result["metrics"] = met.compute(run, metrics)
        criterion = next((dict(s) for s in metrics.values() if s["kind"] == "diverged"),
                         {"kind": "diverged"})
        criterion.pop("kind")
        if met.diverged(run, **criterion):
            result["status"] = "diverged"
            result["error"] = sim.error or "the fly tumbled or left the arena (diverged)"
        if keep_recording:
            buffer = io.BytesIO()
            import pyarrow as pa
            import pyarrow.parquet as pq

            from flycore import provenance

            table = pa.table(sim.recorder.as_dict())
            pq.write_table(provenance.attach(table, provenance.make(scenario, "sweep")),
                           buffer)
            result["recording"] = buffer.getvalue()
    except Exception as err:  # noqa: BLE001 — a point's failure is its result
        result.update(status="failed", error=f"{type(err).__name__}: {err}")
    result["metrics"] = {k: result["metrics"].get(k, math.nan) for k in metrics}
    result["wall_s"] = time.perf_counter() - start
    return result


# --- running a sweep ---------------------------------------------------------------

@dataclass
class SweepResult:
    """What `run_sweep` did: the results table's path and point counts."""

    table: Path
    total: int
    ran: int  # points run now (the rest were already in the folder)
    failed: int  # points with status failed, in the whole table
    diverged: int


Progress = Callable[[int, int, int], None]  # (done, total, failed)


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, default=float))
    os.replace(tmp, path)  # atomic: a killed sweep leaves whole files or none


def _row(point: Point, result: dict) -> dict:
    return {"point": point.id, "index": point.index, "params": point.params,
            "status": result["status"], "error": result["error"],
            "wall_s": result["wall_s"], "metrics": result["metrics"]}


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (
        os.cpu_count() or 1)


def local_cluster(workers: int):
    """A LocalCluster of `workers` single-threaded worker processes, listening on
    loopback only (its status page on a free port).

    The workers' statistical profiler is off: it serves only the dashboard, and its
    thread would take the GIL from the simulation every 10 ms. The scheduler, workers and
    clients speak TLS with a certificate made for this cluster (`Security.temporary`): a
    scheduler runs any function a client sends it, and loopback is open to every account
    of the machine, so without it any local user could run code as this process."""
    import dask
    from distributed import LocalCluster
    from distributed.security import Security

    with dask.config.set({"distributed.worker.profile.enabled": False}):
        return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                            host="127.0.0.1", dashboard_address="127.0.0.1:0",
                            silence_logs=40, security=Security.temporary())


def run_sweep(sweep: Sweep | dict | str | Path, out_dir: str | Path, client=None,
              scheduler: str | None = None, workers: int | None = None,
              keep_recordings: bool = False, progress: Progress | None = None) -> SweepResult:
    """Run every point of a sweep not already finished in `out_dir`; write the table.

    Parameters
    ----------
    sweep : a Sweep, its document (dict) or its YAML file
    out_dir : output folder (created); rerunning into it resumes
    client : a dask.distributed Client to use (it is not closed); else `scheduler`
        (``tcp://host:port``) or a new LocalCluster of `workers` processes (default: one
        per core), closed at the end
    keep_recordings : also write each point's time series to recordings/<id>.parquet
    progress : called with (done, total, failed) as points finish (done counts points
        already in the folder)
    """
    if not isinstance(sweep, Sweep):
        sweep = load_sweep(sweep)
    out = Path(out_dir)
    (out / "points").mkdir(parents=True, exist_ok=True)
    if keep_recordings:
        (out / "recordings").mkdir(exist_ok=True)
    _write_json(out / "sweep.json", sweep.model_dump(mode="json"))
    points = plan(sweep)
    done = {}
    for p in points:
        f = out / "points" / f"{p.id}.json"
        if f.exists():
            done[p.id] = json.loads(f.read_text())
    failed = sum(r["status"] == "failed" for r in done.values())
    todo = [p for p in points if p.id not in done]
    if progress:
        progress(len(done), len(points), failed)

    def finish(point: Point, result: dict) -> None:
        nonlocal failed
        if result.get("recording") is not None:
            (out / "recordings" / f"{point.id}.parquet").write_bytes(result["recording"])
        row = _row(point, result)
        _write_json(out / "points" / f"{point.id}.json", row)
        done[point.id] = row
        failed += row["status"] == "failed"
        if progress:
            progress(len(done), len(points), failed)

    invalid = [p for p in todo if p.document is None]
    for p in invalid:
        finish(p, {"status": "failed", "error": p.error, "wall_s": 0.0,
                   "metrics": {k: math.nan for k in sweep.metrics}})
    jobs = [p for p in todo if p.document is not None]
    if jobs:
        _submit(jobs, sweep.metrics, keep_recordings, finish, client, scheduler,
                workers or default_workers())
    table = write_table(out, [done[p.id] for p in points], sweep)
    statuses = [done[p.id]["status"] for p in points]
    return SweepResult(table, len(points), len(todo), statuses.count("failed"),
                       statuses.count("diverged"))


def _submit(jobs: list[Point], metrics: dict, keep: bool, finish, client, scheduler,
            workers: int) -> None:
    from distributed import Client, as_completed

    cluster = own = None
    if client is None:
        if scheduler:
            client = own = Client(scheduler)
        else:
            cluster = local_cluster(workers)
            client = own = Client(cluster)
    try:
        # A few jobs per worker in flight, not the whole sweep: the scheduler holds
        # little, and a killed sweep loses only what was running.
        waiting = iter(jobs)
        futures: dict = {}
        running = as_completed()

        def submit_next() -> None:
            p = next(waiting, None)
            if p is not None:
                f = client.submit(run_point, p.document, metrics, keep, pure=False,
                                  key=f"flycore-point-{p.id}-{time.time_ns()}")
                futures[f] = p
                running.add(f)

        in_flight = max(8, 2 * len(client.nthreads()))
        for _ in range(in_flight):
            submit_next()
        for future in running:
            point = futures.pop(future)
            submit_next()
            try:
                result = future.result()
            except Exception as err:  # noqa: BLE001 — e.g. a worker process died
                result = {"status": "failed", "error": f"{type(err).__name__}: {err}",
                          "wall_s": math.nan, "metrics": {k: math.nan for k in metrics}}
            finish(point, result)
    finally:
        if own is not None:
            own.close()
        if cluster is not None:
            cluster.close()


def write_table(out: Path, rows: list[dict], sweep: Sweep) -> Path:
    """results.parquet: one row per point — parameters, metrics, status, error, wall_s."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    params = list(dict.fromkeys(k for r in rows for k in r["params"]))
    columns: dict[str, list] = {"point": [r["point"] for r in rows],
                                "index": [r["index"] for r in rows]}
    for c in params:
        columns[c] = [r["params"].get(c) for r in rows]
    for m in sweep.metrics:
        columns[m] = [float(r["metrics"].get(m, math.nan)) for r in rows]
    for c in ("status", "error", "wall_s"):
        columns[c] = [r[c] for r in rows]
    path = out / "results.parquet"
    pq.write_table(pa.table(columns), path)
    return path


def read_table(out_dir: str | Path) -> dict[str, list]:
    """results.parquet of a sweep folder as {column: list}."""
    import pyarrow.parquet as pq

    path = Path(out_dir) / "results.parquet"
    if not path.exists():
        raise SweepError(f"{path}: no results (run `flycore sweep` into {out_dir} first)")
    return pq.read_table(path).to_pydict()
