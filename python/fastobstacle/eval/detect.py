"""``fastobstacle eval detect``: the thesis's drone-detection comparison (SPEC §5, §7; its Tables 3.1 and 3.2).

For each of the five inputs (:data:`fastobstacle.drones.INPUTS`), every frame of a simulated drone set goes the
whole path — LiDAR points projected into the camera (``fastobstacle.project_points``), densified, stacked with
the RGB, detected — and the boxes are scored with :mod:`fastobstacle.detection_metrics`: precision and recall
at conf 0.2 and IoU 0.5, all-point AP (over the predictions at conf ≥ 0.2, as the thesis's tables are), mean
IoU of the matches, milliseconds per frame, and recall against the target's distance (drawn with OpenCV).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any
import numpy as np
from fastobstacle.detection.metrics import evaluate, match_image
from fastobstacle.detection.drones import INPUTS, LABELS
from fastobstacle.io.drone_set import DroneSet, Frame
from fastobstacle.viz.recall import recall_plot


#: The thesis's Tables 3.1 / 3.2 (SPEC §5): AP, precision, recall, IoU, milliseconds per frame.
THESIS = {
    "rgb": {"ap": 0.41, "precision": 0.79, "recall": 0.48, "mean_iou": 0.83, "ms": 39},
    "inpaint": {"ap": 0.46, "precision": 0.89, "recall": 0.48, "mean_iou": 0.84, "ms": 542},
    "s2d": {"ap": 0.36, "precision": 0.92, "recall": 0.37, "mean_iou": 0.84, "ms": 67},
    "s2d_filtered": {"ap": 0.43, "precision": 0.60, "recall": 0.48, "mean_iou": 0.83, "ms": 76},
    "raw": {"ap": 0.48, "precision": 0.59, "recall": 0.53, "mean_iou": 0.79, "ms": 61},
}
#: Distance bins (m) of the recall plot.
DISTANCE_BINS = (1.5, 3.0, 4.5, 6.0, 7.5, 9.0, 10.5, 12.0)
def evaluate_inputs(dataset: DroneSet, finders: dict[str, Any], *, conf: float = 0.2, iou_threshold: float = 0.5,
                    progress: Callable[[Iterable], Iterable] | None = None,
                    bins: Sequence[float] = DISTANCE_BINS) -> dict[str, dict[str, Any]]:
    """Runs each :class:`~fastobstacle.DroneFinder` (by input name) over the set; returns per input the
    metrics (``to_dict`` of :func:`fastobstacle.detection_metrics.evaluate`), median and mean ms per frame
    (whole path and per stage) and recall per distance bin."""
    results: dict[str, dict[str, Any]] = {}
    for kind, finder in finders.items():
        preds, times = [], []
        frames: Iterable[Frame] = dataset.frames
        if progress is not None:
            frames = progress(frames, desc=LABELS.get(kind, kind))
        for fr in frames:
            dets = finder.detect(fr.rgb, points=fr.points, T_cam_from_lidar=dataset.T_cam_from_lidar,
                                 camera=dataset.camera)
            preds.append(dets)
            times.append(dets.timings_ms)
        gts = [fr.boxes for fr in dataset.frames]
        m = evaluate(preds, gts, conf=conf, iou_threshold=iou_threshold)
        # recall per distance bin: each frame's ground truth matched or not, at the same thresholds
        matched, dist = [], []
        for p, fr in zip(preds, dataset.frames):
            keep = p.scores >= conf
            im = match_image(p.xyxy[keep], p.scores[keep], fr.boxes, iou_threshold=iou_threshold)
            matched += list(im.gt_matched)
            dist += [fr.distance] * len(fr.boxes)
        matched_a, dist_a = np.array(matched, bool), np.array(dist, float)
        per_bin = []
        for lo, hi in zip(bins[:-1], bins[1:]):
            sel = (dist_a >= lo) & (dist_a < hi) if hi != bins[-1] else (dist_a >= lo) & (dist_a <= hi)
            per_bin.append({"min_m": lo, "max_m": hi, "n_gt": int(sel.sum()),
                            "recall": float(matched_a[sel].mean()) if sel.any() else float("nan")})
        stages = {k: float(np.median([t[k] for t in times])) for k in times[0]} if times else {}
        results[kind] = {"label": LABELS.get(kind, kind), "metrics": m.to_dict(),
                         "ms_median": stages.get("total", float("nan")),
                         "ms_mean": float(np.mean([t["total"] for t in times])) if times else float("nan"),
                         "stages_ms_median": stages, "recall_by_distance": per_bin, "frames": len(preds)}
    return results


def _fmt(v: float, digits: int = 2) -> str:
    return "—" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{digits}f}"


def format_table(results: dict[str, dict[str, Any]]) -> str:
    """Markdown table: each measured value beside the thesis's (in parentheses)."""
    head = ("| Input | AP (thesis) | Precision (thesis) | Recall (thesis) | IoU (thesis) | ms/frame (thesis) |\n"
            "|---|---|---|---|---|---|")
    rows = [head]
    for kind, r in results.items():
        m, t = r["metrics"], THESIS.get(kind, {})
        cell = lambda key, v: f"{_fmt(v)} ({_fmt(t[key]) if key in t else '—'})"  # noqa: E731
        rows.append(f"| {r['label']} | {cell('ap', m['ap'])} | {cell('precision', m['precision'])} | "
                    f"{cell('recall', m['recall'])} | {cell('mean_iou', m['mean_iou'])} | "
                    f"{_fmt(r['ms_median'], 1)} ({t.get('ms', '—')}) |")
    return "\n".join(rows)


def write_report(path: str | Path, results: dict[str, dict[str, Any]], **info: Any) -> None:
    def clean(v: Any) -> Any:
        if isinstance(v, float) and math.isnan(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, list):
            return [clean(x) for x in v]
        return v

    body = {"results": clean(results), "thesis": THESIS, **info}
    Path(path).write_text(json.dumps(body, indent=2) + "\n")


__all__ = ["DISTANCE_BINS", "THESIS", "DroneSet", "Frame", "evaluate_inputs", "format_table", "load_drone_set",
           "read_yolo_labels", "recall_plot", "write_report", "INPUTS"]
