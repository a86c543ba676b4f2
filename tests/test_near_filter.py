"""keep_near_samples / near_samples_mask / nearest_fill: exact against SciPy."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

import fastobstacle as fo


def _structure(radius, shape):
    d = np.arange(-radius, radius + 1)
    if shape == "square":
        return np.ones((2 * radius + 1,) * 2, bool)
    return (d[:, None] ** 2 + d[None, :] ** 2) <= radius * radius


def _cases():
    rng = np.random.default_rng(42)
    for i in range(160):
        h, w = int(rng.integers(1, 70)), int(rng.integers(1, 70))
        density = float(rng.choice([0.0, 0.001, 0.01, 0.05, 0.3, 0.9, 1.0]))
        mask = rng.random((h, w)) < density
        if i % 7 == 0:
            mask[:, int(rng.integers(0, w))] = True   # a whole column of samples
        if i % 11 == 0:
            mask[[0, -1], :] = False
            mask[:, [0, -1]] = True                     # samples only on the borders
        yield mask, int(rng.integers(0, 12)), rng


@pytest.mark.parametrize("shape", ["square", "disc"])
def test_equals_scipy_binary_dilation(shape):
    n = 0
    for mask, radius, rng in _cases():
        want = ndimage.binary_dilation(mask, structure=_structure(radius, shape)) if radius else mask
        np.testing.assert_array_equal(fo.near_samples_mask(mask, radius, shape=shape), want)
        dense = rng.normal(size=mask.shape).astype(rng.choice([np.float32, np.float64]))
        got = fo.keep_near_samples(dense, mask, radius, shape=shape, fill=-1.0)
        assert got.dtype == dense.dtype
        np.testing.assert_array_equal(got, np.where(want, dense, dense.dtype.type(-1.0)))
        n += 1
    assert n >= 150


def test_disc_and_square_differ_where_they_should():
    mask = np.zeros((9, 9), bool)
    mask[4, 4] = True
    sq = fo.near_samples_mask(mask, 3, shape="square")
    disc = fo.near_samples_mask(mask, 3, shape="disc")
    assert sq.sum() == 49
    assert disc.sum() == 29          # lattice points with dr² + dc² ≤ 9
    assert sq[1, 1] and not disc[1, 1]
    assert disc[1, 4] and disc[4, 7] and disc[2, 2] and not disc[1, 2]  # 4+4 = 8 ≤ 9 < 9+4


def test_large_radius_and_thesis_default():
    rng = np.random.default_rng(1)
    mask = rng.random((240, 320)) < 0.03
    for shape in ("square", "disc"):
        for r in (3, 40):
            want = ndimage.binary_dilation(mask, structure=_structure(r, shape))
            np.testing.assert_array_equal(fo.near_samples_mask(mask, r, shape=shape), want)
        assert fo.near_samples_mask(mask, 500, shape=shape).all()
    dense = rng.uniform(1, 9, mask.shape).astype(np.float32)
    default = fo.keep_near_samples(dense, mask)  # radius 3, square, -1.0
    np.testing.assert_array_equal(default, fo.keep_near_samples(dense, mask, 3, shape="square", fill=-1.0))
    assert (default == -1.0).any() and (default == dense).any()


def test_mask_dtypes_and_fill():
    mask = np.zeros((5, 5), np.uint8)
    mask[2, 2] = 7
    dense = np.arange(25, dtype=np.float64).reshape(5, 5)
    a = fo.keep_near_samples(dense, mask, 1, fill=np.nan)
    b = fo.keep_near_samples(dense, mask.astype(bool), 1, fill=np.nan)
    c = fo.keep_near_samples(dense, mask.astype(np.int64) * -3, 1, fill=np.nan)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)
    assert np.isnan(a).sum() == 16 and a[1, 1] == 6.0
    assert not fo.near_samples_mask(np.zeros((3, 4), bool), 5).any()


def test_nearest_fill_takes_a_nearest_sample():
    rng = np.random.default_rng(9)
    for _ in range(60):
        h, w = int(rng.integers(1, 50)), int(rng.integers(1, 50))
        mask = rng.random((h, w)) < rng.choice([0.002, 0.02, 0.2])
        values = rng.uniform(1, 50, (h, w)).astype(np.float32)
        sparse = np.where(mask, values, 0).astype(np.float32)
        got = fo.nearest_fill(sparse)
        if not mask.any():
            assert not got.any()
            continue
        ri, ci = ndimage.distance_transform_edt(~mask, return_distances=False, return_indices=True)
        # Ties may pick a different sample than SciPy; the distance to the chosen one must be the minimum,
        # and the value must be that sample's.
        rows, cols = np.indices(mask.shape)
        best2 = (rows - ri) ** 2 + (cols - ci) ** 2
        # Recover which sample was chosen: values are distinct floats, so look them up.
        pos = {float(v): divmod(i, w) for i, v in enumerate(sparse.ravel()) if v > 0}
        assert len(pos) == mask.sum()
        chosen = np.array([pos[float(v)] for v in got.ravel()]).reshape(h, w, 2)
        d2 = (rows - chosen[..., 0]) ** 2 + (cols - chosen[..., 1]) ** 2
        np.testing.assert_array_equal(d2, best2)
        np.testing.assert_array_equal(got[mask], sparse[mask])


def test_bad_input():
    dense = np.zeros((4, 5), np.float32)
    mask = np.zeros((4, 5), bool)
    with pytest.raises(TypeError, match="dense"):
        fo.keep_near_samples(dense.astype(np.int32), mask)
    with pytest.raises(TypeError, match="sample_mask"):
        fo.keep_near_samples(dense, mask.astype(np.float32))
    with pytest.raises(ValueError, match="sample_mask"):
        fo.keep_near_samples(dense, np.zeros((5, 4), bool))
    with pytest.raises(ValueError, match="radius"):
        fo.keep_near_samples(dense, mask, -1)
    with pytest.raises(ValueError, match="radius"):
        fo.keep_near_samples(dense, mask, 1 << 21)
    with pytest.raises(TypeError, match="radius"):
        fo.keep_near_samples(dense, mask, 1.5)
    with pytest.raises(ValueError, match="shape"):
        fo.keep_near_samples(dense, mask, 1, shape="circle")
    with pytest.raises(ValueError, match="dense"):
        fo.keep_near_samples(np.zeros((2, 2, 2), np.float32), mask)
    with pytest.raises(TypeError, match="fill"):
        fo.keep_near_samples(dense, mask, fill="x")


def test_empty_and_non_contiguous_inputs():
    assert fo.keep_near_samples(np.zeros((0, 5), np.float32), np.zeros((0, 5), bool)).shape == (0, 5)
    assert fo.near_samples_mask(np.zeros((3, 0), bool), 2, shape="disc").shape == (3, 0)
    rng = np.random.default_rng(2)
    mask = rng.random((40, 50)) < 0.05
    dense = rng.normal(size=(40, 50))
    want = fo.keep_near_samples(dense, mask, 2, shape="disc")
    np.testing.assert_array_equal(fo.keep_near_samples(np.asfortranarray(dense), np.asfortranarray(mask), 2, shape="disc"), want)
    np.testing.assert_array_equal(fo.keep_near_samples(dense.T.copy().T, mask[:, ::-1][:, ::-1], 2, shape="disc"), want)
