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

import functools
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Protocol
import numpy as np
from fastobstacle._core import InvalidInputError
from fastobstacle._validate import check_int
from fastobstacle._report import format_table as _format_table, write_json
from fastobstacle.detection.metrics import evaluate, match_image
from fastobstacle.detection.drones import INPUTS, LABELS
from fastobstacle.io.drone_set import DroneSet, Frame, frame_names, load_drone_set, read_yolo_labels
from fastobstacle.parallel import Checkpoint, Runner, run_resumable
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
    down to ``ap_conf`` (build it with ``conf=ap_conf``; :func:`fastobstacle.detection.drones.build_finders`).
    In this process; :func:`evaluate_drone_set` runs a folder's frames on a :class:`~fastobstacle.parallel.Runner`."""
    _check_ap_conf(conf, ap_conf)
    results: dict[str, dict[str, Any]] = {}
    gts = [fr.boxes for fr in dataset.frames]
    distances = [fr.distance for fr in dataset.frames]
    for kind, finder in finders.items():
        det_conf = getattr(getattr(getattr(finder, "detector", None), "config", None), "conf", None)
        if det_conf is not None and det_conf > ap_conf:
            raise InvalidInputError(f"finders[{kind!r}]: its detector drops scores below {det_conf}, so AP over "
                                    f"detections ≥ ap_conf={ap_conf} cannot be computed; build it with conf={ap_conf}")
        preds = []
        frames: Iterable[Frame] = dataset.frames
        if progress is not None:
            frames = progress(frames, desc=LABELS.get(kind, kind))
        for fr in frames:
            preds.append(finder.detect(fr.rgb, points=fr.points, T_cam_from_lidar=dataset.T_cam_from_lidar,
                                       camera=dataset.camera))
        results[kind] = _score(kind, preds, gts, distances, conf=conf, iou_threshold=iou_threshold, ap_conf=ap_conf,
                               bins=bins)
    return results


def _check_ap_conf(conf: float, ap_conf: float) -> None:
    if not 0.0 <= ap_conf <= conf:
        raise InvalidInputError(f"ap_conf: must be in [0, conf={conf}], got {ap_conf}")


def _score(kind: str, preds: Sequence[Any], gts: Sequence[np.ndarray], distances: Sequence[float], *, conf: float,
           iou_threshold: float, ap_conf: float, bins: Sequence[float]) -> dict[str, Any]:
    """One input's metrics, timings and recall per distance bin from its detections on every frame."""
    times = [p.timings_ms for p in preds]
    m = evaluate(preds, gts, conf=conf, iou_threshold=iou_threshold)
    m_all = evaluate(preds, gts, conf=ap_conf, iou_threshold=iou_threshold)
    metrics = {**m.to_dict(), "ap": m_all.ap, "ap_per_class": m_all.to_dict()["ap_per_class"],
               "ap_at_conf": m.ap, "ap_conf": ap_conf}
    # recall per distance bin: each frame's ground truth matched or not, at the same thresholds
    matched, dist = [], []
    for p, boxes, d in zip(preds, gts, distances):
        keep = p.scores >= conf
        im = match_image(p.xyxy[keep], p.scores[keep], boxes, iou_threshold=iou_threshold)
        matched += list(im.gt_matched)
        dist += [d] * len(boxes)
    matched_a, dist_a = np.array(matched, bool), np.array(dist, float)
    per_bin = []
    for lo, hi in zip(bins[:-1], bins[1:]):
        sel = (dist_a >= lo) & (dist_a < hi) if hi != bins[-1] else (dist_a >= lo) & (dist_a <= hi)
        per_bin.append({"min_m": lo, "max_m": hi, "n_gt": int(sel.sum()),
                        "recall": float(matched_a[sel].mean()) if sel.any() else float("nan")})
    stages = {k: float(np.median([t[k] for t in times])) for k in times[0]} if times else {}
    return {"label": LABELS.get(kind, kind), "metrics": metrics,
            "ms_median": stages.get("total", float("nan")),
            "ms_mean": float(np.mean([t["total"] for t in times])) if times else float("nan"),
            "stages_ms_median": stages, "recall_by_distance": per_bin, "frames": len(preds)}


# ------------------------------------------------------------------------------- a folder, on a runner

#: Frames per item when :func:`evaluate_drone_set` splits a folder: each worker reads its chunk's frames itself.
CHUNK_FRAMES = 16


@dataclass(frozen=True)
class DetectSpec:
    """What a worker needs to run the finders on frames of a folder, in plain values (it pickles)."""

    data: str
    inputs: tuple[str, ...]
    #: ``(("rgb", path), ("rgbd", path))`` overrides of the shipped detectors (either may be left out).
    models: tuple[tuple[str, str], ...] = ()
    ap_conf: float = AP_CONF
    threads: int = 2


@dataclass(frozen=True)
class DetectChunk:
    """One item: these frames (by name, of :func:`fastobstacle.io.drone_set.frame_names`) of ``spec.data``."""

    spec: DetectSpec
    names: tuple[str, ...]


@functools.lru_cache(maxsize=4)
def _finders(inputs: tuple[str, ...], models: tuple[tuple[str, str], ...], conf: float, threads: int) -> dict[str, Any]:
    """The finders, built once per process (and arguments), not per chunk."""
    from fastobstacle.detection.drones import build_finders

    return build_finders(list(inputs), models=dict(models), conf=conf, threads=threads)


_WARMED: set[tuple] = set()


def detect_chunk(chunk: DetectChunk) -> list[dict[str, Any]]:
    """Runs every input's whole path on the chunk's frames, read here from the folder: per frame its name,
    ground-truth boxes, target distance and ``{input: Detections}`` (without the image). The first chunk of a
    process first runs one untimed frame per input (onnxruntime's first run allocates, the S2D model loads)."""
    spec = chunk.spec
    ds = load_drone_set(spec.data, names=chunk.names)
    key = (spec.inputs, spec.models, spec.ap_conf, spec.threads)
    finders = _finders(*key)
    if key not in _WARMED and ds.frames:
        fr = ds.frames[0]
        for f in finders.values():
            f.detect(fr.rgb, points=fr.points, T_cam_from_lidar=ds.T_cam_from_lidar, camera=ds.camera)
        _WARMED.add(key)
    out = []
    for fr in ds.frames:
        dets = {kind: replace(f.detect(fr.rgb, points=fr.points, T_cam_from_lidar=ds.T_cam_from_lidar, camera=ds.camera),
                              image=None) for kind, f in finders.items()}
        out.append({"name": fr.name, "boxes": fr.boxes, "distance": fr.distance, "detections": dets})
    return out


def evaluate_drone_set(data: str | Path, inputs: Sequence[str] = INPUTS, *, models: dict[str, str | Path] | None = None,
                       conf: float = 0.2, iou_threshold: float = 0.5, ap_conf: float = AP_CONF, threads: int | None = None,
                       max_images: int | None = None, runner: Runner | None = None,
                       on_frames: Callable[[int], object] | None = None, chunk_frames: int = CHUNK_FRAMES,
                       bins: Sequence[float] = DISTANCE_BINS, resume_dir: str | Path | None = None) -> dict[str, dict[str, Any]]:
    """:func:`evaluate_inputs` of a ``fastobstacle sim drones`` folder, its frames split in chunks of
    ``chunk_frames`` (:func:`detect_chunk`) run where ``runner`` says; the detections are pooled here in frame
    order and scored exactly as :func:`evaluate_inputs` does, so everything but the timings is the same whatever
    the runner. The finders keep detections down to ``ap_conf`` (for AP). ``threads``: onnxruntime threads per
    process (default 2 in this process, 1 per worker). ``on_frames(n)`` runs here as each chunk of ``n`` frames
    finishes. On a Ray cluster ``data`` must be at the same path on every node (the workers read it).

    ``resume_dir``: each finished chunk's detections are kept there (:func:`fastobstacle.parallel.run_resumable`);
    a run started again with the same folder and arguments runs only the chunks not yet there and gives the same
    result (the CLI keeps it beside the JSON report: ``REPORT.items/``); other arguments are refused."""
    _check_ap_conf(conf, ap_conf)
    check_int(chunk_frames, "chunk_frames", min=1)
    if threads is None:
        threads = 2 if runner is None or runner.kind == "serial" else 1
    check_int(threads, "threads", min=1)
    inputs = tuple(inputs)
    for k in inputs:
        if k not in INPUTS:
            raise InvalidInputError(f"inputs: {k!r} is not one of {INPUTS}")
    names = frame_names(data, max_images=max_images)
    spec = DetectSpec(str(data), inputs, tuple(sorted((k, str(v)) for k, v in (models or {}).items())), ap_conf, threads)
    chunks = [DetectChunk(spec, tuple(names[i:i + chunk_frames])) for i in range(0, len(names), chunk_frames)]
    ckpt = None
    if resume_dir is not None:
        ckpt = Checkpoint(resume_dir, {"data": str(Path(data).resolve()), "inputs": list(inputs), "models": list(spec.models),
                                       "ap_conf": ap_conf, "frames": names, "chunk_frames": chunk_frames})
    done = run_resumable(detect_chunk, chunks, ckpt, runner=runner,
                         on_result=(lambda i, r: on_frames(len(r))) if on_frames is not None else None)
    frames = [f for part in done for f in part]
    gts = [f["boxes"] for f in frames]
    distances = [f["distance"] for f in frames]
    return {kind: _score(kind, [f["detections"][kind] for f in frames], gts, distances, conf=conf,
                         iou_threshold=iou_threshold, ap_conf=ap_conf, bins=bins) for kind in inputs}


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


__all__ = ["AP_CONF", "CHUNK_FRAMES", "DISTANCE_BINS", "THESIS", "DetectChunk", "DetectSpec", "DroneSet", "Frame",
           "detect_chunk", "evaluate_drone_set", "evaluate_inputs", "format_table", "load_drone_set",
           "read_yolo_labels", "recall_plot", "write_report", "INPUTS"]
