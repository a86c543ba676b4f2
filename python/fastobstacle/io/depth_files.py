"""Reading depth maps from files: ``.npy`` arrays, 16-bit PNGs, ``.npz`` sequences and folders of them."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from fastobstacle._core import InvalidInputError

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
    """A depth sequence saved by :func:`fastobstacle.io.samples.save_sequence`: float32 metres, (N, H, W)."""
    with np.load(path, allow_pickle=False) as z:
        if "depth_mm" in z:
            return z["depth_mm"].astype(np.float32) / np.float32(1000.0)
        if "depth" in z:
            return z["depth"].astype(np.float32)
    raise InvalidInputError(f"path: {path} has neither a 'depth_mm' nor a 'depth' array")


def find_rgbd_pairs(root: str | Path) -> list[tuple[Path, Path]]:
    """(rgb, depth) PNG pairs under ``root``, as the simulated depth set writes them: an RGB file with
    ``rgb`` in its name (or in an ``rgb/`` folder) and its depth twin with ``depth`` in place of ``rgb``
    (beside it, or in a sibling ``depth/`` folder). Sorted by path."""
    root = Path(root)
    if not root.is_dir():
        raise InvalidInputError(f"data: {root} is not a folder")
    pairs = []
    for rgb in sorted(root.rglob("*.png")):
        in_rgb_dir = rgb.parent.name == "rgb"
        if "rgb" not in rgb.name and not in_rgb_dir:
            continue
        candidates = [rgb.with_name(rgb.name.replace("rgb", "depth"))]
        if in_rgb_dir:
            candidates += [rgb.parent.parent / "depth" / rgb.name.replace("rgb", "depth"), rgb.parent.parent / "depth" / rgb.name]
        for c in candidates:
            if c != rgb and c.is_file():
                pairs.append((rgb, c))
                break
    return pairs


def read_rgbd_pair(rgb_path: str | Path, depth_path: str | Path, *, png_scale: float = 1000.0) -> tuple[np.ndarray, np.ndarray]:
    """RGB uint8 (H, W, 3, RGB order) and depth float32 metres with NaN where the PNG holds 0."""
    bgr = cv2.imread(str(rgb_path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise InvalidInputError(f"path: cannot read {rgb_path} as an image")
    raw = cv2.imread(str(depth_path), cv2.IMREAD_UNCHANGED)
    if raw is None or raw.dtype != np.uint16 or raw.ndim != 2:
        raise InvalidInputError(f"path: {depth_path} is not a single-channel 16-bit depth PNG")
    depth = raw.astype(np.float32) / np.float32(png_scale)
    depth[raw == 0] = np.nan
    return np.ascontiguousarray(bgr[..., ::-1]), depth
