"""densify (the thesis's four inputs) and rgbd stacking."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

import fastobstacle as fo


def _sparse(h=60, w=80, density=0.05, seed=0):
    rng = np.random.default_rng(seed)
    depth = rng.uniform(2, 40, (h, w)).astype(np.float32)
    return np.where(rng.random((h, w)) < density, depth, 0).astype(np.float32)


def _telea_reference(sparse, radius):
    # OpenCV itself: densify's "telea" is fastobstacle.inpaint_telea in mode "opencv", which equals it.
    return cv2.inpaint(sparse, (sparse == 0).astype(np.uint8), radius, cv2.INPAINT_TELEA)


def test_none_is_the_raw_sparse_depth():
    s = _sparse()
    s64 = s.astype(np.float64)
    s64[0, 0] = np.nan   # not a sample
    s64[0, 1] = -3.0     # not a sample either
    raw = fo.densify(s64, "none")
    assert raw.dtype == np.float32
    want = s.copy()
    want[0, :2] = 0
    np.testing.assert_array_equal(raw, want)
    assert raw is not s


def test_nearest_fills_everything_with_sample_values():
    s = _sparse(density=0.02, seed=1)
    d = fo.densify(s, "nearest")
    assert (d > 0).all()
    np.testing.assert_array_equal(d[s > 0], s[s > 0])
    assert set(np.unique(d)) <= set(np.unique(s[s > 0]))
    np.testing.assert_array_equal(d, fo.nearest_fill(s))
    np.testing.assert_array_equal(fo.densify(np.zeros((4, 4), np.float32), "nearest"), np.zeros((4, 4)))


@pytest.mark.parametrize("radius", [1, 3])
def test_telea_and_filtered_match_their_definitions(radius):
    for seed in range(4):
        s = _sparse(density=[0.05, 0.2, 0.01, 0.5][seed], seed=seed)
        t = fo.densify(s, "telea", radius)
        np.testing.assert_array_equal(t, _telea_reference(s, radius))
        np.testing.assert_array_equal(t[s > 0], s[s > 0])
        f = fo.densify(s, "telea_filtered", radius, filter_radius=3, filter_shape="disc", fill=-1.0)
        np.testing.assert_array_equal(f, fo.keep_near_samples(t, s > 0, 3, shape="disc", fill=-1.0))
        far = ~fo.near_samples_mask(s > 0, 3, shape="disc")
        np.testing.assert_array_equal(f == -1.0, far)  # telea never produces -1 from positive depths
        if seed == 2:
            assert far.any()  # 1 % density leaves pixels far from every sample
    nf = fo.densify(s, "nearest_filtered", filter_radius=2)
    np.testing.assert_array_equal(nf, fo.keep_near_samples(fo.nearest_fill(s), s > 0, 2))


def test_telea_mode_and_radius_reach_inpaint_telea():
    s = _sparse(seed=5)
    holes = (s == 0).astype(np.uint8)
    np.testing.assert_array_equal(fo.densify(s, "telea", 2, mode="fast"), fo.inpaint_telea(s, holes, 2, mode="fast"))
    assert not np.array_equal(fo.densify(s, "telea", 2, mode="fast"), fo.densify(s, "telea", 2))


def test_sample_mask_override():
    s = _sparse(seed=3)
    m = s > 20  # treat only far samples as real
    d = fo.densify(s, "nearest", sample_mask=m)
    np.testing.assert_array_equal(d, fo.nearest_fill(np.where(m, s, 0), m))
    assert d.min() > 20


def test_rgbd_uint8_scaling():
    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    depth = np.array([[0.0, -1.0, np.nan], [10.0, 40.0, 100.0]])
    x = fo.rgbd(rgb, depth, max_depth=80.0)
    assert x.shape == (2, 3, 4) and x.dtype == np.uint8
    np.testing.assert_array_equal(x[..., :3], rgb)
    # 10/80·255 = 31.875 → 32; 40/80·255 = 127.5 → 128 (half to even); 100 → clipped to 255.
    np.testing.assert_array_equal(x[..., 3], [[0, 0, 0], [32, 128, 255]])
    xf = fo.rgbd(rgb, depth, max_depth=80.0, dtype="float32")
    assert xf.dtype == np.float32
    np.testing.assert_allclose(xf[..., 3], [[0, 0, 0], [0.125, 0.5, 1.0]])
    np.testing.assert_allclose(xf[..., :3], rgb / 255.0, rtol=1e-6)
    xm = fo.rgbd(rgb, depth, min_depth=10.0, max_depth=50.0)
    np.testing.assert_array_equal(xm[..., 3], [[0, 0, 0], [0, 191, 255]])


def test_four_thesis_inputs_one_call_each():
    s = _sparse(48, 64, seed=7)
    rgb = np.random.default_rng(0).integers(0, 256, (48, 64, 3), dtype=np.uint8)
    stacks = [fo.rgbd(rgb, fo.densify(s, m)) for m in ("none", "telea", "telea_filtered")]
    assert all(x.shape == (48, 64, 4) for x in stacks)
    # The filtered input differs from the inpainted one exactly where the filter wrote -1 (→ 0).
    diff = stacks[1][..., 3] != stacks[2][..., 3]
    far = ~fo.near_samples_mask(s > 0, 3)
    assert diff.any() and not (diff & ~far).any()


def test_bad_input():
    s = _sparse()
    with pytest.raises(ValueError, match="method"):
        fo.densify(s, "bilateral")
    with pytest.raises(ValueError, match="radius"):
        fo.densify(s, "telea", 0)
    with pytest.raises(ValueError, match="radius"):
        fo.densify(s, "telea", 101)
    with pytest.raises(ValueError, match="radius"):
        fo.densify(s, "nearest_filtered", filter_radius=-2)
    with pytest.raises(TypeError, match="sparse"):
        fo.densify(s.astype(np.uint16), "nearest")
    with pytest.raises(ValueError, match="sparse"):
        fo.densify(s[None], "nearest")
    with pytest.raises(ValueError, match="sample_mask"):
        fo.densify(s, "nearest", sample_mask=np.ones((3, 3), bool))
    rgb = np.zeros(s.shape + (3,), np.uint8)
    with pytest.raises(TypeError, match="rgb"):
        fo.rgbd(rgb.astype(np.float32), s)
    with pytest.raises(ValueError, match="rgb"):
        fo.rgbd(rgb[..., :2], s)
    with pytest.raises(ValueError, match="depth"):
        fo.rgbd(rgb, s[:, 1:])
    with pytest.raises(ValueError, match="max_depth"):
        fo.rgbd(rgb, s, max_depth=0.0)
    with pytest.raises(ValueError, match="dtype"):
        fo.rgbd(rgb, s, dtype="float16")
