"""Seeded sensor noise (`sensors.haltere_noise`, `sensors.photoreceptor_noise`): off by
default, so `Scenario.seed` changes nothing then; on, the same seed repeats a run bit for
bit, another seed gives another run, and the noise enters where documented with the
documented size."""

import math

import numpy as np
import pytest

from flycore.motion_vision import Vision, VisionParams
from flycore.scenario import load
from flycore.scene import Scene, Sky
from flycore.simulation import Simulation

STILL = {"controller": None, "body_motion": {"kind": "prescribed"}}


def recording(**fields) -> np.ndarray:
    sim = Simulation(load("hover", **(STILL | fields)))
    sim.run()
    return sim.recorder.array()


def test_without_noise_the_seed_changes_nothing():
    a = recording(duration=0.01, seed=0)
    b = recording(duration=0.01, seed=12345)
    np.testing.assert_array_equal(a, b)


def test_haltere_noise_is_white_with_the_stated_deviation_and_seeded():
    """Ideal, unfiltered halteres on a fly held still: the estimates are the noise itself,
    one draw per axis per 10 kHz sample, recorded every 5th sample."""
    sigma = 0.5  # rad/s
    fields = {"duration": 0.1, "halteres": {"ideal": True},
              "sensors": {"haltere_noise": sigma}}
    sim = Simulation(load("hover", **(STILL | fields | {"seed": 3})))
    sim.run()
    cols = [sim.columns.index(c) for c in ("haltere_roll_rate", "haltere_pitch_rate",
                                           "haltere_yaw_rate")]
    x = sim.recorder.array()[1:, cols]
    n = x.size
    lag1 = np.mean([np.corrcoef(x[:-1, k], x[1:, k])[0, 1] for k in range(3)])
    print(f"{n} values: std {x.std():.4f} rad/s (σ = {sigma}), mean {x.mean():+.4f}, "
          f"lag-1 correlation {lag1:+.3f}")
    # Sampling bounds (4σ): std within 4/√(2n), mean within 4σ/√n, correlation 4/√n.
    assert x.std() == pytest.approx(sigma, rel=4 / math.sqrt(2 * n))
    assert abs(x.mean()) < 4 * sigma / math.sqrt(n)
    assert abs(lag1) < 4 / math.sqrt(n / 3)
    again = recording(**(fields | {"seed": 3}))
    other = recording(**(fields | {"seed": 4}))
    np.testing.assert_array_equal(again, sim.recorder.array())
    assert not np.array_equal(other[1:, cols], x)


def test_photoreceptor_noise_enters_before_the_photoreceptor_filter():
    """A uniform sky: without noise every photoreceptor reads the sky's luminance; with
    white noise σ on each input its output deviates by σ‖h‖₂ (h: the FIR taps), across
    the 642 independent ommatidia."""
    sigma, sky = 0.05, (0.4, 0.5, 0.6)
    vision = Vision(Scene(sky=Sky(color=sky)), VisionParams(face_size=8))
    rng = np.random.default_rng(0)
    for _ in range(vision.photoreceptors.taps.size + 2):  # fill the FIR with noisy inputs
        vision.step(np.zeros(3), np.eye(3), rng.normal(0.0, sigma, 642))
    v = vision.photoreceptors._out.astype(np.float64) - np.mean(sky)
    expected = sigma * np.linalg.norm(vision.photoreceptors.taps.astype(np.float64))
    print(f"photoreceptor deviation std {v.std():.5f}, σ‖h‖ = {expected:.5f}")
    assert v.std() == pytest.approx(expected, rel=4 / math.sqrt(2 * 642))
    assert abs(v.mean()) < 4 * expected / math.sqrt(642)


def test_noisy_runs_repeat_with_the_seed_and_restore_from_a_snapshot():
    fields = {"duration": 0.03, "seed": 9, "scene": {"factory": "drum"},
              "sensors": {"vision": True, "haltere_noise": 0.2, "photoreceptor_noise": 0.02},
              "vision": {"face_size": 16}}
    sim = Simulation(load("hover", **(STILL | fields)))
    sim.advance(0.01)
    snap = sim.snapshot()
    sim.advance(0.02)
    first = sim.recorder.array()
    sim.restore(snap)
    sim.advance(0.02)
    np.testing.assert_array_equal(sim.recorder.array(), first)
    np.testing.assert_array_equal(recording(**fields), first)
    wfi = first[1:, sim.columns.index("wfi")]
    quiet = recording(**(fields | {"sensors": {"vision": True}}))[1:, sim.columns.index("wfi")]
    print(f"wfi std in a still drum: with photoreceptor noise {wfi.std():.2e}, without "
          f"{quiet.std():.2e}")
    assert quiet.std() == 0.0 < wfi.std()
