"""Calibrations that turn the wide-field neuron's output into physical units.

The H-R EMD output depends on the scene's texture and contrast (and non-linearly on
image speed), so Eq. 37's coefficients are measured in the scene the fly flies in, by
moving the fly along prescribed trajectories — as one would calibrate a real sensor.
"""

from __future__ import annotations

import numpy as np

from flycore.scenario import Scenario
from flycore.simulation import Simulation


def _mean_wfi(scenario: Scenario, position, velocity, yaw_rate: float, settle: float) -> float:
    data = scenario.model_dump(mode="json")
    data.update(duration=settle + 0.2, controller=None,
                sensors={"vision": True, "halteres": False},
                body_motion={"kind": "prescribed", "velocity": list(velocity),
                             "yaw_rate": yaw_rate})
    data["initial"]["position"] = list(position)
    sim = Simulation(Scenario.model_validate(data))
    sim.run()
    r = sim.recorder
    return float(np.mean(r["wfi"][r["t"] > settle]))


def tunnel_gains(scenario: Scenario, speed: float, offset: float = 0.01,
                 yaw_rate: float = 1.0, settle: float = 0.2) -> dict[str, float]:
    """Eq. 37's two coefficients in the scenario's scene, at the flight `speed` (m/s).

    Returns ``rotation_gain`` (the WFI per rad/s of yaw is −rotation_gain: the fly turning
    in place on the mid-line) and ``position_gain`` (WFI per m of lateral offset, flying
    straight at `speed` along world x, `offset` m either side of the start position).
    """
    x, y, z = scenario.initial.position
    v = (speed, 0.0, 0.0)
    turning = (_mean_wfi(scenario, (x, y, z), (0, 0, 0), yaw_rate, settle)
               - _mean_wfi(scenario, (x, y, z), (0, 0, 0), -yaw_rate, settle)) / 2
    left = _mean_wfi(scenario, (x, y + offset, z), v, 0.0, settle)
    right = _mean_wfi(scenario, (x, y - offset, z), v, 0.0, settle)
    return {"rotation_gain": -turning / yaw_rate, "position_gain": (left - right) / (2 * offset)}
