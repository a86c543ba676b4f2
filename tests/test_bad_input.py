"""Bad input gets a clear TypeError / ValueError naming the argument, never a crash or a wrong answer."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import fastobstacle as fo
from fastobstacle import _core


@pytest.mark.parametrize("dtype", [np.int64, np.int32, np.bool_, np.complex64, np.float16, object])
def test_dbscan_rejects_unsupported_dtypes(dtype):
    with pytest.raises(TypeError, match="grid: dtype"):
        fo.dbscan_grid(np.zeros((4, 4), dtype=dtype), 1.0, 1)


@pytest.mark.parametrize("shape", [(5,), (2, 3, 4), ()])
def test_dbscan_rejects_wrong_ndim(shape):
    with pytest.raises(ValueError, match="grid: expected a 2-D array"):
        fo.dbscan_grid(np.zeros(shape, np.uint8), 1.0, 1)


@pytest.mark.parametrize("eps", [0.0, -1.0, float("nan"), float("inf")])
def test_dbscan_rejects_bad_eps(eps):
    with pytest.raises(ValueError, match="eps"):
        fo.dbscan_grid(np.zeros((3, 3), np.uint8), eps, 1)


@pytest.mark.parametrize("ms", [0, -3])
def test_dbscan_rejects_bad_min_samples(ms):
    with pytest.raises(ValueError, match="min_samples"):
        fo.dbscan_grid(np.zeros((3, 3), np.uint8), 1.0, ms)


@pytest.mark.parametrize("kw,match", [(dict(coord_scale=(0, 1)), "coord_scale"), (dict(coord_scale=(1, float("nan"))), "coord_scale"),
                                      (dict(coord_scale=5), "coord_scale"), (dict(value_scale=-1), "value_scale"),
                                      (dict(value_scale=float("inf")), "value_scale")])
def test_dbscan_rejects_bad_scales(kw, match):
    with pytest.raises((ValueError, TypeError), match=match):
        fo.dbscan_grid(np.zeros((3, 3), np.uint8), 1.0, 1, **kw)


def test_dbscan_types_of_scalars():
    with pytest.raises(TypeError, match="eps"):
        fo.dbscan_grid(np.zeros((3, 3), np.uint8), "1", 1)
    with pytest.raises(TypeError, match="min_samples"):
        fo.dbscan_grid(np.zeros((3, 3), np.uint8), 1.0, 2.5)
    with pytest.raises(TypeError, match="grid"):
        fo.dbscan_grid("not an array", 1.0, 1)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_dbscan_rejects_non_finite_values(bad):
    g = np.zeros((4, 4), np.float32)
    g[2, 1] = bad
    with pytest.raises(ValueError, match="grid: contains a non-finite value .* index 9"):
        fo.dbscan_grid(g, 1.0, 1)


def test_one_by_one_grid():
    assert fo.dbscan_grid(np.zeros((1, 1), np.uint8), 1.0, 1).tolist() == [[0]]
    assert fo.dbscan_grid(np.zeros((1, 1), np.uint8), 1.0, 2).tolist() == [[-1]]


@pytest.mark.parametrize("dtype", [np.int64, np.bool_, np.complex128, np.uint8, object])
def test_detect_rejects_unsupported_dtypes(dtype):
    with pytest.raises(TypeError, match="depth: dtype"):
        fo.ObstacleDetector().detect(np.ones((240, 320), dtype=dtype))


@pytest.mark.parametrize("shape", [(240,), (240, 320, 3), (0, 320), (240, 0)])
def test_detect_rejects_wrong_shapes(shape):
    with pytest.raises(ValueError, match="depth"):
        fo.ObstacleDetector().detect(np.ones(shape, np.float32))


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_detect_rejects_non_finite_depth(bad):
    d = np.ones((240, 320), np.float32)
    d[100, 3] = bad
    with pytest.raises(ValueError, match="depth: contains a non-finite value"):
        fo.ObstacleDetector().detect(d)


def test_grid_larger_than_input_is_a_value_error():
    with pytest.raises(ValueError, match="grid_shape.*larger than the 40×50 depth map"):
        fo.ObstacleDetector().detect(np.random.default_rng(0).random((40, 50)).astype(np.float32))


def test_one_by_one_depth_with_one_by_one_grid():
    cfg = fo.ObstacleConfig(grid_shape=(1, 1), roi=fo.Roi.cells(0, 1, 0, 1))
    res = fo.ObstacleDetector(cfg).detect(np.ones((1, 1), np.float32))
    assert res.constant_input and not res.obstacle


def test_detect_views_equal_their_copies():
    rng = np.random.default_rng(2)
    d = rng.random((320, 480)).astype(np.float32)
    det = fo.ObstacleDetector()
    for v in (d[::-1, ::-1][:240, :320], d[::2, ::-1][:, :320], d.astype(">f4")[:240, :320]):
        a, b = det.detect(v), det.detect(np.ascontiguousarray(v, dtype=np.float32))
        np.testing.assert_array_equal(a.labels, b.labels)
        assert a.roi_fraction == b.roi_fraction


@pytest.mark.parametrize("kw,match", [
    (dict(eps=0), "eps"), (dict(min_samples=0), "min_samples"), (dict(cluster_fraction=1.5), "cluster_fraction"),
    (dict(grid_shape=(0, 60)), "grid_shape"), (dict(grid_shape=(80,)), "grid_shape"), (dict(roi=fo.Roi.cells(70, 90, 0, 10)), "roi"),
    (dict(normalization="log"), "normalization"), (dict(normalization="fixed"), "depth_range"),
    (dict(normalization="fixed", depth_range=(5, 1)), "depth_range"), (dict(roi_threshold=float("nan")), "roi_threshold"),
    (dict(coord_scale=(2, -2)), "coord_scale"),
])
def test_config_validation(kw, match):
    with pytest.raises((ValueError, TypeError), match=match):
        fo.ObstacleConfig(**kw)


def test_core_rejects_non_contiguous_arrays_with_a_clear_error():
    # The public API copies views; the raw binding refuses them instead of reading wrong memory.
    g = np.zeros((10, 10), np.uint8)[:, ::2]
    with pytest.raises(ValueError, match="grid: must be C-contiguous"):
        _core.dbscan_grid_u8(g, 1.0, 1)


def test_errors_form_a_small_hierarchy():
    assert issubclass(fo.InvalidInputError, fo.FastObstacleError) and issubclass(fo.InvalidInputError, ValueError)
    assert issubclass(fo.InternalError, fo.FastObstacleError) and issubclass(fo.InternalError, RuntimeError)
    with pytest.raises(fo.InvalidInputError):
        fo.dbscan_grid(np.zeros((2, 2), np.uint8), -1.0, 1)


def test_huge_min_samples_is_all_noise_not_an_overflow():
    assert (fo.dbscan_grid(np.zeros((5, 5), np.uint8), 2.0, 2**40) == -1).all()


def test_interpreter_survives_bad_calls():
    # A separate interpreter runs a battery of bad calls; it must exit normally (no abort, no panic escape).
    code = """
import numpy as np, fastobstacle as fo
bad = [lambda: fo.dbscan_grid(np.zeros((3, 3), np.float64) * np.nan, 1, 1),
       lambda: fo.dbscan_grid(np.zeros((3, 3), np.uint8), float('nan'), 1),
       lambda: fo.ObstacleDetector().detect(np.zeros((2, 2), np.float32)),
       lambda: fo.roi_fraction(np.zeros((2, 2), bool), (0, 5, 0, 5))]
for f in bad:
    try:
        f()
    except (ValueError, TypeError):
        pass
print('alive')
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "alive", out.stderr


def test_a_rust_panic_becomes_internal_error_and_the_interpreter_lives_on():
    with pytest.raises(fo.InternalError, match="deliberate test panic"):
        _core._panic_for_tests()
    assert fo.dbscan_grid(np.zeros((2, 2), np.uint8), 1.0, 1).tolist() == [[0, 0], [0, 0]]
