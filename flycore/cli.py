"""The `flycore` command: run a scenario, inspect it, list presets, benchmark."""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path

import yaml

from flycore import __version__
from flycore import scenario as scn


def _load(args) -> scn.Scenario:
    fields = {}
    if getattr(args, "tethered", False):
        fields["tethered"] = True
    if getattr(args, "duration", None) is not None:
        fields["duration"] = args.duration
    if getattr(args, "interval", None) is not None:
        fields["record.interval"] = args.interval
    if getattr(args, "seed", None) is not None:
        fields["seed"] = args.seed
    return scn.load(args.scenario, args.set or [], **fields)


def cmd_run(args) -> int:
    from flycore.plant import Divergence
    from flycore.simulation import Simulation

    if args.out and args.out.suffix not in (".csv", ".parquet"):
        raise scn.ScenarioError(f"--out {args.out}: use a .csv or .parquet file name")
    scenario = _load(args)
    sim = Simulation(scenario)
    bar = None
    if args.progress or (args.progress is None and sys.stderr.isatty()):
        from tqdm import tqdm

        bar = tqdm(total=scenario.duration, unit="s",
                   bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} sim s [{elapsed}<{remaining}]")

    def progress(t: float) -> None:
        bar.update(t - bar.n)

    status = 0
    try:
        sim.run(progress if bar else None)
    except Divergence as err:
        print(f"error: {err}", file=sys.stderr)
        status = 3
    finally:
        if bar:
            bar.close()
    if args.out:
        rows = sim.recorder.save(args.out)
        print(f"wrote {rows} rows × {len(sim.columns)} columns to {args.out}",
              file=sys.stderr)
    return status


def cmd_info(args) -> int:
    from flycore.plant import FlyModel

    scenario = _load(args)
    model = FlyModel.build(scenario)
    info = {
        "scenario": scenario.name,
        "body_mass": model.body.mass,
        "wing_masses": [w.mass.mass for w in model.wings],
        "total_mass": model.total_mass,
        "weight": model.total_mass * scenario.gravity,
        "wing_length": model.planform.length,
        "mean_chord": model.planform.mean_chord,
        "wing_area": model.planform.area,
        "wingbeat_frequency": scenario.kinematics.frequency,
        "time_step": scenario.dt,
        "steps_per_wingbeat": 1.0 / (scenario.kinematics.frequency * scenario.dt),
        "body_inertia_diagonal": [float(x) for x in model.body.inertia.diagonal()],
        "body_motion": scenario.body_motion.kind,
    }
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        units = {"mass": "kg", "weight": "N", "length": "m", "chord": "m", "area": "m²",
                 "frequency": "Hz", "step": "s", "inertia": "kg·m²"}
        for k, v in info.items():
            unit = next((u for key, u in units.items() if key in k), "")
            print(f"{k:24s} {v} {unit}")
    return 0


def cmd_presets(args) -> int:
    for name, path in sorted(scn.preset_paths().items()):
        data = yaml.safe_load(path.read_text()) or {}
        text = " ".join(str(data.get("description", "")).split())
        first = re.split(r"(?<!Eqs)(?<!Eq)(?<!Fig)\. ", text)[0].rstrip(".")  # a sentence
        print(f"{name:24s} {first}")
    return 0


def cmd_figures(args) -> int:
    from tqdm import tqdm

    from flycore.figures import SPEEDS, make_figures

    with tqdm(total=4 + len(SPEEDS), unit="run", disable=not sys.stderr.isatty()) as bar:
        paths = make_figures(args.out, progress=bar.update)
    for p in paths:
        print(p)
    return 0


def cmd_bench(args) -> int:
    from flycore.benchmarks.plant import bench_plant, convergence

    results = {"plant": bench_plant()}
    if args.convergence:
        results["convergence"] = convergence()
    from flycore.benchmarks.closed_loop import bench_closed_loop
    from flycore.benchmarks.halteres import bench_halteres
    from flycore.benchmarks.vision import bench_vision

    results["halteres"] = bench_halteres()
    results["vision"] = bench_vision()
    results["closed_loop"] = bench_closed_loop()
    if not args.no_server:
        from flycore.benchmarks.server import bench_server

        results["server"] = bench_server()
    if args.json:
        print(json.dumps(results, indent=2, default=float))
    else:
        for group, figures in results.items():
            print(group)
            for k, v in figures.items():
                if isinstance(v, float):
                    v = f"{v:.4g}" if math.isfinite(v) else str(v)
                print(f"  {k:32s} {v}")
    return 0


def cmd_serve(args) -> int:
    from flycore_server.main import serve  # the only place flycore reaches the server

    return serve(args.scenario, host=args.host, port=args.port, viewer_port=args.viewer_port,
                 viewer=not args.no_viewer, data_dir=args.data_dir,
                 run_workers=args.run_workers, window=args.window, overrides=args.set or [])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="flycore", description=__doc__)
    parser.add_argument("--version", action="version", version=f"flycore {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    def scenario_args(p, positional_default="hover"):
        p.add_argument("scenario", nargs="?", default=positional_default,
                       help="preset name (see `flycore presets`) or YAML file")
        p.add_argument("--set", action="append", metavar="PATH=VALUE",
                       help="override a scenario field, value parsed as YAML (repeatable)")
        p.add_argument("--tethered", action="store_true", help="hold the body fixed")

    p = sub.add_parser("run", help="run a scenario and record its time series")
    scenario_args(p)
    p.add_argument("--duration", type=float, help="simulated seconds")
    p.add_argument("--out", type=Path, help="output file (.csv or .parquet)")
    p.add_argument("--interval", type=float, help="sampling interval (s), default 0.5 ms")
    p.add_argument("--seed", type=int)
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar (default: when stderr is a terminal)")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("info", help="derived quantities of a scenario (masses, sizes, rates)")
    scenario_args(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("presets", help="list the preset scenarios")
    p.set_defaults(func=cmd_presets)

    p = sub.add_parser("figures", help="reproduce the paper's Figures 10–13 as PNG")
    p.add_argument("--out", type=Path, default=Path("figures"), help="output directory")
    p.set_defaults(func=cmd_figures)

    p = sub.add_parser("bench", help="benchmark figures (docs/benchmarks.md)")
    p.add_argument("--json", action="store_true", help="one JSON object")
    p.add_argument("--convergence", action="store_true", help="also the dt/element study")
    p.add_argument("--no-server", action="store_true",
                   help="skip the server's benchmark (it starts a `flycore serve`)")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("serve", help="the server: REST API, browser viewer, live session",
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("scenario", nargs="?", default="hover",
                   help="preset name or YAML file, loaded paused at t = 0")
    p.add_argument("--set", action="append", metavar="PATH=VALUE",
                   help="override a scenario field, value parsed as YAML (repeatable)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on")
    p.add_argument("--port", type=int, default=8000, help="REST API and front page port")
    p.add_argument("--viewer-port", type=int, default=8080, help="viser viewer port")
    p.add_argument("--no-viewer", action="store_true", help="serve the API only")
    p.add_argument("--data-dir", type=Path, default=Path("flycore-data"),
                   help="headless runs, uploads and saved live recordings")
    p.add_argument("--run-workers", type=int, default=1,
                   help="headless runs at once, each in a worker process")
    p.add_argument("--window", type=float, default=180.0,
                   help="seconds of live recording kept (a ring buffer)")
    p.set_defaults(func=cmd_serve)

    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except scn.ScenarioError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
