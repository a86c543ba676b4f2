"""The shipped Sparse-to-Dense network (fastobstacle.depth.s2d) and densify's "s2d" methods."""

from __future__ import annotations

import numpy as np
import pytest

import fastobstacle as fo
from fastobstacle._onnx import packaged
from fastobstacle.depth.s2d import SparseToDense, default_model
from fastobstacle.io.samples import load_drone_frames


@pytest.fixture(scope="module")
def frame():
    s = load_drone_frames()
    i = 3
    sparse = fo.project_points(s.points[i], s.T_cam_from_lidar, s.pinhole(), rounding="floor")
    return s.rgb[i], sparse


def test_shipped_model_is_small_and_fully_convolutional():
    import onnxruntime as ort

    p = packaged("s2d")
    assert p.is_file() and p.stat().st_size < 1e6
    shape = ort.InferenceSession(str(p), providers=["CPUExecutionProvider"]).get_inputs()[0].shape
    assert shape[1] == 5 and not isinstance(shape[2], int) and not isinstance(shape[3], int)


def test_s2d_fills_in_held_out_lidar_samples(frame):
    # the trained network predicts the depth of LiDAR samples it was not given far better than a constant
    rgb, sparse = frame
    mask = sparse > 0
    rng = np.random.default_rng(0)
    keep = mask & (rng.random(mask.shape) < 0.5)
    held = mask & ~keep
    dense = fo.densify(np.where(keep, sparse, 0).astype(np.float32), "s2d", rgb=rgb)
    err = np.abs(dense[held] - sparse[held])
    baseline = np.abs(np.median(sparse[keep]) - sparse[held])
    assert dense.dtype == np.float32 and dense.shape == sparse.shape
    assert np.median(err) < 0.5 and err.mean() < 0.5 * baseline.mean()


def test_s2d_any_size_and_bad_input(frame):
    rgb, sparse = frame
    net = default_model()
    crop = net.predict(rgb[:101, :77].copy(), sparse[:101, :77].copy())  # padded to a multiple of 8 inside
    assert crop.shape == (101, 77) and np.isfinite(crop).all()
    with pytest.raises(fo.InvalidInputError, match="rgb"):
        fo.densify(sparse, "s2d")
    with pytest.raises(TypeError, match="model"):
        fo.densify(sparse, "s2d", rgb=rgb, model="s2d.onnx")
    with pytest.raises(fo.InvalidInputError, match="sparse: expected shape"):
        net.predict(rgb, sparse[:10])
    with pytest.raises(TypeError, match="rgb: dtype"):
        net.predict(rgb.astype(np.float32), sparse)
    with pytest.raises(FileNotFoundError, match="path"):
        SparseToDense.from_onnx("no-such-model.onnx")




def test_s2d_filtered_is_s2d_near_samples(frame):
    rgb, sparse = frame
    dense = fo.densify(sparse, "s2d", rgb=rgb)
    kept = fo.densify(sparse, "s2d_filtered", rgb=rgb, filter_radius=2, fill=-2.0)
    np.testing.assert_array_equal(kept, fo.keep_near_samples(dense, sparse > 0, 2, fill=-2.0))
    assert (kept == -2.0).any() and (kept > 0).any()


def test_s2d_ignores_what_the_mask_says_is_no_sample(frame):
    # non-sample pixels hold no depth whatever the array says there (densify's rule for every method)
    rgb, sparse = frame
    noisy = np.where(sparse > 0, sparse, np.float32(123.0)).astype(np.float32)
    np.testing.assert_array_equal(fo.densify(noisy, "s2d", rgb=rgb, sample_mask=sparse > 0),
                                  fo.densify(sparse, "s2d", rgb=rgb))
