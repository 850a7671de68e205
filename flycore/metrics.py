"""Summary metrics of one run, computed on wingbeat-averaged signals.

A metric is a function ``metric(run, **params) -> float`` of a `Run` (the recording of
one simulation) and keyword parameters from the sweep file. The library below covers
the usual step-response and robustness figures; a user names their own function as
``module:function`` with the same signature (docs/sweeps.md).

Every signal a metric reads is averaged over one wingbeat first
(`flycore.analysis.wingbeat_average`): the wingbeat ripple of the body (paper Figs.
10–12) is not what a settling time or an altitude loss is about. Times are in s,
signals in the recorder's SI units (README: the recorded columns).
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from flycore.analysis import wingbeat_average


class MetricError(ValueError):
    """A metric that cannot be computed as asked; the message names the metric and field."""


@dataclass
class Run:
    """One run as the metrics see it.

    Attributes
    ----------
    columns : recorded signals by name (raw, SI units)
    frequency : baseline wingbeat frequency (Hz), the averaging window's inverse
    duration : the scenario's requested duration (s); shorter recordings stopped early
    error : the divergence message when the simulation stopped on a non-finite state
    """

    columns: dict[str, np.ndarray]
    frequency: float
    duration: float
    error: str | None = None
    _averaged: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    @property
    def t(self) -> np.ndarray:
        return self.columns["t"]

    def __getitem__(self, signal: str) -> np.ndarray:
        """The wingbeat-averaged signal."""
        if signal not in self.columns:
            raise MetricError(f"signal {signal!r} is not recorded; recorded: "
                              f"{sorted(self.columns)}")
        if signal not in self._averaged:
            values = self.columns[signal]
            self._averaged[signal] = (wingbeat_average(self.t, values, self.frequency)
                                      if len(values) > 1 else values.copy())
        return self._averaged[signal]

    def window(self, after: float = 0.0, before: float | None = None) -> np.ndarray:
        """Boolean mask of the samples with after ≤ t ≤ before (s)."""
        t = self.t
        mask = t >= after
        if before is not None:
            mask &= t <= before
        if not mask.any():
            raise MetricError(f"no samples between t = {after} s and {before} s "
                              f"(recording ends at {t[-1] if len(t) else 0.0:.4g} s)")
        return mask

    def initial(self, signal: str, until: float = 0.0) -> float:
        """Mean of the averaged signal over the wingbeat before `until` (s); the first
        sample when the run starts there."""
        t = self.t
        sel = (t < until) & (t >= until - 1.0 / self.frequency)
        if not sel.any():
            sel = t <= t[0]
        return float(np.mean(self[signal][sel]))


def _settled_after(t: np.ndarray, inside: np.ndarray) -> float:
    """First time from which `inside` stays true to the end (inf if it ends outside)."""
    if not inside[-1]:
        return math.inf
    outside = np.flatnonzero(~inside)
    return float(t[0] if len(outside) == 0 else t[outside[-1] + 1])


def settling_time(run: Run, signal: str, target: float, band: float,
                  after: float = 0.0) -> float:
    """Time (s, from `after`) until `signal` enters ``target ± band`` and stays there to
    the end of the run; inf if it does not end inside the band."""
    mask = run.window(after)
    s = _settled_after(run.t[mask], np.abs(run[signal][mask] - target) <= band)
    return s - after


def overshoot(run: Run, signal: str, target: float, after: float = 0.0) -> float:
    """Largest excursion beyond `target` after a step towards it, as a fraction of the
    step (0: none). The step starts from the signal's mean over the wingbeat before
    `after` (s)."""
    start = run.initial(signal, after)
    step = target - start
    if step == 0:
        raise MetricError(f"overshoot of {signal}: the signal starts at its target {target}")
    s = run[signal][run.window(after)]
    return max(0.0, float(np.max((s - target) / step)))


def steady_state_error(run: Run, signal: str, target: float, last: float = 0.1) -> float:
    """|mean of `signal` over the final `last` seconds − target|."""
    mask = run.window(run.t[-1] - last)
    return abs(float(np.mean(run[signal][mask])) - target)


def rms(run: Run, signal: str, target: float = 0.0, after: float = 0.0,
        before: float | None = None) -> float:
    """Root mean square of ``signal − target`` over after ≤ t ≤ before (s)."""
    e = run[signal][run.window(after, before)] - target
    return float(np.sqrt(np.mean(e * e)))


def max_deviation(run: Run, signal: str, reference: float | None = None, after: float = 0.0,
                  direction: str = "both") -> float:
    """Largest deviation of `signal` from `reference` after `after` (s).

    reference : default the signal's mean over the wingbeat before `after`
    direction : ``both`` |s − ref|, ``below`` ref − s (e.g. altitude loss on ``z``),
        ``above`` s − ref; never negative
    """
    if direction not in ("both", "below", "above"):
        raise MetricError(f"max_deviation.direction: {direction!r} is not one of "
                          "both, below, above")
    ref = run.initial(signal, after) if reference is None else reference
    d = run[signal][run.window(after)] - ref
    d = {"both": np.abs(d), "below": -d, "above": d}[direction]
    return max(0.0, float(np.max(d)))


def distance_flown(run: Run, after: float = 0.0, before: float | None = None) -> float:
    """Path length (m) of the wingbeat-averaged centre of mass between the two times."""
    mask = run.window(after, before)
    p = np.stack([run[c][mask] for c in ("x", "y", "z")], axis=1)
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


def recovery_time(run: Run, signal: str, start: float, band: float) -> float:
    """Time (s) after a perturbation at `start` until `signal` is back within ± band of
    its value over the wingbeat before `start` and stays there; inf if not by the end."""
    mask = run.window(start)
    ref = run.initial(signal, start)
    return _settled_after(run.t[mask], np.abs(run[signal][mask] - ref) <= band) - start


def diverged(run: Run, max_tilt_deg: float = 90.0, max_distance: float | None = None) -> float:
    """1.0 if the run diverged, else 0.0: the state became non-finite (the simulation
    stopped), the averaged roll or the pitch change from the start exceeded
    `max_tilt_deg` (the fly tumbled), or the body left a sphere of `max_distance` (m)
    around its start."""
    if run.error is not None:
        return 1.0
    limit = math.radians(max_tilt_deg)
    pitch = run["pitch"]
    if np.max(np.abs(run["roll"])) > limit or np.max(np.abs(pitch - pitch[0])) > limit:
        return 1.0
    if max_distance is not None:
        p = np.stack([run.columns[c] for c in ("x", "y", "z")], axis=1)
        if np.max(np.linalg.norm(p - p[0], axis=1)) > max_distance:
            return 1.0
    return 0.0


LIBRARY: dict[str, Callable[..., float]] = {
    f.__name__: f for f in (settling_time, overshoot, steady_state_error, rms,
                            max_deviation, distance_flown, recovery_time, diverged)
}


def resolve(kind: str) -> Callable[..., float]:
    """A library metric by name, or a user's function named ``module:function``."""
    if kind in LIBRARY:
        return LIBRARY[kind]
    if ":" not in kind:
        raise MetricError(f"metric kind {kind!r} is not one of {sorted(LIBRARY)} "
                          "nor a module:function")
    module, _, name = kind.partition(":")
    try:
        func = getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as err:
        raise MetricError(f"metric {kind!r}: {err}") from None
    if not callable(func):
        raise MetricError(f"metric {kind!r} is not callable")
    return func


def compute(run: Run, specs: dict[str, dict]) -> dict[str, float]:
    """Every metric of `specs` (name → ``{kind, **params}``) on one run.

    A metric that cannot be computed on this run (e.g. a window past the end of a run
    that stopped early) gives NaN; a wrong parameter raises MetricError naming it.
    """
    out = {}
    for name, spec in specs.items():
        params = {k: v for k, v in spec.items() if k != "kind"}
        func = resolve(spec["kind"])
        try:
            value = func(run, **params)
        except TypeError as err:
            raise MetricError(f"metrics.{name}: {err}") from None
        except MetricError:
            if run.error is None:
                raise
            value = math.nan
        out[name] = float(value)
    return out
