"""Drone detection, each input's whole path: LiDAR projection → densification → RGB-D stacking → detector,
fastobstacle's path against the same path built from the reference tools, in one process.

    python benches/bench_detect.py --data DIR      # a `fastobstacle sim drones` folder (full 360° scans)
    python benches/bench_detect.py                 # the shipped sample (only the in-image LiDAR points)
    python benches/bench_detect.py --quick         # fewer repeats

Reference path: ``fastobstacle.project_points_numpy`` (the plain-NumPy projection the Rust one equals bit for
bit), ``cv2.inpaint(..., INPAINT_TELEA)`` for the inpainted input, ``cv2.dilate`` of the sample mask for the
near-sample filter, NumPy stacking. The Sparse-to-Dense CNN and the detector are the same ONNX models in both
paths (onnxruntime, 2 threads) — there is no other implementation to compare them with, so their time is
common to both columns. The RGB input has no LiDAR stage. Every cell is the median over frames × repeats
after a warm-up; the two paths run alternately on the same frame. Prints a markdown table, per stage.
"""

from __future__ import annotations

import argparse
import platform
import time

import cv2
import numpy as np

import fastobstacle as fo
from fastobstacle._onnx import packaged
from fastobstacle.detection.drones import INPUTS, LABELS, MAX_DEPTH, MODELS
from fastobstacle.depth.s2d import default_model as s2d_model


def load_frames(data, n):
    if data:
        from fastobstacle.io.drone_set import load_drone_set

        ds = load_drone_set(data, max_images=n)
        return [(f.rgb, f.points) for f in ds.frames], ds.camera, ds.T_cam_from_lidar, f"{data} (full scans)"
    from fastobstacle.io.samples import load_drone_frames

    s = load_drone_frames()
    return list(zip(s.rgb, s.points))[:n], s.pinhole(), s.T_cam_from_lidar, "shipped sample (in-image points only)"


def ours(kind, rgb, points, cam, T, det, t):
    t.append(time.perf_counter())
    sparse = fo.project_points(points, T, cam, rounding="floor") if kind != "rgb" else None
    t.append(time.perf_counter())
    x = fo.drones.make_input(kind, rgb, sparse)
    t.append(time.perf_counter())
    d = det.detect(x, color="rgb")
    t.append(time.perf_counter())
    return d


def reference(kind, rgb, points, cam, T, det, t):
    t.append(time.perf_counter())
    if kind == "rgb":
        t += [time.perf_counter()] * 2
        d = det.detect(rgb, color="rgb")
        t.append(time.perf_counter())
        return d
    sparse, _ = fo.project_points_numpy(points, T, cam, rounding="floor")
    t.append(time.perf_counter())
    mask = sparse > 0
    if kind == "raw":
        depth = sparse
    elif kind == "inpaint":
        depth = cv2.inpaint(sparse, (~mask).astype(np.uint8), 1, cv2.INPAINT_TELEA)
    else:
        depth = s2d_model().predict(rgb, sparse)
        if kind == "s2d_filtered":
            near = cv2.dilate(mask.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
            depth = np.where(near, depth, -1.0).astype(np.float32)
    d = np.where(depth > 0, np.clip(depth, 0, MAX_DEPTH), 0) / MAX_DEPTH
    x = np.dstack([rgb, np.rint(d * 255).astype(np.uint8)])
    t.append(time.perf_counter())
    out = det.detect(x, color="rgb")
    t.append(time.perf_counter())
    return out


def _stages(t):
    """projection, densify + stack, detector, total (ms) from the four time stamps of one call."""
    return [(t[1] - t[0]) * 1e3, (t[2] - t[1]) * 1e3, (t[3] - t[2]) * 1e3, (t[3] - t[0]) * 1e3]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=None, help="a `fastobstacle sim drones` folder (default: the shipped sample)")
    ap.add_argument("--frames", type=int, default=6)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="2 repeats")
    args = ap.parse_args()
    repeat = 2 if args.quick else args.repeat
    frames, cam, T, what = load_frames(args.data, args.frames)
    dets = {c: fo.Detector.from_onnx(packaged(MODELS[c]), conf=0.2, letterbox=False, threads=2) for c in (3, 4)}
    rows = []
    for kind in INPUTS:
        det = dets[3 if kind == "rgb" else 4]
        t_ours, t_ref, same = [], [], True
        for rgb, pts in frames:
            a = ours(kind, rgb, pts, cam, T, det, [])
            b = reference(kind, rgb, pts, cam, T, det, [])
            # the two paths must find the same boxes (Telea "opencv" mode equals cv2.inpaint bit for bit)
            same &= len(a) == len(b) and bool(np.allclose(a.xyxy, b.xyxy, atol=1e-3))
            for _ in range(repeat):
                t: list[float] = []
                ours(kind, rgb, pts, cam, T, det, t)
                t_ours.append(_stages(t))
                t = []
                reference(kind, rgb, pts, cam, T, det, t)
                t_ref.append(_stages(t))
        mo, mr = np.median(t_ours, axis=0), np.median(t_ref, axis=0)
        rows.append((LABELS[kind], mo, mr, same))
    n_pts = int(np.median([len(p) for _, p in frames]))
    h, w = frames[0][0].shape[:2]
    print(f"Drone detection, whole path per frame: {what}, {len(frames)} frames × {repeat} repeats, {w}×{h}, "
          f"median {n_pts} LiDAR points; {platform.processor() or platform.machine()}, "
          f"onnxruntime 2 threads. Medians in ms, ours / reference.\n")
    print("| Input | projection | densify + stack | detector | whole path | speed-up | same detections |")
    print("|---|---|---|---|---|---|---|")
    for label, mo, mr, same in rows:
        cells = " | ".join(f"{o:.2f} / {r:.2f}" for o, r in zip(mo, mr))
        print(f"| {label} | {cells} | {mr[3] / mo[3]:.2f}× | {'yes' if same else 'no'} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
