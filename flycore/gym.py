"""Gymnasium environments: the fly as a control task for learned policies.

Importing this module registers

* ``flycore/Hover-v0`` — hold position under a random gust and torque pulse (the
  `hover_halteres` preset: body rates from the halteres);
* ``flycore/Tunnel-v0`` — fly up the tunnel on vision (the `tunnel` preset) from a
  random lateral offset and heading.

An observation is what the fly senses, the estimates its controller receives
(`flycore.simulation.Simulation.perceived`, rates from the halteres where the preset
says so): ``roll_rate, pitch_rate, yaw_rate`` (rad/s, body frame), ``forward_velocity,
lateral_velocity, vertical_velocity`` (m/s, heading frame), ``altitude`` (m); with
vision also ``wfi``, ``stripe_angle`` (rad, 0 when no stripe is seen), ``stripe_seen``
(1/0) and ``forward_flow``; with ``motion_vision.lptc`` the HS/VS bank's 26 cells
(`flycore.lptc.COLUMNS`: ``lptc_hsn_left`` …); with ``ommatidia=True`` then the RGB of
every ommatidium (642 × 3 — 1,398 × 3 with ``eye.map: buchner1971`` — flattened).
`observations` names them in order. A scenario steering on the HS cells
(``controller.sensing.wide_field: hs``) observes their yaw signal as ``wfi``.

An action is the five deformation-mode commands (`flycore.kinematics.MODE_NAMES`,
rad, rad, rad, Hz, rad), held for one control period (1 ms at the presets' 1 kHz
control rate) and bounded by the scenario's `kinematics.limits`. The action is applied
at the instant the scenario's own controller would apply its command, so the paper's
controller run as a policy (`FlyEnv.paper_policy`) reproduces the preset's closed loop
exactly. Rewards and terminations are in each class's docstring.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from flycore import scenario as scn
from flycore.control import FlightController
from flycore.kinematics import MODE_NAMES, ModeCommands
from flycore.lptc import COLUMNS as LPTC_COLUMNS
from flycore.plant import Divergence
from flycore.simulation import ESTIMATE_NAMES, Simulation

VISION_OBSERVATIONS = ["wfi", "stripe_angle", "stripe_seen", "forward_flow"]
WING_REACH = 2.9e-3  # m, wing tip from the body centre (2.5 mm wing + hinge offset)


class _Held:
    """The controller slot of the Simulation: replays the agent's last action."""

    def __init__(self) -> None:
        self.command = ModeCommands()

    def step(self, t: float, estimates: dict, dt: float) -> ModeCommands:
        return self.command


class FlyEnv(gymnasium.Env):
    """One fly in a scenario, stepped at its control rate.

    Parameters
    ----------
    scenario : preset name, scenario file or document; its `controller` section gives
        the sensing (ideal or haltere rates, the smoothing) and the control rate — its
        gains are not used (they are the paper's policy, `paper_policy`)
    duration : episode length (s); the episode is truncated there
    ommatidia : append the RGB of every ommatidium to the observation (vision only)
    """

    metadata = {"render_modes": []}

    def __init__(self, scenario: str | dict, duration: float = 1.0, ommatidia: bool = False):
        base = scn.validate(scenario) if isinstance(scenario, dict) else scn.load(scenario)
        if base.controller is None:
            raise scn.ScenarioError("the environment's scenario needs a controller "
                                    "section (sensing and control rate)")
        if ommatidia and not base.sensors.vision:
            raise scn.ScenarioError("ommatidia=True needs sensors.vision")
        self.base = base.model_dump(mode="json")
        self.base["duration"] = duration
        # Record rarely: the environment reads the state, not the recorder.
        self.base["record"] = {"interval": 0.01}
        self.duration = duration
        self.ommatidia = ommatidia
        self.scenario = scn.validate(self.base)
        self.observations = list(ESTIMATE_NAMES)
        if base.sensors.vision:
            self.observations += VISION_OBSERVATIONS
            if base.motion_vision.lptc:
                self.observations += LPTC_COLUMNS
        size = len(self.observations)
        if ommatidia:
            from flycore.eye import CompoundEye
            from flycore.eye_map import lattice_for

            p = base.vision  # the count does not depend on the cubemap: 2² faces suffice
            size += 3 * CompoundEye(2, p.delta_phi, p.acceptance_k, p.cutoff,
                                    lattice=lattice_for(base.eye.map)).n_ommatidia
        self.observation_space = spaces.Box(-np.inf, np.inf, (size,), np.float64)
        limits = base.kinematics.limits.radians()
        self.action_space = spaces.Box(np.array([limits[m][0] for m in MODE_NAMES]),
                                       np.array([limits[m][1] for m in MODE_NAMES]),
                                       dtype=np.float64)
        self.sim: Simulation | None = None
        self._held = _Held()
        self._obs = np.zeros(size)

    # --- the episode's scenario (subclasses randomise it) ----------------------------
    def episode_document(self, rng: np.random.Generator) -> dict:
        """The scenario document of a new episode, drawn with `rng`."""
        return scn.validate(self.base).model_dump(mode="json")

    def reward(self, before: np.ndarray, after: np.ndarray) -> float:
        raise NotImplementedError

    def failure(self, position: np.ndarray, attitude: tuple[float, float]) -> str | None:
        """Why the episode must end now (None: it goes on)."""
        roll, pitch = attitude
        limit = math.pi / 2  # tumbled: a quarter turn from level or from the start
        if abs(roll) > limit or abs(pitch - self._pitch0) > limit:
            return "tumbled"
        return None

    # --- the Gymnasium contract ------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.scenario = scn.validate(self.episode_document(self.np_random))
        self._held = _Held()
        self.sim = Simulation(self.scenario, window=1, controller=self._held)
        self._pitch0 = self.sim.plant.state()["pitch"]
        self._obs = self._observe()
        return self._obs.copy(), {"t": self.sim.t, "position": self._position()}

    def step(self, action):
        if self.sim is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action: expected shape {self.action_space.shape}, got "
                             f"{a.shape}")
        a = np.clip(a, self.action_space.low, self.action_space.high)
        self._held.command = ModeCommands(*a)
        self.sim.plant.set_modes(self._held.command)
        before = self._position()
        info: dict[str, Any] = {}
        try:
            self.sim.advance(self.sim.control_period * self.sim.plant.dt)
        except Divergence as err:
            info.update(t=self.sim.t, position=before, failure="diverged", error=str(err))
            return self._obs.copy(), 0.0, True, False, info
        after = self._position()
        self._obs = self._observe()
        state = self.sim.plant.state()
        failure = self.failure(after, (state["roll"], state["pitch"]))
        terminated = failure is not None
        truncated = not terminated and self.sim.t >= self.duration - 0.5 * self.sim.plant.dt
        info.update(t=self.sim.t, position=after)
        if failure:
            info["failure"] = failure
        return self._obs.copy(), float(self.reward(before, after)), terminated, truncated, info

    # --- helpers ---------------------------------------------------------------------
    def _position(self) -> np.ndarray:
        return self.sim.plant.skel.getPositions()[3:6].copy()

    def _observe(self) -> np.ndarray:
        est = dict(self.sim.estimates)
        if "stripe_angle" in est:
            seen = math.isfinite(est["stripe_angle"])
            est["stripe_seen"] = 1.0 if seen else 0.0
            est["stripe_angle"] = est["stripe_angle"] if seen else 0.0
        obs = [est[name] for name in self.observations]
        if self.ommatidia:
            obs = np.concatenate([obs, self.sim.vision.ommatidia.ravel()])
        return np.asarray(obs, dtype=np.float64)

    def estimates(self, observation: np.ndarray) -> dict[str, float]:
        """An observation as the estimates dict a controller takes (flycore.control)."""
        est = dict(zip(self.observations, observation.tolist(), strict=False))
        if "stripe_seen" in est and not est.pop("stripe_seen"):
            est["stripe_angle"] = math.nan
        return est

    def paper_policy(self):
        """The scenario's own controller (the paper's laws and the preset's gains) as a
        policy ``observation → action`` for the current episode (call after reset)."""
        controller = FlightController(self.scenario.controller, self.sim.plant.limits,
                                      self.scenario.halteres.response_tf())
        dt = self.sim.control_period * self.sim.plant.dt

        def policy(observation: np.ndarray) -> np.ndarray:
            return controller.step(self.sim.t, self.estimates(observation), dt).as_array()

        return policy


class HoverEnv(FlyEnv):
    """``flycore/Hover-v0``: hold the start position under a gust and a torque pulse.

    Each episode draws one gust (`flycore.wind`): a step (paper Eq. 28) or a 1−cosine
    bump of 0.05–0.2 s, horizontal, of random direction and a speed up to `max_gust`
    m/s; and one 5 ms torque pulse (`flycore.perturbations`) about a random body axis
    of up to `max_torque` N·m either way. Each starts between 0.1 s and half the episode.

    Reward per step: ``1 − d / max_distance`` with d the distance (m) of the body's
    centre of mass from its start, so 1 per step at the start point and 0 at the limit.
    The episode terminates when d exceeds `max_distance` (0.02 m, eight body lengths),
    the body tumbles (roll, or pitch from its start, beyond 90°) or the state diverges;
    it is truncated after `duration` seconds.
    """

    # ≈ the magnetic pulses of Ristroph et al. (2010, PNAS 107:4820), which the flies
    # corrected within a few wingbeats.
    MAX_TORQUE = 1e-9  # N·m

    def __init__(self, duration: float = 1.0, max_gust: float = 0.3,
                 max_torque: float = MAX_TORQUE, max_distance: float = 0.02,
                 scenario: str | dict = "hover_halteres"):
        super().__init__(scenario, duration)
        self.max_gust, self.max_torque, self.max_distance = max_gust, max_torque, max_distance
        self._start = np.array(self.scenario.initial.position)

    def episode_document(self, rng: np.random.Generator) -> dict:
        doc = super().episode_document(rng)
        heading = rng.uniform(0, 2 * math.pi)
        speed = rng.uniform(0, self.max_gust)
        velocity = [speed * math.cos(heading), speed * math.sin(heading), 0.0]
        start = rng.uniform(0.1, max(0.1, self.duration / 2))
        if rng.random() < 0.5:
            gust = {"kind": "step", "start": start, "velocity": velocity}
        else:
            gust = {"kind": "one_minus_cosine", "shape": "bump", "start": start,
                    "velocity": velocity, "duration": rng.uniform(0.05, 0.2)}
        doc["wind"]["gusts"] = [*doc["wind"]["gusts"], gust]
        pulse = {"axis": ("roll", "pitch", "yaw")[int(rng.integers(3))],
                 "torque": rng.uniform(-self.max_torque, self.max_torque),
                 "start": rng.uniform(0.1, max(0.1, self.duration / 2)), "duration": 5e-3}
        doc["perturbations"] = [*doc["perturbations"], pulse]
        return doc

    def reward(self, before: np.ndarray, after: np.ndarray) -> float:
        return 1.0 - float(np.linalg.norm(after - self._start)) / self.max_distance

    def failure(self, position, attitude):
        if np.linalg.norm(position - self._start) > self.max_distance:
            return "left the hover region"
        return super().failure(position, attitude)


class TunnelEnv(FlyEnv):
    """``flycore/Tunnel-v0``: fly up the 50 mm tunnel of paper Fig. 13 on vision.

    Each episode starts at a random lateral offset (±`max_offset` m from the mid-line)
    and heading (±`max_heading_deg`).

    Reward per step: forward progress along the tunnel (x) in units of the preset's
    set-point speed (0.2 m/s) times the control period, so 1 per step at that speed.
    The episode terminates when a wing tip would touch a wall, the floor or the ceiling,
    the body tumbles or the state diverges; it is truncated after `duration` seconds.
    """

    def __init__(self, duration: float = 1.0, max_offset: float = 0.01,
                 max_heading_deg: float = 20.0, ommatidia: bool = False,
                 scenario: str | dict = "tunnel"):
        super().__init__(scenario, duration, ommatidia)
        self.max_offset, self.max_heading_deg = max_offset, max_heading_deg
        options = self.scenario.scene.options
        self.width, self.height = options["width"], options["height"]
        self.speed = 0.2  # m/s, the tunnel preset's forward-velocity set-point

    def episode_document(self, rng: np.random.Generator) -> dict:
        doc = super().episode_document(rng)
        position = list(doc["initial"]["position"])
        position[1] = rng.uniform(-self.max_offset, self.max_offset)
        doc["initial"]["position"] = position
        doc["initial"]["heading_deg"] = rng.uniform(-self.max_heading_deg,
                                                    self.max_heading_deg)
        return doc

    def reward(self, before: np.ndarray, after: np.ndarray) -> float:
        step = self.sim.control_period * self.sim.plant.dt
        return float(after[0] - before[0]) / (self.speed * step)

    def failure(self, position, attitude):
        if abs(position[1]) > self.width / 2 - WING_REACH:
            return "hit a wall"
        if not WING_REACH < position[2] < self.height - WING_REACH:
            return "hit the floor or the ceiling"
        return super().failure(position, attitude)


gymnasium.register(id="flycore/Hover-v0", entry_point="flycore.gym:HoverEnv")
gymnasium.register(id="flycore/Tunnel-v0", entry_point="flycore.gym:TunnelEnv")
