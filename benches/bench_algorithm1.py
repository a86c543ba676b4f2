"""Algorithm 1 and grid DBSCAN: fastobstacle against the NumPy + OpenCV + scikit-learn reference, measured
in the same process on the same inputs, printed as a markdown table of medians and ratios.

    python benches/bench_algorithm1.py            # full run
    python benches/bench_algorithm1.py --quick    # fewer repeats

Needs the ``test`` extra (scikit-learn). Grids are the downscaled maps of rendered rooms (SPEC §1
parameters: eps 5, min_samples 10, coord_scale 2), as Algorithm 1 meets them.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from _reference import algorithm1_reference, sklearn_dbscan_grid  # noqa: E402

import fastobstacle as fo  # noqa: E402
from _harness import machine, median_ms  # noqa: E402
from fastobstacle.io.samples import demo_scene, render_depth  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    args = ap.parse_args(argv)
    reps_fast, reps_slow = (30, 3) if args.quick else (300, 15)

    boxes, cams = demo_scene()
    print(f"Machine: {machine()}\n")
    print("| kernel | input | reference | reference ms | fastobstacle ms | speed-up |")
    print("|---|---|---|---:|---:|---:|")
    for depth_shape in ((240, 320), (480, 640), (960, 1280)):
        depth = render_depth(cams[12], boxes, shape=depth_shape)
        cfg = fo.ObstacleConfig.reference(depth_shape)
        det = fo.ObstacleDetector(cfg)
        grid = det.detect(depth).grid
        gs = f"{grid.shape[0]}×{grid.shape[1]}"

        np.testing.assert_array_equal(fo.dbscan_grid(grid, 5, 10, coord_scale=(2, 2)), sklearn_dbscan_grid(grid, 5, 10, (2, 2)))
        t_ref = median_ms(lambda: sklearn_dbscan_grid(grid, 5.0, 10, (2.0, 2.0)), reps_slow)
        t_ours = median_ms(lambda: fo.dbscan_grid(grid, 5.0, 10, coord_scale=(2.0, 2.0)), reps_fast, 0.2)
        print(f"| dbscan_grid | grid {gs} | sklearn DBSCAN | {t_ref:.2f} | {t_ours:.3f} | {t_ref / t_ours:.0f}× |")

        kw = dict(grid_shape=cfg.grid_shape, roi=cfg.roi.resolve(cfg.grid_shape))
        assert algorithm1_reference(depth, **kw)["obstacle"] == det.detect(depth).obstacle
        t_ref = median_ms(lambda: algorithm1_reference(depth, **kw), reps_slow)
        t_ours = median_ms(lambda: det.detect(depth), reps_fast, 0.2)
        print(f"| ObstacleDetector.detect | depth {depth_shape[0]}×{depth_shape[1]} → {gs} | NumPy + cv2 + sklearn | "
              f"{t_ref:.2f} | {t_ours:.3f} | {t_ref / t_ours:.0f}× |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
