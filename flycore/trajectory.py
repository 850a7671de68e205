"""Recorded trajectories as body motion (``body_motion.kind: trajectory``): a table of
times, positions and attitudes — a tracked fly (flydra/Braid) or a synthetic flight —
that the body follows open loop, so the eye, the EMDs, the wide-field neuron and the
halteres see what that fly saw and felt (the authors' fsee replayed flydra tracks so).

The table is CSV with a header row (format: docs/conventions.md#trajectory-tables):

* time ``t`` (s), or Braid's ``timestamp`` (s, any origin): the first row is t = 0;
* position ``x, y, z`` (m, world frame, z up; Braid's ``kalman_estimates`` columns);
* attitude, body → world: ``roll, pitch, yaw`` (rad, flycore's Euler angles,
  docs/conventions.md — a flycore recording is itself a trajectory table), or
  ``roll_deg, pitch_deg, yaw_deg`` (degrees), or a unit quaternion ``qw, qx, qy, qz``;
  with none (a point track, as Braid writes) the heading follows the horizontal
  velocity and the body angle and roll are the scenario's ``initial`` ones;
* other columns (Braid's ``obj_id``, ``frame``, ``xvel``, covariances…) are ignored;
  with an ``obj_id`` column, ``body_motion.obj_id`` picks one object's rows.

Lines starting with ``#`` are comments. ``.csv.gz`` and Braid's ``.braidz`` archive
(its ``kalman_estimates.csv.gz``) are read directly.

Interpolation is smooth, and the rates the halteres and the EMDs need come from the
interpolant itself: position by a cubic spline (C², velocity its derivative), attitude
by SciPy's `RotationSpline` (cubic in the rotation vector between samples, continuous
angular rate and acceleration).
"""

from __future__ import annotations

import functools
import gzip
import io
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# A table's text, decompressed, is at most this many bytes: a 10 MiB gzip may expand to
# 10 GiB (a decompression bomb), so archives are decompressed as a stream and cut here.
# 64 MiB of CSV is ≈ 8·10⁵ rows of a Braid track (≈ 80 bytes a row): over two hours of
# flight at 100 frames/s.
MAX_TEXT_BYTES = 64 * 1024 * 1024
BLOCK = 2048  # physics steps of poses evaluated at once (the spline calls are vectorised)
EULER_RAD = ("roll", "pitch", "yaw")
EULER_DEG = ("roll_deg", "pitch_deg", "yaw_deg")
QUATERNION = ("qw", "qx", "qy", "qz")
MIN_ROWS = 4  # a cubic spline's fewest samples


class TrajectoryError(ValueError):
    """A trajectory table that cannot be read (names the file and the problem)."""


@dataclass(frozen=True)
class Samples:
    """A trajectory table read: times from 0 (s), positions (m, world) and, when the table
    has them, attitudes as body → world rotation matrices."""

    t: np.ndarray  # (n,)
    position: np.ndarray  # (n, 3)
    rotation: np.ndarray | None  # (n, 3, 3) or None

    @property
    def duration(self) -> float:
        return float(self.t[-1])


def _text(path: Path) -> str:
    if path.suffix == ".braidz":
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
            name = next((n for n in names if n.endswith("kalman_estimates.csv.gz")), None)
            if name is None:
                raise TrajectoryError(f"{path}: a .braidz archive without "
                                      "kalman_estimates.csv.gz")
            with archive.open(name) as member, gzip.GzipFile(fileobj=member) as text:
                return _bounded(text, path)
    if path.name.endswith(".gz"):
        with gzip.open(path) as text:
            return _bounded(text, path)
    with open(path, "rb") as text:
        return _bounded(text, path)


def _bounded(stream, path: Path, limit: int | None = None) -> str:
    """A stream's text, read in pieces and refused past `limit` bytes (MAX_TEXT_BYTES)."""
    limit = MAX_TEXT_BYTES if limit is None else limit
    data = stream.read(limit + 1)
    if len(data) > limit:
        raise TrajectoryError(f"{path}: more than {limit} bytes of text (decompressed); "
                              "a trajectory table may have at most that")
    return data.decode("utf-8")


def read_table(path: str | Path, obj_id: int | None = None) -> Samples:
    """Read a trajectory table; raises TrajectoryError naming the file and the problem."""
    path = Path(path)
    try:
        stat = path.stat()
    except OSError as err:
        raise TrajectoryError(f"{path}: cannot read ({err.strerror or err})") from None
    return _read_cached(str(path), stat.st_mtime_ns, stat.st_size, obj_id)


@functools.lru_cache(maxsize=16)  # a scenario is validated often; a track is read once
def _read_cached(path: str, _mtime: int, _size: int, obj_id: int | None) -> Samples:
    where = Path(path)
    try:
        text = _text(where)
    except (OSError, UnicodeDecodeError, zipfile.BadZipFile, EOFError, zlib.error) as err:
        raise TrajectoryError(f"{where}: cannot read ({err})") from None
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise TrajectoryError(f"{where}: no header row (t, x, y, z, …)")
    header = [h.strip() for h in lines[0].split(",")]
    col = {h: i for i, h in enumerate(header)}
    time_col = "t" if "t" in col else "timestamp" if "timestamp" in col else None
    missing = [c for c in ("x", "y", "z") if c not in col]
    if time_col is None or missing:
        need = ["t (or timestamp)"] if time_col is None else []
        # The header is not echoed: a server's error must not show a file's contents.
        raise TrajectoryError(f"{where}: needs the columns {', '.join(need + missing)} in "
                              "its header row")
    try:
        data = np.loadtxt(io.StringIO("\n".join(lines[1:])), delimiter=",", ndmin=2,
                          usecols=range(len(header)))
    except ValueError as err:
        raise TrajectoryError(f"{where}: not a table of numbers ({err})") from None
    if "obj_id" in col:
        ids = np.unique(data[:, col["obj_id"]])
        if obj_id is None and len(ids) > 1:
            raise TrajectoryError(f"{where}: holds {len(ids)} objects (obj_id "
                                  f"{', '.join(str(int(i)) for i in ids[:8])}"
                                  f"{'…' if len(ids) > 8 else ''}); choose one with "
                                  "body_motion.obj_id")
        if obj_id is not None:
            data = data[data[:, col["obj_id"]] == obj_id]
            if not len(data):
                raise TrajectoryError(f"{where}: no rows with obj_id {obj_id}")
    elif obj_id is not None:
        raise TrajectoryError(f"{where}: body_motion.obj_id is set but the table has no "
                              "obj_id column")
    names = [time_col, "x", "y", "z"]
    attitude = next((a for a in (EULER_RAD, EULER_DEG, QUATERNION)
                     if all(c in col for c in a)), None)
    names += list(attitude or ())
    values = data[:, [col[c] for c in names]]
    bad = np.flatnonzero(~np.isfinite(values).all(axis=1))
    if len(bad):
        raise TrajectoryError(f"{where}: row {bad[0] + 1} of the data has a missing or "
                              "non-finite value")
    if len(values) < MIN_ROWS:
        raise TrajectoryError(f"{where}: {len(values)} rows; a trajectory needs at least "
                              f"{MIN_ROWS}")
    t = values[:, 0] - values[0, 0]
    steps = np.diff(t)
    if np.any(steps <= 0):
        k = int(np.flatnonzero(steps <= 0)[0])
        raise TrajectoryError(f"{where}: {time_col} must increase row by row (rows {k + 1} "
                              f"and {k + 2} of the data: {values[k, 0]!r}, "
                              f"{values[k + 1, 0]!r})")
    return Samples(t, values[:, 1:4].copy(), _rotations(values[:, 4:], attitude, where))


def _rotations(values: np.ndarray, attitude: tuple | None, where: Path) -> np.ndarray | None:
    from flycore.rotations import rotation_from_euler

    if attitude is None:
        return None
    if attitude == QUATERNION:
        from scipy.spatial.transform import Rotation

        norm = np.linalg.norm(values, axis=1)
        if np.any(np.abs(norm - 1.0) > 1e-3):
            k = int(np.flatnonzero(np.abs(norm - 1.0) > 1e-3)[0])
            raise TrajectoryError(f"{where}: row {k + 1} of the data: qw, qx, qy, qz is "
                                  f"not a unit quaternion (norm {norm[k]:.4g})")
        # scalar-last for SciPy; normalised, so a rounded file is still a rotation
        return Rotation.from_quat(values[:, [1, 2, 3, 0]] / norm[:, None]).as_matrix()
    angles = np.radians(values) if attitude == EULER_DEG else values
    return np.array([rotation_from_euler(*row) for row in angles])


def heading_rotations(samples: Samples, body_angle: float, roll: float) -> np.ndarray:
    """Attitudes for a point track: the heading along the horizontal velocity of the
    position spline (unwrapped; held over samples where the fly barely moves), the body
    angle and roll given (rad)."""
    from scipy.interpolate import CubicSpline

    from flycore.rotations import rotation_from_euler

    v = CubicSpline(samples.t, samples.position)(samples.t, 1)
    speed = np.hypot(v[:, 0], v[:, 1])
    yaw = np.arctan2(v[:, 1], v[:, 0])
    # Below 1 cm/s the direction of travel is noise: keep the last good heading.
    moving = speed > 0.01
    if not moving.any():
        yaw[:] = 0.0
    else:
        first = int(np.argmax(moving))
        yaw[:first] = yaw[first]
        for k in range(first + 1, len(yaw)):
            if not moving[k]:
                yaw[k] = yaw[k - 1]
    yaw = np.unwrap(yaw)
    return np.array([rotation_from_euler(roll, body_angle, y) for y in yaw])


class Trajectory:
    """The body's pose and velocity along a trajectory table, smoothly interpolated.

    Parameters
    ----------
    samples : the table read (`read_table`)
    rotation : body → world attitudes (n, 3, 3) when the table has none
    """

    def __init__(self, samples: Samples, rotation: np.ndarray | None = None):
        from scipy.interpolate import CubicSpline
        from scipy.spatial.transform import Rotation, RotationSpline

        rot = samples.rotation if samples.rotation is not None else rotation
        if rot is None:
            raise ValueError("a trajectory without attitudes needs `rotation`")
        self.duration = samples.duration
        self.position = CubicSpline(samples.t, samples.position)
        self.attitude = RotationSpline(samples.t, Rotation.from_matrix(rot))
        self._block = (-1, None)

    def poses(self, t: np.ndarray) -> np.ndarray:
        """(n, 12) rows ``[log R (3), p (3), ω (3), v (3)]`` at times `t` (s): the
        rotation vector of body → world, position (m), angular velocity (rad/s) and
        velocity (m/s), both world frame — a DART FreeJoint's positions and velocities."""
        t = np.clip(t, 0.0, self.duration)  # the last physics step may overrun by < dt
        rot = self.attitude(t)
        # RotationSpline's rate is body-frame (checked in tests/test_trajectory.py).
        omega_world = np.einsum("nij,nj->ni", rot.as_matrix(), self.attitude(t, 1))
        return np.hstack([rot.as_rotvec(), self.position(t), omega_world,
                          self.position(t, 1)])

    def at_step(self, step: int, dt: float) -> np.ndarray:
        """The pose row (`poses`) at physics step `step` (t = step × dt), from a block of
        BLOCK steps evaluated at once."""
        start, rows = self._block
        if rows is None or not start <= step < start + BLOCK:
            start = step
            rows = self.poses((start + np.arange(BLOCK)) * dt)
            self._block = (start, rows)
        return rows[step - start]


def check_duration(duration: float, table_duration: float, dt: float) -> None:
    """Raise ValueError unless the table covers the run (to within a physics step)."""
    if duration > table_duration + dt + 1e-12:
        raise ValueError(f"duration: {duration:g} s is longer than the trajectory table "
                         f"body_motion.table ({table_duration:g} s); shorten the run or "
                         "extend the table")

