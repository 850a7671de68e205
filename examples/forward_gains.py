"""Compare three forward-velocity gains over the REST API alone.

Loads the `forward_step` preset (a step to 0.3 m/s at t = 0.1 s, paper Fig. 11) into a
running `flycore serve`, and for each proportional gain resets the fly, sets the gain,
flies 1 s, downloads the recording and prints the settling time and steady-state error
of the wingbeat-averaged forward speed.

    python examples/forward_gains.py --url http://127.0.0.1:8000
"""

import argparse
import io

import httpx
import numpy as np

GAINS = (-4.0, -8.0, -12.0)  # Eq. 32's K_p for the forward velocity, rad/s per m/s
TARGET, STEP_AT = 0.3, 0.1  # m/s and s, the forward_step preset's set-point step


def wingbeat_average(t: np.ndarray, x: np.ndarray, period: float = 1 / 200):
    """(t, x averaged over the wingbeat ending at t), for the default 200 Hz wingbeat."""
    n = max(1, round(period / (t[1] - t[0])))
    return t[n - 1:], np.convolve(x, np.ones(n) / n, mode="valid")


def settling_time(t: np.ndarray, v: np.ndarray, band: float = 0.1) -> float:
    """Seconds after the step until v stays within ±band·TARGET of TARGET (NaN if never)."""
    outside = np.flatnonzero(np.abs(v - TARGET) > band * TARGET)
    if len(outside) == 0:
        return 0.0
    last = outside[-1]
    return float("nan") if last == len(t) - 1 else float(t[last + 1] - STEP_AT)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--url", default="http://127.0.0.1:8000")
    args = parser.parse_args()
    with httpx.Client(base_url=args.url, timeout=120) as api:
        api.post("/scenario", json={"preset": "forward_step"}).raise_for_status()
        print(f"{'gain_p':>8} {'settling (s)':>13} {'steady-state error (m/s)':>25}")
        for gain in GAINS:
            api.post("/sim/reset").raise_for_status()
            api.patch("/gains", json={"forward_velocity": {"gain_p": gain}}).raise_for_status()
            api.post("/sim/advance", json={"duration": 1.0}).raise_for_status()
            text = api.get("/recording", params={"format": "csv"}).raise_for_status().text
            names = text.splitlines()[0].split(",")
            data = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1)
            col = {n: data[:, i] for i, n in enumerate(names)}
            forward = col["vx"] * np.cos(col["yaw"]) + col["vy"] * np.sin(col["yaw"])
            t, v = wingbeat_average(col["t"], forward)
            end = t > t[-1] - 0.2
            print(f"{gain:8.1f} {settling_time(t, v):13.3f} {v[end].mean() - TARGET:25.4f}")


if __name__ == "__main__":
    main()
