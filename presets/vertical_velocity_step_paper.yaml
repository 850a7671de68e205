# vertical_velocity_step_paper: a flycore scenario (`flycore run vertical_velocity_step_paper`).
# Copy this file to make your own.
# Fields and their ranges: flycore/scenario.py and docs/conventions.md; SI units,
# angles in degrees where a key ends in _deg. Any field can be overridden with
# --set dotted.path=value; fields left out keep their defaults.
name: vertical_velocity_step_paper
description: >
  Vertical-velocity step from hover to a 0.1 m/s climb on the paper's sensor chain
  (haltere estimates through G(s) into the P pitch-rate law), as in the paper's Fig 12.
  Throttle by the PI law of Eqs. 33-34, pitch rate by Eq. 30 on the haltere estimate
  through G(s) (Eq. 27), horizontal velocity by Eq. 32. The ideal-sensor version is
  `vertical_velocity_step`.
  Beyond the paper (docs/control.md, each switchable): the translational estimates are
  averaged over one wingbeat (controller.sensing.translation_window), the forward-velocity
  law carries an integral term that absorbs the estimator's wingbeat-ripple bias, the
  haltere estimates' sideslip term is removed with the lateral-velocity estimate
  (controller.sensing.sideslip_roll, sideslip_yaw), and the roll and yaw laws are the
  hover preset's structure (PI, decoupled by the measured mixing, lateral velocity by
  banking); every rate law carries a derivative (lead) term on the rate estimates,
  averaged over one wingbeat first (controller.angular_rate.derivative_*,
  controller.sensing.rate_window), which gives back the phase G(s) takes.
  Gains from flycore.analysis.choose_gains (docs/control.md).
duration: 1.5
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
    gain_pitch: 0.0137
    integral_pitch: 0.0   # Eq. 30: P, plus the lead below
    # Beyond the paper: a derivative (lead) term on the rate estimates, which
    # G(s) has lagged by ~80 deg at the pitch crossover (docs/control.md, Damping).
    derivative_pitch: 1.97e-4
    derivative_yaw: -7.45e-4
    derivative_roll: -1.13e-4
    gain_yaw: -0.0131
    gain_roll: -0.0121
    integral_yaw: -0.0714
    integral_roll: -0.461
    mixing: [[0.48864, -0.41596], [0.60073, 0.48864]]
  forward_velocity:
    enabled: true
    gain_p: -124.0
    gain_d: -1.00
    gain_i: -1360.0
    rate_limit: 6.0   # rad/s: a 0.3 m/s step would otherwise ask 37 rad/s (docs/control.md)
    setpoint: 0.0
  lateral_velocity: {enabled: true, axis: bank, gain_p: -4.34, gain_d: -2.47, gain_i: -0.649,
                     setpoint: 0.0}
  vertical_velocity:
    enabled: true
    setpoint: {kind: step, before: 0.0, after: 0.1, time: 0.1}
    gain_frequency_p: 200.0
    gain_frequency_i: 2000.0
    gain_amplitude_p: 1.0
    gain_amplitude_i: 10.0
