"""One set of 4×4 transform helpers (geometry.transforms): the rigid fast inverse against the general one, the
rigidity check, applying a transform, and the sim using these rather than its own."""

from __future__ import annotations

import numpy as np
import pytest

import fastobstacle as fo
from fastobstacle.geometry import transforms


def _rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def _rigid(rng: np.random.Generator) -> np.ndarray:
    return fo.homogeneous(_rotation(rng), rng.normal(scale=5.0, size=3))


def test_invert_rigid_equals_the_general_inverse_on_random_rigid_transforms():
    rng = np.random.default_rng(0)
    for _ in range(200):
        T = _rigid(rng)
        Ti = fo.invert_rigid(T)
        np.testing.assert_allclose(Ti, fo.invert(T), atol=1e-12)
        np.testing.assert_allclose(Ti @ T, np.eye(4), atol=1e-12)
        np.testing.assert_array_equal(Ti[3], [0, 0, 0, 1])
        np.testing.assert_array_equal(Ti[:3, :3], T[:3, :3].T)  # the fast inverse: Rᵀ exactly
        assert transforms.is_rigid(T)


def test_invert_rigid_rejects_what_is_not_rigid():
    rng = np.random.default_rng(1)
    T = _rigid(rng)
    scaled = T.copy()
    scaled[:3, :3] *= 1.01
    with pytest.raises(fo.InvalidInputError, match="not rigid"):
        fo.invert_rigid(scaled)
    assert not transforms.is_rigid(scaled)
    # The general inverse still inverts it (it is affine).
    np.testing.assert_allclose(fo.invert(scaled) @ scaled, np.eye(4), atol=1e-12)
    sheared = T @ fo.homogeneous([[1, 0.2, 0], [0, 1, 0], [0, 0, 1]], [0, 0, 0])
    with pytest.raises(fo.InvalidInputError, match="not rigid"):
        fo.invert_rigid(sheared)
    projective = T.copy()
    projective[3] = [0, 0, 0.1, 1]
    with pytest.raises(fo.InvalidInputError, match="last row"):
        fo.invert_rigid(projective)
    with pytest.raises(fo.InvalidInputError, match="NaN"):
        fo.invert_rigid(np.full((4, 4), np.nan))
    with pytest.raises(fo.InvalidInputError, match="shape"):
        fo.invert_rigid(np.eye(3))
    # Within the tolerance is rigid; a looser tolerance can be asked for.
    nearly = T.copy()
    nearly[:3, :3] *= 1 + 1e-12
    fo.invert_rigid(nearly)
    fo.invert_rigid(scaled, tol=0.05)


def test_transform_points_is_the_homogeneous_product():
    rng = np.random.default_rng(2)
    T = _rigid(rng)
    p = rng.normal(size=(17, 3))
    want = (T @ np.c_[p, np.ones(len(p))].T).T[:, :3]
    np.testing.assert_allclose(fo.transform_points(T, p), want, atol=1e-12)
    np.testing.assert_allclose(fo.transform_points(T, p[0]), want[0], atol=1e-12)
    with pytest.raises(fo.InvalidInputError, match="points"):
        fo.transform_points(T, np.zeros((4, 2)))


def test_one_set_of_helpers_everywhere():
    from fastobstacle.geometry import camera

    assert fo.invert is fo.geometry.invert is camera.invert is transforms.invert
    assert fo.compose is camera.compose and fo.homogeneous is camera.homogeneous
    sim_geometry = pytest.importorskip("fastobstacle.sim.geometry", exc_type=ImportError)
    for name in ("invert", "transform", "apply"):
        assert not hasattr(sim_geometry, name), name
    sim = pytest.importorskip("fastobstacle.sim", exc_type=ImportError)
    assert not ({"invert", "transform", "apply"} & set(sim.__all__))
    assert getattr(sim, "invert", fo.invert) is fo.invert


def test_sim_camera_is_a_geometry_pinhole():
    sim = pytest.importorskip("fastobstacle.sim", exc_type=ImportError)
    cam = sim.CameraConfig(320, 240)
    assert cam.pinhole() == fo.Pinhole.from_fov(fo.geometry.TELLO_HFOV_DEG, 320, 240)
    np.testing.assert_array_equal(cam.K, cam.pinhole().K)
    custom = sim.CameraConfig.from_intrinsics(300.0, 310.0, 150.0, 125.0, 320, 240)
    assert custom.pinhole() == fo.Pinhole(300.0, 310.0, 150.0, 125.0, 320, 240)
    assert custom.intrinsics == (300.0, 310.0, 150.0, 125.0)
    assert sim.CameraConfig(320, 240, fx=250.0).intrinsics == (250.0, 250.0, 160.0, 120.0)  # fy follows fx
    with pytest.raises(fo.InvalidInputError, match="camera.fx"):
        sim.CameraConfig(fx=-1.0)
    with pytest.raises(fo.InvalidInputError, match="camera.cy"):
        sim.CameraConfig(cy=float("inf"))
