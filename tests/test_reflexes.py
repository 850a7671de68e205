"""Reflexes at the flies' perturbation sizes (docs/control.md, "Reflexes"): the rate
law's latency, and the torque-pulse presets against the published corrections."""

import pytest
from controller_inputs import LIMITS, ZERO

from flycore.control import ControllerConfig, FlightController


def test_the_rate_law_acts_one_latency_after_a_rate_step():
    c = FlightController(ControllerConfig(angular_rate={"gain_pitch": 0.01, "latency": 0.005}),
                         LIMITS)
    out = [c.step(1e-3 * k, ZERO | {"pitch_rate": 2.0 if k >= 3 else 0.0}, 1e-3).stroke_mean
           for k in range(12)]
    # the step enters at sample 3 and reaches the law 5 samples (5 ms) later
    assert out[:8] == [0.0] * 8
    assert out[8:] == pytest.approx([-0.02] * 4)


def test_pitch_pulse_is_corrected_inside_the_published_band_and_recovers():
    """Whitehead et al. 2015 (J. Exp. Biol. 218:3508): pitch perturbations of up to 40°
    corrected in 29 ± 8 ms. The preset's pulse is sized for ≈ 40°: asserted within 10 %
    of 40°; the correction time inside 29 ± 8 ms; recovered (within 2° of the twin run
    without the pulse) at the end."""
    import math

    from flycore.scenario import load
    from flycore.validate import pulse_correction

    time, peak, final = pulse_correction(load("pitch_pulse").model_dump(mode="json"))
    print(f"pitch pulse: peak {math.degrees(peak):.1f}°, back within 10 % after "
          f"{1e3 * time:.1f} ms, {math.degrees(final):+.2f}° from the twin at the end")
    assert math.degrees(peak) == pytest.approx(40.0, rel=0.1)
    assert 21e-3 <= time <= 37e-3
    assert abs(math.degrees(final)) < 2.0
