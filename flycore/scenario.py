"""The scenario: one experiment as plain data (YAML/JSON), validated by pydantic.

Every block's parameters live here with their units and sources, so a scenario file,
`--set dotted.path=value` and the REST API all address the same fields.
Angles meant for people carry a ``_deg`` suffix and are converted where they are used;
everything else is SI.
"""

from __future__ import annotations

import difflib
import math
import re
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    TypeAdapter,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from flycore import error_messages
from flycore.aero import BodyAeroParams, WingAeroParams
from flycore.control import ControllerConfig
from flycore.eye_map import EyeMap
from flycore.halteres import HaltereParams
from flycore.kinematics import TableError, check_columns, table_samples
from flycore.motion_vision import DETECTOR_PRESETS, VisionParams
from flycore.perturbations import TorquePulse
from flycore.scene import Scene
from flycore.wind import Vector, Wind


def presets_dir() -> Path:
    """The folder of the shipped presets and their tables (presets/ in the repository,
    installed as the package data ``flycore.presets``)."""
    return Path(str(resources.files("flycore.presets")))


def preset_paths() -> dict[str, Path]:
    """The shipped presets by name (in `presets_dir`)."""
    return {p.name.removesuffix(".yaml"): p for p in presets_dir().iterdir()
            if p.name.endswith(".yaml")}


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True, allow_inf_nan=False)


class PlanformConfig(_Strict):
    """Generated wing planform (flycore.morphology.Planform; sources there)."""

    length: float = Field(2.5e-3, gt=1e-4, le=0.2, description="wing length R (m)")
    mean_chord: float = Field(0.699e-3, gt=1e-5, le=0.1, description="c̄ (m)")
    p: float = Field(2.12, gt=1.0, le=10, description="beta-planform shape p")
    q: float = Field(1.81, gt=1.0, le=10, description="beta-planform shape q")
    axis_fraction: float = Field(0.25, ge=0, le=1, description="span axis behind LE / chord")
    thickness: float = Field(3.5e-6, gt=1e-7, le=1e-3, description="plate thickness (m)")


class WingConfig(_Strict):
    """One wing: its hinge (left-wing side; `side` mirrors it) and optional own mesh."""

    name: str = Field(max_length=64)
    side: Literal[1, -1] = Field(description="+1 left (hinge at +y), −1 right")
    # Hinge on the dorsal thorax, in the body mesh frame (thorax centre origin): 0.36 mm
    # lateral (fmech joint2body_cg), 0.30 mm dorsal (upper third of the 0.45 mm-high
    # thorax), and 0.25 mm behind the thorax centre — right above the body's COM — where
    # the baseline wingbeat is in pitch trim at the hovering body angle (cycle-mean pitch
    # torque 0.03 nN·m vs 2.1 nN·m per 10° of pitch mode), as a hovering fly is.
    hinge: Vector = Field((-0.25e-3, 0.36e-3, 0.30e-3), description="m, body mesh frame")
    mesh: str | None = Field(None, description="STL/OBJ of the left wing (span +y), or None")


def _default_wings() -> list[WingConfig]:
    return [WingConfig(name="left", side=1), WingConfig(name="right", side=-1)]


class MorphologyConfig(_Strict):
    body_mesh: str | None = Field(None, description="STL/OBJ body mesh (FLU axes), or None")
    mesh_scale: float = Field(1e-3, gt=0, description="metres per mesh unit of user meshes")
    density: float = Field(1000.0, gt=0, le=1e5, description="kg/m³ (paper: water)")
    planform: PlanformConfig = Field(default_factory=PlanformConfig)
    wings: list[WingConfig] = Field(default_factory=_default_wings, min_length=1, max_length=8)
    # The eye's viewpoint: the head centre of the generated body (flycore.morphology).
    eye_position: Vector = Field((0.80e-3, 0.0, 0.0), description="m, body mesh frame")
    # Stroke plane tilted from the long axis by the hovering body angle, so the stroke
    # plane is horizontal in hover, as in hovering Drosophila (Fry, Sayaman & Dickinson
    # 2005, J. Exp. Biol. 208:2303).
    stroke_plane_angle_deg: float = Field(47.5, ge=-90, le=180)


class Limits(_Strict):
    """Clamps on the deformation-mode commands (paper §II.E.4: 'physically reasonable').

    Drosophila modulates stroke amplitude between ≈ 120° and ≈ 180° and wingbeat
    frequency within ≈ ±20 % of ≈ 200 Hz in tethered flight (Lehmann & Dickinson 1997,
    J. Exp. Biol. 200:1133); the asymmetric modes stay within a few tens of degrees.
    """

    stroke_mean_deg: tuple[float, float] = (-30.0, 30.0)
    stroke_amplitude_difference_deg: tuple[float, float] = (-40.0, 40.0)
    stroke_plane_difference_deg: tuple[float, float] = (-30.0, 30.0)
    frequency_change: tuple[float, float] = Field((-40.0, 40.0), description="Hz")
    amplitude_change_deg: tuple[float, float] = (-40.0, 25.0)

    def radians(self) -> dict[str, tuple[float, float]]:
        out = {}
        for name, (lo, hi) in self.model_dump().items():
            if lo > hi:
                raise ValueError(f"kinematics.limits.{name}: low {lo} > high {hi}")
            if name.endswith("_deg"):
                out[name[:-4]] = (math.radians(lo), math.radians(hi))
            else:
                out[name] = (lo, hi)
        return out


class FourierSeries(_Strict):
    """One angle's Fourier series over the wingbeat phase (degrees)."""

    mean: float = 0.0
    cos: list[float] = Field(default_factory=list, max_length=64)
    sin: list[float] = Field(default_factory=list, max_length=64)


_FOURIER_TYPE = dict[Literal["stroke", "deviation", "rotation"], FourierSeries]
_FOURIER = TypeAdapter(_FOURIER_TYPE)


class KinematicsConfig(_Strict):
    # 200 Hz: the wingbeat of the paper's authors' code (fmech; flybody uses 218 Hz). With
    # our body and wings it makes the tethered cycle-mean lift ≈ the weight (docs/plant.md).
    frequency: float = Field(200.0, gt=1, le=2000, description="baseline wingbeat frequency (Hz)")
    columns: list[str] | None = Field(
        None, description="the table's columns: stroke, deviation, rotation (each once), "
                          "-name (sign flipped), skip; None: the table's header row, or "
                          "stroke rotation deviation")
    table: str | None = Field(
        None, description="digitised wingbeat file (degrees; format: docs/conventions.md), "
                          "or None")
    fourier: dict[str, dict[str, Any]] | None = Field(
        None, description="{stroke|deviation|rotation: {mean, cos: [...], sin: [...]}} in degrees"
    )
    limits: Limits = Field(default_factory=Limits)

    @field_validator("columns")
    @classmethod
    def _columns(cls, columns: list[str] | None) -> list[str] | None:
        try:
            return None if columns is None else check_columns(columns)
        except TableError as err:
            raise ValueError(str(err)) from None

    @field_validator("fourier")
    @classmethod
    def _fourier(cls, fourier: dict | None) -> dict | None:
        if fourier is None:
            return None
        try:
            series = _FOURIER.validate_python(fourier)
        except ValidationError as err:
            field, detail = problems_of(err, root=_FOURIER_TYPE)[0]
            raise ValueError(f"{field}: {detail}" if field else detail) from None
        missing = [a for a in ("stroke", "deviation", "rotation") if a not in series]
        if missing:
            raise ValueError(f"needs a series for each of stroke, deviation, rotation "
                             f"(missing: {', '.join(missing)})")
        return {k: v.model_dump() for k, v in series.items()}

    @field_validator("table")
    @classmethod
    def _table(cls, table: str | None, info: ValidationInfo) -> str | None:
        """Read the table now, so a bad file is an error of the scenario, not of a run."""
        if table is not None and "columns" in info.data:
            try:
                table_samples(table, info.data["columns"])
            except TableError as err:
                raise ValueError(str(err)) from None
        return table


class AeroConfig(_Strict):
    air_density: float = Field(1.2, gt=0, le=10, description="ρ (kg/m³)")
    wing: WingAeroParams = Field(default_factory=WingAeroParams)
    body: BodyAeroParams = Field(default_factory=BodyAeroParams)
    body_forces: bool = True


class InitialState(_Strict):
    position: Vector = Field((0.0, 0.0, 0.0), description="body COM (m, world)")
    velocity: Vector = Field((0.0, 0.0, 0.0), description="m/s, world")
    # Hovering Drosophila body angle 47.5° (TuragaLab/flybody).
    body_angle_deg: float = Field(47.5, ge=-90, le=90, description="pitch, nose-up positive")
    roll_deg: float = Field(0.0, ge=-180, le=180)
    heading_deg: float = Field(0.0, ge=-180, le=180, description="yaw, counter-clockwise")
    wing_phase: float = Field(0.0, ge=0, lt=1, description="wingbeat phase at t = 0 (cycles)")
    # `trimmed`: the free body starts with the wingbeat ripple's own velocity at this phase
    # (its first wingbeat then averages the initial velocity); `rest` (default, what the
    # older presets' figures were measured with): from rest, whose mismatched ripple kicks
    # the body by ≈ −10 rad/s in pitch over the first wingbeat (Plant.reset).
    start: Literal["trimmed", "rest"] = Field("rest", description="free-flight start")


class BodyMotion(_Strict):
    """How the body moves: `free` flight, `fixed` (tethered), `prescribed` or `trajectory`.

    A prescribed motion has constant body-frame rates (rad/s, named as in
    docs/conventions.md) and a constant world velocity (m/s) from the initial pose. A
    trajectory follows a table of times, positions and attitudes (a tracked fly:
    flycore.trajectory, format in docs/conventions.md#trajectory-tables) from its first
    row; the initial pose is the table's.
    """

    kind: Literal["free", "fixed", "prescribed", "trajectory"] = "free"
    roll_rate: float = Field(0.0, ge=-1e3, le=1e3)
    pitch_rate: float = Field(0.0, ge=-1e3, le=1e3)
    yaw_rate: float = Field(0.0, ge=-1e3, le=1e3)
    velocity: Vector = (0.0, 0.0, 0.0)
    obj_id: int | None = Field(None, ge=0, description="the object of a Braid table "
                               "with several (its obj_id column)")
    table: str | None = Field(
        None, validate_default=True,
        description="trajectory table (CSV: t, x, y, z and roll, pitch, yaw or qw, qx, qy, "
                    "qz; docs/conventions.md#trajectory-tables) for kind trajectory")

    @field_validator("table")
    @classmethod
    def _table(cls, table: str | None, info: ValidationInfo) -> str | None:
        """Read the table now, so a bad file is an error of the scenario, not of a run."""
        from flycore.trajectory import TrajectoryError, read_table

        if info.data.get("kind") != "trajectory" or "obj_id" not in info.data:
            return table
        if table is None:
            raise ValueError("kind trajectory needs a trajectory table (a CSV file)")
        try:
            read_table(table, info.data["obj_id"])
        except TrajectoryError as err:
            raise ValueError(str(err)) from None
        return table


class RecordConfig(_Strict):
    interval: float = Field(5e-4, gt=0, le=1.0, description="sampling interval (s)")


class SceneFactory(_Strict):
    """A demo scene by name (flycore.scene.open_field / drum / tunnel) and its options."""

    factory: Literal["open_field", "drum", "tunnel"]
    options: dict[str, Any] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _builds(self) -> SceneFactory:
        try:
            self.build()
        except TypeError as err:
            raise ValueError(f"options for {self.factory}: {err}") from None
        return self

    def build(self) -> Scene:
        from flycore import scene

        return getattr(scene, self.factory)(**self.options)


class SceneMotion(_Strict):
    """The visual scene turning about the world z axis through the origin — a rotating
    drum around a tethered fly (open-loop optomotor stimulus). Only the eye sees it."""

    yaw_rate: float = Field(0.0, ge=-1e3, le=1e3, description="rad/s, counter-clockwise")


class SensorsConfig(_Strict):
    """Which sensory blocks run (their signals are recorded even in open loop), and
    optional white sensor noise drawn from `Scenario.seed` (off by default)."""

    halteres: bool = True
    vision: bool = False
    haltere_noise: float = Field(
        0.0, ge=0, le=1e3, description="rad/s: standard deviation of white noise added to "
        "each body rate the halteres sense, every haltere sample")
    photoreceptor_noise: float = Field(
        0.0, ge=0, le=1.0, description="standard deviation of white noise added to each "
        "ommatidium's luminance (0–1) before the photoreceptors, every vision sample")


class EyeConfig(_Strict):
    """Which eye map the compound eye has (flycore.eye_map): the paper's 642-axis
    icosphere, or Drosophila's measured 2 × 699 ommatidia (Buchner 1971)."""

    map: EyeMap = "paper2006"


class MotionVisionConfig(_Strict):
    """The motion detectors' parameter set and the HS/VS bank (docs/sensors.md).

    `preset` fsee2008 sets ``vision.t_p``, ``vision.sigma`` and ``vision.tau`` to its values
    (flycore.motion_vision.DETECTOR_PRESETS; a ``vision`` value other than the preset's or
    the paper's is refused as a conflict); paper2006 leaves them as ``vision`` gives them
    (the paper's by default). `lptc` adds the HS and VS cells (flycore.lptc), each a
    recorded column (``lptc_hsn_left`` …)."""

    preset: Literal["paper2006", "fsee2008"] = "paper2006"
    lptc: bool = False


class Scenario(_Strict):
    # Bounded: the name travels in every snapshot the live session publishes (F14).
    name: str = Field("custom", max_length=200)
    description: str = Field("", max_length=20_000)
    duration: float = Field(0.2, gt=0, le=3600, description="s")
    # 2.5e-5 s (200 steps per 200 Hz wingbeat): cycle-mean forces and moments within
    # 1 % of those at dt/4 (convergence study: docs/plant.md, `flycore bench --convergence`).
    dt: float = Field(2.5e-5, ge=1e-7, le=2e-4, description="physics time step (s)")
    seed: int = Field(0, ge=0, le=2**63 - 1, description="seeds the sensor noise "
                      "(sensors.haltere_noise, sensors.photoreceptor_noise)")
    tethered: bool = Field(False, description="hold the body fixed (= body_motion.kind fixed)")
    gravity: float = Field(9.81, ge=0, le=100, description="m/s²")
    body_motion: BodyMotion = Field(default_factory=BodyMotion)
    initial: InitialState = Field(default_factory=InitialState)
    morphology: MorphologyConfig = Field(default_factory=MorphologyConfig)
    kinematics: KinematicsConfig = Field(default_factory=KinematicsConfig)
    aero: AeroConfig = Field(default_factory=AeroConfig)
    wind: Wind = Field(default_factory=Wind)
    perturbations: list[TorquePulse] = Field(
        default_factory=list, max_length=64, description="external torque pulses on the body")
    record: RecordConfig = Field(default_factory=RecordConfig)
    sensors: SensorsConfig = Field(default_factory=SensorsConfig)
    halteres: HaltereParams = Field(default_factory=HaltereParams)
    vision: VisionParams = Field(default_factory=VisionParams)
    eye: EyeConfig = Field(default_factory=EyeConfig)
    motion_vision: MotionVisionConfig = Field(default_factory=MotionVisionConfig)
    scene: Scene | SceneFactory | None = Field(
        None, description="visual environment: a Scene document or a named demo scene")
    scene_motion: SceneMotion = Field(default_factory=SceneMotion)
    controller: ControllerConfig | None = Field(
        None, description="closed-loop control (None: baseline kinematics, open loop)")

    @model_validator(mode="after")
    def _tether(self) -> Scenario:
        if self.tethered and self.body_motion.kind == "free":
            self.body_motion.kind = "fixed"
        if self.sensors.vision and self.scene is None:
            raise ValueError("sensors.vision needs a scene")
        if self.body_motion.kind == "trajectory":
            from flycore.trajectory import check_duration, read_table

            table = read_table(self.body_motion.table, self.body_motion.obj_id)
            check_duration(self.duration, table.duration, self.dt)
        return self

    @model_validator(mode="after")
    def _detector_preset(self) -> Scenario:
        preset = DETECTOR_PRESETS[self.motion_vision.preset]
        if self.motion_vision.preset == "paper2006":
            return self  # vision.t_p, sigma, tau as given (the paper's by default)
        for name, value in preset.items():
            # A value other than the preset's and the paper's default (a dumped document
            # carries the default) is a choice the preset would silently overrule.
            given = getattr(self.vision, name)
            if given not in (value, type(self.vision).model_fields[name].default):
                raise ValueError(f"vision.{name} = {getattr(self.vision, name)} conflicts "
                                 f"with motion_vision.preset {self.motion_vision.preset} "
                                 f"({name} = {value}); drop one")
        # VisionParams is frozen; set the field without re-running these validators.
        self.__dict__["vision"] = self.vision.model_copy(update=preset)
        return self

    def build_scene(self) -> Scene | None:
        return self.scene.build() if isinstance(self.scene, SceneFactory) else self.scene

    def files(self) -> dict[str, str]:
        """{dotted field: path} of every file the scenario names (tables, meshes): the
        fields a server guards (scenarios from the network may name only its uploads)."""
        paths = {"kinematics.table": self.kinematics.table,
                 "body_motion.table": self.body_motion.table,
                 "morphology.body_mesh": self.morphology.body_mesh}
        for k, wing in enumerate(self.morphology.wings):
            paths[f"morphology.wings.{k}.mesh"] = wing.mesh
        return {field: path for field, path in paths.items() if path is not None}


class ScenarioError(ValueError):
    """A scenario that does not validate, in one line that names the bad field.

    Attributes
    ----------
    field : dotted path of the (first) failing field, e.g. ``controller.angular_rate.gain_pitch``;
        None for an error of the whole document (a file that does not parse)
    detail : what is wrong with it, without the field and source
    source : the file or preset the scenario came from, when known
    problems : every (field, detail) pair found, first one first
    """

    def __init__(self, detail: str, field: str | None = None, source: str | None = None,
                 problems: list[tuple[str | None, str]] | None = None):
        self.field, self.detail, self.source = field, detail, source
        self.problems = problems or [(field, detail)]
        super().__init__(format_error(self.problems, source))

    @classmethod
    def from_validation(cls, err: ValidationError, prefix: tuple = (), root: Any = None,
                        source: str | None = None) -> ScenarioError:
        """The ScenarioError of a pydantic ValidationError. ``prefix``: where the validated
        model sits in the Scenario (``("controller",)`` for a ControllerConfig), so the
        field path is the full dotted path."""
        problems = problems_of(err, prefix, root)
        return cls(problems[0][1], problems[0][0], source, problems)


def format_error(problems: list[tuple[str | None, str]], source: str | None = None) -> str:
    """The one-line text of every scenario error: ``source: field: detail; field: detail``.

    The CLI prints it after ``error:``; the server returns the same text (and
    `ScenarioError.field`) in its 422 bodies.
    """
    parts = [f"{f}: {d}" if f else d for f, d in problems]
    text = "; ".join(parts)
    return f"{source}: {text}" if source else text


def problems_of(err: ValidationError, prefix: tuple = (), root: Any = None
                ) -> list[tuple[str | None, str]]:
    """Pydantic's errors as (dotted field, message) pairs in the user's words
    (flycore.error_messages); `root` defaults to the Scenario, `prefix` is the location
    of the validated model inside it (errors raised by `Simulation.set`)."""
    return error_messages.problems_of(err, root or Scenario, prefix)


def validate(data: dict, source: str | None = None) -> Scenario:
    """A Scenario from plain data; raises ScenarioError naming every bad field."""
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ScenarioError.from_validation(err, source=source) from None


def set_path(data: dict, dotted: str, value: Any) -> None:
    """Set ``data[a][b]... = value`` for ``dotted = "a.b..."``, creating dicts on the way.
    A numeric component indexes a list (``morphology.wings.0.hinge``)."""
    keys = dotted.split(".")
    node: Any = data
    try:
        for k in keys[:-1]:
            if isinstance(node, list):
                node = node[int(k)]
                continue
            if node.get(k) is None:
                node[k] = {}
            node = node[k]
        if isinstance(node, list):
            node[int(keys[-1])] = value
        else:
            node[keys[-1]] = value
    except (ValueError, IndexError, AttributeError, TypeError):
        raise ScenarioError("no such field or list index", dotted) from None


def _yaml_error(err: yaml.YAMLError, where: str) -> ScenarioError:
    """'file, line 3: expected ...' from a YAML parser error."""
    mark = getattr(err, "problem_mark", None)
    problem = getattr(err, "problem", None) or str(err).splitlines()[0]
    line = f", line {mark.line + 1}" if mark is not None else ""
    context, start = getattr(err, "context", None), getattr(err, "context_mark", None)
    if context and start is not None and (mark is None or start.line != mark.line):
        problem += f" ({context} that starts on line {start.line + 1})"
    return ScenarioError(f"not valid YAML{line}: {problem}", source=where)


def parse_override(text: str) -> tuple[str, Any]:
    """``"a.b=value"`` → ("a.b", YAML-parsed value)."""
    if "=" not in text:
        raise ScenarioError(f"--set expects dotted.path=value, got {text!r}")
    path, raw = text.split("=", 1)
    try:
        return path.strip(), yaml.safe_load(raw)
    except yaml.YAMLError as err:
        problem = getattr(err, "problem", None) or "cannot parse"
        raise ScenarioError(f"value {raw!r} is not valid YAML: {problem}", path.strip()) from None


def preset_summary(path: Path) -> str:
    """A preset's first sentence (its description up to the first full stop that is not
    an abbreviation such as "Eq." or "Fig.")."""
    data = yaml.safe_load(Path(path).read_text(encoding="utf-8")) or {}
    text = " ".join(str(data.get("description", "")).split())
    return re.split(r"(?<!Eqs)(?<!Eq)(?<!Fig)(?<!Figs)\. ", text)[0].rstrip(".")


def resolve(name_or_path: str) -> Path:
    """A preset name (``hover``) or a path to a YAML file."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml", ".json"):
        if p.is_file():
            return p
        raise ScenarioError(f"{name_or_path}: no such scenario file")
    presets = preset_paths()
    if name_or_path in presets:
        return presets[name_or_path]
    known = ", ".join(sorted(presets))
    near = difflib.get_close_matches(name_or_path, list(presets), n=1)
    hint = f" (did you mean {near[0]!r}?)" if near else ""
    raise ScenarioError(f"no scenario file or preset named {name_or_path!r}{hint}; "
                        f"presets: {known}")


def read(path: Path, where: str | None = None) -> dict:
    """The plain data of a scenario file; a file that does not parse names its line."""
    where = where or str(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as err:
        raise _yaml_error(err, where) from None
    except (OSError, UnicodeDecodeError) as err:
        raise ScenarioError(f"cannot read: {err.strerror if isinstance(err, OSError) else err}",
                            source=where) from None
    data = data or {}
    if not isinstance(data, dict):
        raise ScenarioError("a scenario is a mapping of fields (name: value lines)", source=where)
    return data


def load(name_or_path: str, overrides: list[str] = (), **fields: Any) -> Scenario:
    """Load a preset or file, apply ``--set`` overrides and keyword fields, validate."""
    path = resolve(name_or_path)
    data = read(path, name_or_path)
    # Relative file paths in a scenario are relative to the scenario file.
    for section in ("kinematics", "body_motion"):
        part = data.get(section) or {}
        if isinstance(part, dict) and isinstance(part.get("table"), str) and not Path(
                part["table"]).is_absolute():
            part["table"] = str(path.parent / part["table"])
    if not overrides and not fields:
        return validate(data, name_or_path)
    # Overrides address the complete document (defaults filled in), so a path into a
    # default list such as morphology.wings.0.hinge exists.
    full = validate(data, name_or_path).model_dump(mode="json")
    try:
        for text in overrides:
            set_path(full, *parse_override(text))
        for key, value in fields.items():
            set_path(full, key, value)
    except ScenarioError as err:
        raise ScenarioError(err.detail, err.field, name_or_path) from None
    return validate(full, name_or_path)
