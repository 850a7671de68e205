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

import uvicorn

from flycore import scenario as scn


def serve(preset: str = "hover", host: str = "127.0.0.1", port: int = 8000,
          viewer_port: int = 8080, viewer: bool = True, data_dir: Path = Path("flycore-data"),
          run_workers: int = 1, window: float = 180.0, overrides: list[str] = ()) -> int:
    """Run the server until interrupted; returns the exit status."""
    from .access import token_for
    from .api import create_app
    from .runs import RunManager
    from .session import CommandError, Session
    from .sweeps import SweepManager

    data_dir = Path(data_dir).resolve()
    data_dir.mkdir(parents=True, exist_ok=True)
    scenario = scn.load(preset, list(overrides))  # a bad preset stops here, before any process
    session = Session(data_dir, window=window)
    runs = RunManager(data_dir / "runs", workers=run_workers)
    sweeps = SweepManager(data_dir / "sweeps", workers=run_workers)  # Dask starts on use
    view = None
    try:
        session.command("load", document=scenario.model_dump(mode="json"),
                        preset=preset if scn.resolve(preset) in scn.preset_paths().values()
                        else None)
        token = token_for(host, os.environ.get("FLYCORE_TOKEN"))
        app = create_app(session, runs, data_dir, Path(str(resources.files("flycore_server.web"))),
                         token=token, sweeps=sweeps)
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
                                timeout_graceful_shutdown=2)
        server = uvicorn.Server(config)
        # uvicorn re-raises the signal that stopped it once it has shut down; handlers of
        # our own make that a no-op, so the cleanup below always runs and exits 0.
        signal.signal(signal.SIGTERM, lambda *_: None)
        signal.signal(signal.SIGINT, lambda *_: None)
        shown = f"http://{host}:{port}/viewer/" if view else None
        print(f"flycore {scenario.name}: API http://{host}:{port}/ (docs /docs)"
              + (f" · viewer {shown}" if view else " · no viewer"), flush=True)
        if token is not None:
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
