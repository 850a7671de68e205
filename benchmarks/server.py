"""The server's cost (docs/benchmarks.md), against a real `flycore serve --no-viewer` on a
free loopback port:

(a) ``POST /sim/advance`` of 1 s of `hover` against the same advance headless in this
    process, interleaved, repeated: the ratio of real-time factors (target ≥ 0.95);
(b) ``GET /state`` latency (p50, p99) from one client while the session runs at `max`
    (target p99 ≤ 20 ms);
(c) the interactive session's real-time factor at `max` alone and with a headless run
    going in its worker process (two processes on two cores);
(d) slow motion: the real-time factor achieved at speed 0.05 over the one asked (the
    pacer's claim is ±2 %: never faster, slower only on a loaded machine).

    python -m flycore.benchmarks.server      (or `flycore bench --json`, key "server")
"""

from __future__ import annotations

import socket
import statistics
import subprocess
import sys
import tempfile
import time

import httpx

from flycore.scenario import load
from flycore.simulation import Simulation

from .stats import constant, shown, summarise


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start_server(data_dir: str) -> tuple[subprocess.Popen, httpx.Client]:
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "flycore", "serve", "hover", "--no-viewer",
                             "--port", str(port), "--data-dir", data_dir],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    api = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=300)
    end = time.time() + 120
    while time.time() < end:
        try:
            if api.get("/health").status_code == 200:
                return proc, api
        except httpx.TransportError:
            time.sleep(0.2)
    proc.kill()
    raise RuntimeError("flycore serve did not start")


def _session_rtf(api: httpx.Client, seconds: float) -> float:
    """Simulated over wall seconds of the running session, read from /state."""
    t0, w0 = api.get("/state").json()["t"], time.perf_counter()
    time.sleep(seconds)
    t1, w1 = api.get("/state").json()["t"], time.perf_counter()
    return (t1 - t0) / (w1 - w0)


def bench_server(repeats: int = 3, advance: float = 1.0, latency_requests: int = 500) -> dict:
    with tempfile.TemporaryDirectory() as data:
        proc, api = _start_server(data)
        try:
            headless = Simulation(load("hover"))
            headless.advance(0.01)
            api.post("/sim/advance", json={"duration": 0.01})
            served_rtf, local_rtf = [], []
            for _ in range(repeats):  # interleaved, so both see the same machine load
                api.post("/sim/reset")
                w = time.perf_counter()
                api.post("/sim/advance", json={"duration": advance}).raise_for_status()
                served_rtf.append(advance / (time.perf_counter() - w))
                w = time.perf_counter()
                headless.advance(advance)
                local_rtf.append(advance / (time.perf_counter() - w))
            ratios = [s / h for s, h in zip(served_rtf, local_rtf, strict=True)]

            api.post("/sim/reset")
            api.put("/sim/speed", json={"speed": "max"})
            api.post("/sim/start")
            time.sleep(0.5)
            latency = []
            for _ in range(latency_requests):
                w = time.perf_counter()
                api.get("/state").raise_for_status()
                latency.append(1e3 * (time.perf_counter() - w))
                time.sleep(0.005)
            latency.sort()
            alone = [_session_rtf(api, 2.0) for _ in range(repeats)]
            api.put("/sim/speed", json={"speed": SLOW})
            time.sleep(0.3)
            slow = [_session_rtf(api, 2.0) / SLOW for _ in range(repeats)]
            api.put("/sim/speed", json={"speed": "max"})
            run = api.post("/runs", json={"preset": "hover", "duration": 600}).json()
            while api.get(f"/runs/{run['id']}").json()["status"] != "running":
                time.sleep(0.1)
            time.sleep(2.0)  # the worker's imports and numba cache load
            beside = [_session_rtf(api, 2.0) for _ in range(repeats)]
            api.delete(f"/runs/{run['id']}")
            api.post("/sim/pause")
        finally:
            api.close()
            proc.terminate()
            proc.wait(60)
    q = statistics.quantiles(latency, n=100)
    u = UNITS
    return {
        "advance_served_rtf": summarise(served_rtf, u["advance_served_rtf"]),
        "advance_headless_rtf": summarise(local_rtf, u["advance_headless_rtf"]),
        "advance_ratio": summarise(ratios, u["advance_ratio"]),
        "state_latency_p50_ms": constant(q[49], u["state_latency_p50_ms"]),
        "state_latency_p99_ms": constant(q[98], u["state_latency_p99_ms"]),
        "state_requests": constant(len(latency), u["state_requests"]),
        "session_rtf_alone": summarise(alone, u["session_rtf_alone"]),
        "slow_motion_ratio": summarise(slow, u["slow_motion_ratio"]),
        "session_rtf_beside_run": summarise(beside, u["session_rtf_beside_run"]),
    }


UNITS = {"advance_served_rtf": "× real time", "advance_headless_rtf": "× real time",
         "advance_ratio": "served / headless", "state_latency_p50_ms": "ms",
         "state_latency_p99_ms": "ms", "state_requests": "count",
         "session_rtf_alone": "× real time", "session_rtf_beside_run": "× real time",
         "slow_motion_ratio": "achieved / asked at 0.05×"}
SLOW = 0.05  # × real time: the slow motion that shows a 200 Hz wingbeat beating (viewer)


if __name__ == "__main__":
    for key, value in bench_server().items():
        print(f"{key:26s} {shown(value)}")
