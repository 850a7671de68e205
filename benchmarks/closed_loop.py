"""Closed-loop real-time factors on one core: `hover` (halteres running beside the loop),
`hover_halteres` (haltere estimates in the loop) and `tunnel` (vision at 500 Hz in the
loop)."""

from __future__ import annotations

import time

from flycore.scenario import load
from flycore.simulation import Simulation


def real_time_factor(name: str, seconds: float = 0.5) -> dict:
    """Simulated seconds per wall second of `seconds` of the preset (after warm-up)."""
    sim = Simulation(load(name))
    sim.advance(0.01)  # numba cache load, first frames
    t0 = time.perf_counter()
    sim.advance(seconds)
    wall = time.perf_counter() - t0
    return {"real_time_factor": seconds / wall, "wall_s": wall, "simulated_s": seconds}


def bench_closed_loop(seconds: float = 0.5) -> dict:
    return {f"{name}_real_time_factor": real_time_factor(name, seconds)["real_time_factor"]
            for name in ("hover", "hover_halteres", "tunnel")}


if __name__ == "__main__":
    for k, v in bench_closed_loop().items():
        print(f"{k:28s} {v:.3g}")
