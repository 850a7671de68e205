"""The sweep metrics against closed-form responses (flycore.metrics)."""

import math
import sys

import numpy as np
import pytest

from flycore import metrics as met

DT = 1e-4  # s
NO_AVERAGING = 1 / DT  # Hz: a one-sample "wingbeat", so the signals reach the metric as given


def run_of(t, frequency=NO_AVERAGING, error=None, **signals):
    return met.Run({"t": t, **signals}, frequency, float(t[-1]), error)


def test_settling_time_of_a_first_order_step_is_tau_log_one_over_band():
    tau, band = 0.05, 0.02
    t = np.arange(0, 0.5, DT)
    run = run_of(t, vx=1 - np.exp(-t / tau))
    # |1 − s| = e^(−t/τ) ≤ band from t = τ ln(1/band) on.
    expected = tau * math.log(1 / band)
    assert met.settling_time(run, "vx", target=1.0, band=band) == pytest.approx(expected,
                                                                                abs=DT)
    # Measured from `after`:
    assert met.settling_time(run, "vx", 1.0, band, after=0.1) == pytest.approx(
        expected - 0.1, abs=DT)


def test_settling_time_is_infinite_when_the_signal_ends_outside_the_band():
    t = np.arange(0, 0.2, DT)
    assert met.settling_time(run_of(t, vx=np.sin(40 * t)), "vx", 0.0, 0.1) == math.inf


def test_overshoot_of_an_underdamped_second_order_step():
    zeta, wn = 0.3, 60.0
    wd = wn * math.sqrt(1 - zeta**2)
    t = np.arange(0, 0.6, DT)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2)
                                       * np.sin(wd * t))
    expected = math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))  # 0.372
    assert met.overshoot(run_of(t, vz=y), "vz", target=1.0) == pytest.approx(expected,
                                                                             rel=1e-4)
    # Stepping down from 1 to 0 (the mirror image) overshoots by the same fraction.
    assert met.overshoot(run_of(t, vz=1 - y), "vz", target=0.0) == pytest.approx(
        expected, rel=1e-4)


def test_steady_state_error_is_the_final_mean_distance_from_the_target():
    tau, last, end = 0.1, 0.1, 0.5
    t = np.arange(0, end + DT / 2, DT)
    run = run_of(t, z=0.9 * (1 - np.exp(-t / tau)))
    # mean of 0.9(1 − e^(−t/τ)) over [end − last, end], integrated by hand.
    mean = 0.9 * (1 - tau * (math.exp(-(end - last) / tau) - math.exp(-end / tau)) / last)
    assert met.steady_state_error(run, "z", target=1.0, last=last) == pytest.approx(
        1.0 - mean, rel=1e-3)


def test_rms_of_a_sine_over_whole_periods_is_amplitude_over_root_two():
    t = np.arange(0, 1.0, DT)
    run = run_of(t, roll=0.2 * np.sin(2 * np.pi * 5 * t) + 0.05)
    assert met.rms(run, "roll", target=0.05) == pytest.approx(0.2 / math.sqrt(2), rel=1e-4)


def test_max_deviation_below_is_the_altitude_loss():
    t = np.arange(0, 0.4, DT)
    dip = np.where(t > 0.1, 0.004 * np.sin(np.pi * (t - 0.1) / 0.3) ** 2, 0.0)
    run = run_of(t, z=0.01 - dip + 0.001 * (t > 0.35))  # a 1 mm rise at the end
    assert met.max_deviation(run, "z", after=0.1, direction="below") == pytest.approx(
        0.004, rel=1e-6)
    # Above: the 1 mm rise once the dip has passed (it ends at 0.4 s).
    assert met.max_deviation(run, "z", after=0.1, direction="above") == pytest.approx(
        0.001, abs=1e-6)
    with pytest.raises(met.MetricError, match="direction"):
        met.max_deviation(run, "z", direction="down")


def test_distance_flown_round_a_circle_is_its_circumference():
    radius = 0.01
    t = np.arange(0, 1.0 + DT / 2, DT)
    a = 2 * np.pi * t
    run = run_of(t, x=radius * np.cos(a), y=radius * np.sin(a), z=np.zeros_like(t))
    assert met.distance_flown(run) == pytest.approx(2 * np.pi * radius, rel=1e-6)


def test_recovery_time_after_a_decaying_disturbance():
    start, tau, size, band = 0.1, 0.03, 0.5, 0.01
    t = np.arange(0, 0.5, DT)
    s = 0.2 + np.where(t >= start, size * np.exp(-(t - start) / tau), 0.0)
    expected = tau * math.log(size / band)  # back within the band of the value before
    assert met.recovery_time(run_of(t, vy=s), "vy", start, band) == pytest.approx(
        expected, abs=DT)


def test_metrics_see_wingbeat_averaged_signals():
    f = 200.0  # Hz: the ripple's frequency is the wingbeat's
    t = np.arange(0, 1.0, DT)
    ripple = 0.1 * np.sin(2 * np.pi * f * t)
    run = run_of(t, f, z=1.0 + ripple)
    # The raw ripple has rms 0.1/√2; its average over one wingbeat vanishes.
    assert np.sqrt(np.mean(ripple**2)) == pytest.approx(0.0707, rel=1e-3)
    assert met.rms(run, "z", target=1.0, after=0.1, before=0.9) < 1e-3


def test_diverged_when_stopped_tumbled_or_gone():
    t = np.arange(0, 0.1, DT)
    level = {"roll": np.zeros_like(t), "pitch": np.full_like(t, 0.8),
             "x": np.zeros_like(t), "y": np.zeros_like(t), "z": np.zeros_like(t)}
    assert met.diverged(run_of(t, **level)) == 0.0
    assert met.diverged(run_of(t, error="non-finite state", **level)) == 1.0
    assert met.diverged(run_of(t, **{**level, "roll": 2.0 * t / t[-1]})) == 1.0  # 115°
    assert met.diverged(run_of(t, **{**level, "pitch": 0.8 - 2.0 * t / t[-1]})) == 1.0
    far = {**level, "x": 0.2 * t / t[-1]}
    assert met.diverged(run_of(t, **far)) == 0.0
    assert met.diverged(run_of(t, **far), max_distance=0.1) == 1.0


def test_a_user_metric_is_named_module_colon_function(tmp_path, monkeypatch):
    (tmp_path / "my_metrics.py").write_text(
        "import numpy as np\n"
        "def peak_speed(run, axis='vx'):\n"
        "    return float(np.max(np.abs(run[axis])))\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    t = np.arange(0, 0.1, DT)
    run = run_of(t, vx=-3.0 * t)
    out = met.compute(run, {"peak": {"kind": "my_metrics:peak_speed"},
                            "loss": {"kind": "max_deviation", "signal": "vx"}})
    assert out == pytest.approx({"peak": 3.0 * t[-1], "loss": 3.0 * t[-1]})
    sys.modules.pop("my_metrics", None)


def test_bad_metric_names_and_parameters_are_named_in_the_error():
    t = np.arange(0, 0.1, DT)
    run = run_of(t, vx=t)
    with pytest.raises(met.MetricError, match="metrics.s: .*unexpected keyword.*tolerance"):
        met.compute(run, {"s": {"kind": "settling_time", "signal": "vx", "target": 0,
                                "tolerance": 1}})
    with pytest.raises(met.MetricError, match="'speed' is not recorded"):
        met.compute(run, {"r": {"kind": "rms", "signal": "speed"}})
    with pytest.raises(met.MetricError, match="not one of"):
        met.resolve("settle")
    with pytest.raises(met.MetricError, match="no_such_module"):
        met.resolve("no_such_module:f")
