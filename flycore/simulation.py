"""The wiring of Figure 1: the one place where blocks meet.

A `Simulation` owns the plant and the blocks around it and runs them at their own
rates: physics every step; halteres, vision, control and the recorder every k steps.
It advances in chunks on command, and can be snapshotted and restored, so a server can
run it interactively and a sweep can run it headless.
"""

from __future__ import annotations

import copy
import difflib
import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import BaseModel, ValidationError

from flycore.control import FlightController
from flycore.halteres import Halteres, stroke_fundamental_phase
from flycore.kinematics import MODE_NAMES, ModeCommands
from flycore.lptc import COLUMNS as LPTC_COLUMNS
from flycore.lptc import hs_yaw_signal
from flycore.motion_vision import Vision
from flycore.perturbations import compile_pulses
from flycore.plant import OUT_OMEGA, OUT_SMOOTH, STATE_NAMES, Divergence, Plant
from flycore.recorder import Recorder
from flycore.rotations import euler_zyx, exp_so3, log_so3, named_rates
from flycore.scenario import Scenario, ScenarioError

STATE_COLUMNS = list(STATE_NAMES)
HALTERE_COLUMNS = ["haltere_roll_rate", "haltere_pitch_rate", "haltere_yaw_rate"]
VISION_COLUMNS = ["wfi", "stripe_angle", "forward_flow"]
ESTIMATE_NAMES = ["roll_rate", "pitch_rate", "yaw_rate", "forward_velocity",
                  "lateral_velocity", "vertical_velocity", "altitude"]
SETPOINT_COLUMNS = ["setpoint_pitch_rate", "setpoint_yaw_rate", "setpoint_roll_rate",
                    "setpoint_forward_velocity", "setpoint_lateral_velocity",
                    "setpoint_vertical_velocity", "setpoint_altitude",
                    "estimate_lateral_position"]


class ControllerError(Divergence):
    """A controller returned a command that cannot reach the plant (not a ModeCommands,
    or a field that is not a finite number). The run stops as on divergence: the
    recording so far is kept and later `advance` calls raise again."""


def check_commands(commands: Any, controller: Any, t: float) -> None:
    """Raise ControllerError unless `commands` is a ModeCommands of finite numbers."""
    name = type(controller).__name__
    if not isinstance(commands, ModeCommands):
        raise ControllerError(f"controller {name}: step() returned "
                              f"{type(commands).__name__} at t = {t:.4f} s; it must return "
                              "flycore.kinematics.ModeCommands")
    for field in MODE_NAMES:
        v = getattr(commands, field)
        if type(v) is float and math.isfinite(v):  # the usual case, without the ABC check
            continue
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
            shown = repr(float(v)) if isinstance(v, numbers.Real) else repr(v)
            raise ControllerError(f"controller {name}: step() returned {field} = {shown} at "
                                  f"t = {t:.4f} s; every ModeCommands field must be a finite "
                                  "number (rad; frequency_change in Hz)")


@dataclass
class Task:
    """A block run every `period` physics steps (first at step 0)."""

    name: str
    period: int
    run: Callable[[], None]


# Scenario sections that may change while a simulation runs (the rest shapes the
# model: changing them needs a new Simulation).
LIVE_FIELDS = {"controller", "wind", "scene_motion", "perturbations"}


def steps_for(interval: float, dt: float, name: str) -> int:
    """Whole physics steps in `interval` seconds (≥ 1)."""
    k = max(1, round(interval / dt))
    if abs(k * dt - interval) > 1e-9 + 1e-6 * interval:
        raise ScenarioError(f"its interval {interval:g} s is not a multiple of dt = {dt:g} s",
                            name)
    return k


class Simulation:
    """One fly in one scenario.

    Parameters
    ----------
    scenario : validated Scenario
    window : recorder rows to keep (None keeps everything: headless runs)
    controller : a user's controller instead of the scenario's: any object with
        ``step(t, estimates, dt) -> ModeCommands`` (estimates: the dict described in
        flycore.control); optional ``state_dict()``/``load_state_dict()`` for snapshots
        and a ``signals`` dict of extra set-points to record
    """

    def __init__(self, scenario: Scenario, window: int | None = None,
                 controller: Any | None = None):
        self.scenario = scenario
        self.set_calls = 0  # live changes made (provenance: a rerun cannot replay them)
        tau = scenario.controller.sensing.time_constant if scenario.controller else 0.01
        self.plant = Plant(scenario, smoothing=tau)
        self.error: str | None = None  # set when the run diverged or a controller failed
        self._stopped: type[Divergence] = Divergence
        # Independent streams per noisy sensor, from Scenario.seed: drawn only when the
        # noise is on, so runs without noise do not depend on the seed.
        streams = np.random.SeedSequence(scenario.seed).spawn(2)
        self.rngs = {"halteres": np.random.default_rng(streams[0]),
                     "vision": np.random.default_rng(streams[1])}
        dt = scenario.dt
        self.tasks: list[Task] = []
        self.columns = list(STATE_COLUMNS)
        self.halteres = None
        if scenario.sensors.halteres:
            stroke = self.plant.baseline(np.arange(256) / 256)[0]  # one wingbeat of φ
            self.halteres = Halteres(scenario.halteres, stroke_fundamental_phase(stroke))
            # The plant keeps the halteres' inputs at their rate (in its kernel); the block
            # takes them in a batch before anything reads its estimate (`_halteres`).
            self.plant.sample_body_rates(steps_for(1 / scenario.halteres.rate, dt,
                                                   "halteres.rate"))
            self.columns += HALTERE_COLUMNS
        self.vision = None
        self.visual = {"wfi": math.nan, "stripe_angle": math.nan, "forward_flow": math.nan}
        if scenario.sensors.vision:
            self.vision = Vision(scenario.build_scene(), scenario.vision,
                                 scenario.eye.map, scenario.motion_vision.lptc)
            self.tasks.append(Task("vision", steps_for(1 / scenario.vision.rate, dt,
                                                       "vision.rate"), self._vision))
            self.visual_columns = list(VISION_COLUMNS)  # recorded, in this order
            if scenario.motion_vision.lptc:  # the HS/VS bank (flycore.lptc)
                self.visual.update(dict.fromkeys(LPTC_COLUMNS, math.nan))
                self.visual_columns += LPTC_COLUMNS
            self.columns += self.visual_columns
        self.controller = controller
        self.estimates: dict[str, float] = {}
        self.attitudes: list[np.ndarray] = []  # last wingbeat's (sensing.rates: wingbeat)
        if scenario.controller is not None or controller is not None:
            cfg = scenario.controller
            if cfg is not None and cfg.sensing.rates == "halteres" and self.halteres is None:
                raise ScenarioError("is 'halteres' but sensors.halteres is false",
                                    "controller.sensing.rates")
            if cfg is not None and cfg.sensing.velocity == "visual" and self.vision is None:
                raise ScenarioError("is 'visual' but sensors.vision is false",
                                    "controller.sensing.velocity")
            if cfg is not None and cfg.tunnel.enabled and self.vision is None:
                raise ScenarioError("is true but sensors.vision is false (the tunnel "
                                    "controller steers on the eye's wfi)",
                                    "controller.tunnel.enabled")
            if cfg is not None and cfg.sensing.wide_field == "hs" and (
                    self.vision is None or self.vision.lptc is None):
                raise ScenarioError("is 'hs' but the HS cells do not run (set sensors.vision "
                                    "and motion_vision.lptc true)",
                                    "controller.sensing.wide_field")
            if self.controller is None:
                self.controller = FlightController(cfg, self.plant.limits,
                                                   scenario.halteres.response_tf())
            rate = cfg.rate if cfg is not None else 1000.0
            self.control_period = steps_for(1 / rate, dt, "controller.rate")
            self.tasks.append(Task("control", self.control_period, self._control))
            self.columns += [f"estimate_{n}" for n in ESTIMATE_NAMES]
            self.columns += SETPOINT_COLUMNS + list(MODE_NAMES)
        self.tasks.append(Task("record", steps_for(scenario.record.interval, dt,
                                                   "record.interval"), self._record))
        self.recorder = Recorder(self.columns, window=window)
        try:
            if self.halteres is not None:  # the first sample, at t = 0
                p = self.plant
                self.halteres.step(p.t, self._noisy(p.out[OUT_OMEGA]), p.phase, p.frequency)
            for task in self.tasks:
                task.run()
        except ControllerError as err:  # raised by the first `advance`, record kept
            self.error, self._stopped = str(err), ControllerError

    # --- running -----------------------------------------------------------------
    @property
    def t(self) -> float:
        return self.plant.t

    def periods(self) -> dict[str, int]:
        """Physics steps between samples of each block: the tasks, and the halteres
        (whose inputs the plant keeps at their rate)."""
        out = {}
        if self.halteres is not None:
            out["halteres"] = self.plant.sample_period
        out.update((task.name, task.period) for task in self.tasks)
        return out

    def advance(self, duration: float, progress: Callable[[float], None] | None = None) -> None:
        """Run `duration` seconds (rounded to whole steps), blocks at their rates.

        progress : called with the simulated seconds done after each chunk.
        Raises Divergence (and keeps it in `error`) if the state becomes non-finite;
        everything recorded until then is kept.
        """
        if not (isinstance(duration, int | float) and math.isfinite(duration) and duration >= 0):
            raise ValueError(f"advance: duration must be a finite number of seconds ≥ 0 "
                             f"(got {duration!r})")
        if self.error:
            raise self._stopped(self.error)
        target = self.plant.steps + round(duration / self.plant.dt)
        while self.plant.steps < target:
            now = self.plant.steps
            nxt = min(now + t.period - now % t.period for t in self.tasks)
            try:
                self.plant.step(min(nxt, target) - now)
                if self.halteres is not None:
                    self._halteres()
                for task in self.tasks:
                    if self.plant.steps % task.period == 0:
                        task.run()
            except Divergence as err:
                self.error = str(err)
                self._stopped = type(err)
                raise
            if progress:
                progress(self.plant.t)

    def save(self, path, since: float | None = None) -> int:
        """Write the recording (``.csv`` with a ``.provenance.json`` sidecar, or
        ``.parquet``) with its provenance (flycore.provenance), as `flycore run` does;
        returns the rows written. After `set` calls the provenance holds the scenario as
        it stands and their count, and `flycore run --from` refuses it: unlike the
        server's live session, a Python simulation does not log when each was made."""
        from flycore import provenance

        extra = {"set_calls": self.set_calls} if self.set_calls else {}
        return self.recorder.save(path, since=since,
                                  provenance=provenance.make(self.scenario, "python",
                                                             **extra))

    def run(self, progress: Callable[[float], None] | None = None) -> Recorder:
        """Run the scenario's whole duration from where it stands; returns the recorder."""
        remaining = self.scenario.duration - self.plant.t
        self.advance(max(0.0, remaining), progress)
        return self.recorder

    # --- blocks ----------------------------------------------------------------
    def _halteres(self) -> None:
        """The haltere samples the plant took since the last call, in one batch. Each
        carries the body-frame angular velocity the plant kernel used in the step before
        its time (one physics step, 25 µs, behind t — against a 4 ms estimator window)."""
        samples = self.plant.body_rate_samples()
        if len(samples):
            if self.scenario.sensors.haltere_noise:
                samples[:, 1:4] = self._noisy(samples[:, 1:4])
            self.halteres.run(samples)

    def _noisy(self, omega: np.ndarray) -> np.ndarray:
        """Body rates (rad/s; (3,) or one row per sample) with the sensor noise added."""
        noise = self.scenario.sensors.haltere_noise
        if not noise:
            return omega
        return omega + self.rngs["halteres"].normal(0.0, noise, omega.shape)

    def _vision(self) -> None:
        q = self.plant.skel.getPositions()
        r = exp_so3(q[0:3])
        eye = q[3:6] + r @ self.plant.model.eye
        spin = self.scenario.scene_motion.yaw_rate * self.plant.t
        if spin:  # a scene turning by +spin is the fly turned by −spin in a still scene
            c, s = math.cos(spin), math.sin(spin)
            undo = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
            eye, r = undo @ eye, undo @ r
        noise = self.scenario.sensors.photoreceptor_noise
        lum = (self.rngs["vision"].normal(0.0, noise, self.vision.eye.n_ommatidia)
               if noise else None)
        self.visual = self.vision.step(eye, r, lum)

    def perceived(self) -> dict[str, float]:
        """The 'ideal' estimates: the true state low-passed at every physics step
        (`Plant.smoothed`), so the wingbeat ripple neither reaches the derivative terms
        nor aliases into the control rate. With ``controller.sensing.wide_field: hs`` the
        ``wfi`` the controllers steer on is the HS cells' yaw signal
        (flycore.lptc.hs_yaw_signal). With ``controller.sensing.velocity: visual``
        the forward velocity is the translation neuron's output over its calibrated gain
        (``forward_flow / forward_flow_gain``, m/s) instead."""
        smooth = self.plant.out[OUT_SMOOTH].tolist()
        vx, vy, vz = smooth[3:6]
        rotation = self.plant.body_rotation()
        _, pitch, yaw = euler_zyx(rotation)
        c, s = math.cos(yaw), math.sin(yaw)
        est = {
            "roll_rate": smooth[0], "pitch_rate": -smooth[1], "yaw_rate": smooth[2],
            "forward_velocity": c * vx + s * vy, "lateral_velocity": -s * vx + c * vy,
            "vertical_velocity": vz, "altitude": smooth[8],
            "pitch_attitude": pitch,  # the visual horizon's, ideal (pitch_integral)
            **self.visual,
        }
        sensing = self.scenario.controller.sensing if self.scenario.controller else None
        if sensing is not None and sensing.wide_field == "hs":
            est["wfi"] = hs_yaw_signal(self.visual)  # the HS cells instead of the neuron
        if sensing is not None and sensing.velocity == "visual":
            est["forward_velocity"] = self.visual["forward_flow"] / sensing.forward_flow_gain
        if sensing is not None and sensing.rates == "wingbeat":
            est["roll_rate"], est["pitch_rate"], est["yaw_rate"] = self._wingbeat_rates(
                rotation)
        return est

    def _wingbeat_rates(self, rotation: np.ndarray) -> np.ndarray:
        """Named body rates of the net rotation over the last wingbeat (1/f₀, in control
        samples): log(R(t − T)ᵀ R(t)) / T, in the body frame. Zero until a whole wingbeat
        of attitudes is held: part of a wingbeat carries its ripple (≈ 16 rad/s rms).
        `rotation`: the body's now (body → world)."""
        period = self.control_period * self.plant.dt
        n = max(1, round(1.0 / (self.plant.f0 * period)))
        self.attitudes.append(rotation)
        del self.attitudes[:-(n + 1)]
        if len(self.attitudes) <= n:
            return np.zeros(3)
        return named_rates(log_so3(self.attitudes[0].T @ self.attitudes[-1]) / (n * period))

    def _control(self) -> None:
        est = self.perceived()
        cfg = self.scenario.controller
        if self.halteres is not None and (cfg is None or cfg.sensing.rates == "halteres"):
            est["roll_rate"], est["pitch_rate"], est["yaw_rate"] = self.halteres.estimate
        self.estimates = est
        dt = self.control_period * self.plant.dt
        commands = self.controller.step(self.plant.t, est, dt)
        check_commands(commands, self.controller, self.plant.t)  # NaN never reaches DART
        self.plant.set_modes(commands)

    # --- live changes ------------------------------------------------------------
    def set(self, path: str, value: Any) -> None:
        """Change a scenario field while running (``controller.forward_velocity.setpoint``,
        ``wind.steady``…). The value is validated; a bad one raises ScenarioError naming
        the field and changes nothing."""
        *parents, leaf = path.split(".")
        section = path.split(".")[0]
        node: Any = self.scenario
        for key in parents:
            try:
                node = node[int(key)] if isinstance(node, list) else getattr(node, key, None)
            except (ValueError, IndexError):
                node = None
            if node is None:
                raise ScenarioError("no such field", path)
        if not isinstance(node, BaseModel) or leaf not in type(node).model_fields:
            fields = list(type(node).model_fields) if isinstance(node, BaseModel) else []
            near = difflib.get_close_matches(leaf, fields, n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise ScenarioError(f"no such field{hint}", path)
        if section not in LIVE_FIELDS:
            raise ScenarioError("cannot change while running; live fields are "
                                f"{', '.join(sorted(LIVE_FIELDS))}", path)
        try:
            # Validate the changed section as a whole: not every model re-validates on
            # assignment, and a value is stored only once it is valid.
            fields = {name: getattr(node, name) for name in type(node).model_fields}
            checked = type(node).model_validate({**fields, leaf: value})
            setattr(node, leaf, getattr(checked, leaf))
        except ValidationError as err:
            where = tuple(int(k) if k.isdigit() else k for k in parents)
            raise ScenarioError.from_validation(err, where) from None
        self.set_calls += 1
        if section == "wind":
            self.plant.wind_table = self.scenario.wind.compile()
        elif section == "perturbations":
            self.plant.pulse_table = compile_pulses(self.scenario.perturbations)
        if isinstance(self.controller, FlightController) and self.scenario.controller:
            self.controller.config = self.scenario.controller  # a section may be replaced
            self.controller.rebind()

    # --- recording ---------------------------------------------------------------
    def signals(self) -> dict[str, float]:
        """Every recorded signal now, by column name."""
        s = self.plant.state()
        if self.halteres is not None:
            s.update(zip(HALTERE_COLUMNS, self.halteres.estimate.tolist(), strict=True))
        s.update(self.visual)
        if self.controller is not None:
            est = self.estimates
            s.update((f"estimate_{name}", est.get(name, math.nan)) for name in ESTIMATE_NAMES)
            sig = getattr(self.controller, "signals", {})
            s.update((name, sig.get(name, math.nan)) for name in SETPOINT_COLUMNS)
            s.update(zip(MODE_NAMES, self.plant.modes.tolist(), strict=True))
        return s

    def _record(self) -> None:
        # signals()' values in column order, built as a list (no dict per row)
        row = self.plant.state_values()
        if self.halteres is not None:
            row += self.halteres.estimate.tolist()
        if self.vision is not None:
            row += [self.visual[name] for name in self.visual_columns]
        if self.controller is not None:
            est = self.estimates
            row += [est.get(name, math.nan) for name in ESTIMATE_NAMES]
            sig = getattr(self.controller, "signals", {})
            row += [sig.get(name, math.nan) for name in SETPOINT_COLUMNS]
            row += self.plant.modes.tolist()
        self.recorder.append(np.array(row))

    # --- snapshots ---------------------------------------------------------------
    def snapshot(self) -> dict:
        """Everything needed to resume this run bit for bit (plain numpy data)."""
        p = self.plant
        return {
            "steps": p.steps,
            "positions": p.skel.getPositions().copy(),
            "velocities": p.skel.getVelocities().copy(),
            "clock": p.clock.copy(),
            "modes": p.modes.copy(),
            "prev_speed": p.prev_speed.copy(),
            "out": p.out.copy(),
            "recorded": self.recorder._n,
            "blocks": self._block_states(),
        }

    def restore(self, snap: dict) -> None:
        """Return to a snapshot taken from this simulation; later rows are dropped."""
        p = self.plant
        p.steps = snap["steps"]
        p.t = p.steps * p.dt
        p.skel.setPositions(snap["positions"])
        p.skel.setVelocities(snap["velocities"])
        p.clock[:] = snap["clock"]
        p.modes[:] = snap["modes"]
        p.prev_speed[:] = snap["prev_speed"]
        p.out[:] = snap["out"]
        p.body_rate_samples()  # none are pending at a snapshot
        self.recorder.truncate(snap["recorded"])
        self._restore_blocks(copy.deepcopy(snap["blocks"]))

    def _block_states(self) -> dict:
        out = {"error": self.error, "estimates": dict(self.estimates),
               "attitudes": [a.copy() for a in self.attitudes],
               "visual": dict(self.visual),
               "rngs": {k: g.bit_generator.state for k, g in self.rngs.items()}}
        if self.vision is not None:
            out["vision"] = self.vision.state_dict()
        if self.halteres is not None:
            out["halteres"] = self.halteres.state_dict()
        if hasattr(self.controller, "state_dict"):
            out["controller"] = self.controller.state_dict()
        return out

    def _restore_blocks(self, states: dict) -> None:
        self.error = states["error"]
        self.estimates = states["estimates"]
        self.attitudes = states.get("attitudes", [])
        self.visual = states["visual"]
        for k, state in states["rngs"].items():
            self.rngs[k].bit_generator.state = state
        if self.vision is not None:
            self.vision.load_state_dict(states["vision"])
        if self.halteres is not None:
            self.halteres.load_state_dict(states["halteres"])
        if "controller" in states:
            self.controller.load_state_dict(states["controller"])
