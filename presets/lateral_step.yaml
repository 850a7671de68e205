name: lateral_step
description: "Lateral-velocity step from hover to 0.1 m/s to the left (paper \xA7II.E.3),\
  \ through banking. Ideal sensors."
duration: 1.5
initial:
  body_angle_deg: 45.0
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
    setpoint: 0.0
  lateral_velocity:
    enabled: true
    axis: roll
    gain_p: -4.0
    gain_d: -2.0
    gain_i: -0.5
    setpoint:
      kind: step
      before: 0.0
      after: 0.1
      time: 0.1
  altitude:
    enabled: true
    setpoint: 0.0
    gain_frequency_p: 1600
    gain_frequency_d: 120
    gain_amplitude_p: 10
    gain_amplitude_d: 0.75
