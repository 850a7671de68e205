"""The wiring of Figure 1: the one place where blocks meet.

A `Simulation` owns the plant and the blocks around it and runs them at their own
rates: physics every step, the recorder (and, in later layers, sensors and control)
every k steps. It advances in chunks on command, and can be snapshotted and
restored, so a server can run it interactively and a sweep can run it headless.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from flycore.plant import Plant
from flycore.recorder import Recorder
from flycore.scenario import Scenario

STATE_COLUMNS = [
    "t", "x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw",
    "roll_rate", "pitch_rate", "yaw_rate", "force_x", "force_y", "force_z",
    "roll_torque", "pitch_torque", "yaw_torque", "wing_phase", "frequency",
]


@dataclass
class Task:
    """A block run every `period` physics steps (first at step 0)."""

    name: str
    period: int
    run: Callable[[], None]


def steps_for(interval: float, dt: float, name: str) -> int:
    """Whole physics steps in `interval` seconds (≥ 1)."""
    k = max(1, round(interval / dt))
    if abs(k * dt - interval) > 1e-9 + 1e-6 * interval:
        raise ValueError(f"{name}: interval {interval} s is not a multiple of dt = {dt} s")
    return k


class Simulation:
    """One fly in one scenario.

    Parameters
    ----------
    scenario : validated Scenario
    window : recorder rows to keep (None keeps everything: headless runs)
    """

    def __init__(self, scenario: Scenario, window: int | None = None):
        self.scenario = scenario
        self.plant = Plant(scenario)
        self.columns = list(STATE_COLUMNS)
        self.recorder = Recorder(self.columns, window=window)
        self.tasks: list[Task] = [
            Task("record", steps_for(scenario.record.interval, scenario.dt, "record.interval"),
                 self._record),
        ]
        self._record()

    # --- running -----------------------------------------------------------------
    @property
    def t(self) -> float:
        return self.plant.t

    def advance(self, duration: float, progress: Callable[[float], None] | None = None) -> None:
        """Run `duration` seconds (rounded to whole steps), blocks at their rates.

        progress : called with the simulated seconds done after each chunk.
        """
        target = self.plant.steps + max(0, round(duration / self.plant.dt))
        while self.plant.steps < target:
            now = self.plant.steps
            nxt = min(now + t.period - now % t.period for t in self.tasks)
            self.plant.step(min(nxt, target) - now)
            for task in self.tasks:
                if self.plant.steps % task.period == 0:
                    task.run()
            if progress:
                progress(self.plant.t)

    def run(self, progress: Callable[[float], None] | None = None) -> Recorder:
        """Run the scenario's whole duration from where it stands; returns the recorder."""
        remaining = self.scenario.duration - self.plant.t
        self.advance(max(0.0, remaining), progress)
        return self.recorder

    # --- recording ---------------------------------------------------------------
    def signals(self) -> dict[str, float]:
        """Every recorded signal now, by column name."""
        return self.plant.state()

    def _record(self) -> None:
        s = self.signals()
        self.recorder.append(np.array([s[c] for c in self.columns]))

    # --- snapshots ---------------------------------------------------------------
    def snapshot(self) -> dict:
        """Everything needed to resume this run bit for bit (plain numpy data)."""
        p = self.plant
        return {
            "steps": p.steps,
            "positions": p.skel.getPositions().copy(),
            "velocities": p.skel.getVelocities().copy(),
            "clock": p.clock.copy(),
            "modes": p.modes.copy(),
            "prev_speed": p.prev_speed.copy(),
            "out": p.out.copy(),
            "recorded": self.recorder._n,
            "blocks": self._block_states(),
        }

    def restore(self, snap: dict) -> None:
        """Return to a snapshot taken from this simulation; later rows are dropped."""
        p = self.plant
        p.steps = snap["steps"]
        p.t = p.steps * p.dt
        p.skel.setPositions(snap["positions"])
        p.skel.setVelocities(snap["velocities"])
        p.clock[:] = snap["clock"]
        p.modes[:] = snap["modes"]
        p.prev_speed[:] = snap["prev_speed"]
        p.out[:] = snap["out"]
        self.recorder.truncate(snap["recorded"])
        self._restore_blocks(copy.deepcopy(snap["blocks"]))

    def _block_states(self) -> dict:
        return {}

    def _restore_blocks(self, states: dict) -> None:
        pass
