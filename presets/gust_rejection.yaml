# gust_rejection: a flycore scenario (`flycore run gust_rejection`).
# Copy this file to make your own.
# Fields and their ranges: flycore/scenario.py and docs/conventions.md; SI units,
# angles in degrees where a key ends in _deg. Any field can be overridden with
# --set dotted.path=value; fields left out keep their defaults.
name: gust_rejection
description: >
  Hovering fly hit by a 0.3 m/s lateral step gust at 0.5 s (paper §II.D.2, Eq. 28);
  rate, velocity and altitude control recover it. Ideal sensors: the rates as the
  body's net rotation over each wingbeat hold the heading after the gust (docs/control.md;
  on mean rates it kept turning).
duration: 2.0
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
    setpoint: 0.0
  # Eq. 32 for the sideways velocity (m/s), here by banking about the horizontal axis (axis: bank).
  lateral_velocity:
    enabled: true
    axis: bank
    gain_p: -16.47
    gain_d: -2.506
    gain_i: -0.8629
    setpoint: 0.0
  altitude:
    enabled: true
    setpoint: 0.0
    gain_frequency_p: 1600
    gain_frequency_d: 120
    gain_amplitude_p: 10
    gain_amplitude_d: 0.75
# Air velocity (m/s, world frame): steady plus gusts (paper §II.D.2).
wind:
  gusts:
  - kind: step
    start: 0.5
    velocity:
    - 0.0
    - 0.3
    - 0.0
