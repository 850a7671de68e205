# pitch_rate_sine_paper: a flycore scenario (`flycore run pitch_rate_sine_paper`).
# Copy this file to make your own.
# Fields and their ranges: flycore/scenario.py and docs/conventions.md; SI units,
# angles in degrees where a key ends in _deg. Any field can be overridden with
# --set dotted.path=value; fields left out keep their defaults.
name: pitch_rate_sine_paper
description: >
  Tracking of a sinusoidal pitch-rate command (6 rad/s, 3 Hz) on the paper's sensor
  chain, as in the paper's Fig 10: the P pitch-rate law (Eq. 30) on the haltere estimate
  (Eq. 22) through G(s) (Eq. 27), with altitude hold and no forward-velocity loop, so the
  body angle wanders while it tracks. The ideal-sensor version is `pitch_rate_sine`.
  Beyond the paper (docs/control.md, each switchable): the command passes the same G(s)
  before it meets the estimate (controller.angular_rate.command_filter), the
  translational estimates are averaged over one wingbeat, the haltere estimates'
  sideslip term is removed with the lateral-velocity estimate
  (controller.sensing.sideslip_roll, sideslip_yaw), and the roll and yaw laws are the
  hover preset's structure (PI, decoupled by the measured mixing, lateral velocity by
  banking); every rate law carries a derivative (lead) term on the rate estimates,
  averaged over one wingbeat first (controller.angular_rate.derivative_*,
  controller.sensing.rate_window), which gives back the phase G(s) takes.
  Pitch gain from the linear model's tracking response (docs/control.md).
duration: 1.0
initial:
  body_angle_deg: 45.0
  start: trimmed   # the ripple's own velocity at t = 0: no start-up kick (docs/control.md)
halteres:
  response: paper      # G(s) of Eq. 27
  pitch_method: eq22   # Eq. 22 pointwise
controller:
  sensing:
    rates: halteres
    time_constant: 0.005
    translation_window: 0.005
    rate_window: 0.005   # the wingbeat's mean rate: no ripple into the derivative
    # The sideslip the Coriolis estimates rectify (roll, yaw; rad/s per m/s), measured
    # hovering by flycore.analysis.haltere_feedthrough; without it the fly is laterally
    # unstable (docs/control.md).
    sideslip_roll: 10.4
    sideslip_yaw: -13.1
  angular_rate:
    gain_pitch: 0.009
    integral_pitch: 0.125   # on the sensed attitude, not the biased rate (below)
    # Beyond the paper: a derivative (lead) term on the rate estimates, which
    # G(s) has lagged by ~80 deg at the pitch crossover (docs/control.md, Damping).
    derivative_pitch: 1.4e-4
    derivative_yaw: -7.45e-4
    derivative_roll: -1.13e-4
    gain_yaw: -0.0131
    gain_roll: -0.0121
    integral_yaw: -0.0714
    integral_roll: -0.461
    mixing: [[0.48864, -0.41596], [0.60073, 0.48864]]
    pitch_integral: attitude   # ∫ω* dt − (θ̂ − θ̂₀): the visual horizon's (docs/control.md)
    setpoint_pitch_rate: {kind: sine, amplitude: 6.0, frequency: 3.0}
    command_filter: paper   # the command through G(s)/G(0), as the estimate
  forward_velocity: {enabled: false}
  lateral_velocity: {enabled: true, axis: bank, gain_p: -4.34, gain_d: -2.47, gain_i: -0.649,
                     setpoint: 0.0}
  altitude:
    enabled: true
    setpoint: 0.0
    gain_frequency_p: 1600
    gain_frequency_d: 120
    gain_amplitude_p: 10
    gain_amplitude_d: 0.75
