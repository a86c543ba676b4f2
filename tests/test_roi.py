"""fastobstacle.roi_fraction and Roi against plain NumPy slicing."""

from __future__ import annotations

import numpy as np
import pytest

import fastobstacle as fo


def test_matches_numpy_mean_on_random_masks_and_rois():
    rng = np.random.default_rng(0)
    for _ in range(300):
        h, w = int(rng.integers(1, 100)), int(rng.integers(1, 100))
        mask = rng.random((h, w)) < rng.random()
        r0 = int(rng.integers(0, h))
        r1 = int(rng.integers(r0 + 1, h + 1))
        c0 = int(rng.integers(0, w))
        c1 = int(rng.integers(c0 + 1, w + 1))
        want = mask[r0:r1, c0:c1].mean()
        assert fo.roi_fraction(mask, (r0, r1, c0, c1)) == pytest.approx(want, abs=1e-15)
        assert fo.roi_fraction(mask.astype(np.uint8) * 7, fo.Roi.cells(r0, r1, c0, c1)) == pytest.approx(want, abs=1e-15)


def test_fractions_resolve_to_the_reference_cells():
    assert fo.Roi.fractions(0.125, 0.375, 1 / 3, 2 / 3).resolve((80, 60)) == (10, 30, 20, 40)
    mask = np.zeros((80, 60), bool)
    mask[10:30, 20:30] = True
    assert fo.roi_fraction(mask, fo.Roi.fractions(0.125, 0.375, 1 / 3, 2 / 3)) == 0.5


def test_views_are_handled():
    rng = np.random.default_rng(1)
    mask = rng.random((40, 50)) < 0.3
    for v in (mask[::-1], mask.T, mask[::2, ::3]):
        assert fo.roi_fraction(v, (1, 5, 2, 9)) == pytest.approx(np.ascontiguousarray(v)[1:5, 2:9].mean())


@pytest.mark.parametrize("roi", [(0, 81, 0, 10), (0, 10, 50, 61), (5, 5, 0, 1), (3, 2, 0, 1)])
def test_roi_outside_or_empty_is_a_value_error(roi):
    with pytest.raises(ValueError, match="roi"):
        fo.roi_fraction(np.zeros((80, 60), bool), roi)


@pytest.mark.parametrize("kwargs", [dict(top=-1, bottom=2, left=0, right=1), dict(top=0.5, bottom=2.0, left=0, right=1, unit="fraction"),
                                    dict(top=0.5, bottom=1.5, left=0, right=1), dict(top=0, bottom=1, left=0, right=1, unit="pixels")])
def test_bad_roi_definitions(kwargs):
    with pytest.raises(ValueError, match="roi"):
        fo.Roi(**kwargs)


def test_mask_dtype_is_checked():
    with pytest.raises(TypeError, match="mask: dtype float64"):
        fo.roi_fraction(np.zeros((4, 4)), (0, 1, 0, 1))
    with pytest.raises(TypeError, match="roi"):
        fo.roi_fraction(np.zeros((4, 4), bool), "all")
