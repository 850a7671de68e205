"""Access to the server (server/access.py): the token off loopback, same-origin writes,
bounded bodies, uploads as the only files a scenario may name, bounded runs."""

import pytest
from fastapi.testclient import TestClient

from flycore_server.access import MAX_BODY, is_loopback, token_for
from flycore_server.api import create_app
from flycore_server.runs import RunManager
from flycore_server.session import Session

TOKEN = "s3cret-token"


@pytest.fixture(scope="module")
def parts(tmp_path_factory):
    data = tmp_path_factory.mktemp("data")
    session = Session(data, window=10.0)
    runs = RunManager(data / "runs", workers=0)  # nothing needs to run here
    session.command("load", document={"name": "still", "tethered": True}, preset=None)
    yield session, runs, data
    runs.close()
    session.close()


def test_loopback_needs_no_token_and_any_other_address_gets_one():
    assert is_loopback("127.0.0.1") and is_loopback("localhost") and is_loopback("::1")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.0.2.1")
    assert token_for("127.0.0.1", None) is None
    assert len(token_for("0.0.0.0", None)) >= 32
    assert token_for("0.0.0.0", "a-given-token-16") == "a-given-token-16"
    with pytest.raises(ValueError, match="at least 16"):
        token_for("0.0.0.0", "short")


def test_without_the_token_every_endpoint_is_refused(parts):
    session, runs, data = parts
    client = TestClient(create_app(session, runs, data, token=TOKEN))
    paths = TestClient(create_app(session, runs, data)).get("/openapi.json").json()["paths"]
    checked = 0
    for path, methods in paths.items():
        url = path.replace("{name}", "hover").replace("{run_id}", "x").replace("{gust_id}", "1")
        for method in methods:
            for headers in ({}, {"Authorization": "Bearer wrong"}):
                r = client.request(method.upper(), url, headers=headers)
                assert r.status_code == 401, (method, url, r.status_code)
                checked += 1
    assert client.get("/").status_code == 401 and client.get("/openapi.json").status_code == 401
    print(f"{checked} refused requests over {len(paths)} paths")
    ok = client.get("/state", headers={"Authorization": f"Bearer {TOKEN}"})
    assert ok.status_code == 200


def test_the_login_link_sets_a_cookie_for_the_browser(parts):
    session, runs, data = parts
    client = TestClient(create_app(session, runs, data, token=TOKEN))
    r = client.get(f"/?token={TOKEN}", follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == "/"
    assert "HttpOnly" in r.headers["set-cookie"]
    assert TOKEN not in r.headers["set-cookie"]  # a session value, not the token
    assert client.get("/health").status_code == 200  # the cookie now lets it in


def test_writes_from_another_origin_are_refused(parts):
    session, runs, data = parts
    client = TestClient(create_app(session, runs, data))
    r = client.post("/sim/pause", headers={"Origin": "http://evil.example"})
    assert r.status_code == 403 and "cross-origin" in r.json()["detail"]
    assert client.post("/sim/pause", headers={"Origin": "http://testserver"}).status_code == 200


def test_bodies_over_the_limit_are_refused(parts):
    session, runs, data = parts
    client = TestClient(create_app(session, runs, data))
    big = b"x" * (MAX_BODY + 1)
    r = client.post("/scenario", content=big, headers={"content-type": "application/json"})
    assert r.status_code == 413

    def chunks():  # no Content-Length: the stream is cut at the limit
        for _ in range(MAX_BODY // (1 << 20) + 1):
            yield b"y" * (1 << 20)
    assert client.put("/files/big.txt", content=chunks()).status_code == 413
    assert not (data / "files" / "big.txt").exists()


def test_uploads_are_the_only_files_a_scenario_may_name(parts):
    session, runs, data = parts
    client = TestClient(create_app(session, runs, data))
    up = client.put("/files/body.stl", content=b"solid empty\nendsolid empty\n")
    assert up.status_code == 201
    assert client.get("/files").json()[0]["name"] == "body.stl"
    for bad in ("..", ".hidden", "a/b", "x" * 101):
        assert client.put(f"/files/{bad}", content=b"1").status_code in (404, 422), bad
    r = client.post("/scenario", json={"scenario": {"morphology": {"body_mesh": "/etc/hosts"}}})
    assert r.status_code == 422 and r.json()["field"] == "morphology.body_mesh"
    r = client.post("/scenario", json={"scenario": {"morphology": {
        "body_mesh": up.json()["path"]}}})
    # The path is allowed; the empty mesh itself is what is refused, with the reason.
    assert r.status_code == 422 and "watertight" in r.json()["detail"], r.json()


def test_runs_are_bounded_in_steps_and_rows(parts):
    session, runs, data = parts
    client = TestClient(create_app(session, runs, data))
    r = client.post("/runs", json={"preset": "hover", "duration": 600,
                                   "overrides": {"record.interval": 1e-5}})
    assert r.status_code == 422 and r.json()["field"] == "record.interval"
    r = client.post("/runs", json={"preset": "hover", "duration": 600,
                                   "overrides": {"dt": 1e-6, "halteres.rate": 1e5,
                                                 "controller.rate": 1e4}})
    assert r.status_code == 422 and r.json()["field"] in ("duration", "dt"), r.json()


@pytest.fixture(scope="module")
def echo_port():
    """A websocket server on loopback standing in for viser: echoes every message and
    takes the first subprotocol offered."""
    import asyncio
    import threading

    import websockets.asyncio.server as wss
    from live_server import free_port

    port, ready, loop = free_port(), threading.Event(), asyncio.new_event_loop()
    stop = asyncio.Event()

    async def echo(ws):
        async for message in ws:
            await ws.send(message)

    async def main():
        async with wss.serve(echo, "127.0.0.1", port,
                             select_subprotocol=lambda _, offered: offered[0]):
            ready.set()
            await stop.wait()

    thread = threading.Thread(target=lambda: loop.run_until_complete(main()), daemon=True)
    thread.start()
    assert ready.wait(10)
    yield port
    loop.call_soon_threadsafe(stop.set)
    thread.join(10)
    loop.close()


def test_the_viewer_relay_needs_the_token_and_carries_both_directions(parts, echo_port):
    from starlette.websockets import WebSocketDisconnect

    session, runs, data = parts
    app = create_app(session, runs, data, token=TOKEN)
    app.state.viewer_port, app.state.viewer_direct = echo_port, False
    client = TestClient(app)
    for headers in ({}, {"Authorization": "Bearer wrong"}):
        with pytest.raises(WebSocketDisconnect) as refused:
            with client.websocket_connect("/viewer", headers=headers):
                pass
        assert refused.value.code == 4401
        assert client.get("/viewer/", headers=headers).status_code == 401
    auth = {"Authorization": f"Bearer {TOKEN}"}
    assert client.get("/viewer", headers=auth).json() == {"port": None, "path": "/viewer/"}
    page = client.get("/viewer/", headers=auth)
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    with client.websocket_connect("/viewer", headers=auth, subprotocols=["viser-v9"]) as ws:
        assert ws.accepted_subprotocol == "viser-v9"
        ws.send_bytes(b"\x00\x01pose")
        assert ws.receive_bytes() == b"\x00\x01pose"
        ws.send_text("hello")
        assert ws.receive_text() == "hello"


def test_without_a_viewer_the_relay_says_so(parts):
    from starlette.websockets import WebSocketDisconnect

    session, runs, data = parts
    client = TestClient(create_app(session, runs, data))
    assert client.get("/viewer").json() == {"port": None, "path": None}
    assert "without the 3-D viewer" in client.get("/viewer/").json()["detail"]
    with pytest.raises(WebSocketDisconnect) as closed:
        with client.websocket_connect("/viewer") as ws:
            ws.receive_bytes()
    assert closed.value.code == 1013


def test_a_sweep_may_not_make_the_server_read_a_table_of_its_choosing(parts, tmp_path):
    """The path guard runs before validation reads a table: in the base, in `set` and as
    an axis value, a path outside the uploads is a 422 naming the field (nothing read)."""
    from flycore_server.sweeps import SweepManager

    session, runs, data = parts
    sweeps = SweepManager(tmp_path / "sweeps", workers=1)  # Dask starts only on a run
    client = TestClient(create_app(session, runs, data, sweeps=sweeps))
    metrics = {"drift": {"kind": "max_deviation", "signal": "y"}}
    axis = [{"name": "gain", "field": "controller.angular_rate.gain_p", "values": [1, 2]}]
    for sweep in (
        {"base": {"kinematics": {"table": "/etc/passwd"}}, "axes": axis},
        {"base": "hover", "set": {"kinematics.table": "/etc/passwd"}, "axes": axis},
        {"base": "hover", "axes": [{"name": "t", "field": "kinematics.table",
                                    "values": ["/etc/passwd", "/etc/hostname"]}]},
    ):
        r = client.post("/sweeps", json={"name": "probe", "metrics": metrics, **sweep})
        assert r.status_code == 422, r.json()
        assert r.json()["field"] == "kinematics.table", r.json()
        assert "root:" not in r.json()["detail"]
    sweeps.close()


def test_heavy_downloads_take_one_of_two_slots_and_a_third_is_429(parts, monkeypatch):
    """CSV conversions, exports and videos are made MAX_HEAVY at a time (F12): with both
    slots held by conversions that wait, a third download is refused at once."""
    import threading

    from flycore_server import api as api_module
    from flycore_server.schemas import MAX_HEAVY

    session, runs, data = parts
    client = TestClient(create_app(session, runs, data))
    entered, release = threading.Semaphore(0), threading.Event()
    real = api_module.parquet_to_csv

    def waiting(parquet, csv):
        entered.release()
        assert release.wait(60)
        real(parquet, csv)
    monkeypatch.setattr(api_module, "parquet_to_csv", waiting)
    results = []
    threads = [threading.Thread(target=lambda: results.append(
        client.get("/recording", params={"format": "csv"}).status_code))
        for _ in range(MAX_HEAVY)]
    for t in threads:
        t.start()
    for _ in range(MAX_HEAVY):
        assert entered.acquire(timeout=60)
    r = client.get("/recording", params={"format": "csv"})
    assert r.status_code == 429 and "retry" in r.json()["detail"]
    release.set()
    for t in threads:
        t.join(60)
    assert results == [200] * MAX_HEAVY
    assert client.get("/recording", params={"format": "csv"}).status_code == 200
    assert list((data / "tmp").iterdir()) == []
