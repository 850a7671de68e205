"""Branches of the aerodynamic model that the hovering wingbeat never or rarely visits,
each against a hand value: the body's yawing moment in sideslip, the right wing, and a
wing element travelling trailing edge first (docs/aerodynamics.md, "Readings")."""

import math

import numpy as np
import pytest

from flycore.aero import body_wrench, wing_element_forces
from flycore.rotations import rotation_from_euler

# The paper's coefficients, typed here rather than read from the module (§II.B):
RHO = 1.2  # kg/m³
K_P, K_N, S, L = 0.6, 1.2, 1.8e-6, 2.5e-3  # Eq. 8; fmech body_ref_area, body_ref_length
A = np.array([0.0167, 0.0878, -0.0050, -0.0063])  # Eq. 12, fmech body_moment_params
B = np.array([-0.0494, -0.0136, -0.0028, 0.0027])
LIFT = np.array([0.225, 1.58, 2.13, -7.20])  # Dickinson, Lehmann & Sane 1999
DRAG = np.array([1.92, -1.55, 2.04, -9.82])
CR = 1.55  # Sane & Dickinson 2002
CP = np.array([0.82, 0.05])  # Eq. 5


def body(v_body, rot):
    return body_wrench(rot, rot @ np.asarray(v_body, float), np.zeros(3), RHO, K_P, K_N, S,
                       L, A, B)


@pytest.mark.parametrize("attitude", [(0.0, 0.0, 0.0), (0.2, 0.7, -1.1)],
                         ids=["level", "rolled-pitched-yawed"])
def test_body_yawing_moment_in_sideslip_matches_the_hand_value(attitude):
    # α = 10°, β = 30° (flow from the right and from below): w = u (1, −tan β, −tan α)
    # in body axes. By hand from Eqs. 9–12: δ = 31.1184°, C_pitch = 0.0119599,
    # C_yaw = 0.0039866 (the yaw takes the sign of β: docs/aerodynamics.md).
    u = 0.3
    w = u * np.array([1.0, -math.tan(math.radians(30)), -math.tan(math.radians(10))])
    rot = rotation_from_euler(*attitude)
    force, moment = body(w, rot)
    q = 0.5 * RHO * S * (w @ w)
    m_body = rot.T @ moment
    print(f"body-frame moment {m_body} N·m; q L = {q * L:.4e}")
    # The hand values carry 7 decimals: abs 1e-7 on the coefficients.
    assert m_body[2] / (q * L) == pytest.approx(0.0039866, abs=1e-7)  # +z: nose turns left
    assert m_body[1] / (q * L) == pytest.approx(-0.0119599, abs=1e-7)  # −y in FLU: nose up
    assert abs(m_body[0]) < 1e-12 * q * L  # no rolling moment (paper)
    # Mirror image: sliding left instead reverses the yawing moment, keeps the pitching one.
    _, mirrored = body(w * np.array([1, -1, 1]), rot)
    np.testing.assert_allclose(rot.T @ mirrored, m_body * np.array([1, 1, -1]), rtol=1e-12,
                               atol=1e-12 * q * L)


# --------------------------------------------------------------------------- wing elements

CHORD, WIDTH, RADIUS = 1e-3, 1e-4, 2e-3  # m


def element(alpha, side=1, trailing_first=False, speed=1.0, rate=0.0, rotational=True,
            added_mass=True):
    """One element at span RADIUS on the left (side +1, span +y) or right (side −1, span
    −y) wing, its hinge moving along world −x at `speed`, the plate at angle of attack
    `alpha` to its travel, leading edge first or trailing edge first, and turning about
    world +y at `rate` (rad/s) — which raises α in every case (the edge that meets the
    flow lifts). Returns force (N), application point (m) and the plate's unit normal on
    the side the flow pushes (world)."""
    meets = np.array([-math.cos(alpha), 0.0, math.sin(alpha)])  # edge meeting the flow
    chord = -meets if trailing_first else meets  # the anatomical leading edge
    col1 = np.array([0.0, 1.0, 0.0])  # = span · side for both wings
    rot = np.column_stack([chord, col1, np.cross(chord, col1)])
    forces, points = np.zeros((1, 3)), np.zeros((1, 3))
    f, _ = wing_element_forces(
        rot, np.zeros(3), np.array([-speed, 0.0, 0.0]), np.array([0.0, rate, 0.0]),
        np.zeros(3), side, np.array([RADIUS]), np.array([WIDTH]), np.array([CHORD]),
        np.array([0.25 * CHORD]), RHO, LIFT, DRAG, CR, CP, rotational, added_mass,
        np.array([speed]), 0.0, forces, points)
    pushed = np.array([math.sin(alpha), 0.0, math.cos(alpha)])  # up and back
    return f, points[0], pushed


def translational(alpha, speed=1.0):
    """Eq. 2 by hand: drag along the flow (+x here), lift perpendicular to it, upwards."""
    q = 0.5 * RHO * CHORD * speed**2 * WIDTH
    cl = 0.225 + 1.58 * math.sin(math.radians(2.13 * math.degrees(alpha) - 7.20))
    cd = 1.92 - 1.55 * math.cos(math.radians(2.04 * math.degrees(alpha) - 9.82))
    return np.array([q * cd, 0.0, q * cl])


CASES = [(1, False), (-1, False), (1, True), (-1, True)]
IDS = ["left-leading", "right-leading", "left-trailing", "right-trailing"]


@pytest.mark.parametrize("side, trailing", CASES, ids=IDS)
def test_translational_force_is_the_same_for_either_wing_and_either_edge_first(side, trailing):
    alpha = math.radians(35)
    f, _, _ = element(alpha, side, trailing)
    np.testing.assert_allclose(f, translational(alpha), rtol=1e-9, atol=1e-20)


@pytest.mark.parametrize("side, trailing", CASES, ids=IDS)
def test_centre_of_pressure_is_behind_the_edge_that_meets_the_flow(side, trailing):
    alpha = math.radians(35)
    _, point, _ = element(alpha, side, trailing)
    meets = np.array([-math.cos(alpha), 0.0, math.sin(alpha)])
    x_cp = CHORD * (0.82 * alpha / math.pi + 0.05)  # Eq. 5, from the edge meeting the flow
    # That edge is ¼ chord ahead of the span axis (leading edge first) or ¾ chord
    # (trailing edge first: the axis sits ¼ chord behind the anatomical leading edge).
    edge = (0.25 if not trailing else 0.75) * CHORD
    expected = np.array([0.0, side * RADIUS, 0.0]) + (edge - x_cp) * meets
    print(f"{'trailing' if trailing else 'leading'} edge first, side {side:+d}: CP {point}")
    np.testing.assert_allclose(point, expected, atol=1e-15)


@pytest.mark.parametrize("side", [1, -1], ids=["left", "right"])
@pytest.mark.parametrize("rate", [300.0, -300.0], ids=["raising", "lowering"])
def test_rotation_adds_the_rotational_and_added_mass_normal_force_on_either_wing(side, rate):
    """Leading edge first: Eq. 3 (Cr ρ α̇ c² |u| Δr) plus the α̇ part of Eq. 4
    (ρπc²/4 |u| α̇ cos α Δr), both along the normal the flow pushes; α̇ = rate."""
    alpha = math.radians(40)
    f0, _, n = element(alpha, side)
    f1, _, _ = element(alpha, side, rate=rate)
    expected = (CR * RHO * rate * CHORD**2 * WIDTH
                + RHO * math.pi * CHORD**2 / 4 * rate * math.cos(alpha) * WIDTH)
    print(f"side {side:+d}, α̇ = {rate:+.0f} rad/s: ΔF·n = {(f1 - f0) @ n:.4e} N "
          f"(hand {expected:.4e})")
    np.testing.assert_allclose((f1 - f0) @ n, expected, rtol=1e-9)
    np.testing.assert_allclose(np.cross(f1 - f0, n), 0.0, atol=1e-18)


@pytest.mark.parametrize("side", [1, -1], ids=["left", "right"])
def test_added_mass_rotation_term_trailing_edge_first(side):
    """Eq. 4's ρπc²/4 |u| α̇ cos α with α the folded angle of attack: the same as leading
    edge first, on either wing."""
    alpha, rate = math.radians(40), 300.0
    f0, _, n = element(alpha, side, trailing_first=True, rotational=False)
    f1, _, _ = element(alpha, side, trailing_first=True, rate=rate, rotational=False)
    expected = RHO * math.pi * CHORD**2 / 4 * rate * math.cos(alpha) * WIDTH
    np.testing.assert_allclose((f1 - f0) @ n, expected, rtol=1e-9)
    np.testing.assert_allclose(np.cross(f1 - f0, n), 0.0, atol=1e-18)


@pytest.mark.parametrize("side", [1, -1], ids=["left", "right"])
def test_rotational_force_magnitude_trailing_edge_first(side):
    """Eq. 3's magnitude Cr ρ |α̇| c² |u| Δr, normal to the plate. Its sign when the
    trailing edge leads is issue 10's to settle (today it follows the unfolded angle)."""
    alpha, rate = math.radians(40), 300.0
    f0, _, n = element(alpha, side, trailing_first=True, added_mass=False)
    f1, _, _ = element(alpha, side, trailing_first=True, rate=rate, added_mass=False)
    expected = CR * RHO * rate * CHORD**2 * WIDTH
    np.testing.assert_allclose(abs((f1 - f0) @ n), expected, rtol=1e-9)
    np.testing.assert_allclose(np.cross(f1 - f0, n), 0.0, atol=1e-18)


def test_default_coefficients_are_the_documented_ones():
    """docs/aerodynamics.md's coefficients (typed above from the cited sources) are the
    defaults a scenario flies with."""
    from flycore.aero import AIR_DENSITY, BodyAeroParams, WingAeroParams

    wing, bod = WingAeroParams(), BodyAeroParams()
    assert AIR_DENSITY == RHO and wing.elements == 10
    assert (wing.lift, wing.drag) == (tuple(LIFT), tuple(DRAG))
    assert wing.rotational_coefficient == CR and wing.center_of_pressure == tuple(CP)
    assert (bod.k_parallel, bod.k_normal, bod.reference_area, bod.reference_length) == (
        K_P, K_N, S, L)
    assert (bod.moment_sin, bod.moment_cos) == (tuple(A), tuple(B))
