"""fastobstacle.inpaint_telea against cv2.inpaint(..., cv2.INPAINT_TELEA), and fast mode against ground truth."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy import ndimage

import fastobstacle as fo
from _scenes import depth_scene
from fastobstacle import InvalidInputError

CV_MAJOR = int(cv2.__version__.split(".")[0])
DTYPES = ("u8", "u16", "f32", "u8c3")

# float32 tolerance stated in the docstring: |ours - cv2| <= F32_RTOL * max(1, |cv2|).
F32_RTOL = 1e-5


# ---------------------------------------------------------------------------------------------- inputs


def make_image(kind: str, h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """Random content of a dtype: half noise over the full range (saturation, big gradients), half smooth."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    smooth = 0.5 + 0.25 * np.sin(yy / (1 + rng.random() * 6)) + 0.25 * np.cos(xx / (1 + rng.random() * 9))
    noisy = rng.random() < 0.5
    base = rng.random((h, w)) if noisy else smooth
    if kind == "u8":
        return (base * 255.999).astype(np.uint8)
    if kind == "u16":
        return (base * 65535.999).astype(np.uint16)
    if kind == "f32":
        scale = rng.choice([1.0, 80.0, 5000.0])  # unit-ish, metres, millimetres
        return (base * scale).astype(np.float32)
    chans = [base, smooth[::-1], rng.random((h, w))]
    return (np.dstack(chans) * 255.999).astype(np.uint8)


def lidar_mask(h: int, w: int, rng: np.random.Generator, known: float = 0.05) -> np.ndarray:
    """~95 % unknown: a few scan lines with dropouts plus scattered returns, as a projected LiDAR frame."""
    m = np.ones((h, w), np.uint8)
    step = max(2, int(rng.integers(3, 8)))
    rows = np.arange(int(rng.integers(0, step)), h, step)
    for r in rows:
        keep = rng.random(w) < known * step * 0.6
        m[r, keep] = 0
    m[rng.random((h, w)) < known * 0.4] = 0
    return m


def mask_cases() -> list[tuple[str, int, int, int, int]]:
    """(family, h, w, radius, seed) covering the SPEC's list: borders, whole rows/cols, holes, LiDAR."""
    cases = []
    sizes = [(7, 13), (31, 17), (16, 16), (23, 41), (48, 33), (2, 9), (9, 2), (2, 2)]
    fams = ["random05", "random50", "random95", "lidar", "top", "bottom", "left", "right", "frame", "corners",
            "rows", "cols", "rowscols", "hole", "block", "cross"]
    seed = 0
    for fam in fams:
        for h, w in (sizes[:5] if fam not in ("random50", "corners", "hole") else sizes):
            radius = 1 + seed % 10  # every radius 1..10 with every dtype and most families
            cases.append((fam, h, w, radius, seed))
            seed += 1
    return cases


def build_mask(fam: str, h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    m = np.zeros((h, w), np.uint8)
    if fam.startswith("random"):
        m[rng.random((h, w)) < int(fam[6:]) / 100] = 1
    elif fam == "lidar":
        m = lidar_mask(h, w, rng)
    elif fam in ("top", "bottom", "left", "right", "frame"):
        k = int(rng.integers(1, 3))
        if fam in ("top", "frame"):
            m[:k] = 1
        if fam in ("bottom", "frame"):
            m[-k:] = 1
        if fam in ("left", "frame"):
            m[:, :k] = 1
        if fam in ("right", "frame"):
            m[:, -k:] = 1
        m[rng.random((h, w)) < 0.1] = 1
    elif fam == "corners":
        m[0, 0] = m[0, -1] = m[-1, 0] = m[-1, -1] = 1
    elif fam in ("rows", "cols", "rowscols"):
        if fam in ("rows", "rowscols"):
            m[rng.choice(h, size=max(1, h // 4), replace=False)] = 1
        if fam in ("cols", "rowscols"):
            m[:, rng.choice(w, size=max(1, w // 4), replace=False)] = 1
    elif fam == "hole":
        m[int(rng.integers(0, h)), int(rng.integers(0, w))] = 1
    elif fam == "block":
        y, x = int(rng.integers(0, h)), int(rng.integers(0, w))
        m[y : y + int(rng.integers(2, h + 1)), x : x + int(rng.integers(2, w + 1))] = 1
    elif fam == "cross":
        m[h // 2, :] = 1
        m[:, w // 2] = 1
    return m


def cv2_ref(img: np.ndarray, mask: np.ndarray, radius: float) -> np.ndarray:
    return cv2.inpaint(img, mask, radius, cv2.INPAINT_TELEA)


def assert_matches_cv2(img: np.ndarray, mask: np.ndarray, radius: float, got: np.ndarray) -> None:
    ref = cv2_ref(img, mask, radius)
    assert got.dtype == ref.dtype and got.shape == ref.shape
    if img.dtype == np.float32:
        err = np.abs(got.astype(np.float64) - ref) / np.maximum(1.0, np.abs(ref.astype(np.float64)))
        assert err.max(initial=0.0) <= F32_RTOL, f"float32 relative error {err.max()}"
        if CV_MAJOR >= 5:  # the version this implementation was verified bit-exact against
            np.testing.assert_array_equal(got, ref)
    else:
        bad = np.argwhere(got != ref)
        assert bad.size == 0, f"{len(bad)} pixels differ, first at {bad[0].tolist()}: {got[tuple(bad[0])]} vs {ref[tuple(bad[0])]}"


# ------------------------------------------------------------------------------------------- parity


PARITY = [(fam, h, w, r, seed, dt) for (fam, h, w, r, seed) in mask_cases() for dt in DTYPES]


def _case_id(c: tuple) -> str:
    fam, h, w, r, seed, dt = c
    return f"{dt}-{fam}-{h}x{w}-r{r}-s{seed}"


def test_parity_case_count() -> None:
    # The issue asks for at least 300 cases; keep the generator honest.
    assert len(PARITY) >= 300


@pytest.mark.parametrize("case", PARITY, ids=[_case_id(c) for c in PARITY])
def test_opencv_mode_matches_cv2(case: tuple) -> None:
    fam, h, w, radius, seed, dt = case
    rng = np.random.default_rng(1000 + seed * 7 + DTYPES.index(dt))
    img = make_image(dt, h, w, rng)
    mask = build_mask(fam, h, w, rng)
    got = fo.inpaint_telea(img, mask, radius)
    assert_matches_cv2(img, mask, radius, got)


@pytest.mark.parametrize("dt", DTYPES)
@pytest.mark.parametrize("radius", [1, 3])
def test_opencv_mode_matches_cv2_on_a_lidar_frame(dt: str, radius: int) -> None:
    # A realistic size, so that long marches (error accumulation, queue ties) are covered too.
    rng = np.random.default_rng(radius * 10 + DTYPES.index(dt))
    h, w = 187, 241
    img = make_image(dt, h, w, rng)
    mask = lidar_mask(h, w, rng)
    assert 0.93 < mask.mean() < 0.97
    assert_matches_cv2(img, mask, radius, fo.inpaint_telea(img, mask, radius))


@pytest.mark.parametrize("dt", DTYPES)
@pytest.mark.parametrize("radius", range(1, 11))
def test_opencv_mode_matches_cv2_at_every_radius_on_lidar_masks(dt: str, radius: int) -> None:
    rng = np.random.default_rng(300 + radius * 4 + DTYPES.index(dt))
    img = make_image(dt, 45, 61, rng)
    mask = lidar_mask(45, 61, rng)
    assert_matches_cv2(img, mask, radius, fo.inpaint_telea(img, mask, radius))


@pytest.mark.parametrize("radius", [0, 0.4, 1.5, 2.5, 3.49, 3.5, 100])
def test_radius_is_rounded_like_cv2(radius: float) -> None:
    rng = np.random.default_rng(5)
    img = make_image("u8", 25, 30, rng)
    mask = build_mask("random50", 25, 30, rng)
    assert_matches_cv2(img, mask, radius, fo.inpaint_telea(img, mask, radius))


def test_empty_and_full_masks_return_the_input() -> None:
    rng = np.random.default_rng(3)
    img = make_image("f32", 12, 9, rng)
    for m in (np.zeros((12, 9), np.uint8), np.ones((12, 9), np.uint8)):
        for mode in ("opencv", "fast"):
            np.testing.assert_array_equal(fo.inpaint_telea(img, m, 2, mode=mode), img)
        np.testing.assert_array_equal(cv2_ref(img, m, 2), img)


def test_mask_bool_and_any_nonzero_value_mean_fill() -> None:
    rng = np.random.default_rng(4)
    img = make_image("u8", 20, 20, rng)
    m = build_mask("random50", 20, 20, rng)
    ref = cv2_ref(img, m, 2)
    np.testing.assert_array_equal(fo.inpaint_telea(img, m.astype(bool), 2), ref)
    np.testing.assert_array_equal(fo.inpaint_telea(img, m * 173, 2), ref)


def test_views_with_any_strides_give_the_contiguous_result() -> None:
    rng = np.random.default_rng(6)
    big = make_image("f32", 40, 50, rng)
    big_c3 = make_image("u8c3", 40, 50, rng)
    mbig = build_mask("random50", 40, 50, rng)
    views = [
        (big[::-1], mbig[::-1]),
        (big[:, ::-2], mbig[:, ::-2]),
        (np.asfortranarray(big), np.asfortranarray(mbig)),
        (big[5:30:3, 2:45:2], mbig[5:30:3, 2:45:2].astype(bool)),
        (big_c3[::-1, ::2], mbig[::-1, ::2]),
        (big_c3[:, :, ::-1], mbig),  # BGR <-> RGB flip, negative channel stride
    ]
    for img, m in views:
        got = fo.inpaint_telea(img, m, 3)
        assert_matches_cv2(np.ascontiguousarray(img), np.ascontiguousarray(m).astype(np.uint8), 3, got)


def test_big_endian_input_is_read_by_value() -> None:
    rng = np.random.default_rng(7)
    img = make_image("u16", 15, 18, rng)
    m = build_mask("random50", 15, 18, rng)
    got = fo.inpaint_telea(img.astype(">u2"), m, 2)
    assert_matches_cv2(img, m, 2, got)


@pytest.mark.parametrize("shape", [(1, 9), (9, 1), (1, 1)])
@pytest.mark.parametrize("mode", ["opencv", "fast"])
def test_single_row_or_column_images_are_filled_safely(shape: tuple[int, int], mode: str) -> None:
    rng = np.random.default_rng(8)
    img = make_image("f32", *shape, rng)
    m = np.zeros(shape, np.uint8)
    m.flat[len(m.flat) // 2] = 1
    out = fo.inpaint_telea(img, m, 2, mode=mode)
    assert np.isfinite(out).all()
    np.testing.assert_array_equal(out[m == 0], img[m == 0])


# ---------------------------------------------------------------------------------------- fast mode




def nearest_fill(img: np.ndarray, mask: np.ndarray) -> np.ndarray:
    _, (iy, ix) = ndimage.distance_transform_edt(mask != 0, return_indices=True)
    return img[iy, ix]


def fill_errors(truth: np.ndarray, known_fraction: float, radius: int, seed: int) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    mask = (rng.random(truth.shape) >= known_fraction).astype(np.uint8)
    sparse = np.where(mask == 0, truth, 0).astype(np.float32)
    out = {
        "fast": fo.inpaint_telea(sparse, mask, radius, mode="fast"),
        "opencv": fo.inpaint_telea(sparse, mask, radius, mode="opencv"),
        "cv2": cv2_ref(sparse, mask, radius),
        "nearest": nearest_fill(sparse, mask),
    }
    sel = mask != 0
    return {k: float(np.abs(v[sel].astype(np.float64) - truth[sel]).mean()) for k, v in out.items()}


@pytest.mark.parametrize("radius", [1, 3])
def test_fast_mode_is_more_accurate_than_opencv_on_metric_depth(radius: int) -> None:
    truth = depth_scene(240, 320)
    e = fill_errors(truth, 0.05, radius, seed=radius)
    assert e["opencv"] == e["cv2"]  # the opencv mode is cv2, bias included
    # SPEC §6: the unit nudge costs cv2 about half a metre on metric depth; the fast mode must not pay it.
    assert e["opencv"] > 0.3
    assert e["fast"] < 0.5 * e["opencv"], e
    # A weighted mean of nearby samples beats copying the single nearest sample on a smooth field.
    assert e["fast"] < e["nearest"], e


def test_fast_mode_accuracy_does_not_depend_on_the_unit() -> None:
    # Same scene in metres and in millimetres: fast-mode errors scale with the unit (no additive bias).
    truth_m = depth_scene(120, 160)
    e_m = fill_errors(truth_m, 0.05, 1, seed=9)
    e_mm = fill_errors(truth_m * 1000.0, 0.05, 1, seed=9)
    assert e_mm["fast"] == pytest.approx(1000.0 * e_m["fast"], rel=1e-3)
    # cv2 is accurate on millimetres (the nudge is 1 mm there) but not on metres.
    assert e_mm["cv2"] < 1000.0 * e_m["cv2"] * 0.5


@pytest.mark.parametrize("dt", DTYPES)
@pytest.mark.parametrize("radius", [1, 2, 5])
def test_fast_mode_fills_with_convex_combinations_of_known_values(dt: str, radius: int) -> None:
    rng = np.random.default_rng(20 + radius)
    img = make_image(dt, 37, 29, rng)
    mask = build_mask("random95", 37, 29, rng)
    out = fo.inpaint_telea(img, mask, radius, mode="fast")
    assert out.dtype == img.dtype and out.shape == img.shape
    known = mask == 0
    np.testing.assert_array_equal(out[known], img[known])
    # Every weight is positive, so each filled value lies within the range of the known values (up to
    # float32 rounding of the weighted mean, a few ulps).
    lo, hi = img[known].min(axis=0), img[known].max(axis=0)
    if dt == "f32":
        slack = 4 * np.finfo(np.float32).eps * float(np.abs(img[known]).max())
        lo, hi = lo - slack, hi + slack
    assert (out[~known] >= lo).all() and (out[~known] <= hi).all()


def test_fast_mode_stays_close_to_cv2_on_uint8_images() -> None:
    rng = np.random.default_rng(11)
    img = make_image("u8", 120, 160, rng)
    img = cv2.GaussianBlur(img, (0, 0), 3)
    mask = lidar_mask(120, 160, rng)
    fast = fo.inpaint_telea(img, mask, 1, mode="fast").astype(np.int32)
    ref = cv2_ref(img, mask, 1).astype(np.int32)
    assert np.abs(fast - ref)[mask != 0].mean() < 3.0


def test_fast_mode_ignores_nan_under_the_mask() -> None:
    truth = depth_scene(60, 80)
    rng = np.random.default_rng(12)
    mask = (rng.random(truth.shape) > 0.1).astype(np.uint8)
    sparse = np.where(mask == 0, truth, np.nan).astype(np.float32)
    out = fo.inpaint_telea(sparse, mask, 2, mode="fast")
    assert np.isfinite(out).all()
    np.testing.assert_array_equal(out, fo.inpaint_telea(np.nan_to_num(sparse), mask, 2, mode="fast"))


# ---------------------------------------------------------------------------------------- bad input


@pytest.fixture
def ok() -> tuple[np.ndarray, np.ndarray]:
    return np.zeros((8, 9), np.float32), np.zeros((8, 9), np.uint8)


@pytest.mark.parametrize("dtype", [np.float64, np.int32, np.int16, np.int8, np.uint32, np.bool_, np.complex64])
def test_image_dtype_is_a_type_error(ok, dtype) -> None:
    img, m = ok
    with pytest.raises(TypeError, match="image"):
        fo.inpaint_telea(img.astype(dtype), m)


@pytest.mark.parametrize("dtype", [np.float32, np.int64, np.uint16, np.int8])
def test_mask_dtype_is_a_type_error(ok, dtype) -> None:
    img, m = ok
    with pytest.raises(TypeError, match="mask"):
        fo.inpaint_telea(img, m.astype(dtype))


def test_non_arrays_are_type_errors(ok) -> None:
    img, m = ok
    with pytest.raises(TypeError, match="image"):
        fo.inpaint_telea(img.tolist(), m)
    with pytest.raises(TypeError, match="mask"):
        fo.inpaint_telea(img, "mask")


def test_three_channel_images_must_be_uint8(ok) -> None:
    _, m = ok
    with pytest.raises(TypeError, match="3-channel"):
        fo.inpaint_telea(np.zeros((8, 9, 3), np.float32), m)


@pytest.mark.parametrize("shape", [(8, 9, 4), (8, 9, 1), (8,), (2, 8, 9, 3), (0, 9), (8, 0), (0, 9, 3)])
def test_image_shape_is_a_value_error(shape) -> None:
    img = np.zeros(shape, np.uint8)
    m = np.zeros(shape[:2] if len(shape) >= 2 else (8, 9), np.uint8)
    with pytest.raises(ValueError, match="image"):
        fo.inpaint_telea(img, m)


@pytest.mark.parametrize("mshape", [(9, 8), (8, 10), (7, 9), (8, 9, 1)])
def test_mask_of_another_size_is_a_value_error(ok, mshape) -> None:
    img, _ = ok
    with pytest.raises(InvalidInputError, match="mask"):
        fo.inpaint_telea(img, np.zeros(mshape, np.uint8))
    with pytest.raises(InvalidInputError, match="mask"):
        fo.inpaint_telea(np.zeros((8, 9, 3), np.uint8), np.zeros(mshape, np.uint8))


@pytest.mark.parametrize("radius", [-1, -0.1, float("nan"), float("inf"), -float("inf"), 100.6, 1e9])
def test_radius_out_of_range_is_a_value_error(ok, radius) -> None:
    img, m = ok
    with pytest.raises(InvalidInputError, match="radius"):
        fo.inpaint_telea(img, m, radius)


@pytest.mark.parametrize("radius", ["3", None, True, (1,)])
def test_radius_must_be_a_number(ok, radius) -> None:
    img, m = ok
    with pytest.raises(TypeError, match="radius"):
        fo.inpaint_telea(img, m, radius)


def test_mode_is_checked(ok) -> None:
    img, m = ok
    with pytest.raises(InvalidInputError, match="mode"):
        fo.inpaint_telea(img, m, mode="cv2")
    with pytest.raises(TypeError, match="mode"):
        fo.inpaint_telea(img, m, mode=1)
    with pytest.raises(TypeError):
        fo.inpaint_telea(img, m, 1, "fast")  # mode is keyword-only


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_known_pixels_are_value_errors(bad) -> None:
    img = np.ones((6, 7), np.float32)
    m = np.zeros((6, 7), np.uint8)
    m[3, 3] = 1
    img[0, 5] = bad
    for mode in ("opencv", "fast"):
        with pytest.raises(InvalidInputError, match="image.*non-finite.*index 5"):
            fo.inpaint_telea(img, m, mode=mode)


def test_non_finite_under_the_mask_is_an_error_only_in_opencv_mode() -> None:
    img = np.ones((6, 7), np.float32)
    m = np.zeros((6, 7), np.uint8)
    m[1, 1] = 1
    img[1, 1] = np.nan
    with pytest.raises(InvalidInputError, match="non-finite"):
        fo.inpaint_telea(img, m)
    np.testing.assert_array_equal(fo.inpaint_telea(img, m, mode="fast"), np.ones((6, 7), np.float32))


def test_errors_are_fastobstacle_errors(ok) -> None:
    img, m = ok
    with pytest.raises(fo.FastObstacleError):
        fo.inpaint_telea(img, m, -3)
