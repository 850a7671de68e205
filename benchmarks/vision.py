"""Frames per second of the visual pathway on one core, with the time split per stage.

Run: ``python benchmarks/vision.py [face_size] [frames]``. Stages: render (ray casting the
cubemap), optics (weight map × cubemap, three float32 products fused in one kernel),
photoreceptors + EMDs + wide-field neuron, stripe detector, and the whole
:meth:`flycore.motion_vision.Vision.step` (which adds the Python glue). The scene is the
50 mm tunnel (paper §II.E.5), the fly flying down it at 0.3 m/s while yawing.
"""

from __future__ import annotations

import math
import os
import sys
import time

# One core, as the target asks; set before numpy/numba load their thread pools.
for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from flycore.eye import CompoundEye  # noqa: E402
from flycore.motion_vision import Vision, VisionParams  # noqa: E402
from flycore.scene import tunnel  # noqa: E402

from .stats import constant, repeat, shown  # noqa: E402


def _pose(k: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    t = k * dt
    yaw = 0.3 * math.sin(2.0 * math.pi * 2.0 * t)
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([0.3 + 0.3 * t, 0.004, 0.025]), np.array(
        [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    )


UNITS = {"render_us": "µs", "optics_us": "µs", "motion_us": "µs", "stripe_us": "µs",
         "step_us": "µs", "fps": "frames/s", "fps_core": "frames/s",
         "optics_us_cutoff_1_5": "µs", "fps_core_cutoff_1_5": "frames/s"}


def _per_call(fn, frames: int) -> float:
    """µs per call of fn(k) over `frames` calls."""
    t0 = time.perf_counter()
    for k in range(frames):
        fn(k)
    return (time.perf_counter() - t0) / frames * 1e6


def bench_vision(face_size: int = 64, frames: int = 500, repeats: int = 5) -> dict:
    """Time each stage of the vision pathway; µs per frame and frames per second, each as
    median, min, max over `repeats` runs of `frames` frames after a warm-up
    (benchmarks.stats).

    Keys: ``render_us``, ``optics_us``, ``motion_us`` (photoreceptors + EMDs + wide field),
    ``stripe_us``, ``step_us`` (a whole :meth:`Vision.step`), ``fps`` (1e6/step_us),
    ``fps_core`` (1e6 / (render + optics + motion), the compiled stages alone); for the
    1.5 Δρ cut-off lever ``optics_us_cutoff_1_5`` and ``fps_core_cutoff_1_5``; and, not
    timed, ``cutoff_1_5_max_error`` (largest RGB difference from the default 2 Δρ map on
    the tunnel view), ``weight_nnz``, ``weight_runs``, ``face_size``.
    """
    vision = Vision(tunnel(), VisionParams(face_size=face_size))
    dt = vision.dt
    poses = [_pose(k, dt) for k in range(frames)]
    for k in range(20):  # compile / warm caches
        vision.step(*poses[k % frames])

    r, e = vision.renderer, vision.eye
    pixels = np.empty((3, r.n_pixels), dtype=np.float32)
    rgb = np.empty((e.n_ommatidia, 3), dtype=np.float32)
    e.sample_planar_into(r.render_into(*poses[0], pixels), rgb)
    lum = rgb.mean(axis=1)
    # Lever: a 1.5 Δρ cut-off (drops 2⁻⁹ ≈ 0.2 % of each Gaussian, rows renormalised).
    eye15 = CompoundEye(face_size, cutoff=1.5)
    rgb15 = np.empty_like(rgb)
    eye15.sample_planar_into(pixels, rgb15)
    max_error = float(np.abs(rgb15 - rgb).max())

    stages = {
        "render_us": lambda k: r.render_into(*poses[k], pixels),
        "optics_us": lambda k: e.sample_planar_into(pixels, rgb),
        "motion_us": lambda k: vision.wide_field(
            vision.emds.step(vision.photoreceptors.step(lum))),
        "stripe_us": lambda k: vision.stripe.step(rgb, poses[k][1][2]),
        "step_us": lambda k: vision.step(*poses[k]),
        "optics_us_cutoff_1_5": lambda k: eye15.sample_planar_into(pixels, rgb15),
    }

    def sample() -> dict[str, float]:
        out = {name: _per_call(fn, frames) for name, fn in stages.items()}
        out["fps"] = 1e6 / out["step_us"]
        out["fps_core"] = 1e6 / (out["render_us"] + out["optics_us"] + out["motion_us"])
        out["fps_core_cutoff_1_5"] = 1e6 / (
            out["render_us"] + out["optics_us_cutoff_1_5"] + out["motion_us"])
        return out

    out = repeat(sample, UNITS, repeats)
    out["cutoff_1_5_max_error"] = constant(max_error, "RGB (0–1)")
    out["weight_nnz"] = constant(int(e.weights.nnz), "non-zeros")
    out["weight_runs"] = constant(e.n_runs, "pixel runs")
    out["face_size"] = constant(face_size, "pixels per cube-face side")
    return out


def main() -> None:
    face_size = int(sys.argv[1]) if len(sys.argv) > 1 else 64
    frames = int(sys.argv[2]) if len(sys.argv) > 2 else 500
    res = bench_vision(face_size, frames)
    print(f"vision pathway, tunnel scene, {face_size}² faces, one core, "
          f"median (min–max) of 5 × {frames} frames")
    print(f"  weight map: {shown(res['weight_nnz'])} in {shown(res['weight_runs'])}")
    rows = [
        ("render (ray cast 6 faces)", "render_us"),
        ("optics (weight map, RGB)", "optics_us"),
        ("photoreceptors + EMDs + wide field", "motion_us"),
        ("stripe detector", "stripe_us"),
        ("Vision.step (all + Python glue)", "step_us"),
        ("frames/s, whole step", "fps"),
        ("frames/s, render + optics + motion", "fps_core"),
        ("optics, cut-off 1.5 Δρ", "optics_us_cutoff_1_5"),
        ("frames/s, cut-off 1.5 Δρ", "fps_core_cutoff_1_5"),
        ("max RGB change, cut-off 1.5 Δρ", "cutoff_1_5_max_error"),
    ]
    for name, key in rows:
        print(f"  {name:<36}{shown(res[key])}")


if __name__ == "__main__":
    main()
