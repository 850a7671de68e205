# drum: a flycore scenario (`flycore run drum`).
# Copy this file to make your own.
# Fields and their ranges: flycore/scenario.py and docs/conventions.md; SI units,
# angles in degrees where a key ends in _deg. Any field can be overridden with
# --set dotted.path=value; fields left out keep their defaults.
name: drum
description: >
  Tethered fly in a rotating striped drum (open-loop optomotor stimulus): the drum turns
  at 2 rad/s; the wide-field neuron sets the yaw-rate set-point and the fly produces a
  yaw torque following the drum. Try --set body_motion.yaw_rate=-3 to turn the fly as
  well.
duration: 1.0
# The state at t = 0: position (m), velocity (m/s), angles in degrees.
initial:
  body_angle_deg: 0.0
body_motion:
  kind: prescribed
scene:
  factory: drum
scene_motion:
  yaw_rate: 2.0
sensors:
  vision: true
# Closed-loop control (flycore.control); set-points and gains have ranges (docs).
controller:
  # Eqs. 29-31: rate errors (rad/s) to the pitch, yaw, roll modes (rad per rad/s).
  angular_rate:
    gain_pitch: 0.008
    gain_yaw: -0.008
    gain_roll: -0.016
  # Eqs. 37-38: wide-field image motion to the yaw-rate set-point.
  tunnel:
    enabled: true
    gain: 20.0
