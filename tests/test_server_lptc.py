"""The live session on the measured eye with the HS/VS bank: /state carries the cells and
the board carries that eye's 1,398 ommatidia for the viewer's panel (issue 25)."""

import math

import numpy as np
from in_process import app_parts

from flycore.lptc import COLUMNS
from flycore_server.board import field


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
        values, _ = _session.board.read()
        n = int(field(values, "eye_n")[0])
        eye = field(values, "eye")[:3 * n]
        assert field(values, "eye_valid")[0] == 1.0 and n == 2 * 699  # Buchner's two eyes
        assert np.all((eye >= 0) & (eye <= 1)) and eye.std() > 0  # a view of the drum
        assert client.post("/scenario", json={"preset": "hover"}).status_code == 200
        assert set(client.get("/state").json()["lptc"].values()) == {None}
