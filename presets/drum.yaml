name: drum
description: 'Tethered fly in a rotating striped drum (open-loop optomotor stimulus): the
  drum turns at 2 rad/s; the wide-field neuron sets the yaw-rate set-point and the fly produces
  a yaw torque following the drum. Try --set body_motion.yaw_rate=-3 to turn the fly as well.'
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
controller:
  angular_rate:
    gain_pitch: 0.008
    gain_yaw: -0.008
    gain_roll: -0.016
  tunnel:
    enabled: true
    gain: 20.0
