"""Inputs the controller tests share: mode limits wide enough not to clamp the laws under
test, and a perception of still air at the set-points (every signal zero)."""

LIMITS = {"stroke_mean": (-0.5, 0.5), "stroke_amplitude_difference": (-0.7, 0.7),
          "stroke_plane_difference": (-0.5, 0.5), "frequency_change": (-40.0, 40.0),
          "amplitude_change": (-0.7, 0.4)}
ZERO = {"roll_rate": 0.0, "pitch_rate": 0.0, "yaw_rate": 0.0, "forward_velocity": 0.0,
        "lateral_velocity": 0.0, "vertical_velocity": 0.0, "altitude": 0.0, "wfi": 0.0,
        "stripe_angle": 0.0}
