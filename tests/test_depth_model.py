"""DepthModel on real onnxruntime sessions of small models built here: preprocessing, colour order,
layouts, every output encoding, and clear errors for what does not fit."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from _onnx_models import expected_linear_depth, linear_depth_model

import fastobstacle as fo
from fastobstacle.depth.model import decode
from fastobstacle.images import tag

W3 = (0.2, 0.3, 0.5)


@pytest.fixture
def rgb():
    rng = np.random.default_rng(0)
    return rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)


def _pre(img_rgb_u8, mean=(0, 0, 0), std=(1, 1, 1)):
    x = (img_rgb_u8.astype(np.float32) / 255 - np.asarray(mean, np.float32)) / np.asarray(std, np.float32)
    return x.transpose(2, 0, 1)


@pytest.mark.parametrize("layout", ["nchw", "nhwc"])
def test_metric_output_equals_the_network_computed_by_hand(tmp_path, rgb, layout):
    p = tmp_path / "m.onnx"
    linear_depth_model(p, weights=W3, bias=0.5, layout=layout)
    m = fo.DepthModel.from_onnx(p, output="metric", depth_scale=2.0)
    assert m.input_size == (48, 64) and m.layout == layout
    res = m.predict(rgb, color="rgb")
    assert res.metric and res.depth.dtype == np.float32 and res.depth.shape == (24, 32)
    np.testing.assert_allclose(res.depth, 2.0 * expected_linear_depth(_pre(rgb), W3, 0.5), rtol=1e-5)
    assert set(res.timings_ms) == {"preprocess", "inference", "postprocess", "total"}


def test_mean_std_are_applied_in_the_networks_channel_order(tmp_path, rgb):
    p = tmp_path / "m.onnx"
    linear_depth_model(p, weights=W3, bias=5.0)
    mean, std = (0.485, 0.456, 0.406), (0.229, 0.224, 0.225)
    m = fo.DepthModel.from_onnx(p, mean=mean, std=std)
    np.testing.assert_allclose(m.predict(rgb, color="rgb").depth, expected_linear_depth(_pre(rgb, mean, std), W3, 5.0), rtol=1e-5)


def test_bgr_input_is_converted_for_an_rgb_model(tmp_path, rgb):
    p = tmp_path / "m.onnx"
    linear_depth_model(p, weights=(1.0, 0.0, 0.0), bias=0.1)  # reads the red channel only
    m = fo.DepthModel.from_onnx(p, color="rgb")
    bgr = np.ascontiguousarray(rgb[..., ::-1])
    a = m.predict(rgb, color="rgb").depth
    np.testing.assert_array_equal(m.predict(bgr, color="bgr").depth, a)
    np.testing.assert_array_equal(m.predict(tag(bgr, "bgr")).depth, a)
    # The mix-up the reference made (BGR fed as RGB) changes the answer: the red channel is really blue.
    assert not np.allclose(m.predict(bgr, color="rgb").depth, a)
    # A model trained on BGR, given RGB, converts the other way.
    mb = fo.DepthModel.from_onnx(p, color="bgr")
    np.testing.assert_allclose(mb.predict(rgb, color="rgb").depth, expected_linear_depth(_pre(bgr), (1, 0, 0), 0.1), rtol=1e-5)


def test_frames_are_resized_to_the_input_size(tmp_path):
    p = tmp_path / "m.onnx"
    linear_depth_model(p, weights=W3, bias=0.5, size=(48, 64))
    m = fo.DepthModel.from_onnx(p)
    big = np.random.default_rng(1).integers(0, 256, (480, 640, 3), dtype=np.uint8)
    want = expected_linear_depth(_pre(cv2.resize(big, (64, 48), interpolation=cv2.INTER_AREA)), W3, 0.5)
    np.testing.assert_allclose(m.predict(big, color="rgb").depth, want, rtol=1e-5)


def test_dynamic_model_needs_and_uses_input_size(tmp_path, rgb):
    p = tmp_path / "dyn.onnx"
    linear_depth_model(p, weights=W3, bias=0.5, dynamic=True)
    with pytest.raises(ValueError, match="input_size"):
        fo.DepthModel.from_onnx(p)
    m = fo.DepthModel.from_onnx(p, input_size=(96, 128))
    assert m.predict(rgb, color="rgb").depth.shape == (48, 64)


@pytest.mark.parametrize("encoding", ["densedepth", "inverse", "relative_inverse"])
def test_encodings_decode_as_documented(tmp_path, rgb, encoding):
    p = tmp_path / "m.onnx"
    linear_depth_model(p, weights=(20.0, 30.0, 40.0), bias=15.0)  # outputs within DenseDepth's 10..1000 range
    y = expected_linear_depth(_pre(rgb), (20.0, 30.0, 40.0), 15.0)
    res = fo.DepthModel.from_onnx(p, output=encoding).predict(rgb, color="rgb")
    if encoding == "densedepth":
        want = np.clip(1000 / y, 10, 1000) / 100
    elif encoding == "inverse":
        want = 1 / y
    else:
        yn = (y - y.min()) / (y.max() - y.min())
        want = 1 / (yn + 0.05)
    np.testing.assert_allclose(res.depth, want, rtol=1e-4)
    assert res.metric == (encoding != "relative_inverse")
    # Larger output = nearer for every inverse encoding: the largest y is the smallest depth.
    assert np.argmax(y) == np.argmin(res.depth)


def test_decode_densedepth_reference_values():
    np.testing.assert_allclose(decode(np.array([100.0, 1000.0, 1.0, 10.0]), "densedepth"), [0.1, 0.1, 10.0, 1.0])


def test_model_with_two_outputs_needs_output_name(tmp_path, rgb):
    p = tmp_path / "two.onnx"
    linear_depth_model(p, extra_output=True)
    with pytest.raises(ValueError, match="output_name.*depth.*features"):
        fo.DepthModel.from_onnx(p)
    assert fo.DepthModel.from_onnx(p, output_name="depth").predict(rgb, color="rgb").depth.shape == (24, 32)
    with pytest.raises(ValueError, match="output_name"):
        fo.DepthModel.from_onnx(p, output_name="nope")


def test_model_whose_input_is_not_rgb_is_refused(tmp_path):
    p = tmp_path / "gray.onnx"
    linear_depth_model(p, weights=(1.0,), in_channels=1)
    with pytest.raises(ValueError, match="3-channel"):
        fo.DepthModel.from_onnx(p)


def test_outputs_that_do_not_fit_a_positive_encoding_are_caught(tmp_path, rgb):
    p = tmp_path / "neg.onnx"
    linear_depth_model(p, weights=(1.0, 1.0, 1.0), bias=-2.0)  # mostly negative: a relative model, say
    m = fo.DepthModel.from_onnx(p, output="metric")
    with pytest.raises(ValueError, match="positive"):
        m.predict(rgb, color="rgb")
    assert fo.DepthModel.from_onnx(p, output="relative_inverse").predict(rgb, color="rgb").depth.min() > 0


@pytest.mark.parametrize("bad,exc,match", [
    (np.zeros((48, 64), np.uint8), ValueError, "grayscale"),
    (np.zeros((48, 64, 1), np.uint8), ValueError, "grayscale"),
    (np.zeros((48, 64, 4), np.uint8), ValueError, "4 channels"),
    (np.zeros((48, 64, 3), np.int64), TypeError, "dtype int64"),
    (np.full((48, 64, 3), 200.0, np.float32), ValueError, r"\[0, 1\]"),
    (np.zeros((0, 64, 3), np.uint8), ValueError, "empty"),
    ("frame.png", TypeError, "NumPy array"),
])
def test_bad_images(tmp_path, bad, exc, match):
    p = tmp_path / "m.onnx"
    linear_depth_model(p)
    with pytest.raises(exc, match=match):
        fo.DepthModel.from_onnx(p).predict(bad, color="rgb")


def test_colour_order_must_be_said_and_must_agree_with_a_tag(tmp_path, rgb):
    p = tmp_path / "m.onnx"
    linear_depth_model(p)
    m = fo.DepthModel.from_onnx(p)
    with pytest.raises(TypeError, match="color"):
        m.predict(rgb)
    with pytest.raises(ValueError, match="tagged 'bgr'"):
        m.predict(tag(rgb, "bgr"), color="rgb")
    with pytest.raises(ValueError, match="color"):
        m.predict(rgb, color="hsv")


def test_bad_model_arguments(tmp_path):
    p = tmp_path / "m.onnx"
    linear_depth_model(p)
    with pytest.raises(ValueError, match="output"):
        fo.DepthModel.from_onnx(p, output="disparity")
    with pytest.raises(ValueError, match="input_size: the model takes 48×64"):
        fo.DepthModel.from_onnx(p, input_size=(96, 128))
    with pytest.raises(ValueError, match="no model file"):
        fo.DepthModel.from_onnx(tmp_path / "missing.onnx")
    (tmp_path / "junk.onnx").write_bytes(b"not a model")
    with pytest.raises(ValueError, match="not a loadable ONNX model"):
        fo.DepthModel.from_onnx(tmp_path / "junk.onnx")
    with pytest.raises(ValueError, match="std"):
        fo.DepthModel.from_onnx(p, std=(1, 0, 1))
