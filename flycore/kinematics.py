"""Baseline wing kinematics and the four deformation modes (paper §II.E.1).

The baseline is one wingbeat of stroke position φ, deviation θ and rotation α as
smooth periodic functions of the wingbeat phase (cycles). It comes from Fourier
coefficients or from a digitised table; both are turned into periodic cubic splines,
so one compiled evaluator serves both. Angles follow docs/conventions.md.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
from numba import njit
from scipy.interpolate import CubicSpline

ANGLES = ("stroke", "deviation", "rotation")  # row order of every (3, ...) angle array

# Fourier fit (7 harmonics, degrees, phase in cycles) of the digitised free-flight
# Drosophila wingbeat `yan_1` of the paper's authors (fmech, Dickson et al.; paper
# Fig. 9), with the rotation sign of docs/conventions.md. Max error vs the table:
# stroke 0.04°, deviation 0.06°, rotation 1.2°.
DEFAULT_FOURIER = {
    "stroke": {
        "mean": 15.283,
        "cos": [-63.599, 0.024, 0.010, 0.415, 0.078, -0.032, -0.004],
        "sin": [9.882, -3.025, -0.643, -0.419, 0.005, 0.046, 0.003],
    },
    "deviation": {
        "mean": 4.566,
        "cos": [-7.264, 6.900, 1.519, 0.605, -0.382, -0.112, -0.044],
        "sin": [-2.490, 0.124, 1.091, 1.219, 0.268, 0.091, -0.026],
    },
    "rotation": {
        "mean": -1.836,
        "cos": [14.037, 0.716, -2.207, -3.053, -4.167, -0.164, -0.617],
        "sin": [72.759, 1.328, 17.877, 0.569, 2.668, -0.265, -0.473],
    },
}

SPLINE_KNOTS = 512  # per wingbeat; the spline through a 7-harmonic series is exact to ~1e-6 rad


def fourier_samples(coeffs: dict, n: int = SPLINE_KNOTS) -> np.ndarray:
    """Sample Fourier series (degrees) at n phases in [0, 1); returns (3, n) radians."""
    phase = np.arange(n) / n
    out = np.empty((3, n))
    for row, name in enumerate(ANGLES):
        c = coeffs[name]
        value = np.full(n, float(c.get("mean", 0.0)))
        for k, a in enumerate(c.get("cos", []), start=1):
            value += a * np.cos(2 * np.pi * k * phase)
        for k, b in enumerate(c.get("sin", []), start=1):
            value += b * np.sin(2 * np.pi * k * phase)
        out[row] = np.radians(value)
    return out


COLUMN_NAMES = (*ANGLES, "skip")  # a table column: an angle (or -angle to flip it), or skip
DEFAULT_COLUMNS = ("stroke", "rotation", "deviation")  # fmech's digitised files
MIN_TABLE_ROWS = 8


class TableError(ValueError):
    """A kinematics table that cannot be read; the message names the file, line and column."""


def _number(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def check_columns(columns: list[str]) -> list[str]:
    """Column names: each of stroke, deviation, rotation once (``-name`` flips its sign),
    any number of ``skip``."""
    for c in columns:
        if c.lstrip("-") not in COLUMN_NAMES or c.startswith("-skip"):
            raise TableError(f"column {c!r} is not one of {', '.join(COLUMN_NAMES)} "
                             "(or -stroke, -deviation, -rotation)")
    for angle in ANGLES:
        n = sum(c.lstrip("-") == angle for c in columns)
        if n != 1:
            raise TableError(f"{'no' if n == 0 else 'more than one'} {angle!r} column in "
                             f"{columns}; name each angle once")
    return list(columns)


def read_table(path: str | Path) -> tuple[list[str] | None, np.ndarray]:
    """Parse a wingbeat table (format: docs/conventions.md, "Kinematics tables").

    Whitespace- or comma-separated numbers, one row per sample; ``#`` starts a comment;
    an optional first row of column names. Returns (header or None, (N, columns) values).
    Raises TableError naming the file, line and column of the first problem.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise TableError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise TableError(f"{path}: cannot read ({err})") from None
    header, rows, width = None, [], None
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        cells = [c.strip() for c in (line.split(",") if "," in line else line.split())]
        values = [_number(c) for c in cells]
        if header is None and not rows and all(v is None for v in values):
            header = cells
            width = len(cells)
            continue
        if width is None:
            width = len(cells)
        if len(cells) != width:
            raise TableError(f"{path}, line {number}: {len(cells)} columns, expected {width} "
                             "like the first row")
        for col, (cell, v) in enumerate(zip(cells, values, strict=True), start=1):
            if v is None:
                raise TableError(f"{path}, line {number}, column {col}: {cell!r} is not a "
                                 "number (angles in degrees)")
            if not np.isfinite(v):
                raise TableError(f"{path}, line {number}, column {col}: {cell}; every value "
                                 "must be a finite angle in degrees")
        rows.append(values)
    if len(rows) < MIN_TABLE_ROWS:
        raise TableError(f"{path}: {len(rows)} rows of numbers; one wingbeat needs at least "
                         f"{MIN_TABLE_ROWS}")
    return header, np.array(rows, dtype=float)


def table_samples(path: str | Path, columns: list[str] | None = None) -> np.ndarray:
    """Read one digitised wingbeat (N rows, degrees); returns (3, N) radians.

    ``columns`` names each file column: ``stroke``, ``deviation``, ``rotation`` (each
    once), ``-name`` to flip its sign, or ``skip``; None takes the file's header row, or
    DEFAULT_COLUMNS when it has none.
    """
    header, data = read_table(path)
    if columns is None and header is not None:
        try:
            columns = check_columns(header)
        except TableError as err:
            raise TableError(f"{path}, header row: {err}") from None
    columns = check_columns(columns or list(DEFAULT_COLUMNS))
    if data.shape[1] != len(columns):
        raise TableError(f"{path}: {data.shape[1]} columns, but kinematics.columns names "
                         f"{len(columns)} ({' '.join(columns)})")
    out = np.empty((3, data.shape[0]))
    for col, name in enumerate(columns):
        key = name.lstrip("-")
        if key != "skip":
            out[ANGLES.index(key)] = (-1.0 if name.startswith("-") else 1.0) * np.radians(
                data[:, col])
    return out


@dataclass(frozen=True)
class Baseline:
    """Periodic cubic splines of (φ, θ, α) over one wingbeat.

    Attributes
    ----------
    coeffs : (3, 4, M) piecewise-cubic coefficients on M uniform phase intervals
    stroke_mean : ⟨φ⟩ of the baseline (rad)
    stroke_amplitude : Φ, half the peak-to-peak stroke (rad)
    """

    coeffs: np.ndarray
    stroke_mean: float
    stroke_amplitude: float

    @classmethod
    def from_samples(cls, samples: np.ndarray) -> Baseline:
        n = samples.shape[1]
        knots = np.arange(n + 1) / n
        closed = np.concatenate([samples, samples[:, :1]], axis=1)
        spline = CubicSpline(knots, closed, axis=1, bc_type="periodic")
        # scipy's c has shape (4, M, 3): reorder to (3, 4, M), highest power first.
        coeffs = np.ascontiguousarray(np.transpose(spline.c, (2, 0, 1)))
        fine = spline(np.linspace(0, 1, 4096, endpoint=False))[0]
        return cls(coeffs, float(fine.mean()), float((fine.max() - fine.min()) / 2))

    @classmethod
    def from_fourier(cls, coeffs: dict = DEFAULT_FOURIER) -> Baseline:
        return cls.from_samples(fourier_samples(coeffs))

    @classmethod
    def from_table(cls, path: str | Path, columns: list[str] | None = None) -> Baseline:
        return cls.from_samples(table_samples(path, columns))

    @classmethod
    def of(cls, kinematics) -> Baseline:
        """The baseline a scenario's `kinematics` section names: its table, else its
        Fourier coefficients, else the default wingbeat."""
        if kinematics.table:
            return cls.from_table(kinematics.table, kinematics.columns)
        return cls.from_fourier(kinematics.fourier or DEFAULT_FOURIER)

    def wing_rotations(self, phase: float, modes, sides, stroke_plane: float
                       ) -> list[np.ndarray]:
        """Wing → body rotation of each wing (`sides`, ±1 as `WingModel.side`) at `phase`
        (cycles) under the five mode commands `modes` (NaN read as 0), the stroke plane
        `stroke_plane` rad from the body axis: the plant's law, for drawing a recording
        where DART's joint angles are not at hand (viewer replay, video)."""
        modes = np.nan_to_num(np.asarray(modes, dtype=float))
        out = []
        for side in sides:
            angles, _, tilt = deformed_angles(self.coeffs, self.stroke_mean,
                                              self.stroke_amplitude, float(phase), modes, side)
            out.append(wing_rotation(angles[0], angles[1], angles[2], stroke_plane + tilt,
                                     side))
        return out

    def __call__(self, phase: np.ndarray | float) -> np.ndarray:
        """(φ, θ, α) in rad at wingbeat phase (cycles); shape (3,) or (3, n)."""
        p = np.atleast_1d(np.asarray(phase, dtype=float))
        out = np.array([evaluate_baseline(self.coeffs, x)[0] for x in p]).T
        return out[:, 0] if np.ndim(phase) == 0 else out


@njit(cache=True)
def evaluate_baseline(coeffs, phase):
    """(angles (3,), d angles/d phase (3,)) of the spline at phase (cycles)."""
    m = coeffs.shape[2]
    x = (phase - np.floor(phase)) * m
    i = min(int(x), m - 1)
    u = (x - i) / m  # local coordinate in phase units, as scipy's breakpoints
    angles = np.empty(3)
    rates = np.empty(3)
    for r in range(3):
        c0, c1, c2, c3 = coeffs[r, 0, i], coeffs[r, 1, i], coeffs[r, 2, i], coeffs[r, 3, i]
        angles[r] = ((c0 * u + c1) * u + c2) * u + c3
        rates[r] = (3 * c0 * u + 2 * c1) * u + c2
    return angles, rates


@dataclass
class ModeCommands:
    """Commands to the four deformation modes (paper §II.E.1), SI units.

    stroke_mean : ⟨φ⟩ added to both wings' stroke position (rad), pitch mode
    stroke_amplitude_difference : Δφ_LR, left minus right stroke amplitude (rad), yaw mode
    stroke_plane_difference : Δη, left minus right stroke-plane inclination (rad), roll mode
    frequency_change : Δf (Hz), throttle mode
    amplitude_change : Δφ, change of both stroke amplitudes (rad), throttle mode
    """

    stroke_mean: float = 0.0
    stroke_amplitude_difference: float = 0.0
    stroke_plane_difference: float = 0.0
    frequency_change: float = 0.0
    amplitude_change: float = 0.0

    def clamped(self, limits: dict[str, tuple[float, float]]) -> ModeCommands:
        """A copy with every command inside [low, high] of ``limits[name]``."""
        # min/max of floats: np.clip's values at a tenth of its cost (control rate)
        return ModeCommands(*(float(min(max(getattr(self, name), limits[name][0]),
                                        limits[name][1])) for name in MODE_NAMES))

    def as_array(self) -> np.ndarray:
        return np.array([getattr(self, name) for name in MODE_NAMES], dtype=float)


MODE_NAMES = tuple(f.name for f in fields(ModeCommands))


@njit(cache=True)
def deformed_angles(coeffs, stroke_mean_base, amplitude, phase, modes, side):
    """Wing angles and stroke-plane offset of one wing after the deformation modes.

    Parameters
    ----------
    coeffs : baseline spline coefficients (3, 4, M)
    stroke_mean_base, amplitude : baseline ⟨φ⟩ and Φ (rad)
    phase : wingbeat phase (cycles)
    modes : (5,) ModeCommands.as_array()
    side : +1 left wing, −1 right wing

    Returns
    -------
    angles (3,) rad, d angles / d phase (3,) rad/cycle, stroke-plane offset (rad)
    """
    angles, rates = evaluate_baseline(coeffs, phase)
    scale = (amplitude + modes[4] + side * 0.5 * modes[1]) / amplitude
    angles[0] = stroke_mean_base + modes[0] + scale * (angles[0] - stroke_mean_base)
    rates[0] *= scale
    return angles, rates, side * 0.5 * modes[2]


@njit(cache=True)
def deformed_angles_into(coeffs, stroke_mean_base, amplitude, phase, modes, side, angles):
    """The angles of `deformed_angles` written into `angles` (3,); returns the
    stroke-plane offset (rad). Allocation-free, for the per-step kernel."""
    m = coeffs.shape[2]
    x = (phase - np.floor(phase)) * m
    i = min(int(x), m - 1)
    u = (x - i) / m
    for r in range(3):
        angles[r] = ((coeffs[r, 0, i] * u + coeffs[r, 1, i]) * u + coeffs[r, 2, i]) * u + (
            coeffs[r, 3, i])
    scale = (amplitude + modes[4] + side * 0.5 * modes[1]) / amplitude
    angles[0] = stroke_mean_base + modes[0] + scale * (angles[0] - stroke_mean_base)
    return side * 0.5 * modes[2]


@njit(cache=True)
def wing_rotation(stroke, deviation, rotation, stroke_plane, side):
    """Rotation matrix wing → body for angles (rad); side +1 left, −1 right (see
    `wing_rotation_into`)."""
    r = np.empty((3, 3))
    wing_rotation_into(stroke, deviation, rotation, stroke_plane, side, r)
    return r


@njit(cache=True)
def wing_rotation_into(stroke, deviation, rotation, stroke_plane, side, r):
    """Rotation matrix wing → body for angles (rad), written into r (3, 3).

    R = R_y(β_sp) · R_z(−φ) · R_x(θ) · R_y(α) · R0 for the left wing, with R0 taking the
    wing's x (leading edge) to the stroke-plane normal and y (span) outward
    (docs/conventions.md); the right wing is its mirror image M R M, M = diag(1, −1, 1).
    Written out column by column: this runs twice per physics step.
    """
    cp, sp = np.cos(stroke), np.sin(stroke)
    ct, st = np.cos(deviation), np.sin(deviation)
    ca, sa = np.cos(rotation), np.sin(rotation)
    cb, sb = np.cos(stroke_plane), np.sin(stroke_plane)
    # In stroke-plane axes (f, o, n): chord (leading edge) and span.
    c0, c1, c2 = sa * cp - st * ca * sp, -sa * sp - st * ca * cp, ct * ca
    s0, s1, s2 = ct * sp, ct * cp, st
    n0, n1, n2 = c1 * s2 - c2 * s1, c2 * s0 - c0 * s2, c0 * s1 - c1 * s0  # chord × span
    for j, (a, b, c) in enumerate(((c0, c1, c2), (s0, s1, s2), (n0, n1, n2))):
        r[0, j] = cb * a + sb * c  # stroke plane tilted by R_y(β_sp)
        r[1, j] = b
        r[2, j] = -sb * a + cb * c
    if side < 0:
        for i in range(3):
            r[1, i] = -r[1, i]
            r[i, 1] = -r[i, 1]
