"""The fastobstacle command: --version, demo on the shipped sequence, detect on files and folders."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import numpy as np

import fastobstacle as fo
from fastobstacle.viz.panels import CAPTION_HEIGHT
from fastobstacle.io.samples import Box, demo_sequence, make_demo_sequence, render_depth


def run(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fastobstacle", *args], capture_output=True, text=True, timeout=300, cwd=cwd)


def test_version():
    out = run("--version")
    assert out.returncode == 0 and out.stdout.strip() == f"fastobstacle {fo.__version__}"


def test_shipped_sequence_is_what_the_generator_makes():
    # The package's data file is reproducible from the project's own code (to millimetre quantisation).
    shipped = demo_sequence()
    np.testing.assert_allclose(shipped, make_demo_sequence(), atol=5e-4 + 1e-6)


def test_depth_only_demo_writes_pictures_and_summary(tmp_path):
    out = run("demo", "--depth-only", "--out", str(tmp_path / "demo"))
    assert out.returncode == 0, out.stderr
    records = [json.loads(line) for line in (tmp_path / "demo" / "summary.jsonl").read_text().splitlines()]
    assert len(records) == len(demo_sequence())
    # The flight ends close in front of the box, so the last frames must flag it; the first must not.
    assert records[-1]["obstacle"] and not records[0]["obstacle"]
    img = cv2.imread(str(tmp_path / "demo" / "frame_0000.png"))
    assert img is not None and img.shape[0] == 240 + CAPTION_HEIGHT
    # The decisions equal the library's on the same frames.
    det = fo.ObstacleDetector()
    assert [r["obstacle"] for r in records] == [det.detect(d).obstacle for d in demo_sequence()]


def test_detect_on_npy_png_and_folder(tmp_path):
    near = render_depth((0, 0.4, 0.3), [Box((0.0, 0.3, 1.6), (0.8, 1.4, 0.5))])
    far = render_depth((0, 0.4, 0.3), [])
    folder = tmp_path / "maps"
    folder.mkdir()
    np.save(folder / "a_near.npy", near)
    cv2.imwrite(str(folder / "b_far.png"), np.rint(far * 1000).astype(np.uint16))
    out = run("detect", str(folder), "--out", str(tmp_path / "out"))
    assert out.returncode == 0, out.stderr
    recs = {json.loads(line)["frame"]: json.loads(line) for line in (tmp_path / "out" / "summary.jsonl").read_text().splitlines()}
    assert recs["a_near"]["obstacle"] is True and recs["b_far"]["obstacle"] is False
    assert (tmp_path / "out" / "a_near.png").exists() and (tmp_path / "out" / "b_far.png").exists()


def test_detect_reports_a_missing_file_as_an_error(tmp_path):
    out = run("detect", str(tmp_path / "nope.npy"), "--out", str(tmp_path / "o"))
    assert out.returncode == 2 and "does not exist" in out.stderr
