"""`flycore serve` as a user starts it: a real uvicorn in a subprocess on free loopback
ports, driven over HTTP — endpoints, the event stream, the REST example, a clean
SIGTERM, and runs that outlive a restart."""

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from live_server import Server, alive, port_is_free

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return tmp_path_factory.mktemp("served")


@pytest.fixture(scope="module")
def server(data):
    s = Server(data, "hover")
    yield s
    if s.proc.poll() is None:
        s.proc.kill()


def test_the_live_server_answers_every_kind_of_request(server):
    api = server.api
    assert api.get("/health").json()["status"] == "ok"
    assert api.get("/").status_code in (200, 307)
    assert api.get("/docs").status_code == 200
    assert "/sim/advance" in api.get("/openapi.json").json()["paths"]
    assert api.get("/state").json()["preset"] == "hover"
    s = api.post("/sim/advance", json={"duration": 0.1}).json()
    assert s["t"] == pytest.approx(0.1)
    assert api.patch("/gains", json={"forward_velocity": {"setpoint": 0.05}}).status_code == 200
    assert api.patch("/gains", json={"forward_velocity": {"gain": 1}}).json()["field"] == \
        "controller.forward_velocity.gain"
    assert api.post("/gusts", json={"kind": "step", "velocity": [0, 0.1, 0]}).status_code == 201
    assert api.post("/perturbations", json={"axis": "roll", "torque": 1e-9}).status_code == 201
    assert api.put("/wind", json={"steady": [0, 0, 0]}).status_code == 200
    assert len(api.get("/recording").text.splitlines()) == 1 + 201


def test_the_state_streams_as_server_sent_events(server):
    api = server.api
    api.put("/sim/speed", json={"speed": "max"})
    api.post("/sim/start")
    times = []
    with api.stream("GET", "/state/stream", params={"rate": 20, "duration": 1.0}) as r:
        assert r.headers["content-type"].startswith("text/event-stream")
        for line in r.iter_lines():
            if line.startswith("data: "):
                times.append(json.loads(line[6:])["t"])
    api.post("/sim/pause")
    print(f"{len(times)} events in 1 s at 20 Hz; t {times[0]:.3f} → {times[-1]:.3f} s")
    assert 15 <= len(times) <= 21 and times[-1] > times[0]


def test_the_rest_example_compares_three_gains(server):
    out = subprocess.run([sys.executable, str(ROOT / "examples" / "forward_gains.py"), "--url",
                          server.url], capture_output=True, text=True, timeout=600)
    print(out.stdout)
    assert out.returncode == 0, out.stderr
    rows = [line.split() for line in out.stdout.splitlines()[1:]]
    assert [float(r[0]) for r in rows] == [-4.0, -8.0, -12.0]
    errors = [abs(float(r[2])) for r in rows]
    assert all(e < 0.1 for e in errors)  # each flies at the commanded 0.3 m/s within 1/3


def test_sigterm_stops_cleanly_and_runs_are_listed_after_a_restart(server, data):
    api = server.api
    run = api.post("/runs", json={"preset": "hover", "duration": 0.02}).json()
    end = time.time() + 120
    while api.get(f"/runs/{run['id']}").json()["status"] != "done":
        assert time.time() < end
        time.sleep(0.2)
    going = api.post("/runs", json={"preset": "hover", "duration": 60.0}).json()
    while api.get(f"/runs/{going['id']}").json()["progress"] < 0.005:  # 0.3 s simulated
        assert time.time() < end
        time.sleep(0.2)
    api.post("/sim/start")
    children = server.children()
    assert children  # the session process (and the run worker has finished)
    code, out = server.stop()
    print(out)
    assert code == 0, out
    assert "Traceback" not in out
    assert port_is_free(server.port)
    end = time.time() + 10  # multiprocessing's resource tracker exits once it sees EOF
    while any(alive(pid) for pid in children):
        assert time.time() < end, [Path(f"/proc/{p}/cmdline").read_text() for p in children
                                   if alive(p)]
        time.sleep(0.1)
    assert list((data / "session").glob("recording-*.parquet"))  # the live record, saved
    again = Server(data, "hover")
    try:
        listed = {r["id"]: r for r in again.api.get("/runs").json()}
        assert listed[run["id"]]["status"] == "done"
        assert again.api.get(f"/runs/{run['id']}/recording").status_code == 200
        # The run that was going when the server stopped: interrupted, its rows kept.
        assert listed[going["id"]]["status"] == "failed"
        assert "interrupted" in listed[going["id"]]["error"]
        partial = again.api.get(f"/runs/{going['id']}/recording").text.splitlines()
        print(f"interrupted run: {len(partial) - 1} rows kept")
        assert len(partial) > 100
    finally:
        code, _ = again.stop()
    assert code == 0
