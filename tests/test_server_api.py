"""The REST API over a real session process (FastAPI's TestClient): every endpoint, every
error code, and the physics a client can see through it."""

import io
import json
import time

import numpy as np
import pyarrow.parquet as pq
import pytest
from fastapi.testclient import TestClient
from in_process import app_parts, wait_for

from flycore import cli
from flycore_server.api import create_app
from flycore_server.runs import RunManager
from flycore_server.session import merge_patch


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    data = tmp_path_factory.mktemp("data")
    with app_parts(data, window=30.0) as (client, session, runs):
        yield client, session, runs, data


@pytest.fixture
def client(server):
    client = server[0]
    assert client.post("/scenario", json={"preset": "hover"}).status_code == 200
    return client


def csv_table(text: str) -> dict[str, np.ndarray]:
    data = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, ndmin=2)
    names = text.splitlines()[0].split(",")
    return {n: data[:, i] for i, n in enumerate(names)}


def wingbeat_mean(t: np.ndarray, x: np.ndarray, at: float, period: float = 5e-3) -> float:
    """Mean of x over the wingbeat (200 Hz) ending at time `at`."""
    sel = (t > at - period) & (t <= at)
    return float(x[sel].mean())


# --- presets, scenario, clock --------------------------------------------------------------

def test_health_and_presets(client):
    h = client.get("/health").json()
    assert h["status"] == "ok" and h["version"] and h["session"] == "alive"
    presets = client.get("/presets").json()
    assert {"hover", "forward_step", "tunnel"} <= {p["name"] for p in presets}
    assert all(len(p["summary"]) > 20 for p in presets)
    doc = client.get("/presets/forward_step").json()
    assert doc["controller"]["forward_velocity"]["setpoint"]["after"] == 0.3
    err = client.get("/presets/nope")
    assert err.status_code == 404 and err.json()["field"] == "name"


def test_load_a_preset_with_overrides_or_a_document(client):
    doc = client.post("/scenario", json={
        "preset": "hover", "overrides": {"controller.forward_velocity.gain_p": -6.0}}).json()
    assert doc["controller"]["forward_velocity"]["gain_p"] == -6.0
    assert client.get("/scenario").json()["controller"]["forward_velocity"]["gain_p"] == -6.0
    assert client.get("/state").json()["t"] == 0.0
    custom = {"name": "still_air", "duration": 0.5, "tethered": True}
    assert client.post("/scenario", json={"scenario": custom}).json()["name"] == "still_air"
    assert client.get("/state").json()["scenario"] == "still_air"


@pytest.mark.parametrize("body, status, field", [
    ({"preset": "nope"}, 404, "preset"),
    ({"preset": "hover", "scenario": {}}, 422, None),
    ({"preset": "hover", "overrides": {"dt": -1}}, 422, "dt"),
    ({"preset": "hover", "overrides": {"controller.forward_velocity.gain_x": 1}}, 422,
     "controller.forward_velocity.gain_x"),
    ({"scenario": {"kinematics": {"table": "/etc/passwd"}}}, 422, "kinematics.table"),
    ({"scenario": {"morphology": {"body_mesh": "../../secret.stl"}}}, 422,
     "morphology.body_mesh"),
    ({"preset": "hover", "extra": 1}, 422, "extra"),
])
def test_bad_scenarios_are_refused_naming_the_field(client, body, status, field):
    before = client.get("/scenario").json()
    r = client.post("/scenario", json=body)
    assert r.status_code == status, r.text
    if field:
        assert r.json()["field"] == field, r.json()
    assert client.get("/scenario").json() == before  # nothing changed


def test_advance_start_pause_reset_and_speed(client):
    s = client.post("/sim/advance", json={"duration": 0.05}).json()
    assert s["status"] == "paused" and s["t"] == pytest.approx(0.05, abs=1e-9)
    assert client.post("/sim/advance", json={"duration": -1}).json()["field"] == "duration"
    assert client.post("/sim/advance", json={"duration": 1e6}).status_code == 422
    assert client.put("/sim/speed", json={"speed": "max"}).json()["speed"] == "max"
    assert client.post("/sim/start").json()["status"] == "running"
    time.sleep(0.5)
    running = client.get("/state").json()
    assert running["t"] > 0.05 and running["rtf"] > 0
    paused = client.post("/sim/pause").json()
    time.sleep(0.1)
    assert paused["status"] == "paused" and client.get("/state").json()["t"] == paused["t"]
    reset = client.post("/sim/reset").json()
    assert reset["t"] == 0.0 and reset["status"] == "paused"
    assert client.put("/sim/speed", json={"speed": 0.01}).json()["speed"] == 0.01
    assert client.put("/sim/speed", json={"speed": 0}).json()["field"] == "speed"
    assert client.put("/sim/speed", json={"speed": "fast"}).status_code == 422


def test_slow_motion_is_the_chosen_speed_and_runs(client):
    """The speed is applied and the session runs at it. How closely it keeps the pace
    (±2 %) is a timing figure, measured by the server benchmark (`slow_motion_ratio`,
    benchmarks/server.py), not asserted on a shared machine."""
    assert client.put("/sim/speed", json={"speed": 0.05}).json()["speed"] == 0.05
    assert client.get("/state").json()["speed"] == 0.05
    client.post("/sim/start")
    t0 = client.get("/state").json()["t"]
    end = time.time() + 60
    while client.get("/state").json()["t"] <= t0:
        assert time.time() < end, "the session did not run at 0.05×"
        time.sleep(0.1)
    client.post("/sim/pause")


# --- gains, gusts, wind, perturbations ---------------------------------------------------

def test_merge_patch_follows_rfc_7396():
    target = {"a": 1, "b": {"c": 2, "d": 3}}
    assert merge_patch(target, {"b": {"c": None, "e": 4}, "f": [1]}) == \
        {"a": 1, "b": {"d": 3, "e": 4}, "f": [1]}


def test_gains_patch_is_validated_whole(client):
    g = client.patch("/gains", json={"forward_velocity": {"setpoint": 0.2}}).json()
    assert g["forward_velocity"]["setpoint"] == 0.2
    assert client.get("/gains").json()["forward_velocity"]["setpoint"] == 0.2
    # One good and one bad value: a 422 naming the bad one, and neither applied.
    r = client.patch("/gains", json={"forward_velocity": {"gain_p": -5.0, "gain_q": 1}})
    assert r.status_code == 422 and r.json()["field"] == "controller.forward_velocity.gain_q"
    assert client.get("/gains").json()["forward_velocity"]["gain_p"] == -16.13
    r = client.patch("/gains", json={"angular_rate": {"gain_pitch": "fast"}})
    assert r.status_code == 422 and r.json()["field"] == "controller.angular_rate.gain_pitch"


def test_gusts_wind_and_perturbations(client):
    assert client.get("/gusts").json() == []
    client.post("/sim/advance", json={"duration": 0.01})
    g = client.post("/gusts", json={"kind": "step", "velocity": [0, 0.3, 0]})
    assert g.status_code == 201
    entry = g.json()
    assert entry["gust"]["start"] == pytest.approx(0.01)  # omitted start: now
    later = client.post("/gusts", json={"kind": "one_minus_cosine", "velocity": [0.2, 0, 0],
                                        "duration": 0.1, "shape": "bump", "start": 1.0}).json()
    assert later["gust"]["start"] == 1.0
    assert [x["id"] for x in client.get("/gusts").json()] == [entry["id"], later["id"]]
    assert client.delete(f"/gusts/{entry['id']}").status_code == 204
    assert client.delete(f"/gusts/{entry['id']}").status_code == 404
    assert client.post("/gusts", json={"kind": "step", "velocity": [0, 99, 0]}).status_code \
        == 422
    assert client.delete("/gusts").status_code == 204 and client.get("/gusts").json() == []
    assert client.put("/wind", json={"steady": [0.1, 0, 0]}).json()["steady"] == [0.1, 0, 0]
    assert client.get("/scenario").json()["wind"]["steady"] == [0.1, 0, 0]
    assert client.put("/wind", json={"steady": [0, 0]}).status_code == 422
    p = client.post("/perturbations", json={"axis": "yaw", "torque": 1e-9})
    assert p.status_code == 201 and p.json()["duration"] == 5e-3  # the default pulse
    bad = client.post("/perturbations", json={"axis": "sideways", "torque": 1e-9})
    assert bad.status_code == 422 and bad.json()["field"] == "axis"
    assert client.post("/perturbations", json={"axis": "yaw", "torque": 1.0}).json()["field"] \
        == "torque"


def test_recording_has_the_columns_of_flycore_run(client, tmp_path):
    client.post("/sim/advance", json={"duration": 0.02})
    rec = csv_table(client.get("/recording", params={"format": "csv"}).text)
    cli.main(["run", "hover", "--duration", "0.001", "--out", str(tmp_path / "x.csv")])
    header = (tmp_path / "x.csv").read_text().splitlines()[0].split(",")
    assert list(rec) == header
    assert rec["t"][-1] == pytest.approx(0.02) and len(rec["t"]) == 41
    since = csv_table(client.get("/recording", params={"since": 0.01}).text)
    assert since["t"][0] == pytest.approx(0.01) and len(since["t"]) == 21
    table = pq.read_table(io.BytesIO(client.get("/recording?format=parquet").content))
    assert table.num_rows == 41
    assert client.get("/recording", params={"format": "xlsx"}).status_code == 422


# --- physics through the API ----------------------------------------------------------------

def test_a_forward_setpoint_makes_the_fly_fly_forward(client):
    client.post("/sim/advance", json={"duration": 0.2})
    client.patch("/gains", json={"forward_velocity": {"setpoint": 0.3}})
    s = client.post("/sim/advance", json={"duration": 1.0}).json()
    print(f"forward velocity after 1 s: {s['velocity'][0]:.3f} m/s, x {s['position'][0]:.4f} m")
    assert s["velocity"][0] > 0.15 and s["position"][0] > 0.05  # heading 0: forward is +x
    assert abs(s["velocity"][1]) < 0.05


@pytest.mark.parametrize("patch, moved", [
    ({"altitude": {"setpoint": 0.003}}, "z"),
    ({"forward_velocity": {"setpoint": 0.2}}, "x"),
])
def test_a_gain_patch_acts_on_its_own_loop_and_the_others_hold(client, patch, moved):
    """A new altitude set-point (3 mm) lifts the fly towards it and leaves it where it was
    in x and y; a forward set-point (0.2 m/s) carries it forward and the altitude loop
    still holds its height. (A patch applied to the wrong loop fails both.)"""
    client.post("/sim/advance", json={"duration": 0.1})
    before = client.get("/state").json()["position"]
    assert client.patch("/gains", json=patch).status_code == 200
    s = client.post("/sim/advance", json={"duration": 1.0}).json()
    d = dict(zip("xyz", np.subtract(s["position"], before), strict=True))
    print(f"{patch}: moved x {1e3 * d['x']:.2f}, y {1e3 * d['y']:.2f}, z {1e3 * d['z']:.2f} mm"
          f"; velocity {s['velocity']}")
    if moved == "z":
        step = 0.003 - before[2]
        # most of the way up in 1 s (measured: two thirds; the loop is still climbing)
        assert 0.5 * step < d["z"] < 1.2 * step
        assert abs(d["x"]) < 1e-3 and abs(d["y"]) < 1e-3
    else:
        assert s["velocity"][0] == pytest.approx(0.2, abs=0.05) and d["x"] > 0.1
        # within a body length (2.5 mm) of its height over 0.18 m of flight
        assert abs(d["z"]) < 2.5e-3 and abs(d["y"]) < 1e-3


def test_a_lateral_gust_carries_the_uncontrolled_fly_along_it(client):
    # Open loop (no controller), so what moves the fly is the air alone: the body and wing
    # drag accelerate it along the gust. (The hover controllers answer a side gust by
    # banking, which is the behaviour under study, not a check of the gust's direction.)
    drift = {}
    for gust in (False, True):
        client.post("/scenario", json={"preset": "hover", "overrides": {"controller": None}})
        if gust:
            client.post("/gusts", json={"kind": "step", "velocity": [0, 0.3, 0]})
        drift[gust] = client.post("/sim/advance", json={"duration": 0.2}).json()["position"][1]
    print(f"sideways drift in 0.2 s: {1e3 * drift[True]:.2f} mm with a +y gust, "
          f"{1e3 * drift[False]:.3f} mm without")
    assert drift[True] > 3e-3 and abs(drift[False]) < 0.1e-3


def test_a_pitch_pulse_pitches_the_fly_and_the_controller_recovers(client):
    client.post("/sim/advance", json={"duration": 0.3})
    t0 = client.get("/state").json()["t"]
    client.post("/perturbations", json={"axis": "pitch", "torque": 2e-9, "duration": 5e-3})
    client.post("/sim/advance", json={"duration": 0.15})
    rec = csv_table(client.get("/recording", params={"since": t0 - 0.02}).text)
    t, q = rec["t"], rec["pitch_rate"]
    before = wingbeat_mean(t, q, t0)
    peak = max(wingbeat_mean(t, q, t0 + k * 1e-3) for k in range(3, 15))
    after = wingbeat_mean(t, q, t0 + 0.1)
    print(f"pitch rate (wingbeat mean): before {before:.2f}, peak {peak:.2f}, "
          f"100 ms after {after:.2f} rad/s")
    # Nose-up, by the impulse over the fly's pitch inertia (DART's mass matrix):
    # 10 pN·m·s / 4.8e-13 kg·m² ≈ 21 rad/s. The wingbeat mean spreads the 5 ms ramp and
    # the air and controller damp it meanwhile (measured 0.81 of it): never more than it.
    from flycore.plant import Plant
    from flycore.rotations import exp_so3
    from flycore.scenario import load

    plant = Plant(load("hover"))
    r = exp_so3(plant.skel.getPositions()[0:3])
    inertia = plant.skel.getMassMatrix()[0:3, 0:3]
    hand = -(r.T @ np.linalg.solve(inertia, r @ np.array([0, -1.0, 0]) * 2e-9 * 5e-3))[1]
    print(f"τΔt/I = {hand:.2f} rad/s")
    assert 0.6 * hand < peak - before <= hand
    assert abs(after - before) < 0.2 * (peak - before)


def test_a_diverging_scenario_is_reported_and_reset_recovers(server, client):
    _, session, _, _ = server
    # A fly of 10 kg/m³ (a hundredth of water's density) is so light that its wings'
    # forces blow the integration up within a wingbeat.
    client.post("/scenario", json={"preset": "hover", "overrides": {"morphology.density": 10}})
    s = client.post("/sim/advance", json={"duration": 0.1}).json()
    assert s["status"] == "diverged" and "diverged" in s["reason"], s
    print(f"diverged at t = {s['diverged_at']:.4f} s: {s['reason'][:80]}")
    assert client.get("/health").json()["status"] == "ok"
    assert client.get("/state").json()["status"] == "diverged"
    for path in ("/sim/start",):
        r = client.post(path)
        assert r.status_code == 409 and "reset" in r.json()["detail"]
    assert client.post("/sim/advance", json={"duration": 0.01}).status_code == 409
    assert len(csv_table(client.get("/recording").text)["t"]) > 1  # the record is kept
    assert client.post("/sim/reset").json()["status"] == "paused"
    assert client.get("/state").json()["t"] == 0.0
    client.post("/scenario", json={"preset": "hover"})
    assert client.post("/sim/advance", json={"duration": 0.05}).json()["status"] == "paused"


# --- headless runs ---------------------------------------------------------------------------

def test_a_run_records_bit_for_bit_what_flycore_run_records(client, tmp_path):
    overrides = {"controller.forward_velocity.setpoint": 0.1}
    r = client.post("/runs", json={"preset": "hover", "duration": 0.05, "overrides": overrides,
                                   "label": "same"})
    assert r.status_code == 202 and r.json()["status"] == "queued"
    done = wait_for(client, r.json()["id"])
    assert done["status"] == "done" and done["progress"] == 1.0 and done["rows"] == 101
    cli.main(["run", "hover", "--duration", "0.05", "--set",
              "controller.forward_velocity.setpoint=0.1", "--out", str(tmp_path / "cli.csv")])
    csv = client.get(f"/runs/{done['id']}/recording", params={"format": "csv"})
    assert csv.text == (tmp_path / "cli.csv").read_text()
    cli.main(["run", "hover", "--duration", "0.05", "--set",
              "controller.forward_velocity.setpoint=0.1", "--out", str(tmp_path / "cli.parquet")])
    ours = pq.read_table(io.BytesIO(client.get(f"/runs/{done['id']}/recording",
                                               params={"format": "parquet"}).content))
    theirs = pq.read_table(tmp_path / "cli.parquet")
    assert ours.column_names == theirs.column_names
    for a, b in zip(ours.columns, theirs.columns, strict=True):
        assert np.array_equal(a.to_numpy(), b.to_numpy(), equal_nan=True)
    assert client.get(f"/runs/{done['id']}/scenario").json()["duration"] == 0.05
    assert done["id"] in [x["id"] for x in client.get("/runs").json()]


def test_runs_report_divergence_unknown_ids_and_cancellation(server, client):
    _, _, runs, _ = server
    bad = client.post("/runs", json={"preset": "hover", "duration": 1.0,
                                     "overrides": {"morphology.density": 10}}).json()
    slow = client.post("/runs", json={"preset": "tunnel", "duration": 30.0}).json()
    queued = client.post("/runs", json={"preset": "hover", "duration": 5.0}).json()
    assert client.delete(f"/runs/{queued['id']}").json()["status"] == "cancelled"
    s = wait_for(client, bad["id"])
    assert s["status"] == "diverged" and "diverged" in s["error"]
    assert client.get(f"/runs/{bad['id']}/recording").status_code == 200  # partial record
    end = time.time() + 60
    while client.get(f"/runs/{slow['id']}").json()["status"] != "running":
        assert time.time() < end
        time.sleep(0.1)
    assert client.delete(f"/runs/{slow['id']}").json()["status"] == "cancelled"
    assert client.get("/runs/nope").status_code == 404
    assert client.get("/runs/../../etc").status_code == 404
    assert client.post("/runs", json={"preset": "hover", "duration": 1e9}).status_code == 422


def test_no_endpoint_answers_500_to_odd_input(client):
    odd = [("post", "/sim/advance", "not json"), ("patch", "/gains", [1, 2]),
           ("post", "/gusts", {"kind": "tornado"}), ("put", "/wind", {"steady": "calm"}),
           ("post", "/scenario", '{"scenario": {"duration": Infinity}}'),
           ("put", "/wind", '{"steady": [NaN, 0, 0]}'),
           ("post", "/runs", {"scenario": {"controller": {"rate": -1}}})]
    for method, path, body in odd:
        kw = ({"content": body, "headers": {"content-type": "application/json"}}
              if isinstance(body, str) else {"json": body})
        r = getattr(client, method)(path, **kw)
        assert 400 <= r.status_code < 500, (path, r.status_code, r.text)
        assert "detail" in r.json()
    assert json.loads(client.get("/openapi.json").text)["info"]["title"] == "flycore"


def test_paths_in_documents_may_only_name_uploaded_files(server, client):
    data = server[3]
    (data / "files").mkdir(exist_ok=True)
    inside = data / "files" / "wingbeat.txt"
    phase = np.linspace(0, 1, 100, endpoint=False)
    # A sinusoidal wingbeat (degrees): stroke ±70°, rotation 90 ± 45°, no deviation.
    np.savetxt(inside, np.c_[70 * np.cos(2 * np.pi * phase),
                             90 + 45 * np.sin(2 * np.pi * phase), 0 * phase])
    r = client.post("/scenario", json={"scenario": {"kinematics": {"table": str(inside)}}})
    assert r.status_code == 200, r.text
    assert client.get("/scenario").json()["kinematics"]["table"] == str(inside)


def test_a_full_run_queue_answers_429_and_keeps_what_is_queued(server, tmp_path):
    _, session, _, data = server
    stalled = RunManager(tmp_path / "runs", workers=0, max_queued=2)  # nothing starts
    try:
        client = TestClient(create_app(session, stalled, data))
        ids = [client.post("/runs", json={"preset": "hover"}).json()["id"] for _ in range(2)]
        full = client.post("/runs", json={"preset": "hover"})
        assert full.status_code == 429 and "2 runs are already queued" in full.json()["detail"]
        assert [r["id"] for r in client.get("/runs").json()] == sorted(ids, reverse=True)
        assert all(r["status"] == "queued" for r in client.get("/runs").json())
    finally:
        stalled.close()


def test_a_killed_worker_leaves_a_readable_partial_recording(server, client):
    import os
    import signal

    _, _, runs, _ = server
    run = client.post("/runs", json={"preset": "hover", "duration": 30.0}).json()
    end = time.time() + 120
    while client.get(f"/runs/{run['id']}").json()["progress"] < 0.01:  # ≥ 0.3 s simulated
        assert time.time() < end
        time.sleep(0.1)
    os.kill(runs._running[run["id"]][0].pid, signal.SIGKILL)  # a crash, not a cancel
    s = wait_for(client, run["id"])
    assert s["status"] == "failed" and "-9" in s["error"], s
    rec = csv_table(client.get(f"/runs/{run['id']}/recording").text)
    print(f"killed at progress {s['progress']:.3f}: {len(rec['t'])} rows kept, "
          f"t ≤ {rec['t'][-1]:.3f} s")
    assert len(rec["t"]) > 100 and np.all(np.diff(rec["t"]) > 0)
    again = client.post("/runs", json={"preset": "hover", "duration": 0.02}).json()
    assert wait_for(client, again["id"])["status"] == "done"  # the next run works


def test_a_sweep_over_rest_runs_on_dask_and_returns_its_table(server, tmp_path):
    from flycore_server.sweeps import SweepManager

    _, session, runs, data = server
    sweeps = SweepManager(tmp_path / "sweeps", workers=1)
    try:
        client = TestClient(create_app(session, runs, data, sweeps=sweeps))
        doc = {"name": "gusts", "base": "hover", "set": {"duration": 0.3},
               "axes": [{"name": "gust", "values": [0.1, 0.4]}],
               "derived": {"wind.gusts": "[{'kind': 'step', 'start': 0.05, "
                                         "'velocity': [0, 0, -gust]}]"},
               "metrics": {"altitude_loss": {"kind": "max_deviation", "signal": "z"}}}
        r = client.post("/sweeps", json=doc)
        assert r.status_code == 202, r.text
        sweep_id = r.json()["id"]
        end = time.time() + 300
        while (s := client.get(f"/sweeps/{sweep_id}").json())["status"] == "running":
            assert time.time() < end
            time.sleep(0.5)
        assert s["status"] == "done" and s["total"] == 2 and s["failed"] == 0, s
        csv = client.get(f"/sweeps/{sweep_id}/results").text
        assert csv.splitlines()[0].count(",") >= 4 and len(csv.splitlines()) == 3
        table = pq.read_table(io.BytesIO(client.get(
            f"/sweeps/{sweep_id}/results", params={"format": "parquet"}).content)).to_pydict()
        print({k: table[k] for k in ("gust", "altitude_loss", "status")})
        loss = dict(zip(table["gust"], table["altitude_loss"], strict=True))
        assert loss[0.4] > loss[0.1] > 0  # a stronger downward gust sinks the fly more
        assert client.get("/sweeps/nope").status_code == 404
        bad = client.post("/sweeps", json={**doc, "base": "/etc/passwd"})
        assert bad.status_code == 422 and bad.json()["field"] == "base"
        code = client.post("/sweeps", json={**doc, "metrics": {"x": {"kind": "os:system"}}})
        assert code.status_code == 422 and code.json()["field"] == "metrics.x.kind"
    finally:
        sweeps.close()
