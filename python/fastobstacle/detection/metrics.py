"""Detection metrics of the thesis (SPEC §7): precision and recall at a confidence and an IoU threshold,
all-point (VOC-style) average precision, and the mean IoU of matched boxes.

Matching is greedy in score order, one ground truth per prediction and one prediction per ground truth, and
only within a class. Two rules decide what a prediction may take:

``"voc"`` (default)
    The prediction looks at the ground truth it overlaps most (of its class, taken or not); it is a true
    positive if that IoU is at least the threshold and that ground truth is still free, else a false positive.
    This is the PASCAL VOC devkit's rule and PyTorch-YOLOv3's (the thesis's code base).
``"coco"``
    The prediction takes the free ground truth it overlaps most, if that IoU reaches the threshold (COCO's
    rule): a duplicate can still match a second, nearby object.

IoU ≥ threshold counts as a match (PyTorch-YOLOv3; the VOC devkit uses >). Precision, recall, mean IoU *and*
AP are computed over the predictions whose score is at least ``conf``, as the thesis's tables are (pass
``conf=0`` for AP over every prediction). Predictions with equal scores keep their input order (image order,
then the order within an image), so results are deterministic.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from fastobstacle._validate import as_number
from fastobstacle._core import InvalidInputError
from fastobstacle.geometry.boxes import as_boxes, box_iou

MatchRule = Literal["voc", "coco"]


@dataclass(frozen=True)
class ImageMatches:
    """One image's predictions after matching, highest score first."""

    #: Scores, descending.
    scores: np.ndarray
    #: Class id of each prediction.
    class_ids: np.ndarray
    #: True positive?
    tp: np.ndarray
    #: IoU with the matched ground truth (NaN for a false positive).
    iou: np.ndarray
    #: Index of the matched ground truth in the image's list (-1 for a false positive).
    gt_index: np.ndarray
    #: Index of each (sorted) prediction in the input order.
    order: np.ndarray
    #: Class id of every ground truth box, and whether it was matched.
    gt_class_ids: np.ndarray
    gt_matched: np.ndarray

    def __len__(self) -> int:
        return int(self.scores.shape[0])


def _class_ids(value: object, n: int, name: str) -> np.ndarray:
    if value is None:
        return np.zeros(n, np.int64)
    arr = np.asarray(value)
    if arr.size == 0 and n == 0:
        return np.zeros(0, np.int64)
    if arr.ndim != 1 or arr.shape[0] != n or not np.issubdtype(arr.dtype, np.integer):
        raise InvalidInputError(f"{name}: expected {n} integer class ids, got shape {arr.shape} of {arr.dtype}")
    return arr.astype(np.int64)


def match_image(pred_boxes: object, pred_scores: object, gt_boxes: object, *, pred_class_ids: object = None,
                gt_class_ids: object = None, iou_threshold: float = 0.5, rule: MatchRule = "voc") -> ImageMatches:
    """Greedy matching of one image's predictions (``x1, y1, x2, y2``) to its ground truth boxes."""
    pb, gb = as_boxes(pred_boxes, "pred_boxes"), as_boxes(gt_boxes, "gt_boxes")
    s = np.asarray(pred_scores, dtype=np.float64).reshape(-1)
    if s.shape[0] != pb.shape[0]:
        raise InvalidInputError(f"pred_scores: expected {pb.shape[0]} scores, one per box, got {s.shape[0]}")
    if not np.isfinite(s).all():
        raise InvalidInputError("pred_scores: contains NaN or infinite values")
    pc = _class_ids(pred_class_ids, len(pb), "pred_class_ids")
    gc = _class_ids(gt_class_ids, len(gb), "gt_class_ids")
    thr = as_number(iou_threshold, "iou_threshold")
    if not 0.0 < thr <= 1.0:
        raise InvalidInputError(f"iou_threshold: must be in (0, 1], got {thr}")
    if rule not in ("voc", "coco"):
        raise InvalidInputError(f"rule: expected 'voc' or 'coco', got {rule!r}")
    order = np.argsort(-s, kind="stable")
    # IoU with every ground truth, -1 where the classes differ (never a match, never "best").
    ious = np.where(pc[order][:, None] == gc[None, :], box_iou(pb[order], gb), -1.0)
    matched = np.zeros(len(gb), bool)
    tp = np.zeros(len(pb), bool)
    gt_index = np.full(len(pb), -1, np.int64)
    iou = np.full(len(pb), np.nan)
    if len(gb):
        for k in range(len(pb)):  # greedy: each step depends on what the better predictions took
            row = ious[k] if rule == "voc" else np.where(matched, -1.0, ious[k])
            j = int(np.argmax(row))  # ties: the lowest ground-truth index
            if row[j] >= thr and not matched[j]:
                matched[j], tp[k], gt_index[k], iou[k] = True, True, j, row[j]
    return ImageMatches(scores=s[order], class_ids=pc[order], tp=tp, iou=iou, gt_index=gt_index, order=order,
                        gt_class_ids=gc, gt_matched=matched)


def average_precision(recall: object, precision: object) -> float:
    """All-point interpolated AP (PASCAL VOC 2010+): the area under the precision envelope
    ``p(r) = max_{r' ≥ r} precision(r')`` of a precision–recall curve given in score order."""
    r = np.asarray(recall, dtype=np.float64).reshape(-1)
    p = np.asarray(precision, dtype=np.float64).reshape(-1)
    if r.shape != p.shape:
        raise InvalidInputError(f"recall, precision: need equal lengths, got {r.shape[0]} and {p.shape[0]}")
    mrec = np.concatenate([[0.0], r, [1.0]])
    mpre = np.concatenate([[0.0], p, [0.0]])
    mpre = np.maximum.accumulate(mpre[::-1])[::-1]
    step = np.flatnonzero(mrec[1:] != mrec[:-1])
    return float(np.sum((mrec[step + 1] - mrec[step]) * mpre[step + 1]))


def precision_recall_curve(matches: Sequence[ImageMatches], *, class_id: int | None = None
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(recall, precision, scores)`` after each prediction of all images, by descending score (ties in
    input order); restricted to one class when ``class_id`` is given. Recall is NaN without ground truth."""
    keep = [m.class_ids == class_id if class_id is not None else slice(None) for m in matches]
    scores = np.concatenate([m.scores[k] for m, k in zip(matches, keep)]) if matches else np.zeros(0)
    tp = np.concatenate([m.tp[k] for m, k in zip(matches, keep)]) if matches else np.zeros(0, bool)
    n_gt = sum(int(np.sum(m.gt_class_ids == class_id)) if class_id is not None else len(m.gt_class_ids)
               for m in matches)
    order = np.argsort(-scores, kind="stable")
    ctp = np.cumsum(tp[order])
    cfp = np.cumsum(~tp[order])
    recall = ctp / n_gt if n_gt else np.full(len(ctp), np.nan)
    precision = ctp / np.maximum(ctp + cfp, 1)
    return recall.astype(np.float64), precision.astype(np.float64), scores[order]


@dataclass(frozen=True)
class DetectionMetrics:
    """Precision, recall, AP and mean IoU over a set of images, at ``conf`` and ``iou_threshold``."""

    #: TP / predictions (0 when there are no predictions).
    precision: float
    #: TP / ground truth boxes (NaN when there is none).
    recall: float
    #: Mean over the classes that have ground truth of each class's all-point AP.
    ap: float
    #: Mean IoU of the true positives (NaN when there is none).
    mean_iou: float
    tp: int
    fp: int
    n_gt: int
    n_pred: int
    conf: float
    iou_threshold: float
    rule: str
    #: AP of each class that has ground truth.
    ap_per_class: dict[int, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"precision": self.precision, "recall": self.recall, "ap": self.ap, "mean_iou": self.mean_iou,
                "tp": self.tp, "fp": self.fp, "n_gt": self.n_gt, "n_pred": self.n_pred, "conf": self.conf,
                "iou_threshold": self.iou_threshold, "rule": self.rule,
                "ap_per_class": {str(k): v for k, v in self.ap_per_class.items()}}


def _split_prediction(pred: Any, i: int) -> tuple[Any, Any, Any]:
    if hasattr(pred, "xyxy") and hasattr(pred, "scores"):  # fastobstacle.Detections
        return pred.xyxy, pred.scores, getattr(pred, "class_ids", None)
    if isinstance(pred, (tuple, list)) and len(pred) in (2, 3):
        return pred[0], pred[1], pred[2] if len(pred) == 3 else None
    raise TypeError(f"predictions[{i}]: expected Detections or (boxes, scores[, class_ids]), "
                    f"got {type(pred).__name__}")


def _split_truth(gt: Any, i: int) -> tuple[Any, Any]:
    if isinstance(gt, tuple) and len(gt) == 2:
        return gt[0], gt[1]
    if isinstance(gt, (np.ndarray, list)):
        return gt, None
    raise TypeError(f"ground_truth[{i}]: expected an (N, 4) box array or (boxes, class_ids), got {type(gt).__name__}")


def evaluate(predictions: Iterable[Any], ground_truth: Iterable[Any], *, conf: float = 0.2,
             iou_threshold: float = 0.5, rule: MatchRule = "voc") -> DetectionMetrics:
    """The thesis's metrics over a set of images (defaults: conf 0.2, IoU 0.5, SPEC §7).

    ``predictions``: per image a :class:`~fastobstacle.Detections` or ``(boxes, scores[, class_ids])``;
    ``ground_truth``: per image an ``(N, 4)`` box array or ``(boxes, class_ids)``. Boxes are ``x1, y1, x2, y2``
    in the same pixels; missing class ids mean one class (0).
    """
    c = as_number(conf, "conf")
    if not np.isfinite(c):
        raise InvalidInputError(f"conf: must be finite, got {c}")
    preds, gts = list(predictions), list(ground_truth)
    if len(preds) != len(gts):
        raise InvalidInputError(f"predictions, ground_truth: need one entry per image each, got {len(preds)} "
                                f"and {len(gts)}")
    matches: list[ImageMatches] = []
    for i, (p, g) in enumerate(zip(preds, gts)):
        boxes, scores, pcls = _split_prediction(p, i)
        gboxes, gcls = _split_truth(g, i)
        boxes, scores = as_boxes(boxes, f"predictions[{i}] boxes"), np.asarray(scores, np.float64).reshape(-1)
        if scores.shape[0] != boxes.shape[0]:
            raise InvalidInputError(f"predictions[{i}]: {boxes.shape[0]} boxes but {scores.shape[0]} scores")
        keep = scores >= c
        if pcls is not None:
            pcls = np.asarray(pcls).reshape(-1)
            if pcls.shape[0] != boxes.shape[0]:
                raise InvalidInputError(f"predictions[{i}]: {boxes.shape[0]} boxes but {pcls.shape[0]} class ids")
            pcls = pcls[keep]
        matches.append(match_image(boxes[keep], scores[keep], gboxes, pred_class_ids=pcls, gt_class_ids=gcls,
                                   iou_threshold=iou_threshold, rule=rule))
    tp = int(sum(int(m.tp.sum()) for m in matches))
    n_pred = int(sum(len(m) for m in matches))
    n_gt = int(sum(len(m.gt_class_ids) for m in matches))
    ious = np.concatenate([m.iou[m.tp] for m in matches]) if matches else np.zeros(0)
    classes = np.unique(np.concatenate([m.gt_class_ids for m in matches])) if matches else np.zeros(0, np.int64)
    ap_per_class = {int(k): average_precision(*precision_recall_curve(matches, class_id=int(k))[:2])
                    for k in classes}
    return DetectionMetrics(
        precision=tp / n_pred if n_pred else 0.0,
        recall=tp / n_gt if n_gt else float("nan"),
        ap=float(np.mean(list(ap_per_class.values()))) if ap_per_class else float("nan"),
        mean_iou=float(ious.mean()) if ious.size else float("nan"),
        tp=tp, fp=n_pred - tp, n_gt=n_gt, n_pred=n_pred, conf=c, iou_threshold=float(iou_threshold), rule=rule,
        ap_per_class=ap_per_class)


__all__ = ["DetectionMetrics", "ImageMatches", "average_precision", "evaluate", "match_image",
           "precision_recall_curve"]
