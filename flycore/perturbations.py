"""External torque pulses on the body: the magnetic-pulse experiments on freely flying
flies, in which a short torque about one body axis knocks the fly and its correction is
filmed (Ristroph et al. 2010, PNAS 107:4820, pitch and yaw; Beatus, Guckenheimer & Cohen
2015, J. R. Soc. Interface 12:20150075, roll).

A pulse is plain data (like a gust); the list compiles to one table that the plant kernel
adds to the body's generalised force every physics step. The aerodynamic wrench that is
recorded stays aerodynamic: a pulse is not an air force.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

# A pulse of 1e-6 N·m spins a 1 mg fly (pitch inertia ~1e-13 kg·m², flycore info) at
# 1e7 rad/s² — far beyond any experiment (Ristroph et al. 2010 used ≈ 1e-9 N·m); the bound
# only keeps a typing slip from being simulated.
MAX_TORQUE = 1e-6


class TorquePulse(BaseModel):
    """A constant torque about a named body axis from `start` for `duration` seconds.

    Signs are the named rates' (docs/conventions.md): a positive pitch torque pitches the
    nose up, a positive roll torque rolls right-side down, a positive yaw torque turns
    left (counter-clockwise seen from above).
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True)
    axis: Literal["roll", "pitch", "yaw"]
    torque: float = Field(ge=-MAX_TORQUE, le=MAX_TORQUE, description="N·m, about the body axis")
    start: float = Field(0.0, ge=0, le=3600, description="s")
    # 5 ms: about the magnetic pulses of Ristroph et al. (2010) and Beatus et al. (2015).
    duration: float = Field(5e-3, gt=0, le=10, description="s")


# Body-frame (FLU) unit axis of each named torque: pitch_rate = −ω_y (docs/conventions.md).
AXES = {"roll": (1.0, 0.0, 0.0), "pitch": (0.0, -1.0, 0.0), "yaw": (0.0, 0.0, 1.0)}


def compile_pulses(pulses: list[TorquePulse]) -> np.ndarray:
    """(n, 5) table for the plant kernel: [start, end, τ_x, τ_y, τ_z] (s, N·m, body FLU).

    Always at least one row (an inert one), so the kernel's array type never changes."""
    rows = [[0.0, 0.0, 0.0, 0.0, 0.0]]
    for p in pulses:
        rows.append([p.start, p.start + p.duration, *(p.torque * np.array(AXES[p.axis]))])
    return np.array(rows, dtype=float)
