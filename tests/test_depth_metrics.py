"""Depth metrics (SPEC §3) on cases small enough to check by hand, alignment, and the baselines."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fastobstacle.depth.metrics import DepthMetrics, constant_baseline, depth_metrics, floor_prior_baseline


def test_hand_computed_values():
    gt = np.array([[1.0, 2.0], [4.0, 8.0]])
    pred = np.array([[1.0, 2.6], [3.0, 16.0]])  # ratios 1, 1.3, 1.333, 2
    m = depth_metrics(pred, gt)
    assert m["delta1"] == 0.25
    assert m["delta2"] == 0.75  # 1.3 and 1.333 < 1.5625
    assert m["delta3"] == 0.75  # 2 > 1.953
    assert m["rel"] == pytest.approx((0 + 0.3 + 0.25 + 1.0) / 4)
    assert m["rel_swapped"] == pytest.approx((0 + 0.6 / 2.6 + 1 / 3 + 0.5) / 4)
    assert m["rms"] == pytest.approx(math.sqrt((0 + 0.36 + 1 + 64) / 4))
    assert m["log10"] == pytest.approx(np.mean(np.abs(np.log10(pred) - np.log10(gt))))
    assert m["pixels"] == 4


def test_invalid_ground_truth_is_ignored_and_images_pool_pixels():
    gt = np.array([[1.0, np.nan, 0.0, 2.0]])
    pred = np.array([[2.0, 5.0, 5.0, 2.0]])
    m = depth_metrics(pred, gt)
    assert m["pixels"] == 2 and m["rel"] == pytest.approx(0.5)
    acc = DepthMetrics()
    acc.update(np.array([[2.0]]), np.array([[1.0]]))
    acc.update(np.array([[1.0, 1.0, 1.0]]), np.array([[1.0, 1.0, 1.0]]))
    assert acc.result()["rel"] == pytest.approx(0.25)  # 4 pixels pooled, not the mean of per-image means


def test_alignment_recovers_scale_and_shift():
    rng = np.random.default_rng(0)
    gt = rng.uniform(1, 5, (30, 40))
    assert depth_metrics(gt * 3.7, gt, align="median")["rel"] < 1e-9
    assert depth_metrics(gt * 0.4 + 1.2, gt, align="scale_shift")["rel"] < 1e-9
    inv = 1 / gt
    assert depth_metrics(1 / (inv * 2 + 0.1), gt, align="scale_shift_inverse")["rel"] < 1e-9
    assert depth_metrics(gt * 3.7, gt)["delta1"] == 0.0


def test_prediction_of_another_size_is_resized():
    gt = np.full((40, 60), 2.0)
    assert depth_metrics(np.full((20, 30), 2.0), gt)["rms"] == 0.0


def test_bad_arguments():
    with pytest.raises(ValueError, match="align"):
        DepthMetrics(align="mean")
    with pytest.raises(ValueError, match="no valid"):
        depth_metrics(np.ones((2, 2)), np.full((2, 2), np.nan))
    with pytest.raises(ValueError, match="2-D"):
        depth_metrics(np.ones(4), np.ones(4))


def test_floor_prior_geometry():
    z = floor_prior_baseline((240, 320), camera_height=1.0, max_depth=10.0)
    f = 160 / math.tan(math.radians(82.6) / 2)
    # Bottom row: ray slope (239.5 - 120) / f; depth where it meets the floor 1 m below.
    assert z[-1, 0] == pytest.approx(f / 119.5, rel=1e-5)
    assert (z[:120] == 10.0).all()  # at and above the horizon
    assert np.all(np.diff(z[120:, 0]) <= 0)  # nearer toward the bottom
    assert (constant_baseline((3, 4), 2.5) == 2.5).all()
