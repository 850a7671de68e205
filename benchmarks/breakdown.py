"""Where a closed-loop physics step goes: per-block cost per physics step, as a ratio to
the bare DART step measured in the same run (docs/benchmarks.md, "Per-step breakdown").

Run: ``python -m flycore.benchmarks.breakdown [preset ...] [--seconds S] [--repeats N]``.
Every block the simulation runs (`Simulation.tasks`: halteres, vision, control, record)
and the plant's steps are timed where the loop calls them; the plant's time is split by
timing its parts alone on a second plant of the same scenario: ``world.step()`` (the
bare DART step), DART's input and output (``getPositions``, ``getVelocities``,
``setCommands``) and the compiled kernel (kinematics + aerodynamics; its call
included); the kernel's arithmetic is split between kinematics (baseline spline, modes,
wing rotations, the velocity commands) and aerodynamics (blade elements of both wings,
the body) by timing those compiled functions alone in a compiled loop. What is left of
the loop's time is the Python between the blocks (`Simulation.advance`). Times are this
thread's CPU time (`time.thread_time`), so other processes' time slices on a shared
machine do not enter. Timers cost ≈ 0.1 µs a call; they wrap calls made every chunk of
steps at most.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from numba import njit

from flycore.aero import body_wrench, wing_element_forces
from flycore.kinematics import deformed_angles_into, wing_rotation_into
from flycore.plant import Plant, plant_kernel
from flycore.rotations import exp_so3, exp_so3_into, log_so3_into, matmul3_into
from flycore.scenario import load
from flycore.simulation import Simulation

from .stats import repeat, shown

PRESETS = ("hover", "hover_halteres", "tunnel")
PARTS = ("dart_step", "dart_io", "kernel", "kinematics", "aerodynamics", "halteres",
         "vision", "control", "record", "python")


def _timed(fn, totals: dict, key: str):
    perf = time.thread_time

    def wrapper(*args):
        t0 = perf()
        out = fn(*args)
        totals[key] += perf() - t0
        return out
    return wrapper


def _plant_parts(plant: Plant, n: int) -> dict[str, float]:
    """Seconds per step of a bare ``world.step()``, of DART's I/O and of the kernel
    (call included) on `plant` (stepped as the loop does, kernel on its own state)."""
    perf = time.thread_time
    skel, world = plant.skel, plant.world
    cmd = np.zeros(plant.ndof)
    t0 = perf()
    for _ in range(n):
        world.step()
    bare = (perf() - t0) / n
    t0 = perf()
    for _ in range(n):
        skel.getPositions()
        skel.getVelocities()
        skel.setCommands(cmd)
    io = (perf() - t0) / n
    q, dq = skel.getPositions(), skel.getVelocities()
    args = (plant.params, plant.state_vector.copy(), plant.wind_table, plant.pulse_table,
            np.zeros((0, 6)))
    t0 = perf()
    for _ in range(n):
        plant_kernel(q, dq, 0, *args)
    kernel = (perf() - t0) / n
    return {"dart_step": bare, "dart_io": io, "kernel": kernel}


@njit(cache=True)
def _kinematics_loop(n, coeffs, scal, modes, sides, q, dt, angles, r_rel, r_des, r_step, w):
    for _ in range(n):
        for k in range(sides.shape[0]):
            side = sides[k]
            exp_so3_into(q[6 + 3 * k: 9 + 3 * k], r_rel)
            tilt = deformed_angles_into(coeffs, scal[1], scal[2], 0.3, modes, side, angles)
            wing_rotation_into(angles[0], angles[1], angles[2], scal[3] + tilt, side, r_des)
            matmul3_into(r_rel.T, r_des, r_step)
            log_so3_into(r_step, w)
    return w[0] / dt


@njit(cache=True)
def _aero_loop(n, rot, origin, v, omega, wind, sides, geom, scal, coef, prev, forces, points):
    s = 0.0
    for _ in range(n):
        for k in range(sides.shape[0]):
            f, m = wing_element_forces(
                rot, origin, v, omega, wind, sides[k], geom[k, 0], geom[k, 1], geom[k, 2],
                geom[k, 3], scal[4], coef[0], coef[1], scal[5], coef[2], True, True, prev[k],
                2.5e-5, forces[k], points[k])
            s += f[0]
        f, m = body_wrench(rot, v, wind, scal[4], scal[9], scal[10], scal[11], scal[12],
                           coef[3], coef[4])
        s += f[0]
    return s


def _kernel_split(plant: Plant, n: int) -> tuple[float, float]:
    """Seconds per step of the kernel's kinematics and of its aerodynamics, alone."""
    q = plant.skel.getPositions()
    sides = plant.hinges[:, 3].copy()
    scratch = [np.empty((3, 3)) for _ in range(3)]
    _kinematics_loop(1, plant.baseline.coeffs, plant.scal, plant.modes, sides, q, plant.dt,
                     np.empty(3), *scratch, np.empty(3))
    t0 = time.thread_time()
    _kinematics_loop(n, plant.baseline.coeffs, plant.scal, plant.modes, sides, q, plant.dt,
                     np.empty(3), *scratch, np.empty(3))
    kinematics = (time.thread_time() - t0) / n
    rot = exp_so3(q[6:9])
    v = np.array([0.3, 0.1, 0.05])
    omega = np.array([100.0, 2000.0, -300.0])  # a wing's, mid-stroke (rad/s)
    args = (rot, q[3:6].copy(), v, omega, np.zeros(3), sides, plant.geom, plant.scal,
            plant.coef, plant.prev_speed.copy(), plant.element_forces.copy(),
            plant.element_points.copy())
    _aero_loop(1, *args)
    t0 = time.thread_time()
    _aero_loop(n, *args)
    return kinematics, (time.thread_time() - t0) / n


def breakdown(name: str, seconds: float = 0.1, repeats: int = 5) -> dict:
    """{part: ratio to the bare DART step} per physics step of preset `name`, with
    ``step_over_bare`` (the whole loop) and ``bare_step_us``; median, min, max."""
    sim = Simulation(load(name))
    totals = dict.fromkeys(("plant", "halteres", "vision", "control", "record"), 0.0)
    sim.plant.step = _timed(sim.plant.step, totals, "plant")
    for task in sim.tasks:
        task.run = _timed(task.run, totals, task.name)
    if sim.halteres is not None:  # run after every chunk of plant steps
        sim._halteres = _timed(sim._halteres, totals, "halteres")
    side = Plant(load(name))
    side.step(100)
    n = round(seconds / sim.plant.dt)

    def sample() -> dict[str, float]:
        for k in totals:
            totals[k] = 0.0
        t0 = time.thread_time()
        sim.advance(seconds)
        loop = (time.thread_time() - t0) / n
        parts = _plant_parts(side, n)
        kinematics, aerodynamics = _kernel_split(side, n)
        bare = parts["dart_step"]
        plant = totals["plant"] / n
        out = {"step_over_bare": loop / bare, "bare_step_us": bare * 1e6,
               "dart_step": 1.0, "dart_io": parts["dart_io"] / bare,
               "kernel": parts["kernel"] / bare, "kinematics": kinematics / bare,
               "aerodynamics": aerodynamics / bare,
               # plant.step beyond its parts: the Python of its own loop
               "plant_python": (plant - sum(parts.values())) / bare}
        for k in ("halteres", "vision", "control", "record"):
            out[k] = totals[k] / n / bare
        out["python"] = (loop - sum(totals.values()) / n) / bare
        return out

    units = {k: "× bare step" for k in (*PARTS, "step_over_bare", "plant_python")}
    units["bare_step_us"] = "µs"
    return repeat(sample, units, repeats)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("presets", nargs="*", default=list(PRESETS))
    ap.add_argument("--seconds", type=float, default=0.1)
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    for name in a.presets:
        print(name)
        for key, entry in breakdown(name, a.seconds, a.repeats).items():
            print(f"  {key:16s} {shown(entry)}")


if __name__ == "__main__":
    main()
