"""fastobstacle.detection.metrics on hand-built cases whose every number is worked out in the comments."""

from __future__ import annotations

import numpy as np
import pytest

import fastobstacle as fo
from fastobstacle.detection.metrics import average_precision, evaluate, match_image, precision_recall_curve

A, B = [0, 0, 10, 10], [20, 0, 30, 10]


def test_one_image_by_hand():
    # p1 = A exactly (IoU 1): TP. p2 overlaps A by 90 / 110 but A is taken: FP. p3 covers half of B
    # (IoU 50 / 100 = 0.5, which counts): TP. p4 (score 0.1) is below conf 0.2 and not counted.
    preds = ([A, [1, 0, 11, 10], [20, 0, 30, 5], [50, 50, 60, 60]], [0.9, 0.8, 0.7, 0.1])
    m = evaluate([preds], [np.array([A, B])])
    assert (m.tp, m.fp, m.n_gt, m.n_pred) == (2, 1, 2, 3)
    assert m.precision == pytest.approx(2 / 3) and m.recall == 1.0
    assert m.mean_iou == pytest.approx(0.75)
    # Curve in score order: TP, FP, TP → recall .5 .5 1, precision 1 .5 2/3; envelope 1 then 2/3:
    # AP = 0.5 · 1 + 0.5 · 2/3.
    assert m.ap == pytest.approx(5 / 6) and m.ap_per_class == {0: pytest.approx(5 / 6)}
    # With conf 0 the fourth prediction is a FP at the end of the curve: AP the same, precision 2/4.
    m0 = evaluate([preds], [np.array([A, B])], conf=0.0)
    assert m0.precision == 0.5 and m0.ap == pytest.approx(5 / 6)


def test_matches_of_one_image():
    mt = match_image([[20, 0, 30, 5], A, [1, 0, 11, 10]], [0.7, 0.9, 0.8], [A, B])
    assert mt.order.tolist() == [1, 2, 0] and mt.scores.tolist() == [0.9, 0.8, 0.7]
    assert mt.tp.tolist() == [True, False, True] and mt.gt_index.tolist() == [0, -1, 1]
    np.testing.assert_allclose(mt.iou, [1.0, np.nan, 0.5])
    assert mt.gt_matched.tolist() == [True, True]


def test_two_images_ap_by_hand():
    gt = [np.array([A]), np.array([A, [20, 20, 30, 30]])]
    preds = [([[50, 50, 60, 60], A], [0.9, 0.6]),     # FP 0.9, TP 0.6
             ([A, [70, 70, 80, 80]], [0.8, 0.3])]     # TP 0.8, FP 0.3
    # Across images by score: FP .9, TP .8, TP .6, FP .3; 3 ground truths.
    recall, precision, scores = precision_recall_curve([match_image(*p, g) for p, g in zip(preds, gt)])
    np.testing.assert_allclose(recall, [0, 1 / 3, 2 / 3, 2 / 3])
    np.testing.assert_allclose(precision, [0, 1 / 2, 2 / 3, 1 / 2])
    assert scores.tolist() == [0.9, 0.8, 0.6, 0.3]
    # Envelope 2/3 up to recall 2/3, then nothing: AP = 2/3 · 2/3 = 4/9.
    m = evaluate(preds, gt)
    assert m.ap == pytest.approx(4 / 9) and m.precision == 0.5 and m.recall == pytest.approx(2 / 3)
    m5 = evaluate(preds, gt, conf=0.5)
    assert m5.ap == pytest.approx(4 / 9) and m5.precision == pytest.approx(2 / 3) and m5.n_pred == 3


def test_greedy_in_score_order_not_best_iou():
    # The better-scored but worse-fitting box takes the object; the perfect one after it is a FP.
    m = evaluate([([[0, 0, 10, 6], A], [0.9, 0.8])], [np.array([A])])
    assert (m.tp, m.fp) == (1, 1) and m.mean_iou == pytest.approx(0.6)


def test_voc_and_coco_rules_differ_on_a_duplicate_near_two_objects():
    gt = np.array([A, [0, 0, 10, 9]])  # two objects overlapping by 0.9
    preds = ([A, A], [0.9, 0.8])  # the duplicate's best ground truth (A) is taken; the second fits by 0.9
    voc = evaluate([preds], [gt], rule="voc")
    coco = evaluate([preds], [gt], rule="coco")
    assert (voc.tp, voc.fp, voc.recall) == (1, 1, 0.5)
    assert (coco.tp, coco.fp, coco.recall) == (2, 0, 1.0) and coco.mean_iou == pytest.approx(0.95)


def test_iou_threshold_is_inclusive_and_adjustable():
    half = ([[20, 0, 30, 5]], [0.9])
    assert evaluate([half], [np.array([B])], iou_threshold=0.5).tp == 1
    assert evaluate([half], [np.array([B])], iou_threshold=0.51).tp == 0


def test_classes_are_matched_separately():
    preds = ([A, B], [0.9, 0.8], [1, 0])  # class 1 on the class-0 object: FP; class 0 on B: TP
    gt = (np.array([A, B]), np.array([0, 0]))
    m = evaluate([preds], [gt])
    assert (m.tp, m.fp, m.n_gt) == (1, 1, 2)
    # Class 0: one prediction, TP, recall 1/2 → AP 0.5. Class 1 has no ground truth: no AP of its own.
    assert m.ap_per_class == {0: 0.5} and m.ap == 0.5


def test_two_classes_mean_ap():
    gt = (np.array([A, B]), np.array([0, 1]))
    preds = ([A, [50, 0, 60, 10], B], [0.9, 0.8, 0.7], [0, 1, 1])  # class 1: FP then TP → AP 0.5
    m = evaluate([preds], [gt])
    assert m.ap_per_class == {0: 1.0, 1: 0.5} and m.ap == 0.75


def test_accepts_detections():
    d = fo.Detections(xyxy=np.array([A], np.float32), scores=np.array([0.5], np.float32),
                      class_ids=np.array([0]), class_names=np.array(["drone"]), image_shape=(40, 40))
    m = evaluate([d], [np.array([A])])
    assert (m.tp, m.ap, m.precision, m.recall, m.mean_iou) == (1, 1.0, 1.0, 1.0, 1.0)


def test_edge_cases():
    nothing = evaluate([(np.zeros((0, 4)), [])], [np.array([A])])
    assert (nothing.precision, nothing.recall, nothing.ap) == (0.0, 0.0, 0.0) and np.isnan(nothing.mean_iou)
    no_truth = evaluate([([A], [0.9])], [np.zeros((0, 4))])
    assert no_truth.fp == 1 and np.isnan(no_truth.recall) and np.isnan(no_truth.ap)
    assert evaluate([], []).n_gt == 0
    assert average_precision([], []) == 0.0
    assert average_precision([1 / 3, 2 / 3, 1], [1, 1, 1]) == pytest.approx(1.0)
    # A rising precision is lifted by the envelope: recall .5 at precision .5, then 1 at 2/3 → 2/3 overall.
    assert average_precision([0.5, 1.0], [0.5, 2 / 3]) == pytest.approx(2 / 3)


@pytest.mark.parametrize("call,match", [
    (lambda: evaluate([([A], [0.9])], []), "one entry per image"),
    (lambda: evaluate([([A], [0.9, 0.8])], [np.array([A])]), r"1 boxes but 2 scores"),
    (lambda: evaluate(["boxes"], [np.array([A])]), r"predictions\[0\]: expected Detections"),
    (lambda: evaluate([([A], [0.9])], [np.array([[0, 0, 1]])]), r"gt_boxes: expected shape \(N, 4\)"),
    (lambda: evaluate([([A], [0.9])], [np.array([A])], rule="best"), "rule: expected 'voc' or 'coco'"),
    (lambda: evaluate([([A], [0.9])], [np.array([A])], iou_threshold=0), "iou_threshold: must be in"),
    (lambda: evaluate([([A], [0.9], [0.5])], [np.array([A])]), "pred_class_ids: expected 1 integer class ids"),
    (lambda: match_image([[0, 0, np.nan, 1]], [0.9], [A]), "pred_boxes: row 0 is not finite"),
    (lambda: average_precision([0.5], [1, 1]), "need equal lengths"),
])
def test_bad_input(call, match):
    with pytest.raises((TypeError, ValueError), match=match):
        call()
