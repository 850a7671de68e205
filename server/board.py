"""The session's published snapshot: one shared-memory block that the session process
writes after every chunk it simulates and that the server process (REST API, viewer,
streams) reads without asking — so readers never wait on the simulation, and the
simulation never waits on readers.

A seqlock keeps reads consistent: the writer makes the sequence number odd, writes, and
makes it even again; a reader copies the block and retries if the number was odd or
changed meanwhile. Numbers live in a float64 array laid out by `LAYOUT`; the few strings
(status reason, preset name…) in a JSON block beside it, rewritten only when they change.
"""

from __future__ import annotations

import json
import time
from multiprocessing import shared_memory

import numpy as np

from flycore.kinematics import MODE_NAMES
from flycore.lptc import COLUMNS as LPTC_COLUMNS
from flycore.simulation import (
    ESTIMATE_NAMES,
    HALTERE_COLUMNS,
    SETPOINT_COLUMNS,
    STATE_COLUMNS,
    VISION_COLUMNS,
)

# Every signal a snapshot carries, by recorder column name (NaN where the loaded scenario
# lacks the block): the state, sensors, controller estimates, set-points and modes.
SIGNALS = (STATE_COLUMNS + HALTERE_COLUMNS + VISION_COLUMNS
           + [f"estimate_{n}" for n in ESTIMATE_NAMES] + SETPOINT_COLUMNS + list(MODE_NAMES)
           + LPTC_COLUMNS)
MAX_WINGS = 8  # the scenario schema's limit (MorphologyConfig.wings)
# Each eye map by its number of ommatidia, which `eye_n` carries: the paper's icosphere of
# 3 subdivisions (flycore.eye) and Buchner's (1971) measured 2 × 699 (flycore.eye_map).
EYE_MAPS_BY_SIZE = {642: "paper2006", 1398: "buchner1971"}
MAX_OMMATIDIA = max(EYE_MAPS_BY_SIZE)

STATUS = ("paused", "running", "diverged", "loading", "failed")

LAYOUT: dict[str, int] = {
    "seq": 1,
    "t": 1,            # s, simulated
    "status": 1,       # index into STATUS
    "speed": 1,        # × real time; −1: as fast as possible
    "rtf": 1,          # achieved real-time factor over the last second of running
    "behind": 1,       # 1 when the machine cannot keep the chosen speed
    "revision": 1,     # counts every change to the live scenario (gains, gusts, loads)
    "epoch": 1,        # counts loads and resets (time went back)
    "wall": 1,         # time.time() of this publication
    "signals": len(SIGNALS),
    "body_quaternion": 4,           # wxyz, body → world
    "body_position": 3,             # m, world
    "n_wings": 1,
    "wing_quaternions": 4 * MAX_WINGS,  # wxyz, wing → body
    "wind": 3,                      # m/s, world, air velocity at the fly
    "external_torque": 3,           # N·m, named body axes (roll, pitch, yaw): pulses now
    "eye_valid": 1,                 # 1 when `eye` holds the ommatidia's current view
    "eye_n": 1,                     # ommatidia in `eye` (EYE_MAPS_BY_SIZE)
    "eye": 3 * MAX_OMMATIDIA,       # RGB per ommatidium, 0..1, from the front
}
OFFSETS: dict[str, slice] = {}
_at = 0
for _name, _size in LAYOUT.items():
    OFFSETS[_name] = slice(_at, _at + _size)
    _at += _size
SIZE = _at
META_BYTES = 64 * 1024


class Board:
    """The shared block; `create` in the session's parent, `attach` in the session."""

    def __init__(self, shm: shared_memory.SharedMemory, owner: bool):
        self.shm, self.owner = shm, owner
        self.values = np.ndarray((SIZE,), dtype=np.float64, buffer=shm.buf)
        self.meta_len = np.ndarray((2,), dtype=np.int64, buffer=shm.buf, offset=8 * SIZE)
        self._meta_at = 8 * SIZE + 16

    @classmethod
    def create(cls) -> Board:
        shm = shared_memory.SharedMemory(create=True, size=8 * SIZE + 16 + META_BYTES)
        board = cls(shm, owner=True)
        board.values[:] = np.nan
        board.values[OFFSETS["seq"]] = 0
        board.meta_len[:] = 0
        return board

    @classmethod
    def attach(cls, name: str) -> Board:
        return cls(shared_memory.SharedMemory(name=name), owner=False)

    @property
    def name(self) -> str:
        return self.shm.name

    # --- writer (the session process only) -------------------------------------
    def write(self, fields: dict[str, object], meta: dict | None = None) -> None:
        """Publish `fields` (names of LAYOUT) and, when given, a new meta document."""
        v = self.values
        seq = int(v[0])
        v[0] = seq + 1  # odd: writing
        for name, value in fields.items():
            value = np.ravel(value)  # a shorter value fills its field from the front (eye)
            start = OFFSETS[name].start
            v[start:start + value.size] = value
        v[OFFSETS["wall"]] = time.time()
        if meta is not None:
            raw = json.dumps(meta, default=float).encode()[:META_BYTES]
            self.shm.buf[self._meta_at:self._meta_at + len(raw)] = raw
            self.meta_len[0] = len(raw)
        v[0] = seq + 2  # even: consistent

    # --- readers -----------------------------------------------------------------
    def read(self) -> tuple[np.ndarray, dict]:
        """A consistent copy of (values, meta)."""
        for _ in range(10000):
            seq = self.values[0]
            if seq % 2 == 0:
                values = self.values.copy()
                n = int(self.meta_len[0])
                raw = bytes(self.shm.buf[self._meta_at:self._meta_at + n])
                if self.values[0] == seq:
                    return values, (json.loads(raw) if n else {})
            time.sleep(0)
        raise RuntimeError("the session's snapshot stayed inconsistent")

    def close(self) -> None:
        del self.values, self.meta_len
        self.shm.close()
        if self.owner:
            self.shm.unlink()


def field(values: np.ndarray, name: str) -> np.ndarray:
    """One LAYOUT field of a `Board.read` copy."""
    return values[OFFSETS[name]]


def signals(values: np.ndarray) -> dict[str, float]:
    """The SIGNALS of a `Board.read` copy, by name."""
    return dict(zip(SIGNALS, field(values, "signals").tolist(), strict=True))
