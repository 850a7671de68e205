"""The controller's adjustable numbers, read from its schema (flycore.control's pydantic
models), so the viewer's sliders follow the schema rather than a hand-kept list.

Every number field of each loop's config (gains, set-points, thresholds, time
constants) becomes a `GainSpec` with the field's description as its unit and a range:
the schema's bounds (`ge`/`gt`/`le`/`lt`) where they are a usable span, otherwise ±3× the
loaded value (±1 for a zero) clipped to the bounds. A set-point that is a signal (a step
or a sine) is not a number and gets no slider. `enabled` flags become checkboxes.
"""

from __future__ import annotations

import math
import sys
import typing
from dataclasses import dataclass

import annotated_types as at
from pydantic import BaseModel

from flycore.control import ControllerConfig

SKIP = {"rate", "sensing", "mixing", "axis"}  # not gains: rates, sources, choices, matrices
USABLE_SPAN = 100.0  # schema bounds wider than this × the soft span are not a slider's


@dataclass(frozen=True)
class GainSpec:
    """One adjustable field: its dotted path under `controller`, label, unit, range."""

    path: str
    label: str
    unit: str
    kind: str  # "number" or "flag"
    lo: float = 0.0
    hi: float = 1.0
    step: float = 0.01


def _bounds(info) -> tuple[float, float, bool, bool]:
    lo, hi, lo_open, hi_open = -math.inf, math.inf, False, False
    for m in info.metadata:
        if isinstance(m, at.Ge):
            lo = float(m.ge)
        elif isinstance(m, at.Gt):
            lo, lo_open = float(m.gt), True
        elif isinstance(m, at.Le):
            hi = float(m.le)
        elif isinstance(m, at.Lt):
            hi, hi_open = float(m.lt), True
    return lo, hi, lo_open, hi_open


def _is_number(annotation) -> bool:
    """float, or a union (a SetPoint) whose members include a float."""
    if annotation is float:
        return True
    args = typing.get_args(annotation)
    if typing.get_origin(annotation) is typing.Annotated:
        return _is_number(args[0])
    return any(_is_number(a) for a in args)


def slider_range(value: float, info) -> tuple[float, float, float]:
    """(lo, hi, step) of a slider for a field now at `value`."""
    lo, hi, lo_open, hi_open = _bounds(info)
    a = abs(value)
    soft = (value - 3 * a, value + 3 * a) if a > 0 else (-1.0, 1.0)
    if not _usable(soft[1] - soft[0]):  # a subnormal or a huge value: a unit span
        soft = (-1.0, 1.0)
    width = soft[1] - soft[0]
    if math.isfinite(lo) and math.isfinite(hi) and hi - lo <= USABLE_SPAN * width:
        r_lo, r_hi = lo, hi
    else:
        r_lo, r_hi = max(soft[0], lo), min(soft[1], hi)
    if not _usable(r_hi - r_lo):  # bounds that leave no span a slider can step through
        r_lo, r_hi = (lo, hi) if _usable(hi - lo) else (-1.0, 1.0)
    step = 10 ** math.floor(math.log10((r_hi - r_lo) / 200))
    if lo_open and r_lo <= lo:
        r_lo = lo + step
    if hi_open and r_hi >= hi:
        r_hi = hi - step
    return r_lo, r_hi, step


def _usable(span: float) -> bool:
    """A span a slider can show: finite, and wide enough that a 200th of it is a normal
    float (5e-324 gives a span whose log is undefined)."""
    return math.isfinite(span) and span / 200 >= sys.float_info.min


def gain_specs(gains: dict) -> list[GainSpec]:
    """The specs of every adjustable field of the live controller section `gains` (the
    JSON of `GET /gains`), loop by loop, in schema order."""
    specs = []
    for loop, loop_info in ControllerConfig.model_fields.items():
        model = loop_info.annotation
        if loop in SKIP or not (isinstance(model, type) and issubclass(model, BaseModel)):
            continue
        values = gains.get(loop, {})
        for name, info in model.model_fields.items():
            path, value = f"{loop}.{name}", values.get(name)
            if name in SKIP:
                continue
            if info.annotation is bool:
                specs.append(GainSpec(path, name, "", "flag"))
            elif _is_number(info.annotation) and isinstance(value, int | float):
                lo, hi, step = slider_range(float(value), info)
                specs.append(GainSpec(path, name, info.description or "", "number",
                                      lo, hi, step))
    return specs


def get_path(doc: dict, path: str):
    for key in path.split("."):
        doc = doc.get(key, {}) if isinstance(doc, dict) else {}
    return doc if not isinstance(doc, dict) else None


def patch_for(path: str, value) -> dict:
    """The JSON merge patch that sets one dotted field."""
    out: dict = {}
    node = out
    keys = path.split(".")
    for key in keys[:-1]:
        node = node.setdefault(key, {})
    node[keys[-1]] = value
    return out
