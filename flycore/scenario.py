"""The scenario: one experiment as plain data (YAML/JSON), validated by pydantic.

Every block's parameters live here with their units and sources, so a scenario file,
`--set dotted.path=value` and (later) the REST API all address the same fields.
Angles meant for people carry a ``_deg`` suffix and are converted where they are used;
everything else is SI.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from flycore.aero import BodyAeroParams, WingAeroParams
from flycore.control import ControllerConfig
from flycore.halteres import HaltereParams
from flycore.motion_vision import VisionParams
from flycore.perturbations import TorquePulse
from flycore.scene import Scene
from flycore.wind import Vector, Wind


def preset_paths() -> dict[str, Path]:
    """The shipped presets by name (presets/ in the repository, installed as the
    package data ``flycore.presets``)."""
    root = resources.files("flycore.presets")
    return {p.name.removesuffix(".yaml"): Path(str(p)) for p in root.iterdir()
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

    name: str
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


class KinematicsConfig(_Strict):
    # 200 Hz: the wingbeat of the paper's authors' code (fmech; flybody uses 218 Hz). With
    # our body and wings it makes the tethered cycle-mean lift ≈ the weight (docs/plant.md).
    frequency: float = Field(200.0, gt=1, le=2000, description="baseline wingbeat frequency (Hz)")
    table: str | None = Field(None, description="digitised wingbeat file (degrees), or None")
    columns: list[str] = Field(
        ["stroke", "rotation", "deviation"],
        description="column order of the table: stroke, deviation, rotation, -name, skip",
    )
    fourier: dict[str, dict[str, Any]] | None = Field(
        None, description="{stroke|deviation|rotation: {mean, cos: [...], sin: [...]}} in degrees"
    )
    limits: Limits = Field(default_factory=Limits)

    @model_validator(mode="after")
    def _columns(self) -> KinematicsConfig:
        allowed = {"stroke", "deviation", "rotation", "skip"}
        for c in self.columns:
            if c.lstrip("-") not in allowed:
                raise ValueError(f"columns: {c!r} is not one of {sorted(allowed)} (or -name)")
        return self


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


class BodyMotion(_Strict):
    """How the body moves: `free` flight, `fixed` (tethered) or `prescribed`.

    A prescribed motion has constant body-frame rates (rad/s, named as in
    docs/conventions.md) and a constant world velocity (m/s) from the initial pose.
    """

    kind: Literal["free", "fixed", "prescribed"] = "free"
    roll_rate: float = Field(0.0, ge=-1e3, le=1e3)
    pitch_rate: float = Field(0.0, ge=-1e3, le=1e3)
    yaw_rate: float = Field(0.0, ge=-1e3, le=1e3)
    velocity: Vector = (0.0, 0.0, 0.0)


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
    """Which sensory blocks run (their signals are recorded even in open loop)."""

    halteres: bool = True
    vision: bool = False


class Scenario(_Strict):
    name: str = "custom"
    description: str = ""
    duration: float = Field(0.2, gt=0, le=3600, description="s")
    # 2.5e-5 s (200 steps per 200 Hz wingbeat): cycle-mean forces and moments within
    # 1 % of those at dt/4 (convergence study: docs/plant.md, `flycore bench --convergence`).
    dt: float = Field(2.5e-5, ge=1e-7, le=2e-4, description="physics time step (s)")
    seed: int = Field(0, ge=0)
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
        return self

    def build_scene(self) -> Scene | None:
        return self.scene.build() if isinstance(self.scene, SceneFactory) else self.scene


class ScenarioError(ValueError):
    """A scenario that does not validate; the message names each bad field."""


def _format(err: ValidationError) -> str:
    lines = []
    for e in err.errors():
        loc = ".".join(str(x) for x in e["loc"]) or "(root)"
        lines.append(f"{loc}: {e['msg']} (got {e.get('input')!r})")
    return "invalid scenario:\n  " + "\n  ".join(lines)


def validate(data: dict) -> Scenario:
    """A Scenario from plain data; raises ScenarioError naming every bad field."""
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(_format(err)) from None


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
        raise ScenarioError(f"--set {dotted}: no such field or list index") from None


def parse_override(text: str) -> tuple[str, Any]:
    """``"a.b=value"`` → ("a.b", YAML-parsed value)."""
    if "=" not in text:
        raise ScenarioError(f"--set expects dotted.path=value, got {text!r}")
    path, raw = text.split("=", 1)
    return path.strip(), yaml.safe_load(raw)


def resolve(name_or_path: str) -> Path:
    """A preset name (``hover``) or a path to a YAML file."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml", ".json") and p.exists():
        return p
    presets = preset_paths()
    if name_or_path in presets:
        return presets[name_or_path]
    known = sorted(presets)
    raise ScenarioError(f"no scenario file or preset named {name_or_path!r}; presets: {known}")


def load(name_or_path: str, overrides: list[str] = (), **fields: Any) -> Scenario:
    """Load a preset or file, apply ``--set`` overrides and keyword fields, validate."""
    path = resolve(name_or_path)
    data = yaml.safe_load(path.read_text()) or {}
    if not isinstance(data, dict):
        raise ScenarioError(f"{path}: a scenario is a mapping of fields")
    # Relative file paths in a scenario are relative to the scenario file.
    kin = data.get("kinematics") or {}
    if kin.get("table") and not Path(kin["table"]).is_absolute():
        kin["table"] = str(path.parent / kin["table"])
    if not overrides and not fields:
        return validate(data)
    # Overrides address the complete document (defaults filled in), so a path into a
    # default list such as morphology.wings.0.hinge exists.
    full = validate(data).model_dump(mode="json")
    for text in overrides:
        set_path(full, *parse_override(text))
    for key, value in fields.items():
        set_path(full, key, value)
    return validate(full)
