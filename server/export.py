"""A recorded run as a `.viser` file: a 3-D recording that viser's static client (the
build inside the viser wheel, served by the API at `/replay/`) plays with
`?playbackPath=URL`, with no server running — for a course page.

The scene is drawn by the same code as the live viewer (`scene3d`), recorded with
viser's scene serializer, one pose per frame and `insert_sleep` between frames. At
`speed` ≤ 0.05× the wings are posed at every frame; faster, the stroke envelope is drawn
(a 200 Hz wingbeat sampled at tens of frames a second would only alias).
"""

from __future__ import annotations

import contextlib
import io
import socket
from pathlib import Path

import numpy as np

from flycore.scenario import Scenario

from .replay import Replay
from .scene3d import FAR, MM, NEAR, FlyGeometry, FlyScene, add_world

EXACT_SPEED = 0.05
MAX_FRAMES = 20_000  # ≈ 8 min at 40 frames/s; more makes a file a browser chokes on


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def export_viser(scenario: Scenario, columns: dict[str, np.ndarray], out: Path,
                 speed: float = 0.05, fps: float = 40.0) -> dict:
    """Write the recording `columns` of `scenario` to `out` (.viser).

    Parameters
    ----------
    speed : playback speed, × real time (0.05: a 200 Hz wingbeat beats 10 times a second)
    fps : frames per second of playback

    Returns
    -------
    dict with frames, bytes and the playback duration (s)
    """
    import viser

    from flycore.plant import FlyModel

    if not (speed > 0 and 1 <= fps <= 1000):
        raise ValueError(f"speed ({speed:g}) must be positive and fps ({fps:g}) within 1–1000")
    replay = Replay(scenario, columns, "export")
    span = replay.end - replay.start
    frames = span * fps / speed + 1  # counted before any division can overflow
    if not frames <= MAX_FRAMES:
        raise ValueError(f"{span:.3g} s at speed {speed:g}× and {fps:g} frames/s is "
                         f"{frames:.3g} frames (at most {MAX_FRAMES}): raise the speed or "
                         "lower the frame rate")
    dt = speed / fps  # simulated seconds per frame
    times = replay.start + dt * np.arange(int(span / dt + 0.5) + 1)
    quiet = contextlib.redirect_stdout(io.StringIO())  # viser prints a banner, unasked
    with quiet:
        server = viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
    try:
        server.scene.set_up_direction("+z")
        start = replay.frame(0).position * MM
        cam = server.initial_camera
        cam.look_at, cam.position = start, start + np.array([9.0, -9.0, 5.0])
        cam.near, cam.far = NEAR, FAR
        model = FlyModel.build(scenario)
        fly = FlyScene(server.scene, FlyGeometry.build(scenario),
                       model.total_mass * max(scenario.gravity, 9.81))
        add_world(server.scene, scenario)
        fly.show_exact(speed <= EXACT_SPEED)
        serializer = server.get_scene_serializer()
        for t in times:
            fly.pose(replay.frame(replay.index(float(t))))
            serializer.insert_sleep(1.0 / fps)
        data = serializer.serialize()
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()
    out = Path(out)
    out.write_bytes(data)
    return {"frames": len(times), "bytes": len(data), "duration": len(times) / fps}
