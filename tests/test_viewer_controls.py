"""Every viewer control, pressed as a browser presses it (viser's websocket protocol,
tests/viser_client.py) on a live `flycore serve`, checked for its effect through the
REST API, with direction and sign; and the pose the viewer draws — body and wings, read
from the viser scene — against the simulation's at that time."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
from live_server import Server
from viser_scene import ViserScene as ViserClient

from flycore import scenario as scn
from flycore.simulation import Simulation

HEADING = 30.0  # degrees: so that no direction is an axis of the world by accident


@pytest.fixture(scope="module")
def live():
    with tempfile.TemporaryDirectory() as data:
        server = Server(Path(data), "hover", viewer=True)
        client = ViserClient(f"ws://127.0.0.1:{server.port}/viewer")  # the API relay
        client.start()
        client.connected.wait(60)
        assert client.error is None, client.error
        client.wait_for(lambda: client.control("Lateral gust"), 60, "the GUI")
        try:
            yield server.api, client
        finally:
            client.close()
            server.stop()


def _load(api, **overrides):
    doc = {"preset": "hover", "overrides": {"initial.heading_deg": HEADING, **overrides}}
    assert api.post("/scenario", json=doc).status_code == 200
    return api


def _matrix(wxyz) -> np.ndarray:
    w, x, y, z = np.asarray(wxyz) / np.linalg.norm(wxyz)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


@pytest.mark.parametrize("button, direction", [
    ("Lateral gust", "left"), ("Frontal gust", "head-on"), ("Vertical gust", "up")])
def test_each_gust_button_moves_the_air_at_the_fly_the_way_its_label_says(live, button,
                                                                          direction):
    api, viewer = live
    _load(api)
    api.post("/sim/advance", json={"duration": 0.01})
    yaw = math.radians(HEADING)  # the heading at the click (10 ms: within 0.01°)
    want = {"left": (-math.sin(yaw), math.cos(yaw), 0.0),  # the fly's left
            "head-on": (-math.cos(yaw), -math.sin(yaw), 0.0),  # air coming from ahead
            "up": (0.0, 0.0, 1.0)}[direction]
    viewer.click(button)
    gusts = viewer.wait_for(lambda: api.get("/gusts").json(), 30, "the gust")
    assert len(gusts) == 1
    # the 1−cos bump of 50 ms peaks at its middle: the air at the fly is then the full
    # 0.3 m/s (the amplitude slider's default) along the label's direction
    s = api.post("/sim/advance", json={"duration": 0.025}).json()
    print(button, "wind at the fly", s["wind"])
    np.testing.assert_allclose(s["wind"], 0.3 * np.array(want), atol=1e-3)
    viewer.click("Clear gusts")
    viewer.wait_for(lambda: api.get("/gusts").json() == [], 30, "the gusts cleared")


def test_the_step_shape_makes_a_step_gust(live):
    api, viewer = live
    _load(api)
    viewer.set_value("Shape", "step")
    viewer.click("Vertical gust")
    gust = viewer.wait_for(lambda: api.get("/gusts").json(), 30, "the gust")[0]["gust"]
    viewer.set_value("Shape", "1−cos bump 50 ms")
    assert gust["kind"] == "step" and gust["velocity"] == pytest.approx([0, 0, 0.3])
    s = api.post("/sim/advance", json={"duration": 0.2}).json()
    assert s["wind"] == pytest.approx([0, 0, 0.3], abs=1e-9)  # and it stays on


AXES = {"pitch": (1, (0.0, -1.0, 0.0)), "roll": (0, (1.0, 0.0, 0.0)),
        "yaw": (2, (0.0, 0.0, 1.0))}  # rate index, body axis (docs/conventions.md)


@pytest.mark.parametrize("axis", AXES)
def test_each_torque_pulse_button_turns_the_fly_the_named_way(live, axis):
    """The button applies the slider's 5 nN·m for 5 ms about the named axis: 25 pN·m·s,
    which adds up to τΔt / I to that named rate (I the fly's inertia about the axis, from
    DART's mass matrix) — positive, the way the axis is named — and little to the others.
    The flapping wings damp the body meanwhile: measured 0.92 (pitch), 0.62 (roll) and
    0.69 (yaw) of τΔt / I at the pulse's end; roll's inertia is the smallest, so its
    damping time is shortest."""
    api, viewer = live
    index, body_axis = AXES[axis]
    _load(api)
    plain = api.post("/sim/advance", json={"duration": 0.015}).json()["rates"]
    _load(api)
    api.post("/sim/advance", json={"duration": 0.01})
    viewer.click(f"{axis.capitalize()} pulse")
    viewer.wait_for(lambda: api.get("/scenario").json()["perturbations"], 30, "the pulse")
    kicked = api.post("/sim/advance", json={"duration": 0.005}).json()["rates"]
    names = ["roll_rate", "pitch_rate", "yaw_rate"]
    change = np.array([kicked[n] - plain[n] for n in names])
    reference = Simulation(scn.load("hover", [f"initial.heading_deg={HEADING}"]))
    reference.advance(0.01)
    from flycore.rotations import exp_so3

    r = exp_so3(reference.plant.skel.getPositions()[0:3])
    inertia = reference.plant.skel.getMassMatrix()[0:3, 0:3]
    hand = (r.T @ np.linalg.solve(inertia, r @ np.array(body_axis) * 5e-9 * 5e-3))
    hand = float(hand @ np.array(body_axis))
    print(f"{axis} pulse: rate changes {change}, τΔt/I = {hand:.1f} rad/s")
    assert 0.5 * hand < change[index] <= 1.0 * hand
    assert np.abs(np.delete(change, index)).max() < 0.2 * change[index]


def test_the_speed_picker_sets_the_speed_and_follows_the_api(live):
    api, viewer = live
    for label, want in (("0.05", 0.05), ("max", "max"), ("1", 1.0)):
        viewer.set_value("Speed (× real time)", label)
        viewer.wait_for(lambda w=want: api.get("/state").json()["speed"] == w, 30,
                        f"speed {label}")
    api.put("/sim/speed", json={"speed": 0.25})
    viewer.wait_for(lambda: viewer.control("Speed (× real time)")[1]["value"] == "0.25", 30,
                    "the picker to follow PUT /sim/speed")


def test_the_preset_picker_loads_the_preset(live):
    api, viewer = live
    _load(api)
    viewer.set_value("Preset", "tunnel")
    viewer.wait_for(lambda: api.get("/state").json()["scenario"] == "tunnel", 60, "tunnel")
    assert api.get("/scenario").json() == scn.load("tunnel").model_dump(mode="json")
    viewer.wait_for(lambda: any("/world/rect" in n for n in viewer.names), 60, "its walls")
    viewer.set_value("Preset", "hover")
    viewer.wait_for(lambda: api.get("/state").json()["scenario"] == "hover", 60, "hover")


def test_the_drawn_pose_is_the_simulations_at_that_time(live):
    """Paused at 12.3 ms (mid-stroke): the fly node sits at the state's position (mm)
    with its nose at the state's pitch and yaw, and each wing at DART's joint rotation in
    the same flight run here."""
    api, viewer = live
    _load(api)
    s = api.post("/sim/advance", json={"duration": 0.0123}).json()
    reference = Simulation(scn.load("hover", [f"initial.heading_deg={HEADING}"]))
    reference.advance(0.0123)
    want_wings = reference.plant.wing_rotations()

    def drawn():
        fly = [n for n in viewer.nodes if n.endswith("/fly")]
        if len(fly) != 1:
            return None
        position, wxyz = viewer.pose(fly[0])
        if not np.allclose(position, 1e3 * np.array(s["position"]), atol=1e-6):
            return None  # not yet the paused frame
        return fly[0], position, wxyz

    name, position, wxyz = viewer.wait_for(drawn, 30, "the paused pose")
    r = _matrix(wxyz)
    nose, left = r[:, 0], r[:, 1]
    a = s["attitude"]
    assert math.asin(nose[2]) == pytest.approx(a["pitch"], abs=1e-6)
    assert math.atan2(nose[1], nose[0]) == pytest.approx(a["yaw"], abs=1e-6)
    assert left[2] == pytest.approx(math.sin(a["roll"]) * math.cos(a["pitch"]), abs=1e-6)
    assert s["position"] == pytest.approx(reference.plant.skel.getPositions()[3:6].tolist(),
                                          abs=1e-12)  # the session ran the same flight
    for k in (0, 1):
        got = _matrix(viewer.pose(f"{name}/wing{k}")[1])
        err = math.acos(np.clip((np.trace(got.T @ want_wings[k]) - 1) / 2, -1, 1))
        assert err < 1e-5, (k, err)


def test_replay_draws_the_recorded_row_at_the_timeline_cursor(live):
    """A finished run opened in the Replay tab; the timeline set to 40 ms and then 10 ms
    draws the fly at the run's recorded position and attitude at those rows."""
    import io
    import time

    api, viewer = live
    run = api.post("/runs", json={"preset": "hover", "duration": 0.05}).json()
    end = time.time() + 120
    while api.get(f"/runs/{run['id']}").json()["status"] != "done":
        assert time.time() < end
        time.sleep(0.2)
    text = api.get(f"/runs/{run['id']}/recording", params={"format": "csv"}).text
    names = text.splitlines()[0].split(",")
    rows = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1)
    col = {n: rows[:, i] for i, n in enumerate(names)}
    viewer.click("Refresh list")
    viewer.wait_for(lambda: run["id"] in viewer.control("Recording")[1]["props"]["options"],
                    30, "the run in the list")
    viewer.set_value("Recording", run["id"])
    viewer.click("Open")
    viewer.wait_for(lambda: not viewer.control("Time (s)")[1]["props"]["disabled"], 30,
                    "the timeline")
    try:
        for t in (0.04, 0.01):
            viewer.set_value("Time (s)", t)
            i = int(np.argmin(np.abs(col["t"] - t)))
            want = 1e3 * np.array([col["x"][i], col["y"][i], col["z"][i]])

            def at_row(want=want):
                fly = [n for n in viewer.nodes if n.endswith("/fly")]
                return len(fly) == 1 and np.allclose(viewer.pose(fly[0])[0], want, atol=1e-6)

            viewer.wait_for(at_row, 30, f"the replayed pose at {t} s")
            fly = next(n for n in viewer.nodes if n.endswith("/fly"))
            nose = _matrix(viewer.pose(fly)[1])[:, 0]
            assert math.asin(nose[2]) == pytest.approx(col["pitch"][i], abs=1e-6)
            assert math.atan2(nose[1], nose[0]) == pytest.approx(col["yaw"][i], abs=1e-6)
    finally:
        viewer.click("Back to live")
