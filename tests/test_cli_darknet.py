"""`fastobstacle darknet2onnx`: converts, writes a model the Detector loads, and fails clearly."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fastobstacle as fo

from _darknet_ref import SMALL, SMALL_FLOATS, write_weights_file

TINY = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "yolov3-tiny"


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fastobstacle", *args], capture_output=True, text=True, timeout=300)


def test_darknet2onnx_small_model(tmp_path):
    (tmp_path / "m.cfg").write_text(SMALL)
    (tmp_path / "m.names").write_text("drone\n")
    # uniform(0.1, 1): every rolling variance positive, so no NaN from sqrt
    write_weights_file(tmp_path / "m.weights", [np.random.default_rng(0).uniform(0.1, 1.0, SMALL_FLOATS)])
    out = run("darknet2onnx", str(tmp_path / "m.cfg"), str(tmp_path / "m.weights"), str(tmp_path / "m.onnx"),
              "--names", str(tmp_path / "m.names"))
    assert out.returncode == 0, out.stderr
    assert "input images [batch, 3, 32, 32]" in out.stdout and "output [batch, 768, 6]" in out.stdout
    det = fo.Detector.from_onnx(tmp_path / "m.onnx", conf=0.0)
    assert det.config.class_names == ("drone",) and det.config.output == "darknet"
    assert len(det.detect(np.zeros((32, 32, 3), np.uint8), color="rgb")) > 0


def test_darknet2onnx_reports_wrong_weights(tmp_path):
    (tmp_path / "m.cfg").write_text(SMALL)
    write_weights_file(tmp_path / "m.weights", [np.zeros(SMALL_FLOATS - 3, np.float32)])
    out = run("darknet2onnx", str(tmp_path / "m.cfg"), str(tmp_path / "m.weights"), str(tmp_path / "m.onnx"))
    assert out.returncode == 1   # a runtime failure (bad file contents); 2 is kept for usage errors
    assert out.stderr.count("\n") == 1 and "Traceback" not in out.stderr   # one line
    assert f"expected {SMALL_FLOATS} float32 parameters" in out.stderr and f"found {SMALL_FLOATS - 3}" in out.stderr
    assert not (tmp_path / "m.onnx").exists()


@pytest.mark.skipif(not (TINY / "yolov3-tiny.weights").is_file(), reason=f"reference data not found at {TINY}")
def test_darknet2onnx_real_yolov3_tiny(tmp_path):
    out = run("darknet2onnx", str(TINY / "yolov3-tiny.cfg"), str(TINY / "yolov3-tiny.weights"),
              str(tmp_path / "tiny.onnx"), "--names", str(TINY / "coco.names"))
    assert out.returncode == 0, out.stderr
    assert "output [batch, 2535, 85]" in out.stdout and "2 YOLO heads" in out.stdout
    assert fo.Detector.from_onnx(tmp_path / "tiny.onnx").config.class_names[0] == "person"
