"""Load on a live `flycore serve` (loopback only, bounded in time and requests; the
load itself is benchmarks/load.py): 10 API clients polling /state at 20 Hz, 2 SSE
subscribers, a stream that is opened and never read and 3 viewer connections — every
request succeeds and every subscriber is served. The real-time factor loaded against
unloaded is printed here and by `python -m flycore.benchmarks.load`, not asserted: it is
a speed on a shared machine."""

import time

import pytest
from live_server import Server

from flycore.benchmarks.load import POLL_HZ, POLLERS, VIEWERS, load


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    s = Server(tmp_path_factory.mktemp("load"), "hover", viewer=True)
    yield s
    s.stop()


def test_every_request_is_served_under_load_and_a_stalled_stream_holds_nothing(server):
    server.api.put("/sim/speed", json={"speed": "max"})
    server.api.post("/sim/start")
    time.sleep(1.0)
    r = load(server.url, seconds=5.0, viewer_url=f"ws://127.0.0.1:{server.port}/viewer")
    server.api.post("/sim/pause")
    print(f"{r['requests']} requests, {len(r['failures'])} failures, /state p50 "
          f"{r['state_p50_ms']:.1f} ms, p99 {r['state_p99_ms']:.1f} ms; SSE events "
          f"{r['sse_events']}; viewer messages {r['viewer_messages']} "
          f"({[round(m / r['seconds']) for m in r['viewer_messages']]} a second); "
          "real-time factor "
          f"{r['rtf_unloaded']:.2f} unloaded, "
          f"{r['rtf_loaded']:.2f} loaded ({r['rtf_ratio']:.0%})")
    assert not r["failures"], r["failures"][:5]
    assert r["requests"] > 0.8 * POLLERS * POLL_HZ * (r["seconds"] - 1.0)
    assert all(e >= 0.8 * 20 * (r["seconds"] - 1.0) for e in r["sse_events"])
    # Each viewer connection was served the stream. The pose rate itself (POSE_HZ = 40
    # in server/viewer.py) is a speed on a shared machine, printed here and measured by
    # benchmarks/load.py, not asserted: this is a floor — a stream that stalls or stops
    # fails it — far below the rate so a loaded machine passes. What the poses show is
    # proved by tests/test_viewer_controls.py.
    assert len(r["viewer_messages"]) == VIEWERS
    assert all(m >= 10 * (r["seconds"] - 1.0) for m in r["viewer_messages"])
    assert r["rtf_loaded"] > 0  # the session kept running beside the load
