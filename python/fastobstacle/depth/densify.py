"""Sparse depth → dense depth, the thesis filter, and RGB-D stacking (SPEC §5, source 001).

The thesis fed YOLOv3 four kinds of 4th channel; each is one call here::

    raw       = fo.densify(sparse, "none")
    inpainted = fo.densify(sparse, "telea", radius=1)
    filtered  = fo.densify(sparse, "telea_filtered", radius=1, filter_radius=3)   # −1.0 far from samples
    s2d       = fo.densify(sparse, "s2d", rgb=rgb)              # the shipped Sparse-to-Dense CNN
    s2d_kept  = fo.densify(sparse, "s2d_filtered", rgb=rgb)     # ... kept within 3 px of a sample
    x = fo.rgbd(rgb, inpainted)             # (H, W, 4) uint8, depth over [0, 20] m as the shipped RGB-D detector
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

import numpy as np

from fastobstacle import _core
from fastobstacle._validate import as_2d, as_int, as_number
from fastobstacle._core import InvalidInputError

if TYPE_CHECKING:
    from fastobstacle.depth.inpaint import TeleaMode

Shape = Literal["square", "disc"]
METHODS: tuple[str, ...] = ("none", "nearest", "nearest_filtered", "telea", "telea_filtered", "s2d", "s2d_filtered")
MAX_RADIUS = 1 << 20


def _radius(value: object, name: str) -> int:
    r = as_int(value, name)
    if not 0 <= r <= MAX_RADIUS:
        raise InvalidInputError(f"{name}: must be in [0, {MAX_RADIUS}], got {r}")
    return r


def _shape(value: object) -> str:
    if value not in ("square", "disc"):
        raise InvalidInputError(f"shape: expected 'square' or 'disc', got {value!r}")
    return str(value)


def _mask(value: object, name: str, shape: tuple[int, int]) -> np.ndarray:
    """A (H, W) mask of any bool/integer dtype as contiguous uint8 0/1 (non-zero = set)."""
    m = np.asarray(value) if not isinstance(value, np.ndarray) else value
    if not (m.dtype == np.bool_ or np.issubdtype(m.dtype, np.integer)):
        raise TypeError(f"{name}: dtype {m.dtype} is not supported; expected bool or an integer type")
    if m.shape != shape:
        raise InvalidInputError(f"{name}: expected shape {shape} (that of the depth image), got {m.shape}")
    if m.dtype == np.bool_:
        return np.ascontiguousarray(m).view(np.uint8)
    return np.ascontiguousarray(m != 0).view(np.uint8)


def _depth(value: object, name: str) -> np.ndarray:
    return as_2d(value, name, (np.float32, np.float64), allow_empty=True)


def sample_mask_of(sparse: np.ndarray) -> np.ndarray:
    """bool mask of the samples of a sparse depth image: finite and > 0 (0 means "no sample")."""
    d = np.asarray(sparse)
    with np.errstate(invalid="ignore"):
        return np.isfinite(d) & (d > 0)


def near_samples_mask(sample_mask: np.ndarray, radius: int = 3, *, shape: Shape = "square") -> np.ndarray:
    """bool (H, W): true where a sample lies within ``radius`` pixels (see :func:`keep_near_samples`)."""
    m = np.asarray(sample_mask)
    if m.ndim != 2:
        raise InvalidInputError(f"sample_mask: expected a 2-D array, got shape {m.shape}")
    mm = _mask(m, "sample_mask", m.shape)
    return _core.near_samples_mask(mm, _radius(radius, "radius"), _shape(shape)).view(np.bool_)


def keep_near_samples(
    dense: np.ndarray,
    sample_mask: np.ndarray,
    radius: int = 3,
    *,
    shape: Shape = "square",
    fill: float = -1.0,
) -> np.ndarray:
    """The thesis filter: keep a densified value only where a real sample lies within ``radius`` pixels.

    Pixel ``p`` keeps ``dense[p]`` if some sample ``q`` has ``max(|Δrow|, |Δcol|) ≤ radius`` (``"square"``,
    Chebyshev) or ``Δrow² + Δcol² ≤ radius²`` (``"disc"``, Euclidean); elsewhere it gets ``fill``. The kept
    set equals ``scipy.ndimage.binary_dilation(sample_mask, structure)`` with the ``(2r+1)²`` square or the
    disc as structure. O(H·W) whatever the radius (distance passes in Rust).

    Args:
        dense: (H, W) float32/float64 dense depth.
        sample_mask: (H, W) bool or integer, non-zero where a real LiDAR sample is (e.g.
            ``sparse > 0`` or ``Projection.sample_mask``).
        radius: integer in [0, 2²⁰]; 0 keeps the sample pixels only. The thesis used 3.
        shape: ``"square"`` or ``"disc"`` (the thesis doesn't say which; both offered).
        fill: value written far from samples (thesis: −1.0).

    Returns:
        A new array of ``dense``'s dtype and shape.
    """
    d = _depth(dense, "dense")
    m = _mask(sample_mask, "sample_mask", d.shape)
    fillv = as_number(fill, "fill")
    return _core.keep_near_samples(d, m, _radius(radius, "radius"), _shape(shape), fillv)


def nearest_fill(sparse: np.ndarray, sample_mask: np.ndarray | None = None) -> np.ndarray:
    """Every pixel gets the value of its Euclidean-nearest sample; samples keep their value.

    Exact squared-distance transform in integers (Felzenszwalb–Huttenlocher, in Rust), O(H·W). Among equally
    near samples the one in the lowest column wins, then the lowest row. With no sample at all the result is
    all zeros. ``sample_mask`` defaults to ``isfinite(sparse) & (sparse > 0)``; sides up to 2²⁰ pixels.
    """
    d = _depth(sparse, "sparse")
    m = _mask(sample_mask_of(d) if sample_mask is None else sample_mask, "sample_mask", d.shape)
    return _core.nearest_fill(d, m, 0.0)


def _telea(sparse32: np.ndarray, holes: np.ndarray, radius: int, mode: TeleaMode) -> np.ndarray:
    from fastobstacle.depth.inpaint import inpaint_telea

    return inpaint_telea(sparse32, holes, radius, mode=mode)


def densify(
    sparse: np.ndarray,
    method: str = "telea",
    radius: int = 1,
    *,
    sample_mask: np.ndarray | None = None,
    mode: TeleaMode = "opencv",
    filter_radius: int = 3,
    filter_shape: Shape = "square",
    fill: float = -1.0,
    rgb: np.ndarray | None = None,
    model: object | None = None,
) -> np.ndarray:
    """Sparse depth (0 = no sample) → a float32 dense depth by one of the thesis's methods.

    Methods:
        - ``"none"``: the raw sparse depth as float32 (the thesis's "Raw" input).
        - ``"nearest"``: each pixel takes its nearest sample's depth (see :func:`nearest_fill`).
        - ``"telea"``: Telea inpainting of the pixels without a sample, ``radius`` as in ``cv2.inpaint``
          (thesis: 1). ``mode`` is passed to ``fastobstacle.inpaint_telea`` (``"opencv"`` = bit-compatible
          with ``cv2.inpaint``; ``"fast"``).
        - ``"telea_filtered"`` / ``"nearest_filtered"``: the same, then :func:`keep_near_samples` with
          ``filter_radius``, ``filter_shape`` and ``fill`` (thesis: 3, unstated shape, −1.0).
        - ``"s2d"`` / ``"s2d_filtered"``: the Sparse-to-Dense CNN (:mod:`fastobstacle.depth.s2d`) on ``rgb`` (H, W, 3)
          uint8 in **RGB** order and the samples, then for ``_filtered`` the same filter. ``model`` is a
          :class:`~fastobstacle.depth.s2d.SparseToDense`; default the shipped one (loaded once).

    Args:
        sparse: (H, W) float32/float64 sparse depth, e.g. from :func:`project_points`.
        sample_mask: which pixels are samples; default ``isfinite(sparse) & (sparse > 0)``.

    Returns:
        float32 (H, W), a new array.
    """
    d = _depth(sparse, "sparse")
    if method not in METHODS:
        raise InvalidInputError(f"method: expected one of {', '.join(map(repr, METHODS))}, got {method!r}")
    r = _radius(radius, "radius")
    if method.startswith("telea") and not 1 <= r <= 100:
        raise InvalidInputError(f"radius: Telea needs 1 ≤ radius ≤ 100, got {r}")
    m = _mask(sample_mask_of(d) if sample_mask is None else sample_mask, "sample_mask", d.shape)
    if method.startswith("s2d") and rgb is None:
        raise InvalidInputError(f"rgb: method {method!r} needs the colour image (rgb=, (H, W, 3) uint8 RGB)")
    if d.size == 0:
        return d.astype(np.float32)
    # Pixels that are not samples hold no depth, whatever the input says there (NaN, negative, ...).
    d32 = np.where(m.view(np.bool_), d, 0).astype(np.float32)
    if method == "none":
        return d32
    if method.startswith("nearest"):
        dense = _core.nearest_fill(d32, m, 0.0)
    elif method.startswith("s2d"):
        from fastobstacle.depth import s2d

        net = s2d.default_model() if model is None else model
        if not isinstance(net, s2d.SparseToDense):
            raise TypeError(f"model: expected a fastobstacle.depth.s2d.SparseToDense, got {type(net).__name__}")
        assert rgb is not None  # refused above for the s2d methods
        dense = net.predict(rgb, d32, m.view(np.bool_))
    else:
        dense = _telea(d32, np.ascontiguousarray(1 - m), r, mode)
    if method.endswith("_filtered"):
        dense = keep_near_samples(dense, m, filter_radius, shape=filter_shape, fill=fill)
    return dense


def rgbd(
    rgb: np.ndarray,
    depth: np.ndarray,
    *,
    max_depth: float = 20.0,
    min_depth: float = 0.0,
    dtype: Literal["uint8", "float32"] = "uint8",
) -> np.ndarray:
    """Stacks a colour image and a depth map into the (H, W, 4) input of a 4-channel detector.

    The colour channels are passed through in the order given (say which: OpenCV reads BGR). The depth
    channel is linear in metres over ``[min_depth, max_depth]``:

    - ``dtype="uint8"`` (default; what a YOLO loader that divides by 255 expects):
      ``round(255 · (clip(d, min_depth, max_depth) − min_depth) / (max_depth − min_depth))``.
    - ``dtype="float32"``: colour / 255 and depth ``(clip(d) − min_depth) / (max_depth − min_depth)``, in [0, 1].

    Pixels without depth — ``d ≤ 0`` (no sample, or the filter's −1.0 fill) or non-finite — get 0 in both,
    the same code as the nearest range; so use ``min_depth = 0`` to make 0 mean "missing or at the camera".
    Round half to even (``np.rint``).

    Args:
        rgb: (H, W, 3) uint8 image.
        depth: (H, W) float32/float64 depth in metres.
        max_depth: far end of the scale (> min_depth). Default 20 m: the range the shipped RGB-D detector was
            trained on (its ``fastobstacle.depth_max_m``, ``fastobstacle.drones.MAX_DEPTH``); KITTI-style
            outdoor models commonly use 80 m.
    """
    img = np.asarray(rgb)
    if img.dtype != np.uint8:
        raise TypeError(f"rgb: dtype must be uint8, got {img.dtype}")
    if img.ndim != 3 or img.shape[2] != 3:
        raise InvalidInputError(f"rgb: expected shape (H, W, 3), got {img.shape}")
    d = _depth(depth, "depth")
    if d.shape != img.shape[:2]:
        raise InvalidInputError(f"depth: expected shape {img.shape[:2]} (that of rgb), got {d.shape}")
    hi = as_number(max_depth, "max_depth")
    lo = as_number(min_depth, "min_depth")
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo < hi):
        raise InvalidInputError(f"max_depth/min_depth: need finite 0 ≤ min_depth < max_depth, got {lo}, {hi}")
    if dtype not in ("uint8", "float32"):
        raise InvalidInputError(f"dtype: expected 'uint8' or 'float32', got {dtype!r}")
    with np.errstate(invalid="ignore"):
        missing = ~(np.isfinite(d) & (d > 0))
        scaled = (np.clip(np.where(missing, lo, d), lo, hi) - lo) / (hi - lo)
    scaled[missing] = 0.0
    if dtype == "uint8":
        out = np.empty(img.shape[:2] + (4,), np.uint8)
        out[..., :3] = img
        out[..., 3] = np.rint(scaled * 255.0).astype(np.uint8)
    else:
        out = np.empty(img.shape[:2] + (4,), np.float32)
        out[..., :3] = img.astype(np.float32) / 255.0
        out[..., 3] = scaled.astype(np.float32)
    return out
