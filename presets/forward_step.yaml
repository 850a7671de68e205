# forward_step: a flycore scenario (`flycore run forward_step`).
# Copy this file to make your own.
# Fields and their ranges: flycore/scenario.py and docs/conventions.md; SI units,
# angles in degrees where a key ends in _deg. Any field can be overridden with
# --set dotted.path=value; fields left out keep their defaults.
name: forward_step
description: >
  Forward-velocity step from hover to 0.3 m/s (paper Fig. 11): the fly pitches forward,
  accelerates and pitches back to a steady body angle. Rate (PI), forward velocity and
  altitude control from ideal sensors; lateral velocity held at zero by banking.
duration: 2.0
# The state at t = 0: position (m), velocity (m/s), angles in degrees.
initial:
  body_angle_deg: 45.0
  start: trimmed  # no start-up kick (docs/control.md)
# Closed-loop control (flycore.control); set-points and gains have ranges (docs).
controller:
  # Estimates (docs/control.md): rates as the net rotation over the last wingbeat,
  # translation low-passed over 5 ms and averaged over a wingbeat.
  sensing:
    rates: wingbeat
    time_constant: 0.005
    translation_window: 0.005
  # Eqs. 29-31: rate errors (rad/s) to the pitch, yaw, roll modes (rad per rad/s).
  angular_rate:
    gain_pitch: 0.0054
    gain_yaw: -0.02089
    gain_roll: -0.004533
    integral_pitch: 0.3801
    integral_yaw: -0.1113
    integral_roll: -0.3451
    mixing:
    - - 0.48864
      - -0.41596
    - - 0.60073
      - 0.48864
  # Eq. 32: forward-velocity error (m/s) to the pitch-rate set-point.
  forward_velocity:
    enabled: true
    gain_p: -16.13
    gain_d: -0.8709
    gain_i: -0.7077
    setpoint:
      kind: step
      before: 0.0
      after: 0.3
      time: 0.1
  # Eq. 32 for the sideways velocity (m/s), here by banking about the horizontal axis (axis: bank).
  lateral_velocity:
    enabled: true
    axis: bank
    gain_p: -16.47
    gain_d: -2.506
    gain_i: -0.8629
    setpoint: 0.0
  # Gains scheduled by the forward airspeed (docs/control.md, "The flight envelope"):
  # up to 0.3 m/s the fixed gains above (chosen on the hover and 0.3 m/s models); at
  # 0.6, 0.8 and 1.0 m/s the pitch and forward gains from choose_gains on the model
  # there (every mode at zeta >= 0.5, vx step settled within 0.3 s), the banking axis
  # turned towards the body's roll axis, and at 1.0 m/s a weaker yaw integral (the
  # nonlinear fly's slow lateral swing; the model does not see it). Interpolated between.
  schedule:
    speeds: [0.0, 0.3, 0.6, 0.8, 1.0]
    gains:
      angular_rate.gain_pitch: [0.0054, 0.0054, 0.006461, 0.008716, 0.01264]
      angular_rate.integral_pitch: [0.3801, 0.3801, 0.3188, 0.7821, 1.146]
      angular_rate.integral_yaw: [-0.1113, -0.1113, -0.1113, -0.1113, -0.0334]
      forward_velocity.gain_p: [-16.13, -16.13, -12.98, -16.04, -26.63]
      forward_velocity.gain_d: [-0.8709, -0.8709, -1.534, -2.039, -3.515]
      forward_velocity.gain_i: [-0.7077, -0.7077, -0.7025, -0.8695, -1.228]
      lateral_velocity.body_angle_deg: [45.0, 45.0, 10.0, 10.0, 10.0]
  # Eqs. 35-36: altitude error (m) to wingbeat frequency (Hz) and amplitude (rad).
  altitude:
    enabled: true
    setpoint: 0.0
    gain_frequency_p: 1600
    gain_frequency_d: 120
    gain_amplitude_p: 10
    gain_amplitude_d: 0.75
