"""The flight plant: an articulated fly on DART, driven by wing kinematics and moved by
quasi-steady aerodynamics (paper §II.A, §II.B, §II.E.1).

The body is on a free joint, each wing on a ball joint at its hinge driven by a
velocity actuator: every step commands ``log(R_current⁻¹ R_desired(t + dt)) / dt``, so
the wings track the kinematics exactly and their inertial reaction acts on the body.
Aerodynamic wrenches enter as generalised forces of the free joint (Jᵀ W of each
resultant wrench, [moment about the COM, force], world frame): the free joint is
FORCE-actuated, so one ``setCommands`` call carries both these forces and the wings'
velocity commands — the same dynamics as two ``addExt*`` calls per body, at a
fraction of the cost.

All per-step arithmetic is one numba kernel (`plant_kernel`); the Python loop only
moves arrays in and out of DART.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import dartpy as dart
import numpy as np
from numba import njit

from flycore import morphology as morph
from flycore.aero import BladeElements, body_wrench_into, wing_element_forces_into
from flycore.kinematics import (
    Baseline,
    ModeCommands,
    deformed_angles,
    deformed_angles_into,
    wing_rotation,
    wing_rotation_into,
)
from flycore.perturbations import compile_pulses
from flycore.rotations import (
    euler_zyx,
    exp_so3,
    exp_so3_into,
    log_so3,
    log_so3_into,
    matmul3_into,
    matvec3_into,
    rotation_from_euler,
)
from flycore.scenario import Scenario
from flycore.wind import wind_velocity


class Divergence(RuntimeError):
    """The simulation state became non-finite; the message says when and what."""


@dataclass(frozen=True)
class WingModel:
    name: str
    side: int
    hinge: np.ndarray  # m, body frame (origin at the body COM)
    mesh: object  # trimesh.Trimesh in the wing frame
    mass: morph.MassProperties
    elements: BladeElements


@dataclass(frozen=True)
class FlyModel:
    """Meshes, mass properties and blade elements of one fly (frames: docs/conventions.md)."""

    body_mesh: object  # trimesh.Trimesh, body frame (origin at the COM)
    body: morph.MassProperties
    wings: tuple[WingModel, ...]
    planform: morph.Planform
    eye: np.ndarray  # eye position (m, body frame: origin at the COM)

    @classmethod
    def build(cls, scenario: Scenario) -> FlyModel:
        m = scenario.morphology
        if m.body_mesh:
            body_mesh = morph.load_mesh(m.body_mesh, m.mesh_scale)
        else:
            body_mesh = morph.body_mesh()
        body = morph.mass_properties(body_mesh, m.density)
        body_mesh = body_mesh.copy()
        body_mesh.apply_translation(-body.com)  # body frame origin = COM
        planform = morph.Planform(**m.planform.model_dump())
        wings = []
        for w in m.wings:
            mesh = morph.load_mesh(w.mesh, m.mesh_scale) if w.mesh else morph.wing_mesh(planform)
            if w.side < 0:
                mesh = morph.mirror_mesh(mesh)
            hinge = np.array(w.hinge, dtype=float) * np.array([1.0, w.side, 1.0]) - body.com
            wings.append(
                WingModel(
                    w.name, w.side, hinge, mesh, morph.mass_properties(mesh, m.density),
                    BladeElements(planform, scenario.aero.wing.elements),
                )
            )
        return cls(body_mesh, body.__class__(body.mass, np.zeros(3), body.inertia),
                   tuple(wings), planform, np.array(m.eye_position) - body.com)

    @property
    def total_mass(self) -> float:
        return self.body.mass + sum(w.mass.mass for w in self.wings)


def _set_inertia(node, mp: morph.MassProperties) -> None:
    i = mp.inertia
    node.setMass(mp.mass)
    node.setLocalCOM(mp.com)
    node.setMomentOfInertia(i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2])


# The keys of `Plant.state` (docs/conventions.md), in recording order.
STATE_NAMES = (
    "t", "x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw",
    "roll_rate", "pitch_rate", "yaw_rate", "force_x", "force_y", "force_z",
    "roll_torque", "pitch_torque", "yaw_torque", "wing_phase", "frequency",
)

# Indices into the per-step output vector `Plant.out`.
OUT_FORCE = slice(0, 3)      # total aerodynamic force (N, world)
OUT_MOMENT = slice(3, 6)     # total aerodynamic moment about the body COM (N·m, world)
OUT_WING_FORCE = slice(6, 9)  # wings only (N, world)
# First-order low-pass (time constant `smoothing`) of the body state, updated every
# physics step so the wingbeat's ripple cannot alias into slower samplers:
# [body angular velocity (rad/s, body frame FLU), COM velocity (m/s, world),
#  COM position (m, world)].
OUT_SMOOTH = slice(9, 18)
OUT_OMEGA = slice(18, 21)  # body angular velocity (rad/s, body frame FLU) at the step
OUT_SIZE = 21


# Layout of the packed scalar parameters `scal` and coefficient rows `coef` of
# `plant_kernel`; they lead its one parameter vector `params` (`pack_parameters`).
S_F0, S_STROKE_MEAN, S_AMPLITUDE, S_STROKE_PLANE, S_RHO, S_CR = 0, 1, 2, 3, 4, 5
S_USE_ROT, S_USE_ADDED, S_BODY_ON, S_KP, S_KN, S_AREA, S_LENGTH = 6, 7, 8, 9, 10, 11, 12
S_SMOOTH, S_DT, S_WINGS, S_ELEMENTS, S_KNOTS, S_SAMPLE_PERIOD = 13, 14, 15, 16, 17, 18
N_SCAL = 19
C_LIFT, C_DRAG, C_CP, C_MOMENT_SIN, C_MOMENT_COS = 0, 1, 2, 3, 4
N_COEF = 5 * 4
# The kernel's mutable state, one vector `state` (`state_size`): [clock (2): wingbeat
# phase (cycles), dt of the previous aero evaluation; modes (5); the count of body-rate
# samples taken (`Plant.sample_body_rates`); prev_speed (wings ×
# elements); cmd (ndof); out (OUT_SIZE); element forces, element points (wings ×
# elements × 3 each)]. Two arrays instead of sixteen: a numba call costs ≈ 0.15 µs per
# array argument, as much as a third of the kernel's arithmetic.


def pack_parameters(scal, coef, hinges, geom, coeffs) -> np.ndarray:
    """One float64 vector [scal (N_SCAL), coef (5, 4), hinges (wings, 4),
    geom (wings, 4, elements), spline coefficients (3, 4, knots)] (`unpack_parameters`)."""
    scal = np.array(scal, dtype=float)
    scal[S_WINGS], scal[S_ELEMENTS], scal[S_KNOTS] = geom.shape[0], geom.shape[2], coeffs.shape[2]
    return np.concatenate([scal, np.ravel(coef), np.ravel(hinges), np.ravel(geom),
                           np.ravel(coeffs)]).astype(float)


ST_SAMPLES = 7  # index of the sample count in the state


def state_size(wings: int, elements: int, ndof: int) -> int:
    return 8 + wings * elements * 7 + ndof + OUT_SIZE


@njit(cache=True, inline="always")
def unpack_parameters(params):
    """Views (scal, coef, hinges, geom, coeffs) of a `pack_parameters` vector."""
    scal = params[0:N_SCAL]
    nw, ne, nk = int(scal[S_WINGS]), int(scal[S_ELEMENTS]), int(scal[S_KNOTS])
    o = N_SCAL + N_COEF
    coef = params[N_SCAL:o].reshape((5, 4))
    hinges = params[o:o + 4 * nw].reshape((nw, 4))
    o += 4 * nw
    geom = params[o:o + 4 * nw * ne].reshape((nw, 4, ne))
    o += 4 * nw * ne
    coeffs = params[o:o + 12 * nk].reshape((3, 4, nk))
    return scal, coef, hinges, geom, coeffs


@njit(cache=True, inline="always")
def unpack_state(state, wings, elements, ndof):
    """Views (clock, modes, prev_speed, cmd, out, forces, points) of the kernel state."""
    we = wings * elements
    o = 8 + we
    prev_speed = state[8:o].reshape((wings, elements))
    cmd = state[o:o + ndof]
    o += ndof
    out = state[o:o + OUT_SIZE]
    o += OUT_SIZE
    forces = state[o:o + 3 * we].reshape((wings, elements, 3))
    points = state[o + 3 * we:o + 6 * we].reshape((wings, elements, 3))
    return state[0:2], state[2:7], prev_speed, cmd, out, forces, points


@njit(cache=True, error_model="numpy")
def plant_kernel(q, dq, steps, params, state, wind_table, pulses, samples):
    """One plant step's arithmetic. Returns 0; 1 if the state is non-finite, 2 if the
    commands it computed are (the step is then not taken).

    q, dq : DART positions and velocities ([log R_body, p_body, wings' log R_rel] and
        [ω_body world, v_body world, wings' ω_rel in the wing frame])
    steps : physics steps taken before this one (the step starts at t = steps·dt)
    params : packed parameters (`pack_parameters`): scal, coef (S_*, C_*), hinges
        (wings, 4) [hinge (m), side], geom (wings, 4, elements) [r, Δr, c, x_le],
        baseline spline coefficients
    state : the mutable state (`unpack_state`): clock [wingbeat phase (cycles), dt of
        the previous aero evaluation] and prev_speed updated; modes (5,) deformation-mode
        commands (ModeCommands order) read; the DART commands `cmd` (free joint:
        generalised aerodynamic force [moment about the COM, force], world; wings: joint
        velocity), `out` (OUT_*) and each wing's element forces and points written
    pulses : (n, 5) external torque pulses [start, end, τ body FLU] (flycore.perturbations)
    samples : (capacity, 6) body-rate samples, one row written after every
        scal[S_SAMPLE_PERIOD]-th step (if > 0): [t, ω body FLU (rad/s), wing phase,
        wing frequency], the haltere block's inputs (`Plant.sample_body_rates`)
    """
    scal, coef, hinges, geom, coeffs = unpack_parameters(params)
    clock, modes, prev_speed, cmd, out, forces, points = unpack_state(
        state, hinges.shape[0], geom.shape[2], q.shape[0])
    dt = scal[S_DT]
    t = steps * dt
    for i in range(q.shape[0]):
        if not (math.isfinite(q[i]) and math.isfinite(dq[i])):
            return 1
    # Scratch for the 3 × 3, 3-vector and wrench work: the step's one allocation.
    scratch = np.empty(45 + 24 + 12)
    mats = scratch[0:45].reshape((5, 3, 3))
    r_body, r_rel, r_wing, r_des, r_step = mats[0], mats[1], mats[2], mats[3], mats[4]
    vecs = scratch[45:69].reshape((8, 3))
    w_rel, arm, w_wing, origin, v_origin, angles, step_rotation, w_local = (
        vecs[0], vecs[1], vecs[2], vecs[3], vecs[4], vecs[5], vecs[6], vecs[7])
    total, wing = scratch[69:75], scratch[75:81]  # [force, moment]: all, one wing
    exp_so3_into(q[0:3], r_body)
    p_body = q[3:6]
    w_body = dq[0:3]
    v_body = dq[3:6]
    wind = wind_velocity(wind_table, t, p_body)
    rho = scal[S_RHO]
    if scal[S_BODY_ON]:
        body_wrench_into(
            r_body, v_body, wind, rho, scal[S_KP], scal[S_KN], scal[S_AREA], scal[S_LENGTH],
            coef[C_MOMENT_SIN], coef[C_MOMENT_COS], total,
        )
    else:
        total[:] = 0.0
    f_tot, m_tot = total[0:3], total[3:6]
    phase_next = clock[0] + (scal[S_F0] + modes[3]) * dt
    f_wings = out[6:9]
    f_wings[:] = 0.0
    for k in range(hinges.shape[0]):
        j = 6 + 3 * k
        side = hinges[k, 3]
        exp_so3_into(q[j:j + 3], r_rel)
        matmul3_into(r_body, r_rel, r_wing)
        matvec3_into(r_wing, dq[j:j + 3], w_rel)
        matvec3_into(r_body, hinges[k, 0:3], arm)
        for i in range(3):
            w_wing[i] = w_body[i] + w_rel[i]
            origin[i] = p_body[i] + arm[i]
        v_origin[0] = v_body[0] + w_body[1] * arm[2] - w_body[2] * arm[1]
        v_origin[1] = v_body[1] + w_body[2] * arm[0] - w_body[0] * arm[2]
        v_origin[2] = v_body[2] + w_body[0] * arm[1] - w_body[1] * arm[0]
        wing_element_forces_into(
            r_wing, origin, v_origin, w_wing, wind, side,
            geom[k, 0], geom[k, 1], geom[k, 2], geom[k, 3],
            rho, coef[C_LIFT], coef[C_DRAG], scal[S_CR], coef[C_CP],
            scal[S_USE_ROT] != 0, scal[S_USE_ADDED] != 0, prev_speed[k], clock[1],
            forces[k], points[k], wing,
        )
        f, m = wing[0:3], wing[3:6]
        # The wing's wrench moved to the COM: moment m + arm × f.
        m_tot[0] += m[0] + arm[1] * f[2] - arm[2] * f[1]
        m_tot[1] += m[1] + arm[2] * f[0] - arm[0] * f[2]
        m_tot[2] += m[2] + arm[0] * f[1] - arm[1] * f[0]
        for i in range(3):
            f_wings[i] += f[i]
            f_tot[i] += f[i]
        tilt = deformed_angles_into(
            coeffs, scal[S_STROKE_MEAN], scal[S_AMPLITUDE], phase_next, modes, side, angles
        )
        wing_rotation_into(
            angles[0], angles[1], angles[2], scal[S_STROKE_PLANE] + tilt, side, r_des
        )
        matmul3_into(r_rel.T, r_des, r_step)
        log_so3_into(r_step, step_rotation)
        for i in range(3):
            cmd[j + i] = step_rotation[i] / dt
    cmd[0:3] = m_tot
    cmd[3:6] = f_tot
    out[0:3] = f_tot
    out[3:6] = m_tot
    for i in range(pulses.shape[0]):  # external torques: commanded, not aerodynamic
        if pulses[i, 0] <= t < pulses[i, 1]:
            for j in range(3):
                cmd[j] += (r_body[j, 0] * pulses[i, 2] + r_body[j, 1] * pulses[i, 3]
                           + r_body[j, 2] * pulses[i, 4])
    a = scal[S_SMOOTH]
    for i in range(3):
        w_local[i] = r_body[0, i] * w_body[0] + r_body[1, i] * w_body[1] + r_body[2, i] * w_body[2]
        out[18 + i] = w_local[i]
    for i in range(3):
        out[9 + i] += a * (w_local[i] - out[9 + i])
        out[12 + i] += a * (v_body[i] - out[12 + i])
        out[15 + i] += a * (p_body[i] - out[15 + i])
    clock[0] = phase_next
    clock[1] = dt
    for i in range(cmd.shape[0]):  # DART warns on (and ignores) a non-finite command
        if not math.isfinite(cmd[i]):
            return 2
    period = int(scal[S_SAMPLE_PERIOD])
    if period > 0 and (steps + 1) % period == 0:
        n = int(state[ST_SAMPLES])
        if n < samples.shape[0]:  # Plant.step makes room; this guards the memory
            row = samples[n]
            row[0] = (steps + 1) * dt
            row[1], row[2], row[3] = w_local[0], w_local[1], w_local[2]
            row[4] = phase_next
            row[5] = scal[S_F0] + modes[3]
            state[ST_SAMPLES] = n + 1
    return 0


class Plant:
    """DART world + kinematics + aerodynamics of one fly.

    Parameters
    ----------
    scenario : the validated scenario (only its plant fields are read)
    model : a prebuilt FlyModel (built from the scenario when omitted)
    """

    def __init__(self, scenario: Scenario, model: FlyModel | None = None,
                 smoothing: float = 0.01):
        self.scenario = scenario
        self.smoothing = smoothing  # s, time constant of the smoothed state (OUT_SMOOTH)
        self.model = model or FlyModel.build(scenario)
        self.dt = scenario.dt
        kin = scenario.kinematics
        self.baseline = Baseline.of(kin)
        self.limits = kin.limits.radians()
        self.f0 = kin.frequency
        self.stroke_plane_angle = math.radians(scenario.morphology.stroke_plane_angle_deg)
        self.trajectory = self._trajectory() if scenario.body_motion.kind == "trajectory" \
            else None
        self._build_world()
        self._pack_parameters()
        self.reset()

    # --- construction ----------------------------------------------------------
    def _trajectory(self):
        from flycore.trajectory import Trajectory, heading_rotations, read_table

        m, ini = self.scenario.body_motion, self.scenario.initial
        samples = read_table(m.table, m.obj_id)
        rotation = None
        if samples.rotation is None:  # a point track: heading along the flight
            rotation = heading_rotations(samples, math.radians(ini.body_angle_deg),
                                         math.radians(ini.roll_deg))
        return Trajectory(samples, rotation)

    def _build_world(self) -> None:
        s = self.scenario
        world = dart.simulation.World()
        world.setGravity([0.0, 0.0, -s.gravity])
        world.setTimeStep(self.dt)
        skel = dart.dynamics.Skeleton("fly")
        props = dart.dynamics.FreeJointProperties()
        props.mName = "body_joint"
        root, body = skel.createFreeJointAndBodyNodePair(
            None, props,
            dart.dynamics.BodyNodeProperties(dart.dynamics.BodyNodeAspectProperties("body")),
        )
        root.setActuatorType(dart.dynamics.ActuatorType.FORCE)  # carries the aero wrench
        _set_inertia(body, self.model.body)
        self.wing_nodes = []
        for w in self.model.wings:
            jp = dart.dynamics.BallJointProperties()
            jp.mName = f"{w.name}_hinge"
            tf = dart.math.Isometry3()
            tf.set_translation(w.hinge)
            jp.mT_ParentBodyToJoint = tf
            joint, node = skel.createBallJointAndBodyNodePair(
                body, jp,
                dart.dynamics.BodyNodeProperties(dart.dynamics.BodyNodeAspectProperties(w.name)),
            )
            joint.setActuatorType(dart.dynamics.ActuatorType.VELOCITY)
            _set_inertia(node, w.mass)
            self.wing_nodes.append(node)
        world.addSkeleton(skel)
        self.world, self.skel, self.body_node = world, skel, body
        self.ndof = skel.getNumDofs()

    def _pack_parameters(self) -> None:
        a = self.scenario.aero
        wings = self.model.wings
        self.hinges = np.array([[*w.hinge, w.side] for w in wings], dtype=float)
        self.sides = np.array([w.side for w in wings], dtype=np.int64)
        self.geom = np.array(
            [[w.elements.r, w.elements.width, w.elements.chord, w.elements.x_le] for w in wings]
        )
        wp, bp = a.wing, a.body
        b = self.baseline
        scal = np.zeros(N_SCAL)
        scal[S_SMOOTH] = 1.0 - math.exp(-self.dt / self.smoothing)
        scal[S_DT] = self.dt
        scal[[S_F0, S_STROKE_MEAN, S_AMPLITUDE, S_STROKE_PLANE]] = (
            self.f0, b.stroke_mean, b.stroke_amplitude, self.stroke_plane_angle)
        scal[[S_RHO, S_CR, S_USE_ROT, S_USE_ADDED]] = (
            a.air_density, wp.rotational_coefficient, wp.rotational, wp.added_mass)
        scal[[S_BODY_ON, S_KP, S_KN, S_AREA, S_LENGTH]] = (
            a.body_forces, bp.k_parallel, bp.k_normal, bp.reference_area, bp.reference_length)
        coef = np.zeros((5, 4))
        coef[C_LIFT], coef[C_DRAG] = wp.lift, wp.drag
        coef[C_CP, :2] = wp.center_of_pressure
        coef[C_MOMENT_SIN], coef[C_MOMENT_COS] = bp.moment_sin, bp.moment_cos
        self.params = pack_parameters(scal, coef, self.hinges, self.geom, b.coeffs)
        nw, ne = self.geom.shape[0], self.geom.shape[2]
        o = N_SCAL + N_COEF
        self.scal, self.coef = self.params[:N_SCAL], self.params[N_SCAL:o].reshape(5, 4)
        # The kernel's state and its views (`unpack_state`), written in place only.
        self.state_vector = np.zeros(state_size(nw, ne, self.ndof))
        st, we = self.state_vector, nw * ne
        self.clock, self.modes = st[0:2], st[2:7]
        self.prev_speed = st[8:8 + we].reshape(nw, ne)
        o = 8 + we
        self.cmd = st[o:o + self.ndof]
        o += self.ndof
        self.out = st[o:o + OUT_SIZE]
        o += OUT_SIZE
        self.element_forces = st[o:o + 3 * we].reshape(nw, ne, 3)
        self.element_points = st[o + 3 * we:o + 6 * we].reshape(nw, ne, 3)
        self._samples = np.zeros((0, 6))
        self.wind_table = self.scenario.wind.compile()
        self.pulse_table = compile_pulses(self.scenario.perturbations)

    # --- state -----------------------------------------------------------------
    def reset(self) -> None:
        """Put the fly at the scenario's initial state, wings on their kinematics."""
        ini = self.scenario.initial
        self.t = 0.0
        self.steps = 0
        self.state_vector[:] = 0.0
        self.clock[0] = ini.wing_phase
        self.r0 = rotation_from_euler(
            math.radians(ini.roll_deg), math.radians(ini.body_angle_deg),
            math.radians(ini.heading_deg),
        )
        self.p0 = np.array(ini.position, dtype=float)
        q = np.zeros(self.ndof)
        dq = np.zeros(self.ndof)
        q[0:3] = log_so3(self.r0)
        q[3:6] = self.p0
        dq[3:6] = ini.velocity
        motion = self.scenario.body_motion
        if motion.kind == "trajectory":  # the table's first pose, not `initial`
            q[0:6], dq[0:6] = self._prescribed(0.0)
            self.r0, self.p0 = exp_so3(q[0:3]), q[3:6].copy()
        elif motion.kind == "prescribed":
            dq[0:6] = self._prescribed(0.0)[1]
        elif motion.kind == "fixed":
            dq[0:6] = 0.0
        # Wings on their kinematics, with the matching relative angular velocity.
        eps = 1e-7
        for k in range(len(self.model.wings)):
            r_now = self._desired_rotation(ini.wing_phase, k)
            r_next = self._desired_rotation(ini.wing_phase + self.f0 * eps, k)
            q[6 + 3 * k: 9 + 3 * k] = log_so3(r_now)
            dq[6 + 3 * k: 9 + 3 * k] = log_so3(r_now.T @ r_next) / eps
        if motion.kind == "free" and ini.start == "trimmed":
            dq[0:6] += self._ripple_velocity(q, dq)
        self._set_start(q, dq)

    def _set_start(self, q: np.ndarray, dq: np.ndarray) -> None:
        self.t, self.steps = 0.0, 0
        self.state_vector[ST_SAMPLES] = 0
        self.clock[:] = (self.scenario.initial.wing_phase, 0.0)
        self.prev_speed[:] = 0.0
        self.out[:] = 0.0
        self.skel.setPositions(q)
        self.skel.setVelocities(dq)
        self.out[OUT_SMOOTH] = np.r_[self.r0.T @ dq[0:3], dq[3:6], q[3:6]]
        self.out[OUT_OMEGA] = self.r0.T @ dq[0:3]

    def _ripple_velocity(self, q: np.ndarray, dq: np.ndarray, passes: int = 3) -> np.ndarray:
        """Body velocity offset [ω, v] (world) that makes the first wingbeat's mean body
        velocity the initial one.

        Started from rest, the body's velocity over a wingbeat is its periodic ripple minus
        the ripple's value at the start phase: a constant offset (≈ −12 rad/s in pitch for
        the default fly). Starting with the ripple's velocity at that phase removes it; it
        is found by flying one wingbeat open loop and subtracting its mean velocity error,
        `passes` times (the aerodynamic damping makes the map slightly state dependent).
        """
        n = max(1, round(1.0 / (self.f0 * self.dt)))
        offset = np.zeros(6)
        # The ripple of the wingbeat alone: no torque pulses and still air while trimming.
        pulses, wind = self.pulse_table, self.wind_table
        self.pulse_table = compile_pulses([])
        self.wind_table = type(self.scenario.wind)().compile()
        try:
            for _ in range(passes):
                start = dq.copy()
                start[0:6] += offset
                self._set_start(q, start)
                total = np.zeros(6)
                for _ in range(n):
                    self.step(1)
                    total += self.skel.getVelocities()[0:6]
                offset -= total / n - dq[0:6]
        except Divergence:
            return np.zeros(6)  # a fly that cannot fly one wingbeat starts at rest and
            # diverges in the run itself, where it is reported
        finally:
            self.pulse_table, self.wind_table = pulses, wind
        if not np.all(np.isfinite(offset)):
            return np.zeros(6)
        return offset

    def _desired_rotation(self, phase: float, k: int) -> np.ndarray:
        b = self.baseline
        angles, _, tilt = deformed_angles(
            b.coeffs, b.stroke_mean, b.stroke_amplitude, phase, self.modes, self.sides[k]
        )
        return wing_rotation(
            angles[0], angles[1], angles[2], self.stroke_plane_angle + tilt, self.sides[k]
        )

    def _prescribed(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Body free-joint (positions, velocities) of the prescribed motion (or the
        trajectory) at time t."""
        m = self.scenario.body_motion
        if m.kind == "trajectory":
            row = self.trajectory.at_step(round(t / self.dt), self.dt)
            return row[0:6].copy(), row[6:12].copy()
        w_b = np.array([m.roll_rate, -m.pitch_rate, m.yaw_rate])
        r = self.r0 @ exp_so3(w_b * t)
        v = np.array(m.velocity, dtype=float)
        return np.r_[log_so3(r), self.p0 + v * t], np.r_[r @ w_b, v]

    def set_modes(self, commands: ModeCommands) -> ModeCommands:
        """Apply deformation-mode commands, clamped to the limits; returns what was applied."""
        applied = commands.clamped(self.limits)
        self.modes[:] = applied.as_array()  # in place: a view of the kernel's state
        return applied

    # --- stepping ----------------------------------------------------------------
    def sample_body_rates(self, period: int) -> None:
        """From now on, keep a row [t (s), ω body FLU (rad/s), wing phase (cycles), wing
        frequency (Hz)] after every `period`-th step (0: stop): the inputs of a block
        sampled at that rate, taken in the kernel so that sampling costs no Python per
        sample. ω is the body angular velocity the step's aerodynamics used (`OUT_OMEGA`);
        `body_rate_samples` hands the rows over."""
        self.params[S_SAMPLE_PERIOD] = period
        self.state_vector[ST_SAMPLES] = 0

    @property
    def sample_period(self) -> int:
        """Steps between the rows `sample_body_rates` keeps (0: none kept)."""
        return int(self.params[S_SAMPLE_PERIOD])

    def body_rate_samples(self) -> np.ndarray:
        """The rows kept since the last call, oldest first (a view, valid until the next
        `step`), and forget them."""
        n = int(self.state_vector[ST_SAMPLES])
        self.state_vector[ST_SAMPLES] = 0
        return self._samples[:n]

    def step(self, n: int = 1) -> None:
        """Advance n physics steps with the current mode commands."""
        period = int(self.params[S_SAMPLE_PERIOD])
        if period:  # room for the rows these steps keep
            need = int(self.state_vector[ST_SAMPLES]) + n // period + 1
            if need > self._samples.shape[0]:
                grown = np.zeros((max(need, 2 * self._samples.shape[0]), 6))
                grown[:self._samples.shape[0]] = self._samples
                self._samples = grown
        skel, world = self.skel, self.world
        params, state, wind, pulses, samples = (self.params, self.state_vector,
                                                self.wind_table, self.pulse_table,
                                                self._samples)
        cmd, dt = self.cmd, self.dt
        constrained = self.scenario.body_motion.kind != "free"
        kernel, get_q, get_dq = plant_kernel, skel.getPositions, skel.getVelocities
        set_cmd, world_step = skel.setCommands, world.step
        steps = self.steps
        for _ in range(n):
            q = get_q()
            dq = get_dq()
            if kernel(q, dq, steps, params, state, wind, pulses, samples):
                self.steps, self.t = steps, steps * dt
                raise Divergence(self._divergence_message(q, dq))
            set_cmd(cmd)
            world_step()
            steps += 1
            if constrained:
                self.t = steps * dt
                self._hold_body()
        self.steps, self.t = steps, steps * dt

    def _hold_body(self) -> None:
        q = self.skel.getPositions()
        dq = self.skel.getVelocities()
        if self.scenario.body_motion.kind == "fixed":
            q[0:3] = log_so3(self.r0)
            q[3:6] = self.p0
            dq[0:6] = 0.0
        else:
            q[0:6], dq[0:6] = self._prescribed(self.t)
        self.skel.setPositions(q)
        self.skel.setVelocities(dq)

    def _divergence_message(self, q: np.ndarray, dq: np.ndarray) -> str:
        bad = [i for i in range(len(q)) if not (np.isfinite(q[i]) and np.isfinite(dq[i]))]
        names = [self.skel.getDof(i).getName() for i in bad]
        what = (f"non-finite state in {names}" if names else
                "non-finite aerodynamic wrench or wing command")
        return (f"simulation diverged at t = {self.t:.6f} s (step {self.steps}): {what}; "
                f"last aerodynamic force {self.out[OUT_FORCE]} N")

    # --- observation -----------------------------------------------------------------
    @property
    def phase(self) -> float:
        """Wingbeat phase (cycles, continuous)."""
        return float(self.clock[0])

    @property
    def frequency(self) -> float:
        """Current wingbeat frequency (Hz)."""
        return self.f0 + float(self.modes[3])

    def smoothed(self) -> np.ndarray:
        """Low-passed [ω_body (FLU, rad/s), v (world, m/s), p (world, m)] (OUT_SMOOTH)."""
        return self.out[OUT_SMOOTH].copy()

    def body_rotation(self) -> np.ndarray:
        return exp_so3(self.skel.getPositions()[0:3])

    def state(self) -> dict[str, float]:
        """Named state of the body (docs/conventions.md) and the last aerodynamic wrench."""
        return dict(zip(STATE_NAMES, self.state_values(), strict=True))

    def state_values(self) -> list[float]:
        """The values of `state`, in `STATE_NAMES` order (for a recorder row)."""
        q = self.skel.getPositions()
        dq = self.skel.getVelocities()
        r = exp_so3(q[0:3])
        roll, pitch, yaw = euler_zyx(r)
        wx, wy, wz = (r.T @ dq[0:3]).tolist()
        tx, ty, tz = (r.T @ self.out[OUT_MOMENT]).tolist()
        return [self.t, *q[3:6].tolist(), *dq[3:6].tolist(), roll, pitch, yaw,
                wx, -wy, wz,  # named_rates
                *self.out[OUT_FORCE].tolist(), tx, -ty, tz, self.phase, self.frequency]

    def wing_rotations(self) -> list[np.ndarray]:
        """Current wing → body rotations (from DART's joint positions)."""
        q = self.skel.getPositions()
        return [exp_so3(q[6 + 3 * k: 9 + 3 * k]) for k in range(len(self.model.wings))]

    def desired_wing_rotations(self) -> list[np.ndarray]:
        """Wing → body rotations that the kinematics prescribe now."""
        return [self._desired_rotation(self.phase, k) for k in range(len(self.model.wings))]
