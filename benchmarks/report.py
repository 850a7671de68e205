"""`flycore bench`: every benchmark, repeated (benchmarks.stats), as one dict or a table."""

from __future__ import annotations

from .stats import shown


def run_benchmarks(repeats: int = 5, convergence: bool = False, server: bool = True
                   ) -> dict[str, dict]:
    """{group: {key: {median, min, max, repeats, unit} or {value, unit}}} (docs/benchmarks.md).

    server : also the server's benchmark (it starts a `flycore serve` on a free port)."""
    from .closed_loop import bench_closed_loop
    from .eye_maps import bench_eye_maps
    from .halteres import bench_halteres
    from .plant import bench_plant
    from .plant import convergence as convergence_study
    from .vision import bench_vision

    results = {"plant": bench_plant(repeats=repeats)}
    if convergence:
        results["convergence"] = convergence_study()
    results["halteres"] = bench_halteres(repeats=repeats)
    results["vision"] = bench_vision(repeats=repeats)
    results["eye_maps"] = bench_eye_maps(repeats=repeats)
    results["closed_loop"] = bench_closed_loop(repeats=repeats)
    if server:
        from .server import bench_server

        results["server"] = bench_server(repeats=repeats)
    return results


def print_table(results: dict[str, dict]) -> None:
    """One line per key: median with its unit, (min–max, repeats)."""
    for group, figures in results.items():
        print(group)
        for key, entry in figures.items():
            print(f"  {key:32s} {shown(entry)}")
