"""Darknet → ONNX: the real COCO YOLOv3-tiny against OpenCV 4.14's own Darknet reader, and a 4-channel,
5-head network (the thesis's shape of model, SPEC §5) with random weights against a NumPy forward pass."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import onnxruntime as ort
import pytest

import fastobstacle as fo
from fastobstacle.detection import darknet
from fastobstacle.geometry.boxes import box_iou

from _darknet_ref import cfg_sections, forward, random_params, write_weights_file

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
TINY = DATA / "yolov3-tiny"
needs_data = pytest.mark.skipif(not (TINY / "yolov3-tiny.weights").is_file(),
                                reason=f"reference data not found at {DATA} (../shared/data from the repository)")


def session(path_or_bytes) -> ort.InferenceSession:
    return ort.InferenceSession(path_or_bytes, providers=["CPUExecutionProvider"])


def darknet_blob(path: Path) -> np.ndarray:
    """OpenCV's blobFromImage(img, 1/255, (416, 416), swapRB=True, crop=False), written out."""
    img = cv2.imread(str(path))
    x = cv2.resize(img, (416, 416), interpolation=cv2.INTER_LINEAR)[:, :, ::-1].astype(np.float32) / 255
    return np.ascontiguousarray(x.transpose(2, 0, 1)[None])


@pytest.fixture(scope="module")
def tiny_onnx(tmp_path_factory) -> Path:
    if not (TINY / "yolov3-tiny.weights").is_file():
        pytest.skip(f"reference data not found at {DATA} (../shared/data from the repository)")
    out = tmp_path_factory.mktemp("tiny") / "yolov3-tiny.onnx"
    darknet.to_onnx(TINY / "yolov3-tiny.cfg", TINY / "yolov3-tiny.weights", out, names=TINY / "coco.names")
    return out


# ------------------------------------------------------------------------------------- real weights, OpenCV


@needs_data
def test_tiny_cfg_and_weights_parse():
    net = darknet.parse_network(TINY / "yolov3-tiny.cfg")
    assert (net.width, net.height, net.channels) == (416, 416, 3)
    assert len(net.layers) == 24 and [h.index for h in net.heads] == [16, 23]
    assert [h.out_shape for h in net.heads] == [(255, 13, 13), (255, 26, 26)]
    assert net.layers[11].type == "maxpool" and net.layers[11].params["pads"] == (0, 1)  # size 2, stride 1
    assert net.layers[11].out_shape == (512, 13, 13)
    assert net.n_rows == 2535 and net.num_classes == 80
    w = darknet.read_weights(TINY / "yolov3-tiny.weights", net)
    assert w.version == (0, 2, 0)
    assert 20 + 4 * net.n_weights == (TINY / "yolov3-tiny.weights").stat().st_size
    assert len(w.layers) == 13 and w.layers[0].weights.shape == (16, 3, 3, 3)


@needs_data
def test_tiny_raw_outputs_match_opencv(tiny_onnx):
    ref = np.load(TINY / "reference_raw_outputs.npz")
    sess = session(str(tiny_onnx))
    assert [i.shape for i in sess.get_inputs()] == [["batch", 3, 416, 416]]
    worst = 0.0
    for name in ref.files:
        ours = sess.run(None, {"images": darknet_blob(DATA / "photos" / f"{name}.jpg")})[0]
        assert ours.shape == (1, 2535, 85)
        # Ours: input pixels and un-multiplied class probabilities; OpenCV's: fractions, obj·cls, 0 below 0.2.
        opencv_like = darknet.to_opencv_layout(ours[0], (416, 416))
        np.testing.assert_allclose(opencv_like, ref[name], rtol=0, atol=1e-4, err_msg=name)
        worst = max(worst, float(np.abs(opencv_like - ref[name]).max()))
        # The comparison is not vacuous: the photo has confident rows and boxes of all sizes.
        assert ref[name][:, 4].max() > 0.1 or name == "scream"
    assert worst < 1e-4


@needs_data
def test_tiny_batch_norm_kept_as_nodes_gives_the_same_output(tiny_onnx):
    net = darknet.parse_network(TINY / "yolov3-tiny.cfg")
    w = darknet.read_weights(TINY / "yolov3-tiny.weights", net)
    unfused = darknet.build_onnx(net, w, fuse_bn=False)
    assert sum(n.op_type == "BatchNormalization" for n in unfused.graph.node) == 11
    x = darknet_blob(DATA / "photos" / "dog.jpg")
    a = session(str(tiny_onnx)).run(None, {"images": x})[0]
    b = session(unfused.SerializeToString()).run(None, {"images": x})[0]
    np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-4)


@needs_data
def test_tiny_detections_match_opencv(tiny_onnx):
    ref = json.loads((TINY / "reference_detections.json").read_text())
    assert ref["opencv"] == "4.14.0"
    # The reference's rule: plain resize, best class per row, score ≥ 0.25, per-class NMS at 0.45, unclipped.
    det = fo.Detector.from_onnx(tiny_onnx, letterbox=False, conf=0.25, iou=0.45, clip=False)
    assert det.config.class_names[16] == "dog"  # from the model's metadata
    total = 0
    for name, want in ref["images"].items():
        img = cv2.imread(str(DATA / "photos" / name))
        assert list(img.shape[:2]) == want["size_hw"]
        got = det.detect(img, color="bgr")
        exp = want["detections"]
        assert len(got) == len(exp), name
        for g, e in zip(got.to_list(), exp):
            assert (g["class_id"], g["class"]) == (e["class_id"], e["class"]), name
            assert g["score"] == pytest.approx(e["score"], abs=2e-5), name
            np.testing.assert_allclose(g["box_xyxy"], e["box_xyxy"], atol=0.02, err_msg=name)
        total += len(exp)
    assert total == 21


@needs_data
def test_tiny_detections_clipped_by_default(tiny_onnx):
    ref = json.loads((TINY / "reference_detections.json").read_text())["images"]["giraffe.jpg"]
    img = cv2.imread(str(DATA / "photos" / "giraffe.jpg"))
    got = fo.Detector.from_onnx(tiny_onnx, letterbox=False).detect(img, color="bgr")
    exp = np.array([d["box_xyxy"] for d in ref["detections"]])
    assert exp[:, 1].min() < 0  # OpenCV's giraffe box starts above the image
    np.testing.assert_allclose(got.xyxy, np.clip(exp, 0, [500, 500, 500, 500]), atol=0.02)


# -------------------------------------------------------------------- the thesis's shape: 4 channels, 5 heads

ANCHORS = ",".join(f"{4 + 3 * i},{5 + 4 * i}" for i in range(15))
HEAD = "[convolutional]\nsize=1\nstride=1\npad=1\nfilters=21\nactivation=linear\n\n[yolo]\nmask={mask}\n" \
       f"anchors={ANCHORS}\nclasses=2\nnum=15\n{{extra}}\n"


def conv(filters, size=3, stride=1, act="leaky", bn=1, groups=1):
    return (f"[convolutional]\nbatch_normalize={bn}\nfilters={filters}\nsize={size}\nstride={stride}\npad=1\n"
            f"groups={groups}\nactivation={act}\n\n")


#: Non-square (64 × 96) on purpose, so that a swapped x / y anywhere shows.
RGBD_CFG = (
    "[net]\n# 4 channels: R, G, B, depth\nbatch=1\nwidth=96\nheight=64\nchannels=4\n\n"
    + conv(8)                                              # 0: 8×64×96
    + "[maxpool]\nsize=2\nstride=2\n\n"                    # 1: 8×32×48
    + conv(16)                                             # 2
    + conv(16, 1, groups=2)                                # 3: grouped 1×1
    + "[shortcut]\nfrom=-2\nactivation=linear\n\n"         # 4: 16×32×48
    + "[maxpool]\nsize=2\nstride=2\n\n"                    # 5: 16×16×24
    + conv(32, act="mish")                                 # 6
    + "[maxpool]\nsize=2\nstride=2\n\n"                    # 7: 32×8×12
    + conv(32)                                             # 8
    + "[maxpool]\nsize=2\nstride=1\n\n"                    # 9: stride 1, padded right/bottom
    + conv(64, stride=2)                                   # 10: 64×4×6
    + "[maxpool]\nsize=3\nstride=2\n\n"                    # 11: 64×2×3
    + HEAD.format(mask="12,13,14", extra="")               # 12, 13: head 1
    + "[route]\nlayers=-3\n\n"                             # 14 → 11
    + conv(16, 1)                                          # 15
    + "[upsample]\nstride=2\n\n"                           # 16: 16×4×6
    + "[route]\nlayers=-1,10\n\n"                          # 17: 80×4×6
    + HEAD.format(mask="9,10,11", extra="scale_x_y=1.1")   # 18, 19: head 2
    + "[route]\nlayers=17\ngroups=2\ngroup_id=1\n\n"       # 20: 40×4×6
    + conv(16, 1)                                          # 21
    + "[upsample]\nstride=2\n\n"                           # 22: 16×8×12
    + "[route]\nlayers=-1,8\n\n"                           # 23: 48×8×12
    + HEAD.format(mask="6,7,8", extra="")                  # 24, 25: head 3
    + "[route]\nlayers=-3\n\n"                             # 26 → 23
    + conv(16, 1, act="swish")                             # 27
    + "[upsample]\nstride=2\n\n"                           # 28: 16×16×24
    + "[route]\nlayers=-1,6\n\n"                           # 29: 48×16×24
    + HEAD.format(mask="3,4,5", extra="")                  # 30, 31: head 4
    + "[route]\nlayers=-3\n\n"                             # 32 → 29
    + conv(8, 1, act="relu")                               # 33
    + "[upsample]\nstride=2\n\n"                           # 34: 8×32×48
    + "[route]\nlayers=-1,4\n\n"                           # 35: 24×32×48
    + HEAD.format(mask="0,1,2", extra="")                  # 36, 37: head 5
)
RGBD_ROWS = 3 * (2 * 3 + 4 * 6 + 8 * 12 + 16 * 24 + 32 * 48)


@pytest.fixture(scope="module")
def rgbd_model(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rgbd")
    (tmp / "rgbd.cfg").write_text(RGBD_CFG)
    sections = cfg_sections(RGBD_CFG)
    flat, per_layer = random_params(sections, 4, np.random.default_rng(7))
    write_weights_file(tmp / "rgbd.weights", flat)
    darknet.to_onnx(tmp / "rgbd.cfg", tmp / "rgbd.weights", tmp / "rgbd.onnx", names=["drone", "bird"])
    return tmp, sections, per_layer


def test_rgbd_five_head_network_shapes(rgbd_model):
    tmp, _, _ = rgbd_model
    net = darknet.parse_network(tmp / "rgbd.cfg")
    assert net.channels == 4 and len(net.heads) == 5 and net.n_rows == RGBD_ROWS
    assert [h.out_shape[1:] for h in net.heads] == [(2, 3), (4, 6), (8, 12), (16, 24), (32, 48)]
    assert net.layers[9].out_shape == (32, 8, 12) and net.layers[11].out_shape == (64, 2, 3)
    assert net.layers[20].out_shape == (40, 4, 6)
    sess = session(str(tmp / "rgbd.onnx"))
    assert sess.get_inputs()[0].shape == ["batch", 4, 64, 96]
    assert sess.get_outputs()[0].shape == ["batch", RGBD_ROWS, 7]


@pytest.mark.parametrize("fuse_bn", [True, False])
def test_rgbd_onnx_equals_numpy_forward_pass(rgbd_model, fuse_bn):
    tmp, sections, per_layer = rgbd_model
    rng = np.random.default_rng(11)
    x = rng.random((1, 4, 64, 96), dtype=np.float32)
    want = forward(sections, per_layer, x[0])
    assert want.shape == (RGBD_ROWS, 7)
    if fuse_bn:
        sess = session(str(tmp / "rgbd.onnx"))
    else:
        net = darknet.parse_network(tmp / "rgbd.cfg")
        sess = session(darknet.build_onnx(net, darknet.read_weights(tmp / "rgbd.weights", net),
                                          fuse_bn=False).SerializeToString())
    got = sess.run(None, {"images": x})[0]
    assert got.shape == (1, RGBD_ROWS, 7)
    np.testing.assert_allclose(got[0], want, rtol=2e-4, atol=2e-5)
    # A batch of two gives each image its own rows.
    x2 = np.concatenate([x, x[:, :, ::-1, ::-1].copy()])
    both = sess.run(None, {"images": x2})[0]
    np.testing.assert_allclose(both[0], got[0], rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(both[1], forward(sections, per_layer, x2[1]), rtol=2e-4, atol=2e-5)


def test_rgbd_reference_is_sensitive_to_darknet_details(rgbd_model):
    """The NumPy reference would catch the usual mistakes: zero-padded max pooling, the textbook BN epsilon."""
    tmp, sections, per_layer = rgbd_model
    x = np.random.default_rng(3).random((4, 64, 96), dtype=np.float32)
    base = forward(sections, per_layer, x)
    altered = {i: dict(d) for i, d in per_layer.items()}
    for d in altered.values():
        if "var" in d:  # sqrt(var + eps) written as (sqrt(var) + eps) for the same result
            d["var"] = ((np.sqrt(d["var"].astype(np.float64) + 1e-6) - 1e-6) ** 2).astype(np.float64)
    assert np.abs(forward(sections, altered, x) - base).max() > 1e-3


def test_detector_runs_the_rgbd_model(rgbd_model):
    tmp, _, _ = rgbd_model
    det = fo.Detector.from_onnx(tmp / "rgbd.onnx", conf=0.0, max_det=None)
    assert det.config.channels == 4 and det.config.input_size == (64, 96) and det.config.output == "darknet"
    assert det.config.class_names == ("drone", "bird")
    img = np.random.default_rng(5).integers(0, 256, (128, 192, 4), dtype=np.uint8)
    d = det.detect(img, color="rgb")
    assert len(d) > 0 and set(d.class_names) <= {"drone", "bird"}
    assert set(d.timings_ms) == {"preprocess", "inference", "postprocess", "total"}
    with pytest.raises(fo.InvalidInputError, match="takes 4 channels .* got 3 channels"):
        det.detect(img[:, :, :3], color="rgb")


def test_write_weights_round_trip(tmp_path, rgbd_model):
    tmp, sections, _ = rgbd_model
    net = darknet.parse_network(tmp / "rgbd.cfg")
    flat, per_layer = random_params(sections, 4, np.random.default_rng(1))
    darknet.write_weights(tmp_path / "w.weights", flat, seen=99)
    assert (tmp_path / "w.weights").read_bytes() == _hand_written(tmp_path, flat)
    w = darknet.read_weights(tmp_path / "w.weights", net)
    assert w.seen == 99
    np.testing.assert_array_equal(w.layers[0].weights, per_layer[0]["weights"])
    np.testing.assert_array_equal(w.layers[12].biases, per_layer[12]["biases"])
    assert w.layers[12].scales is None


def _hand_written(tmp_path, flat):
    write_weights_file(tmp_path / "hand.weights", flat, seen=99)
    return (tmp_path / "hand.weights").read_bytes()


def test_old_header_with_32bit_seen(tmp_path, rgbd_model):
    tmp, sections, per_layer = rgbd_model
    net = darknet.parse_network(tmp / "rgbd.cfg")
    flat, per_layer = random_params(sections, 4, np.random.default_rng(2))
    write_weights_file(tmp_path / "old.weights", flat, major=0, minor=1, seen=77)
    w = darknet.read_weights(tmp_path / "old.weights", net)
    assert w.version == (0, 1, 0) and w.seen == 77
    np.testing.assert_array_equal(w.layers[36].weights, per_layer[36]["weights"])


def test_cfg_parsing_details():
    secs = darknet.parse_cfg("[net]\nwidth = 32 # comment\n; whole-line comment\nheight=16\n\n[conv]\n"
                             "filters=4\nactivation = leaky\n[max]\nsize=2", text=True)
    assert [s.type for s in secs] == ["net", "convolutional", "maxpool"]
    assert secs[0].options == {"width": "32", "height": "16"} and secs[1].options["activation"] == "leaky"
    assert secs[2].line == 9


@needs_data
def test_from_darknet_converts_in_memory_and_agrees(tiny_onnx):
    a = fo.Detector.from_onnx(tiny_onnx, letterbox=False)
    b = fo.Detector.from_darknet(TINY / "yolov3-tiny.cfg", TINY / "yolov3-tiny.weights", names=TINY / "coco.names",
                                 letterbox=False)
    assert b.config == a.config
    img = cv2.imread(str(DATA / "photos" / "person.jpg"))
    da, db = a.detect(img, color="bgr"), b.detect(img, color="bgr")
    assert da.class_names.tolist() == db.class_names.tolist() == ["person", "dog", "dog", "sheep"]
    np.testing.assert_array_equal(da.xyxy, db.xyxy)


@needs_data
def test_letterbox_and_colour_order_matter_on_a_real_photo(tiny_onnx):
    # The same photo, letterboxed or given in the wrong colour order, is a different input: the results move.
    img = cv2.imread(str(DATA / "photos" / "dog.jpg"))
    plain = fo.Detector.from_onnx(tiny_onnx, letterbox=False).detect(img, color="bgr")
    boxed = fo.Detector.from_onnx(tiny_onnx, letterbox=True).detect(img, color="bgr")
    swapped = fo.Detector.from_onnx(tiny_onnx, letterbox=False).detect(img, color="rgb")
    assert "dog" in boxed.class_names.tolist()
    dog = lambda d: d.xyxy[d.class_names.tolist().index("dog")]  # noqa: E731
    # Both find the dog at about the same place of the original image, not at the same numbers.
    assert box_iou([dog(plain)], [dog(boxed)])[0, 0] > 0.8
    assert not np.allclose(dog(plain), dog(boxed), atol=0.5)
    assert not np.allclose(plain.scores[:1], swapped.scores[:1], atol=1e-3)
