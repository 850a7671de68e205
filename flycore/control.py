"""The paper's flight controllers (§II.E.2–5), as one block from estimates to modes.

Each controller is a small class with a pydantic config (its gains and set-point,
adjustable while running) and a `step` that maps estimates to a command. The
`FlightController` chains them as the paper does: forward and lateral velocity (and the
tunnel controller) set the angular-rate set-points; the angular-rate controller drives
the pitch, yaw and roll modes; vertical velocity or altitude drive the throttle mode.

Signs follow docs/conventions.md (pitch_rate nose-up positive, yaw_rate to the left).
So the paper's equations keep their form and the gains carry the signs: to speed up
forward a fly pitches nose-down, so `forward_velocity` gains are negative.

Estimates come in a dict (`roll_rate, pitch_rate, yaw_rate` in rad/s;
`forward_velocity, lateral_velocity, vertical_velocity` in m/s; `altitude` in m;
`wfi`; `stripe_angle` in rad; `forward_flow`) built by the simulation from the sensors
chosen in the scenario; a controller never reads the plant.
"""

from __future__ import annotations

import inspect
import math
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from flycore.kinematics import ModeCommands
from flycore.signals import bounded, evaluate

Gain = float
TRANSLATIONAL = ("forward_velocity", "lateral_velocity", "vertical_velocity", "altitude")
RATES = ("roll_rate", "pitch_rate", "yaw_rate")


class _Config(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True, allow_inf_nan=False)


def _gain(default: float, unit: str, bound: float, **kw) -> float:
    return Field(default, ge=-bound, le=bound, allow_inf_nan=False, description=unit, **kw)


# Ranges of the set-points (docs/conventions.md, "Ranges"): beyond them no fruit fly
# flies, and the mode limits could not follow. Gains are bounded at 10-1000x the largest
# value any preset uses: bounds that catch unit slips, not stability limits.
RateSetPoint = bounded(-50.0, 50.0, "rad/s")
VelocitySetPoint = bounded(-2.0, 2.0, "m/s")
AltitudeSetPoint = bounded(-10.0, 10.0, "m")


# --- configs (scenario keys controller.<name>.<parameter>) ------------------------

class AngularRateConfig(_Config):
    """Eqs. 29–31: ⟨φ⟩ = G_p(ω*_pitch − ω_pitch), Δφ_LR = G_y(ω*_yaw − ω_yaw),
    Δη = G_r(ω*_roll − ω_roll). Gains in rad of mode per rad/s of rate error.

    Optional integral terms (`integral_*`, rad of mode per rad of integrated rate error,
    default 0 = the paper's P law) make the law PI, as flies' pitch and roll corrections
    are (Whitehead et al. 2015, J. Exp. Biol. 218:3508; Beatus et al. 2015): the
    integrated rate error is an attitude error, which removes the steady-state error of
    the velocity controllers that set these rates.
    """

    enabled: bool = True
    gain_pitch: Gain = _gain(0.004, "G_p (rad per rad/s)", 1.0)
    gain_yaw: Gain = _gain(-0.004, "G_y (rad per rad/s)", 1.0)
    gain_roll: Gain = _gain(-0.001, "G_r (rad per rad/s)", 1.0)
    integral_pitch: Gain = _gain(0.0, "(rad per rad)", 100.0)
    integral_yaw: Gain = _gain(0.0, "(rad per rad)", 100.0)
    integral_roll: Gain = _gain(0.0, "(rad per rad)", 100.0)
    # (Δφ_LR, Δη) = mixing · (yaw command, roll command). The identity is the paper's law.
    # With the stroke plane tilted from the body axes each mode torques both roll and yaw
    # (docs/conventions.md); the inverse of the measured map decouples them.
    mixing: tuple[tuple[float, float], tuple[float, float]] = ((1.0, 0.0), (0.0, 1.0))
    setpoint_pitch_rate: RateSetPoint = 0.0
    setpoint_yaw_rate: RateSetPoint = 0.0
    setpoint_roll_rate: RateSetPoint = 0.0
    # A turn about the vertical at this rate (rad/s, + left), resolved in the body at the
    # sensed body pitch θ̂: roll Ω sin θ̂ and yaw Ω cos θ̂ added to those set-points (the
    # vertical in the body frame, docs/conventions.md). A body-yaw command alone turns the
    # fly about its dorsal axis, tilted θ̂ from the vertical: a cone, not a level turn.
    setpoint_turn_rate: RateSetPoint = 0.0
    # Beyond the paper (docs/control.md): `paper` passes these scheduled set-points
    # through the haltere pathway's own response, G(s)/G(0) of Eq. 27, before they meet
    # the estimates, so command and estimate are compared with the same timing. A P law
    # closed through G(s) drives ω towards ω*/G(jω), which at 3 Hz leads the command by
    # 46°. Outside the loop: the closed-loop modes are unchanged. The velocity loops'
    # rate set-points are not filtered.
    command_filter: Literal["none", "paper"] = Field(
        "none", description="response the scheduled set-points pass before the rate law")
    # Beyond the paper (docs/control.md, "Damping"): a derivative term on the rate
    # estimate, G_d·d(ω* − ω̂)/dt taken as −dω̂/dt (as the velocity laws' derivative, no
    # kick from set-point steps), low-passed with `derivative_time_constant`:
    # G_d s/(τ_d s + 1) on ω̂, so the law P + D is a lead compensator. It restores the
    # phase G(s) of Eq. 27 takes from the rate estimate. 0 = the paper's P law.
    derivative_pitch: Gain = _gain(0.0, "G_d (rad per rad/s²)", 1.0)
    derivative_yaw: Gain = _gain(0.0, "G_d (rad per rad/s²)", 1.0)
    derivative_roll: Gain = _gain(0.0, "G_d (rad per rad/s²)", 1.0)
    derivative_time_constant: float = Field(0.002, gt=0, le=1.0, allow_inf_nan=False,
                                            description="τ_d of the derivative's low-pass (s)")
    # Beyond the paper (docs/control.md): where the pitch integral's state comes from.
    # `rate`: ∫(ω* − ω̂) dt, which a biased estimate ramps (the haltere estimator
    # rectifies the wingbeat's ripple into ≈ −0.7 rad/s of pitch rate). `attitude`: the
    # same attitude error taken from the sensed body pitch, ∫ω* dt − (θ̂ − θ̂₀), as the
    # fly's visual horizon and ocelli give it (ideal here): no bias to ramp.
    pitch_integral: Literal["rate", "attitude"] = Field(
        "rate", description="state of integral_pitch: integrated rate error or attitude")
    # Beyond the paper (docs/control.md, "Reflexes"): the rate law acts on the rate
    # estimates of `latency` seconds ago (a whole number of control samples; 0 = none).
    # The PI law with a latency of about one wingbeat is the form fitted to flies'
    # corrections of torque pulses: yaw (Ristroph et al. 2010, PNAS 107:4820), roll
    # (Beatus, Guckenheimer & Cohen 2015, J. R. Soc. Interface 12:20150075).
    latency: float = Field(0.0, ge=0.0, le=0.05, allow_inf_nan=False,
                           description="delay of the rate estimates into the law (s)")


class VelocityConfig(_Config):
    """Eq. 32: rate set-point = G₀ e + G₁ ė, e = v* − v (m/s).

    `gain_i` (default 0, the paper's PD law) adds G_i ∫e dt: it absorbs a constant bias
    of the rate estimate (the haltere estimator rectifies the wingbeat's body ripple)
    that a PD law would turn into a steady velocity error.
    """

    enabled: bool = False
    gain_p: Gain = _gain(0.0, "G_{f,0} (rad/s per m/s)", 1e4)
    gain_d: Gain = _gain(0.0, "G_{f,1} (rad per m/s)", 1e2)
    gain_i: Gain = _gain(0.0, "(rad/s per m)", 1e5)
    setpoint: VelocitySetPoint = 0.0
    # The rate set-point it drives. The paper steers lateral velocity through yaw; in
    # forward flight a yaw turns the heading but not the velocity, and banking is what
    # redirects it. `roll` drives the body roll rate; with the body pitched up by β that
    # axis is tilted β from the horizontal, so a body roll turns the heading too (by
    # sin β of it). `bank` drives a rotation about the horizontal forward axis:
    # body roll cos β and body yaw −sin β of the set-point (docs/conventions.md axes).
    axis: Literal["pitch", "yaw", "roll", "bank"] | None = Field(
        None, description="rate set-point driven (default: pitch forward, yaw lateral)")
    body_angle_deg: float = Field(45.0, ge=0.0, le=90.0, allow_inf_nan=False,
                                  description="β of axis: bank (degrees)")
    # Beyond the paper: a clamp on the rate set-point (None: the paper's unbounded law).
    # A stiff law turns a large velocity step into a body rate the averaged plant no
    # longer describes (0.3 m/s × 124 rad/s per m/s tumbled the fly); flies' voluntary
    # body rates are bounded too. The integral stops while it would push further.
    rate_limit: float | None = Field(None, gt=0.0, le=1e3, allow_inf_nan=False,
                                     description="|rate set-point| clamp (rad/s)")

    def rate_axes(self, default: str) -> dict[str, float]:
        """The body-rate set-points one unit of this loop's output drives."""
        axis = self.axis or default
        if axis == "bank":
            b = math.radians(self.body_angle_deg)
            return {"roll": math.cos(b), "yaw": -math.sin(b)}
        return {axis: 1.0}


class ThrottleConfig(_Config):
    """Eqs. 33–36: Δf and Δφ from a PI (vertical velocity) or PD (altitude) law."""

    enabled: bool = False
    gain_frequency_p: Gain = _gain(0.0, "G_{f,0} (Hz per unit error)", 1e5)
    gain_frequency_i: Gain = _gain(0.0, "G_{f,1}, vertical velocity (Hz per unit error·s)", 1e6)
    gain_frequency_d: Gain = _gain(0.0, "G_{f,1}, altitude (Hz per unit error/s)", 1e4)
    gain_amplitude_p: Gain = _gain(0.0, "G_{φ,0} (rad per unit error)", 1e3)
    gain_amplitude_i: Gain = _gain(0.0, "G_{φ,1} (rad per unit error·s)", 1e4)
    gain_amplitude_d: Gain = _gain(0.0, "G_{φ,1} (rad per unit error/s)", 1e2)
    setpoint: AltitudeSetPoint = 0.0


class VerticalVelocityConfig(ThrottleConfig):
    """Eqs. 33–34: the throttle on the vertical velocity (m/s)."""

    setpoint: VelocitySetPoint = 0.0


class AltitudeConfig(ThrottleConfig):
    """Eqs. 35–36: the throttle on the altitude (m, world z)."""

    setpoint: AltitudeSetPoint = 0.0


class TunnelConfig(_Config):
    """Eqs. 37–38: ω*_yaw = G_WFI V_WFI, reversed while |σ| exceeds a threshold and the
    command would turn the fly further from the tunnel's direction.

    With a positive gain and no stripe in view this is the classic syndirectional
    optomotor response (the fly turns with the image motion).

    Eq. 37 says V_WFI = −2√2 ω_yaw + c p. `rotation_gain` (WFI units per rad/s, from a
    calibration rotating the fly in the scene) removes the rotational part with the
    yaw-rate estimate, V_WFI + rotation_gain·ω̂_yaw = c p, so the law steers on the
    lateral position alone (0: the paper's law); `position_gain` (WFI units per m, from
    a calibration translating the fly off the mid-line at the flight speed) turns that
    into the visual estimate p̂ (recorded as `estimate_lateral_position`). Both are
    measured by `flycore.calibration.tunnel_gains`.
    """

    enabled: bool = False
    gain: Gain = _gain(0.0, "G_WFI (rad/s per unit WFI)", 1e4)
    angle_threshold: float = Field(0.35, gt=0, le=math.pi / 2, description="σ threshold (rad)")
    rotation_gain: float = Field(0.0, ge=-1e6, le=1e6, allow_inf_nan=False,
                                 description="WFI per rad/s of yaw")
    position_gain: float = Field(0.0, ge=-1e9, le=1e9, allow_inf_nan=False,
                                 description="WFI per m of lateral position (0: no p̂)")
    # The yaw-rate estimate is low-passed with this time constant before it cancels the
    # rotational part, so it lags as the visual pathway does (t_p + τ = 15 + 35 ms,
    # paper Eqs. 14–15) and feeds no fast yaw-rate feedback into the set-point.
    rotation_time_constant: float = Field(0.05, gt=0, le=1.0, description="s")
    # p̂ is smoothed over the texture's flicker (the walls' checks sweep past at tens of
    # hertz); the control law uses the unsmoothed output, as Eq. 38 does.
    position_time_constant: float = Field(0.1, gt=0, le=10.0, description="s")


class Sensing(_Config):
    """Where each controller's estimate comes from."""

    # `wingbeat`: ideal too, but the body's net rotation over the last wingbeat (from its
    # attitude at the control samples) instead of the low-passed rate: the wingbeat's
    # ripple cancels exactly, with half a wingbeat of lag and no low-pass, and the
    # rotation the ripple's coning adds (a net turn with no mean rate) is seen, as the
    # eye sees it in the image motion (docs/control.md).
    rates: Literal["halteres", "ideal", "wingbeat"] = "halteres"
    # The paper leaves the source of the perceived velocities open. `visual`: the forward
    # velocity is the translation neuron's `forward_flow` over `forward_flow_gain`
    # (measured by flycore.calibration.forward_flow_gain in the scene); lateral stays ideal.
    velocity: Literal["ideal", "visual"] = "ideal"
    # Beyond the paper (issue 25): `hs` steers the tunnel/optomotor law (Eqs. 37–38) on the
    # HS cells of flycore.lptc (left minus right, flycore.lptc.hs_yaw_signal) instead of
    # the single wide-field neuron; needs motion_vision.lptc.
    wide_field: Literal["wfi", "hs"] = "wfi"
    forward_flow_gain: float = Field(1.0, gt=0, le=1e9, allow_inf_nan=False,
                                     description="forward_flow per m/s (velocity: visual)")
    altitude: Literal["ideal"] = "ideal"
    # Perceived (ideal) quantities are the true state low-passed with this time constant
    # at every physics step (Plant.smoothed), so the wingbeat ripple neither enters the
    # derivative terms nor aliases into the control samples.
    time_constant: float = Field(0.01, gt=0, le=1.0, description="s")
    # Beyond the paper (docs/control.md): average the translational estimates (velocities,
    # altitude) over this window (s) of control samples, 0 = off. One wingbeat (5 ms at
    # 200 Hz) removes the wingbeat ripple and all its harmonics (a boxcar has zeros at
    # every multiple of 1/window) with a lag of only half a wingbeat. Flies' velocity
    # percept is visual, integrated over tens of ms (EMD delay 35 ms, paper Eq. 15), so it
    # carries no wingbeat-frequency ripple for the derivative terms of Eq. 32 to amplify.
    translation_window: float = Field(0.0, ge=0, le=0.1, description="s")
    # Beyond the paper (docs/control.md): the same one-wingbeat average on the rate
    # estimates, 0 = off. Flies adjust their wing kinematics once per stroke (the steering
    # muscles fire phase-locked, once per wingbeat: Heide & Götz 1996; Lindsay et al.
    # 2017), so what reaches the rate law is the wingbeat's mean, not its within-stroke
    # ripple; without it that ripple sustains a limit cycle in the ideal-rate presets.
    rate_window: float = Field(0.0, ge=0, le=0.1, description="s")
    # Beyond the paper (docs/control.md): the haltere estimates' sideslip term removed with
    # the lateral-velocity estimate, as tunnel.rotation_gain removes the rotational part
    # of the wide-field signal with the yaw-rate estimate. In a sideslip the two wings'
    # forces differ within the stroke, the body rolls and yaws at the wingbeat, and the
    # Coriolis estimators rectify that ripple into a mean roll and yaw rate (about +10 and
    # −13 rad/s per m/s hovering: flycore.analysis.haltere_feedthrough). The correction
    # subtracts these coefficients times the lateral velocity through G(s)/G(0) (Eq. 27),
    # the timing the rectified ripple has in the estimates. 0 = off.
    sideslip_roll: float = Field(0.0, ge=-1e4, le=1e4, allow_inf_nan=False,
                                 description="rad/s of roll-rate estimate per m/s sideslip")
    sideslip_yaw: float = Field(0.0, ge=-1e4, le=1e4, allow_inf_nan=False,
                                description="rad/s of yaw-rate estimate per m/s sideslip")


# The sections and fields a gain schedule may set: the laws' gains (not set-points,
# switches or structure) and the parameters measured about an operating point.
SCHEDULABLE = {
    "angular_rate": (AngularRateConfig, ("gain_", "integral_", "derivative_")),
    "forward_velocity": (VelocityConfig, ("gain_",)),
    # β of axis: bank follows the body angle, which falls with speed
    "lateral_velocity": (VelocityConfig, ("gain_", "body_angle_deg")),
    "vertical_velocity": (VerticalVelocityConfig, ("gain_",)),
    "altitude": (AltitudeConfig, ("gain_",)),
    "sensing": (Sensing, ("sideslip_",)),
}
MAX_SCHEDULE_POINTS = 16


class GainSchedule(_Config):
    """Gains scheduled by the forward airspeed (docs/control.md, "The flight envelope").

    ``speeds`` (m/s, increasing) and, for each scheduled field (``section.name``, e.g.
    ``forward_velocity.gain_p``), its value at each speed. Between speeds the gains are
    interpolated linearly; outside, the end values hold. The scheduling variable is the
    forward-velocity estimate (in still air the forward airspeed), low-passed with
    ``time_constant`` so the gains move on the time scale of the flight speed, not of the
    loops they tune. A scheduled field overrides the section's own value.
    """

    speeds: list[float] = Field(min_length=1, max_length=MAX_SCHEDULE_POINTS)
    gains: dict[str, list[float]] = Field(min_length=1, max_length=64)
    time_constant: float = Field(0.02, gt=0, le=10.0, allow_inf_nan=False, description="s")

    @model_validator(mode="after")
    def _check(self) -> GainSchedule:
        if any(not -2.0 <= v <= 2.0 or not math.isfinite(v) for v in self.speeds):
            raise ValueError("speeds must lie in [-2, 2] m/s")
        if any(b <= a for a, b in zip(self.speeds, self.speeds[1:], strict=False)):
            raise ValueError("speeds must increase")
        for key, values in self.gains.items():
            section, _, name = key.partition(".")
            model, prefixes = SCHEDULABLE.get(section, (None, ()))
            if model is None or not name.startswith(prefixes) or name not in model.model_fields:
                raise ValueError(f"gains: {key!r} is not a schedulable field (section.name: "
                                 "a gain of " + ", ".join(SCHEDULABLE) + ")")
            if len(values) != len(self.speeds):
                raise ValueError(f"gains.{key}: {len(values)} values for "
                                 f"{len(self.speeds)} speeds")
            for speed, value in zip(self.speeds, values, strict=True):
                try:  # the field's own range
                    model(**{name: value})
                except ValidationError as err:
                    raise ValueError(f"gains.{key} at {speed:g} m/s: "
                                     f"{err.errors()[0]['msg']}") from None
        return self

    def at(self, speed: float) -> dict[str, float]:
        """{section.name: value} at ``speed`` (m/s), interpolated."""
        s = self.speeds
        if speed <= s[0] or len(s) == 1:
            return {k: v[0] for k, v in self.gains.items()}
        if speed >= s[-1]:
            return {k: v[-1] for k, v in self.gains.items()}
        i = next(i for i in range(1, len(s)) if speed < s[i])
        w = (speed - s[i - 1]) / (s[i] - s[i - 1])
        return {k: v[i - 1] + w * (v[i] - v[i - 1]) for k, v in self.gains.items()}


class ControllerConfig(_Config):
    rate: float = Field(1000.0, gt=0, le=1e5, description="control updates per second (Hz)")
    sensing: Sensing = Field(default_factory=Sensing)
    angular_rate: AngularRateConfig = Field(default_factory=AngularRateConfig)
    forward_velocity: VelocityConfig = Field(default_factory=VelocityConfig)
    lateral_velocity: VelocityConfig = Field(default_factory=VelocityConfig)
    vertical_velocity: VerticalVelocityConfig = Field(default_factory=VerticalVelocityConfig)
    altitude: AltitudeConfig = Field(default_factory=AltitudeConfig)
    tunnel: TunnelConfig = Field(default_factory=TunnelConfig)
    schedule: GainSchedule | None = Field(
        None, description="gains scheduled by the forward airspeed (None: fixed gains)")

    def at_speed(self, speed: float) -> ControllerConfig:
        """A copy with the schedule's gains at ``speed`` (m/s) and no schedule: the fixed
        gains the controller flies with there (what the linear analysis analyses)."""
        out = self.model_copy(deep=True, update={"schedule": None})
        if self.schedule is not None:
            for key, value in self.schedule.at(speed).items():
                section, name = key.split(".")
                setattr(getattr(out, section), name, value)
        return out


# --- blocks -----------------------------------------------------------------------

class _Derivative:
    """d/dt (v* − v) taken as −dv/dt: the backward difference of the estimate at the
    control rate. Equal to the paper's ė for a constant set-point, and without the
    impulse ("derivative kick") that a step in the set-point would put into ė."""

    def __init__(self) -> None:
        self.last: float | None = None

    def __call__(self, estimate: float, dt: float) -> float:
        d = 0.0 if self.last is None else -(estimate - self.last) / dt
        self.last = estimate
        return d


class VelocityControl:
    """Eq. 32 for the forward (pitch-rate) or lateral (yaw-rate) velocity."""

    def __init__(self, config: VelocityConfig, estimate: str):
        self.config, self.estimate = config, estimate
        self.derivative = _Derivative()
        self.integral = 0.0

    def step(self, t: float, est: dict, dt: float) -> tuple[float, float]:
        """(rate set-point rad/s, velocity set-point m/s)."""
        c = self.config
        target = evaluate(c.setpoint, t)
        error = target - est[self.estimate]
        d = self.derivative(est[self.estimate], dt)
        trial = self.integral + error * dt
        rate = c.gain_p * error + c.gain_d * d + c.gain_i * trial
        if c.rate_limit is not None and abs(rate) > c.rate_limit:
            if c.gain_i * error * rate > 0.0:  # conditional integration (anti-windup)
                trial = self.integral
                rate = c.gain_p * error + c.gain_d * d + c.gain_i * trial
            rate = max(-c.rate_limit, min(c.rate_limit, rate))
        self.integral = trial
        return rate, target


class ThrottleControl:
    """Eqs. 33–34 (PI on vertical velocity) or 35–36 (PD on altitude), clamped, with
    conditional integration (anti-windup: the integral stops while the output is
    saturated in the direction the error pushes it)."""

    def __init__(self, config: ThrottleConfig, estimate: str, limits: dict):
        self.config, self.estimate = config, estimate
        self.f_limits = limits["frequency_change"]
        self.a_limits = limits["amplitude_change"]
        self.integral = 0.0
        self.derivative = _Derivative()

    def step(self, t: float, est: dict, dt: float) -> tuple[float, float, float]:
        """(Δf Hz, Δφ rad, set-point)."""
        c = self.config
        target = evaluate(c.setpoint, t)
        error = target - est[self.estimate]
        d = self.derivative(est[self.estimate], dt)
        trial = self.integral + error * dt

        def law(integral: float) -> tuple[float, float]:
            df = c.gain_frequency_p * error + c.gain_frequency_i * integral + c.gain_frequency_d * d
            da = c.gain_amplitude_p * error + c.gain_amplitude_i * integral + c.gain_amplitude_d * d
            return df, da

        df, da = law(trial)
        saturated = not (self.f_limits[0] <= df <= self.f_limits[1]) or not (
            self.a_limits[0] <= da <= self.a_limits[1])
        if not saturated:
            self.integral = trial
        df, da = law(self.integral)
        return (min(max(df, self.f_limits[0]), self.f_limits[1]),
                min(max(da, self.a_limits[0]), self.a_limits[1]), target)


class TunnelControl:
    """Eqs. 37–38 with the σ sign switch of §II.E.5."""

    def __init__(self, config: TunnelConfig):
        self.config = config
        self.yaw_rate = 0.0  # the low-passed yaw-rate estimate (rad/s)
        self.position = math.nan  # the smoothed visual estimate p̂ (m)

    def translational_wfi(self, est: dict) -> float:
        """V_WFI with its rotational part (Eq. 37) removed by the yaw-rate estimate."""
        return est["wfi"] + self.config.rotation_gain * self.yaw_rate

    def lateral_position(self, est: dict, dt: float) -> float:
        """Visual estimate p̂ of the lateral position (m, + left), or NaN if uncalibrated."""
        c = self.config
        if not c.position_gain or not math.isfinite(est["wfi"]):
            return self.position
        p = self.translational_wfi(est) / c.position_gain
        if not math.isfinite(self.position):
            self.position = p
        self.position += (1.0 - math.exp(-dt / c.position_time_constant)) * (p - self.position)
        return self.position

    def step(self, est: dict, dt: float) -> float:
        c = self.config
        self.yaw_rate += (1.0 - math.exp(-dt / c.rotation_time_constant)) * (
            est["yaw_rate"] - self.yaw_rate)
        command = c.gain * self.translational_wfi(est)
        sigma = est["stripe_angle"]
        # σ > 0: the tunnel runs to the left of the heading (the fly is yawed right), so
        # a left turn (ω > 0) reduces |σ|. Past the threshold, a command that would turn
        # further away is reversed: the fly stops turning before it overshoots the axis.
        if abs(sigma) > c.angle_threshold and command * sigma < 0:
            command = -command
        return command


class SetpointFilter:
    """G(s)/G(0) of Eq. 27 (or the transfer function ``tf`` = (num, den)) on three
    signals (pitch, yaw, roll; rad/s), discretised by scipy (zero-order hold) at the
    control interval, state carried between calls."""

    def __init__(self, tf: tuple | None = None) -> None:
        self.tf = tf
        self.dt = 0.0
        self.x = np.zeros((0, 3))

    def step(self, u: list[float], dt: float) -> list[float]:
        """Filtered set-points for this control sample, inputs ``u`` (rad/s)."""
        if dt != self.dt:
            from scipy import signal

            from flycore.halteres import response_filter

            a, b, c, d = signal.tf2ss(*(self.tf or response_filter(True)))
            ad, bd, cd, dd, _ = signal.cont2discrete((a, b, c, d), dt, method="zoh")
            self.ad, self.bd, self.cd, self.dd = ad, bd[:, 0], cd[0], float(dd[0, 0])
            if self.x.shape[0] != ad.shape[0]:
                self.x = np.zeros((ad.shape[0], 3))
            self.dt = dt
        u_arr = np.asarray(u, dtype=float)
        y = self.cd @ self.x + self.dd * u_arr
        self.x = self.ad @ self.x + np.outer(self.bd, u_arr)
        return y.tolist()


def _column_means(rows: list[list[float]]) -> list[float]:
    """Mean of each column, summed row after row: ``np.mean(rows, axis=0)``'s values
    (numpy adds the rows in order, then divides) without building an array each
    control sample."""
    sums = list(rows[0])
    for row in rows[1:]:
        for i, v in enumerate(row):
            sums[i] += v
    n = len(rows)
    return [v / n for v in sums]


class _Overlay:
    """A config seen with some fields replaced (the scheduled gains of one step), without
    copying or validating it at the control rate; the config itself is left alone."""

    __slots__ = ("_base", "_fields")

    def __init__(self, base, fields: dict) -> None:
        self._base, self._fields = base, fields

    def __getattr__(self, name: str):
        fields = object.__getattribute__(self, "_fields")
        if name in fields:
            return fields[name]
        value = getattr(object.__getattribute__(self, "_base"), name)
        if inspect.ismethod(value):  # a method reads the replaced fields too (rate_axes)
            return value.__func__.__get__(self)
        return value


class FlightController:
    """The paper's control model: estimates → deformation-mode commands.

    Parameters
    ----------
    config : ControllerConfig (held by reference: changing it changes the controller)
    limits : kinematics limits in SI units (Plant.limits), for the throttle clamps
    rate_response : (num, den) of the filter the haltere rate estimates pass
        (HaltereParams.response_tf; default G(s)/G(0)), which the sideslip correction
        passes too
    """

    def __init__(self, config: ControllerConfig, limits: dict, rate_response: tuple | None = None):
        self.config = config
        self.forward = VelocityControl(config.forward_velocity, "forward_velocity")
        self.lateral = VelocityControl(config.lateral_velocity, "lateral_velocity")
        self.vertical = ThrottleControl(config.vertical_velocity, "vertical_velocity", limits)
        self.altitude = ThrottleControl(config.altitude, "altitude", limits)
        self.tunnel = TunnelControl(config.tunnel)
        self.rate_integral = [0.0, 0.0, 0.0]  # ∫(ω* − ω) dt for pitch, yaw, roll (rad)
        self.rate_lowpass: list[float] | None = None  # ω̂ through 1/(τ_d s + 1) (rad/s)
        self.pitch_command = 0.0  # ∫ω*_pitch dt (rad), angular_rate.pitch_integral
        self.pitch_start: float | None = None  # the sensed body pitch at the first step
        self.history: list[list[float]] = []  # last translational estimates (window)
        self.rate_history: list[list[float]] = []  # last rate estimates (rate_window)
        self.latency_line: list[list[float]] = []  # rate estimates in flight (latency)
        self.reference = SetpointFilter()  # angular_rate.command_filter
        # the sideslip (sensing.sideslip_roll, _yaw) through the rate estimates' filter
        self.sideslip = SetpointFilter(rate_response)
        self.signals: dict[str, float] = {}
        self.schedule_speed: float | None = None  # the low-passed scheduling variable (m/s)

    def rebind(self) -> None:
        """Point the blocks at the (possibly replaced) sub-configs."""
        c = self.config
        self.forward.config, self.lateral.config = c.forward_velocity, c.lateral_velocity
        self.vertical.config, self.altitude.config = c.vertical_velocity, c.altitude
        self.tunnel.config = c.tunnel

    def step(self, t: float, est: dict, dt: float) -> ModeCommands:
        """Mode commands at time t (s) from the estimates; dt is the control interval."""
        c = self.config
        if c.sensing.translation_window > 0 or c.sensing.rate_window > 0:
            est = self._window(est, dt)
        if c.angular_rate.latency > 0:
            est = self._delayed(est, c.angular_rate.latency, dt)
        if c.schedule is not None:
            c = self._scheduled(c, est, dt)
        k_roll, k_yaw = c.sensing.sideslip_roll, c.sensing.sideslip_yaw
        if k_roll or k_yaw:
            v = self.sideslip.step([est["lateral_velocity"], 0.0, 0.0], dt)[0]
            est = dict(est, roll_rate=est["roll_rate"] - k_roll * v,
                       yaw_rate=est["yaw_rate"] - k_yaw * v)
        rate = c.angular_rate
        sp_pitch = evaluate(rate.setpoint_pitch_rate, t)
        sp_yaw = evaluate(rate.setpoint_yaw_rate, t)
        sp_roll = evaluate(rate.setpoint_roll_rate, t)
        turn = evaluate(rate.setpoint_turn_rate, t)
        if turn:
            theta = est["pitch_attitude"]
            sp_roll += turn * math.sin(theta)
            sp_yaw += turn * math.cos(theta)
        sig = {}
        sp = {"pitch": sp_pitch, "yaw": sp_yaw, "roll": sp_roll}
        # What the rate law compares with the estimates; `sp` is what is recorded.
        ref = dict(sp)
        if rate.command_filter == "paper":
            ref = dict(zip(sp, self.reference.step(list(sp.values()), dt), strict=True))
        # The derivative term acts on the estimate, and on the filtered scheduled set-point
        # where there is one (smooth: Ĝ has relative degree 1, so no kick), so that with
        # the command filter the lead does not shift the tracking.
        lead_ref = dict(ref) if rate.command_filter == "paper" else dict.fromkeys(sp, 0.0)
        bank_yaw = 0.0  # the yaw part of a banking turn, kept under the tunnel's steering
        for block, default in ((self.forward, "pitch"), (self.lateral, "yaw")):
            if block.config.enabled:
                rate_sp, target = block.step(t, est, dt)
                # A velocity loop's output adds to the scheduled set-point of its axis
                # (a saccade's, a pitch-rate sine's). It is not smooth, so the derivative
                # term leaves it out (lead_ref keeps the filtered schedule alone).
                for axis, weight in block.config.rate_axes(default).items():
                    sp[axis] += weight * rate_sp
                    ref[axis] += weight * rate_sp
                    if axis == "yaw" and block.config.axis == "bank":
                        bank_yaw = weight * rate_sp
                sig[f"setpoint_{block.estimate}"] = target
        sp_pitch, sp_yaw, sp_roll = sp["pitch"], sp["yaw"], sp["roll"]
        if c.tunnel.enabled:
            sp_yaw = ref["yaw"] = self.tunnel.step(est, dt) + bank_yaw
            lead_ref["yaw"] = 0.0
            sig["estimate_lateral_position"] = self.tunnel.lateral_position(est, dt)
        modes = ModeCommands()
        if rate.enabled:
            errors = (ref["pitch"] - est["pitch_rate"], ref["yaw"] - est["yaw_rate"],
                      ref["roll"] - est["roll_rate"])
            integral = self.rate_integral
            for i, e in enumerate(errors):
                integral[i] += e * dt
            if rate.pitch_integral == "attitude":  # ∫ω* dt − (θ̂ − θ̂₀)
                theta = est["pitch_attitude"]
                if self.pitch_start is None:
                    self.pitch_start = theta
                self.pitch_command += ref["pitch"] * dt
                integral[0] = self.pitch_command - (theta - self.pitch_start)
            d_pitch, d_yaw, d_roll = self._rate_derivative(
                (est["pitch_rate"] - lead_ref["pitch"], est["yaw_rate"] - lead_ref["yaw"],
                 est["roll_rate"] - lead_ref["roll"]), dt)
            modes.stroke_mean = (rate.gain_pitch * errors[0] + rate.integral_pitch * integral[0]
                                 + rate.derivative_pitch * d_pitch)
            yaw = (rate.gain_yaw * errors[1] + rate.integral_yaw * integral[1]
                   + rate.derivative_yaw * d_yaw)
            roll = (rate.gain_roll * errors[2] + rate.integral_roll * integral[2]
                    + rate.derivative_roll * d_roll)
            (a, b), (c_, d) = rate.mixing
            modes.stroke_amplitude_difference = a * yaw + b * roll
            modes.stroke_plane_difference = c_ * yaw + d * roll
        for name, block in (("vertical_velocity", self.vertical), ("altitude", self.altitude)):
            if getattr(c, name).enabled:
                df, da, sig[f"setpoint_{name}"] = block.step(t, est, dt)
                modes.frequency_change += df
                modes.amplitude_change += da
        sig.update(setpoint_pitch_rate=sp_pitch, setpoint_yaw_rate=sp_yaw,
                   setpoint_roll_rate=sp_roll)
        self.signals = sig
        return modes

    def _delayed(self, est: dict, latency: float, dt: float) -> dict:
        """The estimates with the rates of ``latency`` s ago (the oldest held until the
        line has filled)."""
        line = self.latency_line
        line.append([est[k] for k in RATES])
        del line[:-(round(latency / dt) + 1)]
        return dict(est, **dict(zip(RATES, line[0], strict=True)))

    def _scheduled(self, c: ControllerConfig, est: dict, dt: float) -> _Overlay:
        """``c`` seen through the schedule's gains at the low-passed forward-velocity
        estimate; the velocity blocks are pointed at the same views for this step."""
        v = est["forward_velocity"]
        if self.schedule_speed is None:
            self.schedule_speed = v
        self.schedule_speed += (1.0 - math.exp(-dt / c.schedule.time_constant)) * (
            v - self.schedule_speed)
        sections: dict[str, dict[str, float]] = {}
        for key, value in c.schedule.at(self.schedule_speed).items():
            section, name = key.split(".")
            sections.setdefault(section, {})[name] = value
        view = _Overlay(c, {k: _Overlay(getattr(c, k), g) for k, g in sections.items()})
        self.forward.config, self.lateral.config = view.forward_velocity, view.lateral_velocity
        self.vertical.config, self.altitude.config = view.vertical_velocity, view.altitude
        return view

    def _rate_derivative(self, rates: tuple[float, float, float], dt: float
                         ) -> tuple[float, float, float]:
        """−dy/dt of ``rates`` y (pitch, yaw, roll: the estimates less any filtered
        scheduled set-point; rad/s) through 1/(τ_d s + 1), in rad/s²: the first-order
        low-pass z of y (exact discretisation) and its change per sample,
        −(z_k − z_{k−1})/dt, so the term is G_d s/(τ_d s + 1) on y. Zero on the first
        sample (the low-pass starts on y)."""
        rates = list(rates)
        if self.rate_lowpass is None:
            self.rate_lowpass = list(rates)
        alpha = 1.0 - math.exp(-dt / self.config.angular_rate.derivative_time_constant)
        out = []
        for i, w in enumerate(rates):
            step = alpha * (w - self.rate_lowpass[i])
            self.rate_lowpass[i] += step
            out.append(-step / dt)
        return out[0], out[1], out[2]

    def _window(self, est: dict, dt: float) -> dict:
        """The estimates with the translational ones averaged over the last
        `sensing.translation_window` seconds of control samples, and the rates over the
        last `sensing.rate_window`."""
        out = dict(est)
        s = self.config.sensing
        for keys, window, history in ((TRANSLATIONAL, s.translation_window, self.history),
                                      (RATES, s.rate_window, self.rate_history)):
            if window > 0:
                history.append([est[k] for k in keys])
                del history[:-max(1, round(window / dt))]
                out.update(zip(keys, _column_means(history), strict=True))
        return out

    def state_dict(self) -> dict:
        return {
            "history": [list(h) for h in self.history],
            "rate_history": [list(h) for h in self.rate_history],
            "latency_line": [list(h) for h in self.latency_line],
            "forward": (self.forward.integral, self.forward.derivative.last),
            "lateral": (self.lateral.integral, self.lateral.derivative.last),
            "vertical": (self.vertical.integral, self.vertical.derivative.last),
            "altitude": (self.altitude.integral, self.altitude.derivative.last),
            "signals": dict(self.signals), "rate_integral": list(self.rate_integral),
            "rate_lowpass": None if self.rate_lowpass is None else list(self.rate_lowpass),
            "tunnel": (self.tunnel.yaw_rate, self.tunnel.position),
            "reference": self.reference.x.tolist(),
            "sideslip": self.sideslip.x.tolist(),
            "pitch_attitude": (self.pitch_command, self.pitch_start),
            "schedule_speed": self.schedule_speed,
        }

    def load_state_dict(self, s: dict) -> None:
        self.forward.integral, self.forward.derivative.last = s["forward"]
        self.lateral.integral, self.lateral.derivative.last = s["lateral"]
        self.vertical.integral, self.vertical.derivative.last = s["vertical"]
        self.altitude.integral, self.altitude.derivative.last = s["altitude"]
        self.signals = dict(s["signals"])
        self.rate_integral = list(s["rate_integral"])
        lowpass = s.get("rate_lowpass")
        self.rate_lowpass = None if lowpass is None else list(lowpass)
        self.history = [list(h) for h in s.get("history", [])]
        self.rate_history = [list(h) for h in s.get("rate_history", [])]
        self.latency_line = [list(h) for h in s.get("latency_line", [])]
        self.tunnel.yaw_rate, self.tunnel.position = s["tunnel"]
        if "reference" in s:
            self.reference.x = np.array(s["reference"], dtype=float)
        if "sideslip" in s:
            self.sideslip.x = np.array(s["sideslip"], dtype=float)
        self.pitch_command, self.pitch_start = s.get("pitch_attitude", (0.0, None))
        self.schedule_speed = s.get("schedule_speed")
