"""Eye frames per second with the paper's 642 ommatidia and with the measured eye.

Run: ``python -m benchmarks.eye_maps [face_size] [frames]``. Three configurations, timed
side by side in each repeat (benchmarks.stats) on one core, in the tunnel scene as
benchmarks.vision: ``paper2006`` (the default eye and detectors, no bank), ``buchner1971``
(Buchner's 1,398 ommatidia with the fsee2008 detectors) and ``buchner1971_lptc`` (the same
plus the 26-cell HS/VS bank: the visual system of the 2008 model). Each figure is a whole
:meth:`flycore.motion_vision.Vision.step` (render, optics, photoreceptors, EMDs, neurons,
stripe detector, bank); ``lptc_us`` times the bank alone on the measured eye's EMDs. The
performance targets (docs/benchmarks.md) are the default eye's.
"""

from __future__ import annotations

import os
import sys

for _var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from flycore.motion_vision import DETECTOR_PRESETS, Vision, VisionParams  # noqa: E402
from flycore.scene import tunnel  # noqa: E402

from .stats import constant, repeat, shown  # noqa: E402
from .vision import _per_call, _pose  # noqa: E402

CONFIGS = {  # name: (eye map, detector preset, bank)
    "paper2006": ("paper2006", "paper2006", False),
    "buchner1971": ("buchner1971", "fsee2008", False),
    "buchner1971_lptc": ("buchner1971", "fsee2008", True),
}


def bench_eye_maps(face_size: int = 64, frames: int = 500, repeats: int = 5) -> dict:
    """µs per `Vision.step` and frames/s of each configuration (`CONFIGS`), median, min and
    max over `repeats` runs of `frames` frames after a warm-up; the bank alone
    (``lptc_us``); ommatidia and EMD counts (not timed).

    Keys: ``{name}_step_us``, ``{name}_fps``, ``lptc_us``, ``{name}_ommatidia``,
    ``{name}_emds``, ``fps_ratio`` (buchner1971_lptc over paper2006, per repeat).
    """
    scene = tunnel()
    visions = {}
    for name, (eye_map, preset, lptc) in CONFIGS.items():
        params = VisionParams(face_size=face_size, **DETECTOR_PRESETS[preset])
        visions[name] = Vision(scene, params, eye_map=eye_map, lptc=lptc)
    dt = visions["paper2006"].dt
    poses = [_pose(k, dt) for k in range(frames)]
    for v in visions.values():
        for k in range(20):  # compile / warm caches
            v.step(*poses[k % frames])
    bank, emd = visions["buchner1971_lptc"].lptc, visions["buchner1971_lptc"].emd_outputs

    def sample() -> dict[str, float]:
        out = {}
        for name, v in visions.items():
            v.reset()
            out[f"{name}_step_us"] = _per_call(lambda k, v=v: v.step(*poses[k]), frames)
            out[f"{name}_fps"] = 1e6 / out[f"{name}_step_us"]
        out["lptc_us"] = _per_call(lambda k: bank(emd), frames)
        out["fps_ratio"] = out["buchner1971_lptc_fps"] / out["paper2006_fps"]
        return out

    units = {f"{n}_{k}": u for n in CONFIGS for k, u in (("step_us", "µs"), ("fps", "frames/s"))}
    out = repeat(sample, units | {"lptc_us": "µs", "fps_ratio": "×"}, repeats)
    for name, v in visions.items():
        out[f"{name}_ommatidia"] = constant(v.eye.n_ommatidia, "ommatidia")
        out[f"{name}_emds"] = constant(len(v.eye.edges), "EMDs")
    out["face_size"] = constant(face_size, "pixels per cube-face side")
    return out


def main() -> None:
    face_size = int(sys.argv[1]) if len(sys.argv) > 1 else 64
    frames = int(sys.argv[2]) if len(sys.argv) > 2 else 500
    res = bench_eye_maps(face_size, frames)
    print(f"eye maps, tunnel scene, {face_size}² faces, one core, "
          f"median (min–max) of 5 × {frames} frames")
    for name in CONFIGS:
        print(f"  {name:<18} {shown(res[f'{name}_ommatidia'])}, {shown(res[f'{name}_emds'])}: "
              f"{shown(res[f'{name}_fps'])}  ({shown(res[f'{name}_step_us'])} a step)")
    print(f"  HS/VS bank alone   {shown(res['lptc_us'])}")
    print(f"  buchner1971_lptc / paper2006 frames/s: {shown(res['fps_ratio'])}")


if __name__ == "__main__":
    main()
