"""Photoreceptors, EMDs, the wide-field neuron and the stripe detector (flycore.motion_vision).

The fly's pose is driven directly (position and head rotation per vision sample).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

from flycore.motion_vision import (
    EMDArray,
    Photoreceptors,
    Vision,
    VisionParams,
    WideFieldNeuron,
    delay_filter,
    lognormal_impulse,
    lognormal_support,
)
from flycore.rotations import rotation_from_euler
from flycore.scene import drum, tunnel

TUNNEL_WIDTH = 0.05  # m, the paper's 50 mm tunnel (§II.E.5 demo)
SPEED = 0.3  # m/s forward


def rot_z(a: float) -> np.ndarray:
    """Rotation about world z by a (rad): a yaw (flycore.rotations)."""
    return rotation_from_euler(0.0, 0.0, a)


def rot_y(a: float) -> np.ndarray:
    """Rotation about y by a (rad): nose-down for a > 0, so pitch = −a."""
    return rotation_from_euler(0.0, -a, 0.0)


# --------------------------------------------------------------------------- photoreceptors


@pytest.mark.parametrize("rate", [200.0, 500.0, 1000.0, 333.0])
def test_photoreceptor_impulse_response_peaks_at_tp_with_unit_dc_gain(rate: float) -> None:
    pr = Photoreceptors(1, rate)
    pr.step(np.zeros(1))  # start in the dark
    y = [pr.step(np.ones(1) if k == 0 else np.zeros(1))[0] for k in range(pr.taps.size + 5)]
    t_peak = np.argmax(y) / rate
    dc = float(pr.taps.sum())
    print(
        f"\n{rate:.0f} Hz: {pr.taps.size} taps, peak at {t_peak * 1e3:.1f} ms "
        f"(t_p = 15 ms), DC gain {dc:.6f}"
    )
    assert abs(t_peak - 0.015) <= 1.0 / rate
    assert dc == pytest.approx(1.0, abs=1e-6)
    # a steady input passes unchanged
    pr.reset()
    assert all(pr.step(np.full(1, 0.7))[0] == pytest.approx(0.7, abs=1e-6) for _ in range(40))


def test_photoreceptor_fir_covers_999_per_mille_of_the_area() -> None:
    t_end = lognormal_support()
    area, _ = integrate.quad(lognormal_impulse, 0, t_end, points=[0.015])
    total, _ = integrate.quad(lognormal_impulse, 0, 1.0, points=[0.015], limit=200)
    print(f"\nsupport {t_end * 1e3:.1f} ms holds {area / total:.5f} of the area")
    assert area / total == pytest.approx(0.999, abs=1e-4)
    assert Photoreceptors(1, 500.0).times[-1] >= t_end


def test_default_photoreceptor_has_the_papers_log_normal_shape() -> None:
    """Eq. 14 with t_p = 15 ms, σ = 0.32 (paper), by hand: V(10 ms) = 0.44810,
    V(20 ms) = 0.66757, V(30 ms) = 0.09576 of the peak. At 1 kHz taps sit on whole ms."""
    taps = Photoreceptors(1, 1000.0).taps.astype(np.float64)
    ratios = taps[[10, 20, 30]] / taps[15]
    print(f"\ntap ratios at 10, 20, 30 ms: {ratios.round(5)}")
    np.testing.assert_allclose(ratios, [0.44810, 0.66757, 0.09576], atol=2e-5)


def test_vision_defaults_use_the_papers_time_constants(drum_vision: Vision) -> None:
    """The chain a scenario builds (500 Hz): photoreceptor V(30 ms)/V(10 ms) = 0.21369 and
    EMD delay pole e^(−2 ms/35 ms) = 0.944459, by hand from t_p, σ and τ of the paper."""
    taps = drum_vision.photoreceptors.taps.astype(np.float64)
    assert taps[15] / taps[5] == pytest.approx(0.21369, abs=1e-5)
    assert drum_vision.emds.coefficients[0] == pytest.approx(0.944459, abs=1e-6)


# --------------------------------------------------------------------------- EMDs


def test_delay_filter_is_the_exact_first_order_discretisation() -> None:
    for rate in (200.0, 500.0, 2000.0):
        a, b, c, d = delay_filter(0.035, rate)
        assert a == pytest.approx(math.exp(-1 / (rate * 0.035)), rel=1e-12)
        assert (b, c, d) == pytest.approx((1 - a, 1.0, 0.0))


def test_default_emd_delay_decays_with_the_papers_35_ms() -> None:
    """Receptor A steps 0 → 1 while B stays at 1: V'_A V_B − V_A V'_B = −e^(−t/τ) exactly
    at the samples (the delay is one sample behind its input), τ = 35 ms (Eq. 15)."""
    rate = 1000.0
    emd = EMDArray(np.array([[0, 1]]), rate)
    emd.step(np.array([0.0, 1.0]))
    out = np.array([emd.step(np.array([1.0, 1.0]))[0] for _ in range(120)])
    expected = -np.exp(-np.arange(120) / rate / 0.035)
    print(f"\nEMD step: at 35 ms {out[35]:.6f} (−1/e = {-math.exp(-1):.6f})")
    np.testing.assert_allclose(out, expected, atol=1e-6)  # float32


def drifting_grating_emd(speed_deg_s: float, rate: float = 500.0) -> float:
    """Mean output of one EMD (A → B, 7° apart) under a 30° sine grating, over whole periods
    after 0.2 s (the DC × contrast terms of Eq. 16 average out only over whole periods)."""
    pr = Photoreceptors(2, rate)
    emd = EMDArray(np.array([[0, 1]]), rate)
    x = np.radians([0.0, 7.0])
    out = []
    period = math.radians(30.0) / math.radians(abs(speed_deg_s))
    for k in range(round((0.2 + 3 * period) * rate)):
        phase = 2 * math.pi * (x - math.radians(speed_deg_s) * k / rate) / math.radians(30.0)
        out.append(emd.step(pr.step(0.5 + 0.4 * np.sin(phase)))[0])
    return float(np.mean(out[int(0.2 * rate) :]))


def test_emd_sign_reverses_with_the_direction_of_a_drifting_grating() -> None:
    fwd, back = drifting_grating_emd(+90.0), drifting_grating_emd(-90.0)
    print(f"\nEMD A→B, 30° grating at ±90°/s (3 Hz): {fwd:+.4e} / {back:+.4e}")
    assert fwd > 0 > back
    assert fwd == pytest.approx(-back, rel=0.05)


# --------------------------------------------------------------------------- wide field


@pytest.fixture(scope="module")
def drum_vision() -> Vision:
    return Vision(drum(radius=0.1, n_stripes=12), VisionParams(face_size=32))


@pytest.fixture(scope="module")
def tunnel_vision() -> Vision:
    return Vision(tunnel(width=TUNNEL_WIDTH), VisionParams(face_size=32))


def test_wide_field_neuron_pools_500_symmetric_yaw_sensitive_emds(drum_vision: Vision) -> None:
    wf = drum_vision.wide_field
    eye = drum_vision.eye
    mid = eye.axes[eye.edges[wf.selected, 0]] + eye.axes[eye.edges[wf.selected, 1]]
    el = np.degrees(np.arcsin(mid[:, 2] / np.linalg.norm(mid, axis=1)))
    print(
        f"\nwide field: {wf.n_selected} EMDs, |elevation| ≤ {np.abs(el).max():.1f}°, "
        f"{np.sum(wf.signs > 0)} with A→B counter-clockwise"
    )
    assert wf.n_selected == 500
    assert np.abs(el).max() < 60
    mirror = WideFieldNeuron(eye.axes * np.array([1, -1, 1]), eye.edges)
    assert mirror.n_selected == 500


def spin(vision: Vision, yaw_rate: float, duration: float = 0.3, position=(0.0, 0.0, 0.0)):
    vision.reset()
    n = round(duration / vision.dt)
    w = [
        vision.step(np.asarray(position), rot_z(yaw_rate * k * vision.dt))["wfi"] for k in range(n)
    ]
    return float(np.mean(w[round(0.1 / vision.dt) :]))  # settled: after 0.1 s (≈ 3τ)


def test_wide_field_output_reverses_with_rotation_direction(drum_vision: Vision) -> None:
    # 2 rad/s past 30° stripes: 3.8 Hz, near the EMD optimum 1/(2πτ) = 4.5 Hz
    left, right = spin(drum_vision, +2.0), spin(drum_vision, -2.0)
    print(f"\ndrum, yaw_rate +2 rad/s (turning left): wfi {left:+.4f}; −2 rad/s: {right:+.4f}")
    assert left < 0 < right  # wfi ∝ −yaw_rate (Eq. 37)
    assert left == pytest.approx(-right, rel=0.1)
    # docs/sensors.md, three decimals (face 32, 0.1–0.3 s): −0.119 / +0.120.
    assert (left, right) == pytest.approx((-0.119, 0.120), abs=0.0005)


def test_wide_field_output_is_rate_independent(drum_vision: Vision) -> None:
    out = {}
    for rate in (250.0, 1000.0):
        v = Vision(drum(), VisionParams(face_size=32, rate=rate))
        out[rate] = spin(v, -2.0)
    out[500.0] = spin(drum_vision, -2.0)
    print(
        "\nwfi at −2 rad/s by vision rate: "
        + ", ".join(f"{k:.0f} Hz {v:.4f}" for k, v in out.items())
    )
    assert out[250.0] == pytest.approx(out[500.0], rel=0.1)
    assert out[1000.0] == pytest.approx(out[500.0], rel=0.1)


def fly_down_tunnel(vision: Vision, p: float, duration: float = 0.3) -> float:
    vision.reset()
    n = round(duration / vision.dt)
    w = []
    for k in range(n):
        x = 0.35 + SPEED * k * vision.dt
        w.append(vision.step(np.array([x, p, 0.025]), np.eye(3))["wfi"])
    return float(np.mean(w[round(0.1 / vision.dt) :]))


def test_wide_field_is_near_zero_mid_tunnel_and_signals_lateral_position(
    tunnel_vision: Vision,
) -> None:
    # Comparable rotation: ω = v/(w/2) = 12 rad/s gives the same angular speed on the nearest
    # wall point as flying at v mid-tunnel (and so the same temporal frequency there).
    omega = SPEED / (TUNNEL_WIDTH / 2)
    rot = abs(spin(tunnel_vision, omega, position=(0.5, 0.0, 0.025)))
    centre = fly_down_tunnel(tunnel_vision, 0.0)
    left = fly_down_tunnel(tunnel_vision, +0.01)
    right = fly_down_tunnel(tunnel_vision, -0.01)
    print(
        f"\ntunnel {TUNNEL_WIDTH * 1e3:.0f} mm at {SPEED} m/s: centre {centre:+.2e}, "
        f"p = +10 mm {left:+.2e}, p = −10 mm {right:+.2e}; rotation {omega:.0f} rad/s "
        f"{rot:.2e}; |centre|/rotation = {abs(centre) / rot:.4f}"
    )
    assert abs(centre) < 0.1 * rot
    assert left > 0 > right  # Eq. 37: + c·p, p > 0 to the left
    assert abs(left) > 10 * abs(centre)
    # docs/sensors.md at its stated figures: 0.0014 of the rotation's response, ±1.4e-3.
    assert abs(centre) / rot == pytest.approx(0.0014, abs=0.00005)
    assert (left, right) == pytest.approx((1.4e-3, -1.4e-3), abs=0.05e-3)


@pytest.mark.parametrize("pitch_deg", [0.0, 30.0])
def test_stripe_detector_recovers_yaw_relative_to_the_tunnel(
    tunnel_vision: Vision, pitch_deg: float
) -> None:
    errors = []
    for yaw_deg in (-50, -30, -12, 0, 7, 20, 40, 65):
        for p in (0.0, 0.012, -0.008):
            R = rot_z(math.radians(yaw_deg)) @ rot_y(-math.radians(pitch_deg))  # nose up
            sigma = tunnel_vision.step(np.array([0.5, p, 0.025]), R)["stripe_angle"]
            errors.append(math.degrees(sigma) + yaw_deg)  # σ = −ψ
    err = np.abs(errors)
    print(
        f"\nstripe angle, pitch {pitch_deg:.0f}°: |σ + ψ| max {err.max():.2f}°, "
        f"mean {err.mean():.2f}° over {len(err)} poses"
    )
    assert err.max() < 1.3  # docs/sensors.md: within 1.3° over the 24 poses


def test_stripe_angle_is_nan_without_a_stripe(drum_vision: Vision) -> None:
    assert math.isnan(drum_vision.step(np.zeros(3), np.eye(3))["stripe_angle"])
