"""Provenance in every recording — `flycore run` (CSV sidecar, Parquet metadata), the live
session's recording over the API, `/runs` (salvaged partial runs too) and sweeps'
recordings — and `flycore run --from RECORDING`, whose rerun records the same data."""

from __future__ import annotations

import datetime as dt
import io
import json
import platform
import subprocess
from pathlib import Path

import numba
import numpy as np
import pyarrow.parquet as pq
import pytest
from in_process import app_parts, wait_for

from flycore import cli, provenance
from flycore import scenario as scn

REPO = Path(__file__).resolve().parent.parent
OVERRIDE = "controller.forward_velocity.setpoint=0.2"


def check_record(record: dict, expected: scn.Scenario, source: str) -> None:
    """Every field the issue names, checked against what ran and against the running
    software itself (not against flycore.provenance's own helpers)."""
    assert record["source"] == source
    assert record["flycore"]["version"] == __import__("flycore").__version__
    head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True,
                          text=True)
    if head.returncode == 0:  # this suite runs from a checkout
        assert record["flycore"]["git_commit"] == head.stdout.strip()
        assert isinstance(record["flycore"]["git_dirty"], bool)
    v = record["versions"]
    assert (v["numpy"], v["numba"], v["python"]) == (np.__version__, numba.__version__,
                                                     platform.python_version())
    assert v["dartpy"] and v["platform"]
    created = dt.datetime.fromisoformat(record["created"].replace("Z", "+00:00"))
    assert abs((dt.datetime.now(dt.UTC) - created).total_seconds()) < 300
    # The embedded document re-validates and is exactly what ran.
    again = scn.validate(record["scenario"])
    assert again.model_dump(mode="json") == expected.model_dump(mode="json")
    assert record["seed"] == expected.seed


def data_of(path: Path) -> dict[str, np.ndarray]:
    if path.suffix == ".parquet":
        table = pq.read_table(path)
        return {n: table.column(n).to_numpy() for n in table.column_names}
    return {"text": path.read_bytes()}  # CSV: the data file, byte for byte


def assert_same_data(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for k in a:
        if isinstance(a[k], bytes):
            assert a[k] == b[k]
        else:
            assert np.array_equal(a[k], b[k], equal_nan=True), k


# --- flycore run -----------------------------------------------------------------------

@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_flycore_run_records_its_provenance_and_reruns_from_it_bit_for_bit(tmp_path, suffix):
    first = tmp_path / f"first{suffix}"
    assert cli.main(["run", "hover", "--duration", "0.02", "--seed", "7", "--set", OVERRIDE,
                     "--out", str(first)]) == 0
    if suffix == ".csv":
        assert provenance.sidecar(first) == tmp_path / "first.provenance.json"
        assert provenance.sidecar(first).exists()
    record = provenance.read(first)
    ran = scn.load("hover", [OVERRIDE], duration=0.02, seed=7)
    check_record(record, ran, "flycore run")
    assert record["scenario"]["controller"]["forward_velocity"]["setpoint"] == 0.2
    assert record["seed"] == 7

    rerun = tmp_path / f"rerun{suffix}"
    assert cli.main(["run", "--from", str(first), "--out", str(rerun)]) == 0
    assert_same_data(data_of(first), data_of(rerun))
    assert provenance.read(rerun)["scenario"] == record["scenario"]


def test_simulation_save_records_provenance_and_refuses_a_rerun_after_set(tmp_path, capsys):
    from flycore.simulation import Simulation

    ran = scn.load("hover", [OVERRIDE], duration=0.02, seed=3)
    sim = Simulation(ran)
    sim.run()
    plain = tmp_path / "python.parquet"
    sim.save(plain)
    check_record(provenance.read(plain), ran, "python")
    rerun = tmp_path / "rerun.parquet"
    assert cli.main(["run", "--from", str(plain), "--out", str(rerun)]) == 0
    assert_same_data(data_of(plain), data_of(rerun))

    changed = Simulation(scn.load("hover", duration=0.02))
    changed.advance(0.01)
    changed.set("controller.forward_velocity.setpoint", 0.2)
    changed.run()
    later = tmp_path / "changed.csv"
    changed.save(later)
    record = provenance.read(later)
    assert record["set_calls"] == 1
    assert record["scenario"]["controller"]["forward_velocity"]["setpoint"] == 0.2
    capsys.readouterr()
    assert cli.main(["run", "--from", str(later), "--out", str(tmp_path / "x.csv")]) == 2
    assert "Simulation.set" in capsys.readouterr().err


def test_other_flags_apply_on_top_of_from(tmp_path):
    first = tmp_path / "first.parquet"
    cli.main(["run", "hover", "--duration", "0.02", "--set", OVERRIDE, "--out", str(first)])
    second = tmp_path / "second.parquet"
    assert cli.main(["run", "--from", str(first), "--duration", "0.01", "--set",
                     "controller.forward_velocity.setpoint=-0.1", "--out", str(second)]) == 0
    doc = provenance.read(second)["scenario"]
    assert doc["duration"] == 0.01
    assert doc["controller"]["forward_velocity"]["setpoint"] == -0.1
    assert len(pq.read_table(second)) == 21  # 0.01 s every 0.5 ms, t = 0 included


def test_from_refuses_a_recording_without_provenance_or_beside_a_scenario(tmp_path, capsys):
    bare = tmp_path / "bare.csv"
    bare.write_text("t,x\n0,0\n")
    assert cli.main(["run", "--from", str(bare)]) == 2
    assert "no provenance sidecar bare.provenance.json" in capsys.readouterr().err
    good = tmp_path / "good.parquet"
    cli.main(["run", "hover", "--duration", "0.01", "--out", str(good)])
    assert cli.main(["run", "hover", "--from", str(good)]) == 2
    assert "not both" in capsys.readouterr().err


def test_from_refuses_a_table_that_changed_since_the_recording(tmp_path, capsys):
    table = tmp_path / "track.csv"
    table.write_text("t,x,y,z,roll,pitch,yaw\n" + "".join(
        f"{k * 0.01},{k * 0.003},0,0,0,0.8,0\n" for k in range(5)))
    out = tmp_path / "run.parquet"
    assert cli.main(["run", "hover", "--duration", "0.02", "--set", "controller=null",
                     "--set", "body_motion.kind=trajectory", "--set",
                     f"body_motion.table={table}", "--out", str(out)]) == 0
    assert provenance.read(out)["files"]["body_motion.table"]["path"] == str(table)
    table.write_text(table.read_text().replace("0.8", "0.7"))
    assert cli.main(["run", "--from", str(out)]) == 2
    assert "changed since the recording" in capsys.readouterr().err


# --- the server: live recording and /runs ------------------------------------------------

@pytest.fixture(scope="module")
def server(tmp_path_factory):
    with app_parts(tmp_path_factory.mktemp("data"), window=30.0) as (client, _, runs):
        yield client, runs


def test_the_live_recording_carries_its_changes_and_reruns_bit_for_bit(server, tmp_path):
    """Gains patched, a gust and a torque pulse added and a reset between advances: the
    recording's provenance holds the live scenario as it stands, the document as loaded
    and each change with its step, and `--from` replays them into the same data."""
    client, _ = server
    loaded = client.post("/scenario", json={"preset": "hover", "overrides": {"duration": 1.0}})
    assert loaded.status_code == 200
    client.post("/sim/advance", json={"duration": 0.01})
    client.patch("/gains", json={"forward_velocity": {"setpoint": 0.2}})
    client.post("/sim/advance", json={"duration": 0.01})
    client.post("/sim/reset")
    client.post("/sim/advance", json={"duration": 0.005})
    client.post("/gusts", json={"kind": "step", "velocity": [0, 0.2, 0]})
    client.post("/perturbations", json={"axis": "pitch", "torque": 1e-9, "duration": 0.003})
    client.post("/sim/advance", json={"duration": 0.01})
    live = tmp_path / "live.parquet"
    live.write_bytes(client.get("/recording", params={"format": "parquet"}).content)

    record = provenance.read(live)
    check_record(record, scn.validate(client.get("/scenario").json()), "server session")
    assert record["scenario"]["controller"]["forward_velocity"]["setpoint"] == 0.2
    assert record["initial_scenario"]["controller"]["forward_velocity"]["setpoint"] == 0.0
    ops = [(c["op"], c.get("path")) for c in record["changes"]]
    assert ops == [("set", "controller"), ("reset", None), ("set", "wind.gusts"),
                   ("set", "perturbations")]
    assert [c["step"] for c in record["changes"]] == [400, 800, 200, 200]  # dt = 25 µs
    assert record["steps"] == 600
    assert client.get("/recording/provenance").json()["changes"] == record["changes"]
    csv = client.get("/recording", params={"format": "csv"})
    assert csv.status_code == 200 and csv.text.startswith("t,")

    rerun = tmp_path / "rerun.parquet"
    assert cli.main(["run", "--from", str(live), "--out", str(rerun)]) == 0
    assert_same_data(data_of(live), data_of(rerun))
    assert provenance.read(rerun)["changes"] == record["changes"]


def test_a_runs_recording_carries_the_document_it_ran(server, tmp_path):
    client, _ = server
    run = client.post("/runs", json={"preset": "hover", "duration": 0.02,
                                     "overrides": {"controller.forward_velocity.setpoint": 0.2}})
    done = wait_for(client, run.json()["id"])
    assert done["status"] == "done"
    path = tmp_path / "run.parquet"
    path.write_bytes(client.get(f"/runs/{done['id']}/recording",
                                params={"format": "parquet"}).content)
    record = provenance.read(path)
    check_record(record, scn.load("hover", [OVERRIDE], duration=0.02), "server run")
    assert record["run_id"] == done["id"]
    assert client.get(f"/runs/{done['id']}/provenance").json()["scenario"] == record["scenario"]
    rerun = tmp_path / "rerun.parquet"
    assert cli.main(["run", "--from", str(path), "--out", str(rerun)]) == 0
    assert_same_data(data_of(path), data_of(rerun))


def test_a_salvaged_partial_run_carries_provenance(tmp_path):
    """A worker killed mid-run leaves raw rows; the Parquet made from them says which
    scenario they are of, and that they were salvaged."""
    from flycore.simulation import Simulation
    from flycore_server.runs import salvage

    ran = scn.load("hover", [OVERRIDE], duration=0.02)
    folder = tmp_path / "20260101-000000-abcdef"
    folder.mkdir()
    (folder / "scenario.json").write_text(json.dumps(ran.model_dump(mode="json")))
    sim = Simulation(ran)
    sim.advance(0.01)
    (folder / "columns.json").write_text(json.dumps(sim.columns))
    (folder / "recording.f64").write_bytes(sim.recorder.array().tobytes())
    salvage(folder)
    record = provenance.read(folder / "recording.parquet")
    check_record(record, ran, "server run")
    assert record["salvaged"] is True and record["run_id"] == folder.name
    assert len(pq.read_table(folder / "recording.parquet")) == len(sim.recorder)


# --- sweeps --------------------------------------------------------------------------------

def test_a_sweeps_kept_recording_carries_the_points_document():
    from flycore.sweep import run_point

    point = scn.load("hover", [OVERRIDE], duration=0.01)
    result = run_point(point.model_dump(mode="json"), {}, keep_recording=True)
    assert result["status"] == "ok", result["error"]
    table = pq.read_table(io.BytesIO(result["recording"]))
    record = json.loads(table.schema.metadata[provenance.METADATA_KEY])
    check_record(record, point, "sweep")
    assert record["scenario"]["controller"]["forward_velocity"]["setpoint"] == 0.2


def test_from_refuses_a_live_recording_whose_change_log_is_incomplete(tmp_path, capsys):
    path = tmp_path / "run.parquet"
    cli.main(["run", "hover", "--duration", "0.01", "--out", str(path)])
    table = pq.read_table(path)
    record = provenance.read(path)
    record.update(initial_scenario=record["scenario"], changes=[], changes_dropped=3,
                  steps=400)
    pq.write_table(provenance.attach(table, record), path)
    assert cli.main(["run", "--from", str(path)]) == 2
    assert "3 not kept" in capsys.readouterr().err


def test_a_shortened_rerun_of_a_live_recording_is_its_first_rows(server, tmp_path):
    """--duration on top of a live recording: the changes before the new end are
    replayed, the later ones left out, and the rows are the original's first ones."""
    client, _ = server
    client.post("/scenario", json={"preset": "hover"})
    client.post("/sim/advance", json={"duration": 0.01})
    client.patch("/gains", json={"forward_velocity": {"setpoint": 0.2}})
    client.post("/sim/advance", json={"duration": 0.01})
    client.patch("/gains", json={"forward_velocity": {"setpoint": -0.2}})
    client.post("/sim/advance", json={"duration": 0.01})
    live = tmp_path / "live.parquet"
    live.write_bytes(client.get("/recording", params={"format": "parquet"}).content)
    short = tmp_path / "short.parquet"
    assert cli.main(["run", "--from", str(live), "--duration", "0.015", "--out",
                     str(short)]) == 0
    assert [c["step"] for c in provenance.read(short)["changes"]] == [400]
    a, b = data_of(live), data_of(short)
    assert list(a) == list(b)
    for k in a:
        assert np.array_equal(a[k][:len(b[k])], b[k], equal_nan=True), k
    assert len(b["t"]) == 31


def test_a_shortened_rerun_keeps_every_change_before_the_last_reset():
    """Steps count from the last reset: the changes before it all shaped the run, and
    only those after it are cut by a shorter --duration."""
    changes = [{"step": 400, "op": "set"}, {"step": 800, "op": "reset"},
               {"step": 200, "op": "set"}, {"step": 700, "op": "set"}]
    assert provenance.within(changes, 600) == changes[:3]
    assert provenance.within(changes, 100) == changes[:2]
    assert provenance.within(changes[2:], 100) == []


def test_export_and_video_draw_a_recording_in_the_scenario_its_provenance_names(tmp_path):
    """`flycore export`/`video` of a recording: its own scenario, not hover, unless
    --scenario says otherwise."""
    path = tmp_path / "drum.parquet"
    cli.main(["run", "drum", "--duration", "0.01", "--set", "scene_motion.yaw_rate=-1",
              "--out", str(path)])
    drawn = cli._recording_scenario(path, None, [])
    assert drawn.name == "drum" and drawn.scene_motion.yaw_rate == -1
    assert cli._recording_scenario(path, None, ["scene_motion.yaw_rate=3"]
                                   ).scene_motion.yaw_rate == 3
    assert cli._recording_scenario(path, "hover", []).name == "hover"


# --- each REST mutation, one at a time: logged, replayed, and its effect reproduced ------------

MUTATIONS = {
    # name: (method, path, body, the change logged (op, path), a column it moves)
    "wind": ("put", "/wind", {"steady": [0.0, 0.5, 0.0]}, ("set", "wind.steady"), "force_y"),
    "gust": ("post", "/gusts", {"kind": "step", "velocity": [0.0, 0.0, -0.5]},
             ("set", "wind.gusts"), "force_z"),
    "gains": ("patch", "/gains", {"angular_rate": {"gain_pitch": 0.0}}, ("set", "controller"),
              "stroke_mean"),
    "pulse": ("post", "/perturbations", {"axis": "roll", "torque": 2e-9},
              ("set", "perturbations"), "roll_rate"),
    # a reset's effect: the recording is the flight since it, 20 ms from t = 0
    "reset": ("post", "/sim/reset", None, ("reset", None), None),
}


@pytest.mark.parametrize("name", MUTATIONS)
def test_each_live_change_is_logged_and_a_rerun_reproduces_its_effect(server, tmp_path, name):
    """After 10 ms of hover one change, then 20 ms more: the recording's provenance logs
    it at the step it was made (400 at dt = 25 µs), `--from` reruns the recording to the
    same data, and that data is not the unchanged flight's — so the rerun redid it."""
    client, _ = server
    method, path, body, logged, column = MUTATIONS[name]
    assert client.post("/scenario", json={"preset": "hover",
                                          "overrides": {"duration": 1.0}}).status_code == 200
    client.post("/sim/advance", json={"duration": 0.01})
    r = getattr(client, method)(path, **({"json": body} if body is not None else {}))
    assert r.status_code < 300, r.text
    client.post("/sim/advance", json={"duration": 0.02})
    live = tmp_path / "live.parquet"
    live.write_bytes(client.get("/recording", params={"format": "parquet"}).content)
    changes = provenance.read(live)["changes"]
    assert [(c["op"], c.get("path")) for c in changes] == [logged]
    assert changes[0]["step"] == 400

    rerun, plain = tmp_path / "rerun.parquet", tmp_path / "plain.parquet"
    assert cli.main(["run", "--from", str(live), "--out", str(rerun)]) == 0
    assert_same_data(data_of(live), data_of(rerun))
    assert cli.main(["run", "hover", "--duration", "0.03", "--out", str(plain)]) == 0
    ours, unchanged = data_of(rerun), data_of(plain)
    if column is None:
        assert ours["t"][0] == 0.0 and ours["t"][-1] == pytest.approx(0.02)
        assert unchanged["t"][-1] == pytest.approx(0.03)
        return
    n = min(len(ours["t"]), len(unchanged["t"]))
    moved = np.abs(ours[column][:n] - unchanged[column][:n])
    print(f"{name}: largest change of {column} {moved.max():.3g}")
    assert moved.max() > 0, f"{name} left {column} as the unchanged flight has it"


def test_deleting_a_gust_is_logged_and_the_rerun_flies_without_it(server, tmp_path):
    client, _ = server
    client.post("/scenario", json={"preset": "hover", "overrides": {"duration": 1.0}})
    gust = client.post("/gusts", json={"kind": "step", "velocity": [0.0, 0.5, 0.0]}).json()
    client.post("/sim/advance", json={"duration": 0.01})
    assert client.delete(f"/gusts/{gust['id']}").status_code == 204
    client.post("/sim/advance", json={"duration": 0.01})
    live = tmp_path / "live.parquet"
    live.write_bytes(client.get("/recording", params={"format": "parquet"}).content)
    record = provenance.read(live)
    assert [(c["op"], c["path"], c["step"]) for c in record["changes"]] == [
        ("set", "wind.gusts", 0), ("set", "wind.gusts", 400)]
    assert record["changes"][1]["value"] == [] and record["scenario"]["wind"]["gusts"] == []
    rerun = tmp_path / "rerun.parquet"
    assert cli.main(["run", "--from", str(live), "--out", str(rerun)]) == 0
    assert_same_data(data_of(live), data_of(rerun))


def test_loading_a_scenario_starts_a_new_log_from_its_document(server, tmp_path):
    client, _ = server
    client.post("/scenario", json={"preset": "hover"})
    client.patch("/gains", json={"forward_velocity": {"setpoint": 0.2}})
    client.post("/scenario", json={"preset": "forward_step", "overrides": {"duration": 1.0}})
    client.post("/sim/advance", json={"duration": 0.01})
    record = client.get("/recording/provenance").json()
    assert record["changes"] == []
    assert record["initial_scenario"] == scn.load(
        "forward_step", duration=1.0).model_dump(mode="json")
