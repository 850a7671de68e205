"""A recorded run as frames for the viewer's replay and the `.viser` export.

A recording holds the columns of `flycore run` (state, sensors, estimates, set-points,
mode commands), not the wings' joint angles: the wings are posed from the recorded
wingbeat phase and mode commands by the scenario's kinematics (`scene3d.WingKinematics`),
the law the plant itself follows, and the wind at the fly from the scenario's wind field.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flycore.kinematics import MODE_NAMES
from flycore.rotations import rotation_from_euler
from flycore.scenario import Scenario

from .scene3d import Frame

# Rows are stamped with a clock summed step by step, frame times by multiplication: the
# same instant can differ by a few ulps either way. A row this close to a time counts as
# at it (a physics step is ≥ 1 µs; summing 1e6 steps errs by ~1e-10 s).
SAME_INSTANT = 1e-9  # s


def read_recording(path: Path) -> dict[str, np.ndarray]:
    """Columns of a Parquet or CSV recording, float64."""
    path = Path(path)
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        table = pq.read_table(path)
    elif path.suffix == ".csv":
        import pyarrow.csv as pcsv

        table = pcsv.read_csv(path)
    else:
        raise ValueError(f"{path}: a recording is a .parquet or .csv file")
    cols = {n: table.column(n).to_numpy().astype(float) for n in table.column_names}
    if "t" not in cols or len(cols["t"]) == 0:
        raise ValueError(f"{path}: no rows with a time column 't'")
    return cols


class Replay:
    """Frames of one recording.

    Parameters
    ----------
    scenario : the validated scenario the recording ran
    columns : its columns (`read_recording`)
    label : what the viewer calls it
    """

    def __init__(self, scenario: Scenario, columns: dict[str, np.ndarray], label: str):
        self.scenario, self.columns, self.label = scenario, columns, label
        self.t = columns["t"]
        self.wind_table = scenario.wind.compile()

    @property
    def start(self) -> float:
        return float(self.t[0])

    @property
    def end(self) -> float:
        return float(self.t[-1])

    def index(self, t: float) -> int:
        """The last row at or before t (within `SAME_INSTANT`)."""
        i = np.searchsorted(self.t, t + SAME_INSTANT, side="right") - 1
        return int(np.clip(i, 0, len(self.t) - 1))

    def value(self, name: str, i: int) -> float:
        col = self.columns.get(name)
        return float(col[i]) if col is not None else float("nan")

    def frame(self, i: int) -> Frame:
        from flycore.wind import wind_velocity

        c, v = self.columns, self.value
        position = np.array([v("x", i), v("y", i), v("z", i)])
        modes = np.array([v(m, i) if m in c else 0.0 for m in MODE_NAMES])
        force = np.array([v("force_x", i), v("force_y", i), v("force_z", i)])
        return Frame(
            t=float(self.t[i]), position=position,
            rotation=rotation_from_euler(v("roll", i), v("pitch", i), v("yaw", i)),
            phase=v("wing_phase", i), modes=np.nan_to_num(modes), force=force,
            wind=wind_velocity(self.wind_table, float(self.t[i]), position))

    def window(self, i: int, seconds: float) -> dict[str, np.ndarray]:
        """Every column over the `seconds` before row i (the plots' scrolling window)."""
        j = int(np.searchsorted(self.t, self.t[i] - seconds))
        return {k: col[j:i + 1] for k, col in self.columns.items()}
