"""Reading depth maps from files: ``.npy`` arrays, 16-bit PNGs, ``.npz`` sequences and folders of them."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from ._core import InvalidInputError

DEPTH_SUFFIXES = (".npy", ".png", ".npz")


def read_depth(path: str | Path, *, png_scale: float = 1000.0) -> np.ndarray:
    """One depth map as float32. A ``.npy`` file is taken as it is; a 16-bit PNG is divided by
    ``png_scale`` (1000: millimetres → metres; KITTI's depth PNGs use 256)."""
    p = Path(path)
    if p.suffix.lower() == ".npy":
        arr = np.load(p, allow_pickle=False)
    elif p.suffix.lower() == ".png":
        arr = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        if arr is None:
            raise InvalidInputError(f"path: cannot read {p} as an image")
        if arr.dtype != np.uint16 or arr.ndim != 2:
            raise InvalidInputError(f"path: {p} is not a single-channel 16-bit PNG (got {arr.dtype}, shape {arr.shape})")
        arr = arr.astype(np.float32) / np.float32(png_scale)
    else:
        raise InvalidInputError(f"path: {p} is not a .npy or .png depth map")
    if arr.ndim != 2:
        raise InvalidInputError(f"path: {p} holds an array of shape {arr.shape}, not a 2-D depth map")
    return np.asarray(arr, dtype=np.float32) if arr.dtype not in (np.float32, np.float64) else arr


def iter_depth(paths: list[str | Path], *, png_scale: float = 1000.0) -> Iterator[tuple[str, np.ndarray]]:
    """``(name, depth)`` for each file, each folder's depth files in name order, and each frame of an
    ``.npz`` sequence (key ``depth``, shape (N, H, W); uint16 taken as millimetres)."""
    for item in paths:
        p = Path(item)
        if p.is_dir():
            files = sorted(f for f in p.iterdir() if f.suffix.lower() in (".npy", ".png"))
            if not files:
                raise InvalidInputError(f"path: folder {p} holds no .npy or .png depth maps")
            for f in files:
                yield f.stem, read_depth(f, png_scale=png_scale)
        elif p.suffix.lower() == ".npz":
            seq = load_sequence(p)
            for i, d in enumerate(seq):
                yield f"{p.stem}_{i:04d}", d
        elif p.exists():
            yield p.stem, read_depth(p, png_scale=png_scale)
        else:
            raise InvalidInputError(f"path: {p} does not exist")


def load_sequence(path: str | Path) -> np.ndarray:
    """A depth sequence saved by :func:`fastobstacle.samples.save_sequence`: float32 metres, (N, H, W)."""
    with np.load(path, allow_pickle=False) as z:
        if "depth_mm" in z:
            return z["depth_mm"].astype(np.float32) / np.float32(1000.0)
        if "depth" in z:
            return z["depth"].astype(np.float32)
    raise InvalidInputError(f"path: {path} has neither a 'depth_mm' nor a 'depth' array")
