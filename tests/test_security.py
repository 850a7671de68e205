"""The 2026-12 security review's findings of the API edge (SECURITY.md, F1–F24 but the
session half), each replayed against a live `flycore serve` on loopback, asserting the
safe answer. The critical ones first: F1 (files of the client's choosing) and F2 (code
of the client's choosing)."""

import gzip
import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest
from live_server import Server

PROBE = "flycore_probe_module"  # a module in the server's working directory (sys.path[0])
TOKEN = "a-long-enough-token-for-tests"
METRIC = {"drift": {"kind": "max_deviation", "signal": "z"}}


@pytest.fixture(scope="module")
def cwd(tmp_path_factory):
    """The server's working directory, holding a module that leaves a mark if imported:
    `python -m flycore serve` puts it first on sys.path, as the review's F2 needs."""
    folder = tmp_path_factory.mktemp("cwd")
    (folder / f"{PROBE}.py").write_text(
        "import pathlib\n"
        f"pathlib.Path({str(folder / 'IMPORTED')!r}).write_text('ran in the server')\n"
        "def f(run):\n    return 0.0\n")
    return folder


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    return tmp_path_factory.mktemp("served").resolve()


@pytest.fixture(scope="module")
def server(data, cwd):
    s = Server(data, "hover", cwd=cwd)
    yield s
    if s.proc.poll() is None:
        s.proc.kill()


@pytest.fixture(scope="module")
def guarded(tmp_path_factory):
    """A token server that also answers to a reverse proxy's name, with a free-space
    floor above any disk's (so every write is refused with 507)."""
    data = tmp_path_factory.mktemp("guarded")
    s = Server(data, "hover", "--allowed-host", "proxy.example", "--min-free", "1e12",
               env={"FLYCORE_TOKEN": TOKEN}, headers=auth())
    del s.api.headers["Authorization"]  # each test says what it sends
    yield s
    if s.proc.poll() is None:
        s.proc.kill()


def auth(extra: dict | None = None) -> dict:
    return {"Authorization": f"Bearer {TOKEN}", **(extra or {})}


def assert_refused(r: httpx.Response, status: int, field: str | None = None) -> dict:
    assert r.status_code == status, (r.status_code, r.text)
    body = r.json()
    if field is not None:
        assert body["field"] == field, body
    return body


# --- F1: the path guard --------------------------------------------------------------

def test_f1_a_table_removed_by_an_override_is_still_never_read(server):
    api = server.api
    for endpoint, overrides in (("/scenario", {"kinematics": None}),
                                ("/runs", {"kinematics.table": None}),
                                ("/scenario", {"kinematics.table": "x.csv"})):
        r = api.post(endpoint, json={"scenario": {"kinematics": {"table": "/etc/passwd"}},
                                     "overrides": overrides})
        body = assert_refused(r, 422, "kinematics.table")
        assert "root:" not in body["detail"] and "daemon" not in body["detail"]
        assert "may only name files uploaded" in body["detail"]


def test_f1_no_existence_oracle_outside_the_uploads(server):
    answers = set()
    for path in ("/etc/passwd", "/root/.ssh/id_ed25519", "/no/such/file.csv"):
        r = server.api.post("/runs", json={"scenario": {"kinematics": {"table": path}},
                                           "overrides": {"kinematics.table": None}})
        answers.add(assert_refused(r, 422, "kinematics.table")["detail"])
    assert len(answers) == 1, answers  # the same words whether the file exists or not


def test_f1_devices_fifos_symlinks_out_and_oversized_files_are_refused(server, data):
    files = data / "files"
    files.mkdir(exist_ok=True)
    os.mkfifo(files / "fifo.csv")
    (files / "out.csv").symlink_to("/etc/passwd")
    with open(files / "huge.csv", "wb") as f:  # sparse: 11 MiB of nothing
        f.truncate(11 * 1024 * 1024)
    cases = {"/dev/zero": "may only name files uploaded", str(files / "fifo.csv"):
             "not a regular file", str(files / "out.csv"): "may only name files uploaded",
             str(files / "huge.csv"): "at most", "x\u0000y": "may only name files uploaded",
             str(files): "not a regular file"}
    for path, words in cases.items():
        for field, doc in (("kinematics.table", {"kinematics": {"table": path}}),
                           ("body_motion.table", {"body_motion": {"kind": "trajectory",
                                                                  "table": path}}),
                           ("morphology.body_mesh", {"morphology": {"body_mesh": path}})):
            r = server.api.post("/scenario", json={"scenario": doc}, timeout=30)
            body = assert_refused(r, 422, field)
            assert words in body["detail"], (path, body)
    assert server.api.get("/health").status_code == 200


def test_f1_the_same_guard_covers_sweeps_and_wing_meshes(server):
    r = server.api.post("/scenario", json={"preset": "hover", "overrides": {
        "morphology.wings.0.mesh": "/etc/passwd"}})
    assert_refused(r, 422, "morphology.wings.0.mesh")
    axis = [{"name": "g", "field": "controller.angular_rate.gain_p", "values": [1, 2]}]
    for sweep in ({"base": {"kinematics": {"table": "/etc/passwd"}}, "axes": axis},
                  {"base": "hover", "set": {"kinematics.table": "/etc/passwd"}, "axes": axis}):
        r = server.api.post("/sweeps", json={"metrics": METRIC, **sweep})
        body = assert_refused(r, 422, "kinematics.table")
        assert "root:" not in body["detail"]


def test_f1_every_file_field_of_the_schema_is_guarded():
    """The guard checks keys by name (server/intake.py FILE_KEYS): every field the
    scenario reports as naming a file ends in one of them."""
    from flycore import scenario as scn
    from flycore_server.intake import FILE_KEYS

    fields = {"kinematics.table", "body_motion.table", "morphology.body_mesh",
              "morphology.wings.0.mesh"}
    named = scn.Scenario.files(scn.validate({
        "morphology": {"body_mesh": "b.stl", "wings": [{"name": "l", "side": 1,
                                                        "mesh": "w.stl"}]}}))
    assert set(named) <= fields
    assert all(f.rsplit(".", 1)[-1] in FILE_KEYS for f in fields)


# --- F2: no module a request names is imported --------------------------------------

def test_f2_a_sweep_never_imports_the_module_its_metric_names(server, cwd):
    for kind in (f"{PROBE}:f", "this:x", "antigravity:x", "venv.__main__:x"):
        r = server.api.post("/sweeps", json={"base": "hover", "axes": [
            {"name": "a", "values": [1]}], "metrics": {"m": {"kind": kind}}})
        assert_refused(r, 422, "metrics.m.kind")
    assert not (cwd / "IMPORTED").exists()
    assert not (cwd / "serve").exists()  # venv's CLI never ran


def test_f2_uploads_are_never_importable_code(server, data):
    for name in ("evil.py", "evil.pyc", "evil.pth", "evil.so", "evil", "bomb.zip"):
        r = server.api.put(f"/files/{name}", content=b"print('x')\n")
        assert_refused(r, 422, "name")
        assert not (data / "files" / name).exists()


# --- F4, F20: Host and Origin --------------------------------------------------------

def test_f4_a_foreign_host_is_refused_even_with_a_matching_origin(server):
    port = server.port
    foreign = {"Host": f"attacker.example:{port}", "Origin": f"http://attacker.example:{port}"}
    assert_refused(server.api.post("/sim/pause", headers=foreign), 421)
    assert_refused(server.api.get("/recording", headers={"Host": f"attacker.example:{port}"}),
                   421)
    assert_refused(server.api.get("/state", headers={"Host": "localhost:1"}), 421)
    for host in (f"127.0.0.1:{port}", f"localhost:{port}", f"LOCALHOST:{port}"):
        assert server.api.get("/state", headers={"Host": host}).status_code == 200, host


def test_f4_names_given_for_a_reverse_proxy_are_answered(guarded):
    r = guarded.api.get("/state", headers=auth({"Host": "proxy.example"}))
    assert r.status_code == 200
    r = guarded.api.get("/state", headers=auth({"Host": "other.example"}))
    assert_refused(r, 421)


def test_f20_an_opaque_origin_may_read_but_not_write(server):
    assert_refused(server.api.post("/sim/reset", headers={"Origin": "null"}), 403)
    assert_refused(server.api.put("/sim/speed", json={"speed": 1},
                                  headers={"Origin": "null"}), 403)
    assert server.api.get("/state", headers={"Origin": "null"}).status_code == 200
    assert_refused(server.api.post("/sim/reset", headers={"Origin": "http://evil.example"}),
                   403)


# --- F5: no descriptor or disk leak on downloads ---------------------------------------

def _fds(pid: int) -> list[str]:
    out = []
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            out.append(os.readlink(f"/proc/{pid}/fd/{fd}"))
        except OSError:
            pass
    return out


def test_f5_downloads_leave_no_open_descriptors_or_deleted_files(server, data):
    api = server.api
    api.post("/sim/advance", json={"duration": 0.02})
    before = len(_fds(server.proc.pid))
    for k in range(40):
        assert api.get("/recording", params={"format": ("csv", "parquet")[k % 2]}
                       ).status_code == 200
    time.sleep(0.5)  # the background unlink after the last response
    fds = _fds(server.proc.pid)
    print(f"{before} descriptors before 40 downloads, {len(fds)} after")
    assert len(fds) < before + 10
    assert not [f for f in fds if "(deleted)" in f and "/tmp/" in f]
    assert list((data / "tmp").iterdir()) == []


# --- F6: decompression bombs ------------------------------------------------------------

def test_f6_a_gzip_bomb_is_refused_without_expanding_it(server, data):
    bomb = gzip.compress(b"\n" * (80 * 1024 * 1024), compresslevel=9)  # 80 MiB in ~80 kB
    assert len(bomb) < 1024 * 1024
    r = server.api.put("/files/bomb.csv.gz", content=bomb)
    assert r.status_code == 201, r.text
    r = server.api.post("/scenario", json={"scenario": {"body_motion": {
        "kind": "trajectory", "table": r.json()["path"]}}})
    body = assert_refused(r, 422, "body_motion.table")
    assert "bytes of text" in body["detail"]
    rss_kb = int(Path(f"/proc/{server.proc.pid}/statm").read_text().split()[1]) * 4
    print(f"API resident set after the bomb: {rss_kb / 1024:.0f} MiB")


def test_f6_a_mesh_is_a_plain_mesh_file(server):
    r = server.api.put("/files/mesh.csv", content=b"1,2,3\n")
    assert r.status_code == 201
    r = server.api.post("/scenario", json={"scenario": {"morphology": {
        "body_mesh": r.json()["path"]}}})
    assert "no archives" in assert_refused(r, 422, "morphology.body_mesh")["detail"]


# --- F7: sweeps bounded before any work -------------------------------------------------

def test_f7_a_huge_sweep_is_refused_before_it_is_planned(server):
    values = list(range(1000))
    r = server.api.post("/sweeps", json={"base": "hover", "metrics": METRIC, "axes": [
        {"name": n, "values": values} for n in "abc"]}, timeout=30)
    assert "1000000000 points" in assert_refused(r, 422, "axes")["detail"]


@pytest.mark.parametrize("expression", ["7**10**8", "9**9**9", "'x'*10**10", "[0]*10**9",
                                        "1/0", "sqrt(-1)", "exp(1000)", "a+'x'", "(" * 500])
def test_f7_derived_expressions_are_bounded(server, expression):
    r = server.api.post("/sweeps", json={"base": "hover", "metrics": METRIC,
                                         "axes": [{"name": "a", "values": [1]}],
                                         "derived": {"duration": expression}}, timeout=30)
    assert r.status_code == 422, r.text
    assert server.api.get("/health", timeout=10).status_code == 200


def test_f24_an_axis_may_not_overwrite_a_results_column(server):
    r = server.api.post("/sweeps", json={"base": "hover", "metrics": METRIC,
                                         "axes": [{"name": "status", "values": [1]}]})
    assert r.status_code == 422 and "results table" in r.text


# --- F13, F23: quotas, deletion, uploads -------------------------------------------------

def test_f23_uploads_never_overwrite_and_never_follow_a_symlink(server, data, tmp_path):
    api = server.api
    assert api.put("/files/once.csv", content=b"1\n").status_code == 201
    assert_refused(api.put("/files/once.csv", content=b"2\n"), 409, "name")
    assert (data / "files" / "once.csv").read_bytes() == b"1\n"
    target = tmp_path / "target.csv"
    target.write_bytes(b"keep")
    (data / "files" / "planted.csv").symlink_to(target)
    assert_refused(api.put("/files/planted.csv", content=b"overwritten"), 409, "name")
    assert target.read_bytes() == b"keep"
    assert "planted.csv" not in [f["name"] for f in api.get("/files").json()]


def test_f13_uploads_runs_and_sweeps_can_be_deleted(server, data):
    api = server.api
    assert api.put("/files/gone.csv", content=b"1\n").status_code == 201
    assert api.delete("/files/gone.csv").status_code == 204
    assert not (data / "files" / "gone.csv").exists()
    assert_refused(api.delete("/files/gone.csv"), 404, "name")
    run = api.post("/runs", json={"preset": "hover", "duration": 0.01}).json()
    r = api.delete(f"/runs/{run['id']}", params={"remove": True})
    assert r.status_code == 200
    assert api.get(f"/runs/{run['id']}").status_code == 404
    assert not (data / "runs" / run["id"]).exists()
    sweep = api.post("/sweeps", json={"base": {"name": "s", "tethered": True,
                                               "duration": 0.005},
                                      "axes": [{"name": "a", "values": [1]}],
                                      "metrics": METRIC}).json()
    # Known on disk from the start (F24), so a restart can report it.
    assert (data / "sweeps" / sweep["id"] / "status.json").exists()
    assert api.delete(f"/sweeps/{sweep['id']}").status_code == 204
    assert api.get(f"/sweeps/{sweep['id']}").status_code == 404


def test_f13_a_full_disk_is_507_before_anything_is_written(guarded):
    api = guarded.api
    assert_refused(api.put("/files/a.csv", content=b"1\n", headers=auth()), 507)
    assert_refused(api.post("/runs", json={"preset": "hover", "duration": 0.01},
                            headers=auth()), 507)
    assert_refused(api.get("/recording", headers=auth()), 507)


def test_f17_the_sweep_scheduler_refuses_clients_without_its_certificate(server):
    api = server.api
    sweep = api.post("/sweeps", json={"base": {"name": "s", "tethered": True,
                                               "duration": 0.005},
                                      "axes": [{"name": "a", "values": [1, 2]}],
                                      "metrics": METRIC}).json()
    end = time.time() + 300
    while api.get(f"/sweeps/{sweep['id']}").json()["status"] == "running":
        assert time.time() < end
        time.sleep(0.5)
    assert api.get(f"/sweeps/{sweep['id']}").json()["status"] == "done"
    ports = _listening_ports(server.proc.pid) - {server.port}
    assert ports  # the scheduler (and its dashboard) listen in the server process
    # As the review's local user would: a Dask client without the cluster's certificate,
    # in a process of its own (a refused TLS handshake may hang rather than fail).
    probe = ("import sys\nfrom distributed import Client\n"
             "with Client(sys.argv[1], timeout=3) as c:\n"
             "    print('RAN', c.run_on_scheduler(lambda: 1))\n")
    for port in ports:
        for scheme in ("tcp", "tls"):
            try:
                out = subprocess.run([sys.executable, "-c", probe,
                                      f"{scheme}://127.0.0.1:{port}"],
                                     capture_output=True, text=True, timeout=30).stdout
            except subprocess.TimeoutExpired:
                out = ""
            assert "RAN" not in out, (scheme, port)


def _listening_ports(pid: int) -> set[int]:
    inodes = {f.removeprefix("socket:[").rstrip("]") for f in _fds(pid)
              if f.startswith("socket:")}
    ports = set()
    for table in ("tcp", "tcp6"):
        for line in Path(f"/proc/{pid}/net/{table}").read_text().splitlines()[1:]:
            cols = line.split()
            if cols[3] == "0A" and cols[9] in inodes:  # LISTEN, one of its sockets
                ports.add(int(cols[1].rsplit(":", 1)[1], 16))
    return ports


# --- F14, F19, F22: bounded names, no 500s, documented bounds that hold -------------------

def test_f14_a_long_name_is_refused_and_the_state_stays_readable(server):
    r = server.api.post("/scenario", json={"scenario": {"name": "A" * 70000,
                                                        "tethered": True}})
    assert_refused(r, 422, "name")
    r = server.api.post("/scenario", json={"preset": "hover", "overrides": {
        "morphology.wings.0.name": "é" * 70000}})
    assert_refused(r, 422, "morphology.wings.0.name")
    assert server.api.get("/state").status_code == 200


def test_f19_the_review_s_500s_are_4xx(server):
    api = server.api
    r = api.post("/scenario", json={"scenario": {"scene": {
        "factory": "drum", "options": {"pattern": "checker", "n_stripes": 0}}}})
    assert r.status_code == 422, r.text
    deep = v = {}
    for _ in range(600):
        v["a"] = {}
        v = v["a"]
    assert api.patch("/gains", json=deep).status_code == 422
    assert api.post("/scenario", json={"scenario": deep}).status_code == 422
    assert api.get("/health").status_code == 200


def test_f22_a_run_may_not_simulate_past_the_documented_600_s(server):
    r = server.api.post("/runs", json={"preset": "hover", "overrides": {
        "duration": 3600, "dt": 1e-4, "record.interval": 2e-3}})
    assert_refused(r, 422, "duration")
    r = server.api.post("/runs", json={"preset": "hover", "duration": 600, "overrides": {
        "sensors.vision": True, "scene": {"factory": "drum"}, "vision.rate": 20000,
        "vision.face_size": 512}})
    assert r.status_code == 422 and r.json()["field"] in ("duration", "vision.rate"), r.text


# --- F15: slow clients and many streams ----------------------------------------------------

def test_f15_a_request_whose_headers_never_finish_is_dropped(server):
    with socket.create_connection(("127.0.0.1", server.port), timeout=60) as s:
        s.sendall(b"GET /health HTTP/1.1\r\nHost: 127.0.0.1\r\n")
        assert s.recv(1024) == b""  # closed by the server (HEADER_TIMEOUT), not by us


def test_f15_the_state_stream_has_a_client_cap(server):
    from flycore_server.schemas import MAX_STREAMS

    held, stop = [], threading.Event()
    for _ in range(MAX_STREAMS):
        s = socket.create_connection(("127.0.0.1", server.port), timeout=30)
        s.sendall(f"GET /state/stream?rate=1 HTTP/1.1\r\nHost: 127.0.0.1:{server.port}"
                  "\r\n\r\n".encode())
        assert s.recv(64).startswith(b"HTTP/1.1 200")
        held.append(s)
    try:
        r = server.api.get("/state/stream", params={"rate": 1, "duration": 1})
        assert_refused(r, 429)
    finally:
        stop.set()
        for s in held:
            s.close()
    end = time.time() + 60  # the streams notice their clients left within a second
    while server.api.get("/state/stream", params={"rate": 1, "duration": 0.5}
                         ).status_code != 200:
        assert time.time() < end
        time.sleep(0.5)


# --- F21: token hygiene ----------------------------------------------------------------------

def test_f21_the_token_is_read_from_a_url_only_at_the_login(guarded):
    api = guarded.api
    assert_refused(api.post(f"/sim/reset?token={TOKEN}"), 401)
    assert_refused(api.get(f"/state?token={TOKEN}"), 401)
    login = api.get(f"/?token={TOKEN}", follow_redirects=False)
    assert login.status_code == 303 and login.headers["location"] == "/"
    cookie = login.headers["set-cookie"]
    assert TOKEN not in cookie and "HttpOnly" in cookie and "Max-Age" in cookie
    assert api.get("/state").status_code == 200  # the session cookie lets the browser in
    api.cookies.clear()


def test_f21_wrong_tokens_are_rate_limited_and_odd_ones_are_401(guarded):
    api = guarded.api
    for bad in ("Bearer \u00e9", "Bearer " + "x" * 5000):
        r = api.get("/health", headers={"Authorization": bad.encode("utf-8")})
        assert r.status_code == 401
    statuses = [api.get("/health", headers={"Authorization": "Bearer wrong"}).status_code
                for _ in range(70)]
    assert set(statuses[:50]) == {401} and statuses[-1] == 429
    assert api.get("/health", headers=auth()).status_code == 200  # the token still works


def test_f21_a_short_token_stops_the_server_at_start(tmp_path):
    out = subprocess.run([sys.executable, "-m", "flycore", "serve", "hover", "--no-viewer",
                          "--data-dir", str(tmp_path)], capture_output=True, text=True,
                         env={**os.environ, "FLYCORE_TOKEN": "short"}, timeout=120)
    assert out.returncode == 2 and "at least 16" in out.stderr


# --- the end: nothing imported printed anything ----------------------------------------------

def test_f2_nothing_a_request_named_ran_in_the_server(server, cwd):
    code, out = server.stop()
    assert code == 0, out
    assert "Beautiful is better than ugly" not in out  # `this` was never imported
    assert not (cwd / "IMPORTED").exists()
    print(json.dumps({"exit": code, "output_lines": len(out.splitlines())}))
