name: tunnel_visual_speed
description: "The tunnel preset with a sensory forward speed: the translation neuron's\
  \ forward_flow over its calibrated gain (flycore.calibration.forward_flow_gain) replaces\
  \ the ideal forward velocity; lateral velocity, altitude and rates stay ideal. The wall\
  \ checks are 50 mm (period 0.1 m, so 0.1\u20130.3 m/s is 1\u20133 Hz, below the H-R EMD's\
  \ temporal-frequency optimum; with the tunnel preset's 10 mm checks the response falls\
  \ past \u2248 0.1 m/s), Eq. 37's coefficients recalibrated for them by tunnel_gains\
  \ (window 0.5 s) and the steering gain scaled to keep the tunnel preset's gain per m of\
  \ offset (all measured on the mid-line at the start x). No derivative term on the forward velocity: the visual estimate flickers as\
  \ the checks pass, and its derivative upset the attitude."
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
    wall_checker: 0.05
controller:
  sensing:
    rates: ideal
    velocity: visual
    forward_flow_gain: 0.1533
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
    gain_d: 0.0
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
    gain: -230.0
    angle_threshold: 0.05
    rotation_gain: 0.01036
    position_gain: 0.2399
