"""Sweep throughput on 1 and 2 Dask workers, and the Gymnasium environment's speed.

Run: ``python -m flycore.benchmarks.sweep`` (``--json`` for one JSON object). Each figure
is the median of `repeats` runs, with the spread (min–max).

* Sweep: points per minute of a fixed short scenario (`hover`, 0.3 s, a step gust per
  point) on a LocalCluster of 1 and of 2 worker processes, measured from submission to
  the last result on warm workers (their numba kernels already loaded from the cache);
  the cluster start and the first point of a fresh worker are reported apart, and the
  CPU seconds per point (workers; this process) tell the sweep's own cost from the
  machine's load.
* Gym: `flycore/Hover-v0` and `flycore/Tunnel-v0` steps per second with the paper's
  controller as the policy, against the same scenario's bare `Simulation` advancing
  control period by control period with its own controller (control steps per second;
  both record every 10 ms).
"""

from __future__ import annotations

import json
import os
import statistics
import sys
import tempfile
import time


def _warm() -> float:
    """Load the numba kernels (from the cache) in a worker; returns the seconds taken."""
    t0 = time.perf_counter()
    from flycore.scenario import load
    from flycore.simulation import Simulation

    Simulation(load("hover", duration=0.002)).run()
    return time.perf_counter() - t0


def sweep_document(points: int, duration: float) -> dict:
    return {
        "name": "bench",
        "base": "hover",
        "set": {"duration": duration},
        "axes": [{"name": "amplitude", "values": [0.05 + 0.3 * i / points
                                                  for i in range(points)]}],
        "derived": {"wind.gusts": "[{'kind': 'step', 'start': 0.05, "
                                  "'velocity': [0, amplitude, 0]}]"},
        "metrics": {"drift": {"kind": "max_deviation", "signal": "y"}},
    }


def _spread(values: list[float]) -> dict:
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def bench_sweep(points: int = 8, duration: float = 0.3, repeats: int = 3) -> dict:
    from distributed import Client

    from flycore.sweep import local_cluster, run_sweep

    out: dict = {"points": points, "scenario_s": duration}
    for workers in (1, 2):
        t0 = time.perf_counter()
        cluster = local_cluster(workers)
        client = Client(cluster)
        client.wait_for_workers(workers)
        out[f"cluster_start_s_{workers}"] = time.perf_counter() - t0
        try:
            warm = client.run(_warm)
            out[f"worker_first_load_s_{workers}"] = max(warm.values())
            rates, per_point, cpu, here = [], [], [], []
            for _ in range(repeats):
                with tempfile.TemporaryDirectory() as tmp:
                    cpu0, here0 = client.run(time.process_time), time.process_time()
                    t0 = time.perf_counter()
                    run_sweep(sweep_document(points, duration), tmp, client=client)
                    rates.append(points / (time.perf_counter() - t0) * 60)
                    cpu1, here1 = client.run(time.process_time), time.process_time()
                    cpu.append(sum(cpu1[w] - cpu0[w] for w in cpu0) / points)
                    here.append((here1 - here0) / points)
                    from flycore.sweep import read_table

                    per_point += read_table(tmp)["wall_s"]
            out[f"points_per_minute_{workers}"] = _spread(rates)
            out[f"point_wall_s_{workers}"] = _spread(per_point)
            # CPU seconds per point in the workers, and in this process (client and
            # scheduler): if they do not grow with the workers, the sweep itself does not
            # serialise, and a speed-up short of the worker count is the machine's load.
            out[f"worker_cpu_s_per_point_{workers}"] = _spread(cpu)
            out[f"client_cpu_s_per_point_{workers}"] = _spread(here)
        finally:
            client.close()
            cluster.close()
    out["speedup_2_over_1"] = (out["points_per_minute_2"]["median"]
                               / out["points_per_minute_1"]["median"])
    return out


def bench_gym(steps: int = 500, repeats: int = 3) -> dict:
    import gymnasium as gym

    import flycore.gym  # noqa: F401
    from flycore.scenario import load
    from flycore.simulation import Simulation

    out = {}
    for env_id, preset in (("flycore/Hover-v0", "hover_halteres"),
                           ("flycore/Tunnel-v0", "tunnel")):
        key = env_id.split("/")[1].split("-")[0].lower()
        env_rates, bare_rates, env_cpu, bare_cpu = [], [], [], []
        for r in range(repeats):
            env = gym.make(env_id, duration=steps / 1000 + 0.01).unwrapped
            obs, _ = env.reset(seed=r)
            policy = env.paper_policy()
            t0, c0 = time.perf_counter(), time.process_time()
            for _ in range(steps):
                obs, *_ = env.step(policy(obs))
            env_rates.append(steps / (time.perf_counter() - t0))
            env_cpu.append((time.process_time() - c0) / steps * 1e6)
            # The same recording as the environment's (every 10 ms), so the ratio is
            # the environment's own overhead.
            sim = Simulation(load(preset, duration=steps / 1000 + 0.01,
                                  **{"record.interval": 0.01}), window=1)
            chunk = sim.control_period * sim.plant.dt
            t0, c0 = time.perf_counter(), time.process_time()
            for _ in range(steps):
                sim.advance(chunk)
            bare_rates.append(steps / (time.perf_counter() - t0))
            bare_cpu.append((time.process_time() - c0) / steps * 1e6)
        out[f"{key}_env_steps_per_s"] = _spread(env_rates)
        out[f"{key}_bare_control_steps_per_s"] = _spread(bare_rates)
        out[f"{key}_env_over_bare"] = (statistics.median(env_rates)
                                       / statistics.median(bare_rates))
        # CPU µs per control step: less sensitive than wall time to other processes.
        out[f"{key}_env_cpu_us_per_step"] = _spread(env_cpu)
        out[f"{key}_bare_cpu_us_per_step"] = _spread(bare_cpu)
    return out


def main() -> None:
    results = {"load_average_1min": os.getloadavg()[0], "cores": os.cpu_count(),
               "sweep": bench_sweep(), "gym": bench_gym()}
    results["load_average_1min_after"] = os.getloadavg()[0]
    if "--json" in sys.argv:
        print(json.dumps(results, indent=2))
        return
    for group, figures in results.items():
        if not isinstance(figures, dict):
            print(f"{group:36s} {figures:.3g}")
            continue
        print(group)
        for k, v in figures.items():
            if isinstance(v, dict):
                v = f"{v['median']:.4g} (min {v['min']:.4g}, max {v['max']:.4g})"
            elif isinstance(v, float):
                v = f"{v:.4g}"
            print(f"  {k:34s} {v}")


if __name__ == "__main__":
    main()
