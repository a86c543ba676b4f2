"""fastobstacle.dbscan_grid against sklearn.cluster.DBSCAN: equal labels, numbering included (SPEC §2)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from _reference import sklearn_dbscan_grid

import fastobstacle as fo

KINDS = ("random", "smooth", "blocky", "constant", "quantized")


def make_grid(rng: np.random.Generator, shape, kind: str, dtype) -> np.ndarray:
    h, w = shape
    if kind == "random":
        g = rng.uniform(0, 255, shape)
    elif kind == "smooth":
        g = rng.uniform(0, 255, (max(2, h // 8), max(2, w // 8)))
        g = cv2.resize(g, (w, h), interpolation=cv2.INTER_CUBIC) + rng.normal(0, 2, shape)
    elif kind == "blocky":
        bh, bw = int(rng.integers(1, max(2, h // 2) + 1)), int(rng.integers(1, max(2, w // 2) + 1))
        small = rng.integers(0, 6, (-(-h // bh), -(-w // bw))) * 40.0
        g = np.kron(small, np.ones((bh, bw)))[:h, :w]
    elif kind == "quantized":
        g = rng.integers(0, 32, shape) * 4.0
    else:
        g = np.full(shape, float(rng.integers(0, 256)))
    g = np.clip(g, 0, 255)
    if dtype == np.uint8:
        return g.astype(np.uint8)
    if kind in ("blocky", "quantized", "constant"):
        # Dyadic values: features and distances are exact in both implementations.
        return (np.round(g * 4) / 4).astype(np.float32)
    return g.astype(np.float32)


def cases(n: int, seed: int):
    rng = np.random.default_rng(seed)
    for i in range(n):
        kind = KINDS[i % len(KINDS)]
        dtype = np.uint8 if (i // len(KINDS)) % 2 == 0 else np.float32
        h, w = int(rng.integers(1, 41)), int(rng.integers(1, 41))
        eps = float(rng.uniform(0.5, 8.0))
        # 1..30, but not so large that a small grid can only be noise.
        min_samples = int(rng.integers(1, min(30, max(1, h * w // 3)) + 1))
        cs = (float(rng.choice([1.0, 2.0, 0.5, 1.5, 0.7])), float(rng.choice([1.0, 2.0, 0.5, 1.3])))
        vs = float(rng.choice([1.0, 0.5, 2.0, 0.1, 0.03, 0.0]))
        if kind == "random":
            vs = float(rng.choice([0.05, 0.02, 0.1]))  # otherwise uniform noise is all noise points
        yield i, make_grid(rng, (h, w), kind, dtype), eps, min_samples, cs, vs


@pytest.mark.parametrize("chunk", range(10))
def test_matches_sklearn_on_1000_small_grids(chunk):
    n_clustered = 0
    for i, grid, eps, ms, cs, vs in cases(1000, seed=1234):
        if i // 100 != chunk:
            continue
        ours = fo.dbscan_grid(grid, eps, ms, coord_scale=cs, value_scale=vs)
        ref = sklearn_dbscan_grid(grid, eps, ms, cs, vs)
        assert ours.dtype == np.int32 and ours.shape == grid.shape
        np.testing.assert_array_equal(ours, ref, err_msg=f"case {i}: {grid.dtype} {grid.shape} eps={eps} ms={ms} cs={cs} vs={vs}")
        n_clustered += int(ours.max() >= 1)
    # The cases must exercise several clusters, not just all-noise or all-one-cluster.
    assert n_clustered >= 10


@pytest.mark.parametrize(
    "shape,eps,ms,cs,kind,dtype",
    [
        ((80, 60), 5.0, 10, (2.0, 2.0), "smooth", np.uint8),  # the reference grid and parameters
        ((80, 60), 5.0, 10, (2.0, 2.0), "blocky", np.uint8),
        ((160, 120), 5.0, 10, (2.0, 2.0), "smooth", np.uint8),
        ((120, 160), 3.0, 5, (1.0, 1.0), "smooth", np.float32),
        ((320, 240), 5.0, 10, (2.0, 2.0), "smooth", np.uint8),
        ((240, 320), 8.0, 30, (2.0, 2.0), "blocky", np.float32),
        ((1, 1), 0.5, 1, (1.0, 1.0), "constant", np.uint8),
        ((1, 300), 2.0, 3, (1.0, 1.0), "smooth", np.float32),
        ((200, 1), 2.0, 3, (1.0, 1.0), "random", np.uint8),
    ],
)
def test_matches_sklearn_on_large_and_degenerate_grids(shape, eps, ms, cs, kind, dtype):
    rng = np.random.default_rng(hash((shape, kind)) % 2**32)
    grid = make_grid(rng, shape, kind, dtype)
    np.testing.assert_array_equal(fo.dbscan_grid(grid, eps, ms, coord_scale=cs), sklearn_dbscan_grid(grid, eps, ms, cs))


def test_numbering_follows_first_core_cell_and_border_goes_to_lower_cluster():
    # Two flat plateaus joined by a ramp cell that is a border point of both.
    grid = np.array([[0, 0, 0, 5, 10, 10, 10]], dtype=np.uint8)
    labels = fo.dbscan_grid(grid, eps=5.0, min_samples=3, value_scale=1.0)
    np.testing.assert_array_equal(labels, sklearn_dbscan_grid(grid, 5.0, 3))
    assert labels[0, 0] == 0 and labels[0, -1] == 1


def test_inclusive_radius():
    # Distance exactly eps is a neighbour (sklearn: d <= eps).
    grid = np.array([[0, 3]], dtype=np.uint8)  # distance sqrt(1 + 9) = sqrt(10)
    eps = float(np.sqrt(10.0))
    np.testing.assert_array_equal(fo.dbscan_grid(grid, eps, 2), sklearn_dbscan_grid(grid, eps, 2))
    assert (fo.dbscan_grid(grid, np.nextafter(eps, 0), 2) == -1).all()


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32, np.float64])
def test_every_accepted_dtype(dtype):
    rng = np.random.default_rng(7)
    grid = (make_grid(rng, (30, 25), "blocky", np.uint8)).astype(dtype)
    np.testing.assert_array_equal(fo.dbscan_grid(grid, 4.0, 6), sklearn_dbscan_grid(grid, 4.0, 6))


def test_views_give_the_same_labels_as_their_copies():
    rng = np.random.default_rng(3)
    base = make_grid(rng, (60, 80), "smooth", np.uint8)
    for view in (base[::-1], base[:, ::-1], base[::2, 1::3], base.T, np.asfortranarray(base), base.astype(">f4")):
        np.testing.assert_array_equal(fo.dbscan_grid(view, 3.0, 5), sklearn_dbscan_grid(np.ascontiguousarray(view), 3.0, 5))


def test_empty_grid_gives_empty_labels():
    out = fo.dbscan_grid(np.zeros((0, 5), np.uint8), 1.0, 1)
    assert out.shape == (0, 5) and out.dtype == np.int32


@pytest.mark.parametrize(
    "eps,cs,vs",
    [
        (1e20, (1.0, 1.0), 1.0),  # eps / coord_scale ≥ 2⁶⁴: the window used to wrap to the centre cell only
        (5.0, (1e-19, 1e-19), 1.0),  # the natural way to ask for value-only clustering
        (5.0, (1e-19, 1.0), 1.0),  # one axis only
        (1e300, (1e-300, 1e-300), 1e-300),
    ],
)
def test_matches_sklearn_at_extreme_eps_over_coord_scale(eps, cs, vs):
    const = np.full((4, 5), 7, np.uint8)
    two_levels = np.array([[0, 0, 200, 200, 0]] * 4, np.uint8)
    for grid in (const, two_levels):
        ours = fo.dbscan_grid(grid, eps, 2, coord_scale=cs, value_scale=vs)
        np.testing.assert_array_equal(ours, sklearn_dbscan_grid(grid, eps, 2, cs, vs), err_msg=f"{grid} eps={eps} cs={cs}")
    # A constant grid is one cluster whatever the scale (review finding 3: it used to be all noise).
    assert (fo.dbscan_grid(const, eps, 2, coord_scale=cs, value_scale=vs) == 0).all()
