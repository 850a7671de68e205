"""Time-series recorder: named float columns, unbounded (headless) or a bounded window
(interactive), exported to CSV or Parquet by file extension."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from flycore import provenance as prov


class Recorder:
    """Rows of named float64 columns.

    Parameters
    ----------
    columns : column names, in order
    window : keep only the newest `window` rows (None: keep everything)
    """

    def __init__(self, columns: list[str], window: int | None = None):
        self.columns = list(columns)
        self.index = {c: i for i, c in enumerate(self.columns)}
        self.window = window
        # Rows are allocated as they come (doubling), a window's up to its size and then
        # reused as a ring: a live session asks for no memory it has not recorded yet.
        self._data = np.empty((min(window, 1024) if window else 1024, len(self.columns)))
        self._n = 0  # rows ever appended (the next row's absolute index)
        self._lo = 0  # absolute index of the oldest row kept

    @classmethod
    def from_array(cls, columns: list[str], data: np.ndarray) -> Recorder:
        """An unbounded recorder holding `data` (rows × columns), e.g. read back from a
        Parquet recording, so that it saves exactly as the original would."""
        rec = cls(columns)
        rec._data = np.array(data, dtype=float, copy=True).reshape(-1, len(columns))
        rec._n, rec._lo = rec._data.shape[0], 0
        return rec

    def __len__(self) -> int:
        return self._n - self._lo

    def append(self, row: np.ndarray) -> None:
        """Append one row (values in `columns` order)."""
        cap = self._data.shape[0]
        if self._n >= cap and (not self.window or cap < self.window):
            grown = 2 * cap if not self.window else min(2 * cap, self.window)
            self._data = np.concatenate([self._data, np.empty((grown - cap,
                                                                len(self.columns)))])
        self._data[self._n % self._data.shape[0]] = row
        self._n += 1
        if self.window and self._n - self._lo > self.window:
            self._lo += 1  # the ring's oldest row was just overwritten

    def rows_since(self, n: int) -> np.ndarray:
        """Rows appended after the first n (an unbounded recorder; a view, not a copy) —
        for writing a recording out as it grows."""
        if self.window:
            raise ValueError("rows_since needs an unbounded recorder (window=None)")
        return self._data[n:self._n]

    def array(self) -> np.ndarray:
        """All kept rows, oldest first, as an (n, columns) array (a copy)."""
        cap = self._data.shape[0]
        a, b = self._lo % cap, self._n % cap
        if self._n - self._lo < cap and a <= b:  # not wrapped (or empty)
            return self._data[a:a + len(self)].copy()
        return np.concatenate([self._data[a:], self._data[:b]])

    def __getitem__(self, column: str) -> np.ndarray:
        return self.array()[:, self.index[column]]

    def as_dict(self) -> dict[str, np.ndarray]:
        a = self.array()
        return {c: a[:, i] for i, c in enumerate(self.columns)}

    def truncate(self, n: int) -> None:
        """Forget rows appended after the first n (to restore a snapshot). A ring keeps
        only those of the first n it still holds: rows it has overwritten are gone."""
        self._n = min(self._n, n)
        self._lo = min(self._lo, self._n)

    def kept_columns(self, data: np.ndarray | None = None) -> list[str]:
        """The columns a file gets: those with a value in at least one row (of `data`,
        default every kept row). A column that is NaN throughout belongs to a block the
        scenario lacks or leaves off (a stripe detector without a stripe, a disabled
        control loop) and is left out."""
        a = self.array() if data is None else data
        if not len(a):
            return list(self.columns)
        has = ~np.isnan(a).all(axis=0)
        return [c for c, keep in zip(self.columns, has, strict=True) if keep]

    def save(self, path: str | Path, since: float | None = None,
             provenance: dict | None = None) -> int:
        """Write CSV (``.csv``) or Parquet (``.parquet``), chosen by the extension; only the
        rows from time `since` (s, column ``t``) on when given. Returns the rows written.

        Columns that are NaN in every written row are left out (`kept_columns`); −0 is
        written as 0. `provenance` (flycore.provenance.make) goes into a Parquet file's
        schema metadata, or a JSON sidecar beside a CSV file. Raises ValueError for
        another extension.
        """
        path = Path(path)
        if path.suffix not in (".csv", ".parquet"):
            raise ValueError(f"{path}: unknown format {path.suffix or '(no extension)'!r}; "
                             "Recorder.save writes .csv or .parquet")
        data = self.array()
        if since is not None:
            data = data[data[:, self.index["t"]] >= since]
        columns = self.kept_columns(data)
        a = data[:, [self.index[c] for c in columns]]  # a copy (fancy indexing)
        a += 0.0  # −0.0 + 0.0 = 0.0, in place: a full live ring is ~100 MB a copy
        # Written whole under a temporary name, synced, then renamed: a crash or a full
        # disk leaves the old file (or none), never half a recording.
        part = path.with_name(f".{path.stem}.part{path.suffix}")
        try:
            if path.suffix == ".csv":
                np.savetxt(part, a, delimiter=",", header=",".join(columns), comments="",
                           fmt="%.10g")
            else:
                import pyarrow as pa
                import pyarrow.parquet as pq

                table = pa.table({c: a[:, i] for i, c in enumerate(columns)})
                if provenance is not None:
                    table = prov.attach(table, provenance)
                pq.write_table(table, part)
            replace_synced(part, path)
        except BaseException:
            part.unlink(missing_ok=True)
            raise
        if path.suffix == ".csv" and provenance is not None:
            prov.write_sidecar(path, provenance)
        return data.shape[0]


def replace_synced(part: Path, path: Path) -> None:
    """Rename a fully written file over `path` durably: its data synced first, then the
    rename, then the folder (so a power loss leaves the old file or the new one)."""
    with open(part, "rb+") as f:
        os.fsync(f.fileno())
    os.replace(part, path)
    fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
