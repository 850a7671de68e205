name: forward_step
description: 'Forward-velocity step from hover to 0.3 m/s (paper Fig. 11): the fly pitches
  forward, accelerates and pitches back to a steady body angle. Rate (PI), forward velocity
  and altitude control from ideal sensors; lateral velocity is left free (the roll/yaw PI
  holds the attitude).'
duration: 2.0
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
    setpoint:
      kind: step
      before: 0.0
      after: 0.3
      time: 0.1
  lateral_velocity:
    enabled: false
    axis: roll
    gain_p: -4.0
    gain_d: -2.0
    gain_i: -0.5
    setpoint: 0.0
  altitude:
    enabled: true
    setpoint: 0.0
    gain_frequency_p: 1600
    gain_frequency_d: 120
    gain_amplitude_p: 10
    gain_amplitude_d: 0.75
