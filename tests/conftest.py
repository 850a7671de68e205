"""Shared fixtures: closed-loop preset runs are the expensive part of the suite, so each
distinct run is simulated once per session and shared by every test that asserts on it."""

from __future__ import annotations

from functools import cache

import numpy as np

from flycore.scenario import load
from flycore.simulation import Simulation


@cache
def _preset_run(name: str, overrides: tuple[str, ...], fields: tuple) -> tuple:
    sim = Simulation(load(name, list(overrides), **dict(fields)))
    sim.run()
    rec = sim.recorder.as_dict()
    for v in rec.values():
        v.setflags(write=False)  # shared between tests: nobody may change it
    return sim.plant.f0, rec


def preset_run(name: str, *overrides: str, **fields) -> tuple[float, dict[str, np.ndarray]]:
    """(wingbeat frequency f0 in Hz, read-only recording) of a preset run to its duration,
    with `--set`-style overrides and keyword fields; cached for the session."""
    return _preset_run(name, tuple(overrides), tuple(sorted(fields.items())))
