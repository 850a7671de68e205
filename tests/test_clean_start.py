"""A clean start: the first wingbeat carries no kick from starting the wings mid-ripple."""

from __future__ import annotations

import numpy as np
import pytest

from flycore.scenario import load
from flycore.simulation import Simulation


def _first_beat_pitch_rate(preset: str, start: str) -> float:
    sc = load(preset, duration=0.01)
    sc = load(preset, duration=0.01, initial={**sc.initial.model_dump(), "start": start})
    rec = Simulation(sc).run()
    first = rec["t"] < 1.0 / sc.kinematics.frequency
    return float(np.mean(rec["pitch_rate"][first]))


@pytest.mark.parametrize("preset", ["hover", "hover_halteres", "hover_paper", "forward_step",
                                    "tunnel"])
def test_first_wingbeat_mean_pitch_rate_is_small(preset):
    """Acceptance: |mean pitch rate| ≤ 2 rad/s over the first wingbeat. Started from rest,
    the body's velocity is its periodic ripple minus the ripple's value at the start
    phase, a constant offset; the rest start shows it (> 5 rad/s) so the check can fail."""
    trimmed = _first_beat_pitch_rate(preset, "trimmed")
    rest = _first_beat_pitch_rate(preset, "rest")
    print(f"{preset}: first-wingbeat mean pitch rate {trimmed:+.3f} rad/s trimmed, "
          f"{rest:+.3f} rad/s from rest")
    assert abs(trimmed) <= 2.0
    assert abs(rest) > 5.0
