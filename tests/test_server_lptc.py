"""The live session on the measured eye with the HS/VS bank: /state carries the cells and
the session survives the eye the board does not hold (issue 25)."""

import math

from in_process import app_parts

from flycore.lptc import COLUMNS


def test_state_carries_the_bank_on_the_measured_eye(tmp_path):
    with app_parts(tmp_path, window=5.0) as (client, _session, _runs):
        assert client.post("/scenario", json={"preset": "drum_lptc"}).status_code == 200
        s = client.post("/sim/advance", json={"duration": 0.05}).json()
        assert s["status"] == "paused", s
        assert set(s["lptc"]) == set(COLUMNS)
        assert all(math.isfinite(v) for v in s["lptc"].values())
        # The drum turns counter-clockwise: the left HS cells see front-to-back motion.
        assert s["lptc"]["lptc_hse_left"] > 0 > s["lptc"]["lptc_hse_right"]
        assert client.get("/health").json()["session"] == "alive"
        assert client.post("/scenario", json={"preset": "hover"}).status_code == 200
        assert set(client.get("/state").json()["lptc"].values()) == {None}
