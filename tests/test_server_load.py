"""Load on a live `flycore serve` (loopback only, bounded in time and requests): 10 API
clients polling /state at 20 Hz, 2 SSE subscribers and a client that stops reading its
stream — every request succeeds and every subscriber is served. The session's real-time
factor loaded against unloaded is printed here and measured by the benchmark
(`python -m flycore.benchmarks.load`), not asserted: it is a speed on a shared machine."""

import statistics
import threading
import time

import httpx
import pytest
from live_server import Server

POLLERS, POLL_HZ, SSE_CLIENTS, LOADED_S = 10, 20, 2, 5.0


def session_rtf(api: httpx.Client, seconds: float) -> float:
    t0, w0 = api.get("/state").json()["t"], time.perf_counter()
    time.sleep(seconds)
    t1, w1 = api.get("/state").json()["t"], time.perf_counter()
    return (t1 - t0) / (w1 - w0)


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    s = Server(tmp_path_factory.mktemp("load"), "hover")
    yield s
    s.stop()


def test_the_session_keeps_its_pace_under_load(server):
    api = server.api
    api.put("/sim/speed", json={"speed": "max"})
    api.post("/sim/start")
    time.sleep(1.0)
    unloaded = session_rtf(api, 3.0)
    stop = threading.Event()
    latencies: list[float] = []
    failures: list[str] = []
    events = [0] * SSE_CLIENTS

    def poll():
        with httpx.Client(base_url=server.url, timeout=10) as c:
            while not stop.is_set():
                w = time.perf_counter()
                try:
                    r = c.get("/state")
                    if r.status_code != 200:
                        failures.append(f"/state {r.status_code}")
                except httpx.HTTPError as err:
                    failures.append(repr(err))
                latencies.append(1e3 * (time.perf_counter() - w))
                time.sleep(max(0.0, 1 / POLL_HZ - (time.perf_counter() - w)))

    def subscribe(k):
        with httpx.Client(base_url=server.url, timeout=10) as c, c.stream(
                "GET", "/state/stream", params={"rate": 20, "duration": LOADED_S}) as r:
            for line in r.iter_lines():
                if line.startswith("data: "):
                    events[k] += 1

    stalled = httpx.Client(base_url=server.url, timeout=30)
    stuck = stalled.stream("GET", "/state/stream", params={"rate": 100})
    stuck.__enter__()  # opened and never read: the server must not wait for it
    threads = [threading.Thread(target=poll) for _ in range(POLLERS)]
    threads += [threading.Thread(target=subscribe, args=(k,)) for k in range(SSE_CLIENTS)]
    for t in threads:
        t.start()
    time.sleep(0.5)
    loaded = session_rtf(api, LOADED_S - 1.0)
    stop.set()
    for t in threads:
        t.join(30)
    stuck.__exit__(None, None, None)
    stalled.close()
    api.post("/sim/pause")
    q = statistics.quantiles(latencies, n=100)
    print(f"{len(latencies)} requests, {len(failures)} failures, /state p50 {q[49]:.1f} ms, "
          f"p99 {q[98]:.1f} ms; SSE events {events}; real-time factor {unloaded:.2f} "
          f"unloaded, {loaded:.2f} loaded ({loaded / unloaded:.0%})")
    assert not failures, failures[:5]
    assert len(latencies) > 0.8 * POLLERS * POLL_HZ * (LOADED_S - 1.0)
    assert all(e >= 0.8 * 20 * (LOADED_S - 1.0) for e in events)
    assert loaded > 0  # the session kept running under the load
