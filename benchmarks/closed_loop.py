"""Closed-loop cost on one core: `hover` (halteres running beside the loop),
`hover_halteres` (haltere estimates in the loop) and `tunnel` (vision at 500 Hz in the
loop), as real-time factors and as the cost of a physics step over a bare DART step
(``world.step()`` of the same skeleton) measured in the same sample, both as this
thread's CPU time (`time.thread_time`: other processes' time slices on a shared machine
do not enter the ratio; the real-time factor is wall time).

``python -m flycore.benchmarks.closed_loop [--against CHECKOUT]``: with ``--against``,
the same measurement of another checkout of flycore (say the previous main, ``git
worktree add /tmp/base <commit>``) runs in a subprocess in turns with this one, so the
two are compared side by side under the same load (`compare`).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from .stats import repeat, shown, summarise

PRESETS = ("hover", "hover_halteres", "tunnel")
UNITS = {"real_time_factor": "simulated s per wall s", "step_over_bare": "× bare step"}


def _sampler(name: str, seconds: float):
    """A `sample()` for `name`: `seconds` of the closed loop, then as many bare
    ``world.step()`` calls on a second plant of the same scenario (which flies nowhere:
    a bare step costs the same in any state)."""
    from flycore.plant import Plant
    from flycore.scenario import load
    from flycore.simulation import Simulation

    sim = Simulation(load(name))
    bare_world = Plant(load(name)).world

    def sample() -> dict[str, float]:
        n = round(seconds / sim.plant.dt)
        t0, c0 = time.perf_counter(), time.thread_time()
        sim.advance(seconds)
        wall, loop = time.perf_counter() - t0, time.thread_time() - c0
        step = bare_world.step
        c0 = time.thread_time()
        for _ in range(n):
            step()
        bare = time.thread_time() - c0
        return {"real_time_factor": seconds / wall, "step_over_bare": loop / bare}

    return sample


def measure(name: str, seconds: float = 0.2, repeats: int = 5) -> dict:
    """{real_time_factor, step_over_bare} of preset `name`: a warm-up chunk (numba cache
    load, first frames), then `repeats` consecutive chunks of `seconds` each."""
    return repeat(_sampler(name, seconds), UNITS, repeats)


def bench_closed_loop(seconds: float = 0.2, repeats: int = 5) -> dict:
    out = {}
    for name in PRESETS:
        m = measure(name, seconds, repeats)
        out[f"{name}_real_time_factor"] = m["real_time_factor"]
        out[f"{name}_step_over_bare"] = m["step_over_bare"]
    return out


# A sample of one preset in a checkout given by path, printed as JSON: it imports only
# flycore.plant, .scenario and .simulation, which every version has.
_CHILD = """
import json, sys, time
sys.path.insert(0, sys.argv[1])
import flycore
assert flycore.__file__.startswith(sys.argv[1]), flycore.__file__
from flycore.plant import Plant
from flycore.scenario import load
from flycore.simulation import Simulation
seconds, repeats = float(sys.argv[3]), int(sys.argv[4])
if sys.argv[2] == "plant":  # the free plant alone, as benchmarks.plant
    from flycore.scenario import Scenario
    plant = Plant(Scenario())
    advance, dt = plant.step, plant.dt
    bare = Plant(Scenario()).world
else:
    sim = Simulation(load(sys.argv[1] + "/presets/" + sys.argv[2] + ".yaml"))
    advance, dt = (lambda n: sim.advance(n * sim.plant.dt)), sim.plant.dt
    bare = Plant(load(sys.argv[1] + "/presets/" + sys.argv[2] + ".yaml")).world
n = round(seconds / dt)
advance(n)
for _ in range(repeats):
    if sys.argv[2] == "plant":
        plant.reset()  # every repeat flies the same first `seconds`, as benchmarks.plant
    t0, c0 = time.perf_counter(), time.thread_time()
    advance(n)
    wall, loop = time.perf_counter() - t0, time.thread_time() - c0
    c0 = time.thread_time()
    for _ in range(n):
        bare.step()
    b = time.thread_time() - c0
    print(json.dumps({"real_time_factor": seconds / wall, "step_over_bare": loop / b}))
"""


def _run_child(checkout: Path, name: str, seconds: float, repeats: int) -> list[dict]:
    env = dict(os.environ, PYTHONPATH=str(checkout))
    for var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        env.setdefault(var, "1")
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, str(checkout), name, str(seconds), str(repeats)],
        capture_output=True, text=True, env=env, timeout=1800, cwd=str(checkout))
    if proc.returncode:
        raise RuntimeError(f"{checkout}: {proc.stderr[-2000:]}")
    return [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]


def compare(against: Path, rounds: int = 3, seconds: float = 0.2, repeats: int = 3) -> dict:
    """Each preset's figures (and the free plant's, as "plant") here and in the
    checkout `against`, in turns: `rounds` times this one then that one (a fresh process
    each, `repeats` chunks each after a warm-up chunk). {preset: {key: {"this": summary,
    "against": summary, "ratio": this/against of the medians}}}."""
    here = Path(__file__).resolve().parent.parent
    out = {}
    for name in ("plant", *PRESETS):
        runs: dict[str, list[dict]] = {"this": [], "against": []}
        for _ in range(rounds):
            runs["this"] += _run_child(here, name, seconds, repeats)
            runs["against"] += _run_child(against, name, seconds, repeats)
        entry = {}
        for key, unit in UNITS.items():
            a = summarise([r[key] for r in runs["this"]], unit)
            b = summarise([r[key] for r in runs["against"]], unit)
            entry[key] = {"this": a, "against": b, "ratio": a["median"] / b["median"]}
        out[name] = entry
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--against", type=Path, help="another flycore checkout to compare with")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    if a.against:
        res = compare(a.against.resolve(), a.rounds, repeats=a.repeats)
        if a.json:
            print(json.dumps(res))
            return
        for name, entry in res.items():
            for key, e in entry.items():
                print(f"{name:15s} {key:17s} this {shown(e['this'])}; against "
                      f"{shown(e['against'])}; ratio {e['ratio']:.3f}")
        return
    res = bench_closed_loop(repeats=a.repeats)
    if a.json:
        print(json.dumps(res))
        return
    for k, v in res.items():
        print(f"{k:28s} {shown(v)}")


if __name__ == "__main__":
    main()
