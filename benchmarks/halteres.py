"""Benchmark of the haltere block (flycore.halteres): cost of one ``Halteres.step``."""

from __future__ import annotations

import time

import numpy as np

from flycore.halteres import HaltereParams, Halteres

from .stats import constant, repeat, shown

F0 = 200.0  # Hz, wingbeat (paper §II.C.2)
UNITS = {"us_per_step": "µs", "steps_per_second": "steps/s",
         "real_time_factor": "simulated s per wall s", "us_per_sample_batched": "µs"}


def bench_halteres(n_steps: int = 20_000, params: HaltereParams | None = None,
                   repeats: int = 5) -> dict:
    """Time ``Halteres.step`` under a constant rotation at the block's rate.

    Returns
    -------
    dict
        ``us_per_step`` (µs), ``steps_per_second``, ``real_time_factor`` = simulated
        seconds per wall-clock second for this block alone (steps_per_second / rate;
        > 1 is faster than real time), ``us_per_sample_batched`` (µs per sample of the
        same samples given to ``Halteres.run`` at once, as the simulation does), each as
        median, min, max over `repeats` runs of `n_steps` after a warm-up
        (benchmarks.stats); ``rate`` (Hz, the block rate).
    """
    p = params if params is not None else HaltereParams()
    h = Halteres(p)
    dt = 1.0 / p.rate
    omega = np.array([1.0, -2.0, 3.0])

    rows = np.zeros((n_steps, 6))  # [t, ω (body FLU), wing phase, wing frequency]
    rows[:, 0] = np.arange(n_steps) * dt
    rows[:, 1:4] = omega
    rows[:, 4], rows[:, 5] = F0 * rows[:, 0], F0

    def sample() -> dict[str, float]:
        h.reset()
        t0 = time.perf_counter()
        for i in range(n_steps):
            t = i * dt
            h.step(t, omega, F0 * t, F0)
        wall = time.perf_counter() - t0
        sps = n_steps / wall
        h.reset()
        t0 = time.perf_counter()
        h.run(rows)
        batched = time.perf_counter() - t0
        return {"us_per_step": 1e6 * wall / n_steps, "steps_per_second": sps,
                "real_time_factor": sps / p.rate,
                "us_per_sample_batched": 1e6 * batched / n_steps}

    return {**repeat(sample, UNITS, repeats), "rate": constant(p.rate, "Hz")}


if __name__ == "__main__":
    for name, prm in [
        ("default (lstsq pitch)", HaltereParams()),
        ("eq22 pitch", HaltereParams(pitch_method="eq22")),
        ("ideal", HaltereParams(ideal=True)),
    ]:
        r = bench_halteres(params=prm)
        print(f"{name:22s} {shown(r['us_per_step'])}; real-time factor "
              f"{r['real_time_factor']['median']:.1f}× at {r['rate']['value']:.0f} Hz")
