"""Sweeps on Dask distributed (flycore.sweep): the results table, a separate scheduler
and worker, resume after a kill, and the sweep file's errors.

Scenarios last a quarter of a second so the suite stays short on two cores; every
Dask server listens on 127.0.0.1 and is shut down here.
"""

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from flycore import cli
from flycore import sweep as sw

GUST = ("[{'kind': 'step', 'start': 0.05, 'velocity': [0, amplitude * cos(radians(elevation)),"
        " amplitude * sin(radians(elevation))]}]")


def gust_sweep(**extra) -> dict:
    """Hover hit by a step gust of two speeds, sideways (elevation 0°) or downwards
    (−90°); one extra point with the pitch-rate feedback reversed, which tumbles."""
    doc = {
        "name": "gusts",
        "base": "hover",
        "set": {"duration": 0.25, "record.interval": 0.001},
        "axes": [{"name": "amplitude", "values": [0.1, 0.4]},
                 {"name": "elevation", "values": [0, -90]}],
        "derived": {"wind.gusts": GUST},
        "points": [{"amplitude": 0.1, "elevation": 0,
                    "controller.angular_rate.gain_pitch": -0.008}],
        "metrics": {
            "altitude_loss": {"kind": "max_deviation", "signal": "z", "after": 0.05,
                              "direction": "below"},
            "drift": {"kind": "max_deviation", "signal": "y", "after": 0.05},
            "distance": {"kind": "distance_flown"},
        },
    }
    doc.update(extra)
    return doc


@pytest.fixture(scope="module")
def client():
    from distributed import Client

    cluster = sw.local_cluster(2)
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def gust_results(client, tmp_path_factory):
    out = tmp_path_factory.mktemp("gusts")
    seen = []
    result = sw.run_sweep(gust_sweep(), out, client=client,
                          progress=lambda *a: seen.append(a))
    return out, result, sw.read_table(out), seen


def test_local_cluster_has_two_worker_processes_on_loopback(client):
    info = client.scheduler_info()
    # TLS with the cluster's own certificate: no other account may submit code (F17).
    assert client.scheduler.address.startswith("tls://127.0.0.1:")
    assert len(info["workers"]) == 2
    assert all(a.startswith("tls://127.0.0.1:") for a in info["workers"])
    pids = client.run(os.getpid)
    assert len(set(pids.values())) == 2 and os.getpid() not in pids.values()


def test_two_by_two_gust_sweep_orders_the_losses_and_marks_the_tumble(gust_results):
    out, result, table, seen = gust_results
    rows = {(a, e, g): i for i, (a, e, g) in enumerate(zip(
        table["amplitude"], table["elevation"], table["controller.angular_rate.gain_pitch"],
        strict=True))}
    for i in range(len(table["status"])):
        print({k: table[k][i] for k in table if k != "error"})
    assert len(table["point"]) == result.total == 5
    ok = [rows[(a, e, None)] for a in (0.1, 0.4) for e in (0, -90)]
    assert [table["status"][i] for i in ok] == ["ok"] * 4
    for name in ("altitude_loss", "drift", "distance", "wall_s"):
        assert all(math.isfinite(table[name][i]) and table[name][i] >= 0 for i in ok)

    def metric(name, amplitude, elevation):
        return table[name][rows[(amplitude, elevation, None)]]

    # A downward gust pushes the fly down, the more the stronger it is; a sideways one
    # pushes it sideways, the more the stronger; a 0.4 m/s downward gust costs more
    # height than a sideways gust of the same speed.
    assert metric("altitude_loss", 0.4, -90) > 2 * metric("altitude_loss", 0.1, -90)
    assert metric("drift", 0.4, 0) > 2 * metric("drift", 0.1, 0)
    assert metric("altitude_loss", 0.4, -90) > metric("altitude_loss", 0.4, 0)
    assert metric("distance", 0.4, 0) > metric("distance", 0.1, 0)
    tumble = rows[(0.1, 0, -0.008)]
    assert table["status"][tumble] == "diverged"
    assert "tumbled" in table["error"][tumble] or "non-finite" in table["error"][tumble]
    assert result.diverged == 1 and result.failed == 0
    # Progress: from (0 done, 5, 0 failed) up to all five.
    assert seen[0] == (0, 5, 0) and seen[-1] == (5, 5, 0)


def test_plot_sweep_draws_a_heat_map_and_a_line(gust_results, capsys, monkeypatch):
    """What is drawn, captured at matplotlib's calls: the heat map's cells are the mean
    metric of the points that ran ok at each (amplitude, elevation) — the tumbling extra
    point left out of its cell — and the line is the mean over elevations per amplitude,
    both computed here from the results table."""
    import matplotlib.axes

    drawn = {}
    real_mesh, real_plot = matplotlib.axes.Axes.pcolormesh, matplotlib.axes.Axes.plot

    def mesh(self, *args, **kw):  # the first call; the colour bar draws with it too
        drawn.setdefault("grid", np.ma.filled(args[2], np.nan))
        return real_mesh(self, *args, **kw)

    def plot(self, *args, **kw):
        drawn.setdefault("lines", {})[kw.get("label")] = (np.asarray(args[0]),
                                                          np.asarray(args[1]))
        return real_plot(self, *args, **kw)

    monkeypatch.setattr(matplotlib.axes.Axes, "pcolormesh", mesh)
    monkeypatch.setattr(matplotlib.axes.Axes, "plot", plot)
    out, _, table, _ = gust_results
    ok = np.array(table["status"]) == "ok"
    amp, elev = np.array(table["amplitude"], float), np.array(table["elevation"], float)

    def mean(metric, **where):
        sel = ok.copy()
        for col, v in where.items():
            sel &= {"amplitude": amp, "elevation": elev}[col] == v
        return float(np.mean(np.array(table[metric], float)[sel]))

    assert cli.main(["plot-sweep", str(out), "--metric", "altitude_loss"]) == 0
    heat = Path(capsys.readouterr().out.strip())
    by_hand = [[mean("altitude_loss", amplitude=a, elevation=e) for a in (0.1, 0.4)]
               for e in (-90, 0)]  # rows: elevation ascending; columns: amplitude
    np.testing.assert_allclose(drawn["grid"], by_hand, rtol=1e-12)
    line = out / "line.png"
    assert cli.main(["plot-sweep", str(out), "--metric", "drift", "--axes", "amplitude",
                     "--png", str(line)]) == 0
    keys, means = drawn["lines"]["mean"]
    assert list(keys) == [0.1, 0.4]
    np.testing.assert_allclose(means, [mean("drift", amplitude=a) for a in (0.1, 0.4)],
                               rtol=1e-12)
    for png in (heat, line):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert cli.main(["plot-sweep", str(out), "--metric", "lift"]) == 2
    assert "not a metric of this sweep" in capsys.readouterr().err


def test_torque_pulse_sweep_turns_the_fly_in_proportion_to_the_impulse(client, tmp_path):
    # A 5 ms yaw pulse (the scenario's `perturbations`, as in Ristroph et al. 2010) is
    # short against the yaw loop: the turn it leaves grows linearly with the torque, and
    # the peak yaw rate stays below the undamped impulse response τΔt / I_zz.
    doc = {"base": "hover", "set": {"duration": 0.25, "record.interval": 0.001,
                                    "perturbations": [{"axis": "yaw", "torque": 0.0,
                                                       "start": 0.05, "duration": 0.005}]},
           "axes": [{"field": "perturbations.0.torque", "values": [0.5e-9, 1e-9]}],
           "metrics": {"turn": {"kind": "max_deviation", "signal": "yaw", "after": 0.05},
                       "peak_rate": {"kind": "max_deviation", "signal": "yaw_rate",
                                     "after": 0.05, "direction": "above"},
                       "recovery": {"kind": "recovery_time", "signal": "yaw_rate",
                                    "start": 0.05, "band": 1.0}}}
    sw.run_sweep(doc, tmp_path, client=client)
    table = sw.read_table(tmp_path)
    print(table)
    assert table["status"] == ["ok", "ok"]
    assert table["turn"][1] / table["turn"][0] == pytest.approx(2.0, rel=0.1)
    i_zz = 4.68e-13  # kg·m², the default body's yaw inertia (`flycore info hover`)
    bound = 1e-9 * 0.005 / i_zz  # 10.7 rad/s
    assert 0.5 * bound < table["peak_rate"][1] < bound
    # The rate loop takes it back (within ±1 rad/s: the steering strokes that restore the
    # heading ripple the yaw rate by ±0.6 rad/s) within 150 ms, slower than the ≈ 60 ms
    # of flies (Ristroph et al. 2010): hover's gains trade stiffness for damping.
    assert 0 < table["recovery"][1] < 0.15


def test_rerunning_a_finished_sweep_runs_nothing(gust_results, client):
    out, first, table, _ = gust_results
    again = sw.run_sweep(gust_sweep(), out, client=client)
    assert again.ran == 0 and again.total == first.total
    assert sw.read_table(out)["wall_s"] == table["wall_s"]  # the same results, not reruns


def test_a_killed_sweep_resumes_with_only_the_rest(tmp_path, client):
    sweep = gust_sweep(axes=[{"name": "amplitude", "values": [0.05, 0.1, 0.15, 0.2, 0.25,
                                                              0.3]}],
                       set={"duration": 0.15, "record.interval": 0.001},
                       derived={"wind.gusts": GUST.replace("elevation", "0")}, points=[],
                       metrics={"drift": {"kind": "max_deviation", "signal": "y"}})
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(sweep))
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "flycore", "sweep", str(path), "--out",
                             str(out), "--workers", "1"], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not list((out / "points").glob("*.json")):
            assert proc.poll() is None, "the sweep ended before it was killed"
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep, its cluster and its worker
        proc.wait()
    finished = {p.name: p.read_text() for p in (out / "points").glob("*.json")}
    assert 1 <= len(finished) < 6
    result = sw.run_sweep(path, out, client=client)
    assert result.ran == 6 - len(finished)
    assert result.total == 6 and result.failed == 0
    for name, text in finished.items():
        assert (out / "points" / name).read_text() == text  # not run again
    table = sw.read_table(out)
    assert table["index"] == list(range(6)) and table["status"] == ["ok"] * 6
    assert all(math.isfinite(d) for d in table["drift"])


@pytest.fixture
def dask_servers(tmp_path):
    """`dask scheduler` and one `dask worker`, separate processes on loopback."""
    dask = Path(sys.executable).with_name("dask")
    address_file = tmp_path / "scheduler.json"
    procs = [subprocess.Popen([str(dask), "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--dashboard-address", "127.0.0.1:0", "--scheduler-file",
                               str(address_file)], stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while not address_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(address_file.read_text())["address"]
        procs.append(subprocess.Popen([str(dask), "worker", address, "--nthreads", "1",
                                       "--host", "127.0.0.1", "--dashboard-address",
                                       "127.0.0.1:0", "--no-nanny"],
                                      stderr=subprocess.DEVNULL))
        yield address
    finally:
        for p in reversed(procs):
            p.send_signal(signal.SIGINT)
        for p in reversed(procs):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def test_sweep_runs_against_a_separate_dask_scheduler_and_worker(dask_servers, tmp_path):
    assert dask_servers.startswith("tcp://127.0.0.1:")
    sweep = gust_sweep(axes=[{"name": "amplitude", "values": [0.1, 0.4]}],
                       derived={"wind.gusts": GUST.replace("elevation", "0")}, points=[],
                       set={"duration": 0.15, "record.interval": 0.001},
                       metrics={"drift": {"kind": "max_deviation", "signal": "y"}})
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(sweep))
    out = tmp_path / "out"
    assert cli.main(["sweep", str(path), "--out", str(out), "--scheduler", dask_servers,
                     "--keep-recordings"]) == 0
    table = sw.read_table(out)
    assert table["status"] == ["ok", "ok"]
    assert table["drift"][1] > table["drift"][0] > 0
    import pyarrow.parquet as pq

    recording = pq.read_table(out / "recordings" / f"{table['point'][1]}.parquet")
    y = recording.column("y").to_numpy()
    assert np.max(np.abs(y - y[0])) == pytest.approx(table["drift"][1], rel=0.05)


def test_random_axes_are_seeded_and_within_their_bounds():
    doc = {"base": "hover", "samples": 50, "seed": 7,
           "axes": [{"field": "wind.steady", "values": [[0, 0, 0], [0.1, 0, 0]]},
                    {"field": "controller.angular_rate.gain_pitch", "uniform": [0.004, 0.012]},
                    {"name": "g", "log_uniform": [1e-3, 1e-1]},
                    {"name": "c", "choice": ["a", "b"]}]}
    sets = sw.parameter_sets(sw.load_sweep(doc))
    assert len(sets) == 100 and sets == sw.parameter_sets(sw.load_sweep(doc))
    gains = np.array([p["controller.angular_rate.gain_pitch"] for p in sets])
    g = np.array([p["g"] for p in sets])
    assert gains.min() >= 0.004 and gains.max() < 0.012 and g.min() >= 1e-3 and g.max() < 0.1
    # log-uniform: the median sits near the geometric mean of the bounds (1e-2).
    assert 10 ** np.median(np.log10(g)) == pytest.approx(1e-2, rel=0.5)
    assert {p["c"] for p in sets} == {"a", "b"}
    other = sw.parameter_sets(sw.load_sweep({**doc, "seed": 8}))
    assert [p["g"] for p in other] != list(g)


def test_sweep_file_errors_name_the_field(tmp_path):
    with pytest.raises(sw.SweepError, match=r"axes\.0.*exactly one of values"):
        sw.load_sweep({"base": "hover", "axes": [{"field": "seed", "values": [1],
                                                  "uniform": [0, 1]}]})
    with pytest.raises(sw.SweepError, match="metrics.s .*settling_time.*band"):
        sw.load_sweep({"base": "hover", "metrics": {"s": {"kind": "settling_time",
                                                          "signal": "z", "target": 0}}})
    with pytest.raises(sw.SweepError, match="base: .*no scenario file or preset"):
        sw.plan(sw.load_sweep({"base": "hovr", "axes": [{"field": "seed", "values": [1]}]}))
    with pytest.raises(sw.SweepError, match="controller.angular_rate.gain_ptch"):
        sw.plan(sw.load_sweep({"base": "hover", "axes": [
            {"field": "controller.angular_rate.gain_ptch", "values": [0.1]}]}))
    with pytest.raises(sw.SweepError, match="uses 'amplitud'"):
        sw.plan(sw.load_sweep({"base": "hover", "axes": [{"name": "amplitude", "values": [1]}],
                               "derived": {"wind.steady": "[amplitud, 0, 0]"}}))
    with pytest.raises(sw.SweepError, match="is not allowed"):
        sw.evaluate("__import__('os')", {})
    path = tmp_path / "bad.yaml"
    path.write_text("base: hover\naxes: [{field: duration, values: [0.1]}]\nmetric: {}\n")
    assert cli.main(["sweep", str(path), "--out", str(tmp_path / "o")]) == 2


def test_a_point_that_does_not_validate_is_failed_and_the_rest_run(tmp_path, client):
    doc = {"base": "hover", "set": {"duration": 0.02},
           "axes": [{"field": "dt", "values": [2.5e-5, 1.0]}],
           "metrics": {"z": {"kind": "max_deviation", "signal": "z"}}}
    result = sw.run_sweep(doc, tmp_path, client=client)
    table = sw.read_table(tmp_path)
    assert table["status"] == ["ok", "failed"] and result.failed == 1
    assert "dt" in table["error"][1] and math.isnan(table["z"][1])


DOCS = Path(__file__).resolve().parent.parent / "docs"


def test_the_sweep_files_in_the_docs_load_and_every_point_validates():
    blocks = re.findall(r"```yaml\n(.*?)```", (DOCS / "sweeps.md").read_text(), flags=re.S)
    documents = [yaml.safe_load(b) for b in blocks if b.startswith(("name:", "base:"))]
    files = sorted((DOCS / "sweeps").glob("*.yaml"))
    assert len(documents) == 2 and files
    for source in [*documents, *files]:
        points = sw.plan(sw.load_sweep(source))
        assert all(p.error is None for p in points)
    gusts = sw.plan(sw.load_sweep(DOCS / "sweeps" / "gust_robustness.yaml"))
    assert len(gusts) == 5 * 8
    # direction 90°: the gust blows to the fly's left (+y) at the point's speed.
    left = next(p for p in gusts if p.params == {"amplitude": 0.3, "direction_deg": 90})
    velocity = left.document["wind"]["gusts"][0]["velocity"]
    assert velocity == pytest.approx([0.0, 0.3, 0.0], abs=1e-12)


def test_gust_robustness_map_is_mirror_symmetric_and_a_side_gust_costs_most():
    """docs/sweeps.md's reading of its map, on the sweep file's own points run in-process
    (`run_point`, no cluster; 7 of its 40 runs, ≈ 0.6 s of CPU each): a gust mirrored
    about the long axis (45°/315°; the other pairs by the same symmetry) costs the same
    height (to 0.1 %), the fly rides out every one of them at 0.5 m/s, a side gust (90°)
    costs the most and a tailwind (0°) the least, and a head-on one more at 0.5 than at
    0.1 m/s."""
    sweep = sw.load_sweep(DOCS / "sweeps" / "gust_robustness.yaml")
    points = {(p.params["amplitude"], p.params["direction_deg"]): p for p in sw.plan(sweep)}
    metrics = {"altitude_loss": sweep.metrics["altitude_loss"]}
    loss, status = {}, {}
    for key in [(0.5, d) for d in (0, 45, 90, 135, 180, 315)] + [(0.1, 180)]:
        result = sw.run_point(points[key].document, metrics)
        assert result["status"] in ("ok", "diverged"), result["error"]
        loss[key], status[key] = result["metrics"]["altitude_loss"], result["status"]
    print(", ".join(f"{a} m/s {d}°: {v * 1e3:.4f} mm ({status[a, d]})"
                    for (a, d), v in loss.items()))
    assert set(status.values()) == {"ok"}
    assert loss[(0.5, 315)] == pytest.approx(loss[(0.5, 45)], rel=1e-3)
    strong = {d: loss[(0.5, d)] for d in (0, 45, 90, 135, 180)}
    assert max(strong, key=strong.get) == 90 and min(strong, key=strong.get) == 0
    assert loss[(0.5, 180)] > loss[(0.1, 180)]


# --- every axis kind against hand-computed points and sample statistics -------------------

def test_a_grid_is_the_product_of_its_axes_first_axis_slowest_then_the_points():
    doc = {"base": "hover",
           "axes": [{"field": "controller.forward_velocity.setpoint", "values": [0.1, 0.2]},
                    {"field": "wind.steady", "values": [[0, 0, 0], [0, 0.1, 0], [0.2, 0, 0]]}],
           "points": [{"controller.forward_velocity.setpoint": 0.5, "wind.steady": [0, 0, 1]}]}
    points = sw.plan(sw.load_sweep(doc))
    by_hand = [(s, w) for s in (0.1, 0.2) for w in ([0, 0, 0], [0, 0.1, 0], [0.2, 0, 0])]
    by_hand.append((0.5, [0, 0, 1]))
    assert [(p.document["controller"]["forward_velocity"]["setpoint"],
             list(p.document["wind"]["steady"])) for p in points] == by_hand
    assert [p.index for p in points] == list(range(7))


N = 4000


@pytest.mark.parametrize("axis, mean, sd", [
    ({"uniform": [0.004, 0.012]}, 0.008, 0.008 / 12 ** 0.5),  # (a+b)/2, (b−a)/√12
    ({"normal": [0.3, 0.05]}, 0.3, 0.05),
    # log-uniform: ln x uniform on [ln a, ln b)
    ({"log_uniform": [1e-3, 1e-1]}, math.log(1e-2), math.log(100) / 12 ** 0.5),
])
def test_random_draws_have_their_distributions_mean_and_spread(axis, mean, sd):
    doc = {"base": "hover", "samples": N, "seed": 3, "axes": [{"name": "x", **axis}]}
    x = np.array([p["x"] for p in sw.parameter_sets(sw.load_sweep(doc))])
    if "log_uniform" in axis:
        assert x.min() >= 1e-3 and x.max() < 1e-1
        x = np.log(x)
    if "uniform" in axis:
        assert x.min() >= 0.004 and x.max() < 0.012
    assert len(x) == N
    # four standard errors of the mean and of the standard deviation (≈ sd/√(2N))
    assert x.mean() == pytest.approx(mean, abs=4 * sd / N ** 0.5)
    assert x.std(ddof=1) == pytest.approx(sd, abs=4 * sd / (2 * N) ** 0.5)


def test_choice_draws_each_option_about_equally_often():
    doc = {"base": "hover", "samples": N, "seed": 5,
           "axes": [{"name": "c", "choice": ["a", "b", "c", "d"]}]}
    picks = [p["c"] for p in sw.parameter_sets(sw.load_sweep(doc))]
    for option in "abcd":  # binomial(N, 1/4): ± 4 standard deviations
        assert picks.count(option) == pytest.approx(N / 4, abs=4 * (N * 3 / 16) ** 0.5)


def test_derived_fields_are_the_expressions_of_the_axes_values():
    doc = {"base": "hover",
           "axes": [{"name": "speed", "values": [0.1, 0.4]},
                    {"name": "angle", "values": [0.0, 90.0]}],
           "derived": {"wind.gusts": "[{'kind': 'step', 'start': 0.05, 'velocity': "
                                     "[speed * cos(radians(angle)), "
                                     "speed * sin(radians(angle)), 0]}]",
                       "controller.forward_velocity.setpoint": "2 * speed"}}
    points = sw.plan(sw.load_sweep(doc))
    for p, (speed, angle) in zip(points, [(0.1, 0), (0.1, 90), (0.4, 0), (0.4, 90)],
                                 strict=True):
        gust = p.document["wind"]["gusts"][0]
        a = math.radians(angle)
        assert gust["kind"] == "step" and gust["start"] == 0.05
        np.testing.assert_allclose(gust["velocity"], [speed * math.cos(a),
                                                      speed * math.sin(a), 0], atol=1e-15)
        assert p.document["controller"]["forward_velocity"]["setpoint"] == \
            pytest.approx(2 * speed)


def test_editing_one_axis_value_changes_only_the_points_that_use_it():
    """Resume reruns a point whose id changed: ids are of the point's scenario, so an
    edit of one grid value renews that value's points and keeps the rest."""
    doc = {"base": "hover", "set": {"duration": 0.1},
           "axes": [{"field": "controller.forward_velocity.setpoint", "values": [0.1, 0.2]},
                    {"field": "wind.steady", "values": [[0, 0, 0], [0, 0.1, 0]]}],
           "metrics": {"z": {"kind": "rms", "signal": "z"}}}
    before = {tuple(map(str, p.params.values())): p.id for p in sw.plan(sw.load_sweep(doc))}
    doc["axes"][0]["values"] = [0.1, 0.3]
    after = {tuple(map(str, p.params.values())): p.id for p in sw.plan(sw.load_sweep(doc))}
    kept = set(before.values()) & set(after.values())
    assert kept == {before[("0.1", "[0, 0, 0]")], before[("0.1", "[0, 0.1, 0]")]}
    doc["metrics"]["z"]["signal"] = "x"  # another metric: every point is new
    assert not set(after.values()) & {p.id for p in sw.plan(sw.load_sweep(doc))}


# --- bounds a server relies on (SECURITY.md, F2, F7, F24) ---------------------------

def test_the_point_count_is_known_before_planning():
    for doc in ({"axes": [{"name": "a", "values": [1, 2, 3]}, {"name": "b", "values": [1, 2]}]},
                {"axes": [{"name": "a", "values": [1, 2]}, {"name": "r", "uniform": [0, 1]}],
                 "samples": 4, "points": [{"a": 5}]},
                {"points": [{"duration": 0.1}, {"duration": 0.2}]}):
        sweep = sw.load_sweep({"base": "hover", **doc})
        assert sw.count_points(sweep) == len(sw.parameter_sets(sweep))
    sweep = sw.load_sweep({"base": "hover", "axes": [
        {"name": n, "values": list(range(1000))} for n in "abc"]})
    assert sw.count_points(sweep) == 10**9  # without making a billion points


@pytest.mark.parametrize("expression", ["7**10**8", "9**9**9", "'x'*10**10", "[0]*10**9",
                                        "10**300*10**300", "1/0", "sqrt(-1)", "exp(1000)",
                                        "a+'x'", "x" * 1001])
def test_expressions_that_would_take_the_server_are_sweep_errors(expression):
    with pytest.raises(sw.SweepError, match="derived"):
        sw.evaluate(expression, {"a": 1})


def test_bounded_expressions_keep_their_arithmetic():
    assert sw.evaluate("2**10 * a - 1/4", {"a": 3}) == 3071.75
    assert sw.evaluate("[a * cos(0), -a]", {"a": 0.5}) == [0.5, -0.5]
    assert sw.evaluate("10**300", {}) == 10**300


def test_library_only_refuses_a_module_before_importing_it():
    doc = {"base": "hover", "points": [{"duration": 0.1}],
           "metrics": {"m": {"kind": "flycore_never_imported_module:f"}}}
    with pytest.raises(sw.SweepError, match="metric library"):
        sw.load_sweep(doc, library_only=True)
    assert "flycore_never_imported_module" not in sys.modules


def test_an_axis_may_not_take_a_results_column_name():
    with pytest.raises(sw.SweepError, match="results table"):
        sw.load_sweep({"base": "hover", "axes": [{"name": "status", "values": [1]}]})
