"""`flycore bench` statistics: warm-up discarded, median and spread of the repeats."""

import json

import pytest

from flycore import cli
from flycore.benchmarks.stats import repeat


def test_repeat_discards_the_warm_up_and_reports_median_min_max():
    samples = iter([100.0, 3.0, 1.0, 2.0, 5.0, 4.0])  # the first is the slow warm-up

    result = repeat(lambda: {"t": next(samples)}, {"t": "µs"}, repeats=5, warmup=1)
    assert result == {"t": {"median": 3.0, "min": 1.0, "max": 5.0, "repeats": 5, "unit": "µs"}}


def test_bench_json_gives_every_key_a_unit_and_timings_a_spread(capsys, monkeypatch):
    from flycore.benchmarks import report

    def quick(repeats=5, convergence=False, server=True):
        from flycore.benchmarks.halteres import bench_halteres

        return {"halteres": bench_halteres(n_steps=200, repeats=repeats)}

    monkeypatch.setattr(report, "run_benchmarks", quick)
    assert cli.main(["bench", "--json", "--repeats", "3"]) == 0
    out = json.loads(capsys.readouterr().out)["halteres"]
    assert all("unit" in entry for entry in out.values())
    us = out["us_per_step"]
    assert us["repeats"] == 3 and us["min"] <= us["median"] <= us["max"]
    assert out["real_time_factor"]["median"] * out["rate"]["value"] == pytest.approx(
        out["steps_per_second"]["median"], rel=1e-12)


def test_closed_loop_bench_gives_each_preset_its_step_over_the_bare_step():
    from flycore.benchmarks.closed_loop import PRESETS, bench_closed_loop

    out = bench_closed_loop(seconds=0.001, repeats=2)
    for name in PRESETS:
        entry = out[f"{name}_step_over_bare"]
        assert entry["unit"] == "× bare step" and entry["repeats"] == 2
        assert 0 < entry["min"] <= entry["median"] <= entry["max"]
        assert f"{name}_real_time_factor" in out
