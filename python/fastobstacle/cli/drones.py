"""``fastobstacle detect-drones``, ``darknet2onnx`` and ``lidar-view``: the other drone in RGB + LiDAR frames,
the Darknet converter, and a KITTI frame's projected and densified LiDAR depth."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from fastobstacle.cli._args import existing_dir, existing_file, existing_path, fraction, model_override, positive_int
from fastobstacle.errors import InvalidInputError


def finders(args: argparse.Namespace, inputs: list[str], conf: float) -> dict:
    from fastobstacle.detection.drones import build_finders

    return build_finders(inputs, models=dict(args.models or []), conf=conf, threads=args.threads)


def _kitti_frames(paths: list[Path], limit: int | None):
    """Every KITTI frame of ``paths``: a frame folder (or a split folder with velodyne/, calib/, image_2/: each
    of its scans), in order."""
    from fastobstacle.io.formats.kitti import load_kitti_frame

    out: list[Any] = []
    for p in paths:
        if (p / "velodyne").is_dir():
            stems = sorted(f.stem for f in (p / "velodyne").glob("*.bin"))
            if not stems:
                raise InvalidInputError(f"--kitti: {p / 'velodyne'} holds no .bin scans")
            out.extend(load_kitti_frame(p, frame=s) for s in stems[: None if limit is None else max(limit - len(out), 0)])
        else:
            out.append(load_kitti_frame(p))
        if limit is not None and len(out) >= limit:
            break
    for k in out:
        if k.image is None:
            raise InvalidInputError(f"--kitti: frame {k.name} has no image; the detector needs the camera picture")
    return out[:limit]


def cmd_detect_drones(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from fastobstacle.detection.batch import detect_drone_frames
    from fastobstacle.detection.drones import LABELS
    from fastobstacle.io.samples import load_drone_frames

    given = [n for n, v in (("--data", args.data), ("--images", args.images), ("--kitti", args.kitti)) if v]
    if len(given) > 1:
        args.parser.error(f"give one of --data, --images and --kitti, not {' and '.join(given)}")
    camera: Any = None
    T: Any = None
    if args.images:
        from fastobstacle.io.frames import iter_rgb_frames

        if args.input != "rgb":
            args.parser.error(f"--input {args.input} needs LiDAR; RGB images alone run --input rgb (or give --kitti)")
        frames: list[tuple] = [(f.name, f.rgb, None, np.zeros((0, 4))) for f in iter_rgb_frames(args.images, max_frames=args.max_images)]
    elif args.kitti:
        frames = [(k.name, k.image_rgb, k.points, np.zeros((0, 4)), k.camera, k.T_cam_from_velo)
                  for k in _kitti_frames(args.kitti, args.max_images)]
    elif args.data is not None:
        from fastobstacle.io.drone_set import load_drone_set

        ds = load_drone_set(args.data, max_images=args.max_images)
        frames = [(f.name, f.rgb, f.points, f.boxes) for f in ds.frames]
        camera, T = ds.camera, ds.T_cam_from_lidar
    else:
        sample = load_drone_frames()
        frames = list(zip(sample.names, sample.rgb, sample.points, sample.boxes))[: args.max_images]
        camera, T = sample.pinhole(), sample.T_cam_from_lidar
    finder = finders(args, [args.input], args.conf)[args.input]
    records = detect_drone_frames(tqdm(frames, desc=f"detect-drones ({LABELS[args.input]})", unit="frame"), finder,
                                  args.out, camera=camera, T_cam_from_lidar=T, draw_truth=not args.no_truth)
    found = sum(len(r["detections"]) for r in records)
    print(f"{len(frames)} frames, {found} drones found ({LABELS[args.input]} input, conf {args.conf}); "
          f"wrote annotated PNGs and {args.out / 'detections.jsonl'} to {args.out}")
    return 0


def cmd_darknet2onnx(args: argparse.Namespace) -> int:
    from fastobstacle.detection import darknet

    net = darknet.to_onnx(args.cfg, args.weights, args.out, names=args.names, fuse_bn=not args.keep_batchnorm)
    print(f"wrote {args.out}: input images [batch, {net.channels}, {net.height}, {net.width}] (RGB / 255"
          f"{' + depth' if net.channels == 4 else ''}), output [batch, {net.n_rows}, {5 + net.num_classes}] "
          f"(cx, cy, w, h in input pixels, objectness, {net.num_classes} class probabilities) from "
          f"{len(net.heads)} YOLO heads")
    return 0


def cmd_lidar_view(args: argparse.Namespace) -> int:
    from fastobstacle.io.formats.kitti import load_kitti_frame
    from fastobstacle.viz.lidar_view import lidar_view

    frame = load_kitti_frame(*args.paths, frame=args.frame, cam=args.cam)
    if frame.image is None:
        raise InvalidInputError("lidar-view: the frame needs an image (.png)")
    sparse = frame.sparse_depth(rounding=args.rounding, min_depth=args.min_depth)
    picture = lidar_view(frame.image, sparse, max_depth=args.max_depth, telea_radius=args.telea_radius,
                         filter_radius=args.filter_radius, filter_shape=args.filter_shape, layout=args.layout,
                         dot=args.dot)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(args.out), picture):
        raise OSError(f"could not write {args.out}")
    print(f"frame {frame.name}: {len(frame.points)} points, {int((sparse > 0).sum())} pixels with depth; "
          f"wrote {args.out} ({picture.shape[1]}×{picture.shape[0]})")
    return 0


def add_models_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--models", nargs="*", type=model_override, metavar="rgb=PATH|rgbd=PATH", default=None,
                   help="ONNX detectors instead of the shipped ones: rgb=PATH (3-channel), rgbd=PATH (4-channel)")


def add_parsers(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    from fastobstacle.detection.drones import INPUTS

    dd = sub.add_parser("detect-drones", parents=[common], help="find the other drone in RGB + LiDAR frames; annotated images",
                        description="Runs the shipped drone detector on the shipped sample of simulated RGB + LiDAR "
                        "frames (or on a `fastobstacle sim drones` folder): LiDAR → sparse depth → densified → "
                        "RGB-D → YOLO. Writes one annotated PNG per frame (detections in colour, ground truth in "
                        "white, the depth channel beside) and detections.jsonl.")
    dd.add_argument("--data", type=existing_dir, default=None, help="a `fastobstacle sim drones` folder (default: the shipped sample)")
    dd.add_argument("--images", nargs="+", default=None, metavar="SOURCE",
                    help="your own RGB images, folders of them, or videos (with --input rgb: no LiDAR)")
    dd.add_argument("--kitti", nargs="+", type=existing_dir, default=None, metavar="DIR",
                    help="KITTI frames: a folder with one scan, calib and image, or a split folder (velodyne/, calib/, image_2/)")
    dd.add_argument("--input", choices=INPUTS, default="inpaint", help="detector input (default: %(default)s)")
    add_models_arg(dd)
    dd.add_argument("--conf", type=fraction, default=0.2, help="score threshold (default: %(default)s)")
    dd.add_argument("--threads", type=positive_int, default=2, help="onnxruntime threads (default: %(default)s)")
    dd.add_argument("--max-images", type=positive_int, default=None, help="at most this many frames (default: all)")
    dd.add_argument("--no-truth", action="store_true", help="do not draw the ground-truth boxes")
    dd.add_argument("--out", type=Path, default=Path("fastobstacle-drones"), help="output folder (default: %(default)s)")
    dd.set_defaults(func=cmd_detect_drones, parser=dd)

    conv = sub.add_parser("darknet2onnx", parents=[common], help="convert a Darknet YOLO (.cfg + .weights) to ONNX",
                          description="Converts a Darknet YOLO (.cfg + .weights) to ONNX for fastobstacle.Detector "
                          "(needs the convert extra).")
    conv.add_argument("cfg", type=existing_file, help="Darknet network description (.cfg)")
    conv.add_argument("weights", type=existing_file, help="Darknet weights (.weights)")
    conv.add_argument("out", type=Path, help="ONNX file to write")
    conv.add_argument("--names", type=existing_file, default=None,
                      help="class names, one a line (Darknet's .names); stored in the model's metadata")
    conv.add_argument("--keep-batchnorm", action="store_true",
                      help="keep BatchNormalization nodes instead of folding them into the convolutions")
    conv.set_defaults(func=cmd_darknet2onnx)

    lv = sub.add_parser("lidar-view", parents=[common], help="picture of a KITTI frame: image + projected LiDAR, and each densified variant",
                        description="Reads a KITTI-format frame (velodyne .bin, calib .txt, image .png — as files, a "
                        "folder holding them, or a split folder with velodyne/ calib/ image_2/) and writes a PNG: the "
                        "image with the projected sparse depth, then nearest fill, Telea, and Telea + near-sample "
                        "filter, all in JET on one depth scale.")
    lv.add_argument("paths", nargs="+", type=existing_path, metavar="FRAME_DIR_OR_FILES",
                    help="a frame folder, or the .bin, .txt and .png files")
    lv.add_argument("--out", type=Path, default=Path("lidar-view.png"), help="output PNG (default: %(default)s)")
    lv.add_argument("--frame", default=None, help="frame id (file stem) when the folder holds several")
    lv.add_argument("--cam", type=int, default=2, choices=(0, 1, 2, 3), help="KITTI camera (default: %(default)s)")
    lv.add_argument("--rounding", choices=("nearest", "floor", "kitti"), default="nearest",
                    help="pixel rounding of the projection (default: %(default)s)")
    lv.add_argument("--min-depth", type=float, default=0.0, help="drop points nearer than this, metres (default: %(default)s)")
    lv.add_argument("--max-depth", type=float, default=80.0, help="far end of the colour scale, metres (default: %(default)s)")
    lv.add_argument("--telea-radius", type=int, default=1, help="Telea radius (default: %(default)s, as the thesis)")
    lv.add_argument("--filter-radius", type=int, default=3, help="near-sample filter radius (default: %(default)s)")
    lv.add_argument("--filter-shape", choices=("square", "disc"), default="square",
                    help="near-sample filter footprint (default: %(default)s)")
    lv.add_argument("--layout", choices=("grid", "row"), default="grid",
                    help="2×2 grid or four panels in a row (default: %(default)s)")
    lv.add_argument("--dot", type=int, default=1, help="draw samples as (2·dot+1)² squares (default: %(default)s)")
    lv.set_defaults(func=cmd_lidar_view)
