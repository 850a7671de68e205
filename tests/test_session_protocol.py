"""The session's typed protocol and its bounds, without a server: commands validated
where they are built, a reply matched to its request by id (a late one never answers the
next command), the cost of a live load with vision counted, and a gain slider's range
for values a float barely holds (SECURITY.md F8, F11, F18)."""

from __future__ import annotations

import math

import pytest

from flycore import scenario as scn
from flycore_server import commands as cm
from flycore_server.cost import CostError, check_live, check_run, work
from flycore_server.gain_panel import gain_specs, slider_range
from flycore_server.session import CommandError, Session


@pytest.mark.parametrize("speed", [0, -1, float("nan"), float("inf"), 1e9])
def test_a_speed_the_rest_api_refuses_is_no_command(speed):
    with pytest.raises(cm.CommandValueError) as err:
        cm.build("speed", speed=speed)
    assert err.value.field == "speed"


def test_commands_have_the_bounds_of_their_rest_models():
    assert cm.build("speed", speed=None).speed is None
    with pytest.raises(cm.CommandValueError):
        cm.build("advance", duration=61.0)  # POST /sim/advance: 60 s at most
    with pytest.raises(cm.CommandValueError):
        cm.build("perturb", axis="up", torque=0.0)
    with pytest.raises(cm.CommandValueError):
        cm.build("set_wind", steady=(0.0, float("nan"), 0.0))
    with pytest.raises(cm.CommandValueError):
        cm.build("nonsense")
    assert set(cm.COMMANDS) >= {"load", "start", "pause", "reset", "advance", "speed",
                                "patch_gains", "add_gust", "perturb", "shutdown"}


def test_live_cost_counts_the_time_step_the_vision_and_the_ring():
    hover = scn.load("hover")
    check_live(hover, 180.0)  # the preset itself is fine
    # 60 s at dt = 1e-7 is 6e8 steps; by hand: 60 / 1e-7
    total, field = work(scn.load("hover", dt=1e-7), 60.0)
    assert total == pytest.approx(6e8) and field == "dt"
    with pytest.raises(CostError) as err:
        check_live(scn.load("hover", dt=1e-7), 180.0)
    assert err.value.field == "dt"
    tunnel = scn.load("tunnel")
    assert tunnel.sensors.vision
    base, _ = work(tunnel, 1.0)
    big = scn.load("tunnel", **{"vision.face_size": 128})
    more, _ = work(big, 1.0)
    assert more > base  # four times the pixels: more work a frame
    with pytest.raises(CostError) as err:
        check_live(scn.load("tunnel", **{"vision.rate": 20000, "vision.face_size": 512}),
                   180.0)
    assert err.value.field == "vision.rate"
    with pytest.raises(CostError) as err:  # 180 s, a row every 25 µs step: 7.2e6 rows
        check_live(scn.load("hover", **{"record.interval": 1e-6}), 180.0)
    check_live(scn.load("hover", **{"record.interval": 1e-6}), 45.0)  # 1.8e6 rows
    assert err.value.field == "record.interval"
    with pytest.raises(CostError) as err:  # runs too: vision is counted
        check_run(scn.load("tunnel", duration=600.0, **{"vision.rate": 20000}))
    assert err.value.field == "vision.rate"


def test_a_late_reply_never_answers_the_next_command(tmp_path):
    s = Session(tmp_path, window=10.0, restart=False)
    try:
        s.command("load", document={"name": "t", "tethered": True, "dt": 1e-5}, preset=None)
        with pytest.raises(CommandError) as err:  # 2 s at 10 µs steps: far over 0.5 s
            s.command("advance", duration=2.0, timeout=0.5)
        assert err.value.status == 504
        # the advance is still going: these are answered between its chunks, each with
        # its own reply (before request ids, "gains" got the advance's None)
        with pytest.raises(CommandError) as err:
            s.command("gains")
        assert err.value.status == 409 and "no controller" in err.value.message
        assert s.command("wind") == {"steady": [0.0, 0.0, 0.0]}
        s.command("pause")  # ends the advance
        assert s.command("scenario")["name"] == "t"
        for stop in ("reset", "load"):  # so do a reset and a load
            with pytest.raises(CommandError) as err:  # (409 if one were still going)
                s.command("advance", duration=2.0, timeout=0.5)
            assert err.value.status == 504
            args = {"document": {"name": "u", "tethered": True, "dt": 1e-5}} \
                if stop == "load" else {}
            s.command(stop, **args)
            assert s.read()[1]["status"] == "paused"
        assert s.command("scenario")["name"] == "u"
    finally:
        s.close()


def test_slider_ranges_hold_for_subnormal_and_huge_values():
    from flycore.control import AngularRateConfig

    info = AngularRateConfig.model_fields["gain_pitch"]
    for value in (5e-324, 1e-310, 1.7e308, -1.7e308, 0.0):
        lo, hi, step = slider_range(value, info)
        assert all(math.isfinite(x) for x in (lo, hi, step)) and lo < hi and step > 0, value
    gains = scn.load("hover").controller.model_dump(mode="json")
    for loop in gains.values():
        if isinstance(loop, dict):
            for k, v in loop.items():
                if isinstance(v, float) and not isinstance(v, bool):
                    loop[k] = 5e-324
    specs = gain_specs(gains)  # raised ValueError (math domain error) for 43 of 49 sliders
    assert len(specs) > 20 and all(s.step > 0 for s in specs if s.kind == "number")
