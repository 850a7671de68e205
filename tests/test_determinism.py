"""The same scenario and seed give the same recording bit for bit — within one process
(tests/test_closed_loop.py) and across processes, with numba's cache cold (every kernel
compiled afresh) and warm (loaded from that cache). Hash seeds, allocation and compile
order differ between processes; nothing in a recording may depend on them."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from flycore.scenario import load
from flycore.simulation import Simulation

ROOT = Path(__file__).resolve().parent.parent
# Plant, halteres, vision and control together, briefly: every compiled kernel runs.
SCENARIO = ("tunnel", {"duration": 0.02, "sensors.halteres": True, "seed": 5})
SCRIPT = """
import sys, numpy as np
from flycore.scenario import load
from flycore.simulation import Simulation
sim = Simulation(load({name!r}, **{fields!r}))
sim.run()
np.save(sys.argv[1], sim.recorder.array())
"""


def run_in_subprocess(out: Path, cache: Path) -> np.ndarray:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONHASHSEED="random")
    name, fields = SCENARIO
    proc = subprocess.run([sys.executable, "-c", SCRIPT.format(name=name, fields=fields),
                           str(out)], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    return np.load(out)


def test_recordings_are_bit_identical_across_processes_with_cold_and_warm_numba_cache(
        tmp_path):
    cache = tmp_path / "numba-cache"
    cache.mkdir()
    cold = run_in_subprocess(tmp_path / "cold.npy", cache)
    compiled = sorted(p.name for p in cache.rglob("*.nbi"))
    warm = run_in_subprocess(tmp_path / "warm.npy", cache)
    name, fields = SCENARIO
    sim = Simulation(load(name, **fields))
    sim.run()
    here = sim.recorder.array()
    print(f"{len(compiled)} kernels compiled into the empty cache; {cold.shape} recorded")
    assert len(compiled) > 10  # the cold process really compiled (and cached) the kernels
    assert cold.shape == here.shape and np.isfinite(here[:, :21]).all()
    np.testing.assert_array_equal(cold, warm)
    np.testing.assert_array_equal(cold, here)
