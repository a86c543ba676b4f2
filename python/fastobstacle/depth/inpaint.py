"""Telea inpainting: ``cv2.inpaint(..., cv2.INPAINT_TELEA)`` reimplemented in Rust, plus a faster mode."""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import numpy as np

from fastobstacle import _core
from fastobstacle._validate import as_2d, as_number
from fastobstacle._core import InvalidInputError

_KERNELS_2D: dict[np.dtype, Callable[[np.ndarray, np.ndarray, float, str], np.ndarray]] = {
    np.dtype(np.uint8): _core.inpaint_telea_u8,
    np.dtype(np.uint16): _core.inpaint_telea_u16,
    np.dtype(np.float32): _core.inpaint_telea_f32,
}

_MODES = ("opencv", "fast")
TeleaMode = Literal["opencv", "fast"]


def _as_image(image: object) -> np.ndarray:
    """``image`` as a native C-contiguous array: 2-D uint8/uint16/float32, or (H, W, 3) uint8."""
    if not isinstance(image, np.ndarray):
        raise TypeError(f"image: expected a NumPy array, got {type(image).__name__}")
    if image.ndim == 3:
        if image.dtype.newbyteorder("=") != np.dtype(np.uint8):
            raise TypeError(f"image: a 3-channel image must be uint8 (as OpenCV's 8UC3), got {image.dtype}")
        if image.shape[2] != 3:
            raise InvalidInputError(f"image: expected (H, W) or (H, W, 3), got shape {image.shape}")
        if image.shape[0] == 0 or image.shape[1] == 0:
            raise InvalidInputError(f"image: is empty (shape {image.shape})")
        return np.ascontiguousarray(image)
    if image.ndim != 2:
        raise InvalidInputError(f"image: expected (H, W) or (H, W, 3), got {image.ndim}-D with shape {image.shape}")
    return as_2d(image, "image", tuple(_KERNELS_2D))


def inpaint_telea(
    image: np.ndarray,
    mask: np.ndarray,
    radius: float = 1,
    *,
    mode: TeleaMode = "opencv",
) -> np.ndarray:
    """Fills the pixels of ``image`` where ``mask`` is non-zero by Telea's fast-marching method.

    ``mode="opencv"`` reproduces ``cv2.inpaint(image, mask, radius, cv2.INPAINT_TELEA)`` of OpenCV ≥ 4.10,
    operation for operation, quirks included (SPEC §6): the exact queue order, the unit-size "nudge" term,
    the ``1e6`` padding in the gradient of the arrival time, the border reads. The result is

    - **bit-identical** for uint8, uint16 and (H, W, 3) uint8;
    - for float32, equal within ``1e-5`` relative (``|ours − cv2| ≤ 1e-5 · max(1, |cv2|)``, the bound the
      tests assert); against opencv-python-headless 5.1 it was bit-identical in every case tested
      (SPEC notes that OpenCV's own float32 output changed slightly between 4.10 and 4.12).

    Images with a single row or column are the exception: there OpenCV reads outside the image buffer, so
    its result is not reproducible; ours reads zeros instead.

    ``mode="fast"`` is the same march with a bucketed ("untidy") priority queue, one upwind solve per pixel
    and none of the quirks: the filled value is the Telea-weighted mean of the known samples, without the
    nudge term that moves every filled value by up to ±√2 units whatever the data's scale (±1.4 m on depth
    in metres). It is not bit-exact with OpenCV; on depth maps it is more accurate than ``"opencv"`` mode,
    and on uint8 data the two differ by a few grey levels.

    Both modes run single-threaded with the GIL released. Their scratch memory (20–50 bytes per pixel)
    is kept per thread between calls, so a stream of frames of one size allocates only the output.

    Known pixels (``mask == 0``) are copied unchanged. A mask that covers the whole image leaves it
    unchanged (there is nothing to fill from), as in OpenCV.

    Args:
        image: (H, W) uint8, uint16 or float32, or (H, W, 3) uint8. Any strides (non-contiguous views are
            copied once). In ``"opencv"`` mode every value must be finite (OpenCV's border quirk can read
            the input value of a masked pixel); in ``"fast"`` mode only the known pixels must be, the values
            under the mask are never read (NaN there is fine).
        mask: (H, W) bool or uint8, non-zero = fill. Same height and width as ``image``.
        radius: neighbourhood radius in pixels, in [0, 100]; rounded half to even like OpenCV's ``cvRound``
            and raised to 1 (so 0 acts as 1, as in OpenCV). OpenCV silently clamps values outside that
            range; here they are an error, as are NaN and ±inf.
        mode: ``"opencv"`` (default) or ``"fast"``.

    Returns:
        A new array of the image's shape and dtype.

    Raises:
        TypeError: ``image`` or ``mask`` is not an array of an accepted dtype, ``radius`` is not a number,
            ``mode`` is not a string.
        InvalidInputError: (a ``ValueError``) wrong shapes, mask/image size mismatch, radius out of range,
            unknown mode, non-finite values.
    """
    img = _as_image(image)
    m = as_2d(mask, "mask", (np.bool_, np.uint8))
    if m.dtype == np.bool_:
        m = m.view(np.uint8)  # same bytes, no copy
    if m.shape != img.shape[:2]:
        raise InvalidInputError(f"mask: shape {m.shape} differs from the image's height and width {img.shape[:2]}")
    r = as_number(radius, "radius")
    if not isinstance(mode, str):
        raise TypeError(f"mode: expected a string, got {type(mode).__name__}")
    if mode not in _MODES:
        raise InvalidInputError(f"mode: expected 'opencv' or 'fast', got {mode!r}")
    if img.ndim == 3:
        return _core.inpaint_telea_u8c3(img, m, r, mode)
    return _KERNELS_2D[img.dtype](img, m, r, mode)
