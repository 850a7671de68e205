"""Steady wind and gusts (paper §II.D.2).

A wind field is plain data (pydantic): a steady vector plus any number of gusts, which
add. Temporal gusts: a step (Eq. 28), a 1−cosine transition or bump over a duration,
a sinusoid along a direction. Spatial gusts: still air on one side of a plane, a moving
stream on the other, with an abrupt or a 1−cosine transition of a given width. The
field is compiled to one array that a numba kernel evaluates every physics step.

Spatial gusts are evaluated at the body's centre of mass: a fly is 2.5 mm long, gust
transitions are centimetres to metres.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from numba import njit
from pydantic import BaseModel, ConfigDict, Field, field_validator

Vector = tuple[float, float, float]
MAX_SPEED = 20.0  # m/s; far above any flight-arena or field gust a fly meets


def _finite_vector(v: Vector) -> Vector:
    if not all(math.isfinite(x) and abs(x) <= MAX_SPEED for x in v):
        raise ValueError(f"each component must be finite and within ±{MAX_SPEED} m/s")
    return v


class _Gust(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True)
    start: float = Field(0.0, ge=0, description="onset time t_g (s)")


class StepGust(_Gust):
    """V(t) = 0 for t < t_g, V_g otherwise (paper Eq. 28)."""

    kind: Literal["step"] = "step"
    velocity: Vector = Field(description="V_g (m/s, world)")
    _check = field_validator("velocity")(_finite_vector)


class CosineGust(_Gust):
    """The 1−cosine discrete gust: ``ramp`` rises as ½(1−cos πτ/T) to V_g and stays;
    ``bump`` is ½(1−cos 2πτ/T), back to zero after T (τ = t − t_g, T = duration)."""

    kind: Literal["one_minus_cosine"] = "one_minus_cosine"
    velocity: Vector
    duration: float = Field(gt=0, le=100, description="gust length in time T (s)")
    shape: Literal["ramp", "bump"] = "ramp"
    _check = field_validator("velocity")(_finite_vector)


class SineGust(_Gust):
    """A sinusoid A sin(2π f τ + phase) along a direction, from t_g on."""

    kind: Literal["sine"] = "sine"
    direction: Vector = (1.0, 0.0, 0.0)
    amplitude: float = Field(ge=0, le=MAX_SPEED, description="m/s")
    frequency: float = Field(gt=0, le=1000, description="Hz")
    phase: float = Field(0.0, description="rad")

    @field_validator("direction")
    @classmethod
    def _unit(cls, v: Vector) -> Vector:
        n = math.sqrt(sum(x * x for x in v))
        if not math.isfinite(n) or n == 0:
            raise ValueError("direction must be a non-zero finite vector")
        return tuple(x / n for x in v)


class SpatialGust(BaseModel):
    """Still air where (x − point)·normal < 0, a stream of `velocity` beyond; the
    transition is abrupt (width 0) or ½(1−cos) over `width` metres along the normal."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True)
    kind: Literal["spatial"] = "spatial"
    point: Vector = (0.0, 0.0, 0.0)
    normal: Vector = (1.0, 0.0, 0.0)
    velocity: Vector
    width: float = Field(0.0, ge=0, le=100, description="transition width (m)")
    _check = field_validator("velocity")(_finite_vector)
    _unit = field_validator("normal")(SineGust._unit.__func__)


Gust = Annotated[StepGust | CosineGust | SineGust | SpatialGust, Field(discriminator="kind")]


class Wind(BaseModel):
    """Steady wind plus gusts; all velocities in m/s, world frame."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True)
    steady: Vector = (0.0, 0.0, 0.0)
    gusts: list[Gust] = Field(default_factory=list, max_length=64)
    _check = field_validator("steady")(_finite_vector)

    def compile(self) -> np.ndarray:
        """(n, 16) table for `wind_velocity`; row 0 is the steady wind."""
        rows = [[0.0, 0.0, 0.0, 0.0, *self.steady] + [0.0] * 9]
        for g in self.gusts:
            row = np.zeros(16)
            if isinstance(g, StepGust):
                row[:7] = [1, g.start, 0, 0, *g.velocity]
            elif isinstance(g, CosineGust):
                row[:7] = [2, g.start, g.duration, 0 if g.shape == "ramp" else 1, *g.velocity]
            elif isinstance(g, SineGust):
                row[:10] = [3, g.start, 0, 0, *(g.amplitude * np.array(g.direction)),
                            g.frequency, g.phase, 0]
            else:
                row[:4] = [4, 0, g.width, 0]
                row[4:7] = g.velocity
                row[7:10] = g.point
                row[10:13] = g.normal
            rows.append(list(row))
        return np.array(rows, dtype=float)

    def velocity(self, t: float, position=(0.0, 0.0, 0.0)) -> np.ndarray:
        """Air velocity (m/s, world) at time t (s) and position (m, world)."""
        return wind_velocity(self.compile(), float(t), np.asarray(position, dtype=float))


@njit(cache=True)
def wind_velocity(table, t, position):
    """Sum of the rows of a compiled wind table at time t and position (world)."""
    v = np.zeros(3)
    for i in range(table.shape[0]):
        row = table[i]
        kind = int(row[0])
        vel = row[4:7]
        tau = t - row[1]
        if kind == 0:
            v += vel
        elif kind == 1:
            if tau >= 0:
                v += vel
        elif kind == 2:
            if tau >= 0:
                x = min(tau / row[2], 1.0)  # fraction of the gust length
                if row[3] == 0:  # ramp
                    s = 0.5 * (1 - math.cos(math.pi * x))
                else:  # bump
                    s = 0.5 * (1 - math.cos(2 * math.pi * x))
                v += s * vel
        elif kind == 3:
            if tau >= 0:
                v += math.sin(2 * math.pi * row[7] * tau + row[8]) * vel
        elif kind == 4:
            d = (position[0] - row[7]) * row[10] + (position[1] - row[8]) * row[11] + (
                position[2] - row[9]
            ) * row[12]
            width = row[2]
            if width <= 0:
                s = 1.0 if d >= 0 else 0.0
            else:
                s = min(1.0, max(0.0, d / width + 0.5))
                s = 0.5 * (1 - math.cos(math.pi * s))
            v += s * vel
    return v
