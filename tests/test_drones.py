"""Finding the other drone: the five detector inputs, the shipped S2D and detector models, the whole path from
LiDAR + RGB, `eval detect` and `detect-drones` on the shipped sample frames."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

import fastobstacle as fo
from fastobstacle._onnx import packaged
from fastobstacle.detection import darknet
from fastobstacle.detection import drones
from fastobstacle.geometry.boxes import box_iou
from fastobstacle.cli import main
from fastobstacle.detection.metrics import evaluate
from fastobstacle.eval.detect import THESIS, recall_plot
from fastobstacle.io.drone_set import load_drone_set, read_yolo_labels
from fastobstacle.io.samples import load_drone_frames

MODELS = Path(fo.__file__).parent / "models"
#: The shipped detectors' Darknet weights (from this project's own training, train/detector.py): test data only.
WEIGHTS = Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="module")
def sample():
    return load_drone_frames()


@pytest.fixture(scope="module")
def frame(sample):
    i = 3  # a frame with the target in view
    sparse = fo.project_points(sample.points[i], sample.T_cam_from_lidar, sample.pinhole(), rounding="floor")
    return sample.rgb[i], sparse, sample.boxes[i]


def write_set(sample, out: Path) -> Path:
    """The shipped sample frames in the layout `fastobstacle sim drones` writes (what eval detect reads)."""
    fx, fy, cx, cy, w, h = sample.camera
    for sub in ("images", "lidar", "labels"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    with (out / "meta.jsonl").open("w") as meta:
        for name, rgb, pts, boxes, dist in zip(sample.names, sample.rgb, sample.points, sample.boxes, sample.distance):
            cv2.imwrite(str(out / "images" / f"{name}.png"), rgb[..., ::-1])
            np.save(out / "lidar" / f"{name}.npy", pts)
            lines = [f"0 {(b[0] + b[2]) / 2 / w} {(b[1] + b[3]) / 2 / h} {(b[2] - b[0]) / w} {(b[3] - b[1]) / h}"
                     for b in boxes]
            (out / "labels" / f"{name}.txt").write_text("\n".join(lines) + ("\n" if lines else ""))
            meta.write(json.dumps({"frame": name, "distance": float(dist)}) + "\n")
    calib = {"camera": {"fx": fx, "fy": fy, "cx": cx, "cy": cy, "width": w, "height": h},
             "T_camera_from_lidar": sample.T_cam_from_lidar.tolist()}
    (out / "calib.json").write_text(json.dumps(calib))
    return out


# ------------------------------------------------------------------------------------------- shipped files


def test_shipped_models_fit_the_budget():
    total = sum(p.stat().st_size for p in MODELS.iterdir() if p.is_file())
    assert total <= 20e6, f"shipped models are {total / 1e6:.1f} MB"
    for name in ("s2d.onnx", "drone-rgb.onnx", "drone-rgbd.onnx", "drone-tiny-rgb.cfg", "drone-tiny-rgbd.cfg"):
        assert (MODELS / name).is_file(), name


def test_one_network_description_for_both_detectors():
    # the two cfgs are one network: only [net] channels differs
    a = (MODELS / "drone-tiny-rgb.cfg").read_text().splitlines()
    b = (MODELS / "drone-tiny-rgbd.cfg").read_text().splitlines()
    assert [(x, y) for x, y in zip(a, b) if x != y] == [("channels=3", "channels=4")]
    for c in (3, 4):
        det = fo.Detector.from_onnx(packaged(drones.MODELS[c]))
        net = darknet.parse_network(MODELS / f"drone-tiny-{'rgb' if c == 3 else 'rgbd'}.cfg")
        assert det.config.channels == c == net.channels
        assert det.config.input_size == (net.height, net.width)
        assert det.class_name(0) == "drone"


def test_shipped_onnx_is_the_converter_output_of_the_shipped_weights(tmp_path):
    pytest.importorskip("onnx")
    import onnxruntime as ort

    x = np.random.default_rng(0).random((1, 4, 192, 256), dtype=np.float32)
    for stem, c in (("drone-rgb", 3), ("drone-rgbd", 4)):
        cfg = MODELS / f"drone-tiny-{'rgb' if c == 3 else 'rgbd'}.cfg"
        out = tmp_path / f"{stem}.onnx"
        darknet.to_onnx(cfg, WEIGHTS / f"{stem}.weights", out, names=["drone"])
        ours = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
        shipped = ort.InferenceSession(str(MODELS / f"{stem}.onnx"), providers=["CPUExecutionProvider"])
        a = ours.run(None, {"images": x[:, :c]})[0]
        b = shipped.run(None, {"images": x[:, :c]})[0]
        np.testing.assert_array_equal(a, b)


def test_sample_frames_reproject_to_one_point_per_pixel(sample):
    # the sample keeps exactly the points that win a pixel, so each lands on its own pixel
    cam = sample.pinhole()
    assert len(sample.names) == len(sample.rgb) == len(sample.points) == len(sample.boxes) == len(sample.distance)
    for rgb, pts in zip(sample.rgb, sample.points):
        assert rgb.shape == (cam.height, cam.width, 3) and rgb.dtype == np.uint8
        proj = fo.project_points_full(pts, sample.T_cam_from_lidar, cam, rounding="floor")
        assert proj.n_pixels == len(pts) > 1000
    assert sum(len(b) for b in sample.boxes) >= 4  # most frames show the target


# ------------------------------------------------------------------------------------------- the five inputs


def test_five_inputs_each_one_call(frame):
    rgb, sparse, _ = frame
    x = {k: drones.make_input(k, rgb, sparse) for k in drones.INPUTS}
    assert x["rgb"] is rgb
    for k in ("raw", "inpaint", "s2d", "s2d_filtered"):
        assert x[k].shape == rgb.shape[:2] + (4,) and x[k].dtype == np.uint8
        np.testing.assert_array_equal(x[k][..., :3], rgb)
    # raw: the sparse depth itself, coded by fo.rgbd over [0, 20 m]
    np.testing.assert_array_equal(x["raw"], fo.rgbd(rgb, sparse, max_depth=drones.MAX_DEPTH))
    mask = sparse > 0
    assert ((x["raw"][..., 3] > 0) == mask).all()
    # inpaint: cv2's Telea with radius 1, bit for bit
    ref = cv2.inpaint(sparse, (~mask).astype(np.uint8), 1, cv2.INPAINT_TELEA)
    np.testing.assert_array_equal(x["inpaint"], fo.rgbd(rgb, ref, max_depth=drones.MAX_DEPTH))
    # S2D fills the image; the filtered one only within 3 px (square) of a sample
    assert (x["s2d"][..., 3] > 0).mean() > 0.95
    near = cv2.dilate(mask.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
    assert (x["s2d_filtered"][..., 3][~near] == 0).all()
    np.testing.assert_array_equal(x["s2d_filtered"][..., 3][near], x["s2d"][..., 3][near])


def test_make_input_bad_input(frame):
    rgb, sparse, _ = frame
    with pytest.raises(fo.InvalidInputError, match="input: expected one of"):
        drones.make_input("telea", rgb, sparse)
    with pytest.raises(fo.InvalidInputError, match="sparse: input 'raw' needs"):
        drones.make_input("raw", rgb)
    with pytest.raises(TypeError, match="rgb: dtype"):
        drones.make_input("raw", rgb.astype(np.float32), sparse)


# ------------------------------------------------------------------------------------------- the whole path


def test_finder_from_points_equals_finder_from_sparse(sample, frame):
    rgb, sparse, truth = frame
    finder = fo.DroneFinder.default("inpaint")
    a = finder.detect(rgb, points=sample.points[3], T_cam_from_lidar=sample.T_cam_from_lidar, camera=sample.pinhole())
    b = finder.detect(rgb, sparse=sparse)
    np.testing.assert_array_equal(a.xyxy, b.xyxy)
    assert {"projection", "densify", "preprocess", "inference", "postprocess", "total"} <= set(a.timings_ms)
    assert a.timings_ms["total"] >= a.timings_ms["inference"]
    # and it finds this drone
    assert len(a) >= 1 and box_iou(a.xyxy[:1], truth).max() >= 0.5


def test_finder_checks_channels_and_inputs(sample):
    rgb_det = fo.Detector.from_onnx(packaged(drones.MODELS[3]), letterbox=False)
    with pytest.raises(fo.InvalidInputError, match="needs a 4-channel model"):
        fo.DroneFinder(rgb_det, fo.DroneConfig(input="inpaint"))
    with pytest.raises(fo.InvalidInputError, match="input"):
        fo.DroneConfig(input="lidar")
    with pytest.raises(fo.InvalidInputError, match="conf"):
        fo.DroneConfig(conf=1.5)
    with pytest.raises(fo.InvalidInputError, match="threads"):
        fo.DroneConfig(threads=0)
    with pytest.raises(fo.InvalidInputError, match="telea_mode"):
        fo.DroneConfig(telea_mode="ns")
    finder = fo.DroneFinder.default("raw")
    with pytest.raises(fo.InvalidInputError, match="needs sparse="):
        finder.detect(sample.rgb[1], points=sample.points[1])
    with pytest.raises(TypeError, match="detector"):
        fo.DroneFinder("model.onnx", fo.DroneConfig())


def test_finder_projection_rounding_is_configurable(sample):
    cam, T, pts, rgb = sample.pinhole(), sample.T_cam_from_lidar, sample.points[3], sample.rgb[3]
    floor = fo.project_points(pts, T, cam, rounding="floor")
    nearest = fo.project_points(pts, T, cam, rounding="nearest")
    assert not np.array_equal(floor, nearest)
    # default: the simulator's convention, unchanged
    default = fo.DroneFinder.default("raw")
    assert default.config.rounding == fo.DroneConfig().rounding == "floor"
    np.testing.assert_array_equal(default.sparse_from_points(pts, T, cam), floor)
    # chosen through DroneConfig, and detect(points=...) uses it
    near = fo.DroneFinder.default("raw", rounding="nearest")
    np.testing.assert_array_equal(near.sparse_from_points(pts, T, cam), nearest)
    a = near.detect(rgb, points=pts, T_cam_from_lidar=T, camera=cam)
    b = near.detect(rgb, sparse=nearest)
    np.testing.assert_array_equal(a.xyxy, b.xyxy)
    np.testing.assert_array_equal(a.scores, b.scores)
    kitti = fo.DroneFinder.default("raw", rounding="kitti")
    np.testing.assert_array_equal(kitti.sparse_from_points(pts, T, cam), fo.project_points(pts, T, cam, rounding="kitti"))
    with pytest.raises(fo.InvalidInputError, match="rounding: expected one of 'nearest', 'floor', 'kitti'"):
        fo.DroneConfig(rounding="round")


@pytest.mark.parametrize("kind", drones.INPUTS)
def test_every_input_finds_most_sample_drones(sample, kind):
    finder = fo.DroneFinder.default(kind)
    cam, T = sample.pinhole(), sample.T_cam_from_lidar
    preds = [finder.detect(rgb, points=p, T_cam_from_lidar=T, camera=cam) for rgb, p in zip(sample.rgb, sample.points)]
    m = evaluate(preds, sample.boxes, conf=0.2, iou_threshold=0.5)
    assert m.n_gt == sum(len(b) for b in sample.boxes)
    assert m.recall >= 0.6 and m.precision >= 0.5, m


# ------------------------------------------------------------------------------------------- the commands


def test_eval_detect_cli(sample, tmp_path, capsys):
    data = write_set(sample, tmp_path / "set")
    out = tmp_path / "eval"
    assert main(["eval", "detect", "--data", str(data), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    for label in ("RGB", "Inpaint", "S2D", "S2D filtered", "Raw"):
        assert f"| {label} |" in printed
    assert "(0.41)" in printed and "(542)" in printed  # the thesis's numbers beside ours
    report = json.loads((out / "eval_detect.json").read_text())
    assert set(report["results"]) == set(drones.INPUTS)
    assert report["thesis"]["raw"]["ap"] == THESIS["raw"]["ap"] == 0.48
    # the numbers are detection_metrics' on the same detections
    ds = load_drone_set(data)
    finder = fo.DroneFinder.default("s2d_filtered")
    preds = [finder.detect(f.rgb, points=f.points, T_cam_from_lidar=ds.T_cam_from_lidar, camera=ds.camera)
             for f in ds.frames]
    direct = evaluate(preds, [f.boxes for f in ds.frames], conf=0.2, iou_threshold=0.5)
    got = report["results"]["s2d_filtered"]["metrics"]
    assert got["tp"] == direct.tp and got["n_pred"] == direct.n_pred and got["n_gt"] == direct.n_gt == 5
    # AP is over every detection down to score 0.001 (the detector run that low), the rest at conf 0.2
    low = fo.DroneFinder.default("s2d_filtered", conf=0.001)
    preds_low = [low.detect(f.rgb, points=f.points, T_cam_from_lidar=ds.T_cam_from_lidar, camera=ds.camera)
                 for f in ds.frames]
    assert got["ap"] == pytest.approx(evaluate(preds_low, [f.boxes for f in ds.frames], conf=0.001, iou_threshold=0.5).ap)
    assert got["ap_at_conf"] == pytest.approx(direct.ap)
    # recall per distance bin adds up to the overall recall
    bins = report["results"]["s2d_filtered"]["recall_by_distance"]
    assert sum(b["n_gt"] for b in bins) == 5
    hits = sum(b["recall"] * b["n_gt"] for b in bins if b["n_gt"])
    assert hits == pytest.approx(direct.tp)
    for r in report["results"].values():
        assert r["ms_median"] > 0 and r["frames"] == 6
    plot = cv2.imread(str(out / "recall_vs_distance.png"))
    assert plot is not None and plot.shape == (460, 720, 3)


def test_recall_plot_draws_each_input_in_its_colour():
    bins = [{"min_m": 0.0, "max_m": 5.0, "n_gt": 2, "recall": 0.5}, {"min_m": 5.0, "max_m": 10.0, "n_gt": 2, "recall": 1.0}]
    img = recall_plot({"rgb": {"label": "RGB", "recall_by_distance": bins},
                       "raw": {"label": "Raw", "recall_by_distance": [dict(b, recall=0.0) for b in bins]}})
    red = (img[..., 2] > 200) & (img[..., 0] < 50) & (img[..., 1] < 50)
    green = (img[..., 1] > 140) & (img[..., 0] < 50) & (img[..., 2] < 50)
    assert red.sum() > 100 and green.sum() > 100
    # RGB's line (recall 0.5 → 1.0) lies above Raw's (recall 0) in the plot
    assert np.nonzero(red)[0].mean() < np.nonzero(green)[0].mean()


def test_read_yolo_labels(tmp_path):
    p = tmp_path / "a.txt"
    p.write_text("0 0.5 0.5 0.25 0.5\n")
    np.testing.assert_allclose(read_yolo_labels(p, 320, 240), [[120, 60, 200, 180]])
    p.write_text("")
    assert read_yolo_labels(p, 320, 240).shape == (0, 4)
    p.write_text("0 0.5 0.5\n")
    with pytest.raises(fo.InvalidInputError, match="YOLO"):
        read_yolo_labels(p, 320, 240)


@pytest.mark.parametrize("kind,width", [("inpaint", 640), ("rgb", 320)])
def test_detect_drones_cli_on_the_shipped_sample(tmp_path, capsys, kind, width):
    out = tmp_path / "drones"
    assert main(["detect-drones", "--input", kind, "--out", str(out)]) == 0
    assert "6 frames" in capsys.readouterr().out
    pngs = sorted(out.glob("*.png"))
    assert len(pngs) == 6
    img = cv2.imread(str(pngs[3]))
    assert img.shape == (240, width, 3)  # RGB-D: the depth channel beside the picture
    records = [json.loads(line) for line in (out / "detections.jsonl").read_text().splitlines()]
    assert [r["frame"] for r in records] == [p.stem for p in pngs]
    found = [r for r in records if r["ground_truth_xyxy"]]
    hits = sum(bool(r["detections"]) and box_iou(np.array([d["box_xyxy"] for d in r["detections"]]),
                                                   np.array(r["ground_truth_xyxy"])).max() >= 0.5 for r in found)
    assert hits >= 3
    # the annotated frame differs from the plain image where a box is drawn
    sample = load_drone_frames()
    assert (img[:, :320] != sample.rgb[3][..., ::-1]).any(axis=2).sum() > 100


def test_detect_drones_cli_bad_models_argument(tmp_path, capsys):
    assert main(["detect-drones", "--models", "depth=x.onnx", "--out", str(tmp_path)]) == 2
    assert "--models" in capsys.readouterr().err


def test_shipped_sample_is_what_the_generator_makes(tmp_path):
    # `fastobstacle dev samples drones` remakes the shipped file: same LiDAR points, boxes and distances
    # (exact: ray casts), images within rendering noise (the GL back end may differ between machines)
    pytest.importorskip("mujoco")
    from fastobstacle.sim.samples import make_drone_frames

    out = tmp_path / "drones.npz"
    make_drone_frames(out, seed=21, count=6)
    made, shipped = load_drone_frames(out), load_drone_frames()
    assert made.names == shipped.names and made.camera == shipped.camera
    np.testing.assert_array_equal(made.T_cam_from_lidar, shipped.T_cam_from_lidar)
    np.testing.assert_allclose(made.distance, shipped.distance, atol=1e-6)
    for a, b in zip(made.points, shipped.points):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(made.boxes, shipped.boxes):
        np.testing.assert_allclose(a, b, atol=0.5)
    for a, b in zip(made.rgb, shipped.rgb):
        assert np.abs(a.astype(int) - b).mean() < 2.0
