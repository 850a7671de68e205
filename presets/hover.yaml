# hover: a flycore scenario (`flycore run hover`).
# Copy this file to make your own.
# Fields and their ranges: flycore/scenario.py and docs/conventions.md; SI units,
# angles in degrees where a key ends in _deg. Any field can be overridden with
# --set dotted.path=value; fields left out keep their defaults.
name: hover
description: >
  Stable hovering: angular-rate control (PI, roll and yaw decoupled), forward and
  lateral velocity (lateral by banking) and altitude control from ideal sensors: rates
  as the body's net rotation over the last wingbeat, translation low-passed over 5 ms
  and averaged over a wingbeat. Gains from flycore.analysis.choose_gains (docs/control.md);
  the halteres run and are recorded.
duration: 2.0
# The state at t = 0: position (m), velocity (m/s), angles in degrees.
initial:
  body_angle_deg: 45.0  # near the trimmed hovering body angle of the default fly
  start: trimmed        # the ripple's own velocity at t = 0: no start-up kick
# Closed-loop control (flycore.control); set-points and gains have ranges (docs).
controller:
  # Where the estimates come from (docs/control.md): rates as the net rotation over the
  # last wingbeat; the translational state low-passed and averaged over a wingbeat.
  sensing: {rates: wingbeat, time_constant: 0.005, translation_window: 0.005}
  # Eqs. 29-31 with integral terms: rate errors (rad/s) to the pitch, yaw, roll modes.
  # All rate and velocity gains from choose_gains: hover and 0.3 m/s forward flight,
  # every mode at zeta >= 0.5, velocity steps settled within 0.3 s (vx) and 0.5 s (vy).
  angular_rate:
    gain_pitch: 0.0054
    gain_yaw: -0.02089
    gain_roll: -0.004533
    integral_pitch: 0.3801
    integral_yaw: -0.1113
    integral_roll: -0.3451
    # Inverse of the measured mode → torque map (docs/conventions.md): yaw commands
    # give pure yaw torque, roll commands pure roll torque.
    mixing: [[0.48864, -0.41596], [0.60073, 0.48864]]
  # Eq. 32: forward-velocity error (m/s) to the pitch-rate set-point.
  forward_velocity: {enabled: true, gain_p: -16.13, gain_d: -0.8709, gain_i: -0.7077,
                     setpoint: 0.0}
  # Lateral velocity by banking about the horizontal axis; the paper's choice is yaw.
  lateral_velocity: {enabled: true, axis: bank, gain_p: -16.47, gain_d: -2.506,
                     gain_i: -0.8629, setpoint: 0.0}
  # Eqs. 35-36: altitude error (m) to wingbeat frequency (Hz) and amplitude (rad).
  altitude:
    enabled: true
    setpoint: 0.0
    gain_frequency_p: 1600
    gain_frequency_d: 120
    gain_amplitude_p: 10
    gain_amplitude_d: 0.75
