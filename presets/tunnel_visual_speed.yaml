# tunnel_visual_speed: a flycore scenario (`flycore run tunnel_visual_speed`).
# Copy this file to make your own.
# Fields and their ranges: flycore/scenario.py and docs/conventions.md; SI units,
# angles in degrees where a key ends in _deg. Any field can be overridden with
# --set dotted.path=value; fields left out keep their defaults.
name: tunnel_visual_speed
description: >
  The tunnel preset with a sensory forward speed: the translation neuron's forward_flow
  over its calibrated gain (flycore.calibration.forward_flow_gain) replaces the ideal
  forward velocity; lateral velocity, altitude and rates stay ideal. The wall checks are
  50 mm (period 0.1 m, so 0.1–0.3 m/s is 1–3 Hz, below the H-R EMD's temporal-frequency
  optimum; with the tunnel preset's 10 mm checks the response falls past ≈ 0.1 m/s), Eq.
  37's coefficients recalibrated for them by tunnel_gains (window 0.5 s) and the
  steering gain scaled to keep the tunnel preset's gain per m of offset (all measured on
  the mid-line at the start x). No derivative term on the forward velocity: the visual
  estimate flickers as the checks pass, and its derivative upset the attitude. The
  translational estimates are averaged over 20 ms (four wingbeats) and the forward gain
  is 8x lower than the tunnel preset's: with the tunnel preset's 5 ms and gain the lag
  and flicker of the visual estimate kept the body pitching by 7.7 deg peak to peak at
  2 Hz (docs/control.md).
duration: 2.5
# The state at t = 0: position (m), velocity (m/s), angles in degrees.
initial:
  position:
  - 0.02
  - 0.012
  - 0.025
  velocity:
  - 0.2
  - 0.0
  - 0.0
  body_angle_deg: 42.0
  heading_deg: 0.0
  start: trimmed
sensors:
  vision: true
  halteres: false
scene:
  factory: tunnel
  options:
    width: 0.05
    length: 1.0
    height: 0.05
    wall_checker: 0.05
# Closed-loop control (flycore.control); set-points and gains have ranges (docs).
controller:
  # Where the estimates come from: halteres, ideal (true state low-passed) rates, or
  # wingbeat (the net rotation over the last wingbeat); translational estimates averaged
  # over one wingbeat. Rate and velocity gains are presets/hover.yaml's.
  sensing:
    rates: wingbeat
    translation_window: 0.02   # 4 wingbeats: the visual estimate's flicker (docs/control.md)
    velocity: visual
    forward_flow_gain: 0.1533
    time_constant: 0.005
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
    gain_p: -2.0
    gain_d: 0.0
    gain_i: -0.7077
    setpoint: 0.2
  # Eq. 32 for the sideways velocity (m/s), here through banking about the horizontal
  # forward axis (axis: bank), so a lateral correction does not turn the heading.
  lateral_velocity:
    enabled: true
    axis: bank
    gain_p: -16.47
    gain_d: -2.506
    gain_i: -0.8629
    setpoint: 0.0
  # Eqs. 35-36: altitude error (m) to wingbeat frequency (Hz) and amplitude (rad).
  altitude:
    enabled: true
    setpoint: 0.025
    gain_frequency_p: 1600
    gain_frequency_d: 120
    gain_amplitude_p: 10
    gain_amplitude_d: 0.75
  # Eqs. 37-38: wide-field image motion to the yaw-rate set-point.
  tunnel:
    enabled: true
    gain: -230.0
    angle_threshold: 0.05
    rotation_gain: 0.01036
    position_gain: 0.2399
