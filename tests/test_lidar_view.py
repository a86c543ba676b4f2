"""The lidar-view CLI subcommand on a KITTI-format frame written here."""

from __future__ import annotations

import cv2
import pytest

from fastobstacle.cli import main

from test_formats import H, W, _write_frame


@pytest.mark.parametrize("layout,shape", [("grid", (2 * H, 2 * W, 3)), ("row", (H, 4 * W, 3))])
def test_lidar_view_writes_the_picture(tmp_path, layout, shape, capsys):
    _write_frame(tmp_path / "frame")
    out = tmp_path / "pics" / "view.png"
    assert main(["lidar-view", str(tmp_path / "frame"), "--out", str(out), "--layout", layout]) == 0
    img = cv2.imread(str(out), cv2.IMREAD_COLOR)
    assert img is not None and img.shape == shape
    # Panels hold depth colours, not only the (red) camera image: some blue-dominant pixels exist.
    assert (img[..., 0].astype(int) > img[..., 2].astype(int) + 50).any()
    assert "000007" in capsys.readouterr().out


def test_lidar_view_reports_bad_input(tmp_path, capsys):
    _write_frame(tmp_path / "frame")
    (tmp_path / "frame" / "000007.png").unlink()
    # a runtime failure (the frame lacks its image): exit 1; 2 is kept for usage errors
    assert main(["lidar-view", str(tmp_path / "frame"), "--out", str(tmp_path / "v.png")]) == 1
    assert "error" in capsys.readouterr().err
    assert not (tmp_path / "v.png").exists()
