"""A `flycore serve` in a subprocess on a free loopback port, for the live tests."""

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def port_is_free(port: int) -> bool:
    """Whether a new server could listen on the port (as uvicorn does, SO_REUSEADDR: the
    closed connections' TIME_WAIT does not hold a port)."""
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


class Server:
    def __init__(self, data: Path, *args: str, viewer: bool = False, cwd: Path | None = None,
                 env: dict[str, str] | None = None, headers: dict[str, str] | None = None):
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.viewer_port = free_port() if viewer else None
        shown = ["--viewer-port", str(self.viewer_port)] if viewer else ["--no-viewer"]
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "flycore", "serve", *args, *shown, "--port",
             str(self.port), "--data-dir", str(data)],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=cwd,
            env=None if env is None else {**os.environ, **env})
        self.api = httpx.Client(base_url=self.url, timeout=120, headers=headers)
        end = time.time() + 120
        while True:
            assert self.proc.poll() is None, self.proc.stdout.read()
            try:
                if self.api.get("/health").status_code == 200:
                    break
            except httpx.TransportError:
                pass
            assert time.time() < end, "the server did not start"
            time.sleep(0.2)

    def children(self) -> list[int]:
        out = subprocess.run(["pgrep", "-P", str(self.proc.pid)], capture_output=True,
                             text=True).stdout
        return [int(x) for x in out.split()]

    def stop(self) -> tuple[int, str]:
        self.api.close()
        self.proc.send_signal(signal.SIGTERM)
        out, _ = self.proc.communicate(timeout=60)
        return self.proc.returncode, out
