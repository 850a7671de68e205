name: gust_robustness
description: >
  Gust robustness of hover: a horizontal step gust (paper Eq. 28) at 0.1 s, over its
  speed and the direction it blows towards (0° = +x, the way the fly faces; 90° = +y,
  to its left).
base: hover
set:
  duration: 0.6
  record.interval: 0.001
axes:
  - {name: amplitude, values: [0.1, 0.2, 0.3, 0.4, 0.5]}          # m/s
  - {name: direction_deg, values: [0, 45, 90, 135, 180, 225, 270, 315]}
derived:
  wind.gusts: >-
    [{'kind': 'step', 'start': 0.1,
      'velocity': [amplitude * cos(radians(direction_deg)),
                   amplitude * sin(radians(direction_deg)), 0]}]
metrics:
  altitude_loss: {kind: max_deviation, signal: z, after: 0.1, direction: below}  # m
  drift: {kind: distance_flown, after: 0.1}                                     # m
  speed_error: {kind: rms, signal: vy, after: 0.1}                              # m/s
  diverged: {kind: diverged, max_tilt_deg: 90}
