"""LiDAR projection: fastobstacle (Rust) against NumPy, measured in one process, printed as a markdown table.

    python benches/bench_projection.py [--quick] [--repeats N]

Clouds are synthetic 64-ring scans around the sensor (so, as with a real velodyne, only the points in the
camera's field of view land in the image). Cameras: KITTI's camera 2 (1242×375, its calibration) and a
640×640 camera with a 90° field of view looking forward. Baselines:

- "NumPy ref": the exact reference (elementwise float64 transform, ``np.minimum.at`` z-buffer) that
  ``fastobstacle.project_points`` equals bit for bit — the issue's target is ≥ 3× this;
- "NumPy fast": the quickest NumPy formulation I know (matmul transform, sort far→near, fancy-index
  assignment so the nearest write lands last); same pixels, ties may differ.

Every timing is a median of ``repeats`` runs after one warm-up; results are checked equal before timing.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

import fastobstacle as fo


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
    return fo.project_points_numpy(pts, T, cam)[0]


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


def median_ms(fn, repeats: int) -> float:
    fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)) * 1e3


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="few repeats (a smoke run)")
    ap.add_argument("--repeats", type=int, default=None)
    args = ap.parse_args(argv)
    repeats = args.repeats or (5 if args.quick else 40)

    rows = []
    for cam_name, (cam, T) in (("1242×375 (KITTI cam 2)", kitti_camera()), ("640×640 (90° FOV)", square_camera())):
        for n in (30_000, 120_000):
            pts = scan(n, seed=n)
            out = np.empty(cam.shape, np.float32)
            fast = fo.project_points(pts, T, cam)
            ref = numpy_ref(pts, T, cam)
            assert np.array_equal(fast, ref), "fastobstacle differs from the NumPy reference"
            assert np.array_equal(fast, numpy_ref_depth_only(pts, T, cam))
            assert np.array_equal(fast > 0, numpy_fast(pts, T, cam) > 0)
            t_fo = median_ms(lambda: fo.project_points(pts, T, cam, out=out), repeats)
            t_fo_idx = median_ms(lambda: fo.project_points(pts, T, cam, return_index=True), repeats)
            t_ref = median_ms(lambda: numpy_ref_depth_only(pts, T, cam), repeats)
            t_ref_idx = median_ms(lambda: numpy_ref(pts, T, cam), repeats)
            t_np = median_ms(lambda: numpy_fast(pts, T, cam), repeats)
            rows.append((cam_name, n, int((fast > 0).sum()), t_fo, t_fo_idx, t_ref, t_ref_idx, t_np))

    print(f"LiDAR projection, median of {repeats} runs; {platform.processor() or platform.machine()}, "
          f"NumPy {np.__version__}, fastobstacle {fo.__version__}\n")
    print("| camera | points | pixels filled | fastobstacle ms | NumPy ref ms | ratio | fastobstacle +index ms "
          "| NumPy ref +index ms | ratio | NumPy fast ms | ratio |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for cam_name, n, filled, t_fo, t_fo_idx, t_ref, t_ref_idx, t_np in rows:
        print(f"| {cam_name} | {n:,} | {filled:,} | {t_fo:.3f} | {t_ref:.3f} | {t_ref / t_fo:.1f}× | {t_fo_idx:.3f} | "
              f"{t_ref_idx:.3f} | {t_ref_idx / t_fo_idx:.1f}× | {t_np:.3f} | {t_np / t_fo:.1f}× |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
