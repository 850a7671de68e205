"""The README's examples run as written, each on its own, and print what the README says."""

import contextlib
import io
import re
from pathlib import Path

import numpy as np
import pytest

from flycore import cli

README = (Path(__file__).resolve().parent.parent / "README.md").read_text(encoding="utf-8")
PYTHON = re.findall(r"```python\n(.*?)```", README, flags=re.S)


def run_snippet(index: int, tmp_path, monkeypatch) -> str:
    """Execute README Python block `index` in a fresh namespace; returns what it printed."""
    monkeypatch.chdir(tmp_path)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(PYTHON[index], f"README.md python block {index}", "exec"), {})
    return out.getvalue()


def test_the_readme_has_the_three_python_examples_checked_here():
    assert len(PYTHON) == 3


def test_tethered_example_carries_the_weight_and_a_forward_stroke_pitches_up(
        tmp_path, monkeypatch):
    text = run_snippet(0, tmp_path, monkeypatch)
    rows = re.findall(r"<φ> = ([\d.]+) rad: lift ([\d.]+) × weight, pitch torque (\S+) N·m",
                      text)
    assert [r[0] for r in rows] == ["0.0", "0.1"], text
    lift = [float(r[1]) for r in rows]
    torque = [float(r[2]) for r in rows]
    # docs/plant.md: 0.98 × the weight at the trimmed body angle after settling; the
    # example's 5 beats at the hover preset's 45° stay within 10 % of it.
    assert all(0.88 <= x <= 1.08 for x in lift), lift
    assert torque[1] > torque[0]  # the centre of lift moved ahead of the COM: nose up
    header, first = (tmp_path / "tethered.csv").read_text().splitlines()[:2]
    assert header.startswith("t,x,y,z,") and "-0," not in first + ","


def test_live_set_point_example_reaches_the_new_speed_and_refuses_an_out_of_range_one(
        tmp_path, monkeypatch):
    text = run_snippet(1, tmp_path, monkeypatch)
    speed = float(re.search(r"forward velocity after 1 s: ([-\d.]+) m/s", text).group(1))
    # docs/control.md: forward_step settles at 0.309 m/s for a 0.3 m/s set-point.
    assert speed == pytest.approx(0.3, abs=0.05)
    assert "refused: controller.forward_velocity.setpoint" in text


def test_own_controller_example_turns_with_the_drum(tmp_path, monkeypatch):
    text = run_snippet(2, tmp_path, monkeypatch)
    torque = float(re.search(r"yaw torque (\S+) N·m", text).group(1))
    # The drum turns counter-clockwise; the syndirectional optomotor response turns the
    # fly the same way: positive yaw torque (nose to the left, docs/conventions.md).
    assert torque > 0 and np.isfinite(torque)


def test_the_readme_error_example_is_what_the_command_prints(capsys):
    block = re.search(r"```console\n\$ flycore (.*?)\n(error: .*?)\n```", README, flags=re.S)
    argv, expected = block.group(1).split(), block.group(2)
    assert cli.main(argv) == 2
    assert capsys.readouterr().err.strip() == expected


def test_the_readme_has_no_roadmap_wording():
    for phrase in ("later issue", "comes with a later", "will stream", "coming soon", "TODO"):
        assert phrase not in README


def test_pitch_rate_sine_drifts_backwards_as_the_readme_says():
    from flycore.scenario import load
    from flycore.simulation import Simulation

    assert "pitch_rate_sine" in README and "drifts backwards" in README
    sim = Simulation(load("pitch_rate_sine"))
    sim.run()
    x, y = sim.recorder["x"], sim.recorder["y"]
    # No velocity loop holds the position (paper Fig. 10): a drift of more than 40 body
    # lengths tail-first (−x) in 1 s, straight back, still going at the end.
    assert x[-1] < -0.1 and abs(y[-1]) < 0.01 * abs(x[-1])
    assert np.all(np.diff(x[len(x) // 2:]) < 0)  # still moving backwards at the end
