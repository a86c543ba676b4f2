"""The ``fastobstacle`` command.

Subcommands:
  demo      RGB → depth → Algorithm 1 on the shipped flight (the README's first command); --depth-only for
            Algorithm 1 alone on the shipped depth sequence.
  detect    Algorithm 1 on depth maps you bring: .npy, 16-bit PNG, .npz sequences or folders of them.
  detect-drones  Find the other drone in RGB + LiDAR frames (the shipped sample, or a simulated drone set):
            annotated images and detections.
  eval      ``eval depth`` (depth model, SPEC §3) and ``eval detect`` (the thesis's five detector inputs).
  darknet2onnx  Convert a Darknet YOLO (.cfg + .weights) to ONNX for fastobstacle.Detector.
  lidar-view  A KITTI-format frame's image with its projected LiDAR depth and each densified variant.
  sim       Data sets from the simulated world (needs the ``sim`` extra): ``sim depth``, ``sim approach``,
            ``sim flights``, ``sim drones``.
  fly       The closed loop: ``fly --sim`` (FakeTello + djitellopy + MuJoCo world), ``fly --tello`` (a real
            drone at 192.168.10.1), ``fly --soak N`` (memory over N frames of the whole loop).
  eval flights  SPEC §8's flight benchmark in the simulated world, beside the paper's table.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Iterable
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from fastobstacle import __version__
from fastobstacle.io.depth_files import iter_depth
from fastobstacle.obstacles.config import ObstacleConfig
from fastobstacle.obstacles.algorithm1 import ObstacleDetector

log = logging.getLogger("fastobstacle.cli")

PRESETS = ("reference", "metric")


def _config(preset: str, shape: tuple[int, int], depth_range: tuple[float, float] | None) -> ObstacleConfig:
    if preset == "metric":
        near, far = depth_range or (0.2, 10.0)
        return ObstacleConfig.metric(near, far, input_shape=shape)
    return ObstacleConfig.reference(input_shape=shape)


def run_detection(frames: Iterable[tuple[str, np.ndarray]], out: Path, *, preset: str = "reference",
                  depth_range: tuple[float, float] | None = None, total: int | None = None,
                  write_images: bool = True) -> list[dict]:
    """Runs Algorithm 1 over ``(name, depth)`` frames, writing ``<name>.png`` pictures and
    ``summary.jsonl`` (one JSON object per frame) into ``out``. Returns the per-frame records."""
    out.mkdir(parents=True, exist_ok=True)
    detectors: dict[tuple[int, int], ObstacleDetector] = {}
    records = []
    with open(out / "summary.jsonl", "w", encoding="utf-8") as summary:
        for name, depth in tqdm(frames, total=total, desc="Algorithm 1", unit="frame"):
            det = detectors.get(depth.shape)
            if det is None:
                det = detectors[depth.shape] = ObstacleDetector(_config(preset, depth.shape, depth_range))
            result = det.detect(depth)
            rec = {"frame": name, **result.to_dict()}
            records.append(rec)
            summary.write(json.dumps(rec) + "\n")
            if write_images:
                cv2.imwrite(str(out / f"{name}.png"), result.plot(depth))
    return records


def _print_table(records: list[dict], out: Path) -> None:
    print(f"{'frame':<24} {'decision':<9} {'roi':>5} {'clusters':>8} {'ms':>7}")
    for r in records:
        print(f"{r['frame']:<24} {'OBSTACLE' if r['obstacle'] else 'clear':<9} {r['roi_fraction']:>5.2f} "
              f"{r['n_clusters']:>8} {r['timings_ms']['total']:>7.3f}")
    n = sum(r["obstacle"] for r in records)
    med = float(np.median([r["timings_ms"]["total"] for r in records])) if records else float("nan")
    print(f"{len(records)} frames, {n} with an obstacle; median {med:.3f} ms per frame. Pictures and "
          f"summary.jsonl in {out}")


def _cmd_detect(args: argparse.Namespace) -> int:
    frames = list(iter_depth(args.paths, png_scale=args.png_scale))
    records = run_detection(frames, args.out, preset=args.preset, depth_range=args.depth_range,
                            total=len(frames), write_images=not args.no_images)
    _print_table(records, args.out)
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    if args.depth_only:
        from fastobstacle.io.samples import demo_sequence

        frames = [(f"frame_{i:04d}", d) for i, d in enumerate(demo_sequence())]
        records = run_detection(frames, args.out, preset=args.preset, total=len(frames))
        _print_table(records, args.out)
        return 0
    return run_monocular_demo(args.out, preset=args.preset, threads=args.threads)


def run_monocular_demo(out: Path, *, preset: str = "reference", threads: int = 2) -> int:
    """RGB → depth → Algorithm 1 on the shipped flight: ``demo.mp4`` in the paper's layout (frame | depth in
    JET | obstacle map), ``summary.jsonl`` per frame with the simulator's ground truth, a table."""
    from fastobstacle.depth.model import DepthModel
    from fastobstacle.obstacles.monocular import MonocularObstacleDetector
    from fastobstacle.io.samples import demo_flight

    flight = demo_flight()
    model = DepthModel.default(threads=threads)
    cfg = ObstacleConfig.metric() if preset == "metric" else ObstacleConfig.reference()
    det = MonocularObstacleDetector(model, cfg)
    out.mkdir(parents=True, exist_ok=True)
    writer = None
    records = []
    with open(out / "summary.jsonl", "w", encoding="utf-8") as summary:
        for i, frame in enumerate(tqdm(flight.frames, desc="RGB → depth → Algorithm 1", unit="frame")):
            r = det.detect(frame, color="rgb")
            pic = r.plot(frame)
            if writer is None:
                writer = cv2.VideoWriter(str(out / "demo.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), flight.fps, (pic.shape[1], pic.shape[0]))
                if not writer.isOpened():
                    raise OSError(f"cannot write {out / 'demo.mp4'} (no mp4v encoder in this OpenCV)")
            writer.write(pic)
            if i % 10 == 0 or i == len(flight.frames) - 1:
                cv2.imwrite(str(out / f"frame_{i:04d}.png"), pic)
            rec = {"frame": i, "time_s": round(i / flight.fps, 3), **r.algorithm1.to_dict(),
                   "timings_ms": {k: round(v, 3) for k, v in r.timings_ms.items()},
                   "obstacle_ahead_truth": bool(flight.obstacle_ahead[i])}
            records.append(rec)
            summary.write(json.dumps(rec) + "\n")
    if writer is not None:
        writer.release()
    print(f"{flight.description}\n")
    print(f"{'frame':>5} {'t (s)':>6} {'decision':<9} {'roi':>5} {'truth':<9} {'ms':>6}")
    for r in records:
        print(f"{r['frame']:>5} {r['time_s']:>6.1f} {'OBSTACLE' if r['obstacle'] else 'clear':<9} {r['roi_fraction']:>5.2f} "
              f"{'obstacle' if r['obstacle_ahead_truth'] else '-':<9} {r['timings_ms']['total']:>6.1f}")
    agree = sum(r["obstacle"] == r["obstacle_ahead_truth"] for r in records)
    med = float(np.median([r["timings_ms"]["total"] for r in records]))
    print(f"\n{len(records)} frames: decision equals the simulator's corridor label on {agree}; median {med:.1f} ms "
          f"per frame. Video demo.mp4, pictures and summary.jsonl in {out}")
    return 0


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, e.g. 320x240, got {text!r}") from None
    return w, h


def _sim_camera(args: argparse.Namespace):
    from fastobstacle.sim import CameraConfig

    w, h = args.size
    return CameraConfig(width=w, height=h, hfov_deg=args.hfov)


def _cmd_sim_depth(args: argparse.Namespace) -> int:
    from fastobstacle.sim import write_depth_set

    splits = {"train": args.train, "val": args.val, "test": args.test}
    with tqdm(total=sum(splits.values()), desc="sim depth", unit="view") as bar:
        meta = write_depth_set(args.out, splits=splits, seed=args.seed, camera=_sim_camera(args),
                               views_per_scene=args.views_per_scene, progress=bar.update)
    print(f"wrote {sum(meta['splits'].values())} RGB + depth pairs ({', '.join(f'{k} {v}' for k, v in splits.items())}) to {args.out}")
    return 0


def _cmd_sim_approach(args: argparse.Namespace) -> int:
    from fastobstacle.sim import write_approach_set

    with tqdm(total=args.count, desc="sim approach", unit="view") as bar:
        write_approach_set(args.out, count=args.count, seed=args.seed, camera=_sim_camera(args),
                           views_per_flight=args.views_per_flight, categories=tuple(args.categories), progress=bar.update)
    print(f"wrote {args.count} RGB + depth pairs down simulated flight paths to {args.out}")
    return 0


def _cmd_sim_flights(args: argparse.Namespace) -> int:
    from fastobstacle.sim import CATEGORIES, write_flights
    from fastobstacle.sim.datasets import flight_frame_count

    cats = tuple(args.categories) if args.categories else CATEGORIES
    total = flight_frame_count(args.per_category, cats, args.seed, args.fps, args.corridor)
    with tqdm(total=total, desc="sim flights", unit="frame") as bar:
        summary = write_flights(args.out, per_category=args.per_category, categories=cats, seed=args.seed,
                                camera=_sim_camera(args), fps=args.fps, corridor_distance=args.corridor, progress=bar.update)
    for m in summary:
        print(f"{m['sequence']:<22} {m['frames']:>4} frames  {m['frames_with_obstacle']:>4} with an obstacle ahead  "
              f"{'POTENTIAL COLLISION' if m['potential_collision'] else 'clear'}")
    print(f"{len(summary)} sequences in {args.out}")
    return 0


def _cmd_sim_drones(args: argparse.Namespace) -> int:
    from fastobstacle.sim import LidarConfig, write_drone_set

    lidar = LidarConfig.preset(args.lidar, max_range=args.lidar_range, range_noise_std=args.lidar_noise,
                               dropout=args.lidar_dropout)
    with tqdm(total=args.count, desc="sim drones", unit="image") as bar:
        write_drone_set(args.out, count=args.count, seed=args.seed, camera=_sim_camera(args), lidar=lidar,
                        views_per_scene=args.views_per_scene, distance=tuple(args.distance), progress=bar.update)
    labelled = sum(1 for f in (args.out / "labels").glob("*.txt") if f.read_text().strip())
    print(f"wrote {args.count} images ({labelled} with a visible target), LiDAR, sparse depth and YOLO labels to {args.out}")
    return 0


def _add_sim(sub: argparse._SubParsersAction) -> None:
    sim = sub.add_parser("sim", help="write data sets from the simulated world (MuJoCo; needs the sim extra)")
    simsub = sim.add_subparsers(dest="sim_command", required=True)

    def common(p: argparse.ArgumentParser, out: str, size: str = "320x240") -> None:
        p.add_argument("--out", type=Path, default=Path(out), help="output folder (default: %(default)s)")
        p.add_argument("--seed", type=int, default=0, help="seed; the same seed writes the same files (default: %(default)s)")
        p.add_argument("--size", type=_size, default=_size(size), help=f"image WIDTHxHEIGHT (default: {size})")
        p.add_argument("--hfov", type=float, default=82.6, help="horizontal field of view, degrees (default: the Tello's %(default)s)")

    d = simsub.add_parser("depth", help="RGB + depth (uint16 mm PNG) pairs in seeded splits")
    common(d, "sim-depth")
    d.add_argument("--train", type=int, default=40, help="training views (default: %(default)s)")
    d.add_argument("--val", type=int, default=8, help="validation views (default: %(default)s)")
    d.add_argument("--test", type=int, default=8, help="test views (default: %(default)s)")
    d.add_argument("--views-per-scene", type=int, default=8, help="views rendered per random room (default: %(default)s)")
    d.set_defaults(func=_cmd_sim_depth)

    a = simsub.add_parser("approach", help="RGB + depth pairs down the flight path of SPEC §8's flights (depth training)")
    common(a, "sim-approach")
    a.add_argument("--count", type=int, default=64, help="views (default: %(default)s)")
    a.add_argument("--views-per-flight", type=int, default=8, help="views per simulated flight (default: %(default)s)")
    a.add_argument("--categories", nargs="+", choices=("static", "moving_hover", "moving_flying", "walls_windows"),
                   default=["static", "moving_hover", "moving_flying", "walls_windows"], help="flight categories (default: all)")
    a.set_defaults(func=_cmd_sim_approach)

    f = simsub.add_parser("flights", help="flight sequences in SPEC §8's categories with per-frame labels")
    common(f, "sim-flights")
    f.add_argument("--per-category", type=int, default=2, help="sequences per category (default: %(default)s)")
    f.add_argument("--categories", nargs="+", choices=("static", "moving_hover", "moving_flying", "walls_windows"),
                   help="categories to write (default: all four)")
    f.add_argument("--fps", type=float, default=10.0, help="frames per second of flight (default: %(default)s)")
    f.add_argument("--corridor", type=float, default=1.5, help="forward corridor length for the labels, m (default: %(default)s)")
    f.set_defaults(func=_cmd_sim_flights)

    r = simsub.add_parser("drones", help="drone-detection set: RGB, LiDAR, sparse depth, YOLO labels, distances")
    common(r, "sim-drones")
    r.add_argument("--count", type=int, default=40, help="images (default: %(default)s)")
    r.add_argument("--views-per-scene", type=int, default=4, help="views per random room (default: %(default)s)")
    r.add_argument("--distance", type=float, nargs=2, default=(1.5, 12.0), metavar=("MIN", "MAX"),
                   help="target distance range, m (default: 1.5 12)")
    r.add_argument("--lidar", choices=("16x900", "32x1024", "64x2048"), default="32x1024", help="beam pattern (default: %(default)s)")
    r.add_argument("--lidar-range", type=float, default=60.0, help="LiDAR maximum range, m (default: %(default)s)")
    r.add_argument("--lidar-noise", type=float, default=0.01, help="range noise std, m (default: %(default)s)")
    r.add_argument("--lidar-dropout", type=float, default=0.05, help="share of returns lost (default: %(default)s)")
    r.set_defaults(func=_cmd_sim_drones)


def _cmd_eval_depth(args: argparse.Namespace) -> int:
    from fastobstacle.io.depth_files import find_rgbd_pairs, read_rgbd_pair
    from fastobstacle.depth.model import DepthModel
    from fastobstacle.eval.depth import baselines, evaluate, format_table, write_json

    if args.model is None:
        model = DepthModel.default(threads=args.threads)
    else:
        size = tuple(args.input_size) if args.input_size else None
        model = DepthModel.from_onnx(args.model, input_size=size, color=args.color, output=args.encoding, threads=args.threads)
    sets: dict[str, tuple[list, int]] = {}
    if args.data is not None:
        pairs = find_rgbd_pairs(args.data)
        if not pairs:
            raise ValueError(f"data: no rgb/depth PNG pairs under {args.data}")
        pairs = pairs[: args.max_images] if args.max_images else pairs
        sets[str(args.data)] = ([read_rgbd_pair(r, d) for r, d in pairs], len(pairs))
    if args.middlebury:
        from fastobstacle.io.middlebury import middlebury_motorcycle

        sets["Middlebury 2014 Motorcycle (real)"] = ([middlebury_motorcycle()], 1)
    if not sets:
        raise ValueError("data: give --data DIR and/or --middlebury")
    report = {}
    for name, (samples, n) in sets.items():
        predictors = {f"fastobstacle model ({Path(model.source).name})": lambda rgb: model.predict(rgb, color="rgb").depth}
        if not args.no_baselines:
            med = float(np.nanmedian(np.concatenate([d[np.isfinite(d)].ravel() for _, d in samples])))
            predictors.update(baselines(med, camera_height=args.camera_height))
        results = evaluate(samples, predictors, align=args.align, min_depth=args.min_depth, max_depth=args.max_depth, total=n)
        report[name] = results
        print(f"\n{name}: {n} image(s), align={args.align}\n")
        print(format_table(results, swapped_rel=args.swapped_rel))
    if args.json:
        write_json(args.json, report, model=model.source, align=args.align, min_depth=args.min_depth, max_depth=args.max_depth)
        print(f"\nwrote {args.json}")
    return 0


def _finders(inputs: list[str], models: list[str] | None, conf: float, threads: int) -> dict:
    """One DroneFinder per input; ``models`` are ``rgb=PATH`` / ``rgbd=PATH`` overrides of the shipped ones."""
    from fastobstacle.detection.detector import Detector
    from fastobstacle.detection.drones import INPUTS, DroneConfig, DroneFinder, channels_of, default_model_path

    paths = {3: default_model_path(3), 4: default_model_path(4)}
    for item in models or []:
        key, sep, value = item.partition("=")
        if not sep or key not in ("rgb", "rgbd"):
            raise ValueError(f"--models: expected rgb=PATH or rgbd=PATH, got {item!r}")
        paths[3 if key == "rgb" else 4] = Path(value)
    for k in inputs:
        if k not in INPUTS:
            raise ValueError(f"--inputs: expected some of {', '.join(INPUTS)}, got {k!r}")
    detectors = {c: Detector.from_onnx(paths[c], channels=c, conf=conf, letterbox=False, threads=threads)
                 for c in {channels_of(k) for k in inputs}}
    return {k: DroneFinder(detectors[channels_of(k)], DroneConfig(input=k, conf=conf, threads=threads)) for k in inputs}


def _cmd_eval_detect(args: argparse.Namespace) -> int:
    from fastobstacle.eval.detect import evaluate_inputs, format_table, recall_plot, write_report
    from fastobstacle.io.drone_set import load_drone_set

    ds = load_drone_set(args.data, max_images=args.max_images)
    finders = _finders(args.inputs, args.models, args.conf, args.threads)
    # one untimed frame per input first: onnxruntime's first run allocates, and the S2D model loads
    fr = ds.frames[0]
    for f in finders.values():
        f.detect(fr.rgb, points=fr.points, T_cam_from_lidar=ds.T_cam_from_lidar, camera=ds.camera)
    results = evaluate_inputs(ds, finders, conf=args.conf, iou_threshold=args.iou,
                              progress=lambda it, desc: tqdm(it, desc=desc, unit="frame", total=len(ds.frames)))
    n_gt = sum(len(f.boxes) for f in ds.frames)
    print(f"\n{args.data}: {len(ds.frames)} frames, {n_gt} drones; conf {args.conf}, IoU {args.iou}; "
          f"ms = median whole path (projection + densify + detector), {args.threads} threads\n")
    print(format_table(results))
    args.out.mkdir(parents=True, exist_ok=True)
    plot = args.out / "recall_vs_distance.png"
    if not cv2.imwrite(str(plot), recall_plot(results)):
        raise OSError(f"could not write {plot}")
    report = args.json or args.out / "eval_detect.json"
    write_report(report, results, data=str(args.data), frames=len(ds.frames), conf=args.conf, iou=args.iou,
                 threads=args.threads)
    print(f"\nwrote {plot} and {report}")
    return 0


def _cmd_detect_drones(args: argparse.Namespace) -> int:
    from fastobstacle.detection.drones import LABELS
    from fastobstacle.io.samples import load_drone_frames

    if args.data is not None:
        from fastobstacle.io.drone_set import load_drone_set

        ds = load_drone_set(args.data, max_images=args.max_images)
        frames = [(f.name, f.rgb, f.points, f.boxes) for f in ds.frames]
        camera, T = ds.camera, ds.T_cam_from_lidar
    else:
        sample = load_drone_frames()
        frames = list(zip(sample.names, sample.rgb, sample.points, sample.boxes))
        camera, T = sample.pinhole(), sample.T_cam_from_lidar
    finder = _finders([args.input], args.models, args.conf, args.threads)[args.input]
    args.out.mkdir(parents=True, exist_ok=True)
    summary = args.out / "detections.jsonl"
    found = 0
    with summary.open("w") as fh:
        for name, rgb, points, gt in tqdm(frames, desc=f"detect-drones ({LABELS[args.input]})", unit="frame"):
            dets = finder.detect(rgb, points=points, T_cam_from_lidar=T, camera=camera)
            found += len(dets)
            picture = dets.plot(color="rgb")[..., ::-1].copy()  # drawn in RGB, written as BGR
            if not args.no_truth:
                for b in gt:
                    x1, y1, x2, y2 = (int(round(v)) for v in b)
                    cv2.rectangle(picture, (x1, y1), (x2, y2), (255, 255, 255), 1, cv2.LINE_AA)
            if args.input != "rgb":
                # the depth channel the detector saw, beside the picture
                depth = cv2.applyColorMap(dets.image[..., 3], cv2.COLORMAP_JET)
                depth[dets.image[..., 3] == 0] = 0
                picture = np.concatenate([picture, depth], axis=1)
            path = args.out / f"{name}.png"
            if not cv2.imwrite(str(path), picture):
                raise OSError(f"could not write {path}")
            fh.write(json.dumps({"frame": name, "input": args.input, "detections": dets.to_list(),
                                 "ground_truth_xyxy": [[float(v) for v in b] for b in gt],
                                 "timings_ms": {k: round(v, 3) for k, v in dets.timings_ms.items()}}) + "\n")
    print(f"{len(frames)} frames, {found} drones found ({LABELS[args.input]} input, conf {args.conf}); "
          f"wrote annotated PNGs and {summary} to {args.out}")
    return 0


def _cmd_darknet2onnx(args: argparse.Namespace) -> int:
    from fastobstacle.detection import darknet

    net = darknet.to_onnx(args.cfg, args.weights, args.out, names=args.names, fuse_bn=not args.keep_batchnorm)
    print(f"wrote {args.out}: input images [batch, {net.channels}, {net.height}, {net.width}] (RGB / 255"
          f"{' + depth' if net.channels == 4 else ''}), output [batch, {net.n_rows}, {5 + net.num_classes}] "
          f"(cx, cy, w, h in input pixels, objectness, {net.num_classes} class probabilities) from "
          f"{len(net.heads)} YOLO heads")
def _cmd_lidar_view(args: argparse.Namespace) -> int:
    from fastobstacle.io.formats.kitti import load_kitti_frame
    from fastobstacle.viz.lidar_view import lidar_view

    frame = load_kitti_frame(*args.paths, frame=args.frame, cam=args.cam)
    if frame.image is None:
        raise ValueError("lidar-view: the frame needs an image (.png)")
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


def _cmd_fly(args: argparse.Namespace) -> int:
    from dataclasses import replace as _replace

    from fastobstacle.runtime.closed_loop import FlyConfig, Scenario, SimSession, scenarios, summarize

    from fastobstacle.runtime.manual import fly_tello, gui_available

    from fastobstacle.runtime.soak import soak
    from fastobstacle.runtime.pipeline.safety import SafetyConfig

    modes = [m for m in ("sim", "tello", "soak") if getattr(args, m)]
    if len(modes) != 1:
        raise ValueError("fly: give exactly one of --sim, --tello, --soak N")
    safety = SafetyConfig(on_obstacle=args.on_obstacle, enabled=not args.no_safety)
    if args.tello:
        print("fly --tello: connecting to the drone at 192.168.10.1 (its Wi-Fi must be joined)")
        ok, why = gui_available()
        headless = args.headless or not ok
        if not ok and not args.headless:
            print(f"fly --tello: {why}; flying headless (take-off, forward rc {args.forward} for {args.duration} s "
                  "under the safety policy, land; Ctrl-C lands)")
        res = fly_tello(out=args.out, preset=args.preset, stop_distance=args.stop_distance, safety=safety,
                           headless=headless, forward=args.forward, duration_s=args.duration, threads=args.threads,
                           motion_cue=not args.no_motion_cue)
        print(json.dumps(res, indent=1, default=str))
        return 0
    if args.soak:
        bar = tqdm(total=args.soak, desc="soak", unit="frame")

        def tick(sample: dict) -> None:
            bar.n = min(sample["frames"], args.soak)
            bar.set_postfix(rss_mb=sample["rss_mb"], traced_mb=sample["traced_mb"])
            bar.refresh()

        res = soak(args.soak, out=args.out, perception=args.soak_perception, threads=args.threads, progress=tick)
        bar.close()
        print(json.dumps({k: v for k, v in res.items() if k != "samples"}, indent=1))
        if args.json:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(res, indent=1))
        return 0
    cfg = FlyConfig(speed=args.speed, perception=args.perception, preset=args.preset, stop_distance=args.stop_distance,
                       safety=safety, threads=args.threads, record_video=not args.no_video, motion_cue=not args.no_motion_cue)
    if args.scenario in ("static", "walls_windows", "any"):
        kinds = ("static", "walls_windows") if args.scenario == "any" else (args.scenario,)
        scs = scenarios(args.count, seed=args.seed, kinds=kinds, glass=args.glass)
    else:
        kind, _, num = args.scenario.rpartition("-")
        if kind not in ("static", "walls_windows") or not num.isdigit():
            raise ValueError(f"--scenario: expected static, walls_windows, any or a name like static-2, got {args.scenario!r}")
        from fastobstacle.sim import make_flight

        f = make_flight(kind, int(num))
        scs = [Scenario(args.scenario, kind, int(num), f.scene, tuple(float(v) for v in f.trajectory.positions[0]))]
    policies = [True, False] if args.both else [not args.no_safety]
    results = []
    with SimSession(cfg) as session:
        for sc in tqdm(scs, desc="fly --sim", unit="scenario"):
            for on in policies:
                results.append(session.run(sc, safety=on, out=args.out))
    summary = summarize(results)
    print(f"{'scenario':<20} {'policy':<6} {'outcome':<9} {'ahead m':>8} {'clear m':>8} {'confirm s':>9} "
          f"{'ahead@conf':>10} {'latency ms':>10}")
    for r in results:
        cs = "-" if r.confirmed_at_s is None else f"{r.confirmed_at_s:.2f}"
        ca = "-" if r.free_ahead_at_confirm_m is None else f"{r.free_ahead_at_confirm_m:.2f}"
        print(f"{r.scenario:<20} {'on' if r.safety else 'off':<6} {r.outcome:<9} {r.free_ahead_m:>8.2f} {r.clearance_m:>8.2f} "
              f"{cs:>9} {ca:>10} {r.latency_mean_ms:>10.1f}")
    print(json.dumps(summary, indent=1))
    args.out.mkdir(parents=True, exist_ok=True)
    report = {"config": {"speed": cfg.speed, "perception": cfg.perception, "motion_cue": cfg.motion_cue, "preset": cfg.preset,
                         "stop_distance": cfg.stop_distance, "on_obstacle": args.on_obstacle},
              "summary": summary, "runs": [r.to_dict() for r in results]}
    (args.out / "fly-summary.json").write_text(json.dumps(report, indent=1))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=1))
    print(f"recordings (JSON lines + annotated mp4 per flight) and fly-summary.json in {args.out}")
    return 0


def _cmd_eval_flights(args: argparse.Namespace) -> int:
    from fastobstacle.eval import flights as ef

    counts = dict(ef.COUNTS)
    if args.per_category is not None:
        counts = {c: args.per_category for c in counts}
    plan = ef.flight_plan(counts, seed=args.seed, limit=args.limit)
    modes = tuple(args.modes) if args.modes else ef.DEFAULT_MODES
    with tqdm(total=len(plan), desc="eval flights", unit="flight") as bar:
        res = ef.evaluate_flights(plan, modes=modes, fps=args.fps, width=args.size[0], height=args.size[1],
                                  threads=args.threads, progress=bar.update)
    print(ef.format_tables(res))
    print(f"{res['flights']} flights, {res['frames']} frames, {res['timing_s']['wall']} s ({res['timing_s']['per_frame_ms']} ms per frame)")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(res, indent=1))
        print(f"wrote {args.json}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="fastobstacle", description="Real-time obstacle detection for small drones.")
    ap.add_argument("--version", action="version", version=f"fastobstacle {__version__}")
    ap.add_argument("-v", "--verbose", action="store_true", help="log progress details")
    sub = ap.add_subparsers(dest="command", required=True)

    demo = sub.add_parser("demo", help="RGB → depth → Algorithm 1 on the shipped flight, as an annotated video")
    demo.add_argument("--out", type=Path, default=Path("fastobstacle-demo"), help="output folder (default: %(default)s)")
    demo.add_argument("--preset", choices=PRESETS, default="reference", help="parameter preset (default: %(default)s)")
    demo.add_argument("--depth-only", action="store_true",
                      help="Algorithm 1 alone on the shipped analytic depth sequence (no network)")
    demo.add_argument("--threads", type=int, default=2, help="onnxruntime threads (default: %(default)s)")
    demo.set_defaults(func=_cmd_demo)

    det = sub.add_parser("detect", help="run Algorithm 1 on depth maps (.npy, 16-bit PNG, .npz, folders)")
    det.add_argument("paths", nargs="+", help="depth files or folders")
    det.add_argument("--out", type=Path, default=Path("fastobstacle-out"), help="output folder (default: %(default)s)")
    det.add_argument("--preset", choices=PRESETS, default="reference", help="parameter preset (default: %(default)s)")
    det.add_argument("--depth-range", type=float, nargs=2, metavar=("NEAR", "FAR"), default=None,
                     help="fixed depth range for --preset metric, in the maps' units (default: 0.2 10)")
    det.add_argument("--png-scale", type=float, default=1000.0,
                     help="16-bit PNG units per metre (default: %(default)s, i.e. millimetres)")
    det.add_argument("--no-images", action="store_true", help="write only summary.jsonl")
    det.set_defaults(func=_cmd_detect)

    ev = sub.add_parser("eval", help="evaluations (depth, ...)")
    evsub = ev.add_subparsers(dest="what", required=True)
    ed = evsub.add_parser("depth", help="depth model metrics (SPEC §3) beside the paper's Table 1")
    ed.add_argument("--data", type=Path, default=None, help="folder of rgb/depth PNG pairs (depth uint16 mm)")
    ed.add_argument("--middlebury", action="store_true", help="also the real Middlebury 2014 Motorcycle pair (scikit-image)")
    ed.add_argument("--model", type=Path, default=None, help="ONNX depth model (default: the shipped one)")
    ed.add_argument("--encoding", default="metric", choices=["metric", "densedepth", "inverse", "relative_inverse"],
                    help="output encoding of --model (default: %(default)s)")
    ed.add_argument("--input-size", type=int, nargs=2, metavar=("H", "W"), default=None)
    ed.add_argument("--color", choices=["rgb", "bgr"], default="rgb", help="channel order --model was trained on")
    ed.add_argument("--align", choices=["none", "median", "scale_shift", "scale_shift_inverse"], default="none",
                    help="align predictions to the ground truth first (for relative models)")
    ed.add_argument("--swapped-rel", action="store_true", help="report the reference code's swapped REL, mean(|p-g|/p)")
    ed.add_argument("--min-depth", type=float, default=0.1)
    ed.add_argument("--max-depth", type=float, default=10.0)
    ed.add_argument("--camera-height", type=float, default=1.0, help="floor-prior baseline's camera height (m)")
    ed.add_argument("--no-baselines", action="store_true", help="skip the constant and floor-prior baselines")
    ed.add_argument("--max-images", type=int, default=None)
    ed.add_argument("--threads", type=int, default=2)
    ed.add_argument("--json", type=Path, default=None, help="write the results as JSON")
    ed.set_defaults(func=_cmd_eval_depth)

    from fastobstacle.detection.drones import INPUTS

    edd = evsub.add_parser("detect", help="drone detection on the thesis's five inputs beside its Tables 3.1/3.2",
                           description="Runs each input's whole path (LiDAR projection, densification, detector) over "
                           "a `fastobstacle sim drones` folder; prints precision, recall, AP, IoU and ms/frame beside "
                           "the thesis's numbers, writes recall_vs_distance.png and JSON.")
    edd.add_argument("--data", type=Path, required=True, help="a `fastobstacle sim drones` folder")
    edd.add_argument("--models", nargs="*", metavar="rgb=PATH|rgbd=PATH", default=None,
                     help="ONNX detectors instead of the shipped ones (3- and 4-channel)")
    edd.add_argument("--inputs", nargs="+", default=list(INPUTS), choices=INPUTS, help="inputs to run (default: all five)")
    edd.add_argument("--conf", type=float, default=0.2, help="score threshold (default: %(default)s, the thesis's)")
    edd.add_argument("--iou", type=float, default=0.5, help="match IoU (default: %(default)s)")
    edd.add_argument("--max-images", type=int, default=None)
    edd.add_argument("--threads", type=int, default=2, help="onnxruntime threads (default: %(default)s)")
    edd.add_argument("--out", type=Path, default=Path("fastobstacle-eval"), help="folder for the plot and JSON")
    edd.add_argument("--json", type=Path, default=None, help="JSON report path (default: OUT/eval_detect.json)")
    edd.set_defaults(func=_cmd_eval_detect)

    dd = sub.add_parser("detect-drones", help="find the other drone in RGB + LiDAR frames; annotated images",
                        description="Runs the shipped drone detector on the shipped sample of simulated RGB + LiDAR "
                        "frames (or on a `fastobstacle sim drones` folder): LiDAR → sparse depth → densified → "
                        "RGB-D → YOLO. Writes one annotated PNG per frame (detections in colour, ground truth in "
                        "white, the depth channel beside) and detections.jsonl.")
    dd.add_argument("--data", type=Path, default=None, help="a `fastobstacle sim drones` folder (default: the shipped sample)")
    dd.add_argument("--input", choices=INPUTS, default="inpaint", help="detector input (default: %(default)s)")
    dd.add_argument("--models", nargs="*", metavar="rgb=PATH|rgbd=PATH", default=None)
    dd.add_argument("--conf", type=float, default=0.2, help="score threshold (default: %(default)s)")
    dd.add_argument("--threads", type=int, default=2)
    dd.add_argument("--max-images", type=int, default=None)
    dd.add_argument("--no-truth", action="store_true", help="do not draw the ground-truth boxes")
    dd.add_argument("--out", type=Path, default=Path("fastobstacle-drones"), help="output folder (default: %(default)s)")
    dd.set_defaults(func=_cmd_detect_drones)

    efl = evsub.add_parser("flights", help="SPEC §8's flight benchmark in the simulated world (one verdict per flight)")
    efl.add_argument("--per-category", type=int, default=None,
                     help="flights per category instead of SPEC §8's counts (24 static + 10 walls_windows, 54, 24)")
    efl.add_argument("--limit", type=int, default=None, help="at most this many flights (round-robin over categories)")
    efl.add_argument("--modes", nargs="+", default=None,
                     help="model-<preset> / oracle-<preset> with preset reference, metric, center or path "
                          "(default: model-reference model-center model-path oracle-reference oracle-center oracle-path)")
    efl.add_argument("--fps", type=float, default=10.0, help="frames per second along each flight (default: %(default)s)")
    efl.add_argument("--size", type=int, nargs=2, metavar=("W", "H"), default=(320, 240))
    efl.add_argument("--seed", type=int, default=0)
    efl.add_argument("--threads", type=int, default=2)
    efl.add_argument("--json", type=Path, default=None, help="write the results (tables and every verdict) as JSON")
    efl.set_defaults(func=_cmd_eval_flights)

    fy = sub.add_parser("fly", help="the closed loop: --sim (simulator), --tello (real drone), --soak N (memory)")
    fy.add_argument("--sim", action="store_true", help="FakeTello + the real djitellopy + the MuJoCo world, on 127.0.0.1")
    fy.add_argument("--tello", action="store_true", help="a real Tello at 192.168.10.1 (join its Wi-Fi first)")
    fy.add_argument("--soak", type=int, default=None, metavar="N", help="run the whole loop for N frames, report memory")
    fy.add_argument("--scenario", default="any", help="static, walls_windows, any (default) or one name like static-2")
    fy.add_argument("--count", type=int, default=20, help="scenarios for --sim (default: %(default)s)")
    fy.add_argument("--seed", type=int, default=0, help="first scenario seed (default: %(default)s)")
    fy.add_argument("--glass", action="store_true", help="allow window panes (invisible to depth) in the scenarios")
    fy.add_argument("--no-safety", action="store_true", help="fly without the safety policy (the pilot's rc passes)")
    fy.add_argument("--both", action="store_true", help="--sim: fly every scenario with and without the policy")
    fy.add_argument("--perception", choices=("model", "oracle"), default="model",
                    help="model: RGB -> depth model -> Algorithm 1 (default); oracle: the simulator's true depth -> Algorithm 1")
    fy.add_argument("--no-motion-cue", action="store_true",
                    help="model perception: the depth model alone, without the motion-parallax cue beside it")
    fy.add_argument("--preset", choices=("reference", "metric", "center", "path"), default="path",
                    help="Algorithm 1 parameters (README, \"Flying\"; default: %(default)s)")
    fy.add_argument("--stop-distance", type=float, default=1.5, help="metric presets: metres (default: %(default)s)")
    fy.add_argument("--on-obstacle", choices=("hover", "back_off", "land"), default="hover")
    fy.add_argument("--speed", type=int, default=20, help="--sim pilot's forward rc, of 100 (default: %(default)s)")
    fy.add_argument("--forward", type=int, default=0, help="--tello headless: forward rc to hold (default: 0 = hover)")
    fy.add_argument("--duration", type=float, default=10.0, help="--tello headless: seconds in the air (default: %(default)s)")
    fy.add_argument("--headless", action="store_true", help="--tello: no window even if one could open")
    fy.add_argument("--soak-perception", choices=("model", "algorithm1"), default="model")
    fy.add_argument("--threads", type=int, default=1, help="onnxruntime threads (default: %(default)s)")
    fy.add_argument("--no-video", action="store_true", help="record JSON lines only")
    fy.add_argument("--out", type=Path, default=Path("fastobstacle-fly"), help="recordings folder (default: %(default)s)")
    fy.add_argument("--json", type=Path, default=None, help="also write the summary here")
    fy.set_defaults(func=_cmd_fly)

    conv = sub.add_parser("darknet2onnx", help="convert a Darknet YOLO (.cfg + .weights) to ONNX")
    conv.add_argument("cfg", type=Path, help="Darknet network description (.cfg)")
    conv.add_argument("weights", type=Path, help="Darknet weights (.weights)")
    conv.add_argument("out", type=Path, help="ONNX file to write")
    conv.add_argument("--names", type=Path, default=None,
                      help="class names, one a line (Darknet's .names); stored in the model's metadata")
    conv.add_argument("--keep-batchnorm", action="store_true",
                      help="keep BatchNormalization nodes instead of folding them into the convolutions")
    conv.set_defaults(func=_cmd_darknet2onnx)
    lv = sub.add_parser("lidar-view", help="picture of a KITTI frame: image + projected LiDAR, and each densified variant",
                        description="Reads a KITTI-format frame (velodyne .bin, calib .txt, image .png — as files, a "
                        "folder holding them, or a split folder with velodyne/ calib/ image_2/) and writes a PNG: the "
                        "image with the projected sparse depth, then nearest fill, Telea, and Telea + near-sample "
                        "filter, all in JET on one depth scale.")
    lv.add_argument("paths", nargs="+", metavar="FRAME_DIR_OR_FILES", help="a frame folder, or the .bin, .txt and .png files")
    lv.add_argument("--out", type=Path, default=Path("lidar-view.png"), help="output PNG (default: %(default)s)")
    lv.add_argument("--frame", default=None, help="frame id (file stem) when the folder holds several")
    lv.add_argument("--cam", type=int, default=2, choices=(0, 1, 2, 3), help="KITTI camera (default: %(default)s)")
    lv.add_argument("--rounding", choices=("nearest", "floor", "kitti"), default="nearest",
                    help="pixel rounding of the projection (default: %(default)s)")
    lv.add_argument("--min-depth", type=float, default=0.0, help="drop points nearer than this, metres (default: %(default)s)")
    lv.add_argument("--max-depth", type=float, default=80.0, help="far end of the colour scale, metres (default: %(default)s)")
    lv.add_argument("--telea-radius", type=int, default=1, help="Telea radius (default: %(default)s, as the thesis)")
    lv.add_argument("--filter-radius", type=int, default=3, help="near-sample filter radius (default: %(default)s)")
    lv.add_argument("--filter-shape", choices=("square", "disc"), default="square", help="(default: %(default)s)")
    lv.add_argument("--layout", choices=("grid", "row"), default="grid",
                    help="2×2 grid or four panels in a row (default: %(default)s)")
    lv.add_argument("--dot", type=int, default=1, help="draw samples as (2·dot+1)² squares (default: %(default)s)")
    lv.set_defaults(func=_cmd_lidar_view)

    _add_sim(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        return int(args.func(args) or 0)
    except ImportError as exc:
        if args.command != "sim":
            raise
        # The sim subcommands need the optional extra; say so instead of a traceback.
        print(f"fastobstacle: error: {exc} (pip install 'fastobstacle[sim]')", file=sys.stderr)
        return 2
    except (ValueError, TypeError, OSError) as exc:
        print(f"fastobstacle: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
