"""The `flycore` command: run a scenario, inspect it, list presets, benchmark.

Every mistake in the input ends in one line on stderr that names the field or file, and
exit status 2; a run that stops early (divergence, a failing controller) exits 3 and
still writes what it recorded.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from flycore import __version__
from flycore import scenario as scn

OUT_FORMATS = (".csv", ".parquet")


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
    if getattr(args, "from_recording", None) is not None:
        from flycore.provenance import load_rerun

        if args.scenario is not None:
            raise scn.ScenarioError(f"give a scenario or --from, not both (got "
                                    f"{args.scenario!r} and --from {args.from_recording})",
                                    "--from")
        scenario, args.changes = load_rerun(args.from_recording, args.set or [], **fields)
        return scenario
    return scn.load(args.scenario or "hover", args.set or [], **fields)


def check_output(path: Path) -> None:
    """Make sure `path` can be written before anything is simulated: a known format, its
    folder created if missing, and the file writable. Raises ScenarioError."""
    if path.suffix not in OUT_FORMATS:
        raise scn.ScenarioError(f"{path}: use a .csv or .parquet file name", "--out")
    if path.is_dir():
        raise scn.ScenarioError(f"{path} is a folder; give a file name such as "
                                f"{path / 'run.csv'}", "--out")
    blocking = next((p for p in path.parents if p.exists() and not p.is_dir()), None)
    if blocking is not None:
        raise scn.ScenarioError(f"cannot write {path}: {blocking} is a file, not a folder",
                                "--out")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        existed = path.exists()
        with path.open("a"):
            pass
        if not existed:
            path.unlink()
    except OSError as err:
        raise scn.ScenarioError(f"cannot write {path} ({err.strerror or err})", "--out") from None


def _summary(sim, wall: float, out: Path | None) -> str:
    """A few lines on what the run did, for a run whose series is not (only) in a file."""
    rec = sim.recorder
    lines = [f"{sim.scenario.name}: {sim.t:.3f} s simulated in {wall:.2f} s "
             f"({sim.t / wall:.2f} × real time)" if wall > 0 else f"{sim.t:.3f} s simulated"]
    if len(rec):
        p = np.column_stack([rec["x"], rec["y"], rec["z"]])
        last = rec.array()[-1]
        col = rec.index
        step = np.linalg.norm(np.diff(p, axis=0), axis=1).sum() if len(p) > 1 else 0.0
        away = np.linalg.norm(p - p[0], axis=1)
        speed = math.sqrt(sum(last[col[c]] ** 2 for c in ("vx", "vy", "vz")))
        mm = [f"{round(1e3 * v, 1) + 0.0:+.1f}" for v in p[-1]]  # no "-0.0"
        lines += [
            f"  final position    x {mm[0]}, y {mm[1]}, z {mm[2]} mm "
            f"({1e3 * away[-1]:.1f} mm from the start), speed {speed:.3f} m/s",
            "  final attitude    roll {:+.1f}°, pitch {:+.1f}°, yaw {:+.1f}°".format(
                *(round(math.degrees(last[col[c]]), 1) + 0.0 for c in ("roll", "pitch", "yaw"))),
            f"  distance flown    {1e3 * step:.1f} mm; largest distance from the start "
            f"{1e3 * away.max():.1f} mm",
        ]
    if out is None:
        lines.append(f"  (not saved: add --out run.csv or --out run.parquet to keep the "
                     f"{len(rec)} × {len(rec.kept_columns())} time series)")
    return "\n".join(lines)


def cmd_run(args) -> int:
    from flycore import provenance as prov
    from flycore.plant import Divergence
    from flycore.simulation import Simulation

    if args.out:
        check_output(args.out)
    args.changes = []  # a live session's changes, replayed by --from
    scenario = _load(args)
    initial = scenario.model_dump(mode="json")
    sim = Simulation(scenario)
    bar = None
    if args.progress or (args.progress is None and sys.stderr.isatty()):
        from tqdm import tqdm

        bar = tqdm(total=scenario.duration, unit="s",
                   bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} sim s [{elapsed}<{remaining}]")

    def progress(t: float) -> None:
        bar.update(t - bar.n)

    status = 0
    t0 = time.perf_counter()
    try:
        prov.replay(sim, args.changes, progress if bar else None)
    except Divergence as err:  # also a failing controller (ControllerError)
        message, status = f"error: {err}", 3
    except KeyboardInterrupt:
        message, status = f"interrupted at t = {sim.t:.4f} s", 130
    finally:
        if bar:
            bar.close()
    wall = time.perf_counter() - t0
    if status:
        print(message, file=sys.stderr)
    if args.out:
        try:
            extra = ({"initial_scenario": initial, "changes": args.changes,
                      "steps": sim.plant.steps} if args.changes else {})
            rows = sim.recorder.save(args.out, provenance=prov.make(sim.scenario, "flycore run",
                                                                    **extra))
        except OSError as err:
            raise scn.ScenarioError(f"cannot write {args.out} ({err.strerror or err})",
                                    "--out") from None
        print(f"wrote {rows} rows × {len(sim.recorder.kept_columns())} columns to {args.out}",
              file=sys.stderr)
    print(_summary(sim, wall, args.out))
    return status


# `flycore info` keys: unit, and what each is (documented in docs/conventions.md).
INFO_UNITS = {
    "scenario": "", "body_mass": "kg", "wing_masses": "kg", "total_mass": "kg",
    "weight": "N", "wing_length": "m", "mean_chord": "m", "wing_area": "m²",
    "wingbeat_frequency": "Hz", "time_step": "s", "steps_per_wingbeat": "count",
    "body_inertia_diagonal": "kg·m²", "body_motion": "",
}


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
        print(json.dumps({**info, "units": INFO_UNITS}, indent=2, ensure_ascii=False))
        return 0

    def shown(v) -> str:
        if isinstance(v, list):
            return ", ".join(shown(x) for x in v)
        if isinstance(v, float):
            return f"{v:.0f}" if v.is_integer() and abs(v) < 1e6 else f"{v:.4g}"
        return str(v)

    for k, v in info.items():
        unit = "" if INFO_UNITS[k] == "count" else INFO_UNITS[k]
        print(f"{k:24s} {shown(v)} {unit}".rstrip())
    return 0


PRESET_LINE = 100  # characters, name included


def cmd_presets(args) -> int:
    for name, path in sorted(scn.preset_paths().items()):
        first = scn.preset_summary(path)
        room = PRESET_LINE - 25
        if len(first) > room:
            first = first[: room - 1].rsplit(" ", 1)[0].rstrip(",;:(") + "…"
        print(f"{name:24s} {first}")
    return 0


def cmd_figures(args) -> int:
    from tqdm import tqdm

    from flycore.figures import SPEEDS, make_figures

    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise scn.ScenarioError(f"cannot make the folder {args.out} "
                                f"({err.strerror or err})", "--out") from None
    with tqdm(total=4 + len(SPEEDS), unit="run", disable=not sys.stderr.isatty()) as bar:
        paths = make_figures(args.out, progress=bar.update)
    for p in paths:
        print(p)
    return 0


def cmd_bench(args) -> int:
    from flycore.benchmarks.report import print_table, run_benchmarks

    if args.repeats < 1:
        raise scn.ScenarioError(f"must be at least 1 (got {args.repeats})", "--repeats")
    results = run_benchmarks(repeats=args.repeats, convergence=args.convergence,
                             server=not args.no_server)
    if args.json:
        print(json.dumps(results, indent=2, default=float))
    else:
        print_table(results)
    return 0


def cmd_serve(args) -> int:
    from flycore_server.main import serve  # the only place flycore reaches the server

    return serve(args.scenario, host=args.host, port=args.port, viewer_port=args.viewer_port,
                 viewer=not args.no_viewer, data_dir=args.data_dir,
                 run_workers=args.run_workers, window=args.window, overrides=args.set or [],
                 allowed_hosts=args.allowed_host or [], min_free_mb=args.min_free)


def cmd_sweep(args) -> int:
    from tqdm import tqdm

    from flycore.metrics import MetricError
    from flycore.sweep import SweepError, run_sweep

    bar = tqdm(unit="point", disable=not (args.progress or (args.progress is None
                                                          and sys.stderr.isatty())))

    def progress(done: int, total: int, failed: int) -> None:
        bar.total = total
        bar.update(done - bar.n)
        bar.set_postfix(failed=failed)

    try:
        result = run_sweep(args.sweep, args.out, scheduler=args.scheduler,
                           workers=args.workers, keep_recordings=args.keep_recordings,
                           progress=progress)
    except (SweepError, MetricError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"interrupted: {bar.n} of {bar.total} points done; rerun to resume",
              file=sys.stderr)
        return 130
    finally:
        bar.close()
    print(f"{result.total} points ({result.ran} run now, {result.total - result.ran} "
          f"already done; {result.diverged} diverged, {result.failed} failed) → "
          f"{result.table}", file=sys.stderr)
    return 0


def cmd_plot_sweep(args) -> int:
    from flycore.sweep import SweepError
    from flycore.sweep_plot import plot_sweep

    try:
        print(plot_sweep(args.dir, args.metric, args.axes, args.png))
    except SweepError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


def cmd_analyse(args) -> int:
    from flycore import analysis

    scenario = _load(args)
    if args.schedule:
        schedule = scenario.controller.schedule if scenario.controller else None
        if schedule is None:
            print(f"error: scenario {scenario.name} has no controller.schedule",
                  file=sys.stderr)
            return 2
        print(analysis.schedule_report(scenario))
        return 0
    lp = analysis.linearize(scenario, forward_speed=args.forward_speed)
    if analysis.uses_coriolis_estimates(scenario):
        lp.feedthrough = analysis.haltere_feedthrough(scenario, lp)
    print(analysis.report(scenario, lp))
    if args.validate:
        t, q = analysis.open_loop_pitch_rate(scenario, lp.trim)
        keep = (t >= 0.02) & (t <= 0.17)
        fit = analysis.fit_growing_oscillation(t[keep], q[keep])
        lin = analysis.pitch_mode(lp)
        print(f"nonlinear open-loop run: pitch mode {fit.real:+.2f} ± {fit.imag:.2f}i /s vs "
              f"linear {lin.real:+.2f} ± {abs(lin.imag):.2f}i /s "
              f"(|Δλ|/|λ| = {abs(fit - complex(lin.real, abs(lin.imag))) / abs(lin):.2f})")
    return 0


def _recording_scenario(recording: Path, name: str | None, overrides: list[str]
                        ) -> scn.Scenario:
    """The scenario to draw a recording in: `name` when given, else the recording's own
    provenance (flycore.provenance), else scenario.json beside it (a run folder of
    `flycore serve`), else hover."""
    from flycore import provenance as prov

    if name is None:
        try:
            return prov.scenario_of(recording, overrides)
        except prov.ProvenanceError:
            pass
        beside = recording.parent / "scenario.json"
        if beside.exists():
            return scn.validate(json.loads(beside.read_text()))
    return scn.load(name or "hover", overrides)


def cmd_export(args) -> int:
    """A recording (from `flycore run`, `/runs` or the live session) as a `.viser` file."""
    from flycore_server.export import export_viser  # the server package, lazily
    from flycore_server.replay import read_recording

    if args.viser.suffix != ".viser":
        raise scn.ScenarioError(f"--viser {args.viser}: use a .viser file name")
    scenario = _recording_scenario(args.recording, args.scenario, args.set or [])
    try:
        columns = read_recording(args.recording)
    except (ValueError, OSError) as err:
        raise scn.ScenarioError(f"{args.recording}: {err}") from None
    try:
        info = export_viser(scenario, columns, args.viser, speed=args.speed, fps=args.fps)
    except ValueError as err:
        raise scn.ScenarioError(f"--speed/--fps: {err}") from None
    print(f"wrote {info['frames']} frames ({info['duration']:.1f} s of playback, "
          f"{info['bytes']} bytes) to {args.viser}", file=sys.stderr)
    return 0


RECORDING_FORMATS = (".csv", ".parquet")


def cmd_video(args) -> int:
    """A scenario (run now) or a recording as an MP4 (flycore.video)."""
    from tqdm import tqdm

    from flycore.video import check_size, frame_times, render_video

    if args.out.suffix != ".mp4":
        raise scn.ScenarioError(f"{args.out}: use a .mp4 file name", "--out")
    source = Path(args.scenario)
    if source.suffix in RECORDING_FORMATS:
        from flycore_server.replay import read_recording  # as `flycore export` reads one

        scenario = _recording_scenario(source, args.scenario_file, args.set or [])
        try:
            columns = read_recording(source)
        except (ValueError, OSError) as err:
            raise scn.ScenarioError(f"{source}: {err}") from None
    else:
        from flycore.plant import Divergence
        from flycore.simulation import Simulation

        scenario = _load(args)
        try:  # the options are checked before anything is simulated
            check_size(args.width, args.height)
            frame_times(0.0, scenario.duration, args.speed, args.fps)
        except ValueError as err:
            field, _, detail = str(err).partition(": ")
            raise scn.ScenarioError(detail, f"--{field}") from None
        sim = Simulation(scenario)
        try:
            sim.run()
        except Divergence as err:
            print(f"error: {err} (the video shows what was recorded)", file=sys.stderr)
        columns = sim.recorder.as_dict()
    show = args.progress or (args.progress is None and sys.stderr.isatty())
    with tqdm(unit="frame", disable=not show) as bar:
        def progress(done: int, total: int) -> None:
            bar.total = total
            bar.update(done - bar.n)

        try:
            info = render_video(scenario, columns, args.out, speed=args.speed, fps=args.fps,
                                width=args.width, height=args.height, progress=progress)
        except ValueError as err:
            field, _, detail = str(err).partition(": ")
            raise scn.ScenarioError(detail or str(err), f"--{field}" if detail else None) \
                from None
    print(f"wrote {info['frames']} frames ({info['width']} × {info['height']}, "
          f"{info['duration']:.1f} s of video, {info['bytes']} bytes) to {args.out}",
          file=sys.stderr)
    return 0


def cmd_validate(args) -> int:
    """The model against published measurements and closed forms (flycore.validate)."""
    from tqdm import tqdm

    from flycore.validate import COMPARISONS, format_table, run_validation

    with tqdm(total=len(COMPARISONS), unit="comparison",
              disable=args.json or not sys.stderr.isatty()) as bar:
        rows = run_validation(quick=args.quick, progress=bar.update)
    if args.json:
        print(json.dumps([r.as_dict() for r in rows], indent=2, ensure_ascii=False))
    else:
        print(format_table(rows))
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="flycore", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"flycore {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    def scenario_args(p, positional_default="hover"):
        p.add_argument("scenario", nargs="?", default=positional_default,
                       help="preset name (see `flycore presets`) or YAML file "
                            "(default: hover)")
        p.add_argument("--set", action="append", metavar="PATH=VALUE",
                       help="override a scenario field, value parsed as YAML, e.g. "
                            "--set controller.forward_velocity.setpoint=0.3 (repeatable; "
                            "default: none)")
        p.add_argument("--tethered", action="store_true",
                       help="hold the body fixed (default: as the scenario says)")

    p = sub.add_parser("run", help="run a scenario and record its time series",
                       description="Run a scenario; print a summary and, with --out, write "
                                   "its time series (columns: README) and its provenance.")
    scenario_args(p, positional_default=None)
    p.add_argument("--from", dest="from_recording", type=Path, metavar="RECORDING",
                   help="rerun the scenario a recording (.parquet, or .csv with its "
                        ".provenance.json) was made with, the other flags on top "
                        "(default: run the scenario named)")
    p.add_argument("--duration", type=float, metavar="SECONDS",
                   help="simulated seconds (default: the scenario's duration)")
    p.add_argument("--out", type=Path, metavar="FILE",
                   help="write the time series to FILE, .csv or .parquet; its folder is "
                        "created (default: write nothing, print the summary only)")
    p.add_argument("--interval", type=float, metavar="SECONDS",
                   help="sampling interval of the recording, a multiple of dt "
                        "(default: the scenario's record.interval, 0.0005 s)")
    p.add_argument("--seed", type=int,
                   help="random seed of the scenario (default: the scenario's seed, 0)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="show a progress bar (default: when stderr is a terminal)")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("info", help="derived quantities of a scenario (masses, sizes, rates)",
                       description="Masses, weight, sizes and rates of a scenario's fly, SI "
                                   "units (keys: docs/conventions.md).")
    scenario_args(p)
    p.add_argument("--json", action="store_true",
                   help="one JSON object, with a 'units' entry per key (default: a table)")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("presets", help="list the preset scenarios, one line each",
                       description="The preset scenarios, one line each.")
    p.set_defaults(func=cmd_presets)

    p = sub.add_parser("figures", help="reproduce the paper's Figures 10–13 as PNG",
                       description="Simulate and draw the paper's Figs. 10–13 and the body "
                                   "angle against speed.")
    p.add_argument("--out", type=Path, default=Path("figures"), metavar="DIR",
                   help="output folder, created if missing (default: %(default)s)")
    p.set_defaults(func=cmd_figures)

    p = sub.add_parser("bench", help="benchmark figures (docs/benchmarks.md)",
                       description="Time the plant, halteres, vision and closed loop; each "
                                   "figure is the median of repeats after a warm-up, with "
                                   "min and max.")
    p.add_argument("--json", action="store_true",
                   help="one JSON object with each key's unit (default: a table)")
    p.add_argument("--repeats", type=int, default=5, metavar="N",
                   help="timed repeats of each measurement after one warm-up "
                        "(default: %(default)s)")
    p.add_argument("--convergence", action="store_true",
                   help="also the time-step and blade-element convergence study "
                        "(default: off)")
    p.add_argument("--no-server", action="store_true",
                   help="skip the server's benchmark, which starts a `flycore serve` "
                        "(default: run it)")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("serve", help="the server: REST API, browser viewer, live session",
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("scenario", nargs="?", default="hover",
                   help="preset name or YAML file, loaded paused at t = 0")
    p.add_argument("--set", action="append", metavar="PATH=VALUE",
                   help="override a scenario field, value parsed as YAML (repeatable)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on")
    p.add_argument("--port", type=int, default=8000, help="REST API and front page port")
    p.add_argument("--viewer-port", type=int, default=8080,
                   help="viser's own port, on loopback (browsers use /viewer/ on --port)")
    p.add_argument("--no-viewer", action="store_true", help="serve the API only")
    p.add_argument("--data-dir", type=Path, default=Path("flycore-data"),
                   help="headless runs, uploads and saved live recordings")
    p.add_argument("--run-workers", type=int, default=1,
                   help="headless runs at once, each in a worker process")
    p.add_argument("--window", type=float, default=180.0,
                   help="seconds of live recording kept (a ring buffer)")
    p.add_argument("--allowed-host", action="append", metavar="NAME[:PORT]",
                   help="a Host name the server answers to besides its loopback names, "
                        "e.g. a reverse proxy's (repeatable; SECURITY.md)")
    p.add_argument("--min-free", type=float, metavar="MB",
                   help="MiB the data directory's disk keeps free; past it writes are "
                        "refused with 507 (default 256)")
    p.set_defaults(func=cmd_serve)

    p = sub.add_parser("sweep", help="run a parameter sweep on Dask (docs/sweeps.md)")
    p.add_argument("sweep", type=Path, help="sweep file (YAML)")
    p.add_argument("--out", type=Path, required=True,
                   help="output folder (rerunning into it resumes)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="an existing Dask scheduler (default: a local cluster)")
    p.add_argument("--workers", type=int, help="local worker processes (default: cores)")
    p.add_argument("--keep-recordings", action="store_true",
                   help="also write each point's time series (recordings/<point>.parquet)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar (default: when stderr is a terminal)")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("plot-sweep", help="a sweep's metric as a line or heat map (PNG)")
    p.add_argument("dir", type=Path, help="the sweep's output folder")
    p.add_argument("--metric", required=True)
    p.add_argument("--axes", nargs="+", help="one or two parameter columns")
    p.add_argument("--png", type=Path, help="output file (default DIR/METRIC.png)")
    p.set_defaults(func=cmd_plot_sweep)

    p = sub.add_parser("export", help="a recording as a .viser 3-D recording (docs/viewer.md)",
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("recording", type=Path, help="a .parquet or .csv recording")
    p.add_argument("--viser", type=Path, required=True, help="output .viser file")
    p.add_argument("--scenario", help="the preset or YAML it ran (default: the "
                   "recording's provenance, else scenario.json beside it, else hover)")
    p.add_argument("--set", action="append", metavar="PATH=VALUE",
                   help="override a scenario field (repeatable)")
    p.add_argument("--speed", type=float, default=0.05, help="playback speed, × real time")
    p.add_argument("--fps", type=float, default=40.0, help="frames per second of playback")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("video", help="a run as an MP4: the fly, its eye's map and plots",
                       description="A third-person view of the fly (body and wings posed "
                                   "from the recording) in its scene, with the eye's Mercator "
                                   "map and two plots; no display or GPU needed.",
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("scenario", metavar="SCENARIO_OR_RECORDING",
                   help="a preset or YAML file (run now), or a .csv/.parquet recording")
    p.add_argument("--out", type=Path, required=True, help="output .mp4 file")
    p.add_argument("--speed", type=float, default=0.02, help="playback speed, × real time")
    p.add_argument("--fps", type=float, default=30.0, help="frames per second")
    p.add_argument("--width", type=int, default=640,
                   help="pixels of the 3-D view (a multiple of 4; the panels add half)")
    p.add_argument("--height", type=int, default=360, help="pixels of the 3-D view (even)")
    p.add_argument("--scenario", dest="scenario_file", metavar="SCENARIO",
                   help="for a recording: the preset or YAML it ran (default: the "
                        "recording's provenance, else scenario.json beside it, else hover)")
    p.add_argument("--set", action="append", metavar="PATH=VALUE",
                   help="override a scenario field (repeatable)")
    p.add_argument("--duration", type=float, metavar="SECONDS",
                   help="for a scenario: simulated seconds (default: its duration)")
    p.add_argument("--tethered", action="store_true", help="for a scenario: hold the body")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar (default: when stderr is a terminal)")
    p.set_defaults(func=cmd_video)

    p = sub.add_parser("validate", help="the model against published measurements "
                                        "(docs/validation.md)",
                       description="Compare the model with published measurements and "
                                   "closed forms; print a table (quantity, flycore, "
                                   "published, ratio, source).")
    p.add_argument("--json", action="store_true", help="a JSON list of rows (default: a table)")
    p.add_argument("--quick", action="store_true", help="shorter runs (CI)")
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("analyse", help="linear analysis: open-loop modes, closed-loop "
                       "damping and margins of a scenario's controller")
    scenario_args(p)
    p.add_argument("--validate", action="store_true",
                   help="also fit the pitch mode of a nonlinear open-loop run")
    p.add_argument("--forward-speed", type=float, default=0.0, metavar="M_PER_S",
                   help="linearise about steady forward flight at this speed (m/s; body "
                        "angle trimmed) instead of hover")
    p.add_argument("--schedule", action="store_true",
                   help="analyse the closed loop at each speed of controller.schedule: "
                        "trimmed body angle and least damping ratio per speed")
    p.set_defaults(func=cmd_analyse)

    args = parser.parse_args(argv)
    try:
        status = args.func(args)
        sys.stdout.flush()  # a closed pipe shows here, inside the handler below
        return status
    except scn.ScenarioError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `flycore presets | head`: the reader left, say nothing
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    sys.exit(main())
