# drum_lptc: a flycore scenario (`flycore run drum_lptc`).
# Copy this file to make your own.
# Fields and their ranges: flycore/scenario.py and docs/conventions.md; SI units,
# angles in degrees where a key ends in _deg. Any field can be overridden with
# --set dotted.path=value; fields left out keep their defaults.
name: drum_lptc
description: >
  The drum preset with the visual system of the 2008 model (docs/sensors.md):
  Drosophila's measured eye (Buchner 1971, 1,398 ommatidia), fsee's motion detectors and
  the HS/VS bank; the yaw-rate set-point comes from the HS cells (left minus right)
  instead of the single wide-field neuron. The drum turns at 2 rad/s and the tethered
  fly's yaw command and torque follow it.
duration: 1.0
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
eye:
  map: buchner1971
motion_vision:
  preset: fsee2008
  lptc: true
controller:
  sensing:
    wide_field: hs
  # Eqs. 29-31: rate errors (rad/s) to the pitch, yaw, roll modes (rad per rad/s).
  angular_rate:
    gain_pitch: 0.008
    gain_yaw: -0.008
    gain_roll: -0.016
  # Eqs. 37-38 on the HS signal: GAIN_PLACEHOLDER
  tunnel:
    enabled: true
    gain: 20.0
