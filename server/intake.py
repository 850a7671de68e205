"""Every scenario that arrives from outside — a REST body, a headless run, a sweep point,
the viewer's preset picker — becomes a document the server will run here, in one order
(SECURITY.md, F1):

1. the raw document (a preset's file, or the client's JSON) is merged with its overrides;
2. every file it names, before and after the merge, passes the path policy (`FilePolicy`)
   — *before* validation, because validating a scenario reads its tables;
3. it is validated once (any error of the document is a 422 naming the field);
4. its cost is bounded (`check_cost`) when it is a headless run.

`admit` is that function; nothing else in the server turns client data into a scenario.
"""

from __future__ import annotations

import json
import os
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flycore import scenario as scn

from . import schemas as sc
from .session import CommandError, scenario_error

# The keys that name a file anywhere in a scenario document (Scenario.files():
# kinematics.table, body_motion.table, morphology.body_mesh, morphology.wings.N.mesh).
# The walk below checks such a key wherever it appears, so a field added later under one
# of these names is guarded without a change here (tests/test_security.py checks that
# Scenario.files() names no other key).
FILE_KEYS = ("table", "body_mesh", "mesh")
# Meshes are read by trimesh, which also opens archives (zip, tar.gz) whole in memory:
# a mesh from the network is a plain mesh file (F6).
MESH_SUFFIXES = (".stl", ".obj", ".ply")
MAX_DEPTH = 32  # nesting of a client's JSON document (pickling for the pipe recurses)


@dataclass(frozen=True)
class FilePolicy:
    """Which files a scenario from the network may name: regular files (no devices,
    FIFOs or directories) of at most `max_bytes`, whose resolved path (symlinks followed)
    lies under the uploads folder `files_dir` or the shipped presets' folder."""

    files_dir: Path
    max_bytes: int = sc.MAX_FILE

    def check(self, field: str, value: Any) -> str:
        """The resolved path of `value` for `field`; CommandError 422 naming the field
        otherwise. Nothing is opened: only `stat` of the resolved path."""
        if not isinstance(value, str):
            return value  # validation names a wrong type
        root = self.files_dir.resolve()
        shipped = scn.presets_dir().resolve()
        try:
            where = Path(value).resolve()
        except (ValueError, OSError):  # a NUL byte, a symlink loop
            where = None
        try:
            info = None if where is None else os.stat(where)
        except OSError:
            info = None
        inside = where is not None and (where.is_relative_to(root)
                                        or where.is_relative_to(shipped))
        if not inside:
            # One answer for "elsewhere" and "missing outside": no oracle for other paths.
            raise CommandError(422, f"{field}: a scenario sent to the server may only name "
                               f"files uploaded to it ({root})", field)
        if info is None:
            raise CommandError(422, f"{field}: no uploaded file {Path(value).name!r}", field)
        if not stat.S_ISREG(info.st_mode):
            raise CommandError(422, f"{field}: not a regular file", field)
        if info.st_size > self.max_bytes:
            raise CommandError(422, f"{field}: {info.st_size} bytes; a file may have at "
                               f"most {self.max_bytes}", field)
        if field.rsplit(".", 1)[-1] in ("body_mesh", "mesh") and \
                where.suffix.lower() not in MESH_SUFFIXES:
            raise CommandError(422, f"{field}: a mesh is an {'/'.join(MESH_SUFFIXES)} file "
                               "(no archives)", field)
        return str(where)

    def guard(self, document: Any, prefix: str = "") -> None:
        """Check, and replace by its resolved path, every file a raw document names (at
        any depth, lists included), so what is read later is what was checked."""
        items = (document.items() if isinstance(document, dict)
                 else enumerate(document) if isinstance(document, list) else ())
        for key, value in list(items):
            field = f"{prefix}{key}"
            if key in FILE_KEYS and isinstance(value, str):
                document[key] = self.check(field, value)
            elif isinstance(value, dict | list):
                self.guard(value, f"{field}.")


def depth(value: Any, limit: int = MAX_DEPTH) -> int:
    """How deeply a JSON value nests (stops counting past `limit`)."""
    if limit <= 0 or not isinstance(value, dict | list):
        return 0
    inner = value.values() if isinstance(value, dict) else value
    return 1 + max((depth(v, limit - 1) for v in inner), default=0)


def check_depth(value: Any, field: str | None = None) -> None:
    if depth(value, MAX_DEPTH + 1) > MAX_DEPTH:
        raise CommandError(422, f"{field or 'body'}: nested more than {MAX_DEPTH} levels "
                           "deep", field)


def check_cost(scenario: scn.Scenario) -> None:
    """A headless run from a client may not ask for more work or memory than a server
    can give: at most MAX_RUN_DURATION s simulated however the duration was given (F22),
    and its work (physics steps, vision frames counted) and rows bounded by
    server/cost.py, the same estimate as for live loads."""
    from .cost import CostError, check_run

    if scenario.duration > sc.MAX_RUN_DURATION:
        raise CommandError(422, f"duration: {scenario.duration} s; a run may simulate at "
                           f"most {sc.MAX_RUN_DURATION:g} s", "duration")
    try:
        check_run(scenario)
    except CostError as err:
        raise CommandError(422, str(err), err.field) from None


def _raw_preset(name: str) -> dict:
    if name not in scn.preset_paths():
        raise CommandError(404, f"no preset named {name!r}", "preset")
    path = scn.preset_paths()[name]
    data = scn.read(path, name)
    # As scn.load does: a preset's relative tables are beside it.
    for section in ("kinematics", "body_motion"):
        part = data.get(section)
        if isinstance(part, dict) and isinstance(part.get("table"), str) and \
                not Path(part["table"]).is_absolute():
            part["table"] = str(path.parent / part["table"])
    return data


def validate(document: dict, source: str | None = None) -> scn.Scenario:
    """`scn.validate`, with every error of the document — including a scene factory's
    own ValueError or ZeroDivisionError (F19) — as a 422."""
    try:
        return scn.validate(document, source)
    except scn.ScenarioError as err:
        raise scenario_error(err) from None
    except (ValueError, ArithmeticError, TypeError, RecursionError) as err:
        raise CommandError(422, f"scenario: {type(err).__name__}: {err}") from None


def admit(policy: FilePolicy, preset: str | None = None, scenario: dict | None = None,
          overrides: dict[str, Any] | None = None, run: bool = False,
          duration: float | None = None) -> dict:
    """The validated, path-checked document of an incoming scenario: a preset by name or
    a document, with `overrides` (dotted path → value) applied. `run`: a headless run,
    whose cost is bounded (`duration` overrides the scenario's). Raises CommandError
    (404 unknown preset, 422 naming the field)."""
    fields = dict(overrides or {})
    if duration is not None:
        fields["duration"] = duration
    check_depth(scenario, "scenario")
    check_depth(fields, "overrides")
    raw = _raw_preset(preset) if preset is not None else json.loads(json.dumps(scenario or {}))
    if not isinstance(raw, dict):
        raise CommandError(422, "scenario: a scenario is a mapping of fields", "scenario")
    # 1–2: the raw document, and the raw document with the overrides merged, are both
    # checked before anything reads a file (an override may remove a field the raw
    # document names, and the raw document is what validation reads first).
    merged = json.loads(json.dumps(raw))
    for key, value in fields.items():
        try:
            scn.set_path(merged, key, value)
        except scn.ScenarioError:
            pass  # an index into a default list: checked on the full document below
    policy.guard(raw)
    policy.guard(merged)
    for key, value in fields.items():
        if key.rsplit(".", 1)[-1] in FILE_KEYS:
            fields[key] = policy.check(key, value)
        elif isinstance(value, dict | list):
            policy.guard(value, f"{key}.")
    # 3: overrides address the complete document (defaults filled in), so a path into a
    # default list such as morphology.wings.0.mesh exists; the filled-in document is
    # checked again before its one validation.
    if fields:
        full = validate(raw, preset).model_dump(mode="json")
        for key, value in fields.items():
            try:
                scn.set_path(full, key, value)
            except scn.ScenarioError as err:
                raise scenario_error(err) from None
        policy.guard(full)
        result = validate(full, preset)
    else:
        result = validate(raw, preset)
    if run:
        check_cost(result)
    return result.model_dump(mode="json")
