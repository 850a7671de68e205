"""The API against its own OpenAPI schema (schemathesis): generated requests to every
operation get no 5xx and no response that breaks the schema. Bounded for CI (a few
examples per operation); a longer run:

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


DATA = Path(tempfile.mkdtemp(prefix="flycore-fuzz-"))
SESSION = LazySession(DATA)
RUNS = RunManager(DATA / "runs", workers=0, max_queued=20)  # queued, never run
schema = schemathesis.openapi.from_asgi("/openapi.json", create_app(SESSION, RUNS, DATA))


@pytest.fixture(scope="module", autouse=True)
def _stop_the_session():
    yield
    RUNS.close()
    if SESSION.real is not None:
        SESSION.real.close()
    shutil.rmtree(DATA, ignore_errors=True)


@schema.parametrize()
@settings(max_examples=EXAMPLES, deadline=None, derandomize=True, phases=[Phase.generate],
          suppress_health_check=list(HealthCheck))
def test_generated_requests_get_no_server_error(case):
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
