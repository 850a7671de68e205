"""Rotation helpers shared by the plant and the sensors (compiled; no allocation-heavy numpy)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def exp_so3(w):
    """Rotation matrix of the rotation vector w (rad) — Rodrigues' formula."""
    r = np.empty((3, 3))
    exp_so3_into(w, r)
    return r


@njit(cache=True)
def exp_so3_into(w, r):
    """`exp_so3` writing into r (3, 3): the per-step kernels allocate nothing."""
    theta2 = w[0] ** 2 + w[1] ** 2 + w[2] ** 2
    if theta2 < 1e-16:
        a, b = 1.0, 0.5
    else:
        theta = math.sqrt(theta2)
        a = math.sin(theta) / theta
        b = (1.0 - math.cos(theta)) / theta2
    x, y, z = w[0], w[1], w[2]
    r[0, 0] = 1.0 - b * (y * y + z * z)
    r[1, 1] = 1.0 - b * (x * x + z * z)
    r[2, 2] = 1.0 - b * (x * x + y * y)
    r[0, 1] = b * x * y - a * z
    r[1, 0] = b * x * y + a * z
    r[0, 2] = b * x * z + a * y
    r[2, 0] = b * x * z - a * y
    r[1, 2] = b * y * z - a * x
    r[2, 1] = b * y * z + a * x


@njit(cache=True)
def matmul3(a, b):
    """a @ b for 3 × 3 matrices (numba's @ calls BLAS, far slower at this size)."""
    c = np.empty((3, 3))
    matmul3_into(a, b, c)
    return c


@njit(cache=True)
def matmul3_into(a, b, c):
    """c = a @ b for 3 × 3 matrices; c must not alias a or b."""
    for i in range(3):
        for j in range(3):
            c[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]


@njit(cache=True)
def matvec3_into(a, v, out):
    """out = a @ v for a 3 × 3 matrix."""
    for i in range(3):
        out[i] = a[i, 0] * v[0] + a[i, 1] * v[1] + a[i, 2] * v[2]


@njit(cache=True)
def matvec3(a, v):
    """a @ v for a 3 × 3 matrix."""
    out = np.empty(3)
    matvec3_into(a, v, out)
    return out


@njit(cache=True)
def tmatvec3(a, v):
    """a.T @ v for a 3 × 3 matrix."""
    out = np.empty(3)
    matvec3_into(a.T, v, out)
    return out


@njit(cache=True)
def log_so3(r):
    """Rotation vector (rad) of a rotation matrix; robust up to and near π."""
    out = np.empty(3)
    log_so3_into(r, out)
    return out


@njit(cache=True)
def log_so3_into(r, out):
    """`log_so3` writing into out (3,)."""
    c = min(1.0, max(-1.0, 0.5 * (r[0, 0] + r[1, 1] + r[2, 2] - 1.0)))
    theta = math.acos(c)
    v0, v1, v2 = r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]
    if theta < math.pi - 1e-4:
        k = 0.5 if theta < 1e-6 else theta / (2.0 * math.sin(theta))
        out[0], out[1], out[2] = k * v0, k * v1, k * v2
        return
    # Near π: the axis from the symmetric part, sign from the antisymmetric part.
    i = 0
    if r[1, 1] > r[i, i]:
        i = 1
    if r[2, 2] > r[i, i]:
        i = 2
    norm = math.sqrt(max(2.0 * (1.0 + r[i, i]), 1e-300))
    for j in range(3):
        out[j] = (r[j, i] + (1.0 if j == i else 0.0)) / norm
    if out[0] * v0 + out[1] * v1 + out[2] * v2 < 0:
        for j in range(3):
            out[j] = -out[j]
    for j in range(3):
        out[j] *= theta


def euler_zyx(r: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in rad of a body → world rotation (docs/conventions.md).

    Intrinsic z-y-x angles with pitch = elevation of the body x axis (nose-up positive).
    """
    pitch = math.asin(max(-1.0, min(1.0, r[2, 0])))
    roll = math.atan2(r[2, 1], r[2, 2])
    yaw = math.atan2(r[1, 0], r[0, 0])
    return roll, pitch, yaw


def rotation_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Body → world rotation from (roll, pitch, yaw) in rad, inverse of `euler_zyx`."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(-pitch), math.sin(-pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1.0]])
    ry = np.array([[cp, 0, sp], [0, 1.0, 0], [-sp, 0, cp]])
    rx = np.array([[1.0, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def named_rates(omega_body: np.ndarray) -> np.ndarray:
    """(roll_rate, pitch_rate, yaw_rate) from a body-frame angular velocity (FLU)."""
    return np.array([omega_body[0], -omega_body[1], omega_body[2]])


def omega_from_named(roll_rate: float, pitch_rate: float, yaw_rate: float) -> np.ndarray:
    """Body-frame angular velocity (FLU) from named rates; inverse of `named_rates`."""
    return np.array([roll_rate, -pitch_rate, yaw_rate], dtype=float)
