"""`flycore serve`: the server process (uvicorn + FastAPI, and the viser viewer) beside
the session process that owns the live simulation, and the run workers.

Shutdown on Ctrl-C or SIGTERM (to the server alone or to its whole process group): uvicorn
stops serving, the viewer closes, the session saves its live recording under the data
directory (atomically) and exits, running headless runs are stopped and marked
interrupted; the exit status is 0, or 1 when the recording could not be saved (the error
says why, and which checkpoint is kept).
"""

from __future__ import annotations

import os
import signal
import sys
from importlib import resources
from pathlib import Path

import h11
import uvicorn
from uvicorn.protocols.http.h11_impl import H11Protocol

from flycore import scenario as scn

# Connections (uvicorn's limit_concurrency: past it a request is answered 503 at once),
# and the seconds a client may take to send a request's headers, or to start its next
# request on a kept-alive connection (F15). Behind a reverse proxy these are the proxy's.
MAX_CONNECTIONS = 256
HEADER_TIMEOUT = 10.0
KEEP_ALIVE = 5.0


def serve(preset: str = "hover", host: str = "127.0.0.1", port: int = 8000,
          viewer_port: int = 8080, viewer: bool = True, data_dir: Path = Path("flycore-data"),
          run_workers: int = 1, window: float = 180.0, overrides: list[str] = (),
          allowed_hosts: list[str] = (), min_free_mb: float | None = None) -> int:
    """Run the server until interrupted; returns the exit status."""
    from .access import HostPolicy, is_loopback, token_for
    from .api import create_app
    from .runs import RunManager
    from .schemas import MIN_FREE
    from .session import CommandError, Session
    from .sweeps import SweepManager

    data_dir = Path(data_dir).resolve()
    data_dir.mkdir(parents=True, exist_ok=True)
    scenario = scn.load(preset, list(overrides))  # a bad preset stops here, before any process
    try:
        token = token_for(host, os.environ.get("FLYCORE_TOKEN"))
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    hosts = HostPolicy(port, tuple(allowed_hosts), any_ip=not is_loopback(host))
    min_free = MIN_FREE if min_free_mb is None else int(min_free_mb * 2**20)
    session = Session(data_dir, window=window)
    runs = RunManager(data_dir / "runs", workers=run_workers)
    sweeps = SweepManager(data_dir / "sweeps", workers=run_workers)  # Dask starts on use
    view = None
    try:
        session.command("load", document=scenario.model_dump(mode="json"),
                        preset=preset if scn.resolve(preset) in scn.preset_paths().values()
                        else None)
        app = create_app(session, runs, data_dir, Path(str(resources.files("flycore_server.web"))),
                         token=token, sweeps=sweeps, hosts=hosts, min_free=min_free)
        if viewer:
            from .viewer import Viewer
            from .viewer_proxy import relay_key

            # viser checks no Origin, Host or token: it listens on loopback only and
            # admits only the API's /viewer relay, which does (server/viewer_proxy.py).
            key = relay_key()
            view = Viewer(session, port=viewer_port, runs=runs, relay_key=key,
                          files_dir=data_dir / "files")
            app.state.viewer_port, app.state.viewer_key = view.port, key
            app.state.viewer_direct = False
        config = uvicorn.Config(app, host=host, port=port, log_level="warning",
                                timeout_graceful_shutdown=2, http=HeaderTimeoutH11,
                                limit_concurrency=MAX_CONNECTIONS,
                                timeout_keep_alive=KEEP_ALIVE)
        server = uvicorn.Server(config)
        # uvicorn re-raises the signal that stopped it once it has shut down; handlers of
        # our own make that a no-op, so the cleanup below always runs and exits 0.
        signal.signal(signal.SIGTERM, lambda *_: None)
        signal.signal(signal.SIGINT, lambda *_: None)
        shown = f"http://{host}:{port}/viewer/" if view else None
        print(f"flycore {scenario.name}: API http://{host}:{port}/ (docs /docs)"
              + (f" · viewer {shown}" if view else " · no viewer"), flush=True)
        if token is not None:
            # The link carries the token itself (keep this output private); it is read
            # from a URL only at /, and exchanged there for a session cookie.
            print(f"access token required; log in with http://{host}:{port}/?token={token}",
                  flush=True)
        print(f"data: {data_dir} · Ctrl-C stops", flush=True)
        server.run()
    except CommandError as err:
        print(f"error: {err.message}", file=sys.stderr)
        status = 2
    else:
        status = 0
    finally:
        if view is not None:
            view.close()
        runs.close()
        sweeps.close()
        try:
            saved = session.close()
        except CommandError as err:
            print(f"error: {err.message}", file=sys.stderr, flush=True)
            status = 1
        else:
            if saved:
                print(f"live recording ({saved['rows']} rows) saved to {saved['path']}",
                      flush=True)
    return status


class HeaderTimeoutH11(H11Protocol):
    """uvicorn's h11 protocol, which waits for a request's headers forever (slowloris,
    F15), with a deadline: a connection that has not sent complete headers HEADER_TIMEOUT
    s after it opened, or after its last response, is closed."""

    def connection_made(self, transport) -> None:
        super().connection_made(transport)
        self._arm()

    def _arm(self) -> None:
        self._disarm()
        self._header_deadline = self.loop.call_later(HEADER_TIMEOUT, self._late)

    def _disarm(self) -> None:
        timer = getattr(self, "_header_deadline", None)
        if timer is not None:
            timer.cancel()
        self._header_deadline = None

    def _late(self) -> None:
        if self.conn.their_state in (h11.IDLE, h11.DONE) and self.cycle_idle():
            self.transport.close()

    def cycle_idle(self) -> bool:
        return self.cycle is None or self.cycle.response_complete

    def data_received(self, data: bytes) -> None:
        super().data_received(data)
        if self.conn.their_state is not h11.IDLE:
            self._disarm()  # the headers are in

    def on_response_complete(self) -> None:
        super().on_response_complete()
        if not self.transport.is_closing():
            self._arm()

    def connection_lost(self, exc) -> None:
        self._disarm()
        super().connection_lost(exc)
