# hover_halteres: a flycore scenario (`flycore run hover_halteres`).
# Copy this file to make your own.
# Fields and their ranges: flycore/scenario.py and docs/conventions.md; SI units,
# angles in degrees where a key ends in _deg. Any field can be overridden with
# --set dotted.path=value; fields left out keep their defaults.
name: hover_halteres
description: >
  Stable hovering with the angular rates sensed by the simulated halteres (Coriolis
  estimator, Eqs. 17-26; pitch by Eq. 22) through a fast first-order neural response
  (tau = 7 ms) instead of the paper's G(s) (hover_paper flies on G(s)). Forward and
  lateral velocity and altitude come from the ideal sensors (true state low-passed over
  5 ms, averaged over one wingbeat). The haltere estimator rectifies the wingbeat's body
  ripple into a constant pitch-rate bias of about -0.74 rad/s, so the pitch-rate law is
  P only (an integral would ramp on the bias) and the stiff forward-velocity loop
  carries the integral action that absorbs it. As in the paper-chain presets (each
  switchable, docs/control.md): the rate estimates are averaged over one wingbeat and
  carry a small derivative (lead) term, the haltere estimates' sideslip term is removed
  with the lateral-velocity estimate, lateral velocity banks about the horizontal axis,
  and the start is trimmed. Rate and velocity gains from flycore.analysis.choose_gains
  (docs/control.md). Measured: max distance from the start 5.5 mm over 2 s.
duration: 2.0
# The state at t = 0: position (m), velocity (m/s), angles in degrees.
initial:
  body_angle_deg: 45.0  # near the trimmed hovering body angle of the default fly
  start: trimmed   # the ripple's own velocity at t = 0: no start-up kick (docs/control.md)
halteres:
  response: first_order
  response_time_constant: 0.007
# Closed-loop control (flycore.control); set-points and gains have ranges (docs).
controller:
  # Where the estimates come from: halteres or ideal (true state low-passed) rates.
  sensing:
    rates: halteres
    time_constant: 0.005
    translation_window: 0.005
    rate_window: 0.005   # the wingbeat's mean rate: no ripple into the derivative
    # The sideslip the Coriolis estimates rectify (roll, yaw; rad/s per m/s), measured
    # hovering by flycore.analysis.haltere_feedthrough (docs/control.md).
    sideslip_roll: 10.4
    sideslip_yaw: -13.1
  # Eqs. 29-31: rate errors (rad/s) to the pitch, yaw, roll modes (rad per rad/s).
  angular_rate:
    gain_pitch: 0.00237
    gain_yaw: -0.00351
    gain_roll: -0.00463
    integral_pitch: 0.0   # the haltere pitch-rate bias would make it drift
    integral_yaw: -0.0899
    integral_roll: -0.547
    derivative_pitch: 4.74e-6
    derivative_roll: -9.14e-6
    # Inverse of the measured mode → torque map (docs/conventions.md): yaw commands
    # give pure yaw torque, roll commands pure roll torque.
    mixing: [[0.48864, -0.41596], [0.60073, 0.48864]]
  # Eq. 32: forward-velocity error (m/s) to the pitch-rate set-point.
  forward_velocity: {enabled: true, gain_p: -34.5, gain_d: -3.53, gain_i: -702.0, setpoint: 0.0}
  # Lateral velocity by banking about the horizontal axis; the paper's choice is axis: yaw.
  lateral_velocity: {enabled: true, axis: bank, gain_p: -1.54, gain_d: -2.39, gain_i: -1.59,
                     setpoint: 0.0}
  # Eqs. 35-36: altitude error (m) to wingbeat frequency (Hz) and amplitude (rad).
  altitude:
    enabled: true
    setpoint: 0.0
    gain_frequency_p: 1600
    gain_frequency_i: 5000
    gain_frequency_d: 120
    gain_amplitude_p: 10
    gain_amplitude_d: 0.75
