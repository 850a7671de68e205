"""`flycore validate`: every row of the table is a finite model value beside a published
one, and the closed-form rows agree with a hand computation."""

import contextlib
import io
import json
import math

import pytest

from flycore import cli

FIELDS = {"quantity", "flycore", "published", "spread", "ratio", "agrees", "source", "note"}


@pytest.fixture(scope="module")
def table():
    """The rows of `flycore validate --quick --json`, by quantity (≈ 4 s)."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert cli.main(["validate", "--quick", "--json"]) == 0
    return {row["quantity"]: row for row in json.loads(out.getvalue())}


def test_every_row_has_the_fields_and_a_finite_flycore_value(table):
    assert len(table) >= 5
    for name, row in table.items():
        assert set(row) == FIELDS, name
        assert math.isfinite(row["flycore"]) and math.isfinite(row["published"]), name
        assert row["ratio"] == pytest.approx(row["flycore"] / row["published"])
        assert row["source"], name


# The default wingbeat's stroke: first harmonic −63.599° cos + 9.882° sin (the paper's
# digitised free-flight wingbeat, Fig. 9), higher harmonics under 3.1° together; so the
# stroke sweeps Φ ≈ 2·√(63.599² + 9.882²)° = 128.7° twice a wingbeat at f = 200 Hz, on a
# wing R = 2.5 mm long with mean chord 0.699 mm.
PHI = math.radians(2 * math.hypot(63.599, 9.882))
TIP_SPEED = 2 * PHI * 200.0 * 2.5e-3  # m/s, = 2.247
NU = 1.81e-5 / 1.2  # m²/s: air at 20 °C (μ = 1.81e-5 Pa·s, ρ = 1.2 kg/m³)


def test_tip_speed_is_twice_the_stroke_amplitude_times_frequency_and_length(table):
    assert table["mean wing-tip speed (m/s)"]["flycore"] == pytest.approx(TIP_SPEED, rel=0.01)


def test_reynolds_number_is_tip_speed_times_chord_over_viscosity(table):
    hand = TIP_SPEED * 0.699e-3 / NU  # = 104
    assert table["wing Reynolds number"]["flycore"] == pytest.approx(hand, rel=0.01)


def test_the_text_table_marks_a_value_outside_the_published_spread():
    from flycore.validate import Row, format_table

    text = format_table([Row("q (s)", 2.0, 1.0, 0.5, "Someone 2000", "how")])
    assert "| q (s) | 2 | 1 ± 0.5 | 2.00 ✗ | Someone 2000 | how |" in text


def test_docs_hold_the_table_the_command_prints(table):
    """docs/validation.md's rows are the command's, at the precision they are printed
    (the lift row is averaged over 20 wingbeats there, 10 with --quick)."""
    from pathlib import Path

    doc = (Path(__file__).parents[1] / "docs" / "validation.md").read_text()
    rows = [line.split(" | ") for line in doc.splitlines() if line.startswith("| ")]
    documented = {r[0][2:]: r for r in rows[1:]}
    assert set(documented) == set(table)
    for name, row in table.items():
        value = float(documented[name][1])
        tolerance = 0.03 if name.startswith("mean lift") else 0.5 * 10 ** (
            -len(documented[name][1].partition(".")[2]))
        assert value == pytest.approx(row["flycore"], abs=tolerance), name
        assert documented[name][4] == row["source"], name


def test_agrees_is_the_published_spread_rule_and_every_row_agrees(table):
    """`agrees` is |flycore − published| ≤ spread (10 % of the value without one), checked
    here by hand on each row; and every row of the table agrees (a model that drifted off
    a published value turns this test red, not just the ✗ in the docs)."""
    for name, row in table.items():
        band = row["spread"] if row["spread"] is not None else 0.1 * abs(row["published"])
        assert row["agrees"] == (abs(row["flycore"] - row["published"]) <= band), name
        assert row["agrees"], (name, row["flycore"], row["published"], band)


def test_agrees_at_the_edges_of_the_band():
    from flycore.validate import Row

    assert Row("q", 1.5, 1.0, 0.5, "s", "n").agrees  # on the edge of ±0.5
    assert not Row("q", 1.51, 1.0, 0.5, "s", "n").agrees
    assert not Row("q", 0.49, 1.0, 0.5, "s", "n").agrees
    assert Row("q", -1.09, -1.0, None, "s", "n").agrees  # within 10 % of |−1|
    assert not Row("q", -1.2, -1.0, None, "s", "n").agrees
