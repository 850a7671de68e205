"""Baseline wing kinematics, angle conventions and the deformation modes' geometry."""

import math

import numpy as np
import pytest

from flycore.kinematics import (
    DEFAULT_FOURIER,
    Baseline,
    ModeCommands,
    deformed_angles,
    fourier_samples,
    wing_rotation,
)


def test_default_baseline_is_a_drosophila_hovering_wingbeat():
    b = Baseline.from_fourier()
    phase = np.linspace(0, 1, 1000, endpoint=False)
    stroke, deviation, rotation = b(phase)
    print(f"stroke amplitude {math.degrees(2 * b.stroke_amplitude):.1f}°, "
          f"mean {math.degrees(b.stroke_mean):.1f}°")
    # Digitised free flight (paper Fig. 9): stroke ≈ −48…81°, rotation ≈ ±80°.
    assert math.degrees(stroke.min()) == pytest.approx(-47.9, abs=0.5)
    assert math.degrees(stroke.max()) == pytest.approx(80.9, abs=0.5)
    assert math.degrees(np.abs(rotation).max()) == pytest.approx(80, abs=3)
    # Downstroke (stroke increasing) with the leading edge forward: α > 0 (conventions).
    down = np.gradient(stroke) > 0
    assert np.mean(rotation[down] > 0) > 0.9


def test_baseline_is_smooth_and_periodic():
    b = Baseline.from_fourier()
    eps = 1e-9
    np.testing.assert_allclose(b(1 - eps), b(eps), atol=1e-6)
    np.testing.assert_allclose(b(3.25), b(0.25), atol=1e-12)
    # The spline reproduces the Fourier series between its knots.
    phase = np.array([0.1234, 0.5678, 0.9012])
    exact = fourier_samples(DEFAULT_FOURIER, 8192)[:, np.round(phase * 8192).astype(int)]
    np.testing.assert_allclose(b(np.round(phase * 8192) / 8192), exact, atol=1e-6)


def test_table_with_named_columns_gives_the_same_wingbeat(tmp_path):
    samples = np.degrees(fourier_samples(DEFAULT_FOURIER, 500))  # stroke, deviation, rotation
    table = np.column_stack([samples[0], -samples[2], samples[1]])  # φ, −α, θ as in yan_1
    path = tmp_path / "wingbeat.txt"
    np.savetxt(path, table)
    from_table = Baseline.from_table(path, ["stroke", "-rotation", "deviation"])
    phase = np.linspace(0, 1, 77, endpoint=False)
    np.testing.assert_allclose(from_table(phase), Baseline.from_fourier()(phase), atol=1e-4)


def test_table_with_wrong_columns_names_the_problem(tmp_path):
    path = tmp_path / "w.txt"
    np.savetxt(path, np.zeros((10, 3)))
    with pytest.raises(ValueError, match="3 columns, but kinematics.columns names 4"):
        Baseline.from_table(path, ["stroke", "rotation", "deviation", "skip"])
    with pytest.raises(ValueError, match="no 'deviation' column"):
        Baseline.from_table(path, ["stroke", "rotation", "skip"])


def test_wing_angles_follow_the_documented_conventions():
    # Left wing, horizontal stroke plane (β_sp = 0), columns: chord, span, normal.
    r = wing_rotation(0.0, 0.0, 0.0, 0.0, 1)
    np.testing.assert_allclose(r[:, 1], [0, 1, 0], atol=1e-12)  # span outward (+y)
    np.testing.assert_allclose(r[:, 0], [0, 0, 1], atol=1e-12)  # leading edge dorsal
    span = wing_rotation(0.3, 0.0, 0.0, 0.0, 1)[:, 1]
    assert span[0] > 0  # φ > 0: forward
    span = wing_rotation(0.0, 0.2, 0.0, 0.0, 1)[:, 1]
    assert span[2] > 0  # θ > 0: above the stroke plane
    chord = wing_rotation(0.0, 0.0, 0.4, 0.0, 1)[:, 0]
    assert chord[0] > 0  # α > 0: leading edge forward
    # Right wing: the mirror image through the sagittal plane.
    m = np.diag([1.0, -1.0, 1.0])
    for angles in [(0.3, 0.1, 0.5, 0.8), (-0.7, -0.2, -1.0, 0.4)]:
        left = wing_rotation(*angles, 1)
        right = wing_rotation(*angles, -1)
        np.testing.assert_allclose(right, m @ left @ m, atol=1e-12)
        assert np.linalg.det(right) == pytest.approx(1.0)


def test_stroke_plane_angle_tilts_the_stroke_plane_nose_down():
    beta = math.radians(47.5)
    span_fwd = wing_rotation(math.pi / 2, 0.0, 0.0, beta, 1)[:, 1]  # wing pointing forward
    np.testing.assert_allclose(span_fwd, [math.cos(beta), 0, -math.sin(beta)], atol=1e-12)


BASELINE = Baseline.from_fourier()


def _deformed(phase, modes, side=1):
    b = BASELINE
    return deformed_angles(b.coeffs, b.stroke_mean, b.stroke_amplitude, phase,
                           ModeCommands(**modes).as_array(), side)


def test_pitch_mode_shifts_the_mean_stroke_position():
    phase = np.linspace(0, 1, 400, endpoint=False)
    base = np.array([_deformed(p, {})[0][0] for p in phase])
    shifted = np.array([_deformed(p, {"stroke_mean": 0.1})[0][0] for p in phase])
    np.testing.assert_allclose(shifted - base, 0.1, atol=1e-12)


def test_yaw_and_throttle_modes_scale_the_stroke_amplitudes():
    b = Baseline.from_fourier()
    phase = np.linspace(0, 1, 2000, endpoint=False)

    def amplitude(modes, side):
        s = np.array([_deformed(p, modes, side)[0][0] for p in phase])
        return (s.max() - s.min()) / 2

    assert amplitude({"stroke_amplitude_difference": 0.2}, 1) == pytest.approx(
        b.stroke_amplitude + 0.1, abs=1e-3)
    assert amplitude({"stroke_amplitude_difference": 0.2}, -1) == pytest.approx(
        b.stroke_amplitude - 0.1, abs=1e-3)
    assert amplitude({"amplitude_change": 0.15}, -1) == pytest.approx(
        b.stroke_amplitude + 0.15, abs=1e-3)


def test_roll_mode_tilts_the_two_stroke_planes_oppositely():
    assert _deformed(0.3, {"stroke_plane_difference": 0.2}, 1)[2] == pytest.approx(0.1)
    assert _deformed(0.3, {"stroke_plane_difference": 0.2}, -1)[2] == pytest.approx(-0.1)


def test_mode_commands_are_clamped_to_their_limits():
    limits = {name: (-0.5, 0.5) for name in ModeCommands().__dict__}
    c = ModeCommands(stroke_mean=2.0, frequency_change=-9.0).clamped(limits)
    assert c.stroke_mean == 0.5 and c.frequency_change == -0.5
