"""LiDAR projection: bit-exact against the NumPy (np.minimum.at) reference, conventions, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

import fastobstacle as fo
from fastobstacle.geometry.projection import ROUNDINGS


def _reference(points, T, cam, rounding, min_depth=0.0):
    """An independent statement of the contract, written out here rather than imported, so the test doesn't
    trust the package's own reference: float64 elementwise, z-buffer by np.minimum.at, lowest index on ties."""
    p = np.asarray(points)
    x, y, z = (p[:, k].astype(np.float64) for k in range(3))
    with np.errstate(all="ignore"):
        X = T[0, 0] * x + T[0, 1] * y + T[0, 2] * z + T[0, 3]
        Y = T[1, 0] * x + T[1, 1] * y + T[1, 2] * z + T[1, 3]
        Z = T[2, 0] * x + T[2, 1] * y + T[2, 2] * z + T[2, 3]
        finite = np.isfinite(X) & np.isfinite(Y) & np.isfinite(Z)
        front = finite & (Z > min_depth)
        u = cam.fx * X / Z + cam.cx
        v = cam.fy * Y / Z + cam.cy
        if rounding == "nearest":
            c, r = np.floor(u + 0.5), np.floor(v + 0.5)
        elif rounding == "floor":
            c, r = np.floor(u), np.floor(v)
        else:
            c, r = np.round(u) - 1, np.round(v) - 1
        inside = front & (c >= 0) & (c < cam.width) & (r >= 0) & (r < cam.height)
    i = np.flatnonzero(inside)
    pix = r[i].astype(np.int64) * cam.width + c[i].astype(np.int64)
    zbuf = np.full(cam.width * cam.height, np.inf)
    np.minimum.at(zbuf, pix, Z[i])
    win = Z[i] == zbuf[pix]
    idx = np.full(cam.width * cam.height, len(p), np.int64)
    np.minimum.at(idx, pix[win], i[win])
    idx[idx == len(p)] = -1
    depth = np.where(np.isinf(zbuf), 0, zbuf).astype(np.float32).reshape(cam.shape)
    counts = dict(n_points=len(p), n_nonfinite=int((~finite).sum()), n_behind=int((finite & ~front).sum()),
                  n_outside=int((front & ~inside).sum()), n_in_image=int(inside.sum()),
                  n_pixels=int(np.isfinite(zbuf).sum()))
    return depth, idx.reshape(cam.shape), counts


def _rotation(rng):
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _adversarial_case(seed):
    """A cloud built in the camera frame — frustum points, duplicates, points exactly on pixel borders and
    centres, behind the camera, at Z = 0 and Z = min_depth, NaN/inf — then expressed in a random sensor frame."""
    rng = np.random.default_rng(seed)
    kind = seed % 4
    if kind == 0:
        # Powers of two everywhere, so u = fx·X/Z + cx is exact and border points really sit on .0 / .5.
        cam = fo.Pinhole(8.0, 4.0, 16.0, 8.0, int(rng.integers(1, 40)), int(rng.integers(1, 24)))
    else:
        w, h = int(rng.integers(1, 90)), int(rng.integers(1, 60))
        cam = fo.Pinhole(float(rng.uniform(5, 80)), float(rng.uniform(5, 80)), float(rng.uniform(-2, w + 2)),
                         float(rng.uniform(-2, h + 2)), w, h)
    n = int(rng.integers(0, 400))
    Z = rng.uniform(0.5, 30.0, n)
    u = rng.uniform(-3, cam.width + 3, n)
    v = rng.uniform(-3, cam.height + 3, n)
    # Borders and centres: u, v on k/2 for integer k.
    b = rng.random(n) < 0.3
    u[b] = rng.integers(-2, 2 * cam.width + 2, b.sum()) / 2.0
    v[b] = rng.integers(-2, 2 * cam.height + 2, b.sum()) / 2.0
    Z[b] = 2.0 ** rng.integers(-1, 5, b.sum())
    X = (u - cam.cx) * Z / cam.fx
    Y = (v - cam.cy) * Z / cam.fy
    P = np.stack([X, Y, Z], 1)
    # Few distinct depths, so equal-Z ties across different points happen often.
    q = rng.random(n) < 0.2
    P[q, 2] = np.round(P[q, 2])
    if n:
        m = max(1, n // 10)
        dup = rng.integers(0, n, m)
        P = np.concatenate([P, P[dup]])                               # exact duplicates
        beh = rng.integers(0, len(P), m)
        P[beh, 2] = -np.abs(P[beh, 2]) * rng.choice([0.0, 1.0], m)    # behind the camera or Z = 0
        bad = rng.integers(0, len(P), m)
        P[bad, rng.integers(0, 3, m)] = rng.choice([np.nan, np.inf, -np.inf], m)
        rng.shuffle(P)
    min_depth = float(rng.choice([0.0, 1.0, 2.0]))
    if kind == 0:
        # Camera frame = sensor frame: keeps the exact .5 borders exact.
        T = np.eye(4)
        pts = P
    else:
        T = np.eye(4)
        T[:3, :3] = _rotation(rng)
        T[:3, 3] = rng.normal(size=3) * 3
        with np.errstate(invalid="ignore"):
            pts = (fo.invert(T) @ np.c_[P, np.ones(len(P))].T).T[:, :3]
    dtype = [np.float32, np.float64][seed % 2]
    pts = pts.astype(dtype)
    if rng.random() < 0.5:
        pts = np.c_[pts, rng.uniform(0, 1, len(pts)).astype(dtype)]   # reflectance column
    return pts, T, cam, min_depth


@pytest.mark.parametrize("rounding", ROUNDINGS)
def test_equals_numpy_reference_on_adversarial_clouds(rounding):
    cases = 0
    ties_seen = 0
    for seed in range(220):
        pts, T, cam, md = _adversarial_case(seed)
        ref_d, ref_i, ref_counts = _reference(pts, T, cam, rounding, md)
        res = fo.project_points_full(pts, T, cam, rounding=rounding, min_depth=md)
        np.testing.assert_array_equal(res.depth, ref_d, err_msg=f"seed {seed}")
        np.testing.assert_array_equal(res.index, ref_i, err_msg=f"seed {seed}")
        assert {k: getattr(res, k) for k in ref_counts} == ref_counts, f"seed {seed}"
        # The simple call gives the same depth.
        np.testing.assert_array_equal(fo.project_points(pts, T, cam, rounding=rounding, min_depth=md), ref_d)
        # The package's own NumPy reference agrees too (the benchmark uses it).
        pd, pi = fo.project_points_numpy(pts, T, cam, rounding=rounding, min_depth=md)
        np.testing.assert_array_equal(pd, ref_d)
        np.testing.assert_array_equal(pi, ref_i)
        cases += 1
        ties_seen += ref_counts["n_in_image"] - ref_counts["n_pixels"]
    assert cases >= 200
    assert ties_seen > 1000  # the clouds really do fight over pixels


def test_large_real_sized_cloud_matches():
    rng = np.random.default_rng(5)
    cam = fo.Pinhole(721.5377, 721.5377, 609.5593, 172.854, 1242, 375)
    pts = np.c_[rng.uniform(0, 70, 120_000), rng.uniform(-40, 40, 120_000), rng.uniform(-3, 2, 120_000),
                rng.uniform(0, 1, 120_000)].astype(np.float32)
    T = np.array([[0, -1, 0, 0.06], [0, 0, -1, -0.08], [1, 0, 0, -0.27], [0, 0, 0, 1.0]])
    for r in ROUNDINGS:
        d, i, _ = _reference(pts, T, cam, r)
        res = fo.project_points_full(pts, T, cam, rounding=r)
        np.testing.assert_array_equal(res.depth, d)
        np.testing.assert_array_equal(res.index, i)
        assert res.n_pixels > 10_000


def test_rounding_conventions_by_hand():
    cam = fo.Pinhole(1.0, 1.0, 0.0, 0.0, 8, 8)
    at = {}
    for r in ROUNDINGS:
        d = fo.project_points(np.array([[2.5, 1.5, 1.0]]), np.eye(4), cam, rounding=r)
        at[r] = tuple(int(a[0]) for a in np.nonzero(d))
    # (row, col) for v = 1.5, u = 2.5
    assert at["nearest"] == (2, 3)   # floor(x + 0.5): halves go up
    assert at["floor"] == (1, 2)
    assert at["kitti"] == (1, 1)     # round-half-even(1.5) = 2, (2.5) = 2; minus 1
    # Just below a half goes down under "nearest".
    d = fo.project_points(np.array([[np.nextafter(2.5, 0), 0.0, 1.0]]), np.eye(4), cam)
    assert np.nonzero(d)[1][0] == 2
    # u = -0.5 is inside under "nearest" (pixel 0 covers [-0.5, 0.5)), outside under "floor".
    p = np.array([[-0.5, 0.0, 1.0]])
    assert fo.project_points(p, np.eye(4), cam)[0, 0] == 1.0
    assert not fo.project_points(p, np.eye(4), cam, rounding="floor").any()


def test_nearest_wins_ties_lowest_index_and_drops():
    cam = fo.Pinhole(10.0, 10.0, 2.0, 2.0, 4, 4)
    pts = np.array([[0, 0, 5.0], [0, 0, 3.0], [0, 0, 3.0], [np.nan, 0, 1.0], [0, 0, -1.0], [0, 0, 1.0],
                    [50.0, 0, 2.0]])
    res = fo.project_points_full(pts, np.eye(4), cam, min_depth=1.0)
    assert res.depth[2, 2] == 3.0 and res.index[2, 2] == 1
    assert (res.depth > 0).sum() == 1 and (res.index >= 0).sum() == 1
    assert (res.n_points, res.n_nonfinite, res.n_behind, res.n_outside, res.n_in_image, res.n_pixels) == (7, 1, 2, 1, 3, 1)
    np.testing.assert_array_equal(res.sample_mask, res.depth > 0)


def test_empty_cloud_and_out_reuse():
    cam = fo.Pinhole(10.0, 10.0, 3.0, 2.0, 6, 4)
    for empty in (np.zeros((0, 3)), np.zeros((0, 4), np.float32), np.zeros(0)):
        d = fo.project_points(empty, np.eye(4), cam)
        assert d.dtype == np.float32 and d.shape == (4, 6) and not d.any()
    out = np.full((4, 6), 7.0, np.float32)
    got = fo.project_points(np.array([[0.0, 0.0, 2.0]]), np.eye(4), cam, out=out)
    assert got is out
    assert out[2, 3] == 2.0 and (out != 0).sum() == 1  # stale values cleared
    with pytest.raises(TypeError, match="out"):
        fo.project_points(np.zeros((1, 3)), np.eye(4), cam, out=np.zeros((4, 6)))
    with pytest.raises(ValueError, match="out"):
        fo.project_points(np.zeros((1, 3)), np.eye(4), cam, out=np.zeros((6, 4), np.float32))
    with pytest.raises(ValueError, match="out"):
        fo.project_points(np.zeros((1, 3)), np.eye(4), cam, out=np.zeros((4, 12), np.float32)[:, ::2])


def test_strided_and_big_endian_points():
    rng = np.random.default_rng(3)
    cam = fo.Pinhole(20.0, 20.0, 10.0, 8.0, 21, 17)
    base = np.c_[rng.normal(size=(500, 2)), rng.uniform(1, 5, 500)]
    want = fo.project_points(base, np.eye(4), cam)
    wide = np.zeros((500, 6))
    wide[:, ::2] = base
    np.testing.assert_array_equal(fo.project_points(wide[:, ::2], np.eye(4), cam), want)
    np.testing.assert_array_equal(fo.project_points(base.astype(">f8"), np.eye(4), cam), want)
    np.testing.assert_array_equal(fo.project_points(base.tolist(), np.eye(4), cam), want)


def test_bad_input():
    cam = fo.Pinhole(10.0, 10.0, 2.0, 2.0, 4, 4)
    pts = np.zeros((3, 3))
    with pytest.raises(TypeError, match="points"):
        fo.project_points(pts.astype(np.int32), np.eye(4), cam)
    with pytest.raises(ValueError, match="points"):
        fo.project_points(np.zeros((3, 2)), np.eye(4), cam)
    with pytest.raises(ValueError, match="points"):
        fo.project_points(np.zeros((3, 3, 1)), np.eye(4), cam)
    with pytest.raises(fo.InvalidInputError, match="T_cam_from_points"):
        fo.project_points(pts, np.eye(3), cam)
    T = np.eye(4)
    T[0, 3] = np.nan
    with pytest.raises(fo.InvalidInputError, match="T_cam_from_points"):
        fo.project_points(pts, T, cam)
    with pytest.raises(fo.InvalidInputError, match="singular"):
        fo.project_points(pts, np.diag([1.0, 1.0, 0.0, 1.0]), cam)
    with pytest.raises(fo.InvalidInputError, match="singular"):
        fo.project_points(pts, np.diag([1.0, 1e-20, 1.0, 1.0]), cam)
    P = np.eye(4)
    P[3, 2] = 1.0
    with pytest.raises(fo.InvalidInputError, match="last row"):
        fo.project_points(pts, P, cam)
    with pytest.raises(TypeError, match="camera"):
        fo.project_points(pts, np.eye(4), (10, 10, 2, 2, 4, 4))
    with pytest.raises(ValueError, match="rounding"):
        fo.project_points(pts, np.eye(4), cam, rounding="round")
    with pytest.raises(ValueError, match="min_depth"):
        fo.project_points(pts, np.eye(4), cam, min_depth=-1.0)
    with pytest.raises(ValueError, match="min_depth"):
        fo.project_points(pts, np.eye(4), cam, min_depth=float("nan"))
    with pytest.raises(ValueError, match="width"):
        fo.Pinhole(10.0, 10.0, 2.0, 2.0, 0, 4)
    with pytest.raises(ValueError, match="height"):
        fo.Pinhole.from_fov(90, 4, 0)
    with pytest.raises(ValueError, match="fx"):
        fo.Pinhole(0.0, 10.0, 2.0, 2.0, 4, 4)
    with pytest.raises(ValueError, match="cx"):
        fo.Pinhole(1.0, 10.0, math.inf, 2.0, 4, 4)
    with pytest.raises(ValueError, match="hfov"):
        fo.Pinhole.from_fov(180, 4, 4)
    with pytest.raises(fo.InvalidInputError):
        fo._core.project_points(pts, np.eye(4), (10.0, 10.0, 2.0, 2.0, 0, 4))
    with pytest.raises(fo.InvalidInputError, match="too large"):
        fo.project_points(pts, np.eye(4), fo.Pinhole(10.0, 10.0, 2.0, 2.0, 100_000, 100_000))


def test_pinhole_constructors_and_compose():
    cam = fo.Pinhole.from_fov(90.0, 640, 480)
    assert cam.fx == cam.fy == pytest.approx(320.0, abs=1e-12)
    assert (cam.cx, cam.cy, cam.shape) == (320.0, 240.0, (480, 640))
    # A point 45° to the right lands on the right edge u = W.
    assert cam.fx * 1.0 / 1.0 + cam.cx == pytest.approx(640.0)
    P = np.array([[721.5377, 0, 609.5593, 44.85728], [0, 721.5377, 172.854, 0.2163791], [0, 0, 1, 0.002745884]])
    k = fo.Pinhole.from_kitti_P(P, 1242, 375)
    assert (k.fx, k.fy, k.cx, k.cy) == (721.5377, 721.5377, 609.5593, 172.854)
    rng = np.random.default_rng(0)
    X = np.c_[rng.normal(size=(50, 3)) + [0, 0, 10], np.ones(50)].T
    np.testing.assert_allclose(k.K @ (fo.kitti_P_offset(P) @ X)[:3], P @ X, rtol=1e-13)
    with pytest.raises(ValueError, match="P"):
        fo.Pinhole.from_kitti_P(np.eye(3), 10, 10)
    A, B, C = (fo.homogeneous(_rotation(rng), rng.normal(size=3)) for _ in range(3))
    np.testing.assert_allclose(fo.compose(A, B, C) @ X, A @ (B @ (C @ X)), rtol=1e-12)
    np.testing.assert_allclose(fo.compose(A, fo.invert(A)), np.eye(4), atol=1e-12)
    np.testing.assert_array_equal(fo.compose(), np.eye(4))
    with pytest.raises(ValueError, match=r"transforms\[1\]"):
        fo.compose(A, np.eye(3))
    with pytest.raises(dataclasses_frozen_error()):
        cam.fx = 1.0  # type: ignore[misc]


def dataclasses_frozen_error():
    import dataclasses

    return dataclasses.FrozenInstanceError


def test_out_with_index_and_threads():
    from concurrent.futures import ThreadPoolExecutor

    rng = np.random.default_rng(11)
    cam = fo.Pinhole(30.0, 30.0, 20.0, 15.0, 40, 30)
    clouds = [np.c_[rng.normal(size=(3000, 2)) * 2, rng.uniform(0.5, 9, 3000)] for _ in range(16)]
    out = np.full(cam.shape, 3.0, np.float32)
    res = fo.project_points_full(clouds[0], np.eye(4), cam, out=out)
    assert res.depth is out
    want = [_reference(c, np.eye(4), cam, "nearest") for c in clouds]
    np.testing.assert_array_equal(out, want[0][0])
    np.testing.assert_array_equal(res.index, want[0][1])
    # Each thread has its own scratch; concurrent calls (GIL released) give the serial results.
    with ThreadPoolExecutor(4) as ex:
        got = list(ex.map(lambda c: fo.project_points_full(c, np.eye(4), cam), clouds * 4))
    for g, w in zip(got, want * 4):
        np.testing.assert_array_equal(g.depth, w[0])
        np.testing.assert_array_equal(g.index, w[1])


def test_one_return_type_per_function():
    rng = np.random.default_rng(12)
    cam = fo.Pinhole(30.0, 30.0, 20.0, 15.0, 40, 30)
    pts = np.c_[rng.normal(size=(500, 2)), rng.uniform(0.5, 9, 500)]
    depth = fo.project_points(pts, np.eye(4), cam)
    assert type(depth) is np.ndarray and depth.dtype == np.float32 and depth.shape == cam.shape
    full = fo.project_points_full(pts, np.eye(4), cam)
    assert isinstance(full, fo.Projection) and full.n_points == 500
    np.testing.assert_array_equal(full.depth, depth)
    assert fo.project_points_full is fo.geometry.project_points_full
    # The old flag is gone rather than silently changing the return type.
    with pytest.raises(TypeError, match="return_index"):
        fo.project_points(pts, np.eye(4), cam, return_index=True)  # type: ignore[call-arg]
    with pytest.raises(TypeError, match="return_index"):
        fo.project_points_full(pts, np.eye(4), cam, return_index=False)  # type: ignore[call-arg]
