"""fastobstacle.Detector: letterbox / resize geometry, colour order, the three output layouts, per-class NMS,
and boxes mapped back to the original image; checked on hand-built models with known outputs."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

import fastobstacle as fo
from fastobstacle.geometry.boxes import box_iou, nms
from fastobstacle.viz.panels import class_colour

from _onnx_models import constant_model


def darknet_rows(rows: list[list[float]]) -> np.ndarray:
    return np.asarray(rows, np.float32)[None]


# --------------------------------------------------------------------------------------------- preprocess


def test_letterbox_geometry_and_padding():
    det = fo.Detector.from_onnx(constant_model(np.zeros((1, 1, 7), np.float32)), output="darknet")
    assert det.config.input_size == (64, 64) and det.config.letterbox
    img = np.random.default_rng(0).integers(0, 256, (100, 200, 3), dtype=np.uint8)  # h 100, w 200
    x, geo = det.preprocess(img, color="rgb")
    assert x.shape == (1, 3, 64, 64) and x.dtype == np.float32
    # scale 0.32: the image becomes 64 × 32 and sits 16 rows down, grey 114 above and below.
    assert (geo.scale_x, geo.scale_y, geo.left, geo.top) == (0.32, 0.32, 0, 16)
    np.testing.assert_array_equal(x[0, :, :16], np.float32(114) * np.float32(1 / 255))
    np.testing.assert_array_equal(x[0, :, 48:], np.float32(114) * np.float32(1 / 255))
    inner = cv2.resize(img, (64, 32), interpolation=cv2.INTER_LINEAR).astype(np.float32) * np.float32(1 / 255)
    np.testing.assert_array_equal(x[0, :, 16:48].transpose(1, 2, 0), inner)


def test_plain_resize_and_colour_order():
    det = fo.Detector.from_onnx(constant_model(np.zeros((1, 1, 7), np.float32), size=(32, 48)), output="darknet",
                                letterbox=False)
    img = np.random.default_rng(1).integers(0, 256, (90, 70, 3), dtype=np.uint8)
    x_rgb, geo = det.preprocess(img, color="rgb")
    x_bgr, _ = det.preprocess(img, color="bgr")
    assert (geo.scale_x, geo.scale_y, geo.left, geo.top) == (48 / 70, 32 / 90, 0, 0)
    ref = cv2.resize(img, (48, 32), interpolation=cv2.INTER_LINEAR).transpose(2, 0, 1).astype(np.float32) / 255
    np.testing.assert_allclose(x_rgb[0], ref, atol=1e-7)
    np.testing.assert_array_equal(x_bgr[0], x_rgb[0, ::-1])  # BGR input: channels reversed for the model


def test_four_channels_depth_passes_as_is():
    det = fo.Detector.from_onnx(constant_model(np.zeros((1, 1, 7), np.float32), channels=4, size=(16, 16)),
                                output="darknet", letterbox=False)
    img = np.random.default_rng(2).random((16, 16, 4)).astype(np.float32)
    x, _ = det.preprocess(img, color="bgr")
    np.testing.assert_array_equal(x[0, :3], img[:, :, 2::-1].transpose(2, 0, 1))  # B, G, R → R, G, B
    np.testing.assert_array_equal(x[0, 3], img[:, :, 3])  # floats are not rescaled; depth is not reordered


# ------------------------------------------------------------------------------------ outputs and geometry


def test_darknet_output_letterboxed_back_to_image_pixels():
    # Input 64 × 64, image 100 × 200: input = image · 0.32 + (0, 16).
    rows = darknet_rows([
        [32, 32, 32, 16, 0.9, 0.1, 0.8],   # class 1, score 0.72 → image box (50, 25, 150, 75)
        [33, 32, 32, 16, 0.9, 0.1, 0.7],   # same class, IoU ~0.94 with the first: suppressed
        [33, 32, 32, 16, 0.9, 0.6, 0.1],   # class 0, overlaps but another class: kept (score 0.54)
        [10, 20, 4, 4, 0.2, 0.1, 0.9],     # score 0.18 < 0.25: dropped
    ])
    det = fo.Detector.from_onnx(constant_model(rows), output="darknet", class_names=["drone", "bird"])
    d = det.detect(np.zeros((100, 200, 3), np.uint8), color="rgb")
    assert len(d) == 2
    np.testing.assert_allclose(d.scores, [0.72, 0.54], rtol=1e-6)
    assert d.class_ids.tolist() == [1, 0] and d.class_names.tolist() == ["bird", "drone"]
    np.testing.assert_allclose(d.xyxy[0], [50, 25, 150, 75], atol=1e-4)
    np.testing.assert_allclose(d.xyxy[1], [53.125, 25, 153.125, 75], atol=1e-4)
    assert d.image_shape == (100, 200)
    assert set(d.timings_ms) == {"preprocess", "inference", "postprocess", "total"}
    assert all(v >= 0 for v in d.timings_ms.values())


def test_darknet_multi_label_keeps_every_class_over_conf():
    rows = darknet_rows([[32, 32, 32, 16, 1.0, 0.5, 0.8]])
    one = fo.Detector.from_onnx(constant_model(rows), output="darknet").detect(np.zeros((64, 64, 3), np.uint8), color="rgb")
    both = fo.Detector.from_onnx(constant_model(rows), output="darknet", multi_label=True).detect(
        np.zeros((64, 64, 3), np.uint8), color="rgb")
    assert one.class_ids.tolist() == [1] and both.class_ids.tolist() == [1, 0]
    assert one.class_names.tolist() == ["1"]  # no names anywhere: the id as text


def test_plain_resize_maps_axes_separately():
    rows = darknet_rows([[16, 8, 8, 4, 1, 1]])  # input 32 (h) × 48 (w) → box (12, 6, 20, 10) in input pixels
    det = fo.Detector.from_onnx(constant_model(rows, size=(32, 48)), output="darknet", letterbox=False)
    d = det.detect(np.zeros((64, 240, 3), np.uint8), color="rgb")  # x · 5, y · 2
    np.testing.assert_allclose(d.xyxy, [[60, 12, 100, 20]], atol=1e-4)


def test_ultralytics_layout_is_transposed_and_has_no_objectness():
    rows = np.array([[32, 32, 32, 16, 0.1, 0.8],
                     [33, 32, 32, 16, 0.2, 0.7],
                     [10, 30, 4, 4, 0.3, 0.1]], np.float32)
    out = rows.T[None]  # [1, 4 + nc, N]
    d = fo.Detector.from_onnx(constant_model(out), output="ultralytics").detect(
        np.zeros((100, 200, 3), np.uint8), color="rgb")
    assert d.class_ids.tolist() == [1, 0] and d.scores.tolist() == pytest.approx([0.8, 0.3])
    np.testing.assert_allclose(d.xyxy[0], [50, 25, 150, 75], atol=1e-4)
    np.testing.assert_allclose(d.xyxy[1], [25, 37.5, 37.5, 50], atol=1e-4)


def test_end2end_layout_skips_nms():
    out = np.array([[[16, 24, 48, 40, 0.9, 3], [17, 24, 49, 40, 0.8, 3], [0, 0, 1, 1, 0.1, 2]]], np.float32)
    d = fo.Detector.from_onnx(constant_model(out), output="end2end").detect(
        np.zeros((100, 200, 3), np.uint8), color="rgb")
    assert len(d) == 2 and d.class_ids.tolist() == [3, 3]  # the model's own NMS kept both; we keep them
    np.testing.assert_allclose(d.xyxy[0], [50, 25, 150, 75], atol=1e-4)


def test_boxes_clipped_unless_asked_not_to():
    rows = darknet_rows([[2, 2, 8, 8, 1, 1]])  # (-2, -2, 6, 6) in input pixels
    img = np.zeros((64, 64, 3), np.uint8)
    a = fo.Detector.from_onnx(constant_model(rows), output="darknet").detect(img, color="rgb")
    b = fo.Detector.from_onnx(constant_model(rows), output="darknet", clip=False).detect(img, color="rgb")
    np.testing.assert_allclose(a.xyxy, [[0, 0, 6, 6]])
    np.testing.assert_allclose(b.xyxy, [[-2, -2, 6, 6]])


def test_max_det_and_empty_result():
    rows = darknet_rows([[8 * i + 4, 8, 4, 4, 1, 0.3 + 0.01 * i] for i in range(8)])  # 8 disjoint boxes
    det = fo.Detector.from_onnx(constant_model(rows), output="darknet", max_det=3)
    d = det.detect(np.zeros((64, 64, 3), np.uint8), color="rgb")
    np.testing.assert_allclose(d.scores, [0.37, 0.36, 0.35], rtol=1e-6)
    none = fo.Detector.from_onnx(constant_model(rows), output="darknet", conf=0.9).detect(
        np.zeros((64, 64, 3), np.uint8), color="rgb")
    assert len(none) == 0 and none.xyxy.shape == (0, 4) and none.to_list() == []


def test_detections_indexing_and_json():
    rows = darknet_rows([[8 * i + 4, 8, 4, 4, 1, 0.3 + 0.1 * i] for i in range(3)])
    d = fo.Detector.from_onnx(constant_model(rows), output="darknet").detect(np.zeros((64, 64, 3), np.uint8),
                                                                           color="rgb")
    assert len(d[1:]) == 2 and len(d[d.scores > 0.45]) == 1 and d[0].scores.tolist() == pytest.approx([0.5])
    rec = json.loads(json.dumps(d.to_list()))
    assert rec[0] == {"class": "0", "class_id": 0, "score": pytest.approx(0.5), "box_xyxy": pytest.approx([18, 6, 22, 10])}


def test_metadata_names_from_json_or_ultralytics_dict():
    out = np.array([[[0, 0, 4, 4, 0.9, 1]]], np.float32)
    img = np.zeros((64, 64, 3), np.uint8)
    a = fo.Detector.from_onnx(constant_model(out, metadata={"names": "{0: 'drone', 1: 'bird'}"}), output="end2end")
    b = fo.Detector.from_onnx(constant_model(out, metadata={"names": '["drone", "bird"]',
                                                            "fastobstacle.output": "end2end"}))
    assert a.detect(img, color="rgb").class_names.tolist() == ["bird"]
    assert b.config.output == "end2end" and b.config.class_names == ("drone", "bird")


def test_plot_draws_in_the_images_colour_order():
    rows = darknet_rows([[32, 32, 32, 32, 1, 1]])
    det = fo.Detector.from_onnx(constant_model(rows), output="darknet", class_names=["drone"])
    img = np.zeros((64, 64, 3), np.uint8)
    bgr = det.detect(img, color="bgr").plot()
    rgb = det.detect(img, color="rgb").plot()
    assert bgr.shape == (64, 64, 3) and bgr.dtype == np.uint8 and img.max() == 0  # drawn on a copy
    edge = (40, 16)  # a pixel on the box's left edge, below the label
    assert bgr[edge].any() and bgr[edge].tolist() == rgb[edge][::-1].tolist()
    r, g, b = class_colour(0)
    assert rgb[edge].tolist() == [r, g, b]
    four = fo.Detector.from_onnx(constant_model(rows, channels=4), output="darknet").detect(
        np.zeros((64, 64, 4), np.float32), color="rgb").plot()
    assert four.shape == (64, 64, 3) and four.dtype == np.uint8 and four.any()


# ----------------------------------------------------------------------------------------------------- NMS


def test_box_iou_by_hand():
    a = [[0, 0, 2, 2], [0, 0, 1, 1]]
    b = [[1, 1, 3, 3], [0, 0, 2, 2], [5, 5, 5, 5]]
    np.testing.assert_allclose(box_iou(a, b), [[1 / 7, 1, 0], [0, 0.25, 0]])


def _nms_brute_force(boxes, scores, thr, cls):
    order = sorted(range(len(scores)), key=lambda i: -scores[i])  # sorted() is stable: ties in input order
    keep: list[int] = []
    for i in order:
        if all(cls[j] != cls[i] or box_iou([boxes[i]], [boxes[j]])[0, 0] <= thr for j in keep):
            keep.append(i)
    return keep


@pytest.mark.parametrize("seed", range(40))
def test_nms_equals_the_definition(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(0, 60))
    xy = rng.uniform(0, 100, (n, 2))
    boxes = np.concatenate([xy, xy + rng.uniform(1, 40, (n, 2))], axis=1)
    scores = np.round(rng.random(n), 1)  # rounded: plenty of ties
    cls = rng.integers(0, 3, n)
    thr = float(rng.choice([0.3, 0.45, 0.7]))
    assert nms(boxes, scores, thr, cls).tolist() == _nms_brute_force(boxes, scores, thr, cls)


def test_nms_threshold_is_strict():
    boxes = [[0, 0, 2, 1], [1, 0, 3, 1]]  # IoU exactly 1/3
    assert nms(boxes, [0.9, 0.8], 1 / 3).tolist() == [0, 1]
    assert nms(boxes, [0.9, 0.8], 0.33).tolist() == [0]


def test_views_and_byte_order_give_the_same_input():
    det = fo.Detector.from_onnx(constant_model(np.zeros((1, 1, 7), np.float32), size=(32, 48)), output="darknet")
    img = np.random.default_rng(4).random((50, 80, 3)).astype(np.float32)
    base, _ = det.preprocess(np.ascontiguousarray(img[::-1, ::2]), color="rgb")
    view, _ = det.preprocess(img[::-1, ::2], color="rgb")
    swapped, _ = det.preprocess(img.astype(">f4")[::-1, ::2], color="rgb")
    np.testing.assert_array_equal(view, base)
    np.testing.assert_array_equal(swapped, base)
