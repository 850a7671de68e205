name: pitch_rate_sine
description: Tracking of a sinusoidal pitch-rate command (6 rad/s, 3 Hz) by the angular-velocity
  controller (paper Fig. 10), with altitude hold. Ideal rate sensing.
duration: 1.0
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
    setpoint_pitch_rate:
      kind: sine
      amplitude: 6.0
      frequency: 3.0
  forward_velocity:
    enabled: false
    gain_p: -8.0
    gain_d: -0.75
    gain_i: -2.0
    setpoint: 0.0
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
