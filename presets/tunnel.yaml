name: tunnel
description: "Visually guided flight up a 50 mm wide tunnel with checkered walls and a blue\
  \ overhead stripe (paper Fig. 13): the wide-field neuron steers through the yaw-rate set-point\
  \ (Eqs. 37\u201338), the stripe detector gives \u03C3; lateral velocity through banking\
  \ keeps the turns coordinated. Forward speed, altitude and rates from ideal sensors. The\
  \ halteres are off: this preset's rates are ideal, and the haltere block (10 kHz) would\
  \ cost a quarter of the run time (real-time factor 1.04 with it, 1.41 without)."
duration: 1.5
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
sensors:
  vision: true
  halteres: false
scene:
  factory: tunnel
  options:
    width: 0.05
    length: 1.0
    height: 0.05
    wall_checker: 0.01
controller:
  sensing:
    rates: ideal
    time_constant: 0.005
  angular_rate:
    gain_pitch: 0.008
    gain_yaw: -0.008
    gain_roll: -0.016
    integral_pitch: 0.6
    integral_yaw: -0.4
    integral_roll: -0.8
    mixing:
    - - 0.48864
      - -0.41596
    - - 0.60073
      - 0.48864
  forward_velocity:
    enabled: true
    gain_p: -8.0
    gain_d: -0.75
    gain_i: -2.0
    setpoint: 0.2
  lateral_velocity:
    enabled: true
    axis: roll
    gain_p: -4.0
    gain_d: -2.0
    gain_i: -0.5
    setpoint: 0.0
  altitude:
    enabled: true
    setpoint: 0.025
    gain_frequency_p: 1600
    gain_frequency_d: 120
    gain_amplitude_p: 10
    gain_amplitude_d: 0.75
  tunnel:
    enabled: true
    gain: -60.0
    angle_threshold: 0.05
    rotation_gain: 0.0147
    position_gain: 0.919
