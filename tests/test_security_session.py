"""The session-and-viewer findings of the 2026-12 security review (SECURITY.md: F3, F8,
F9, F10, F11, F16, F18), each replayed against a live `flycore serve` on loopback and
answered safely; the viewer is driven over its websocket as a browser would (viser's
protocol, tests/viser_client.py), with a foreign Origin where the finding needs one. And
the faults: the session killed with SIGKILL while it runs, SIGTERM to the whole process
group, and a full data directory."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import httpx
import pytest
import websockets
from live_server import Server, free_port
from viser_client import ViserClient

from flycore.benchmarks.cpus import session_pid

pytestmark = pytest.mark.system  # live servers in subprocesses
EVIL = "https://evil.example"
SPEED = "Speed (× real time)"


def _wait(predicate, timeout: float, what: str, every: float = 0.1):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(every)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return tmp_path_factory.mktemp("security-session")


@pytest.fixture(scope="module")
def server(data):
    s = Server(data, "hover", viewer=True)
    yield s
    if s.proc.poll() is None:
        s.stop()


def _relay(server, origin: str | None = None) -> ViserClient:
    """The viewer through the API's relay, from a page of the API's own origin."""
    c = ViserClient(f"ws://127.0.0.1:{server.port}/viewer",
                    origin or f"http://127.0.0.1:{server.port}")
    c.pump(60, until=lambda: SPEED in c.uuids and "Start" in c.uuids)
    return c


# --- F3: the viewer port and its callbacks ----------------------------------------------

def test_f3_viser_port_admits_no_browser_only_the_relay(server):
    """A page anywhere (or any local process) opening viser's own port is closed before
    any of its messages is read: its speed 0 + Start reach nothing."""
    for origin in (EVIL, None):
        with pytest.raises(websockets.exceptions.ConnectionClosed) as closed:
            c = ViserClient(f"ws://127.0.0.1:{server.viewer_port}", origin)
            c.pump(10)
            raise AssertionError("viser's port kept the connection open")
        assert closed.value.rcvd is not None and closed.value.rcvd.code == 4403
    assert server.api.get("/viewer").json() == {"port": None, "path": "/viewer/"}
    state = server.api.get("/state").json()
    assert state["speed"] == 1.0 and server.api.get("/health").status_code == 200


def test_f3_relay_refuses_a_foreign_origin(server):
    with pytest.raises(websockets.exceptions.InvalidStatus) as refused:
        ViserClient(f"ws://127.0.0.1:{server.port}/viewer", EVIL)
    assert refused.value.response.status_code == 403


def test_f3_speed_zero_nan_inf_and_start_are_refused_and_the_session_lives(server):
    api = server.api
    c = _relay(server)
    try:
        for bad in ("0", "nan", "inf", "-1"):
            c.set(SPEED, bad)
            c.click("Start")
            c.pump(10, until=lambda b=bad: any(b in body for t, body in c.notifications
                                               if t == "speed refused"))
            assert any(bad in body for t, body in c.notifications if t == "speed refused")
        c.click("Pause")
        c.pump(1)
    finally:
        c.close()
    health = api.get("/health")
    assert health.status_code == 200 and health.json()["session"] == "alive"
    state = api.get("/state").json()
    assert state["speed"] == 1.0  # unchanged: no command was sent
    assert api.post("/sim/pause").status_code == 200


def test_f3_preset_picker_loads_only_what_post_scenario_would(server, data):
    api = server.api
    passwd = Path("/etc/passwd").read_text().splitlines()[1]
    doc = {"name": "x", "kinematics": {"table": "/etc/passwd"}}
    assert api.put("/files/evil.json", content=json.dumps(doc)).status_code == 201
    c = _relay(server)
    try:
        for value in ("evil.json", str(data / "files" / "evil.json"), "/etc/passwd",
                      "../files/evil.json"):
            before = len(c.notifications)
            c.set("Preset", value)
            c.pump(10, until=lambda n=before: len(c.notifications) > n)
            title, body = c.notifications[-1]
            print(value, "→", title, "|", body)
            assert title == "preset refused"
            assert passwd not in body and "daemon" not in body
        assert "may only name files uploaded" in c.notifications[0][1]  # the API's check
    finally:
        c.close()
    assert api.get("/state").json()["preset"] == "hover"


def test_f3_every_control_refuses_a_value_its_rest_endpoint_refuses(server):
    api = server.api
    api.delete("/gusts")
    c = _relay(server)
    try:
        c.set("Amplitude (m/s)", float("nan"))
        c.click("Lateral gust")
        c.set("Torque (nN·m)", 1e12)
        c.click("Roll pulse")
        c.set("x", float("inf"))
        c.set("Recording", "/")
        c.click("Open")
        c.set("Replay speed (×)", "nan")
        c.pump(15, until=lambda: len({t for t, _ in c.notifications}) >= 5)
        titles = {t for t, _ in c.notifications}
        print(c.notifications)
        assert {"gust refused", "pulse refused", "wind refused", "replay refused",
                "replay speed refused"} <= titles
    finally:
        c.close()
    assert api.get("/gusts").json() == []
    assert api.get("/wind").json() == {"steady": [0.0, 0.0, 0.0]}
    assert api.get("/health").status_code == 200


# --- F18: a subnormal gain ------------------------------------------------------------

def test_f18_a_subnormal_gain_leaves_the_viewer_drawing(server):
    api = server.api
    assert api.patch("/gains", json={"angular_rate": {"gain_pitch": 5e-324}}).status_code == 200
    c = _relay(server)
    try:
        c.pump(3)
        before = c.messages
        c.pump(3)
        assert c.messages > before + 30  # poses keep coming (40 a second)
    finally:
        c.close()
    assert api.get("/gains").json()["angular_rate"]["gain_pitch"] == 5e-324
    api.post("/scenario", json={"preset": "hover"}).raise_for_status()


# --- F8 and F11: bounded live loads, an interruptible advance -----------------------------

def test_f8_f11_live_loads_are_bounded_like_runs(server):
    api = server.api
    r = api.post("/scenario", json={"preset": "hover", "overrides": {"dt": 1e-7}})
    assert r.status_code == 422 and r.json()["field"] == "dt"
    r = api.post("/scenario", json={"preset": "tunnel", "overrides": {
        "vision.rate": 20000, "vision.face_size": 512}})
    assert r.status_code == 422 and r.json()["field"] == "vision.rate", r.json()
    r = api.post("/scenario", json={"preset": "hover", "overrides": {
        "record.interval": 1e-6}})  # 180 s, a row every 25 µs step: 7.2e6 rows (≈ 2.6 GB)
    assert r.status_code == 422 and r.json()["field"] == "record.interval", r.json()
    assert api.get("/state").json()["preset"] == "hover"  # the live one is untouched


def test_f8_a_long_advance_is_stopped_by_pause(server):
    api = server.api
    api.post("/scenario", json={"preset": "hover"}).raise_for_status()
    answer = {}
    go = threading.Thread(target=lambda: answer.update(
        r=api.post("/sim/advance", json={"duration": 60.0})))
    go.start()
    _wait(lambda: api.get("/state").json()["t"] > 0.05, 120, "the advance to run")
    assert api.get("/gains").status_code == 200  # answered while it advances
    paused = api.post("/sim/pause")
    go.join(120)
    assert paused.status_code == 200 and answer["r"].status_code == 200
    t = answer["r"].json()["t"]
    print(f"advance of 60 s stopped by pause at t = {t:.3f} s")
    assert 0.05 < t < 30.0 and api.get("/state").json()["status"] == "paused"


# --- F16: run folders ---------------------------------------------------------------------

def test_f16_a_corrupt_run_folder_is_reported_and_skipped(server, data):
    api = server.api
    run = api.post("/runs", json={"preset": "hover", "duration": 0.02}).json()
    _wait(lambda: api.get(f"/runs/{run['id']}").json()["status"] == "done", 180, "the run")
    folder = data / "runs" / run["id"]
    with open(folder / "recording.parquet", "r+b") as f:  # a crash mid-write
        f.truncate(100)
    r = api.get(f"/runs/{run['id']}/recording", params={"format": "csv"})
    assert r.status_code == 409 and "cannot be read" in r.json()["detail"]
    assert api.get(f"/runs/{run['id']}/provenance").status_code == 409
    (folder / "status.json").write_text("{")
    listed = api.get("/runs")
    assert listed.status_code == 200
    entry = {x["id"]: x for x in listed.json()}[run["id"]]
    assert entry["status"] == "failed" and "corrupt" in entry["error"]
    assert api.get(f"/runs/{run['id']}").status_code == 200
    (folder / "scenario.json").write_text("[")
    assert api.get(f"/runs/{run['id']}/scenario").status_code == 409


def test_f16_a_server_starts_beside_a_corrupt_run_folder(tmp_path):
    bad = tmp_path / "runs" / "20260101-000000-abcdef"
    bad.mkdir(parents=True)
    (bad / "status.json").write_text("{")
    s = Server(tmp_path, "hover")
    try:
        assert s.api.get("/runs").status_code == 200
    finally:
        code, out = s.stop()
    assert code == 0 and "skipped the corrupt run folder" in out


# --- F9 and F10: the faults -----------------------------------------------------------------

def test_f9_kill_9_of_the_session_is_reported_then_restarted_with_its_changes(tmp_path):
    s = Server(tmp_path, "hover")
    api = s.api
    try:
        api.patch("/gains", json={"angular_rate": {"gain_pitch": 1.25e-9}}).raise_for_status()
        api.put("/sim/speed", json={"speed": "max"}).raise_for_status()
        api.post("/sim/start").raise_for_status()
        checkpoint = tmp_path / "session" / "checkpoint.parquet"
        _wait(checkpoint.exists, 120, "the first checkpoint", every=0.5)
        import pyarrow.parquet as pq

        kept_t = pq.read_table(checkpoint).column("t").to_numpy()[-1]
        os.kill(session_pid(s.proc.pid), signal.SIGKILL)
        seen: dict[str, object] = {}

        def degraded():
            h = api.get("/health")
            if h.status_code == 503:
                seen["health"] = h.json()
                seen["state"] = api.get("/state").json()
                seen["command"] = api.post("/sim/pause").status_code
            return "health" in seen
        _wait(degraded, 60, "/health to report the dead session", every=0.02)
        print(seen)
        assert seen["health"]["status"] == "degraded"
        assert seen["health"]["session"] in ("restarting", "stopped")
        assert "-9" in seen["health"]["detail"]
        assert seen["state"]["status"] == "stopped"
        assert seen["command"] == 503
        _wait(lambda: api.get("/health").status_code == 200, 180, "the restart", every=0.2)
        health = api.get("/health").json()
        assert health["restarts"] == 1 and len(health["recovered"]) == 1
        # the restarted session: the live scenario as it stood (its logged change kept)
        assert api.get("/gains").json()["angular_rate"]["gain_pitch"] == 1.25e-9
        assert api.get("/state").json()["preset"] == "hover"
        assert api.post("/sim/start").status_code == 200
        saved = pq.read_table(health["recovered"][0]).column("t").to_numpy()
        print(f"kept {len(saved)} rows up to t = {saved[-1]:.3f} s (checkpoint {kept_t:.3f})")
        assert saved[-1] >= kept_t and len(saved) > 10
    finally:
        code, out = s.stop()
    assert code == 0, out


def _served(data: Path, port: int) -> list[str]:
    return [sys.executable, "-m", "flycore", "serve", "hover", "--no-viewer", "--port",
            str(port), "--data-dir", str(data)]


def _up(url: str, proc: subprocess.Popen) -> None:
    def ok():
        assert proc.poll() is None, proc.stdout.read() if proc.stdout else proc.returncode
        try:
            return httpx.get(f"{url}/health").status_code == 200
        except httpx.TransportError:
            return False
    _wait(ok, 180, "the server", every=0.2)


def test_f10_sigterm_to_the_process_group_saves_the_recording(tmp_path):
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    proc = subprocess.Popen(_served(tmp_path, port), start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        _up(url, proc)
        httpx.post(f"{url}/sim/start").raise_for_status()
        _wait(lambda: httpx.get(f"{url}/state").json()["t"] > 0.2, 120, "some flight")
        os.killpg(proc.pid, signal.SIGTERM)  # systemd's KillMode=control-group, docker stop
        out, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    print(out)
    assert proc.returncode == 0, out
    saved = list((tmp_path / "session").glob("recording-*.parquet"))
    assert len(saved) == 1 and "saved to" in out
    import pyarrow.parquet as pq

    assert pq.read_table(saved[0]).num_rows > 100
    leftovers = [p.name for p in (tmp_path / "session").iterdir() if p != saved[0]]
    assert leftovers == []  # no checkpoint, no temporary file


def _can_mount_tmpfs() -> bool:
    if not shutil.which("unshare"):
        return False
    r = subprocess.run(["unshare", "--user", "--map-root-user", "--mount", "sh", "-c",
                        "d=$(mktemp -d) && mount -t tmpfs -o size=1m tmpfs $d"],
                       capture_output=True)
    return r.returncode == 0


def test_f10_a_full_data_directory_fails_clearly_and_writes_nothing_half(tmp_path):
    """A 48 MiB tmpfs as the data directory (in a mount namespace of its own, so no root
    is needed where user namespaces are allowed), filled while the session runs; then
    SIGTERM."""
    if not _can_mount_tmpfs():
        pytest.skip("no mount namespace here (unshare --user --mount): cannot make a small "
                    "filesystem to fill")
    fd, ctl = tmp_path / "fd", tmp_path / "ctl"
    fd.mkdir()
    ctl.mkdir()
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    serve = " ".join(_served(fd, port))
    script = textwrap.dedent(f"""
        mount -t tmpfs -o size=48m tmpfs {fd} || exit 90
        {serve} > {ctl}/log 2>&1 &
        echo $! > {ctl}/pid
        while [ ! -e {ctl}/fill ]; do sleep 0.1; done
        dd if=/dev/zero of={fd}/filler bs=1M > /dev/null 2>&1
        touch {ctl}/filled
        wait $(cat {ctl}/pid); rc=$?
        find {fd} -type f ! -name filler -printf '%P %s\\n' > {ctl}/files
        exit $rc
    """)
    wrapper = subprocess.Popen(["unshare", "--user", "--map-root-user", "--mount", "sh",
                                "-c", script])
    try:
        _wait(lambda: (ctl / "pid").exists(), 30, "the server to start")
        server = int((ctl / "pid").read_text())

        class Proc:  # the server, as _up polls it
            stdout = None
            returncode = None

            def poll(self):
                return None if os.path.exists(f"/proc/{server}") else 1
        _up(url, Proc())
        httpx.post(f"{url}/sim/start").raise_for_status()
        _wait(lambda: httpx.get(f"{url}/state").json()["t"] > 0.2, 120, "some flight")
        (ctl / "fill").touch()
        _wait(lambda: (ctl / "filled").exists(), 60, "the disk to fill")
        os.kill(server, signal.SIGTERM)
        code = wrapper.wait(120)
    finally:
        if wrapper.poll() is None:
            wrapper.kill()
    log = (ctl / "log").read_text()
    files = (ctl / "files").read_text().split("\n")
    print(log, files, sep="\n")
    assert code == 1, log  # the server's exit status, through the wrapper
    assert "could not be saved" in log and "No space left on device" in log
    assert not any(f.startswith("session/recording-") for f in files)
    assert not any(".part" in f for f in files)  # nothing half-written left behind
