"""fastobstacle eval depth: pair discovery, the CLI on a small set it writes, and the real Middlebury pair."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest
from _onnx_models import linear_depth_model

from fastobstacle.io.middlebury import middlebury_motorcycle
from fastobstacle.io.depth_files import find_rgbd_pairs, read_rgbd_pair
from fastobstacle.depth.metrics import depth_metrics


def write_set(root, n=3):
    rng = np.random.default_rng(0)
    (root / "rgb").mkdir(parents=True)
    (root / "depth").mkdir()
    for i in range(n):
        cv2.imwrite(str(root / "rgb" / f"{i:03d}.png"), rng.integers(0, 256, (48, 64, 3), dtype=np.uint8))
        d = rng.integers(500, 5000, (48, 64)).astype(np.uint16)
        d[0, 0] = 0  # no depth here
        cv2.imwrite(str(root / "depth" / f"{i:03d}.png"), d)
    cv2.imwrite(str(root / "flat_rgb_7.png"), np.zeros((48, 64, 3), np.uint8))
    cv2.imwrite(str(root / "flat_depth_7.png"), np.full((48, 64), 1000, np.uint16))


def test_pairs_are_found_in_both_layouts(tmp_path):
    write_set(tmp_path)
    pairs = find_rgbd_pairs(tmp_path)
    assert [(r.name, d.name) for r, d in pairs] == [("flat_rgb_7.png", "flat_depth_7.png"), ("000.png", "000.png"),
                                                    ("001.png", "001.png"), ("002.png", "002.png")]
    rgb, depth = read_rgbd_pair(*pairs[1])
    assert rgb.shape == (48, 64, 3) and depth.dtype == np.float32
    assert np.isnan(depth[0, 0]) and np.nanmin(depth) >= 0.5


def test_cli_reports_model_and_baselines(tmp_path):
    write_set(tmp_path / "set")
    model = tmp_path / "m.onnx"
    linear_depth_model(model, weights=(1.0, 1.0, 1.0), bias=1.0)
    out = subprocess.run([sys.executable, "-m", "fastobstacle", "eval", "depth", "--data", str(tmp_path / "set"), "--model", str(model),
                          "--json", str(tmp_path / "r.json")], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "δ1" in out.stdout and "Hachaj 2022" in out.stdout
    report = json.loads((tmp_path / "r.json").read_text())
    rows = report["results"][str(tmp_path / "set")]
    assert len(rows) == 3 and all(0 <= r["delta1"] <= 1 for r in rows.values())
    # The model row equals metrics computed directly.
    from fastobstacle import DepthModel
    from fastobstacle.depth.metrics import DepthMetrics

    m, acc = DepthModel.from_onnx(model), DepthMetrics(min_depth=0.1, max_depth=10.0)
    for r, d in find_rgbd_pairs(tmp_path / "set"):
        rgb, gt = read_rgbd_pair(r, d)
        acc.update(m.predict(rgb, color="rgb").depth, gt)
    ours = next(v for k, v in rows.items() if k.startswith("fastobstacle"))
    assert ours["rel"] == pytest.approx(acc.result()["rel"])


def test_middlebury_motorcycle_has_metric_depth_in_the_documented_range():
    rgb, depth = middlebury_motorcycle()
    assert rgb.shape == (500, 741, 3) and rgb.dtype == np.uint8
    valid = np.isfinite(depth)
    assert 0.85 < valid.mean() < 1.0
    assert 2.0 < np.nanmin(depth) and np.nanmax(depth) < 5.1
    # Self-consistency: the ground truth scores perfectly against itself.
    assert depth_metrics(np.nan_to_num(depth, nan=3.0), depth)["delta1"] == 1.0


def test_cli_reads_a_models_contract_when_no_encoding_is_given(tmp_path):
    # The shipped model records its encoding (densedepth) and input size in its metadata: `--model` alone must
    # score it exactly as the default does, and a contradicting `--encoding metric` must change the numbers.
    from fastobstacle._onnx import packaged

    write_set(tmp_path / "set")

    def rel(*extra: str) -> float:
        out = subprocess.run([sys.executable, "-m", "fastobstacle", "eval", "depth", "--data", str(tmp_path / "set"),
                              "--no-baselines", "--json", str(tmp_path / "r.json"), *extra],
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        rows = json.loads((tmp_path / "r.json").read_text())["results"][str(tmp_path / "set")]
        return next(v for k, v in rows.items() if k.startswith("fastobstacle"))["rel"]

    shipped = str(packaged("depth"))
    assert rel("--model", shipped) == pytest.approx(rel())
    assert rel("--model", shipped, "--encoding", "metric") != pytest.approx(rel())
