"""Closed-loop real-time factors on one core: `hover` (halteres running beside the loop),
`hover_halteres` (haltere estimates in the loop) and `tunnel` (vision at 500 Hz in the
loop)."""

from __future__ import annotations

import time

from flycore.scenario import load
from flycore.simulation import Simulation

from .stats import repeat, shown

PRESETS = ("hover", "hover_halteres", "tunnel")


def real_time_factor(name: str, seconds: float = 0.2, repeats: int = 5) -> dict:
    """Simulated seconds per wall second of the preset: a warm-up chunk (numba cache
    load, first frames), then `repeats` consecutive chunks of `seconds` each."""
    sim = Simulation(load(name))

    def sample() -> dict[str, float]:
        t0 = time.perf_counter()
        sim.advance(seconds)
        return {"real_time_factor": seconds / (time.perf_counter() - t0)}

    return repeat(sample, {"real_time_factor": "simulated s per wall s"}, repeats)[
        "real_time_factor"]


def bench_closed_loop(seconds: float = 0.2, repeats: int = 5) -> dict:
    return {f"{name}_real_time_factor": real_time_factor(name, seconds, repeats)
            for name in PRESETS}


if __name__ == "__main__":
    for k, v in bench_closed_loop().items():
        print(f"{k:28s} {shown(v)}")
