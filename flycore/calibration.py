"""Calibrations that turn the wide-field and translation neurons' outputs into physical
units.

The H-R EMD output depends on the scene's texture and contrast (and non-linearly on
image speed), so Eq. 37's coefficients are measured in the scene the fly flies in, by
moving the fly along prescribed trajectories — as one would calibrate a real sensor.
"""

from __future__ import annotations

import numpy as np

from flycore.lptc import COLUMNS as LPTC_COLUMNS
from flycore.lptc import hs_yaw_signal
from flycore.scenario import Scenario
from flycore.simulation import Simulation


def _mean_visual(scenario: Scenario, position, velocity, yaw_rate: float, settle: float,
                 name: str = "wfi", window: float = 0.2) -> float:
    """Mean of the visual signal `name` over `window` s after `settle` s of prescribed
    motion: world `velocity` (m/s) and `yaw_rate` (rad/s) from `position` (m). `name`
    ``hs`` is the HS cells' yaw signal (flycore.lptc.hs_yaw_signal; needs
    motion_vision.lptc)."""
    data = scenario.model_dump(mode="json")
    data.update(duration=settle + window, controller=None,
                sensors={"vision": True, "halteres": False},
                body_motion={"kind": "prescribed", "velocity": list(velocity),
                             "yaw_rate": yaw_rate})
    data["initial"]["position"] = list(position)
    sim = Simulation(Scenario.model_validate(data))
    sim.run()
    r = sim.recorder
    late = r["t"] > settle
    if name == "hs":
        return float(np.mean(hs_yaw_signal({c: r[c][late] for c in LPTC_COLUMNS})))
    return float(np.mean(r[name][late]))


def tunnel_gains(scenario: Scenario, speed: float, offset: float = 0.01,
                 yaw_rate: float = 1.0, settle: float = 0.2,
                 window: float = 0.2, signal: str = "wfi") -> dict[str, float]:
    """Eq. 37's two coefficients in the scenario's scene, at the flight `speed` (m/s).

    Returns ``rotation_gain`` (the WFI per rad/s of yaw is −rotation_gain: the fly turning
    in place on the mid-line) and ``position_gain`` (WFI per m of lateral offset, flying
    straight at `speed` along world x, `offset` m either side of the start position),
    each averaged over `window` s after `settle` s (make it span whole texture periods:
    the wall's period over `speed`). `signal` ``hs``: the HS cells' yaw signal instead of
    the wide-field neuron (``controller.sensing.wide_field: hs``).
    """
    x, y, z = scenario.initial.position
    v = (speed, 0.0, 0.0)
    turning = (_mean_visual(scenario, (x, y, z), (0, 0, 0), yaw_rate, settle, signal, window)
               - _mean_visual(scenario, (x, y, z), (0, 0, 0), -yaw_rate, settle, signal,
                              window)) / 2
    left = _mean_visual(scenario, (x, y + offset, z), v, 0.0, settle, signal, window)
    right = _mean_visual(scenario, (x, y - offset, z), v, 0.0, settle, signal, window)
    return {"rotation_gain": -turning / yaw_rate, "position_gain": (left - right) / (2 * offset)}


def forward_flow_gain(scenario: Scenario, speed: float = 0.2,
                      speeds: tuple[float, ...] = (0.1, 0.15, 0.2, 0.25, 0.3),
                      settle: float = 0.2, window: float = 0.5,
                      position: tuple[float, float, float] | None = None) -> dict:
    """The translation neuron's response to forward speed in the scenario's scene.

    The fly is translated along its heading (level, from `position`, m, default the
    start position; the tunnel's mid-line is where a centring fly flies) at each of
    `speeds` (m/s, ascending) and the output averaged over `window` s after `settle` s
    (large checks sweep past at a few hertz: average over more than one). The H-R EMD is
    tuned to temporal frequency (the wall's texture period over the speed), so the
    response grows with speed only up to an optimum and then falls: a velocity estimate
    is only usable below it.

    Returns
    -------
    dict
        ``gain``: forward_flow per m/s at `speed` (the secant response/speed, so
        ``forward_flow / gain`` reads `speed` exactly there; interpolated in `speeds`);
        ``slope``: the local d(forward_flow)/d(speed) at `speed` (per m/s);
        ``monotonic``: whether the response rises over all of `speeds`;
        ``speeds``, ``responses``: the measurements.
    """
    start = scenario.initial.position if position is None else position
    heading = np.radians(scenario.initial.heading_deg)
    u = np.array([np.cos(heading), np.sin(heading), 0.0])
    v = np.asarray(speeds, dtype=float)
    flow = np.array([_mean_visual(scenario, tuple(start), tuple(s * u), 0.0, settle,
                                  "forward_flow", window) for s in v])
    rate = np.gradient(flow, v) if v.size > 1 else flow / v
    return {"gain": float(np.interp(speed, v, flow / v)),
            "slope": float(np.interp(speed, v, rate)),
            "monotonic": bool(np.all(np.diff(flow) > 0)),
            "speeds": v.tolist(), "responses": flow.tolist()}
