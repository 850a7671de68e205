# tunnel_lptc: a flycore scenario (`flycore run tunnel_lptc`).
# Copy this file to make your own.
# Fields and their ranges: flycore/scenario.py and docs/conventions.md; SI units,
# angles in degrees where a key ends in _deg. Any field can be overridden with
# --set dotted.path=value; fields left out keep their defaults.
name: tunnel_lptc
description: >
  The tunnel preset with the visual system of the 2008 model (docs/sensors.md):
  Drosophila's measured eye (Buchner 1971, 1,398 ommatidia), fsee's motion detectors and
  the HS/VS bank; Eqs. 37-38 steer on the HS cells (left minus right) instead of the
  single wide-field neuron, so both the yaw command and the visual lateral position come
  from them. As the tunnel preset: visually guided flight for 6 s up a 50 mm wide, 1.5 m long tunnel with checkered walls
  and a blue overhead stripe (paper Fig. 13): the wide-field neuron steers through the
  yaw-rate set-point (Eqs. 37–38), the stripe detector gives σ; the lateral velocity is
  held at zero by banking about the horizontal axis, which does not turn the heading, so
  the heading is the tunnel law's alone and the fly centres (docs/control.md). Forward
  speed, altitude and rates from ideal sensors. The halteres are off: this preset's
  rates are ideal, and the haltere block (10 kHz) would cost run time for nothing used.
duration: 6.0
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
eye:
  map: buchner1971
motion_vision:
  preset: fsee2008
  lptc: true
scene:
  factory: tunnel
  options:
    width: 0.05
    length: 1.5
    height: 0.05
    wall_checker: 0.01
# Closed-loop control (flycore.control); set-points and gains have ranges (docs).
controller:
  # Where the estimates come from: halteres, ideal (true state low-passed) rates, or
  # wingbeat (the net rotation over the last wingbeat); translational estimates averaged
  # over one wingbeat. The gains below are presets/hover.yaml's (docs/control.md).
  sensing:
    wide_field: hs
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
    gain_frequency_i: 5000   # beyond Eqs. 35-36: removes the PD law's steady error
    gain_frequency_d: 120
    gain_amplitude_p: 10
    gain_amplitude_d: 0.75
  # Eqs. 37-38 on the HS cells' yaw signal. Its coefficients measured in this scene by
  # flycore.calibration.tunnel_gains(..., signal="hs") at 0.2 m/s on the mid-line:
  # 0.0200 per rad/s of yaw and 0.573 per m of offset. The gain -130 steers 1.35x as hard
  # per metre of offset as the tunnel preset (-60 x 0.919 = -55 rad/s per m; -96 here
  # would match it, and centred within 5 mm only after 2.3 s).
  tunnel:
    enabled: true
    gain: -130.0
    angle_threshold: 0.05
    rotation_gain: 0.0200
    position_gain: 0.573
