"""The Rust extension's edges, called directly (the Python layer bypassed): its stub, its argument errors,
its overflow checks and the bound on its per-thread scratch memory."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fastobstacle as fo
from fastobstacle import _core

@pytest.mark.skipif(importlib.util.find_spec("mypy") is None, reason="mypy is not installed")
def test_stub_matches_the_built_module(tmp_path):
    # Check the package that is imported here (an installed wheel in CI, the source tree with an editable install),
    # from an empty folder with a config of its own: the project's mypy_path would put the source tree, which
    # has no built extension after a plain `pip install .`, in front of it.
    package_root = Path(fo.__file__).resolve().parents[1]
    config = tmp_path / "mypy.ini"
    config.write_text("[mypy]\nignore_missing_imports = True\n")
    env = {**os.environ, "PYTHONPATH": str(package_root)}
    cmd = [sys.executable, "-m", "mypy.stubtest", "fastobstacle._core", "--mypy-config-file", str(config)]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr


def test_integer_overflow_in_the_core_is_an_internal_error_in_release_builds_too():
    assert _core._overflow_for_tests(2**64 - 2, 1) == 2**64 - 1
    # Without `overflow-checks = true` for the core this wraps to 0 in a release build.
    with pytest.raises(fo.InternalError, match="overflow"):
        _core._overflow_for_tests(2**64 - 1, 1)


MASK = np.zeros((8, 9), np.uint8)
DENSE = np.zeros((8, 9), np.float32)
POINTS = np.zeros((4, 3), np.float32)
T = np.eye(4)
CAM = (10.0, 10.0, 4.0, 3.0)
GOOD_ALG1 = dict(grid_shape=(4, 3), eps=5.0, min_samples=2, coord_scale=(2.0, 2.0), cluster_fraction=0.5,
                 max_mean_depth=96.0, pixel_max_depth=256.0, roi=(0, 2, 0, 2), roi_threshold=0.3)

NEGATIVE_SIZES = [
    ("radius", lambda: _core.near_samples_mask(MASK, -1)),
    ("radius", lambda: _core.keep_near_samples(DENSE, MASK, -3)),
    ("roi", lambda: _core.roi_fraction(MASK, (0, 4, -1, 5))),
    ("out_rows", lambda: _core.resize_bilinear_u8(MASK, -2, 3)),
    ("out_cols", lambda: _core.resize_bilinear_u8(MASK, 2, -3)),
    ("camera width", lambda: _core.project_points(POINTS, T, (*CAM, -8, 6))),
    ("camera height", lambda: _core.project_points(POINTS, T, (*CAM, 8, -6))),
    ("grid_shape", lambda: _core.Algorithm1(**{**GOOD_ALG1, "grid_shape": (-4, 3)})),
    ("roi", lambda: _core.Algorithm1(**{**GOOD_ALG1, "roi": (0, 2, -1, 2)})),
    ("radius", lambda: _core.near_samples_mask(MASK, -(2**70))),
    ("radius", lambda: _core.near_samples_mask(MASK, 2**70)),
    ("radius", lambda: _core.near_samples_mask(MASK, np.int64(-1))),
]


@pytest.mark.parametrize("name,call", NEGATIVE_SIZES, ids=[f"{i}-{n}" for i, (n, _) in enumerate(NEGATIVE_SIZES)])
def test_negative_or_huge_sizes_are_invalid_input_naming_the_argument(name, call):
    # pyo3's own usize extraction raises OverflowError without naming the argument.
    with pytest.raises(fo.InvalidInputError, match=f"^{name}: must be"):
        call()


def test_sizes_accept_numpy_integers_and_refuse_floats():
    assert _core.near_samples_mask(MASK, np.int64(1)).shape == MASK.shape
    assert _core.resize_bilinear_u8(MASK, np.uint8(4), 3).shape == (4, 3)
    with pytest.raises(TypeError, match="radius: expected an integer"):
        _core.near_samples_mask(MASK, 1.5)
    with pytest.raises(TypeError, match="roi: expected a tuple of 4"):
        _core.roi_fraction(MASK, (0, 4, 0))


def test_per_thread_scratch_is_released_above_the_bound_and_kept_below_it():
    keep = _core.SCRATCH_KEEP_BYTES
    # A small frame's scratch stays for the next call (the reuse the thread-locals are for)...
    _core.project_points(np.ones((1000, 3), np.float32), T, (*CAM, 8, 6))
    proj, _ = _core._scratch_bytes_for_tests()
    assert 0 < proj <= keep
    # ...a huge one's is released after the call (it used to stay: the largest frame a thread ever saw).
    n = keep // 16 + 100_000  # ≥ 16 bytes of scratch per point
    pts = np.zeros((n, 3), np.float32)
    pts[:, 2] = 1.0  # all on the optical axis, in front of the camera
    depth, _, stats = _core.project_points(pts, T, (*CAM, 8, 6))
    assert stats["n_in_image"] == n  # the call did use scratch for every point
    assert _core._scratch_bytes_for_tests()[0] == 0

    img = np.ones((40, 50), np.float32)
    m = np.zeros((40, 50), np.uint8)
    m[10:20, 10:20] = 1
    _core.inpaint_telea_f32(img, m, 3.0, "fast")
    _, tel = _core._scratch_bytes_for_tests()
    assert 0 < tel <= keep
    side = 2200  # ≥ 9 bytes of workspace per padded pixel: > 40 MiB
    assert 9 * side * side > keep
    big = np.ones((side, side), np.float32)
    bm = np.zeros((side, side), np.uint8)
    bm[100:110, 100:110] = 1
    out = _core.inpaint_telea_f32(big, bm, 1.0, "fast")
    assert out[105, 105] == 1.0
    assert _core._scratch_bytes_for_tests()[1] == 0
