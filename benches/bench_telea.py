"""Telea inpainting: fastobstacle's two modes against cv2.inpaint(..., cv2.INPAINT_TELEA), in one process.

    python benches/bench_telea.py            # 11 repeats per cell (about 10 s on a 2-core VM)
    python benches/bench_telea.py --quick    # 3 repeats

Inputs are depth-like: a smooth depth field (ground plane, wall, bump; 2–40 m) with 5 % of the pixels known
at random, the rest masked, as a projected LiDAR frame; float32 in metres and the same scene as uint8.
Every timing is the median of the repeats after one warm-up call, the three methods run round-robin; all methods run single-threaded (cv2's
Telea is sequential, and so are ours). The table also says whether "opencv" mode equalled cv2 bit for bit
and the mean absolute error of each method against the ground truth on the filled pixels, next to that of a
nearest-known-sample fill (SciPy's Euclidean distance transform).
"""

from __future__ import annotations

import argparse
import platform
import sys
import statistics
import time
from pathlib import Path

import cv2
import numpy as np

import fastobstacle as fo

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from _scenes import depth_scene  # noqa: E402  (the scene the Telea tests measure accuracy on)

try:  # only for the nearest-sample reference column
    from scipy import ndimage
except ImportError:  # pragma: no cover
    ndimage = None




def nearest_fill(img: np.ndarray, mask: np.ndarray) -> np.ndarray | None:
    """Each masked pixel takes the value of the nearest known pixel (Euclidean), the simplest densifier."""
    if ndimage is None:
        return None
    _, (iy, ix) = ndimage.distance_transform_edt(mask != 0, return_indices=True)
    return img[iy, ix]


def median_ms(fns: dict, repeat: int) -> dict[str, float]:
    """Median wall time of each callable, in ms. The callables run round-robin, one call each per round,
    so that load from other processes on a shared machine hits all of them alike."""
    for fn in fns.values():
        fn()  # warm-up: first-touch page faults, the workspace's first allocation
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeat):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t0)
    return {k: 1e3 * statistics.median(v) for k, v in times.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="3 repeats instead of 11")
    ap.add_argument("--repeat", type=int, default=None, help="repeats per measurement (overrides --quick)")
    args = ap.parse_args()
    repeat = args.repeat or (3 if args.quick else 11)

    print(f"fastobstacle {fo.__version__}, OpenCV {cv2.__version__}, NumPy {np.__version__}, {platform.processor() or platform.machine()}")
    print(f"cv2 threads: {cv2.getNumThreads()}; median of {repeat} runs; 5 % known pixels\n")
    print("| image | dtype | radius | cv2 ms | opencv ms | fast ms | opencv × | fast × | opencv == cv2 | MAE cv2 | MAE fast | MAE nearest |")
    print("|---|---|---:|---:|---:|---:|---:|---:|:---:|---:|---:|---:|")
    rng = np.random.default_rng(0)
    for h, w in [(640, 640), (240, 320)]:
        truth = depth_scene(h, w)
        mask = (rng.random((h, w)) >= 0.05).astype(np.uint8)
        scale = {np.float32: 1.0, np.uint8: 255.0 / 40.0}
        for dtype in (np.float32, np.uint8):
            gt = (truth * scale[dtype]).astype(dtype)
            sparse = np.where(mask == 0, gt, 0).astype(dtype)
            sel = mask != 0
            for radius in (1, 3):
                ref = cv2.inpaint(sparse, mask, radius, cv2.INPAINT_TELEA)
                ours = fo.inpaint_telea(sparse, mask, radius)
                fast = fo.inpaint_telea(sparse, mask, radius, mode="fast")
                t = median_ms(
                    {
                        "cv2": lambda: cv2.inpaint(sparse, mask, radius, cv2.INPAINT_TELEA),
                        "opencv": lambda: fo.inpaint_telea(sparse, mask, radius),
                        "fast": lambda: fo.inpaint_telea(sparse, mask, radius, mode="fast"),
                    },
                    repeat,
                )
                t_cv, t_oc, t_fa = t["cv2"], t["opencv"], t["fast"]
                near = nearest_fill(sparse, mask)
                unit = scale[dtype]
                mae = lambda a: float(np.abs(a[sel].astype(np.float64) - gt[sel]).mean()) / unit  # noqa: E731
                print(
                    f"| {w}×{h} | {np.dtype(dtype).name} | {radius} | {t_cv:.1f} | {t_oc:.1f} | {t_fa:.1f} | "
                    f"{t_cv / t_oc:.2f} | {t_cv / t_fa:.2f} | {'yes' if np.array_equal(ours, ref) else 'NO'} | "
                    f"{mae(ref):.3f} m | {mae(fast):.3f} m | {'n/a' if near is None else f'{mae(near):.3f} m'} |"
                )
    print("\n× = cv2 time / our time (higher is faster). MAE against the ground-truth depth, in metres.")


if __name__ == "__main__":
    main()
