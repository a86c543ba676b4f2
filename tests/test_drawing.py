"""The drawing layer: one JET colouring, one caption, and the rule that no domain imports ``viz`` or ``eval``."""

from __future__ import annotations

import ast
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

import fastobstacle as fo
from fastobstacle import _drawing
from fastobstacle._drawing import CAPTION_HEIGHT, caption, depth_to_jet

PACKAGE = Path(fo.__file__).parent


def _jet(levels: np.ndarray) -> np.ndarray:
    return cv2.applyColorMap(levels.astype(np.uint8), cv2.COLORMAP_JET)


def test_per_image_jet_is_applycolormap_of_the_min_max_normalised_image():
    rng = np.random.default_rng(1)
    d = rng.uniform(0.7, 9.3, (37, 53))
    d[3, 4] = np.nan
    d[10, 11] = np.inf
    finite = np.isfinite(d)
    lo, hi = d[finite].min(), d[finite].max()
    want = _jet(np.rint((np.where(finite, d, lo) - lo) / (hi - lo) * 255))
    want[~finite] = 0
    got = depth_to_jet(d)
    np.testing.assert_array_equal(got, want)
    assert got.shape == (37, 53, 3) and got.dtype == np.uint8
    assert tuple(got[3, 4]) == (0, 0, 0) and tuple(got[10, 11]) == (0, 0, 0)
    # The extremes are JET's ends: dark blue for the nearest, dark red for the farthest.
    assert tuple(got[np.unravel_index(np.nanargmin(np.where(finite, d, np.nan)), d.shape)]) == tuple(_jet(np.zeros((1, 1)))[0, 0])
    assert tuple(got[np.unravel_index(np.nanargmax(np.where(finite, d, np.nan)), d.shape)]) == tuple(_jet(np.full((1, 1), 255))[0, 0])


def test_per_image_jet_takes_uint8_as_it_is_and_a_constant_image_as_blue():
    g = np.arange(256, dtype=np.uint8).reshape(16, 16)
    np.testing.assert_array_equal(depth_to_jet(g), _jet(g))
    np.testing.assert_array_equal(depth_to_jet(np.full((4, 5), 3.0, np.float32)), _jet(np.zeros((4, 5))))
    np.testing.assert_array_equal(depth_to_jet(np.full((2, 3), np.nan)), np.zeros((2, 3, 3), np.uint8))


def test_fixed_range_jet_is_applycolormap_of_the_clipped_scale_with_no_depth_black():
    rng = np.random.default_rng(2)
    d = rng.uniform(-1.0, 100.0, (41, 29)).astype(np.float32)
    d[0, :5] = [0.0, -1.0, np.nan, 80.0, 200.0]
    valid = np.isfinite(d) & (d > 0)
    want = _jet(np.rint(np.clip(np.where(valid, d, 0) / 80.0, 0, 1) * 255))
    want[~valid] = 0
    got = depth_to_jet(d, range=(0.0, 80.0))
    np.testing.assert_array_equal(got, want)
    assert tuple(got[0, 3]) == tuple(got[0, 4]) == tuple(_jet(np.full((1, 1), 255))[0, 0])  # 80 and 200: clipped
    # The same values on another image get the same colours: the scale does not follow the image.
    np.testing.assert_array_equal(depth_to_jet(d[:10], range=(0.0, 80.0)), got[:10])
    # A range that does not start at 0.
    lo_hi = depth_to_jet(np.array([[2.0, 6.0, 10.0]]), range=(2.0, 10.0))
    np.testing.assert_array_equal(lo_hi, _jet(np.array([[0, 128, 255]])))


def test_fixed_range_of_uint8_reproduces_the_cli_depth_channel():
    ch = np.random.default_rng(3).integers(0, 256, (20, 30)).astype(np.uint8)
    want = _jet(ch)
    want[ch == 0] = 0
    np.testing.assert_array_equal(depth_to_jet(ch, range=(0, 255)), want)


def test_jet_rejects_bad_input():
    with pytest.raises(fo.InvalidInputError, match="range"):
        depth_to_jet(np.ones((2, 2)), range=(5.0, 5.0))
    with pytest.raises(TypeError, match="range"):
        depth_to_jet(np.ones((2, 2)), range=80.0)
    with pytest.raises(fo.InvalidInputError, match="2-D"):
        depth_to_jet(np.ones((2, 2, 3)))


def test_caption_outline_and_box():
    img = np.full((40, 200, 3), 128, np.uint8)
    caption(img, "OBSTACLE", (6, 25))
    assert (img == 255).all(axis=2).any() and (img == 0).all(axis=2).any()
    # Every white text pixel is next to no grey background on the outside: the outline surrounds the text.
    white = (img == 255).all(axis=2)
    grey = (img == 128).all(axis=2)
    ring = cv2.dilate(white.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool) & ~white
    assert not (ring & grey).any()
    boxed = caption(np.full((60, 200, 3), 128, np.uint8), "LiDAR", box=True)
    (tw, th), base = cv2.getTextSize("LiDAR", _drawing.FONT, 0.45, 1)
    assert (boxed[4:12 + th + base, 4:12 + tw] != 128).all(axis=2).all()  # the box, text on it
    assert (boxed[13 + th + base:] == 128).all()


def test_caption_strip():
    bar = _drawing.caption_strip(300, "clear", colour=_drawing.GREEN)
    assert bar.shape == (CAPTION_HEIGHT, 300, 3)
    assert (bar == _drawing.GREEN).all(axis=2).any()


def test_monocular_panel_reads_algorithm1_and_depth_map():
    depth = np.tile(np.linspace(1.0, 5.0, 320, dtype=np.float32), (240, 1))
    a1 = fo.ObstacleDetector().detect(depth)
    result = SimpleNamespace(algorithm1=a1, depth_map=fo.DepthResult(depth=depth, metric=True))
    image = np.zeros((480, 640, 3), np.uint8)
    pic = fo.viz.monocular_panel(result, image, height=240)
    assert pic.shape == (240 + CAPTION_HEIGHT, 320 + 4 + fo.viz.obstacle_panel(a1, depth).shape[1], 3)
    np.testing.assert_array_equal(pic[:, 324:], fo.viz.obstacle_panel(a1, depth))
    colour = _drawing.RED if a1.obstacle else _drawing.GREEN
    r0, _, c0, _ = a1.roi
    gr, gc = a1.grid.shape
    assert tuple(pic[round(r0 * 240 / gr), round(c0 * 320 / gc) + 5]) == colour


def test_depth_result_plot_is_the_per_image_jet():
    d = np.random.default_rng(4).uniform(1, 3, (24, 32)).astype(np.float32)
    np.testing.assert_array_equal(fo.DepthResult(depth=d, metric=True).plot(), depth_to_jet(d))


def _imports(path: Path, source: str | None = None) -> list[str]:
    """Every module an ``import`` in the file names (top-level or inside a function), relative ones resolved."""
    pkg = ".".join(("fastobstacle", *path.relative_to(PACKAGE).with_suffix("").parts[:-1]))
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8") if source is None else source)):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = pkg.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1] + ([base] if base else []))
            out += [base] + [f"{base}.{a.name}" for a in node.names]
    return out


@pytest.mark.parametrize("layer", ["geometry", "obstacles", "depth", "detection", "io", "_drawing.py"])
def test_no_layer_below_viz_and_eval_imports_them(layer):
    files = [PACKAGE / layer] if layer.endswith(".py") else sorted((PACKAGE / layer).rglob("*.py"))
    assert files
    bad = [f"{f.relative_to(PACKAGE)}: {m}" for f in files for m in _imports(f)
           if m.split(".")[:2] in (["fastobstacle", "viz"], ["fastobstacle", "eval"])
           or (layer == "geometry" and m.split(".")[:2] in [["fastobstacle", d] for d in
                                                               ("obstacles", "depth", "detection", "io", "sim")])]
    assert not bad, bad


def test_drawing_is_domain_agnostic():
    allowed = {"fastobstacle._core", "fastobstacle.errors"}
    inside = {m for m in _imports(PACKAGE / "_drawing.py") if m.startswith("fastobstacle")}
    assert {m.rsplit(".", 1)[0] if m not in allowed else m for m in inside} <= allowed, inside


def test_the_layer_check_sees_lazy_and_relative_imports():
    src = "def f():\n    from ..viz import panels\n    import fastobstacle.eval.detect\n"
    got = set(_imports(PACKAGE / "obstacles" / "probe.py", src))
    assert {"fastobstacle.viz", "fastobstacle.viz.panels", "fastobstacle.eval.detect"} <= got
