"""Bad input to the converter and the detector: clear TypeError / InvalidInputError saying what was found and
what was expected."""

from __future__ import annotations

import numpy as np
import pytest

import fastobstacle as fo
from fastobstacle.detection import darknet

from _darknet_ref import SMALL, SMALL_FLOATS, write_weights_file
from _onnx_models import constant_model


def write(tmp_path, cfg: str, n_floats: int | None = SMALL_FLOATS, name: str = "m"):
    (tmp_path / f"{name}.cfg").write_text(cfg)
    if n_floats is not None:
        write_weights_file(tmp_path / f"{name}.weights", [np.zeros(n_floats, np.float32)])
    return tmp_path / f"{name}.cfg", tmp_path / f"{name}.weights"


def test_small_model_converts(tmp_path):
    cfg, w = write(tmp_path, SMALL)
    net = darknet.to_onnx(cfg, w, tmp_path / "m.onnx")
    assert net.n_weights == SMALL_FLOATS and (tmp_path / "m.onnx").stat().st_size > 0


# ------------------------------------------------------------------------------------------------- weights


@pytest.mark.parametrize("delta", [-1, 1, -SMALL_FLOATS])
def test_weights_of_the_wrong_size(tmp_path, delta):
    cfg, w = write(tmp_path, SMALL, SMALL_FLOATS + delta)
    with pytest.raises(fo.InvalidInputError, match=rf"weights: .* expected {SMALL_FLOATS} float32 parameters "
                                                   rf"after the 20-byte header .* found {SMALL_FLOATS + delta} float32"):
        darknet.to_onnx(cfg, w, tmp_path / "m.onnx")
    assert not (tmp_path / "m.onnx").exists()


def test_weights_with_stray_bytes(tmp_path):
    cfg, w = write(tmp_path, SMALL)
    w.write_bytes(w.read_bytes() + b"\0\0")
    with pytest.raises(fo.InvalidInputError, match=rf"found {SMALL_FLOATS} float32 values and 2 stray bytes"):
        darknet.to_onnx(cfg, w, tmp_path / "m.onnx")


def test_truncated_header_and_missing_files(tmp_path):
    cfg, w = write(tmp_path, SMALL)
    w.write_bytes(b"\0" * 8)
    with pytest.raises(fo.InvalidInputError, match="too short for a Darknet header"):
        darknet.to_onnx(cfg, w, tmp_path / "m.onnx")
    with pytest.raises(OSError, match="weights: cannot read"):
        darknet.to_onnx(cfg, tmp_path / "nope.weights", tmp_path / "m.onnx")
    with pytest.raises(OSError, match="cfg: cannot read"):
        darknet.to_onnx(tmp_path / "nope.cfg", w, tmp_path / "m.onnx")


def test_wrong_number_of_names(tmp_path):
    cfg, w = write(tmp_path, SMALL)
    with pytest.raises(fo.InvalidInputError, match="names: the cfg has 1 classes, got 2 names"):
        darknet.to_onnx(cfg, w, tmp_path / "m.onnx", names=["a", "b"])


# ------------------------------------------------------------------------------------------------------ cfg


@pytest.mark.parametrize("section,match", [
    ("[reorg]\nstride=2", r"layer 2 \[reorg\] \(line \d+\) is not supported; supported layers: convolutional"),
    ("[region]\nclasses=1", r"layer 2 \[region\] .* is not supported"),
    ("[avgpool]", r"layer 2 \[avgpool\] .* is not supported"),
    ("[convolutional]\nfilters=4\nactivation=gelu", r"layer 2 \[convolutional\] .*activation 'gelu' is not supported"),
    ("[convolutional]\nfilters=4\ndilation=2", r"layer 2 \[convolutional\] .*dilation"),
    ("[shortcut]\nfrom=-2", r"layer 2 \[shortcut\] .*adds layer 0 of shape \(4, 32, 32\) to layer 1 of shape \(4, 16, 16\)"),
    ("[shortcut]\nfrom=-1\nweights_type=per_channel", r"weighted shortcuts"),
    ("[route]\nlayers=5", r"layer 2 \[route\] .*refers to layer 5 \(= 5\), which is not an earlier layer"),
    ("[route]\nlayers=-1,0", r"routed layers \[1, 0\] have different sizes"),
    ("[upsample]\nstride=-2", r"stride must be ≥ 1"),
])
def test_unsupported_or_inconsistent_layers(tmp_path, section, match):
    cfg = SMALL.replace("[maxpool]\nsize=2\nstride=2\n", "[maxpool]\nsize=2\nstride=2\n\n" + section + "\n")
    cfg_path, _ = write(tmp_path, cfg, None)
    with pytest.raises(fo.InvalidInputError, match=match):
        darknet.parse_network(cfg_path)


def test_yolo_channel_mismatch_and_missing_head(tmp_path):
    with pytest.raises(fo.InvalidInputError, match=r"\[yolo\] .*expects 3 × \(5 \+ 2\) = 21 input channels, "
                                                   r"the previous layer gives 18"):
        darknet.parse_network(SMALL.replace("classes=1", "classes=2"), text=True)
    with pytest.raises(fo.InvalidInputError, match=r"mask \[0, 1, 5\] must index the 3 anchors"):
        darknet.parse_network(SMALL.replace("mask=0,1,2", "mask=0,1,5"), text=True)
    with pytest.raises(fo.InvalidInputError, match="no \\[yolo\\] layer"):
        darknet.parse_network(SMALL.split("[yolo]")[0], text=True)
    with pytest.raises(fo.InvalidInputError, match=r"layer 4 \[convolutional\].*output of layer 3 \[yolo\]"):
        darknet.parse_network(SMALL + "\n[convolutional]\nfilters=2\n", text=True)


def test_malformed_cfg_text():
    with pytest.raises(fo.InvalidInputError, match=r"the first section must be \[net\], got \[convolutional\]"):
        darknet.parse_network("[convolutional]\nfilters=1\n", text=True)
    with pytest.raises(fo.InvalidInputError, match=r"line 2: expected key=value, got 'width'"):
        darknet.parse_network("[net]\nwidth\n", text=True)
    with pytest.raises(fo.InvalidInputError, match=r"\[net\] needs channels ≥ 1, got 0"):
        darknet.parse_network(SMALL.replace("channels=3", "channels=0"), text=True)
    with pytest.raises(fo.InvalidInputError, match=r"option filters='four' is not an integer"):
        darknet.parse_network(SMALL.replace("filters=4", "filters=four"), text=True)
    with pytest.raises(fo.InvalidInputError, match="has no sections"):
        darknet.parse_network("# nothing\n", text=True)


# ------------------------------------------------------------------------------------------------- detector


@pytest.fixture(scope="module")
def rgb_and_rgbd():
    out = np.zeros((1, 1, 7), np.float32)
    return (fo.Detector.from_onnx(constant_model(out, channels=3), output="darknet"),
            fo.Detector.from_onnx(constant_model(out, channels=4), output="darknet"))


def test_channel_mismatch_between_model_and_image(rgb_and_rgbd):
    rgb, rgbd = rgb_and_rgbd
    with pytest.raises(fo.InvalidInputError, match=r"image: the model takes 4 channels \(RGB \+ depth\), so "
                                                   r"expected shape \(H, W, 4\); got 3 channels \(shape \(20, 30, 3\)\)"):
        rgbd.detect(np.zeros((20, 30, 3), np.uint8), color="rgb")
    with pytest.raises(fo.InvalidInputError, match=r"the model takes 3 channels \(colour\), so expected shape "
                                                   r"\(H, W, 3\); got 4 channels"):
        rgb.detect(np.zeros((20, 30, 4), np.uint8), color="rgb")
    with pytest.raises(fo.InvalidInputError, match=r"expected shape \(H, W, 3\); got a 2-D array"):
        rgb.detect(np.zeros((20, 30), np.uint8), color="rgb")


@pytest.mark.parametrize("dtype", [np.int16, np.uint16, np.bool_, np.float16, np.int64])
def test_image_dtypes(rgb_and_rgbd, dtype):
    with pytest.raises(TypeError, match=f"image: dtype {np.dtype(dtype)} is not supported; expected uint8"):
        rgb_and_rgbd[0].detect(np.zeros((8, 8, 3), dtype), color="rgb")


def test_other_image_errors(rgb_and_rgbd):
    rgb = rgb_and_rgbd[0]
    with pytest.raises(TypeError, match="image: expected a NumPy array .* got list"):
        rgb.detect([[[0, 0, 0]]], color="rgb")
    with pytest.raises(fo.InvalidInputError, match="image: is empty"):
        rgb.detect(np.zeros((0, 8, 3), np.uint8), color="rgb")
    bad = np.zeros((8, 8, 3), np.float32)
    bad[1, 2, 0] = np.nan
    with pytest.raises(fo.InvalidInputError, match="image: contains NaN"):
        rgb.detect(bad, color="rgb")
    for color in ("rgbd", "BRG", None, 3):
        with pytest.raises(fo.InvalidInputError, match="color: expected 'rgb' or 'bgr'"):
            rgb.detect(np.zeros((8, 8, 3), np.uint8), color=color)
    with pytest.raises(TypeError, match="color"):
        rgb.detect(np.zeros((8, 8, 3), np.uint8))  # the colour order is never guessed


def test_from_onnx_checks_against_the_model(tmp_path):
    model = constant_model(np.zeros((1, 1, 7), np.float32), channels=3, size=(64, 48))
    with pytest.raises(fo.InvalidInputError, match="channels: the model takes 3 input channels, got channels=4"):
        fo.Detector.from_onnx(model, output="darknet", channels=4)
    with pytest.raises(fo.InvalidInputError, match=r"input_size: the model's input width is 48, got 64 "
                                                   r"\(input_size is \(height, width\)\)"):
        fo.Detector.from_onnx(model, output="darknet", input_size=64)
    with pytest.raises(fo.InvalidInputError, match="output: the model does not record its output layout"):
        fo.Detector.from_onnx(model)
    with pytest.raises(fo.InvalidInputError, match="output: expected one of darknet, ultralytics, end2end"):
        fo.Detector.from_onnx(model, output="yolov5")
    with pytest.raises(FileNotFoundError, match="path: no ONNX model at"):
        fo.Detector.from_onnx(tmp_path / "missing.onnx", output="darknet")
    dyn = constant_model(np.zeros((1, 1, 7), np.float32), dynamic=True)
    with pytest.raises(fo.InvalidInputError, match="channels: the model's channel count is not fixed"):
        fo.Detector.from_onnx(dyn, output="darknet")
    with pytest.raises(fo.InvalidInputError, match="input_size: the model's input size is not fixed"):
        fo.Detector.from_onnx(dyn, output="darknet", channels=3)
    assert fo.Detector.from_onnx(dyn, output="darknet", channels=4, input_size=(32, 64)).config.input_size == (32, 64)


@pytest.mark.parametrize("kw,match", [
    (dict(conf=1.5), "conf: must be in"), (dict(iou=-0.1), "iou: must be in"), (dict(conf="0.3"), "conf"),
    (dict(letterbox="yes"), "letterbox"), (dict(max_det=0), "max_det"), (dict(pad_value=300), "pad_value"),
    (dict(class_names="drone"), "class_names"), (dict(threads=0), "threads"),
])
def test_config_values(kw, match):
    with pytest.raises((TypeError, ValueError), match=match):
        fo.Detector.from_onnx(constant_model(np.zeros((1, 1, 7), np.float32)), output="darknet", **kw)


@pytest.mark.parametrize("output,shape", [("darknet", (1, 5, 5)), ("ultralytics", (1, 4, 10)),
                                          ("end2end", (1, 10, 7))])
def test_model_output_not_of_the_declared_layout(output, shape):
    det = fo.Detector.from_onnx(constant_model(np.zeros(shape, np.float32)), output=output)
    with pytest.raises(fo.InvalidInputError, match=rf"output: an? '{output}' model must give .* this one gives "
                                                   rf"\({shape[0]}, {shape[1]}, {shape[2]}\)"):
        det.detect(np.zeros((64, 64, 3), np.uint8), color="rgb")


def test_class_names_count_must_match_the_model():
    det = fo.Detector.from_onnx(constant_model(np.zeros((1, 3, 7), np.float32)), output="darknet",
                                class_names=["a", "b", "c"])
    with pytest.raises(fo.InvalidInputError, match="class_names: the model scores 2 classes, 3 names were given"):
        det.detect(np.zeros((64, 64, 3), np.uint8), color="rgb")


def test_plot_needs_an_image_of_the_detections_size(rgb_and_rgbd):
    d = rgb_and_rgbd[0].detect(np.zeros((20, 30, 3), np.uint8), color="rgb")
    with pytest.raises(fo.InvalidInputError, match=r"image: the detections are for a \(20, 30\) image, got \(10, 30\)"):
        d.plot(np.zeros((10, 30, 3), np.uint8))
    with pytest.raises(fo.InvalidInputError, match="carry no image"):
        fo.Detections(xyxy=np.zeros((0, 4)), scores=np.zeros(0), class_ids=np.zeros(0, int),
                      class_names=np.array([], str), image_shape=(20, 30)).plot()
