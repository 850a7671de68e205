"""Shared fixtures: closed-loop preset runs are the expensive part of the suite, so each
distinct run is simulated once per session and shared by every test that asserts on it."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from flycore.scenario import load
from flycore.simulation import Simulation

# Tests of whole running systems — live servers in subprocesses, the headless browser,
# the soak, the API fuzz, the wheel in a fresh venv, the Docker image — are the `system`
# tier: `make test` runs the rest in parallel first (the suite a code change is checked
# against), then these one at a time, since they measure or depend on a machine that is not shared.
SYSTEM = {"test_viewer_browser.py", "test_server_soak.py", "test_server_fuzz.py",
          "test_server_load.py", "test_server_live.py", "test_packaging.py",
          "test_docker_image.py", "test_viewer_controls.py", "test_security.py"}


def pytest_collection_modifyitems(items):
    for item in items:
        if item.path.name in SYSTEM:
            item.add_marker(pytest.mark.system)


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
