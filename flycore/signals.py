"""Set-point signals: a constant, a sinusoid, a step, or a table — plain data."""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator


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


def evaluate(setpoint: SetPoint, t: float) -> float:
    """The set-point's value at time t (s)."""
    return float(setpoint) if isinstance(setpoint, int | float) else setpoint(t)
