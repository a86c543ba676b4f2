"""LiDAR projection: fastobstacle (Rust) against NumPy, measured in one process, printed as a markdown table.

    python benches/bench_projection.py            # full run
    python benches/bench_projection.py --quick    # fewer repeats

Clouds are synthetic 64-ring scans around the sensor (so, as with a real velodyne, only the points in the
camera's field of view land in the image). Cameras: KITTI's camera 2 (1242×375, its calibration) and a
640×640 camera with a 90° field of view looking forward. Baselines:

- "NumPy ref": the exact reference (elementwise float64 transform, ``np.minimum.at`` z-buffer) that
  ``fastobstacle.project_points`` equals bit for bit — the issue's target is ≥ 3× this;
- "NumPy argsort + assign": the quickest NumPy formulation I know (matmul transform, sort far→near,
  fancy-index assignment so the nearest write lands last);
- ``project_points_full`` (winner index and counts): the reference with its winner-index bookkeeping.

Also the near-sample filter against ``scipy.ndimage.binary_dilation`` and the nearest fill against
``scipy.ndimage.distance_transform_edt`` (``--no-filters`` skips them). Every timing is a median after a
warm-up; results are checked equal before anything is timed. "new array" rows allocate the output per
call as NumPy must; on this VM a fresh multi-megabyte buffer costs milliseconds of page faults, which is
what ``out=`` avoids.
"""

from __future__ import annotations

import argparse
import os

# One BLAS thread: the baseline's 3×3 matmul gains nothing from threads, and on a busy machine idle-spinning
# BLAS threads made it 50× slower here. Set before NumPy loads BLAS.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

import fastobstacle as fo  # noqa: E402
from _harness import machine, median_ms  # noqa: E402


def scan(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    rings = 64
    el = np.deg2rad(np.linspace(-24.8, 2.0, rings))[rng.integers(0, rings, n)]
    az = rng.uniform(-np.pi, np.pi, n)
    # Ground at −1.73 m where the beam points down, else something 5–80 m away.
    with np.errstate(divide="ignore"):
        r = np.where(el < -0.02, np.minimum(1.73 / np.sin(-el), 80.0), rng.uniform(5, 80, n))
    r = r * rng.uniform(0.97, 1.03, n)
    pts = np.c_[r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az), r * np.sin(el), rng.uniform(0, 1, n)]
    return pts.astype(np.float32)


def kitti_camera():
    P2 = np.array([[721.5377, 0, 609.5593, 44.85728], [0, 721.5377, 172.854, 0.2163791], [0, 0, 1, 0.002745884]])
    R0 = np.eye(4)
    R0[:3, :3] = [[0.9999239, 0.00983776, -0.007445048], [-0.009869795, 0.9999421, -0.004278459],
                  [0.007402527, 0.004351614, 0.9999631]]
    Tr = np.eye(4)
    Tr[:3] = [[0.007533745, -0.9999714, -0.000616602, -0.004069766], [0.01480249, 0.0007280733, -0.9998902, -0.07631618],
              [0.9998621, 0.00752379, 0.01480755, -0.2717806]]
    return fo.Pinhole.from_kitti_P(P2, 1242, 375), fo.compose(fo.kitti_P_offset(P2), R0, Tr)


def square_camera():
    # velodyne (x fwd, y left, z up) → optical (x right, y down, z fwd)
    T = np.array([[0.0, -1, 0, 0], [0, 0, -1, 0], [1, 0, 0, 0], [0, 0, 0, 1]])
    return fo.Pinhole.from_fov(90.0, 640, 640), T


def numpy_ref(pts, T, cam):
    return fo.project_points_numpy(pts, T, cam)


def numpy_ref_depth_only(pts, T, cam):
    """The reference without its index bookkeeping: what a NumPy user writes with np.minimum.at."""
    x, y, z = (pts[:, k].astype(np.float64) for k in range(3))
    X = T[0, 0] * x + T[0, 1] * y + T[0, 2] * z + T[0, 3]
    Y = T[1, 0] * x + T[1, 1] * y + T[1, 2] * z + T[1, 3]
    Z = T[2, 0] * x + T[2, 1] * y + T[2, 2] * z + T[2, 3]
    with np.errstate(all="ignore"):
        ok = np.isfinite(X) & np.isfinite(Y) & (Z > 0) & np.isfinite(Z)
        c = np.floor(cam.fx * X / Z + cam.cx + 0.5)
        r = np.floor(cam.fy * Y / Z + cam.cy + 0.5)
    ok &= (c >= 0) & (c < cam.width) & (r >= 0) & (r < cam.height)
    pix = r[ok].astype(np.int64) * cam.width + c[ok].astype(np.int64)
    zbuf = np.full(cam.width * cam.height, np.inf)
    np.minimum.at(zbuf, pix, Z[ok])
    zbuf[np.isinf(zbuf)] = 0
    return zbuf.astype(np.float32).reshape(cam.shape)


def numpy_fast(pts, T, cam):
    P = pts[:, :3].astype(np.float64) @ T[:3, :3].T + T[:3, 3]
    Z = P[:, 2]
    with np.errstate(all="ignore"):
        ok = np.isfinite(P).all(1) & (Z > 0)
        c = np.floor(cam.fx * P[:, 0] / Z + cam.cx + 0.5)
        r = np.floor(cam.fy * P[:, 1] / Z + cam.cy + 0.5)
    ok &= (c >= 0) & (c < cam.width) & (r >= 0) & (r < cam.height)
    pix = r[ok].astype(np.int64) * cam.width + c[ok].astype(np.int64)
    z = Z[ok]
    order = np.argsort(-z, kind="stable")
    out = np.zeros(cam.width * cam.height, np.float32)
    out[pix[order]] = z[order]
    return out.reshape(cam.shape)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    ap.add_argument("--no-filters", action="store_true", help="projection rows only")
    args = ap.parse_args(argv)
    reps_fast, reps_slow = (20, 5) if args.quick else (200, 30)

    print(f"Machine: {machine()}\n")
    print("| kernel | input | reference | reference ms | fastobstacle ms | speed-up |")
    print("|---|---|---|---:|---:|---:|")

    def row(kernel, inp, ref_name, t_ref, t_ours):
        print(f"| {kernel} | {inp} | {ref_name} | {t_ref:.3f} | {t_ours:.3f} | {t_ref / t_ours:.1f}× |")

    for cam_name, (cam, T) in (("1242×375 (KITTI cam 2)", kitti_camera()), ("640×640 (90° FOV)", square_camera())):
        for n in (30_000, 120_000):
            pts = scan(n, seed=n)
            out = np.empty(cam.shape, np.float32)
            fast = fo.project_points(pts, T, cam)
            res = fo.project_points_full(pts, T, cam)
            ref_d, ref_i = numpy_ref(pts, T, cam)
            # Equal before timed: depth bit for bit, winners index for index.
            assert np.array_equal(fast, ref_d) and np.array_equal(res.index, ref_i)
            assert np.array_equal(fast, numpy_ref_depth_only(pts, T, cam))
            assert np.array_equal(fast, numpy_fast(pts, T, cam))
            inp = f"{n // 1000}k pts → {cam_name}, {int((fast > 0).sum()):,} px filled"
            t_ours = median_ms(lambda: fo.project_points(pts, T, cam, out=out), reps_fast, 0.2)
            t_new = median_ms(lambda: fo.project_points(pts, T, cam), reps_fast, 0.2)
            t_ref = median_ms(lambda: numpy_ref_depth_only(pts, T, cam), reps_slow)
            row("project_points, out= reused", inp, "NumPy np.minimum.at", t_ref, t_ours)
            row("project_points, new array", inp, "NumPy np.minimum.at", t_ref, t_new)
            row("project_points, new array", inp, "NumPy argsort + assign", median_ms(lambda: numpy_fast(pts, T, cam), reps_slow), t_new)
            t_idx = median_ms(lambda: fo.project_points_full(pts, T, cam), reps_fast, 0.2)
            row("project_points_full", inp, "NumPy np.minimum.at + index", median_ms(lambda: numpy_ref(pts, T, cam), reps_slow), t_idx)

    if not args.no_filters:
        from scipy import ndimage

        rng = np.random.default_rng(1)
        for shape in ((375, 1242), (640, 640)):
            mask = rng.random(shape) < 0.05
            dense = rng.uniform(1, 80, shape).astype(np.float32)
            sparse = np.where(mask, dense, 0).astype(np.float32)
            inp = f"{shape[1]}×{shape[0]}, 5 % samples"
            for sh in ("square", "disc"):
                d = np.arange(-3, 4)
                st = np.ones((7, 7), bool) if sh == "square" else (d[:, None] ** 2 + d[None, :] ** 2) <= 9
                ref = lambda: np.where(ndimage.binary_dilation(mask, st), dense, np.float32(-1))  # noqa: E731
                assert np.array_equal(ref(), fo.keep_near_samples(dense, mask, 3, shape=sh))
                row(f"keep_near_samples r=3 {sh}", inp, "scipy binary_dilation + where", median_ms(ref, reps_slow),
                    median_ms(lambda: fo.keep_near_samples(dense, mask, 3, shape=sh), reps_fast, 0.2))
            idx = lambda: sparse[tuple(ndimage.distance_transform_edt(~mask, return_distances=False, return_indices=True))]  # noqa: E731
            row("nearest_fill", inp, "scipy distance_transform_edt", median_ms(idx, reps_slow),
                median_ms(lambda: fo.nearest_fill(sparse), reps_fast, 0.2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
