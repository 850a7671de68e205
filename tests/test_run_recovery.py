"""Headless runs outlive a crash of the server that ran them: a new RunManager on the same
folder finds each run in the state it was left in — queued ones run, the one that was
running is failed as interrupted with its rows kept, done, diverged, failed and cancelled
ones stay as they were, and nothing finished or cancelled is run again."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("fastapi")

from flycore_server.replay import read_recording  # noqa: E402
from flycore_server.runs import RunManager  # noqa: E402

# The first server: leaves a run in each state, prints their ids and the running worker's
# pid, then waits to be killed (a crash: no close(), nothing marked on the way out).
FIRST = r"""
import json, os, sys, time
from pathlib import Path
from flycore import scenario as scn
from flycore_server.runs import RunManager

def doc(duration, **fields):
    return scn.load("hover", duration=duration, **fields).model_dump(mode="json")

def settle(m, i, want):
    end = time.time() + 300
    while m.get(i)["status"] != want:
        assert time.time() < end, m.get(i)
        time.sleep(0.05)

m = RunManager(Path(sys.argv[1]), workers=1)
ids = {}
ids["done"] = m.submit(doc(0.02))["id"]; settle(m, ids["done"], "done")
bad = doc(1.0); bad["morphology"]["density"] = 10  # blows up within a wingbeat
ids["diverged"] = m.submit(bad)["id"]; settle(m, ids["diverged"], "diverged")
ids["failed"] = m.submit(doc(30.0))["id"]; settle(m, ids["failed"], "running")
while m.get(ids["failed"])["progress"] < 0.002:
    time.sleep(0.05)
os.kill(m._running[ids["failed"]][0].pid, 9)  # its worker crashes
settle(m, ids["failed"], "failed")
ids["running"] = m.submit(doc(30.0))["id"]; settle(m, ids["running"], "running")
while m.get(ids["running"])["progress"] < 0.002:  # some rows written
    time.sleep(0.05)
ids["queued"] = m.submit(doc(0.02))["id"]
ids["cancelled"] = m.submit(doc(0.02))["id"]
m.cancel(ids["cancelled"])
print(json.dumps({"ids": ids, "worker": m._running[ids["running"]][0].pid}), flush=True)
time.sleep(600)
"""


def test_a_restarted_run_manager_recovers_runs_in_every_state(tmp_path):
    first = subprocess.Popen([sys.executable, "-c", FIRST, str(tmp_path)],
                             stdout=subprocess.PIPE, text=True)
    try:
        line = first.stdout.readline()
        assert line, "the first server did not report"
        report = json.loads(line)
    finally:
        first.kill()  # the server crashes ...
        first.wait(30)
    try:
        os.kill(report["worker"], signal.SIGKILL)  # ... and its running worker with it
    except ProcessLookupError:
        pass
    ids = report["ids"]
    on_disk = {k: json.loads((tmp_path / i / "status.json").read_text())["status"]
               for k, i in ids.items()}
    assert on_disk == {"done": "done", "diverged": "diverged", "failed": "failed",
                       "running": "running", "queued": "queued", "cancelled": "cancelled"}

    again = RunManager(tmp_path, workers=1)
    try:
        end = time.time() + 300
        while again.get(ids["queued"])["status"] in ("queued", "running"):
            assert time.time() < end
            time.sleep(0.1)
        status = {k: again.get(i) for k, i in ids.items()}
        assert {k: s["status"] for k, s in status.items()} == {
            "done": "done", "diverged": "diverged", "failed": "failed", "running": "failed",
            "queued": "done", "cancelled": "cancelled"}
        assert "interrupted" in status["running"]["error"]
        assert "-9" in status["failed"]["error"]
        # what each left is readable: the interrupted run's rows up to the crash
        partial = read_recording(again.recording(ids["running"]))
        assert len(partial["t"]) > 10 and np.all(np.diff(partial["t"]) > 0)
        for k in ("done", "queued"):
            rec = read_recording(again.recording(ids[k]))
            assert rec["t"][-1] == pytest.approx(0.02), k
        # nothing finished or cancelled ran again
        assert not (tmp_path / ids["cancelled"] / "recording.parquet").exists()
        assert status["done"]["finished"] < status["queued"]["started"]
    finally:
        again.close()
