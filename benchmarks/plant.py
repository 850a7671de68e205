"""Benchmarks of the flight plant: cost of a step, real-time factor, and the time-step
and blade-element convergence study that chose the defaults (docs/plant.md)."""

from __future__ import annotations

import time

import numpy as np

from flycore.plant import Plant
from flycore.scenario import Scenario

from .stats import constant, repeat, shown

UNITS = {"plant_step_us": "µs", "bare_step_us": "µs", "plant_to_bare_ratio": "ratio",
         "plant_real_time_factor": "simulated s per wall s"}


def bench_plant(seconds: float = 0.1, repeats: int = 5) -> dict:
    """Time the free-flying plant (baseline kinematics) at the default dt.

    Each repeat times `seconds` of simulated flight, then as many bare ``world.step()``
    calls of the same skeleton. Keys: ``dt`` (s), ``plant_step_us`` (µs per full plant
    step), ``bare_step_us`` (µs per bare step), ``plant_to_bare_ratio`` (of the two as
    this thread's CPU time, so other processes' time slices do not enter it),
    ``plant_real_time_factor`` (simulated s per wall s); each timed key has median, min,
    max over the repeats (benchmarks.stats).
    """
    plant = Plant(Scenario())
    n = max(1000, round(seconds / plant.dt))

    def sample() -> dict[str, float]:
        t0, c0 = time.perf_counter(), time.thread_time()
        plant.step(n)
        full, full_cpu = (time.perf_counter() - t0) / n, (time.thread_time() - c0) / n
        t0, c0 = time.perf_counter(), time.thread_time()
        for _ in range(n):
            plant.world.step()
        bare, bare_cpu = (time.perf_counter() - t0) / n, (time.thread_time() - c0) / n
        plant.reset()  # every repeat flies the same first `seconds`
        return {"plant_step_us": full * 1e6, "bare_step_us": bare * 1e6,
                "plant_to_bare_ratio": full_cpu / bare_cpu,
                "plant_real_time_factor": plant.dt / full}

    return {"dt": constant(plant.dt, "s"), **repeat(sample, UNITS, repeats)}


def cycle_mean_wrench(dt: float, elements: int = 10, beats: int = 4
                      ) -> tuple[np.ndarray, float]:
    """Tethered cycle-mean (force (N), moment (N·m)), world frame, at dt (s) after one
    settling beat, and the pitch moment's wingbeat amplitude (half its peak-to-peak, N·m)."""
    s = Scenario(tethered=True, dt=dt)
    s.aero.wing.elements = elements
    plant = Plant(s)
    period = 1.0 / s.kinematics.frequency
    plant.step(round(period / dt))
    n = round(beats * period / dt)
    total = np.zeros(6)
    pitch = np.empty(n)
    for i in range(n):
        plant.step(1)
        total += plant.out[:6]
        pitch[i] = plant.out[4]  # about world y = the tethered body's pitch axis
    return total / n, float((pitch.max() - pitch.min()) / 2)


def convergence() -> dict:
    """How much the tethered cycle-mean force and pitch moment change when dt is divided
    by 4 (at the default dt and at twice it) and when 40 blade elements replace the
    default. Force changes are relative to the cycle-mean force; the pitch-moment change
    relative to the pitch moment's wingbeat amplitude (its cycle mean is ≈ 0 in trim, so
    relative to itself would be noise). Values in %.
    """
    s = Scenario()
    dt, ne = s.dt, s.aero.wing.elements

    def change(a: tuple, b: tuple) -> tuple[float, float]:
        (wa, _), (wb, amplitude) = a, b
        return (100 * float(np.linalg.norm(wa[:3] - wb[:3]) / np.linalg.norm(wb[:3])),
                100 * abs(wa[4] - wb[4]) / amplitude)

    base = cycle_mean_wrench(dt, ne)
    f_dt, m_dt = change(base, cycle_mean_wrench(dt / 4, ne))
    f_2dt, m_2dt = change(cycle_mean_wrench(2 * dt, ne), cycle_mean_wrench(dt / 2, ne))
    f_ne, m_ne = change(base, cycle_mean_wrench(dt, 40))
    pct = "%"
    return {
        "dt": constant(dt, "s"), "elements": constant(ne, "per wing"),
        "cycle_mean_force": constant(float(np.linalg.norm(base[0][:3])), "N"),
        "cycle_mean_pitch_moment": constant(float(base[0][4]), "N·m"),
        "pitch_moment_amplitude": constant(base[1], "N·m"),
        "force_change_dt_over_4": constant(f_dt, pct),
        "moment_change_dt_over_4": constant(m_dt, pct),
        "force_change_2dt_over_4": constant(f_2dt, pct),
        "moment_change_2dt_over_4": constant(m_2dt, pct),
        "force_change_40_elements": constant(f_ne, pct),
        "moment_change_40_elements": constant(m_ne, pct),
    }


if __name__ == "__main__":
    for k, v in {**bench_plant(), **convergence()}.items():
        print(f"{k:28s} {shown(v)}")
