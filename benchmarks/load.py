"""Load on a live `flycore serve` (loopback only, bounded in time and requests): 10 API
clients polling /state at 20 Hz, 2 SSE subscribers at 20 Hz, one stream that is opened
and never read, and 3 viewer connections (websocket clients that receive viser's stream
without rendering it: benchmarks/viewer_client.py), while the session runs at `max`.
Prints requests, failures, /state latency, viewer messages and the session's real-time
factor loaded against unloaded (target ≥ 0.8), repeated: median and range. With
`--pin` (default on two or more cores) the session has CPU 0 and the server and the
clients share the rest, as when the clients are remote (benchmarks/cpus.py).

    python -m flycore.benchmarks.load [--seconds 8] [--repeats 3] [--no-pin] [--json]
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import threading
import time

import httpx

from flycore.benchmarks import cpus
from flycore.benchmarks.server import _free_port
from flycore.benchmarks.stats import constant, shown, summarise
from flycore.benchmarks.viewer_client import ViewerClient

POLLERS, POLL_HZ, SSE_CLIENTS, VIEWERS = 10, 20, 2, 3


def _session_rtf(api: httpx.Client, seconds: float) -> float:
    t0, w0 = api.get("/state").json()["t"], time.perf_counter()
    time.sleep(seconds)
    t1, w1 = api.get("/state").json()["t"], time.perf_counter()
    return (t1 - t0) / (w1 - w0)


def load(url: str, seconds: float = 5.0, viewer_url: str | None = None) -> dict:
    """Load the server at `url` for `seconds`, with VIEWERS viewer connections to the
    websocket `viewer_url` when given; its session must be running."""
    api = httpx.Client(base_url=url, timeout=30)
    unloaded = _session_rtf(api, 3.0)
    stop = threading.Event()
    latencies: list[float] = []
    failures: list[str] = []
    events = [0] * SSE_CLIENTS

    def poll():
        with httpx.Client(base_url=url, timeout=10) as c:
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
        try:
            with httpx.Client(base_url=url, timeout=10) as c, c.stream(
                    "GET", "/state/stream", params={"rate": 20, "duration": seconds}) as r:
                for line in r.iter_lines():
                    if line.startswith("data: "):
                        events[k] += 1
        except httpx.HTTPError as err:
            failures.append(repr(err))

    stalled = httpx.Client(base_url=url, timeout=30)
    stuck = stalled.stream("GET", "/state/stream", params={"rate": 100})
    stuck.__enter__()  # opened and never read: the server must not wait for it
    threads = [threading.Thread(target=poll) for _ in range(POLLERS)]
    threads += [threading.Thread(target=subscribe, args=(k,)) for k in range(SSE_CLIENTS)]
    viewers = [ViewerClient(viewer_url, stop) for _ in range(VIEWERS)] if viewer_url else []
    for t in threads + viewers:
        t.start()
    time.sleep(0.5)
    loaded = _session_rtf(api, seconds - 1.0)
    stop.set()
    for t in threads + viewers:
        t.join(30)
    failures += [f"viewer: {v.error}" for v in viewers if v.error]
    stuck.__exit__(None, None, None)
    stalled.close()
    api.close()
    q = statistics.quantiles(latencies, n=100)
    return {"requests": len(latencies), "failures": failures, "sse_events": events,
            "state_p50_ms": q[49], "state_p99_ms": q[98], "rtf_unloaded": unloaded,
            "rtf_loaded": loaded, "rtf_ratio": loaded / unloaded, "seconds": seconds,
            "viewer_messages": [v.messages for v in viewers],
            "viewer_mib": [v.bytes / 2**20 for v in viewers]}


def main() -> None:
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=8.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--pin", action=argparse.BooleanOptionalAction,
                        default=cpus.can_pin(), help="the session alone on CPU 0")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if args.pin:
        cpus.pin_clients()
    runs = []
    with tempfile.TemporaryDirectory() as data:
        port, vport = _free_port(), _free_port()
        proc = subprocess.Popen([sys.executable, "-m", "flycore", "serve", "hover",
                                 "--port", str(port), "--viewer-port", str(vport),
                                 "--data-dir", data],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        url = f"http://127.0.0.1:{port}"
        try:
            for _ in range(600):
                try:
                    if httpx.get(f"{url}/health").status_code == 200:
                        break
                except httpx.TransportError:
                    time.sleep(0.2)
            if args.pin:
                cpus.pin(cpus.session_pid(proc.pid), {0})
            httpx.put(f"{url}/sim/speed", json={"speed": "max"})
            httpx.post(f"{url}/sim/start")
            time.sleep(1.0)
            for _ in range(args.repeats):
                runs.append(load(url, args.seconds, f"ws://127.0.0.1:{port}/viewer"))  # the relay
        finally:
            proc.terminate()
            proc.wait(60)
    figures = {
        "requests": summarise([r["requests"] for r in runs], "requests"),
        "failures": constant(sum(len(r["failures"]) for r in runs), "failures"),
        "state_p50_ms": summarise([r["state_p50_ms"] for r in runs], "ms"),
        "state_p99_ms": summarise([r["state_p99_ms"] for r in runs], "ms"),
        "viewer_messages_per_s": summarise(
            [sum(r["viewer_messages"]) / VIEWERS / r["seconds"] for r in runs], "msg/s"),
        "rtf_unloaded": summarise([r["rtf_unloaded"] for r in runs], "×"),
        "rtf_loaded": summarise([r["rtf_loaded"] for r in runs], "×"),
        "rtf_ratio": summarise([r["rtf_ratio"] for r in runs], "× (target ≥ 0.8)"),
        "session_pinned": constant(int(args.pin), "bool"),
    }
    if args.json:
        print(json.dumps(figures, indent=2))
        return
    print(f"{POLLERS} pollers at {POLL_HZ} Hz, {SSE_CLIENTS} SSE, 1 stalled stream, "
          f"{VIEWERS} viewer connections; {args.seconds:g} s each")
    for key, entry in figures.items():
        print(f"  {key:24s} {shown(entry)}")


if __name__ == "__main__":
    main()
