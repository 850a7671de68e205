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


def _pose(k: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    t = k * dt
    yaw = 0.3 * math.sin(2.0 * math.pi * 2.0 * t)
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([0.3 + 0.3 * t, 0.004, 0.025]), np.array(
        [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    )


def _best_of(fn, frames: int, repeats: int = 3) -> float:
    """Median-free best-of timing (µs per call): the machine is shared and noisy."""
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for k in range(frames):
            fn(k)
        best = min(best, (time.perf_counter() - t0) / frames)
    return best * 1e6


def bench_vision(face_size: int = 64, frames: int = 2000) -> dict:
    """Time each stage of the vision pathway; returns µs per frame and frames per second.

    Keys: ``render_us``, ``optics_us``, ``motion_us`` (photoreceptors + EMDs + wide field),
    ``stripe_us``, ``step_us`` (a whole :meth:`Vision.step`), ``fps`` (1e6/step_us),
    ``fps_core`` (1e6 / (render + optics + motion), the compiled stages alone),
    ``weight_nnz``, ``weight_runs``, ``face_size``; and for the 1.5 Δρ cut-off lever
    ``optics_us_cutoff_1_5``, ``cutoff_1_5_max_error`` (largest RGB difference from the
    default 2 Δρ map on the tunnel view) and ``fps_core_cutoff_1_5``.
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

    def render(k: int) -> None:
        r.render_into(*poses[k], pixels)

    def optics(k: int) -> None:
        e.sample_planar_into(pixels, rgb)

    def motion(k: int) -> None:
        vision.wide_field(vision.emds.step(vision.photoreceptors.step(lum)))

    def stripe(k: int) -> None:
        vision.stripe.step(rgb, poses[k][1][2])

    def step(k: int) -> None:
        vision.step(*poses[k])

    out = {name: _best_of(fn, frames) for name, fn in [
        ("render_us", render), ("optics_us", optics), ("motion_us", motion),
        ("stripe_us", stripe), ("step_us", step),
    ]}  # fmt: skip
    out["fps"] = 1e6 / out["step_us"]
    out["fps_core"] = 1e6 / (out["render_us"] + out["optics_us"] + out["motion_us"])

    # Lever: a 1.5 Δρ cut-off (drops 2⁻⁹ ≈ 0.2 % of each Gaussian, rows renormalised).
    eye15 = CompoundEye(face_size, cutoff=1.5)
    rgb15 = np.empty_like(rgb)
    r.render_into(*poses[0], pixels)
    e.sample_planar_into(pixels, rgb)
    out["optics_us_cutoff_1_5"] = _best_of(
        lambda k: eye15.sample_planar_into(pixels, rgb15), frames
    )
    out["cutoff_1_5_max_error"] = float(np.abs(rgb15 - rgb).max())
    out["fps_core_cutoff_1_5"] = 1e6 / (
        out["render_us"] + out["optics_us_cutoff_1_5"] + out["motion_us"]
    )
    out["weight_nnz"] = int(e.weights.nnz)
    out["weight_runs"] = e.n_runs
    out["face_size"] = face_size
    return out


def main() -> None:
    face_size = int(sys.argv[1]) if len(sys.argv) > 1 else 64
    frames = int(sys.argv[2]) if len(sys.argv) > 2 else 2000
    res = bench_vision(face_size, frames)
    print(f"vision pathway, tunnel scene, {face_size}² faces, one core, best of 3 × {frames}")
    print(f"  weight map: {res['weight_nnz']} non-zeros in {res['weight_runs']} pixel runs")
    print(f"  {'stage':<34}{'µs/frame':>10}")
    rows = [
        ("render (ray cast 6 faces)", res["render_us"]),
        ("optics (weight map, RGB)", res["optics_us"]),
        ("photoreceptors + EMDs + wide field", res["motion_us"]),
        ("stripe detector", res["stripe_us"]),
        ("Vision.step (all + Python glue)", res["step_us"]),
    ]
    for name, us in rows:
        print(f"  {name:<34}{us:>10.1f}")
    print(f"  frames/s, whole step: {res['fps']:.0f}")
    print(f"  frames/s, render + optics + photoreceptors + EMDs: {res['fps_core']:.0f}")
    print(
        f"  lever, cut-off 1.5 Δρ: optics {res['optics_us_cutoff_1_5']:.1f} µs, "
        f"max RGB change {res['cutoff_1_5_max_error']:.1e}, "
        f"{res['fps_core_cutoff_1_5']:.0f} frames/s (render + optics + motion)"
    )


if __name__ == "__main__":
    main()
