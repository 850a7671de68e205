"""Repeated timing: one place for the warm-up, the repeats and their statistics.

A benchmark supplies a `sample()` that measures everything once and returns a dict of
floats; `repeat` calls it after warm-up calls and reports, per key, the median, min and
max over the repeats, so one noisy sample on a shared machine decides nothing.
"""

from __future__ import annotations

import statistics
from collections.abc import Callable


def summarise(values: list[float], unit: str) -> dict:
    """{'median', 'min', 'max', 'repeats', 'unit'} of repeated measurements."""
    return {"median": statistics.median(values), "min": min(values), "max": max(values),
            "repeats": len(values), "unit": unit}


def constant(value: float | int, unit: str) -> dict:
    """A figure that is not timed (a setting, a count): {'value', 'unit'}."""
    return {"value": value, "unit": unit}


def repeat(sample: Callable[[], dict[str, float]], units: dict[str, str], repeats: int = 5,
           warmup: int = 1) -> dict[str, dict]:
    """Call `sample` `warmup` times (discarded: compilation, caches), then `repeats`
    times; returns {key: summarise(values, units[key])} for every key it returns."""
    if repeats < 1:
        raise ValueError(f"repeats must be at least 1 (got {repeats})")
    for _ in range(warmup):
        sample()
    runs = [sample() for _ in range(repeats)]
    return {k: summarise([r[k] for r in runs], units[k]) for k in runs[0]}


def shown(entry: dict) -> str:
    """'9.9 µs (9.7–10.3, 5 repeats)' or '25 µs' for a table."""
    unit = entry["unit"]
    if "value" in entry:
        v = entry["value"]
        return f"{v:.4g} {unit}" if isinstance(v, float) else f"{v} {unit}"
    return (f"{entry['median']:.4g} {unit} ({entry['min']:.4g}–{entry['max']:.4g}, "
            f"{entry['repeats']} repeats)")
