"""Set-point signals: a constant, a sinusoid, a step, or a table — plain data."""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, model_validator


class _Signal(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True, allow_inf_nan=False)


class Sine(_Signal):
    """offset + amplitude · sin(2π f (t − start) + phase) from `start` on; offset before."""

    kind: Literal["sine"] = "sine"
    amplitude: float = Field(allow_inf_nan=False)
    frequency: float = Field(gt=0, le=1e3, description="Hz")
    offset: float = Field(0.0, allow_inf_nan=False)
    phase: float = Field(0.0, allow_inf_nan=False, description="rad")
    start: float = Field(0.0, ge=0, description="s")

    def __call__(self, t: float) -> float:
        if t < self.start:
            return self.offset
        return self.offset + self.amplitude * math.sin(
            2 * math.pi * self.frequency * (t - self.start) + self.phase)


class Step(_Signal):
    """`before` until `time`, `after` from then on."""

    kind: Literal["step"] = "step"
    before: float = Field(0.0, allow_inf_nan=False)
    after: float = Field(allow_inf_nan=False)
    time: float = Field(0.0, ge=0, description="s")

    def __call__(self, t: float) -> float:
        return self.after if t >= self.time else self.before


class Table(_Signal):
    """Linear interpolation of (t, value) points; held constant outside them."""

    kind: Literal["table"] = "table"
    t: list[float] = Field(min_length=1, max_length=100_000)
    value: list[float] = Field(min_length=1, max_length=100_000)

    @model_validator(mode="after")
    def _shape(self) -> Table:
        if len(self.t) != len(self.value):
            raise ValueError("t and value must have the same length")
        if any(b < a for a, b in zip(self.t, self.t[1:], strict=False)):
            raise ValueError("t must be non-decreasing")
        if not all(math.isfinite(x) for x in self.t + self.value):
            raise ValueError("t and value must be finite")
        return self

    def __call__(self, t: float) -> float:
        return float(np.interp(t, self.t, self.value))


Signal = Annotated[Sine | Step | Table, Field(discriminator="kind")]
SetPoint = Annotated[float, Field(allow_inf_nan=False)] | Signal


def extremes(setpoint: SetPoint) -> tuple[float, float]:
    """The lowest and highest value the set-point ever takes."""
    if isinstance(setpoint, Sine):
        a = abs(setpoint.amplitude)
        return setpoint.offset - a, setpoint.offset + a
    if isinstance(setpoint, Step):
        return min(setpoint.before, setpoint.after), max(setpoint.before, setpoint.after)
    if isinstance(setpoint, Table):
        return min(setpoint.value), max(setpoint.value)
    return float(setpoint), float(setpoint)


def bounded(low: float, high: float, unit: str) -> object:
    """A SetPoint type whose every value must lie in [low, high] (in `unit`): a
    sinusoid's offset ± amplitude, both sides of a step, every table value."""

    def check(setpoint: SetPoint) -> SetPoint:
        lo, hi = extremes(setpoint)
        if lo < low or hi > high:
            reach = lo if lo < low else hi
            shown = "" if lo == hi else f", reaches {reach:g}"
            raise ValueError(f"must stay within {low:g} … {high:g} {unit} (got "
                             f"{setpoint if lo == hi else type(setpoint).__name__.lower()}"
                             f"{shown})")
        return setpoint

    return Annotated[SetPoint, AfterValidator(check),
                     Field(json_schema_extra={"minimum": low, "maximum": high, "unit": unit})]


def evaluate(setpoint: SetPoint, t: float) -> float:
    """The set-point's value at time t (s)."""
    return float(setpoint) if isinstance(setpoint, int | float) else setpoint(t)
