"""Soak: continuous interactive running of a live `flycore serve` with a client polling
/state and, when the viewer runs, a viewer connection — the memory of the server and
session processes after warm-up, and every request counted.

    python -m flycore.benchmarks.soak --seconds 600     (the test suite runs 60 s)
"""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

from flycore.benchmarks.viewer_client import ViewerClient


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _rss_kib(pid: int) -> int:
    """Resident memory of a process and its children (KiB), from /proc."""
    total = 0
    pids = [pid]
    kids = Path(f"/proc/{pid}/task/{pid}/children")
    if kids.exists():
        pids += [int(x) for x in kids.read_text().split()]
    for p in pids:
        try:
            for line in Path(f"/proc/{p}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    total += int(line.split()[1])
        except FileNotFoundError:
            pass
    return total


def soak(seconds: float = 600.0, viewer: bool = True, warmup: float | None = None) -> dict:
    """Run the server for `seconds` and report memory and request figures."""
    warmup = min(30.0, seconds / 4) if warmup is None else warmup
    port, vport = _free_port(), _free_port()
    with tempfile.TemporaryDirectory() as data:
        # The live ring is allocated as rows come (SECURITY.md, F11): a 2 s window fills
        # during the warm-up, so memory after it is the steady state unless something leaks.
        args = [sys.executable, "-m", "flycore", "serve", "hover", "--port", str(port),
                "--viewer-port", str(vport), "--data-dir", data, "--window", "2"]
        if not viewer:
            args.append("--no-viewer")
        proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        api = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30)
        counts = {"requests": 0, "failures": 0}
        stop = threading.Event()
        try:
            end = time.time() + 120
            while True:
                try:
                    if api.get("/health").status_code == 200:
                        break
                except httpx.TransportError:
                    pass
                if time.time() > end:
                    raise RuntimeError("flycore serve did not start")
                time.sleep(0.2)
            watcher = ViewerClient(f"ws://127.0.0.1:{port}/viewer", stop) if viewer else None
            if watcher:
                watcher.start()
            api.post("/sim/start").raise_for_status()
            start = time.time()
            samples: list[tuple[float, int]] = []
            next_sample = start
            while time.time() - start < seconds:
                try:
                    ok = api.get("/state").status_code == 200
                except httpx.HTTPError:
                    ok = False
                counts["requests"] += 1
                counts["failures"] += not ok
                if time.time() >= next_sample:
                    samples.append((time.time() - start, _rss_kib(proc.pid)))
                    next_sample += 2.0
                time.sleep(0.05)
            t_sim = api.get("/state").json()["t"]
        finally:
            stop.set()
            api.close()
            proc.terminate()
            proc.wait(60)
    after = [m for t, m in samples if t >= warmup]
    base, last = after[0], after[-1]
    return {"seconds": seconds, "simulated_s": t_sim, "requests": counts["requests"],
            "failures": counts["failures"],
            "viewer_messages": watcher.messages if watcher else None,
            "viewer_mib": watcher.bytes / 2**20 if watcher else None,
            "viewer_error": watcher.error if watcher else None,
            "rss_after_warmup_mib": base / 1024, "rss_end_mib": last / 1024,
            "rss_peak_mib": max(after) / 1024,
            "memory_growth": (last - base) / base}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=600.0)
    parser.add_argument("--no-viewer", action="store_true")
    args = parser.parse_args()
    print(json.dumps(soak(args.seconds, viewer=not args.no_viewer), indent=2))
