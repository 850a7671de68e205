"""The API against its own OpenAPI schema (schemathesis): generated requests to every
operation get no 5xx and no response that breaks the schema. A finished run, a finished
sweep and an upload are seeded, and every other request to their endpoints names one of
them, so their handlers see real ids (and are re-seeded when a DELETE removed them).
Bounded for CI (a few examples per operation); a longer run:

    FLYCORE_FUZZ_EXAMPLES=200 .venv/bin/python -m pytest tests/test_server_fuzz.py
"""

import os
import shutil
import tempfile
from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, Phase, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from flycore_server.api import create_app
from flycore_server.runs import RunManager
from flycore_server.session import Session
from flycore_server.sweeps import SweepManager

EXAMPLES = int(os.environ.get("FLYCORE_FUZZ_EXAMPLES", "5"))
# A cheap live scenario, so a generated 60 s advance takes seconds: tethered, no sensors,
# the coarsest time step the schema allows.
CHEAP = {"name": "fuzz", "tethered": True, "dt": 1e-4, "sensors": {"halteres": False}}


class LazySession:
    """The session process, started on the first request (not when pytest collects)."""

    def __init__(self, data: Path):
        self.data, self.real = data, None

    def __getattr__(self, name):
        if self.real is None:
            self.real = Session(self.data, window=5.0)
            self.real.command("load", document=CHEAP, preset=None)
        return getattr(self.real, name)


DATA = Path(tempfile.mkdtemp(prefix="flycore-fuzz-")).resolve()
SESSION = LazySession(DATA)
RUNS = RunManager(DATA / "runs", workers=0, max_queued=20)  # queued, never run
SWEEPS = SweepManager(DATA / "sweeps", workers=1)  # Dask would start only for a valid sweep
schema = schemathesis.openapi.from_asgi("/openapi.json",
                                        create_app(SESSION, RUNS, DATA, sweeps=SWEEPS))
SEED = DATA / "seed"  # pristine copies of the seeded run, sweep and upload
IDS: dict[str, str] = {}
# A 4 ms tethered run (a few rows; a video of it has few frames).
SEEDED_RUN = {**CHEAP, "duration": 0.004, "dt": 5e-5, "record": {"interval": 1e-3}}


def _seed() -> None:
    """A finished run (run by a worker, as the server runs one), a finished sweep (its
    point run in-process, written as `run_sweep` writes it) and an upload."""
    import json
    import time

    from flycore import sweep as sw

    runner = RunManager(DATA / "runs", workers=1)
    run = runner.submit(SEEDED_RUN, "seeded")
    end = time.time() + 300
    while runner.get(run["id"])["status"] not in ("done", "failed", "diverged"):
        assert time.time() < end, "the seeded run did not finish"
        time.sleep(0.1)
    assert runner.get(run["id"])["status"] == "done", runner.get(run["id"])
    runner.close()
    sweep = sw.load_sweep({"name": "seeded", "base": SEEDED_RUN,
                           "axes": [{"name": "g", "values": [1.0]}],
                           "metrics": {"drift": {"kind": "max_deviation", "signal": "z"}}})
    out = DATA / "sweeps" / "seeded-sweep"
    (out / "points").mkdir(parents=True)
    point = sw.plan(sweep)[0]
    row = sw._row(point, sw.run_point(point.document, sweep.metrics))
    sw.write_table(out, [row], sweep)
    (out / "status.json").write_text(json.dumps({
        "id": out.name, "status": "done", "name": "seeded", "total": 1, "done": 1,
        "failed": 0, "error": None, "created": time.time()}))
    (DATA / "files").mkdir(exist_ok=True)
    (DATA / "files" / "seed.csv").write_text("t,x,y,z\n0,0,0,0\n")
    IDS.update(run_id=run["id"], sweep_id=out.name, name="seed.csv")
    shutil.copytree(DATA / "runs" / run["id"], SEED / "run")
    shutil.copytree(out, SEED / "sweep")
    shutil.copy(DATA / "files" / "seed.csv", SEED / "seed.csv")


def _reseed() -> None:
    """Put back what a generated DELETE removed."""
    if not (DATA / "runs" / IDS["run_id"]).exists():
        shutil.copytree(SEED / "run", DATA / "runs" / IDS["run_id"])
    if not (DATA / "sweeps" / IDS["sweep_id"]).exists():
        shutil.copytree(SEED / "sweep", DATA / "sweeps" / IDS["sweep_id"])
    if not (DATA / "files" / "seed.csv").exists():
        shutil.copy(SEED / "seed.csv", DATA / "files" / "seed.csv")


@pytest.fixture(scope="module", autouse=True)
def _stop_the_session():
    _seed()
    yield
    RUNS.close()
    SWEEPS.close()
    if SESSION.real is not None:
        SESSION.real.close()
    shutil.rmtree(DATA, ignore_errors=True)


CALLS = {"n": 0}


def _name_seeded_ids(case) -> None:
    """Every other request to a run's, sweep's or upload's endpoint names the seeded one."""
    params = case.path_parameters
    if not params:
        return
    seeded = {k: IDS[k] for k in ("run_id", "sweep_id") if k in params}
    if "name" in params and case.path.startswith("/files"):
        seeded["name"] = IDS["name"]
    if seeded:
        CALLS["n"] += 1
        if CALLS["n"] % 2:
            params.update(seeded)
            _reseed()


@schema.parametrize()
@settings(max_examples=EXAMPLES, deadline=None, derandomize=True, phases=[Phase.generate],
          suppress_health_check=list(HealthCheck))
def test_generated_requests_get_no_server_error(case):
    _name_seeded_ids(case)
    if case.path == "/state/stream":  # endless by design: give it an end
        case.query = {**(case.query or {}), "duration": 0.2}
    body = case.body if isinstance(case.body, dict) else {}
    if case.path == "/sim/advance" and isinstance(body.get("duration"), float | int) \
            and 1 < body["duration"] <= 60:
        body["duration"] = 1.0  # valid either way; the 60 s bound is tested elsewhere
    # What the issue asks of every response: no server error, a documented status code,
    # content type and body. (Schemathesis' stricter request-conformance checks would
    # also demand that a schema-valid `scenario: {}` document pass the deeper scenario
    # validation the schema does not spell out.)
    case.call_and_validate(checks=[not_a_server_error, status_code_conformance,
                                   content_type_conformance, response_schema_conformance],
                           timeout=120)
