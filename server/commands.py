"""The session protocol: one typed command per operation, sent over the pipe with a
request id, and the reply that carries the same id back.

Commands are validated where they are built (in the server process), with the same
bounds as the REST models in `schemas`, and again where they are received: the session
process accepts nothing but these models, so no way in (REST, the viewer, a restart)
can hand it a speed of 0 or a NaN. A reply names the request it answers, so a reply that
arrives after its request gave up (a 504) is dropped, never taken for the next one's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, ClassVar, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from flycore.perturbations import MAX_TORQUE

from .schemas import MAX_ADVANCE


class Command(BaseModel):
    """One operation of the live session; `op` names it in errors and logs."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)
    op: ClassVar[str]
    changes: ClassVar[bool] = False  # changes the live scenario (kept for a restart)


class Load(Command):
    """Load a validated scenario document, paused at t = 0."""

    op = "load"
    changes = True
    document: dict[str, Any]
    preset: str | None = Field(None, max_length=100)
    note: str | None = Field(None, max_length=1000, description="kept in the provenance")


class Scenario(Command):
    op = "scenario"


class Start(Command):
    op = "start"


class Pause(Command):
    op = "pause"


class Reset(Command):
    op = "reset"
    changes = True


class Advance(Command):
    """Advance `duration` s as fast as possible; stopped early by a pause, reset or load,
    or once `wall` seconds have passed."""

    op = "advance"
    duration: float = Field(gt=0, le=MAX_ADVANCE)
    wall: float = Field(600.0, gt=0, le=3600.0)


class Speed(Command):
    op = "speed"
    speed: Annotated[float, Field(ge=0.001, le=100.0)] | None = Field(
        description="× real time (the bounds of PUT /sim/speed); None: as fast as it goes")


class Gains(Command):
    op = "gains"


class PatchGains(Command):
    op = "patch_gains"
    changes = True
    patch: dict[str, Any]


class Gusts(Command):
    op = "gusts"


class AddGust(Command):
    op = "add_gust"
    changes = True
    gust: dict[str, Any]


class DeleteGust(Command):
    op = "delete_gust"
    changes = True
    gust_id: int | None = None


class Wind(Command):
    op = "wind"


class SetWind(Command):
    op = "set_wind"
    changes = True
    steady: tuple[float, float, float]


class Perturb(Command):
    op = "perturb"
    changes = True
    axis: Literal["pitch", "roll", "yaw"]
    torque: float = Field(ge=-MAX_TORQUE, le=MAX_TORQUE)
    duration: float = Field(5e-3, gt=0, le=1.0)


class Provenance(Command):
    op = "provenance"
    since: float | None = Field(None, ge=0)


class Recording(Command):
    """Save the live recording to `path` (a file the server chose)."""

    op = "recording"
    path: str
    since: float | None = Field(None, ge=0)


class Shutdown(Command):
    op = "shutdown"


COMMANDS: dict[str, type[Command]] = {c.op: c for c in (
    Load, Scenario, Start, Pause, Reset, Advance, Speed, Gains, PatchGains, Gusts, AddGust,
    DeleteGust, Wind, SetWind, Perturb, Provenance, Recording, Shutdown)}


def build(op: str, **args: Any) -> Command:
    """The command `op` with `args`; ValueError (with the field) for a bad value."""
    model = COMMANDS.get(op)
    if model is None:
        raise CommandValueError(f"unknown command {op!r}", None)
    try:
        return model(**args)
    except ValidationError as err:
        first = err.errors()[0]
        field = ".".join(str(x) for x in first["loc"]) or None
        raise CommandValueError(f"{field}: {first['msg']}", field) from None


class CommandValueError(ValueError):
    def __init__(self, message: str, field: str | None):
        super().__init__(message)
        self.field = field


@dataclass(frozen=True)
class Request:
    id: int
    command: Command


@dataclass(frozen=True)
class Reply:
    """The answer to request `id`: a result, or an HTTP status, message and field. `live`
    is the live scenario as it stands after a command that changed it (document, preset),
    which the server keeps to restart a session that died."""

    id: int
    ok: bool
    result: Any = None
    status: int = 200
    error: str | None = None
    field: str | None = None
    live: tuple[dict, str | None] | None = None
