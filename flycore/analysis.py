"""Post-processing of recordings: wingbeat averages and steady-state figures."""

from __future__ import annotations

import numpy as np


def wingbeat_average(t: np.ndarray, values: np.ndarray, frequency: float) -> np.ndarray:
    """Centred moving average of `values` over one wingbeat (1/frequency s).

    Removes the wingbeat's ripple (paper Figs. 10–12: "high frequency oscillations are
    due to the periodic forces produced by the fly's wings"). Ends use the samples
    available.
    """
    t = np.asarray(t, dtype=float)
    values = np.asarray(values, dtype=float)
    dt = float(np.median(np.diff(t)))
    n = max(1, int(round(1.0 / (frequency * dt))))
    kernel = np.ones(n)
    total = np.convolve(values, kernel, mode="same")
    count = np.convolve(np.ones_like(values), kernel, mode="same")
    return total / count


def settled_mean(t: np.ndarray, values: np.ndarray, last: float) -> float:
    """Mean of `values` over the final `last` seconds."""
    t = np.asarray(t)
    return float(np.mean(np.asarray(values)[t >= t[-1] - last]))
