name: hover
description: >
  Stable hovering: angular-rate control (PI, roll and yaw decoupled), forward and
  lateral velocity and altitude control from ideal sensors (true state low-passed over
  5 ms); the halteres run and are recorded.
duration: 2.0
initial:
  body_angle_deg: 45.0  # near the trimmed hovering body angle of the default fly
controller:
  sensing: {rates: ideal, time_constant: 0.005}
  angular_rate:
    gain_pitch: 0.008
    gain_yaw: -0.008
    gain_roll: -0.016
    integral_pitch: 0.6
    integral_yaw: -0.4
    integral_roll: -0.8
    # Inverse of the measured mode → torque map (docs/conventions.md): yaw commands
    # give pure yaw torque, roll commands pure roll torque.
    mixing: [[0.48864, -0.41596], [0.60073, 0.48864]]
  forward_velocity: {enabled: true, gain_p: -8.0, gain_d: -0.75, gain_i: -2.0, setpoint: 0.0}
  # Lateral velocity through banking (roll); the paper's choice is axis: yaw.
  lateral_velocity: {enabled: true, axis: roll, gain_p: -4.0, gain_d: -2.0, gain_i: -0.5,
                     setpoint: 0.0}
  altitude:
    enabled: true
    setpoint: 0.0
    gain_frequency_p: 1600
    gain_frequency_d: 120
    gain_amplitude_p: 10
    gain_amplitude_d: 0.75
