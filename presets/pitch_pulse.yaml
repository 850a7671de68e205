# pitch_pulse: a flycore scenario (`flycore run pitch_pulse`).
# Copy this file to make your own.
# Fields and their ranges: flycore/scenario.py and docs/conventions.md; SI units,
# angles in degrees where a key ends in _deg. Any field can be overridden with
# --set dotted.path=value; fields left out keep their defaults.
name: pitch_pulse
description: >
  A nose-up torque pulse of 5 ms, sized to knock the fly by about 40 deg in pitch, as the
  magnetic pulses of Whitehead et al. (2015, J. Exp. Biol. 218:3508) did: freely flying
  flies corrected it in 29 +- 8 ms. Hovering on the paper's sensor chain (`hover_paper`:
  haltere Coriolis estimates through G(s), the P pitch-rate law with its lead); the
  paper's laws reproduce the correction time (docs/control.md, "Reflexes").
duration: 0.3
# 1.15e-8 N·m for 5 ms is an angular impulse of 5.75e-11 N·m·s: about the body's pitch
# axis (inertia 4.62e-13 kg·m², `flycore info`) that would spin the body at 124 rad/s
# if nothing resisted; the wings' aerodynamic damping and the reflex stop it at ≈ 37°
# (12 ms after the pulse's start). Sized by runs: 1e-8 N·m gave 32°, 1.3e-8 N·m 43°.
perturbations:
- {axis: pitch, torque: 1.15e-8, start: 0.1, duration: 0.005}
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
  altitude:
    enabled: true
    setpoint: 0.0
    gain_frequency_p: 1600
    gain_frequency_d: 120
    gain_amplitude_p: 10
    gain_amplitude_d: 0.75
