"""``fastobstacle eval detect``: the thesis's drone-detection comparison (SPEC §5, §7; its Tables 3.1 and 3.2).

For each of the five inputs (:data:`fastobstacle.drones.INPUTS`), every frame of a simulated drone set goes the
whole path — LiDAR points projected into the camera (``fastobstacle.project_points``), densified, stacked with
the RGB, detected — and the boxes are scored with :mod:`fastobstacle.detection.metrics`: precision and recall
at conf 0.2 and IoU 0.5, mean IoU of the matches, milliseconds per frame, recall against the target's distance
(drawn with OpenCV), and all-point AP over *every* detection down to ``ap_conf`` (0.001, standard practice: the
detectors must be built with a threshold that low). AP truncated at ``conf`` — how the thesis's tables compute
it — is kept beside it as ``ap_at_conf``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, Protocol
import numpy as np
from fastobstacle._core import InvalidInputError
from fastobstacle._report import format_table as _format_table, write_json
from fastobstacle.detection.metrics import evaluate, match_image
from fastobstacle.detection.drones import INPUTS, LABELS
from fastobstacle.io.drone_set import DroneSet, Frame, load_drone_set, read_yolo_labels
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
#: Score threshold of the AP (standard practice): AP is over every detection at least this confident.
AP_CONF = 0.001


class Progress(Protocol):
    """What :func:`evaluate_inputs` wraps each input's frames in (e.g. ``tqdm``): it passes a label as ``desc``."""

    def __call__(self, frames: Iterable[Frame], /, *, desc: str) -> Iterable[Frame]: ...


def evaluate_inputs(dataset: DroneSet, finders: dict[str, Any], *, conf: float = 0.2, iou_threshold: float = 0.5,
                    ap_conf: float = AP_CONF, progress: Progress | None = None,
                    bins: Sequence[float] = DISTANCE_BINS) -> dict[str, dict[str, Any]]:
    """Runs each :class:`~fastobstacle.DroneFinder` (by input name) over the set; returns per input the
    metrics (``to_dict`` of :func:`fastobstacle.detection.metrics.evaluate` at ``conf``, except ``ap``: over
    every detection at ≥ ``ap_conf``; ``ap_at_conf`` is the AP truncated at ``conf``), median and mean ms per
    frame (whole path and per stage) and recall per distance bin. Each finder's detector must keep detections
    down to ``ap_conf`` (build it with ``conf=ap_conf``; :func:`fastobstacle.detection.drones.build_finders`)."""
    if not 0.0 <= ap_conf <= conf:
        raise InvalidInputError(f"ap_conf: must be in [0, conf={conf}], got {ap_conf}")
    results: dict[str, dict[str, Any]] = {}
    for kind, finder in finders.items():
        det_conf = getattr(getattr(getattr(finder, "detector", None), "config", None), "conf", None)
        if det_conf is not None and det_conf > ap_conf:
            raise InvalidInputError(f"finders[{kind!r}]: its detector drops scores below {det_conf}, so AP over "
                                    f"detections ≥ ap_conf={ap_conf} cannot be computed; build it with conf={ap_conf}")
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
        m_all = evaluate(preds, gts, conf=ap_conf, iou_threshold=iou_threshold)
        metrics = {**m.to_dict(), "ap": m_all.ap, "ap_per_class": m_all.to_dict()["ap_per_class"],
                   "ap_at_conf": m.ap, "ap_conf": ap_conf}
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
        results[kind] = {"label": LABELS.get(kind, kind), "metrics": metrics,
                         "ms_median": stages.get("total", float("nan")),
                         "ms_mean": float(np.mean([t["total"] for t in times])) if times else float("nan"),
                         "stages_ms_median": stages, "recall_by_distance": per_bin, "frames": len(preds)}
    return results


def _fmt(v: float, digits: int = 2) -> str:
    return "—" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{digits}f}"


def format_table(results: dict[str, dict[str, Any]]) -> str:
    """Markdown table: each measured value beside the thesis's (in parentheses); the footer says at which
    score thresholds AP and the other columns are."""
    header = ["Input", "AP (thesis)", "Precision (thesis)", "Recall (thesis)", "IoU (thesis)", "ms/frame (thesis)"]
    rows = []
    for kind, r in results.items():
        m, t = r["metrics"], THESIS.get(kind, {})
        cell = lambda key, v, t=t: f"{_fmt(v)} ({_fmt(t[key]) if key in t else '—'})"  # noqa: E731
        rows.append([r["label"], cell("ap", m["ap"]), cell("precision", m["precision"]), cell("recall", m["recall"]),
                     cell("mean_iou", m["mean_iou"]), f"{_fmt(r['ms_median'], 1)} ({t.get('ms', '—')})"])
    footer = None
    if results:
        m = next(iter(results.values()))["metrics"]
        footer = (f"AP: all-point, over every detection with score ≥ {m.get('ap_conf', m['conf']):g}; precision, "
                  f"recall and IoU at score ≥ {m['conf']:g}; IoU match {m['iou_threshold']:g}. The thesis's AP is "
                  f"over its detections at score ≥ 0.2 (ours truncated so: metrics.ap_at_conf in the JSON).")
    return _format_table(header, rows, align="<" * 6, markdown=True, footer=footer)


def write_report(path: str | Path, results: dict[str, dict[str, Any]], **info: Any) -> None:
    """``{"results": ..., "thesis": THESIS, **info}`` as JSON, NaN as ``null`` (:func:`fastobstacle._report.write_json`)."""
    write_json(path, {"results": results, "thesis": THESIS, **info})


__all__ = ["AP_CONF", "DISTANCE_BINS", "THESIS", "DroneSet", "Frame", "evaluate_inputs", "format_table", "load_drone_set",
           "read_yolo_labels", "recall_plot", "write_report", "INPUTS"]
