"""Reading depth maps from files: ``.npy`` arrays, 16-bit PNGs, ``.npz`` sequences and folders of them."""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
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


#: The files that make a folder a data set (its generator's record, written when the set is complete).
SET_RECORDS = ("meta.json", "calib.json")


def _is_set(folder: Path) -> bool:
    return any((folder / name).is_file() for name in SET_RECORDS)


def data_sets(root: str | Path) -> list[Path]:
    """The data sets a folder stands for: the folder itself when it is one (it holds ``meta.json`` or, a split
    of a set, its parent does) or holds no set below it; else the sets below it (*shards*, each with its own
    ``meta.json``, e.g. ``sets/shard-0``, ``sets/shard-1`` written by separate ``fastobstacle sim depth`` runs),
    sorted by path. A folder that a ``fastobstacle sim`` run left unfinished (``.items/`` without
    ``meta.json``) is refused, and so are RGB/depth pairs beside the shards rather than inside one."""
    root = Path(root)
    if not root.is_dir():
        raise InvalidInputError(f"data: {root} is not a folder")
    if _is_set(root) or _is_set(root.parent):
        return [root]
    unfinished = sorted(p.parent.parent for p in [root.parent / ".items" / "run.json", *root.rglob(".items/run.json")]
                        if p.is_file() and not _is_set(p.parent.parent))
    if unfinished:
        raise InvalidInputError(f"data: {unfinished[0]} is an unfinished data set (no meta.json): run the command that "
                                "wrote it again to finish it, or leave it out")
    found = sorted({p.parent for name in SET_RECORDS for p in root.rglob(name)})
    shards = [d for d in found if not any(o in d.parents for o in found)]
    if not shards:
        return [root]
    loose = [rgb for rgb, _ in find_rgbd_pairs(root) if not any(s in rgb.parents for s in shards)]
    if loose:
        raise InvalidInputError(f"data: {root} holds data sets ({shards[0].relative_to(root)}, …) and RGB/depth pairs "
                                f"outside them ({loose[0].relative_to(root)}); give the sets or the pairs' folder")
    return shards


@dataclass(frozen=True)
class RGBDSet:
    """RGB/depth pairs of one or more data sets read in place as one set (:func:`find_rgbd_set`).
    ``sets``: the data set folders; ``pairs``: their (rgb, depth) paths, set by set; ``size``: (width, height)."""

    sets: tuple[Path, ...]
    pairs: tuple[tuple[Path, Path], ...]
    size: tuple[int, int] | None


def _set_size(folder: Path, pairs: Sequence[tuple[Path, Path]]) -> tuple[int, int] | None:
    """(width, height) of a set's images: its (or its split parent's) ``meta.json`` camera, else its first image."""
    for base in (folder, folder.parent):
        f = base / "meta.json"
        if f.is_file():
            try:
                cam = json.loads(f.read_text(encoding="utf-8")).get("camera") or {}
            except (ValueError, AttributeError):
                raise InvalidInputError(f"data: {f} is not a data set record (JSON object)") from None
            if "width" in cam and "height" in cam:
                return int(cam["width"]), int(cam["height"])
            break
    if not pairs:
        return None
    img = cv2.imread(str(pairs[0][0]), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InvalidInputError(f"data: cannot read {pairs[0][0]} as an image")
    return int(img.shape[1]), int(img.shape[0])


def find_rgbd_set(folders: str | Path | Sequence[str | Path]) -> RGBDSet:
    """The (rgb, depth) pairs of several folders as one set, read where they are (nothing is copied): each
    folder a data set, a split of one, a plain folder of pairs, or a folder of data sets (shards written by
    many workers or nodes: :func:`data_sets`). Pairs come folder by folder in the order given, shards in path
    order, and each set's pairs in path order (:func:`find_rgbd_pairs`), so the order is deterministic.

    Refuses (``InvalidInputError``) a set given twice and sets of different image sizes (read from each set's
    own ``meta.json``)."""
    folders = [folders] if isinstance(folders, (str, Path)) else list(folders)
    sets: list[Path] = []
    for f in folders:
        for s in data_sets(f):
            r = s.resolve()
            for t in sets:
                t_r = t.resolve()
                if r == t_r or t_r in r.parents or r in t_r.parents:
                    raise InvalidInputError(f"data: {s} and {t} overlap (the same pairs twice)")
            sets.append(s)
    pairs: list[tuple[Path, Path]] = []
    sizes: dict[tuple[int, int], Path] = {}
    for s in sets:
        own = find_rgbd_pairs(s)
        size = _set_size(s, own)
        if size is not None:
            sizes.setdefault(size, s)
        pairs += own
    if len(sizes) > 1:
        (a, sa), (b, sb) = list(sizes.items())[:2]
        raise InvalidInputError(f"data: the sets' images differ in size: {sa} holds {a[0]}x{a[1]}, {sb} {b[0]}x{b[1]}; "
                                "train on sets of one size")
    return RGBDSet(tuple(sets), tuple(pairs), next(iter(sizes), None))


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
