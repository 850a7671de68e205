"""`flycore plot-sweep`: a sweep's metric over one axis (line) or two (heat map), PNG.

Points with status ``diverged`` or ``failed`` have no trustworthy metric: a line plot
marks them with a cross at the axis value, a heat map leaves their cell grey and
labels it. Several points at the same axis values (random draws, or axes not plotted)
are averaged, and the count is said in the title. Two random axes (values that do not
form a grid) give a scatter coloured by the metric.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from flycore.sweep import SweepError, read_table


def _numeric(values: list, column: str) -> np.ndarray:
    try:
        return np.array([math.nan if v is None else float(v) for v in values])
    except (TypeError, ValueError):
        raise SweepError(f"axis {column!r} is not numeric; choose others with --axes") from None


def _grouped(x: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    keys = np.unique(x[np.isfinite(x)])
    return keys, np.array([np.nanmean(ys[x == k]) if np.isfinite(ys[x == k]).any()
                           else math.nan for k in keys])


def plot_sweep(out_dir: str | Path, metric: str, axes: list[str] | None = None,
               path: str | Path | None = None) -> Path:
    """Draw `metric` of the sweep in `out_dir` against its axes; returns the PNG path
    (default ``<out_dir>/<metric>.png``).

    axes : one or two parameter columns (default: the sweep's axes, which must be one
        or two; explicit points off the grid are left out when they lack a value)
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    table = read_table(out_dir)
    sweep = json.loads((out_dir / "sweep.json").read_text())
    if metric not in table:
        raise SweepError(f"--metric {metric!r}: not a metric of this sweep; metrics: "
                         f"{sorted(sweep['metrics'])}")
    if axes is None:
        axes = [a["name"] or a["field"] for a in sweep["axes"]]
    if not 1 <= len(axes) <= 2:
        raise SweepError(f"the sweep has {len(axes)} axes {axes}: choose one or two "
                         "with --axes")
    for a in axes:
        if a not in table:
            raise SweepError(f"--axes {a!r}: not a parameter column; columns: "
                             f"{sorted(table)}")
    status = np.array(table["status"])
    ok = status == "ok"
    y = np.where(ok, np.array(table[metric], dtype=float), math.nan)
    coords = [_numeric(table[a], a) for a in axes]
    on_axes = np.all([np.isfinite(c) for c in coords], axis=0)
    used = on_axes & ok
    per_cell = (np.bincount(np.unique(np.stack(coords, 1)[used], axis=0,
                                      return_inverse=True)[1].ravel()).max()
                if used.any() else 0)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    title = f"{sweep.get('name', 'sweep')}: {metric}"
    if per_cell > 1:
        title += f" (mean of {per_cell} points per value)"
    if len(axes) == 1:
        x = coords[0]
        keys, mean = _grouped(x[on_axes], y[on_axes])
        ax.plot(x[on_axes & ok], y[on_axes & ok], ".", color="0.6", label="points")
        ax.plot(keys, mean, "o-", label="mean")
        bad = on_axes & ~ok
        if bad.any():
            low = np.nanmin(y) if np.isfinite(y).any() else 0.0
            ax.plot(x[bad], np.full(bad.sum(), low), "x", color="tab:red",
                    label="diverged / failed")
        ax.set_xlabel(axes[0])
        ax.set_ylabel(metric)
        ax.legend()
    elif len(np.unique(coords[0][on_axes])) * len(np.unique(coords[1][on_axes])) > \
            2 * on_axes.sum():
        # Random axes: a scatter coloured by the metric, not a mostly empty grid.
        dots = ax.scatter(coords[0][used], coords[1][used], c=y[used], cmap="viridis")
        fig.colorbar(dots, ax=ax, label=metric)
        bad = on_axes & ~ok
        ax.plot(coords[0][bad], coords[1][bad], "x", color="tab:red",
                label="diverged / failed")
        if bad.any():
            ax.legend()
        ax.set_xlabel(axes[0])
        ax.set_ylabel(axes[1])
    else:
        xs = np.unique(coords[0][on_axes])
        ys = np.unique(coords[1][on_axes])
        grid = np.full((len(ys), len(xs)), math.nan)
        broken = np.zeros_like(grid, dtype=bool)
        for i, yv in enumerate(ys):
            for j, xv in enumerate(xs):
                cell = on_axes & (coords[0] == xv) & (coords[1] == yv)
                if np.isfinite(y[cell]).any():
                    grid[i, j] = np.nanmean(y[cell])
                broken[i, j] = cell.any() and not ok[cell].all()
        ax.set_facecolor("0.85")
        mesh = ax.pcolormesh(np.arange(len(xs) + 1) - 0.5, np.arange(len(ys) + 1) - 0.5,
                             np.ma.masked_invalid(grid), cmap="viridis")
        fig.colorbar(mesh, ax=ax, label=metric)
        for i in range(len(ys)):
            for j in range(len(xs)):
                if broken[i, j]:
                    ax.text(j, i, "diverged\n/ failed", ha="center", va="center",
                            fontsize=7, color="tab:red")
        ax.set_xticks(range(len(xs)), [f"{v:.4g}" for v in xs])
        ax.set_yticks(range(len(ys)), [f"{v:.4g}" for v in ys])
        ax.set_xlabel(axes[0])
        ax.set_ylabel(axes[1])
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    path = Path(path) if path else out_dir / f"{metric}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
