"""Every input mistake ends in one line naming the field or file, exit status 2 and no
traceback; a run stopped by a bad controller keeps its recording."""

import math
import subprocess
import sys

import numpy as np
import pytest
from pydantic import BaseModel

from flycore import cli
from flycore.kinematics import DEFAULT_FOURIER, Baseline, ModeCommands, fourier_samples
from flycore.plant import Divergence
from flycore.recorder import Recorder
from flycore.scenario import ScenarioError, load, validate
from flycore.simulation import ControllerError, Simulation


def fails(argv, capsys) -> str:
    """Run the CLI in-process; it must return 2 and print exactly one stderr line."""
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


# --- kinematics tables --------------------------------------------------------------

def write_beat(path, rows: np.ndarray, header: str | None = None, sep: str = " ") -> None:
    text = "".join(sep.join(f"{v:.6f}" for v in row) + "\n" for row in rows)
    path.write_text((header + "\n" if header else "") + text)


def replace_line(path, index: int, text: str) -> None:
    """Line `index` (from 0) of a written table replaced by `text`."""
    lines = path.read_text().splitlines()
    lines[index] = text
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture
def beat():
    """One wingbeat of the default kinematics: (N, 3) degrees, stroke rotation deviation."""
    s = np.degrees(fourier_samples(DEFAULT_FOURIER, 64))
    return np.column_stack([s[0], s[2], s[1]])


def table_scenario(tmp_path, table: str) -> str:
    (tmp_path / "s.yaml").write_text(f"kinematics:\n  table: {table}\nduration: 0.001\n")
    return str(tmp_path / "s.yaml")


def test_missing_table_names_the_file(tmp_path, capsys):
    s = table_scenario(tmp_path, "beat.txt")
    assert fails(["run", s], capsys) == (
        f"error: {s}: kinematics.table: {tmp_path / 'beat.txt'}: no such file")


def test_table_with_a_short_row_names_the_line(tmp_path, beat, capsys):
    write_beat(tmp_path / "beat.txt", beat)
    replace_line(tmp_path / "beat.txt", 4, "1.0 2.0")
    s = table_scenario(tmp_path, "beat.txt")
    assert fails(["run", s], capsys) == (
        f"error: {s}: kinematics.table: {tmp_path / 'beat.txt'}, line 5: 2 columns, "
        "expected 3 like the first row")


def test_table_with_the_wrong_column_count_says_what_was_expected(tmp_path, beat, capsys):
    write_beat(tmp_path / "beat.txt", beat[:, :2])
    s = table_scenario(tmp_path, "beat.txt")
    assert fails(["run", s], capsys) == (
        f"error: {s}: kinematics.table: {tmp_path / 'beat.txt'}: 2 columns, but "
        "kinematics.columns names 3 (stroke rotation deviation)")


def test_table_needs_the_8_rows_of_docs_conventions_md(tmp_path, beat, capsys):
    write_beat(tmp_path / "beat.txt", beat[::8][:7])  # 7 samples of the wingbeat
    s = table_scenario(tmp_path, "beat.txt")
    assert fails(["run", s], capsys) == (
        f"error: {s}: kinematics.table: {tmp_path / 'beat.txt'}: 7 rows of numbers; one "
        "wingbeat needs at least 8")
    write_beat(tmp_path / "beat.txt", beat[::8])  # 8 rows: accepted
    assert load(s).kinematics.table == str(tmp_path / "beat.txt")


def test_table_with_nan_names_line_and_column(tmp_path, beat, capsys):
    beat[6, 2] = math.nan
    write_beat(tmp_path / "beat.txt", beat)
    s = table_scenario(tmp_path, "beat.txt")
    assert fails(["run", s], capsys) == (
        f"error: {s}: kinematics.table: {tmp_path / 'beat.txt'}, line 7, column 3: nan; "
        "every value must be a finite angle in degrees")


def test_table_with_text_names_line_and_column(tmp_path, beat, capsys):
    write_beat(tmp_path / "beat.txt", beat)
    replace_line(tmp_path / "beat.txt", 2, "1.0 2.0 x3")
    s = table_scenario(tmp_path, "beat.txt")
    assert fails(["run", s], capsys) == (
        f"error: {s}: kinematics.table: {tmp_path / 'beat.txt'}, line 3, column 3: 'x3' is "
        "not a number (angles in degrees)")


def test_csv_with_a_header_gives_the_same_wingbeat_as_the_plain_table(tmp_path, beat):
    write_beat(tmp_path / "plain.txt", beat)
    # Columns in another order, named by the header; commas; a comment line.
    reordered = beat[:, [2, 0, 1]]
    write_beat(tmp_path / "beat.csv", reordered, "# digitised\ndeviation,stroke,rotation", ",")
    plain = Baseline.from_table(tmp_path / "plain.txt", ["stroke", "rotation", "deviation"])
    csv = load(table_scenario(tmp_path, "beat.csv"))
    assert csv.kinematics.columns is None  # taken from the header
    phase = np.linspace(0, 1, 50, endpoint=False)
    np.testing.assert_allclose(Baseline.from_table(csv.kinematics.table)(phase), plain(phase),
                               atol=1e-12)
    # The table reproduces the Fourier series it was sampled from (64 knots: < 0.5°).
    np.testing.assert_allclose(plain(phase), Baseline.from_fourier()(phase),
                               atol=np.radians(0.5))


def test_table_header_with_an_unknown_name_is_refused(tmp_path, beat, capsys):
    write_beat(tmp_path / "beat.csv", beat, "stroke,rotaton,deviation", ",")
    s = table_scenario(tmp_path, "beat.csv")
    assert fails(["run", s], capsys) == (
        f"error: {s}: kinematics.table: {tmp_path / 'beat.csv'}, header row: column "
        "'rotaton' is not one of stroke, deviation, rotation, skip (or -stroke, -deviation, "
        "-rotation)")


def test_bad_columns_do_not_dump_the_kinematics_section(capsys):
    assert fails(["info", "--set", "kinematics.columns=[stroke, twist, deviation]"],
                 capsys) == ("error: hover: kinematics.columns: column 'twist' is not one of "
                             "stroke, deviation, rotation, skip (or -stroke, -deviation, "
                             "-rotation)")


# --- scenario files and fields ---------------------------------------------------------

def test_malformed_yaml_names_the_file_and_line(tmp_path, capsys):
    path = tmp_path / "broken.yaml"
    path.write_text("duration: 0.1\ncontroller: {rate: 1000\nname: x\n")
    assert fails(["run", str(path)], capsys) == (
        f"error: {path}: not valid YAML, line 3: expected ',' or '}}', but got ':' "
        "(while parsing a flow mapping that starts on line 2)")


def test_unknown_field_suggests_the_known_one(capsys):
    assert fails(["run", "hover", "--set", "controller.forward_velocity.gain_q=1"],
                 capsys) == ("error: hover: controller.forward_velocity.gain_q: unknown field "
                             "'gain_q' (did you mean 'gain_p'?)")


def test_bad_set_point_type_lists_what_is_accepted_without_pydantic_internals(capsys):
    line = fails(["run", "hover", "--set", "controller.forward_velocity.setpoint=fast"],
                 capsys)
    assert line == ("error: hover: controller.forward_velocity.setpoint: must be a number or "
                    "a signal (kind: 'sine', 'step', 'table') (got 'fast')")


def test_set_point_out_of_its_physical_range_is_refused_by_the_cli(capsys):
    line = fails(["run", "forward_step", "--set",
                  "controller.forward_velocity.setpoint.after=100"], capsys)
    assert line == ("error: forward_step: controller.forward_velocity.setpoint: must stay "
                    "within -2 … 2 m/s (got step, reaches 100)")


def test_gain_out_of_range_is_refused_with_its_range_and_unit(capsys):
    line = fails(["run", "hover", "--set", "controller.angular_rate.gain_pitch=5"], capsys)
    assert line == ("error: hover: controller.angular_rate.gain_pitch: must be ≥ -1 and ≤ 1 "
                    "rad per rad/s (got 5)")


def test_every_set_point_and_gain_of_the_controller_has_a_finite_range():
    from flycore.control import ControllerConfig

    schema = ControllerConfig.model_json_schema()
    for name, model in schema["$defs"].items():
        for field, spec in model.get("properties", {}).items():
            if (name, field) == ("GainSchedule", "gains"):
                continue  # each value in its field's own range (tests/test_gain_schedule.py)
            if field.startswith(("gain", "integral", "setpoint")):
                lo = spec.get("minimum", spec.get("exclusiveMinimum"))
                hi = spec.get("maximum", spec.get("exclusiveMaximum"))
                assert lo is not None and hi is not None, f"{name}.{field}"
                assert -math.inf < lo < hi < math.inf



def preset_controllers() -> dict:
    from flycore.scenario import preset_paths

    scenarios = {name: load(name) for name in sorted(preset_paths())}
    return {name: s.controller for name, s in scenarios.items() if s.controller is not None}


def test_gain_bounds_lie_10_to_1000_times_above_the_largest_preset_value():
    """docs/conventions.md: every gain's bound is 10–1000 × the largest |value| any preset
    gives it, so a slip of orders of magnitude is refused and no preset is near a bound."""
    largest: dict[tuple[str, str], tuple[float, float]] = {}
    for controller in preset_controllers().values():
        for _, config in controller:
            if not isinstance(config, BaseModel):
                continue
            for field, info in type(config).model_fields.items():
                bounds = [m.le for m in info.metadata if getattr(m, "le", None) is not None]
                if field.startswith(("gain", "integral")) and bounds:
                    key = (type(config).__name__, field)
                    value = abs(getattr(config, field))
                    largest[key] = (max(value, largest.get(key, (0.0,))[0]), bounds[0])
    ratios = {k: bound / value for k, (value, bound) in largest.items() if value > 0}
    print("bound / largest preset value: " + ", ".join(
        f"{c}.{f} {r:.0f}" for (c, f), r in sorted(ratios.items())))
    assert len(ratios) >= 15  # the rate, velocity, throttle and tunnel gains
    assert all(10 <= r <= 1000 for r in ratios.values()), ratios


def test_presets_command_at_most_6_rad_s_and_0_4_m_s():
    """docs/conventions.md, the set-point ranges' "why" column: the presets' rate
    set-points reach at most 6 rad/s (Fig. 10) and their velocity set-points 0.4 m/s;
    the body-angle figure's speeds reach 1.0 m/s (the gain schedule's range)."""
    from flycore.figures import SPEEDS
    from flycore.signals import extremes

    rates, speeds = [], []
    for controller in preset_controllers().values():
        rate = controller.angular_rate
        for name in ("setpoint_pitch_rate", "setpoint_yaw_rate", "setpoint_roll_rate"):
            rates.extend(extremes(getattr(rate, name)))
        for loop in ("forward_velocity", "lateral_velocity", "vertical_velocity"):
            speeds.extend(extremes(getattr(controller, loop).setpoint))
    print(f"largest |rate set-point| {max(map(abs, rates))} rad/s, |velocity| "
          f"{max(map(abs, speeds))} m/s; the figure's speeds {SPEEDS} m/s")
    assert max(map(abs, rates)) == 6.0
    assert max(map(abs, speeds)) <= 0.4 and max(SPEEDS) == 1.0

def test_simulation_set_refuses_an_out_of_range_set_point_and_changes_nothing():
    sim = Simulation(load("hover", duration=0.01))
    with pytest.raises(ScenarioError) as err:
        sim.set("controller.altitude.setpoint", {"kind": "sine", "amplitude": 20,
                                                 "frequency": 1})
    assert err.value.field == "controller.altitude.setpoint"
    assert str(err.value) == ("controller.altitude.setpoint: must stay within -10 … 10 m "
                              "(got sine, reaches -20)")
    assert sim.scenario.controller.altitude.setpoint == 0.0
    with pytest.raises(ScenarioError) as err:
        sim.set("controller.vertical_velocity.setpoint", 3.0)
    assert str(err.value) == ("controller.vertical_velocity.setpoint: must stay within -2 … 2 "
                              "m/s (got 3.0)")


def test_errors_share_one_format_and_expose_the_field():
    from flycore.scenario import format_error

    with pytest.raises(ScenarioError) as err:
        validate({"wind": {"gusts": [{"kind": "step", "velocity": [0, 0, 50]}]}})
    e = err.value
    assert (e.field, e.detail) == ("wind.gusts.0.velocity",
                                   "each component must be finite and within ±20.0 m/s")
    assert str(e) == format_error(e.problems) == f"{e.field}: {e.detail}"


# --- output files --------------------------------------------------------------------

def test_out_into_a_missing_folder_creates_it(tmp_path):
    out = tmp_path / "new" / "deeper" / "run.csv"
    assert cli.main(["run", "hover", "--duration", "0.002", "--out", str(out)]) == 0
    assert out.read_text().startswith("t,x,y,z")


def test_out_that_cannot_be_written_is_refused_before_simulating(tmp_path, capsys,
                                                                  monkeypatch):
    from flycore import simulation

    def no_run(*args, **kwargs):
        raise AssertionError("simulated although the output cannot be written")

    monkeypatch.setattr(simulation.Simulation, "__init__", no_run)
    (tmp_path / "afile").write_text("")
    bad = tmp_path / "afile" / "run.csv"
    assert fails(["run", "hover", "--out", str(bad)], capsys) == (
        f"error: --out: cannot write {bad}: {tmp_path / 'afile'} is a file, not a folder")
    if sys.platform.startswith("linux"):  # a folder nobody may create files in
        line = fails(["run", "hover", "--out", "/proc/flycore-run.csv"], capsys)
        assert line.startswith("error: --out: cannot write /proc/flycore-run.csv (")


def test_recorder_refuses_an_unknown_format_in_its_own_words(tmp_path):
    rec = Recorder(["t"])
    with pytest.raises(ValueError) as err:
        rec.save(tmp_path / "x.xlsx")
    assert str(err.value) == (f"{tmp_path / 'x.xlsx'}: unknown format '.xlsx'; "
                              "Recorder.save writes .csv or .parquet")


def test_advance_refuses_a_negative_duration():
    sim = Simulation(load("hover", duration=0.01))
    with pytest.raises(ValueError, match=r"advance: duration must be .* \(got -1\)"):
        sim.advance(-1)
    assert sim.t == 0.0


# --- controllers and DART ------------------------------------------------------------

class Fails:
    """A controller that works until t_bad, then returns `bad`."""

    def __init__(self, bad, t_bad=0.002):
        self.bad, self.t_bad = bad, t_bad

    def step(self, t, estimates, dt):
        return self.bad if t >= self.t_bad else ModeCommands()


def test_controller_returning_nan_stops_with_its_name_and_field_and_keeps_the_record(capfd):
    sim = Simulation(load("hover", duration=0.01), controller=Fails(ModeCommands(
        amplitude_change=math.nan)))
    with pytest.raises(ControllerError) as err:
        sim.run()
    assert str(err.value) == ("controller Fails: step() returned amplitude_change = nan at "
                              "t = 0.0020 s; every ModeCommands field must be a finite number "
                              "(rad; frequency_change in Hz)")
    # Rows every 0.5 ms until the failure; control runs before the recorder at 2 ms.
    np.testing.assert_allclose(sim.recorder["t"], [0.0, 0.0005, 0.001, 0.0015])
    with pytest.raises(ControllerError):  # stays stopped
        sim.advance(0.001)
    assert "Warning" not in capfd.readouterr().err  # nothing reached DART


def test_controller_returning_a_float_names_the_type():
    sim = Simulation(load("hover", duration=0.01), controller=Fails(0.1, t_bad=0.0))
    with pytest.raises(ControllerError, match=r"^controller Fails: step\(\) returned float at "
                                              r"t = 0\.0000 s; it must return "
                                              r"flycore\.kinematics\.ModeCommands$"):
        sim.run()


def test_a_diverging_run_stops_cleanly_without_dart_warnings(capfd):
    sim = Simulation(load("hover", duration=0.05))
    sim.advance(0.002)
    dq = sim.plant.skel.getVelocities()
    dq[3] = 1e200  # finite state, but forces that overflow
    sim.plant.skel.setVelocities(dq)
    with pytest.raises(Divergence, match="non-finite aerodynamic wrench or wing command"):
        sim.advance(0.01)
    assert len(sim.recorder) == 5
    err = capfd.readouterr().err
    assert "Warning" not in err and "Non-finite" not in err, err


# --- end to end: a real process --------------------------------------------------------

def test_the_command_prints_one_line_and_no_traceback(tmp_path):
    (tmp_path / "broken.yaml").write_text("duration: [0.1\n")
    proc = subprocess.run([sys.executable, "-m", "flycore", "run", "broken.yaml"],
                          capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr == ("error: broken.yaml: not valid YAML, line 2: expected ',' or ']', "
                           "but got '<stream end>' (while parsing a flow sequence that starts "
                           "on line 1)\n")


def test_presets_into_a_closed_pipe_prints_no_traceback():
    # The reader is gone before the command writes (as `flycore presets | head -0`).
    proc = subprocess.Popen([sys.executable, "-m", "flycore", "presets"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait() == 141
    assert err == ""


def test_figures_into_a_file_is_refused_before_simulating(tmp_path, capsys):
    (tmp_path / "afile").write_text("")
    assert fails(["figures", "--out", str(tmp_path / "afile")], capsys) == (
        f"error: --out: cannot make the folder {tmp_path / 'afile'} (File exists)")


def test_tunnel_controller_without_the_eye_is_a_scenario_error(capsys):
    assert fails(["run", "hover", "--set", "controller.tunnel.enabled=true"], capsys) == (
        "error: controller.tunnel.enabled: is true but sensors.vision is false (the tunnel "
        "controller steers on the eye's wfi)")


def test_simulation_set_validates_sections_that_do_not_validate_on_assignment():
    sim = Simulation(load("hover", duration=0.01))
    with pytest.raises(ScenarioError) as err:
        sim.set("wind.steady", [30.0, 0.0, 0.0])
    assert str(err.value) == "wind.steady: each component must be finite and within ±20.0 m/s"
    with pytest.raises(ScenarioError, match=r"^wind\.gusts\.0\.frequency: required field"):
        sim.set("wind.gusts", [{"kind": "sine", "amplitude": 1.0}])
    assert sim.scenario.wind.steady == (0.0, 0.0, 0.0) and sim.scenario.wind.gusts == []


def test_fourier_coefficients_are_checked_and_named(capsys):
    assert fails(["info", "--set", "kinematics.fourier={stroke: {mean: 1, cos: [x]}, "
                  "deviation: {}, rotation: {}}"], capsys) == (
        "error: hover: kinematics.fourier: stroke.cos.0: must be a number (got 'x')")
    assert fails(["info", "--set", "kinematics.fourier={stroke: {mean: 10}}"], capsys) == (
        "error: hover: kinematics.fourier: needs a series for each of stroke, deviation, "
        "rotation (missing: deviation, rotation)")


def test_simulation_set_names_the_full_path_inside_a_list():
    sim = Simulation(load("gust_rejection", duration=0.01))
    with pytest.raises(ScenarioError) as err:
        sim.set("wind.gusts.0.start", -1.0)
    assert (err.value.field, err.value.detail) == ("wind.gusts.0.start",
                                                   "must be ≥ 0 s (got -1.0)")
