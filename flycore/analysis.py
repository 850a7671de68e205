"""Post-processing of recordings (wingbeat averages, steady-state figures) and the
linear analysis of the flight loop (`flycore analyse`).

Linear analysis: a wingbeat-averaged linear model of the free fly, from prescribed-motion
runs. The plant is periodic at the wingbeat; over times long against a wingbeat it behaves
as the averaged system (Taylor & Thomas 2003, J. Exp. Biol. 206:4485; Sun 2014, Rev.
Mod. Phys. 86:615 — the standard route to insect flight stability). Each stability
derivative here is a central difference of the cycle-averaged generalised force on the
body, measured with the body held on a prescribed motion (``body_motion: prescribed``:
constant body rates and world velocity) or at a perturbed attitude, with the wings on
their kinematics plus a perturbed mode command.

State (12, small perturbations about the reference hover at the scenario's body angle,
heading 0): world velocity ``vx, vy, vz`` (m/s); named body rates ``roll_rate,
pitch_rate, yaw_rate`` (rad/s, docs/conventions.md); attitude ``roll, pitch, yaw`` (rad,
the named body-frame rotation vector from the reference, so its rate is the named
rates); position ``x, y, z`` (m). Inputs: the five mode commands (ModeCommands order,
rad and Hz).

The equations of motion are DART's for the free joint, ``M ν̇ = τ_aero + W`` with
``ν = [ω_world, v_world]`` and W the whole fly's weight; ``M`` (body and wings) is averaged
over a wingbeat (it changes with the wings' positions), τ_aero over whole wingbeats. The
wings' inertial reaction on a held body averages to the change of their momentum over
a wingbeat, zero; its dependence on the body's motion (gyroscopic terms of ~1 % of the
mass) is left out.
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from flycore.kinematics import MODE_NAMES, ModeCommands
from flycore.plant import OUT_OMEGA, FlyModel, Plant
from flycore.rotations import euler_zyx, exp_so3, rotation_from_euler
from flycore.scenario import Scenario


def wingbeat_average(t: np.ndarray, values: np.ndarray, frequency: float) -> np.ndarray:
    """Centred moving average of `values` over one wingbeat (1/frequency s).

    Removes the wingbeat's ripple (paper Figs. 10–12: "high frequency oscillations are
    due to the periodic forces produced by the fly's wings"). Ends use the samples
    available.
    """
    t = np.asarray(t, dtype=float)
    values = np.asarray(values, dtype=float)
    dt = float(np.median(np.diff(t)))
    n = max(1, int(round(1.0 / (frequency * dt))))
    kernel = np.ones(n)
    total = np.convolve(values, kernel, mode="same")
    count = np.convolve(np.ones_like(values), kernel, mode="same")
    return total / count


def settled_mean(t: np.ndarray, values: np.ndarray, last: float) -> float:
    """Mean of `values` over the final `last` seconds."""
    t = np.asarray(t)
    return float(np.mean(np.asarray(values)[t >= t[-1] - last]))


# --------------------------------------------------------------- linear model

STATE_NAMES = ("vx", "vy", "vz", "roll_rate", "pitch_rate", "yaw_rate",
               "roll", "pitch", "yaw", "x", "y", "z")
VEL, RATE, ATT, POS = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)
NAMED = np.diag([1.0, -1.0, 1.0])  # named (roll, pitch nose-up, yaw) ↔ FLU body axes

# Central-difference steps: small against the flight envelope, large against the
# wingbeat-average's round-off (forces ~1e-8 N averaged over 400 steps).
STEP_VELOCITY = 0.02  # m/s
STEP_RATE = 1.0  # rad/s
STEP_ANGLE = math.radians(2.0)  # rad
STEP_MODES = (math.radians(2.0), math.radians(2.0), math.radians(2.0), 2.0, math.radians(2.0))


@dataclass
class LinearPlant:
    """ẋ = A x + B u about the reference (x: STATE_NAMES, u: MODE_NAMES).

    Attributes
    ----------
    A : (12, 12), B : (12, 5) state-space matrices (SI, rad)
    trim : (5,) mode commands of the reference (0: the baseline kinematics)
    residual : (6,) [named angular accel (rad/s²), linear accel (m/s²)] at the reference
        with `trim` applied: what the trim leaves unbalanced
    derivatives : named dimensional derivatives, e.g. ``("pitch_accel", "vx")`` in
        (rad/s²) per (m/s): the rows of A and B written out
    mass, inertia : total mass (kg) and the wingbeat-mean 6×6 generalised mass matrix
    """

    A: np.ndarray
    B: np.ndarray
    trim: np.ndarray
    residual: np.ndarray
    mass: float
    inertia: np.ndarray
    body_angle: float
    frequency: float
    derivatives: dict = field(default_factory=dict)
    forward_speed: float = 0.0  # m/s along the heading at the reference
    # (3, 14) haltere_feedthrough: the body ripple the Coriolis estimators rectify, per
    # unit of STATE_NAMES[:9] and of the modes; None = not measured (estimator exact).
    feedthrough: np.ndarray | None = None

    def heading_row(self) -> np.ndarray:
        """(3,) ∂heading/∂(roll, pitch, yaw attitude states): the change of the ZYX yaw
        angle (the heading the controller's velocities are resolved in) per rad of
        body-frame rotation from the reference. A rotation about the dorsal axis of a
        body pitched up by β turns the heading by 1/cos β as much (its long axis swings
        sideways by the whole angle, its horizontal projection is cos β long)."""
        r0 = rotation_from_euler(0.0, self.body_angle, 0.0)
        row = np.empty(3)
        for i in range(3):
            e = np.zeros(3)
            e[i] = 1e-6
            row[i] = (euler_zyx(r0 @ exp_so3(NAMED @ e))[2]
                      - euler_zyx(r0 @ exp_so3(NAMED @ -e))[2]) / 2e-6
        return row

    def modes(self, rows: list[str] | None = None) -> np.ndarray:
        """Eigenvalues (1/s) of A, or of the sub-block on the named states."""
        if rows is None:
            return np.linalg.eigvals(self.A)
        idx = [STATE_NAMES.index(r) for r in rows]
        return np.linalg.eigvals(self.A[np.ix_(idx, idx)])


class _Probe:
    """Cycle-averaged generalised force on the held body, for one reference scenario."""

    def __init__(self, scenario: Scenario, settle_beats: int = 1, beats: int = 2,
                 reference_velocity=(0.0, 0.0, 0.0)):
        self.v_ref = np.asarray(reference_velocity, dtype=float)  # m/s, world
        self.base = scenario.model_copy(deep=True)
        self.base.controller = None
        self.base.wind = type(scenario.wind)()
        if hasattr(self.base, "perturbations"):
            self.base.perturbations = []  # external torques would enter the measured wrench
        self.base.initial.start = "rest"
        self.model = FlyModel.build(self.base)
        self.f0 = scenario.kinematics.frequency
        self.n_settle = round(settle_beats / (self.f0 * scenario.dt))
        self.n_avg = round(beats / (self.f0 * scenario.dt))
        ini = scenario.initial
        self.r0 = rotation_from_euler(math.radians(ini.roll_deg),
                                      math.radians(ini.body_angle_deg), 0.0)
        # Mean time of the averaging window after the start (s): a prescribed rate turns
        # the attitude by rate × t_mid on average over it.
        self.t_mid = (self.n_settle + 0.5 * (self.n_avg + 1)) * scenario.dt
        self.mass_matrix = None
        self.weight = self.model.total_mass * scenario.gravity

    def wrench(self, velocity=(0.0, 0.0, 0.0), rates=(0.0, 0.0, 0.0), attitude=(0.0, 0.0, 0.0),
               modes=None) -> np.ndarray:
        """Mean generalised force [moment (world, about the body COM), force (world)]
        (N·m, N) over whole wingbeats, the body held on the given motion."""
        sc = self.base.model_copy(deep=True)
        r = self.r0 @ exp_so3(NAMED @ np.asarray(attitude, dtype=float))
        roll, pitch, yaw = euler_zyx(r)
        sc.initial.roll_deg, sc.initial.body_angle_deg = math.degrees(roll), math.degrees(pitch)
        sc.initial.heading_deg = math.degrees(yaw)
        sc.initial.velocity = tuple(float(v) for v in self.v_ref + np.asarray(velocity))
        sc.body_motion.kind = "prescribed"
        sc.body_motion.roll_rate, sc.body_motion.pitch_rate, sc.body_motion.yaw_rate = (
            float(x) for x in rates)
        sc.body_motion.velocity = sc.initial.velocity
        plant = Plant(sc, model=self.model)
        plant.set_modes(_commands(np.zeros(5) if modes is None else modes))
        plant.step(self.n_settle)
        total = np.zeros(6)
        mm = np.zeros((6, 6))
        skel = plant.skel
        for i in range(self.n_avg):
            plant.step(1)
            total += plant.cmd[0:6]  # the aerodynamic generalised force of that step
            if self.mass_matrix is None and i % 5 == 0:
                mm += skel.getMassMatrix()[0:6, 0:6]
        if self.mass_matrix is None:
            self.mass_matrix = mm / len(range(0, self.n_avg, 5))
        # Gravity on the whole fly (the wings' share of its moment, ~1 % of the mass at
        # ~1 mm, is left out); the wings' inertial reaction averages to the rate of
        # change of their momentum, zero over whole wingbeats of a held body.
        weight = np.zeros(6)
        weight[5] = -self.weight
        return total / self.n_avg + weight


def _commands(modes) -> ModeCommands:
    return ModeCommands(*[float(m) for m in modes])


def linearize(scenario: Scenario, trim: bool = True, forward_speed: float = 0.0
              ) -> LinearPlant:
    """The wingbeat-averaged linear model of the free fly about hover, or about steady
    forward flight (module docstring).

    Parameters
    ----------
    scenario : its fly, kinematics, aerodynamics, dt and initial body angle are used
        (controller, wind and the rest are ignored)
    trim : first find the pitch-mode and amplitude commands (⟨φ⟩, Δφ) that zero the
        mean pitch moment and vertical force at the body angle (two Newton steps),
        and linearise there
    forward_speed : m/s along the heading; with ``trim`` the body angle is trimmed too,
        until the mean forward force vanishes (a nose-up tilt θ turns the force back by
        g·θ; the result's ``body_angle`` is the trimmed one)

    Returns
    -------
    LinearPlant
    """
    scenario = scenario.model_copy(deep=True)
    g = scenario.gravity
    for _ in range(6 if trim and forward_speed else 1):
        probe = _Probe(scenario, reference_velocity=(forward_speed, 0.0, 0.0))
        r0 = probe.r0
        probe.wrench()  # fills the mean mass matrix
        mm = probe.mass_matrix
        # ν = [ω_w; v_w] = T [named rates; v], so ẋ_dyn = (M T)⁻¹ W.
        t_map = np.zeros((6, 6))
        t_map[0:3, 0:3] = r0 @ NAMED
        t_map[3:6, 3:6] = np.eye(3)
        solve = np.linalg.inv(mm @ t_map)

        def accel(probe=probe, solve=solve, **kw) -> np.ndarray:  # [named ang., linear]
            return solve @ probe.wrench(**kw)

        def mode_column(k: int, base: np.ndarray, accel=accel) -> np.ndarray:
            du = np.zeros(5)
            du[k] = STEP_MODES[k]
            return (accel(modes=base + du) - accel(modes=base - du)) / (2 * STEP_MODES[k])

        u0 = np.zeros(5)
        if trim:
            for _ in range(2):
                r = accel(modes=u0)
                b_sm, b_amp = mode_column(0, u0), mode_column(4, u0)
                jac = np.array([[b_sm[1], b_amp[1]], [b_sm[5], b_amp[5]]])
                d = np.linalg.solve(jac, -np.array([r[1], r[5]]))
                u0[0] += d[0]
                u0[4] += d[1]
        if not (trim and forward_speed):
            break
        tilt = accel(modes=u0)[3] / g  # rad nose-up that cancels the forward accel
        if abs(tilt) < 1e-4:
            break
        scenario.initial.body_angle_deg += math.degrees(tilt)
    b_cols = {}
    residual = accel(modes=u0)
    for k in range(5):
        b_cols[k] = mode_column(k, u0)

    a_mat = np.zeros((12, 12))
    b_mat = np.zeros((12, 5))
    a_mat[ATT, RATE] = np.eye(3)
    a_mat[POS, VEL] = np.eye(3)
    att_cols = {}
    for i in range(3):
        e = np.zeros(3)
        e[i] = STEP_ANGLE
        att_cols[i] = (accel(attitude=e, modes=u0) - accel(attitude=-e, modes=u0)) / (
            2 * STEP_ANGLE)
    for i in range(3):
        e = np.zeros(3)
        e[i] = STEP_VELOCITY
        col = (accel(velocity=e, modes=u0) - accel(velocity=-e, modes=u0)) / (2 * STEP_VELOCITY)
        a_mat[[3, 4, 5, 0, 1, 2], i] = col  # rows: accel order is [rates, velocities]
    for i in range(3):
        e = np.zeros(3)
        e[i] = STEP_RATE
        col = (accel(rates=e, modes=u0) - accel(rates=-e, modes=u0)) / (2 * STEP_RATE)
        col = col - att_cols[i] * probe.t_mid  # the attitude the rate turned meanwhile
        a_mat[[3, 4, 5, 0, 1, 2], 3 + i] = col
    for i in range(3):
        a_mat[[3, 4, 5, 0, 1, 2], 6 + i] = att_cols[i]
    for k in range(5):
        b_mat[[3, 4, 5, 0, 1, 2], k] = b_cols[k]
    a_mat[:6] = turn_invariant(a_mat[:6], math.radians(scenario.initial.body_angle_deg),
                               forward_speed)
    lp = LinearPlant(a_mat, b_mat, u0, residual,
                     float(probe.model.total_mass), mm,
                     math.radians(scenario.initial.body_angle_deg), probe.f0,
                     forward_speed=float(forward_speed))
    for i, row in enumerate(STATE_NAMES[:6]):
        for j, col_name in enumerate(STATE_NAMES[:9]):
            lp.derivatives[(f"d{row}/dt", col_name)] = float(a_mat[i, j])
        for k, mode in enumerate(MODE_NAMES):
            lp.derivatives[(f"d{row}/dt", mode)] = float(b_mat[i, k])
    return lp


def turn_invariant(m: np.ndarray, body_angle: float, forward_speed: float) -> np.ndarray:
    """``m`` (rows: accelerations or estimate errors; columns STATE_NAMES[:9] first) made
    exactly invariant under a turn about the vertical, as the still-air plant is: a turn
    by δ at a fixed world velocity is, in the turned heading, a sideslip of −Uδ, so the
    attitude columns times the turn's attitude h must equal −U times the v_y column.
    The finite differences break this by a few per cent (∂a_y/∂roll and ∂a_y/∂yaw
    differ by 0.17 m/s² per rad hovering), which gives the model a slow heading mode of
    its own (+0.001 to +0.01 /s with a banking lateral loop); the smallest change of the
    attitude columns that restores it is taken."""
    h = NAMED @ (rotation_from_euler(0.0, body_angle, 0.0).T @ np.array([0.0, 0.0, 1.0]))
    m = np.array(m, dtype=float)
    residual = m[:, ATT] @ h + forward_speed * m[:, 1]
    m[:, ATT] -= np.outer(residual, h) / (h @ h)
    return m


# --------------------------------------------------------------- the closed loop


@dataclass
class ClosedLoop:
    """The linear closed loop of a scenario's controller around a LinearPlant.

    Attributes
    ----------
    A : (n, n) closed-loop matrix; names : its n state names
    eigenvalues : (n,) 1/s
    """

    A: np.ndarray
    names: list[str]
    eigenvalues: np.ndarray

    def damping(self, floor: float = 1e-6) -> np.ndarray:
        """Damping ratio ζ = −Re λ / |λ| of each mode with |λ| > floor (1/s)."""
        lam = self.eigenvalues[np.abs(self.eigenvalues) > floor]
        return -lam.real / np.abs(lam)


def _filter_ss(num, den) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    from scipy import signal

    a, b, c, d = signal.tf2ss(num, den)
    return a, b[:, 0], c[0], float(d[0, 0])


class _Loop:
    """The controller of flycore.control as linear code on a state vector (SI)."""

    def __init__(self, lp: LinearPlant, scenario: Scenario):
        cfg = scenario.controller
        if cfg is None:
            raise ValueError("the scenario has no controller to analyse")
        # A gain schedule is analysed frozen at the model's speed (the gains it flies
        # with there), as gain-scheduled loops are.
        cfg = cfg.at_speed(lp.forward_speed)
        if cfg.tunnel.enabled or cfg.sensing.velocity != "ideal":
            raise ValueError("visual estimates (tunnel, velocity: visual) are not modelled "
                             "by the linear analysis")
        self.lp, self.cfg = lp, cfg
        names = list(STATE_NAMES)
        self.tau = cfg.sensing.time_constant
        hal = scenario.halteres
        # The Coriolis estimators' response to the wing commands' ripple, where measured.
        self.feedthrough = np.zeros((3, 14))
        if cfg.sensing.rates == "halteres" and not hal.ideal and lp.feedthrough is not None:
            self.feedthrough = np.asarray(lp.feedthrough, dtype=float)
        if cfg.sensing.rates == "halteres" and not (hal.ideal and not hal.ideal_filter):
            self.rate_filter = _filter_ss(*hal.response_tf())  # as flycore.halteres
        elif cfg.sensing.rates == "wingbeat":  # no filter: the wingbeat's net rotation
            self.rate_filter = (np.zeros((0, 0)), np.zeros(0), np.zeros(0), 1.0)
        else:
            self.rate_filter = _filter_ss([1.0], [self.tau, 1.0])  # Plant.smoothed
        nf = self.rate_filter[0].shape[0]
        self.i_rate = len(names)
        names += [f"{a}_filter{k}" for a in ("roll", "pitch", "yaw") for k in range(nf)]
        self.nf = nf
        self.i_vel = len(names)
        names += ["vx_est", "vy_est", "vz_est", "z_est"]
        # sensing.translation_window: the one-window boxcar as a delay of half the window,
        # first-order Padé (1 − hs)/(1 + hs), h = window/4, on each translational estimate.
        self.window = cfg.sensing.translation_window
        self.i_win = len(names)
        if self.window > 0:
            names += ["vx_win", "vy_win", "vz_win", "z_win"]
        # sensing.rate_window (or the wingbeat of rates: wingbeat): the same delay on
        # each rate estimate.
        self.rate_window = (1.0 / scenario.kinematics.frequency
                            if cfg.sensing.rates == "wingbeat" else cfg.sensing.rate_window)
        self.i_rwin = len(names)
        if self.rate_window > 0:
            names += ["roll_rate_win", "pitch_rate_win", "yaw_rate_win"]
        # sensing.sideslip_*: the lateral-velocity estimate through the rate estimates'
        # response filter.
        self.slip = (cfg.sensing.sideslip_roll, cfg.sensing.sideslip_yaw)
        # angular_rate.latency: a first-order Padé delay (1 − hs)/(1 + hs), h = L/2, on
        # each rate estimate after its window.
        self.latency = cfg.angular_rate.latency
        self.i_lat = len(names)
        if self.latency > 0:
            names += ["roll_rate_lat", "pitch_rate_lat", "yaw_rate_lat"]
        self.i_slip = len(names)
        self.slip_filter = _filter_ss(*hal.response_tf())
        if any(self.slip):
            names += [f"slip_filter{k}" for k in range(self.slip_filter[0].shape[0])]
        self.slip_in = 0.0  # its input at the last commands() call
        # angular_rate.derivative_*: the rate estimates through 1/(τ_d s + 1); the
        # derivative term is −(ω̂ − z)/τ_d = −s ω̂/(τ_d s + 1).
        r = cfg.angular_rate
        self.lead = np.array([r.derivative_roll, r.derivative_pitch, r.derivative_yaw])
        self.tau_d = r.derivative_time_constant
        self.i_lead = len(names)
        if self.lead.any():
            names += ["roll_rate_lead", "pitch_rate_lead", "yaw_rate_lead"]
        self.lead_in = np.zeros(3)  # the rate estimates at the last commands() call
        self.i_int = len(names)
        names += ["int_pitch", "int_yaw", "int_roll", "int_forward", "int_lateral",
                  "int_vertical", "int_altitude"]
        self.names = names
        self.n = len(names)
        self.rate_bias = np.zeros(3)  # constant error of the (roll, pitch, yaw) estimates
        self.rate_setpoint = np.zeros(3)  # scheduled (roll, pitch, yaw) rate set-points
        # the same through angular_rate.command_filter: into the derivative term too
        self.filtered_setpoint = np.zeros(3)
        self.speed, self.heading = lp.forward_speed, lp.heading_row()

    def rates_filtered(self, x: np.ndarray) -> np.ndarray:
        """The rate estimates out of their filter, before any window."""
        a, b, c, d = self.rate_filter
        out = np.empty(3)
        for k in range(3):
            s = x[self.i_rate + k * self.nf: self.i_rate + (k + 1) * self.nf]
            out[k] = c @ s + d * x[3 + k]
        return out

    def rates_windowed(self, x: np.ndarray) -> np.ndarray:
        out = self.rates_filtered(x)
        if self.rate_window > 0:
            out = 2.0 * x[self.i_rwin: self.i_rwin + 3] - out
        return out

    def rates_est(self, x: np.ndarray) -> np.ndarray:
        out = self.rates_windowed(x)
        if self.latency > 0:
            out = 2.0 * x[self.i_lat: self.i_lat + 3] - out
        return out + self.rate_bias

    def translational(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(vx, vy, vz, z) estimates before any window, and their rates: the world
        velocity low-passed (Plant.smoothed), resolved in the current heading. About
        forward flight at U the heading-frame lateral velocity is v_y − U ψ_h (ψ_h the
        heading change): a turn makes the forward speed look like sideslip."""
        lp_est = x[self.i_vel: self.i_vel + 4].copy()  # low-passed vx, vy, vz, z
        lp_dot = (x[[0, 1, 2, 11]] - lp_est) / self.tau
        if self.speed:
            lp_est[1] -= self.speed * (self.heading @ x[ATT])
            lp_dot[1] -= self.speed * (self.heading @ x[RATE])
        return lp_est, lp_dot

    def commands(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(modes (5,), integrand (7,)) at state x."""
        c = self.cfg
        est_rates = self.rates_est(x)
        lp_est, lp_dot = self.translational(x)
        if self.window > 0:
            h = self.window / 4.0
            xi = x[self.i_win: self.i_win + 4]
            est4 = 2.0 * xi - lp_est
            dot4 = 2.0 * (lp_est - xi) / h - lp_dot
        else:
            est4, dot4 = lp_est, lp_dot
        v_est, z_est, v_dot, z_dot = est4[:3], est4[3], dot4[:3], dot4[3]
        if any(self.slip):
            a, b, c_, d = self.slip_filter
            xs = x[self.i_slip: self.i_slip + a.shape[0]]
            self.slip_in = v_est[1]
            v_slip = c_ @ xs + d * v_est[1]
            est_rates = est_rates - np.array([self.slip[0], 0.0, self.slip[1]]) * v_slip
        lead = np.zeros(3)  # −dω̂/dt through the low-pass (roll, pitch, yaw)
        if self.lead.any():
            self.lead_in = est_rates - self.filtered_setpoint
            lead = -(self.lead_in - x[self.i_lead: self.i_lead + 3]) / self.tau_d
        integ = x[self.i_int: self.i_int + 7]
        sp = dict(zip(RATE_AXES, self.rate_setpoint + self.filtered_setpoint, strict=True))
        rates_int = np.zeros(7)
        for k, (block, default, comp) in enumerate(
                ((c.forward_velocity, "pitch", 0), (c.lateral_velocity, "yaw", 1))):
            if block.enabled:
                e = -v_est[comp]
                out = (block.gain_p * e + block.gain_d * (-v_dot[comp])
                       + block.gain_i * integ[3 + k])
                for axis, weight in block.rate_axes(default).items():
                    sp[axis] += weight * out  # adds to the scheduled set-point
                rates_int[3 + k] = e
        r = c.angular_rate
        modes = np.zeros(5)
        if r.enabled:
            e = np.array([sp["pitch"] - est_rates[1], sp["yaw"] - est_rates[2],
                          sp["roll"] - est_rates[0]])
            rates_int[0:3] = e
            if r.pitch_integral == "attitude":  # ∫ω* − θ: the true rate, not the estimate
                rates_int[0] = sp["pitch"] - x[4]
            modes[0] = (r.gain_pitch * e[0] + r.integral_pitch * integ[0]
                        + r.derivative_pitch * lead[1])
            yaw = r.gain_yaw * e[1] + r.integral_yaw * integ[1] + r.derivative_yaw * lead[2]
            roll = (r.gain_roll * e[2] + r.integral_roll * integ[2]
                    + r.derivative_roll * lead[0])
            (m11, m12), (m21, m22) = r.mixing
            modes[1] = m11 * yaw + m12 * roll
            modes[2] = m21 * yaw + m22 * roll
        for k, (block, err, d) in enumerate(
                ((c.vertical_velocity, -v_est[2], -v_dot[2]), (c.altitude, -z_est, -z_dot))):
            if block.enabled:
                i = integ[5 + k]
                modes[3] += (block.gain_frequency_p * err + block.gain_frequency_i * i
                             + block.gain_frequency_d * d)
                modes[4] += (block.gain_amplitude_p * err + block.gain_amplitude_i * i
                             + block.gain_amplitude_d * d)
                rates_int[5 + k] = err
        return modes, rates_int

    def derivative(self, x: np.ndarray, u_override: tuple[int, float] | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
        """(ẋ, modes): the linear closed-loop derivative; with ``u_override = (k, v)``
        mode k is v instead of the controller's command (a loop broken at the plant)."""
        modes, integrand = self.commands(x)
        u = modes.copy()
        if u_override is not None:
            u[u_override[0]] = u_override[1]
        dx = np.zeros(self.n)
        dx[:12] = self.lp.A @ x[:12] + self.lp.B @ u
        a, b, _, _ = self.rate_filter
        # What the estimators put into the filter: the rates and what they rectify.
        sensed = x[3:6] + self.feedthrough @ np.r_[x[:9], u]
        for k in range(3):
            sl = slice(self.i_rate + k * self.nf, self.i_rate + (k + 1) * self.nf)
            dx[sl] = a @ x[sl] + b * sensed[k]
        v_est = x[self.i_vel: self.i_vel + 3]
        dx[self.i_vel: self.i_vel + 3] = (x[VEL] - v_est) / self.tau
        dx[self.i_vel + 3] = (x[11] - x[self.i_vel + 3]) / self.tau
        if self.window > 0:
            xi = x[self.i_win: self.i_win + 4]
            dx[self.i_win: self.i_win + 4] = (self.translational(x)[0] - xi) / (
                self.window / 4.0)
        if self.rate_window > 0:
            xi = x[self.i_rwin: self.i_rwin + 3]
            dx[self.i_rwin: self.i_rwin + 3] = (self.rates_filtered(x) - xi) / (
                self.rate_window / 4.0)
        if self.latency > 0:
            xi = x[self.i_lat: self.i_lat + 3]
            dx[self.i_lat: self.i_lat + 3] = (self.rates_windowed(x) - xi) / (
                self.latency / 2.0)
        if any(self.slip):
            a, b, _, _ = self.slip_filter
            sl = slice(self.i_slip, self.i_slip + a.shape[0])
            dx[sl] = a @ x[sl] + b * self.slip_in
        if self.lead.any():
            sl = slice(self.i_lead, self.i_lead + 3)
            dx[sl] = (self.lead_in - x[sl]) / self.tau_d
        dx[self.i_int: self.i_int + 7] = integrand
        return dx, modes


def closed_loop(lp: LinearPlant, scenario: Scenario) -> ClosedLoop:
    """Closed-loop matrix and modes of the scenario's controller on the linear plant.

    Modelled: the rate estimates (ideal: Plant.smoothed's first-order low-pass; halteres:
    the response filter, G(s) normalised or first order — the Coriolis estimator itself
    is taken as exact), the ideal velocity and altitude estimates (first-order low-pass),
    and the laws of flycore.control (P/PI rate laws and mixing, Eq. 32 with its optional
    integral, Eqs. 33–36). Not modelled: the 1 kHz sampling, the clamps, vision.
    """
    loop = _Loop(lp, scenario)
    eye = np.eye(loop.n)
    a = np.column_stack([loop.derivative(eye[i])[0] for i in range(loop.n)])
    return ClosedLoop(a, loop.names, np.linalg.eigvals(a))


def bias_drift(lp: LinearPlant, scenario: Scenario, bias: tuple[float, float, float],
               duration: float = 2.0) -> float:
    """Largest distance (m) from the start over ``duration`` (s) of the linear closed loop
    whose rate estimates carry the constant error ``bias`` (roll, pitch, yaw; rad/s) —
    the haltere estimator's wingbeat-ripple bias (docs/control.md). inf if unstable."""
    from scipy.linalg import expm

    loop = _Loop(lp, scenario)
    eye = np.eye(loop.n)
    a = np.column_stack([loop.derivative(eye[i])[0] for i in range(loop.n)])
    if np.max(np.linalg.eigvals(a).real) > 1e-6:
        return math.inf
    loop.rate_bias = np.asarray(bias, dtype=float)
    b = loop.derivative(np.zeros(loop.n))[0]
    h = 0.005
    aug = np.zeros((loop.n + 1, loop.n + 1))
    aug[:loop.n, :loop.n], aug[:loop.n, loop.n] = a * h, b * h
    step = expm(aug)
    x = np.zeros(loop.n + 1)
    x[-1] = 1.0
    worst = 0.0
    for _ in range(round(duration / h)):
        x = step @ x
        worst = max(worst, float(np.linalg.norm(x[POS])))
    return worst


def settling_time(lp: LinearPlant, scenario: Scenario, velocity: str, band: float = 0.1,
                  horizon: float = 3.0) -> float:
    """Time (s) after which a unit step of the ``velocity`` set-point (``vx``, ``vy`` or
    ``vz``) stays within ±``band`` of it on the linear closed loop; inf if it has not
    by ``horizon`` or the loop is unstable.

    In the loop's error coordinates a set-point step is the fly starting at −1 m/s from
    the new set-point with its estimates agreeing (the derivative terms act on the
    estimate, so the step puts no impulse in them)."""
    from scipy.linalg import expm

    loop = _Loop(lp, scenario)
    a = closed_loop(lp, scenario).A
    if np.max(np.linalg.eigvals(a).real) > 1e-6:
        return math.inf
    k = STATE_NAMES.index(velocity)
    x = np.zeros(loop.n)
    x[k] = x[loop.i_vel + k] = -1.0
    if loop.window > 0:
        x[loop.i_win + k] = -1.0
    h = 0.002
    step = expm(a * h)
    last = 0.0
    for i in range(1, round(horizon / h) + 1):
        x = step @ x
        if abs(x[k]) > band:
            last = i * h
    return math.inf if last >= horizon - h else last


RATE_AXES = ("roll", "pitch", "yaw")


def rate_tracking(lp: LinearPlant, scenario: Scenario, frequency: float,
                  axis: str = "pitch") -> complex:
    """Closed-loop response T(jω) of the body rate to a sinusoidal scheduled rate
    set-point (``controller.angular_rate.setpoint_<axis>_rate``) at ``frequency`` (Hz):
    amplitude ratio |T| and phase (T > 0 in phase), including the set-point filter
    (``angular_rate.command_filter``), which is outside the loop; a velocity loop on
    the same axis is closed around it (its output adds to the set-point). 0 where the
    tunnel law replaces the yaw set-point."""
    from flycore.halteres import response_filter

    if axis not in RATE_AXES:
        raise ValueError(f"axis must be one of {RATE_AXES}, not {axis!r}")
    cfg = scenario.controller
    if axis == "yaw" and cfg.tunnel.enabled:
        return 0j  # the scheduled set-point is replaced, flycore.control
    loop = _Loop(lp, scenario)
    eye = np.eye(loop.n)
    a = np.column_stack([loop.derivative(eye[i])[0] for i in range(loop.n)])
    k = RATE_AXES.index(axis)
    # The set-point enters the rate error; the derivative (flycore.control) acts on the
    # estimate, and on the set-point too where the command filter smooths it.
    if cfg.angular_rate.command_filter == "paper":
        loop.filtered_setpoint[k] = 1.0
    else:
        loop.rate_setpoint[k] = 1.0
    b = loop.derivative(np.zeros(loop.n))[0]
    w = 2.0 * math.pi * frequency
    t = complex(np.linalg.solve(1j * w * np.eye(loop.n) - a, b)[3 + k])
    if cfg.angular_rate.command_filter == "paper":
        num, den = response_filter(True)
        t *= complex(np.polyval(num, 1j * w) / np.polyval(den, 1j * w))
    return t


def loop_margins(lp: LinearPlant, scenario: Scenario, mode: int,
                 w: np.ndarray | None = None) -> dict:
    """Gain and phase margins of the loop broken at the plant input of mode ``mode``
    (MODE_NAMES index), the other loops closed.

    Returns a dict: ``gain_margin`` (factor; inf if the phase never crosses −180°),
    ``phase_margin`` (deg; nan if |L| never crosses 1), ``crossover`` (rad/s) and
    ``open_unstable`` (poles of the broken loop in the right half plane: with these the
    margins are the distances to instability along the Nyquist plot only if the
    encirclements are right, which the closed-loop eigenvalues settle).
    """
    loop = _Loop(lp, scenario)
    eye = np.eye(loop.n)
    cols, outs = [], []
    for i in range(loop.n):
        dx, modes = loop.derivative(eye[i], (mode, 0.0))
        cols.append(dx)
        outs.append(modes[mode])
    a = np.column_stack(cols)
    c = np.array(outs)
    dx_u, _ = loop.derivative(np.zeros(loop.n), (mode, 1.0))
    b = dx_u
    if w is None:
        w = np.logspace(-1, 4, 4000)
    ident = np.eye(loop.n)
    # Return ratio L = −(controller output)/(injected input).
    big_l = np.array([-(c @ np.linalg.solve(1j * wi * ident - a, b)) for wi in w])
    mag, ph = np.abs(big_l), np.unwrap(np.angle(big_l))
    out = {"gain_margin": math.inf, "phase_margin": math.nan, "crossover": math.nan,
           "open_unstable": int(np.sum(np.linalg.eigvals(a).real > 1e-9))}
    gms = []
    for i in range(len(w) - 1):
        for k in range(-5, 6):
            target = -math.pi + 2 * math.pi * k
            if (ph[i] - target) * (ph[i + 1] - target) <= 0 and mag[i] > 0:
                gms.append(1.0 / mag[i])
    if gms:
        out["gain_margin"] = float(min(gms, key=lambda g: abs(math.log(g))))
    cross = np.where((mag[:-1] - 1.0) * (mag[1:] - 1.0) <= 0)[0]
    if cross.size:
        i = cross[-1]
        out["crossover"] = float(w[i])
        out["phase_margin"] = float((math.degrees(ph[i]) + 180.0 + 180.0) % 360.0 - 180.0)
    return out


# --------------------------------------------------------------- checks and report

LONGITUDINAL = ("vx", "vz", "pitch_rate", "pitch")
LATERAL = ("vy", "roll_rate", "yaw_rate", "roll", "yaw")


def pitch_mode(lp: LinearPlant) -> complex:
    """The open-loop hovering pitch mode: the longitudinal eigenvalue (1/s) with the
    largest real part (the unstable oscillation of hovering insects; Sun 2014)."""
    lam = lp.modes(list(LONGITUDINAL))
    return complex(max(lam, key=lambda v: (v.real, abs(v.imag))))


# Perturbations of the feedthrough identification: small, since the open-loop body
# diverges (a 0.05 m/s sideslip rolls it at −20 rad/s within 30 ms).
FEED_STEPS = (0.005, 0.005, 0.005, 0.2, 0.2, 0.2) + (math.radians(1.0),) * 3


def uses_coriolis_estimates(scenario: Scenario) -> bool:
    """Whether the scenario's rate loop closes on the Coriolis estimators (Eqs. 22–26),
    so that :func:`haltere_feedthrough` belongs in its linear model."""
    cfg = scenario.controller
    return (cfg is not None and cfg.sensing.rates == "halteres" and scenario.sensors.halteres
            and not scenario.halteres.ideal)


def haltere_feedthrough(scenario: Scenario, lp: LinearPlant, beats: int = 6) -> np.ndarray:
    """(3, 14) the wingbeat-mean error of the Coriolis estimates (Eqs. 22–26, before
    G(s); rows roll, pitch, yaw, rad/s) per unit of the first nine states (velocities,
    rates, attitude: STATE_NAMES[:9]) and of the five mode commands (rad, Hz).

    The estimators weight a wingbeat's samples unequally (the regressors ψ̇ sin ψ,
    ψ̇ cos ψ of Eqs. 23–26), so they rectify part of the body's ripple within the
    wingbeat into their mean. That ripple changes with the state and the commands: a
    steering command, a bank or a sideslip in forward flight makes the two wings'
    forces differ within the stroke and the body roll and yaw at the wingbeat. A held
    body (the derivatives of :func:`linearize`) has no ripple, so this is identified in
    free flight: open-loop runs from the trimmed start at ``lp``'s reference (body angle,
    forward speed, trim), one per ± perturbation of each state (FEED_STEPS) and mode
    (STEP_MODES / 2), and a least-squares fit of each wingbeat's mean estimate error
    (wingbeats 1..beats−1) on that wingbeat's mean state and the command.
    """
    from flycore.halteres import Halteres, stroke_fundamental_phase
    from flycore.rotations import log_so3, named_rates

    sc = scenario.model_copy(deep=True)
    sc.controller, sc.wind = None, type(scenario.wind)()
    if hasattr(sc, "perturbations"):
        sc.perturbations = []
    sc.initial.start, sc.initial.body_angle_deg = "trimmed", math.degrees(lp.body_angle)
    sc.initial.roll_deg = sc.initial.heading_deg = 0.0
    sc.initial.velocity = (lp.forward_speed, 0.0, 0.0)
    sc.body_motion.kind, sc.tethered = "free", False
    hal = sc.halteres.model_copy(update={"ideal": False})
    per_sample = max(1, round(1.0 / (hal.rate * sc.dt)))
    per_beat = round(1.0 / (lp.frequency * sc.dt * per_sample))
    model = FlyModel.build(sc)
    r0 = rotation_from_euler(0.0, lp.body_angle, 0.0)
    v0 = np.array([lp.forward_speed, 0.0, 0.0])

    def run(dx: np.ndarray, du: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        plant = Plant(sc, model=model)
        q, dq = plant.skel.getPositions(), plant.skel.getVelocities()
        r = r0 @ exp_so3(NAMED @ dx[ATT])
        q[0:3] = log_so3(r)
        dq[0:3] += r @ (NAMED @ dx[RATE])
        dq[3:6] += dx[VEL]
        plant.skel.setPositions(q)
        plant.skel.setVelocities(dq)
        plant.out[OUT_OMEGA] = r.T @ dq[0:3]
        halteres = Halteres(hal, stroke_fundamental_phase(
            plant.baseline(np.arange(256) / 256)[0]))
        plant.set_modes(_commands(lp.trim + du))
        err, state = np.zeros((beats, 3)), np.zeros((beats, 14))
        for i in range(beats * per_beat):
            plant.step(per_sample)
            omega = plant.out[OUT_OMEGA]
            halteres.step(plant.t, omega, plant.phase, plant.frequency)
            rates = named_rates(omega)
            err[i // per_beat] += halteres.raw_estimate - rates
            pos, vel = plant.skel.getPositions(), plant.skel.getVelocities()
            att = NAMED @ log_so3(r0.T @ exp_so3(pos[0:3]))
            state[i // per_beat, :9] += np.r_[vel[3:6] - v0, rates, att]
        state[:, 9:] = du
        return err[1:] / per_beat, state[1:] / np.r_[np.full(9, per_beat), np.ones(5)]

    rows, targets = [], []
    for j in range(14):
        for sign in (1.0, -1.0):
            dx, du = np.zeros(12), np.zeros(5)
            if j < 9:
                dx[j] = sign * FEED_STEPS[j]
            else:
                du[j - 9] = sign * 0.5 * STEP_MODES[j - 9]
            err, state = run(dx, du)
            rows.append(state)
            targets.append(err)
    x = np.vstack(rows)
    scale = np.abs(x).max(axis=0)  # columns of similar size for the least squares
    x = np.column_stack([x / scale, np.ones(len(x))])
    coef, *_ = np.linalg.lstsq(x, np.vstack(targets), rcond=None)
    return turn_invariant((coef[:14] / scale[:, None]).T, lp.body_angle, lp.forward_speed)


def open_loop_pitch_rate(scenario: Scenario, trim: np.ndarray, duration: float = 0.2
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Nonlinear free flight with the controller off and the modes at ``trim``, from the
    trimmed start: (t (s), wingbeat-averaged pitch rate (rad/s))."""
    from flycore.simulation import Simulation

    sc = scenario.model_copy(deep=True)
    sc.controller, sc.duration = None, duration
    if hasattr(sc, "perturbations"):
        sc.perturbations = []
    sc.sensors.halteres = sc.sensors.vision = False
    sc.initial.start = "trimmed"
    sc.body_motion.kind, sc.tethered = "free", False
    sim = Simulation(sc)
    sim.plant.set_modes(_commands(trim))
    rec = sim.run()
    t = rec["t"]
    return t, wingbeat_average(t, rec["pitch_rate"], sc.kinematics.frequency)


def fit_growing_oscillation(t: np.ndarray, y: np.ndarray) -> complex:
    """λ = σ + iω (1/s) of the fit ``y ≈ a + b t + e^{σt}(c cos ωt + d sin ωt)``
    (variable projection: least squares in σ, ω, linear in a–d; several starts)."""
    from scipy.optimize import least_squares

    def basis(p):
        e = np.exp(p[0] * t)
        return np.column_stack([np.ones_like(t), t, e * np.cos(p[1] * t), e * np.sin(p[1] * t)])

    def residual(p):
        x = basis(p)
        coef, *_ = np.linalg.lstsq(x, y, rcond=None)
        return x @ coef - y

    fits = [least_squares(residual, [s0, w0]) for s0 in (0.0, 10.0, 20.0)
            for w0 in (15.0, 30.0, 50.0, 80.0)]
    best = min(fits, key=lambda r: r.cost)
    return complex(best.x[0], abs(best.x[1]))


def _fmt(lam: complex) -> str:
    z = -lam.real / abs(lam) if abs(lam) > 1e-9 else math.nan
    return (f"{lam.real:9.2f} {lam.imag:+9.2f}i  |λ| {abs(lam):8.2f}/s  "
            f"f {abs(lam.imag) / (2 * math.pi):6.2f} Hz  ζ {z:6.3f}")


def report(scenario: Scenario, lp: LinearPlant | None = None) -> str:
    """The text `flycore analyse` prints: trim, open-loop modes, the main derivatives,
    and the closed-loop modes and loop margins of the scenario's controller."""
    lp = lp if lp is not None else linearize(scenario)
    about = (f"forward flight at {lp.forward_speed:g} m/s" if lp.forward_speed else "hover")
    scheduled = scenario.controller is not None and scenario.controller.schedule is not None
    lines = [f"scenario {scenario.name}: linear model about {about} at body angle "
             f"{math.degrees(lp.body_angle):.1f}°, {lp.frequency:g} Hz"
             + (f"; the gain schedule's gains at {lp.forward_speed:g} m/s" if scheduled
                else ""),
             "trim: " + ", ".join(f"{n} {v:+.4g}" for n, v in zip(MODE_NAMES, lp.trim,
                                                                  strict=True)),
             "open-loop modes (1/s):"]
    for group, rows in (("longitudinal", LONGITUDINAL), ("lateral", LATERAL)):
        lines.append(f"  {group}:")
        for lam in sorted(lp.modes(list(rows)), key=lambda v: -v.real):
            if abs(lam) > 1e-6:
                lines.append("    " + _fmt(lam))
    pm = pitch_mode(lp)
    lines.append(f"  pitch mode {pm.real:+.2f} ± {abs(pm.imag):.2f}i /s: doubling in "
                 f"{1e3 * math.log(2) / pm.real:.0f} ms" if pm.real > 0 else
                 f"  pitch mode {pm.real:+.2f} ± {abs(pm.imag):.2f}i /s (stable)")
    lines.append("derivatives (per unit state; accelerations in rad/s² and m/s²):")
    for row in ("pitch_rate", "vx", "vz", "roll_rate", "yaw_rate", "vy"):
        i = STATE_NAMES.index(row)
        terms = ", ".join(f"{n} {lp.A[i, j]:+.3g}" for j, n in enumerate(STATE_NAMES[:9])
                          if abs(lp.A[i, j]) > 1e-6 * np.abs(lp.A[i, :9]).max())
        lines.append(f"  d{row}/dt: {terms}")
        lines.append("      modes: " + ", ".join(f"{n} {lp.B[i, k]:+.3g}"
                                                  for k, n in enumerate(MODE_NAMES)))
    if lp.feedthrough is not None:
        k = np.asarray(lp.feedthrough)
        lines.append("Coriolis estimates' rectified ripple (haltere_feedthrough), in the loop: "
                     f"roll {k[0, 1]:+.3g}, yaw {k[2, 1]:+.3g} rad/s per m/s of sideslip; "
                     f"pitch {k[1, 0]:+.3g} per m/s forward")
    if scenario.controller is None:
        lines.append("no controller: closed loop not analysed")
        return "\n".join(lines)
    try:
        cl = closed_loop(lp, scenario)
    except ValueError as err:
        lines.append(f"closed loop not analysed: {err}")
        return "\n".join(lines)
    lam = cl.eigenvalues
    marginal = int(np.sum(np.abs(lam) <= 1e-6))
    live = sorted(lam[np.abs(lam) > 1e-6], key=lambda v: v.real / abs(v), reverse=True)
    zeta = min(-v.real / abs(v) for v in live)
    lines.append(f"closed-loop modes ({len(live)}; {marginal} at λ = 0: positions, heading "
                 f"and unused integrators), least damped first:")
    lines += ["    " + _fmt(v) for v in live[:12] if v.imag >= 0]
    lines.append(f"  minimum damping ratio ζ = {zeta:.3f}"
                 + ("" if zeta >= 0.5 else "  (below the 0.5 target)"))
    sp = scenario.controller.angular_rate.setpoint_pitch_rate
    if getattr(sp, "kind", None) == "sine":
        tr = rate_tracking(lp, scenario, sp.frequency)
        lines.append(f"pitch-rate tracking at {sp.frequency:g} Hz: amplitude ratio "
                     f"{abs(tr):.3f}, phase {math.degrees(cmath.phase(tr)):+.1f}°")
    lines.append("loop margins (broken at the plant input of each mode, the others closed):")
    for k, name in enumerate(MODE_NAMES):
        m = loop_margins(lp, scenario, k)
        if math.isnan(m["crossover"]) and math.isinf(m["gain_margin"]):
            continue
        lines.append(f"  {name}: gain margin {20 * math.log10(m['gain_margin']):+.1f} dB, "
                     f"phase margin {m['phase_margin']:.1f}° at {m['crossover']:.1f} rad/s "
                     f"({m['open_unstable']} unstable poles with this loop open)")
    return "\n".join(lines)


def schedule_report(scenario: Scenario) -> str:
    """`flycore analyse --schedule`: at each speed of ``controller.schedule`` the trimmed
    body angle and the least damping ratio of the closed loop with the gains there."""
    lines = [f"scenario {scenario.name}: gain schedule, the closed loop frozen at each speed",
             "  speed (m/s)  body angle (°)  minimum ζ  least-damped mode"]
    for v in scenario.controller.schedule.speeds:
        lp = linearize(scenario, forward_speed=v)
        if uses_coriolis_estimates(scenario):
            lp.feedthrough = haltere_feedthrough(scenario, lp)
        lam = closed_loop(lp, scenario).eigenvalues
        lam = lam[np.abs(lam) > 1e-6]
        worst = lam[np.argmin(-lam.real / np.abs(lam))]
        zeta = float(-worst.real / abs(worst))
        lines.append(f"  {v:11.2f}  {math.degrees(lp.body_angle):14.1f}  {zeta:9.3f}  "
                     f"{worst.real:+.1f} ± {abs(worst.imag):.1f}i /s"
                     + ("" if zeta >= 0.5 else "  (below the 0.5 target)"))
    return "\n".join(lines)


def _set_gain(scenario: Scenario, key: str, value: float) -> None:
    block, name = key.split(".")
    setattr(getattr(scenario.controller, block), name, float(value))


def damping_cost(lp: LinearPlant, scenario: Scenario, target: float = 0.5) -> float:
    """max over the closed-loop modes (λ ≠ 0) of (Re λ + |Im λ| tan(asin ζ*)) / (|λ| + 1):
    negative exactly when every mode has ζ ≥ ζ* = ``target``; smooth across the right
    half plane, so an optimiser can climb out of it."""
    lam = closed_loop(lp, scenario).eigenvalues
    lam = lam[np.abs(lam) > 1e-6]
    slope = math.tan(math.asin(target))
    return float(np.max((lam.real + np.abs(lam.imag) * slope) / (np.abs(lam) + 1.0)))


def min_damping(lp: LinearPlant, scenario: Scenario) -> float:
    """The smallest damping ratio −Re λ/|λ| of the closed-loop modes (λ ≠ 0)."""
    lam = closed_loop(lp, scenario).eigenvalues
    lam = lam[np.abs(lam) > 1e-6]
    return float(np.min(-lam.real / np.abs(lam)))


def choose_gains(lp: LinearPlant | Sequence[LinearPlant], scenario: Scenario,
                 keys: list[str], target: float = 0.5, starts: int = 6, seed: int = 0,
                 bias: tuple[float, float, float] | None = None, drift_limit: float = 5e-3,
                 bounds: dict[str, tuple[float, float]] | None = None,
                 settle: dict[str, float] | None = None, polish: int = 0
                 ) -> tuple[dict[str, float], float]:
    """Gains (``block.name`` keys of the controller) that maximise the closed-loop
    damping margin (:func:`damping_cost`), each keeping the sign it has in ``scenario``.
    Nelder–Mead on log|gain| from the scenario's gains and ``starts − 1`` random
    restarts (×e^N(0,1)); returns (gains, minimum damping ratio). ``scenario`` is left
    with the best gains. ``lp`` may be several plants (hover and forward flight, say):
    the worst of them counts. With ``bias`` (rad/s, roll/pitch/yaw estimate error) the
    cost also penalises a :func:`bias_drift` on the first plant beyond ``drift_limit``
    (m). ``bounds`` holds |gain| of a key within (low, high): the linear model leaves
    out the wingbeat, and a rate law with almost no proportional term, which it may
    accept, lets the nonlinear fly tumble. ``settle`` maps a velocity (``vx``, ``vy``,
    ``vz``) to the longest :func:`settling_time` (s) of its set-point step on each plant:
    damping alone is maximised by slow loops. ``polish``: up to that many further
    Nelder–Mead runs from the best point, while they improve it (in a dozen dimensions
    the simplex collapses and stops early).
    """
    from scipy.optimize import minimize

    plants = [lp] if isinstance(lp, LinearPlant) else list(lp)
    schedule = scenario.controller.schedule
    if schedule is not None and set(keys) & set(schedule.gains):
        raise ValueError("choose_gains tunes the sections' own gains, which the schedule "
                         "overrides for " + ", ".join(sorted(set(keys) & set(schedule.gains)))
                         + ": set controller.schedule to None first")
    x0 = np.array([getattr(getattr(scenario.controller, k.split(".")[0]), k.split(".")[1])
                   for k in keys], dtype=float)
    if np.any(x0 == 0.0):
        raise ValueError("choose_gains needs a non-zero starting value (its sign) for "
                         + ", ".join(k for k, v in zip(keys, x0, strict=True) if v == 0))
    sign, y0 = np.sign(x0), np.log(np.abs(x0))
    lo = np.array([math.log((bounds or {}).get(k, (1e-11, 0))[0]) for k in keys])
    hi = np.array([math.log(b[1]) if (b := (bounds or {}).get(k)) else 9.0 for k in keys])

    def apply(y):
        for k, s, v in zip(keys, sign, np.clip(y, lo, hi), strict=True):
            _set_gain(scenario, k, s * math.exp(v))

    def cost(y):
        try:
            apply(y)
        except ValueError:  # outside a gain's documented range (pydantic's error)
            return 10.0
        # Outside `bounds` the clipped gains are used, plus a slope back inside.
        c = max(damping_cost(p, scenario, target) for p in plants)
        c += float(np.sum(np.maximum(lo - y, 0.0) + np.maximum(y - hi, 0.0)))
        for v, limit in (settle or {}).items():  # 0.1 s too slow costs as Δζ ≈ 0.1
            for p in plants:
                c += min(1.0, max(0.0, settling_time(p, scenario, v) - limit))
        if bias is not None:  # 1 mm beyond the limit costs as much as Δζ ≈ 0.01
            drift = bias_drift(plants[0], scenario, bias)
            c += 1.0 if math.isinf(drift) else 10.0 * max(0.0, drift - drift_limit)
        return c

    rng = np.random.default_rng(seed)
    best = None
    for trial in range(starts):
        start = y0 if trial == 0 else y0 + rng.standard_normal(y0.size)
        res = minimize(cost, start, method="Nelder-Mead",
                       options={"maxiter": 400 * y0.size, "xatol": 1e-4, "fatol": 1e-7})
        if best is None or res.fun < best.fun:
            best = res
    for _ in range(polish):
        res = minimize(cost, best.x, method="Nelder-Mead",
                       options={"maxiter": 400 * y0.size, "xatol": 1e-4, "fatol": 1e-7})
        if res.fun >= best.fun - 1e-6:
            break
        best = res
    apply(best.x)
    gains = {k: float(getattr(getattr(scenario.controller, k.split(".")[0]), k.split(".")[1]))
             for k in keys}
    return gains, min(min_damping(p, scenario) for p in plants)
