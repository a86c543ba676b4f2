"""``fastobstacle demo`` and ``fastobstacle detect``: Algorithm 1 on the shipped flight and on depth maps."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from fastobstacle._report import format_table
from fastobstacle.cli._args import existing_path, positive_float, positive_int
from fastobstacle.obstacles.config import PRESETS


def _print_frames(records: list[dict], out: Path) -> None:
    rows = [[r["frame"], "OBSTACLE" if r["obstacle"] else "clear", f"{r['roi_fraction']:.2f}", r["n_clusters"],
             f"{r['timings_ms']['total']:.3f}"] for r in records]
    n = sum(r["obstacle"] for r in records)
    med = float(np.median([r["timings_ms"]["total"] for r in records])) if records else float("nan")
    print(format_table(["frame", "decision", "roi", "clusters", "ms"], rows, align="<<>>>",
                       footer=f"{len(records)} frames, {n} with an obstacle; median {med:.3f} ms per frame. "
                              f"Pictures and summary.jsonl in {out}"))


def _detect_frames(frames: list, args: argparse.Namespace, **kw) -> int:
    from tqdm import tqdm

    from fastobstacle.obstacles.batch import detect_depth_frames

    records = detect_depth_frames(tqdm(frames, desc="Algorithm 1", unit="frame"), args.out, preset=args.preset,
                                  stop_distance=args.stop_distance, **kw)
    _print_frames(records, args.out)
    return 0


def cmd_detect(args: argparse.Namespace) -> int:
    from fastobstacle.io.depth_files import iter_depth

    frames = list(iter_depth([str(p) for p in args.paths], png_scale=args.png_scale))
    return _detect_frames(frames, args, depth_range=args.depth_range, write_images=not args.no_images)


def cmd_demo(args: argparse.Namespace) -> int:
    if args.depth_only:
        from fastobstacle.io.samples import demo_sequence

        return _detect_frames([(f"frame_{i:04d}", d) for i, d in enumerate(demo_sequence())], args)
    from tqdm import tqdm

    from fastobstacle.eval.demo import monocular_demo

    res = monocular_demo(args.out, preset=args.preset, stop_distance=args.stop_distance, threads=args.threads,
                         progress=lambda it: tqdm(it, desc="RGB → depth → Algorithm 1", unit="frame"))
    recs = res["records"]
    rows = [[r["frame"], f"{r['time_s']:.1f}", "OBSTACLE" if r["obstacle"] else "clear", f"{r['roi_fraction']:.2f}",
             "obstacle" if r["obstacle_ahead_truth"] else "-", f"{r['timings_ms']['total']:.1f}"] for r in recs]
    med = float(np.median([r["timings_ms"]["total"] for r in recs])) if recs else float("nan")
    print(f"{res['description']}\n")
    print(format_table(["frame", "t (s)", "decision", "roi", "truth", "ms"], rows, align=">><><>",
                       footer=f"{len(recs)} frames: decision equals the simulator's corridor label on {res['agree']}; "
                              f"median {med:.1f} ms per frame. Video demo.mp4, pictures and summary.jsonl in {args.out}"))
    return 0


def _preset_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", choices=PRESETS, default="reference",
                   help="Algorithm 1 parameters: the reference's, or the metric, center, path presets of flying "
                        "(README, \"Flying\"; default: %(default)s)")
    p.add_argument("--stop-distance", type=positive_float, default=1.5,
                   help="metric presets: an obstacle nearer than this, in the depth maps' units (default: %(default)s)")


def add_parsers(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    demo = sub.add_parser("demo", parents=[common], help="RGB → depth → Algorithm 1 on the shipped flight, as an annotated video",
                          description="RGB → the shipped depth model → Algorithm 1 on the shipped simulated flight: "
                          "demo.mp4 (frame | depth | obstacle map), PNGs, summary.jsonl and a table beside the "
                          "simulator's labels.")
    demo.add_argument("--out", type=Path, default=Path("fastobstacle-demo"), help="output folder (default: %(default)s)")
    _preset_args(demo)
    demo.add_argument("--depth-only", action="store_true",
                      help="Algorithm 1 alone on the shipped analytic depth sequence (no network)")
    demo.add_argument("--threads", type=positive_int, default=2, help="onnxruntime threads (default: %(default)s)")
    demo.set_defaults(func=cmd_demo)

    det = sub.add_parser("detect", parents=[common], help="run Algorithm 1 on depth maps (.npy, 16-bit PNG, .npz, folders)",
                         description="Algorithm 1 on depth maps you bring: one annotated PNG per frame, "
                         "summary.jsonl and a table.")
    det.add_argument("paths", nargs="+", type=existing_path, metavar="PATH", help="depth files or folders")
    det.add_argument("--out", type=Path, default=Path("fastobstacle-out"), help="output folder (default: %(default)s)")
    _preset_args(det)
    det.add_argument("--depth-range", type=float, nargs=2, metavar=("NEAR", "FAR"), default=None,
                     help="fixed depth range of the metric presets (metric, center, path), in the maps' units "
                          "(default: 0.2 10)")
    det.add_argument("--png-scale", type=positive_float, default=1000.0,
                     help="16-bit PNG units per metre (default: %(default)s, i.e. millimetres)")
    det.add_argument("--no-images", action="store_true", help="write only summary.jsonl")
    det.set_defaults(func=cmd_detect)
