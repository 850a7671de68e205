"""Request and response models of the REST API: everything a client sends is validated
here, at the edge, with bounds; unknown fields are refused."""

from __future__ import annotations

import re
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from flycore.perturbations import MAX_TORQUE

MAX_ADVANCE = 60.0  # s of simulated time per POST /sim/advance (≈ 35 s of wall time)
MAX_RUN_DURATION = 600.0  # s of simulated time per headless run
# A run's work and memory: 5e7 physics steps is ~10 minutes of one core at the default
# dt (flycore bench: ≈ 1.7× real time); 2e6 recorded rows of ~45 float64 columns ≈ 0.7 GB.
MAX_STEPS = 5e7
MAX_ROWS = 2e6
MAX_FILE = 10 * 1024 * 1024  # bytes per uploaded file
FILE_NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]{0,99}")
# What an upload may be: tables (kinematics, trajectories, Braid archives), meshes and
# scenario files (the viewer's picker offers them) — data, never a name Python could
# import (.py, .pyc, .so, .pth) (F2).
UPLOAD_SUFFIXES = (".csv", ".txt", ".dat", ".tsv", ".gz", ".braidz", ".stl", ".obj", ".ply",
                   ".json", ".yaml", ".yml")
# What the data directory may hold and do at once (SECURITY.md, F12, F13, F15): these
# bound a server's disk by a few GB and its conversions to a couple of cores.
MAX_UPLOADS = 200  # uploaded files
MAX_UPLOAD_BYTES = 500 * 1024 * 1024  # uploads together
MAX_RUNS_KEPT = 1000  # run folders (≤ 0.7 GB each at MAX_ROWS); DELETE ?remove=true frees
MAX_VIDEOS = 4  # cached videos per run (each (speed, fps) is one file)
MAX_HEAVY = 2  # CSV conversions, .viser exports and videos being made at once
MAX_STREAMS = 32  # clients of GET /state/stream at once
MIN_FREE = 256 * 1024 * 1024  # bytes the data directory's disk keeps free (else 507)


class _Request(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class ScenarioRequest(_Request):
    """A preset by name, or a whole scenario document; overrides by dotted path."""

    preset: str | None = Field(None, description="preset name (GET /presets)", max_length=100)
    scenario: dict[str, Any] | None = Field(None, description="a scenario document")
    overrides: dict[str, Any] = Field(
        default_factory=dict, description='{"dotted.path": value}, e.g. '
        '{"controller.forward_velocity.setpoint": 0.3}', max_length=100)

    @model_validator(mode="after")
    def _one_source(self) -> ScenarioRequest:
        if (self.preset is None) == (self.scenario is None):
            raise ValueError("give exactly one of 'preset' or 'scenario'")
        return self


class RunRequest(ScenarioRequest):
    duration: float | None = Field(None, gt=0, le=MAX_RUN_DURATION,
                                   description="simulated seconds (default: the scenario's)")
    label: str | None = Field(None, max_length=200, description="a name for the run")


class AdvanceRequest(_Request):
    duration: float = Field(gt=0, le=MAX_ADVANCE, description="simulated seconds")


class SpeedRequest(_Request):
    speed: float | Literal["max"] = Field(
        description="× real time, 0.001 (slow motion) to 100, or 'max' (as fast as it goes)")

    @field_validator("speed")
    @classmethod
    def _range(cls, v: float | str) -> float | str:
        if v != "max" and not 0.001 <= v <= 100:
            raise ValueError("speed must be 'max' or within 0.001…100 (× real time)")
        return v


class WindRequest(_Request):
    # A list, not the scenario's tuple: schemathesis mis-reads a tuple's `prefixItems`
    # in a response schema. The scenario's own validation bounds each component.
    steady: list[float] = Field(min_length=3, max_length=3,
                                description="steady wind [x, y, z] (m/s, world frame)")


class PerturbationRequest(_Request):
    axis: Literal["pitch", "roll", "yaw"]
    torque: float = Field(ge=-MAX_TORQUE, le=MAX_TORQUE, description="N·m about the body axis")
    duration: float = Field(5e-3, gt=0, le=1.0, description="s (default 5 ms)")


class Error(BaseModel):
    detail: str
    field: str | None = Field(None, description="the field the error is about (dotted)")


class Health(BaseModel):
    status: Literal["ok", "degraded"]
    version: str
    session: Literal["alive", "restarting", "stopped"]
    detail: str | None = Field(None, description="why the session is not alive")
    restarts: int = Field(0, description="times the session process was restarted")
    recovered: list[str] = Field(default_factory=list,
                                 description="recordings kept from sessions that died")


class Preset(BaseModel):
    name: str
    summary: str


class GustEntry(BaseModel):
    id: int
    gust: dict[str, Any]


class State(BaseModel):
    """The live session now (SI units; world frame z up; body rates named). A value the
    state does not have (a sensor the scenario lacks, a diverged state) is null."""

    t: float = Field(description="s")
    status: Literal["paused", "running", "diverged", "failed", "loading", "stopped"]
    reason: str | None = Field(None, description="why it diverged, failed or stopped")
    diverged_at: float | None = None
    speed: float | Literal["max"]
    rtf: float = Field(description="achieved real-time factor over the last second")
    behind: bool = Field(description="the machine cannot keep the chosen speed")
    preset: str | None
    scenario: str | None
    revision: int = Field(description="counts changes to the live scenario")
    position: list[float | None] = Field(description="m, world")
    velocity: list[float | None] = Field(description="m/s, world")
    attitude: dict[str, float | None] = Field(description="roll, pitch (body angle), yaw (rad)")
    rates: dict[str, float | None] = Field(
        description="roll_rate, pitch_rate, yaw_rate (rad/s, body)")
    force: list[float | None] = Field(description="last aerodynamic force (N, world)")
    torque: dict[str, float | None] = Field(description="last aerodynamic torque (N·m, body axes)")
    wind: list[float | None] = Field(description="air velocity at the fly (m/s, world)")
    sensors: dict[str, float | None]
    estimates: dict[str, float | None]
    setpoints: dict[str, float | None]
    modes: dict[str, float | None]
    lptc: dict[str, float | None] = Field(
        description="HS/VS cells (lptc_hsn_left …; null without motion_vision.lptc)")


class RunStatus(BaseModel):
    id: str
    status: Literal["queued", "running", "done", "diverged", "failed", "cancelled"]
    label: str | None = None
    scenario: str | None = None
    duration: float | None = None
    created: float
    progress: float = Field(description="0…1")
    error: str | None = None
    wall_time: float | None = Field(None, description="s")
    rows: int | None = None
