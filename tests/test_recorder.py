"""The recorder's ring (a live session's bounded window): rows kept in order, and a
truncate that restores a snapshot keeps only rows the ring still holds."""

import numpy as np

from flycore.recorder import Recorder


def _ring(window: int, rows: int) -> Recorder:
    rec = Recorder(["t"], window=window)
    for i in range(rows):
        rec.append(np.array([float(i)]))
    return rec


def test_a_ring_keeps_the_newest_rows_oldest_first():
    assert _ring(3, 5)["t"].tolist() == [2.0, 3.0, 4.0]
    assert _ring(3, 2)["t"].tolist() == [0.0, 1.0]
    assert _ring(3, 3)["t"].tolist() == [0.0, 1.0, 2.0]


def test_truncating_a_wrapped_ring_keeps_no_row_it_has_overwritten():
    # window 3, rows 0…4: the ring holds rows 2, 3, 4; row 0 was overwritten by row 3, so
    # truncating to the first row leaves nothing (it used to leave [3.], a later row).
    rec = _ring(3, 5)
    rec.truncate(1)
    assert rec["t"].tolist() == [] and len(rec) == 0
    rec.append(np.array([1.5]))
    assert rec["t"].tolist() == [1.5]
    rec = _ring(3, 5)
    rec.truncate(4)  # rows 2 and 3 are still held
    assert rec["t"].tolist() == [2.0, 3.0]
    rec.append(np.array([9.0]))
    rec.append(np.array([10.0]))
    assert rec["t"].tolist() == [3.0, 9.0, 10.0]


def test_a_large_window_is_allocated_as_rows_come():
    rec = Recorder(["t", "x"], window=10_000_000)  # 160 MB if allocated at once
    assert rec._data.nbytes <= 1024 * 2 * 8
    for i in range(3000):
        rec.append(np.array([float(i), 0.0]))
    assert rec["t"].tolist() == [float(i) for i in range(3000)]
    assert rec._data.shape[0] == 4096  # doubled twice from 1024


def test_an_unbounded_recorder_keeps_every_row():
    rec = Recorder(["t"])
    for i in range(2500):
        rec.append(np.array([float(i)]))
    assert rec["t"].tolist() == [float(i) for i in range(2500)]
    assert rec.rows_since(2490)[:, 0].tolist() == [float(i) for i in range(2490, 2500)]
