"""The HS/VS bank (flycore.lptc) and the fsee2008 detectors, against independent references:
cosine tuning to self-rotation about horizontal axes (Krapp & Hengstenberg 1996's rotation
matched filters), HS sign and pitch rejection, and the Hassenstein–Reichardt closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flycore.eye_map import buchner1971
from flycore.lptc import COLUMNS, HS_CELLS, VS_CELLS, LPTCBank, column, hs_yaw_signal
from flycore.motion_vision import DETECTOR_PRESETS, EMDArray, Vision, VisionParams
from flycore.rotations import exp_so3
from flycore.scenario import ScenarioError, load, validate
from flycore.scene import BoxPrimitive, RandomTexture, Scene

SPEED = 0.5  # rad/s: image speeds well below the EMD optimum (linear range), see below
# A room 2 m across, random grey cells of 0.2 m (≈ 11° at 1 m, twice Δφ): at 0.5 rad/s
# (29°/s) the cells pass at ≈ 2.6 Hz, below the EMD's 4.5 Hz optimum.
ROOM = Scene(primitives=[BoxPrimitive(half_sizes=(1.0, 1.0, 1.0), inside=True,
                                      texture=RandomTexture(cell_size=0.2, seed=3,
                                                            grey_levels=True))])


@pytest.fixture(scope="module")
def vision() -> Vision:
    fsee = DETECTOR_PRESETS["fsee2008"]
    params = VisionParams(face_size=32, t_p=fsee["t_p"], sigma=fsee["sigma"], tau=fsee["tau"])
    return Vision(ROOM, params, eye_map="buchner1971", lptc=True)


def mean_response(vision: Vision, axis, duration: float = 0.6, settle: float = 0.2):
    """Each cell's mean output (dict) while the fly turns about ``axis`` (head frame, unit)
    at SPEED from the room's centre, after ``settle`` s."""
    vision.reset()
    rows = []
    for n in range(round(duration * vision.params.rate)):
        t = n / vision.params.rate
        out = vision.step(np.zeros(3), exp_so3(np.asarray(axis, float) * SPEED * t))
        if t >= settle:
            rows.append([out[c] for c in COLUMNS])
    return dict(zip(COLUMNS, np.mean(rows, axis=0), strict=True))


@pytest.fixture(scope="module")
def horizontal_tuning(vision: Vision):
    angles = np.radians(np.arange(0.0, 360.0, 30.0))
    return angles, [mean_response(vision, (math.cos(a), math.sin(a), 0.0)) for a in angles]


def test_each_vs_cell_is_cosine_tuned_about_its_design_axis(vision, horizontal_tuning):
    # A linear sum of motion detectors answers a rotation Ω by a linear function of Ω, so
    # over axes in the horizontal plane at angle ψ it is A cos(ψ − ψ₀): fit ψ₀, compare it
    # with the cell's design axis.
    angles, responses = horizontal_tuning
    basis = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    design = {c.column: c.axis for c in vision.lptc.cells}
    worst_axis = worst_residual = 0.0
    for name in VS_CELLS:
        for side in ("left", "right"):
            col = column(name, side)
            r = np.array([resp[col] for resp in responses])
            coef, *_ = np.linalg.lstsq(basis, r, rcond=None)
            fitted = math.atan2(coef[1], coef[0])
            ax = design[col]
            assert abs(ax[2]) < 1e-12  # designed about a horizontal axis
            error = abs(math.degrees(np.angle(np.exp(1j * (fitted - math.atan2(ax[1], ax[0]))))))
            residual = np.sqrt(np.mean((r - basis @ coef) ** 2)) / np.hypot(*coef)
            print(f"{col}: fitted {math.degrees(fitted):7.1f}°, off {error:4.1f}°, "
                  f"rms residual {residual:.3f} of the amplitude")
            worst_axis, worst_residual = max(worst_axis, error), max(worst_residual, residual)
            assert error < 10.0
            assert residual < 0.15  # a cosine, not just a peak in the right place
    print(f"worst: {worst_axis:.1f}° off, residual {worst_residual:.3f}")


def test_vs_cells_are_excited_by_downward_motion_in_their_field(vision, horizontal_tuning):
    # VS1 (frontal field) is excited by the fly pitching nose-up (the frontal image moves
    # down); the left lateral VS cells by a roll with ω_x > 0, which lifts the left side so
    # that the left image moves down (docs/conventions.md).
    angles, responses = horizontal_tuning
    nose_up = mean_response(vision, (0.0, -1.0, 0.0))  # pitch_rate = −ω_y > 0
    assert nose_up[column("vs1", "left")] > 0 and nose_up[column("vs1", "right")] > 0
    lift_left = responses[0]  # ω along +x
    assert lift_left[column("vs7", "left")] > 0 > lift_left[column("vs7", "right")]


def test_hs_cells_answer_yaw_with_their_preferred_sign_and_not_pitch(vision):
    # Left HS cells prefer front-to-back motion on the left eye: the fly yawing right
    # (ω_z < 0). Pitch moves the image vertically in front and behind but horizontally on
    # the dorsal and ventral sides, where HSN and HSS look; they must not answer it.
    right_turn = mean_response(vision, (0.0, 0.0, -1.0))
    left_turn = mean_response(vision, (0.0, 0.0, 1.0))
    nose_up = mean_response(vision, (0.0, -1.0, 0.0))
    nose_down = mean_response(vision, (0.0, 1.0, 0.0))
    for name in HS_CELLS:
        for side, sign in (("left", 1.0), ("right", -1.0)):
            col = column(name, side)
            yaw = 0.5 * (right_turn[col] - left_turn[col])
            pitch = 0.5 * (nose_up[col] - nose_down[col])
            print(f"{col}: yaw (right turn) {yaw:+.2e}, pitch {pitch:+.2e} "
                  f"({abs(pitch / yaw):.2f} of yaw)")
            assert sign * right_turn[col] > 0 and sign * left_turn[col] < 0
            assert abs(pitch) < 0.2 * abs(yaw)
    # The controllers' yaw signal has the wide-field neuron's sign: > 0 turning right.
    assert hs_yaw_signal(right_turn) > 0 > hs_yaw_signal(left_turn)


def test_bank_cells_sum_their_own_eye_and_mirror_each_other() -> None:
    vision = Vision(Scene(), VisionParams(face_size=4), eye_map="buchner1971", lptc=True)
    bank, lat = vision.lptc, vision.eye
    edge_side = buchner1971().side[lat.edges[:, 0]]
    for i, cell in enumerate(bank.cells):
        assert np.all(bank.weights[i][edge_side != cell.side] == 0)
        assert np.abs(bank.weights[i]).sum() == pytest.approx(1.0, rel=1e-5)
    # The right eye's edges are the left's shifted by 699, so mirror cells share weights.
    n = len(lat.edges) // 2
    for name in HS_CELLS + VS_CELLS:
        i, j = bank.columns.index(column(name, "left")), bank.columns.index(column(name, "right"))
        np.testing.assert_allclose(bank.weights[i][:n], bank.weights[j][n:], atol=1e-7)


def test_bank_runs_on_the_papers_eye_too() -> None:
    vision = Vision(ROOM, VisionParams(face_size=8), lptc=True)
    assert isinstance(vision.lptc, LPTCBank) and vision.eye.n_ommatidia == 642
    out = vision.step(np.zeros(3), np.eye(3))
    assert set(COLUMNS) <= set(out) and len(COLUMNS) == 26


def test_emd_optimum_matches_the_hassenstein_reichardt_closed_form() -> None:
    # Two receptors see a sine grating, phase lag Δ; with the first-order low-pass delay
    # H = 1/(1 + jωτ) the mean of V'_A V_B − V_A V'_B is m² sin Δ · ωτ/(1 + ω²τ²), which
    # peaks at ω = 1/τ: f = 1/(2πτ) = 4.547 Hz for τ = 35 ms.
    # At the default vision rate, 500 Hz (the delay discretised by zero-order hold).
    tau, rate, m, lag = 0.035, 500.0, 0.3, math.radians(40.0)
    freqs = np.linspace(1.0, 12.0, 45)
    measured = []
    for f in freqs:
        emd = EMDArray(np.array([[0, 1]]), rate, tau)
        t = np.arange(round(4.0 * rate)) / rate
        out = np.array([emd.step(np.array([1 + m * math.sin(2 * math.pi * f * ti),
                                           1 + m * math.sin(2 * math.pi * f * ti - lag)]))[0]
                        for ti in t])
        whole = math.floor(2.0 * f) / f  # the mean over whole periods of the last 2 s
        measured.append(out[t >= t[-1] + 1 / rate - whole].mean())
    measured = np.array(measured)
    w = 2 * math.pi * freqs
    closed = m**2 * math.sin(lag) * w * tau / (1 + (w * tau) ** 2)
    # The closed form is continuous; the 500 Hz zero-order-hold delay is within 3.2 % of it.
    gap = np.abs(measured - closed).max() / closed.max()
    print(f"\nmax |measured − closed form| / peak: {gap:.4f}")
    assert gap < 0.05
    k = int(np.argmax(measured))  # parabola through the peak and its neighbours
    y0, y1, y2 = measured[k - 1:k + 2]
    peak = freqs[k] + 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2) * (freqs[1] - freqs[0])
    print(f"optimum {peak:.3f} Hz vs 1/(2πτ) = {1 / (2 * math.pi * tau):.3f} Hz")
    assert peak == pytest.approx(1 / (2 * math.pi * 0.035), rel=0.03)


def test_fsee2008_preset_sets_the_detectors_and_refuses_a_conflict() -> None:
    doc = load("drum").model_dump(mode="json")
    doc["motion_vision"] = {"preset": "fsee2008"}
    s = validate(doc)
    # Juusola & Hardie 2001 via fsee: t_p 20 ms, σ 0.355; EMD τ 35 ms.
    assert (s.vision.t_p, s.vision.sigma, s.vision.tau) == (0.020, 0.355, 0.035)
    assert validate(s.model_dump(mode="json")).vision.t_p == 0.020  # a dumped document
    doc["vision"]["t_p"] = 0.03
    with pytest.raises(ScenarioError, match="t_p"):
        validate(doc)
    assert load("drum").vision.t_p == 0.015  # the default stays the paper's


def test_photoreceptor_of_fsee2008_peaks_at_20_ms() -> None:
    from flycore.motion_vision import Photoreceptors

    p = Photoreceptors(1, 5000.0, t_p=0.020, sigma=0.355)
    assert p.times[int(np.argmax(p.taps))] == pytest.approx(0.020, abs=1 / 5000.0)
