"""Benchmarks of the flight plant: cost of a step, real-time factor, and the time-step
and blade-element convergence study that chose the defaults (docs/plant.md)."""

from __future__ import annotations

import time

import numpy as np

from flycore.plant import Plant
from flycore.scenario import Scenario


def bench_plant(seconds: float = 0.2) -> dict:
    """Time the free-flying plant (baseline kinematics) at the default dt.

    Returns
    -------
    dict: ``dt`` (s), ``plant_step_us`` (µs per full plant step), ``bare_step_us``
    (µs per bare ``world.step()`` of the same skeleton), ``plant_to_bare_ratio``,
    ``plant_real_time_factor`` (simulated s per wall s).
    """
    plant = Plant(Scenario())
    plant.step(50)  # numba cache load, warm-up
    n = max(1000, round(seconds / plant.dt))
    t0 = time.perf_counter()
    plant.step(n)
    full = (time.perf_counter() - t0) / n
    t0 = time.perf_counter()
    for _ in range(n):
        plant.world.step()
    bare = (time.perf_counter() - t0) / n
    return {
        "dt": plant.dt,
        "plant_step_us": full * 1e6,
        "bare_step_us": bare * 1e6,
        "plant_to_bare_ratio": full / bare,
        "plant_real_time_factor": plant.dt / full,
    }


def cycle_mean_wrench(dt: float, elements: int = 10, beats: int = 4) -> np.ndarray:
    """Tethered cycle-mean (force (N), moment (N·m)) at dt (s) after one settling beat."""
    s = Scenario(tethered=True, dt=dt)
    s.aero.wing.elements = elements
    plant = Plant(s)
    period = 1.0 / s.kinematics.frequency
    plant.step(round(period / dt))
    n = round(beats * period / dt)
    total = np.zeros(6)
    for _ in range(n):
        plant.step(1)
        total += plant.out[:6]
    return total / n


def convergence() -> dict:
    """Relative change of the cycle-mean force and moment: default dt vs dt/4, and
    default elements vs 40 (relative to the force and moment magnitudes)."""
    s = Scenario()
    dt, ne = s.dt, s.aero.wing.elements

    def rel(a, b):
        return (float(np.linalg.norm(a[:3] - b[:3]) / np.linalg.norm(b[:3])),
                float(np.linalg.norm(a[3:] - b[3:]) / np.linalg.norm(b[3:])))

    base = cycle_mean_wrench(dt, ne)
    f_dt, m_dt = rel(base, cycle_mean_wrench(dt / 4, ne))
    f_ne, m_ne = rel(base, cycle_mean_wrench(dt, 40))
    return {"dt": dt, "force_change_dt_over_4": f_dt, "moment_change_dt_over_4": m_dt,
            "elements": ne, "force_change_40_elements": f_ne, "moment_change_40_elements": m_ne}


if __name__ == "__main__":
    for k, v in {**bench_plant(), **convergence()}.items():
        print(f"{k:28s} {v:.4g}")
