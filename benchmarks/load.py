"""Load on a live `flycore serve --no-viewer` (loopback only, bounded in time and
requests): 10 API clients polling /state at 20 Hz, 2 SSE subscribers at 20 Hz and one
stream that is opened and never read, while the session runs at `max`. Prints requests,
failures, /state latency and the session's real-time factor loaded against unloaded
(target ≥ 0.8).

    python -m flycore.benchmarks.load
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

from flycore.benchmarks.server import _free_port

POLLERS, POLL_HZ, SSE_CLIENTS = 10, 20, 2


def _session_rtf(api: httpx.Client, seconds: float) -> float:
    t0, w0 = api.get("/state").json()["t"], time.perf_counter()
    time.sleep(seconds)
    t1, w1 = api.get("/state").json()["t"], time.perf_counter()
    return (t1 - t0) / (w1 - w0)


def load(url: str, seconds: float = 5.0) -> dict:
    """Load the server at `url` for `seconds`; its session must be running."""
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
    for t in threads:
        t.start()
    time.sleep(0.5)
    loaded = _session_rtf(api, seconds - 1.0)
    stop.set()
    for t in threads:
        t.join(30)
    stuck.__exit__(None, None, None)
    stalled.close()
    api.close()
    q = statistics.quantiles(latencies, n=100)
    return {"requests": len(latencies), "failures": failures, "sse_events": events,
            "state_p50_ms": q[49], "state_p99_ms": q[98], "rtf_unloaded": unloaded,
            "rtf_loaded": loaded, "rtf_ratio": loaded / unloaded, "seconds": seconds}


def main() -> None:
    with tempfile.TemporaryDirectory() as data:
        port = _free_port()
        proc = subprocess.Popen([sys.executable, "-m", "flycore", "serve", "hover",
                                 "--no-viewer", "--port", str(port), "--data-dir", data],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        url = f"http://127.0.0.1:{port}"
        try:
            for _ in range(600):
                try:
                    if httpx.get(f"{url}/health").status_code == 200:
                        break
                except httpx.TransportError:
                    time.sleep(0.2)
            httpx.put(f"{url}/sim/speed", json={"speed": "max"})
            httpx.post(f"{url}/sim/start")
            time.sleep(1.0)
            figures = load(url)
        finally:
            proc.terminate()
            proc.wait(60)
    figures["failures"] = len(figures["failures"])
    print(json.dumps(figures, indent=2))


if __name__ == "__main__":
    main()
