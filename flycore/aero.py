"""Quasi-steady aerodynamics of the wings and the body (paper §II.B).

Wings: a blade-element model (Eqs. 1–5). Body: parallel and normal forces and pitching
and yawing moments (Eqs. 6–12). The per-step work is in numba kernels that take plain
arrays, so the plant can call them without Python overhead; the pydantic models hold
the coefficients with their sources.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from pydantic import BaseModel, ConfigDict, Field

from flycore.morphology import Planform

AIR_DENSITY = 1.2  # kg/m³, air at ≈ 20 °C, sea level (fmech default 0.0013 mg/mm³ = 1.3)


class WingAeroParams(BaseModel):
    """Coefficients of the blade-element wing model."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    # 10 elements (fmech wing_num_elem): cycle-mean forces within 0.5 % of 40 elements
    # (convergence study, docs/plant.md).
    elements: int = Field(10, ge=2, le=200, description="blade elements per wing")
    # Dickinson, Lehmann & Sane 1999, Science 284:1954 (revolving model wing), α in degrees:
    # CL = 0.225 + 1.58 sin(2.13α − 7.20), CD = 1.92 − 1.55 cos(2.04α − 9.82).
    lift: tuple[float, float, float, float] = (0.225, 1.58, 2.13, -7.20)
    drag: tuple[float, float, float, float] = (1.92, -1.55, 2.04, -9.82)
    # Sane & Dickinson 2002, J. Exp. Biol. 205:1087; paper §II.B.1.
    rotational_coefficient: float = Field(1.55, ge=0, le=10)
    # Centre of pressure, paper Eq. 5: x_cp = c (0.82 |α|/π + 0.05).
    center_of_pressure: tuple[float, float] = (0.82, 0.05)
    added_mass: bool = True
    rotational: bool = True


class BodyAeroParams(BaseModel):
    """Coefficients of the body model (paper Eqs. 6–12)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    k_parallel: float = Field(0.6, ge=0, le=10, description="k_P, paper Eq. 8")
    k_normal: float = Field(1.2, ge=0, le=10, description="k_N, paper Eq. 8")
    # S: frontal projection of the body (paper §II.B.2); fmech body_ref_area 1.8 mm².
    reference_area: float = Field(1.8e-6, gt=0, le=1e-3, description="S (m²)")
    # L: body length, fmech body_ref_length 2.5 mm.
    reference_length: float = Field(2.5e-3, gt=0, le=1.0, description="L (m)")
    # f(δ) Fourier coefficients, N = 4 (paper Eq. 12); fmech body_moment_params.
    moment_sin: tuple[float, float, float, float] = (0.0167, 0.0878, -0.0050, -0.0063)
    moment_cos: tuple[float, float, float, float] = (-0.0494, -0.0136, -0.0028, 0.0027)


# --- steady coefficients ------------------------------------------------------

@njit(cache=True)
def lift_coefficient(alpha, c):
    """CL at angle of attack alpha (rad); c = (a, b, k, d) for a + b sin(kα° + d°)."""
    return c[0] + c[1] * math.sin(math.radians(c[2] * math.degrees(alpha) + c[3]))


@njit(cache=True)
def drag_coefficient(alpha, c):
    """CD at angle of attack alpha (rad); c = (a, b, k, d) for a + b cos(kα° + d°)."""
    return c[0] + c[1] * math.cos(math.radians(c[2] * math.degrees(alpha) + c[3]))


@njit(cache=True)
def center_of_pressure(alpha, chord, c):
    """Chordwise CP behind the leading edge (m), paper Eq. 5; alpha in rad."""
    return chord * (c[0] * abs(alpha) / math.pi + c[1])


# --- wing blade elements --------------------------------------------------------

class BladeElements:
    """Span stations of one wing: centres r (m), widths Δr (m), chords c (m) and the
    leading-edge offset ahead of the span axis x_le (m), in the wing's mesh frame."""

    def __init__(self, planform: Planform, n: int):
        edges = np.linspace(0.0, planform.length, n + 1)
        self.r = 0.5 * (edges[1:] + edges[:-1])
        self.width = np.diff(edges)
        # Element chord = mean chord over the element (exact element area).
        fine = np.linspace(0.0, planform.length, 40 * n + 1)
        c_fine = planform.chord(fine)
        self.chord = np.array(
            [np.trapezoid(c_fine[40 * i: 40 * i + 41], fine[40 * i: 40 * i + 41]) for i in range(n)]
        ) / self.width
        self.x_le = planform.axis_fraction * self.chord


@njit(cache=True)
def wing_element_forces(
    rot, origin, v_origin, omega, wind, side, r, width, chord, x_le,
    rho, lift_c, drag_c, cr, cp_c, use_rot, use_added, prev_speed, dt, forces, points,
):
    """Blade-element forces on one wing (paper Eqs. 1–5) and their resultant wrench:
    (3,) total force (N, world), (3,) moment about `origin` (N·m, world). Arguments as
    `wing_element_forces_into`."""
    total = np.empty(6)
    wing_element_forces_into(rot, origin, v_origin, omega, wind, side, r, width, chord, x_le,
                             rho, lift_c, drag_c, cr, cp_c, use_rot, use_added, prev_speed,
                             dt, forces, points, total)
    return total[0:3], total[3:6]


@njit(cache=True, error_model="numpy")
def wing_element_forces_into(
    rot, origin, v_origin, omega, wind, side, r, width, chord, x_le,
    rho, lift_c, drag_c, cr, cp_c, use_rot, use_added, prev_speed, dt, forces, points, total,
):
    """Blade-element forces on one wing (paper Eqs. 1–5) and their resultant wrench,
    written into `total` (6,): [force (N, world), moment about `origin` (N·m, world)].

    Parameters
    ----------
    rot : (3, 3) wing → world rotation; columns: leading-edge chord, span·side, normal
    origin : (3,) hinge position, m, world
    v_origin : (3,) velocity of the hinge point, m/s, world
    omega : (3,) wing angular velocity, rad/s, world
    wind : (3,) air velocity at the fly, m/s, world
    side : +1 left wing, −1 right wing (its span is −y of its mesh frame)
    r, width, chord, x_le : element stations (m), see BladeElements
    rho : air density (kg/m³)
    prev_speed : (n,) in-plane flow speed of each element at the previous evaluation
        (m/s), for the added-mass term; updated in place
    dt : time since prev_speed (s); ≤ 0 skips the flow-acceleration term
    forces, points : (n, 3) outputs: element forces (N, world) and their application
        points (m, world)

    Scalar arithmetic throughout, no allocation: this runs for every element at every
    physics step.
    """
    cx, cy, cz = rot[0, 0], rot[1, 0], rot[2, 0]  # leading-edge chord direction
    sx, sy, sz = rot[0, 1] * side, rot[1, 1] * side, rot[2, 1] * side  # span
    nx, ny, nz = rot[0, 2], rot[1, 2], rot[2, 2]  # plate normal
    wx, wy, wz = omega[0], omega[1], omega[2]
    omega_span = wx * sx + wy * sy + wz * sz
    # span × chord, used for the sign of dα/dt
    gx, gy, gz = sy * cz - sz * cy, sz * cx - sx * cz, sx * cy - sy * cx
    for i in range(6):
        total[i] = 0.0
    for e in range(r.shape[0]):
        ax, ay, az = sx * r[e], sy * r[e], sz * r[e]  # hinge → element centre on the axis
        # Air velocity seen by the element: wind − (hinge velocity + ω × arm).
        ux = wind[0] - (v_origin[0] + wy * az - wz * ay)
        uy = wind[1] - (v_origin[1] + wz * ax - wx * az)
        uz = wind[2] - (v_origin[2] + wx * ay - wy * ax)
        us = ux * sx + uy * sy + uz * sz
        ux, uy, uz = ux - us * sx, uy - us * sy, uz - us * sz  # in the element plane
        speed = math.sqrt(ux * ux + uy * uy + uz * uz)
        accel = (speed - prev_speed[e]) / dt if dt > 0 else 0.0  # u̇·u/|u| = d|u|/dt
        prev_speed[e] = speed
        fx = fy = fz = 0.0
        px, py, pz = origin[0] + ax, origin[1] + ay, origin[2] + az
        if speed > 1e-9:
            dx, dy, dz = ux / speed, uy / speed, uz / speed  # drag direction
            # Angle between the anatomical leading edge and the direction of travel (−d).
            cos_full = min(1.0, max(-1.0, -(cx * dx + cy * dy + cz * dz)))
            alpha_full = math.acos(cos_full)
            leading = alpha_full <= 0.5 * math.pi
            alpha = alpha_full if leading else math.pi - alpha_full  # AoA in [0, π/2]
            un = ux * nx + uy * ny + uz * nz
            sgn = 1.0 if un >= 0 else -1.0  # the flow pushes the plate towards sgn·n
            mx, my, mz = sgn * nx, sgn * ny, sgn * nz
            nd = mx * dx + my * dy + mz * dz
            lx, ly, lz = mx - nd * dx, my - nd * dy, mz - nd * dz  # lift ⟂ flow
            ln = math.sqrt(lx * lx + ly * ly + lz * lz)
            q = 0.5 * rho * chord[e] * speed * speed * width[e]  # paper Eq. 2 prefactor
            cd = q * drag_coefficient(alpha, drag_c)
            cl = q * lift_coefficient(alpha, lift_c) / ln if ln > 1e-12 else 0.0
            fx, fy, fz = cd * dx + cl * lx, cd * dy + cl * ly, cd * dz + cl * lz
            # dα_full/dt from the rotation about the span: +dψ moves the leading edge
            # along span × chord, away from the travel direction when g·travel < 0.
            g_travel = -(gx * dx + gy * dy + gz * dz)
            alpha_dot_full = -omega_span if g_travel > 0 else omega_span
            # α is folded (α = π − α_full when the trailing edge leads), so its rate is
            # folded too: Eqs. 3–4 use the α̇ of the same angle as the steady terms.
            alpha_dot = alpha_dot_full if leading else -alpha_dot_full
            normal_force = 0.0
            if use_rot:  # paper Eq. 3: Cr ρ α̇ c² |u| Δr, normal to the wing
                normal_force += cr * rho * alpha_dot * chord[e] ** 2 * speed * width[e]
            if use_added:  # paper Eq. 4: ρπc²/4 (u̇·u/|u| sin α + |u| α̇ cos α) Δr
                normal_force += (
                    rho * math.pi * chord[e] ** 2 / 4.0
                    * (accel * math.sin(alpha) + speed * alpha_dot * math.cos(alpha))
                    * width[e]
                )
            fx, fy, fz = fx + normal_force * mx, fy + normal_force * my, fz + normal_force * mz
            # Centre of pressure, paper Eq. 5, from the edge that meets the flow.
            xcp = center_of_pressure(alpha, chord[e], cp_c)
            x_local = x_le[e] - xcp if leading else x_le[e] - chord[e] + xcp
            px, py, pz = px + x_local * cx, py + x_local * cy, pz + x_local * cz
        forces[e, 0], forces[e, 1], forces[e, 2] = fx, fy, fz
        points[e, 0], points[e, 1], points[e, 2] = px, py, pz
        rx, ry, rz = px - origin[0], py - origin[1], pz - origin[2]
        total[0] += fx
        total[1] += fy
        total[2] += fz
        total[3] += ry * fz - rz * fy
        total[4] += rz * fx - rx * fz
        total[5] += rx * fy - ry * fx


# --- body ------------------------------------------------------------------------

@njit(cache=True)
def flow_angle(alpha, beta):
    """δ(α, β) = atan(√(tan²α + tan²β)), paper Eq. 7 (rad)."""
    return math.atan(math.sqrt(math.tan(alpha) ** 2 + math.tan(beta) ** 2))


@njit(cache=True)
def moment_shape(delta, a, b):
    """f(δ) = Σ Aₙ sin nδ + Bₙ cos nδ, paper Eq. 12."""
    odd, even = _moment_parts(delta, a, b)
    return odd + even


@njit(cache=True)
def _moment_parts(delta, a, b):
    """(Σ Aₙ sin nδ, Σ Bₙ cos nδ): f(±δ) = ±first + second, from one sin/cos pair
    by the angle-addition recurrence."""
    s1, c1 = math.sin(delta), math.cos(delta)
    sn, cn = s1, c1
    odd = even = 0.0
    for n in range(a.shape[0]):
        odd += a[n] * sn
        even += b[n] * cn
        sn, cn = sn * c1 + cn * s1, cn * c1 - sn * s1
    return odd, even


@njit(cache=True)
def moment_coefficients(alpha, beta, a, b):
    """(C_pitch, C_yaw) of paper Eqs. 10–11.

    δ carries the sign of α (flow from below the long axis: δ > 0), so the pitching
    moment distinguishes nose-up from nose-down incidence. Eq. 11 is even in β; by
    bilateral symmetry the yawing moment must change sign with β, so C_yaw takes the
    sign of β (our reading, documented in docs/aerodynamics.md).
    """
    delta = flow_angle(alpha, beta)
    if alpha < 0:
        delta = -delta
    odd, even = _moment_parts(delta, a, b)
    cb = math.cos(beta)
    shape = (odd + even) * (1 + cb) / 2 + (even - odd) * (1 - cb) / 2
    c_pitch = (1 + math.cos(2 * beta)) / 2 * shape
    c_yaw = (1 - math.cos(2 * beta)) / 2 * shape
    if beta < 0:
        c_yaw = -c_yaw
    return c_pitch, c_yaw


@njit(cache=True)
def body_wrench(rot, v_com, wind, rho, kp, kn, area, length, a, b):
    """Body force (N, world) and moment about its COM (N·m, world), paper Eqs. 6–12;
    arguments as `body_wrench_into`."""
    out = np.empty(6)
    body_wrench_into(rot, v_com, wind, rho, kp, kn, area, length, a, b, out)
    return out[0:3], out[3:6]


@njit(cache=True)
def body_wrench_into(rot, v_com, wind, rho, kp, kn, area, length, a, b, out):
    """Body force (N, world) and moment about its COM (N·m, world), paper Eqs. 6–12,
    written into `out` (6,) [force, moment]; no allocation.

    rot : (3, 3) body → world; v_com : (3,) m/s world; wind : (3,) m/s world.
    Angles of the body's velocity through the air w (body frame FLU), in the tangent
    form of Eq. 7: α = atan2(−w_z, |w_x|) (flow from below positive, nose-up moment
    positive), β = atan2(−w_y, w_x) ∈ (−π, π] (flow from the right positive; |β| > π/2
    when flying backwards, which Eq. 10 weights towards f(−δ)). Forces:
    F_P = ½ρ S|u|² k_P cos δ against the long-axis motion, F_N = ½ρ S|u|² k_N sin δ
    against the transverse motion.
    """
    d0, d1, d2 = v_com[0] - wind[0], v_com[1] - wind[1], v_com[2] - wind[2]
    # body velocity through the air, body frame: rot.T @ (v_com − wind)
    w0 = rot[0, 0] * d0 + rot[1, 0] * d1 + rot[2, 0] * d2
    w1 = rot[0, 1] * d0 + rot[1, 1] * d1 + rot[2, 1] * d2
    w2 = rot[0, 2] * d0 + rot[1, 2] * d1 + rot[2, 2] * d2
    speed2 = w0 ** 2 + w1 ** 2 + w2 ** 2
    for i in range(6):
        out[i] = 0.0
    if speed2 < 1e-18:
        return
    speed = math.sqrt(speed2)
    q = 0.5 * rho * area * speed2
    # Parallel and normal forces (Eqs. 6, 8) with the exact incidence angle to the axis.
    cos_d = w0 / speed
    transverse = math.sqrt(w1 ** 2 + w2 ** 2)
    f0 = -q * kp * cos_d
    f1 = f2 = 0.0
    if transverse > 1e-12:
        sin_d = transverse / speed
        f1 = -q * kn * sin_d * w1 / transverse
        f2 = -q * kn * sin_d * w2 / transverse
    # Moments (Eqs. 9–11) with α, β in the paper's tangent form (Eq. 7).
    alpha = math.atan2(-w2, abs(w0) + 1e-300)
    beta = math.atan2(-w1, w0)
    c_pitch, c_yaw = moment_coefficients(alpha, beta, a, b)
    m_ref = q * length
    m1 = -m_ref * c_pitch  # nose-up is −y in FLU
    m2 = m_ref * c_yaw
    for i in range(3):  # to the world frame: rot @ force, rot @ moment (its x is 0)
        out[i] = rot[i, 0] * f0 + rot[i, 1] * f1 + rot[i, 2] * f2
        out[3 + i] = rot[i, 0] * 0.0 + rot[i, 1] * m1 + rot[i, 2] * m2
