"""Benchmark of the haltere block (flycore.halteres): cost of one ``Halteres.step``."""

from __future__ import annotations

import time

import numpy as np

from flycore.halteres import HaltereParams, Halteres

F0 = 200.0  # Hz, wingbeat (paper §II.C.2)


def bench_halteres(n_steps: int = 50_000, params: HaltereParams | None = None) -> dict:
    """Time ``Halteres.step`` under a constant rotation at the block's rate.

    Returns
    -------
    dict
        ``us_per_step`` (µs), ``steps_per_second``, ``rate`` (Hz, the block rate) and
        ``real_time_factor`` = simulated seconds per wall-clock second for this block alone
        (steps_per_second / rate; > 1 is faster than real time).
    """
    p = params if params is not None else HaltereParams()
    h = Halteres(p)
    dt = 1.0 / p.rate
    omega = np.array([1.0, -2.0, 3.0])
    for i in range(1000):  # warm-up: numba compile/cache load, buffer fill
        h.step(i * dt, omega, F0 * i * dt, F0)
    h.reset()
    t0 = time.perf_counter()
    for i in range(n_steps):
        t = i * dt
        h.step(t, omega, F0 * t, F0)
    wall = time.perf_counter() - t0
    sps = n_steps / wall
    return {
        "us_per_step": 1e6 * wall / n_steps,
        "steps_per_second": sps,
        "rate": p.rate,
        "real_time_factor": sps / p.rate,
    }


if __name__ == "__main__":
    for name, prm in [
        ("default (lstsq pitch)", HaltereParams()),
        ("eq22 pitch", HaltereParams(pitch_method="eq22")),
        ("ideal", HaltereParams(ideal=True)),
    ]:
        r = bench_halteres(params=prm)
        print(
            f"{name:22s} {r['us_per_step']:7.2f} µs/step  {r['steps_per_second']:9.0f} steps/s  "
            f"real-time factor {r['real_time_factor']:.1f}× at {r['rate']:.0f} Hz"
        )
