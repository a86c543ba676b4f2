"""KITTI frames: velodyne ``.bin`` scans, calibration text, camera images.

Formats (as the KITTI object, tracking and raw-data downloads ship them):

- ``velodyne/NNNNNN.bin``: little-endian float32 records ``x, y, z, reflectance`` (metres, velodyne frame:
  x forward, y left, z up), no header.
- ``calib/NNNNNN.txt``: one ``key: v1 v2 …`` line per matrix, row-major: ``P0``..``P3`` (3×4 rectified
  projections of cameras 0–3), ``R0_rect`` (3×3 rectifying rotation of camera 0), ``Tr_velo_to_cam`` (3×4,
  velodyne → camera 0), ``Tr_imu_to_velo`` (3×4). The raw-data split files are read too
  (``P_rect_02``, ``R_rect_00`` in ``calib_cam_to_cam.txt``; ``R``, ``T`` in ``calib_velo_to_cam.txt``).
- ``image_2/NNNNNN.png``: the left colour camera (camera 2).

A velodyne point ``X`` lands in image 2 at ``P2 · R0_rect · Tr_velo_to_cam · X`` (SPEC §5). Here that product
is split as ``camera = Pinhole.from_kitti_P(P2)`` and
``T_cam_from_velo = kitti_P_offset(P2) · R0_rect · Tr_velo_to_cam`` (4×4), so ``project_points`` applies it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from fastobstacle._core import InvalidInputError
from fastobstacle.geometry.camera import Pinhole, kitti_P_offset
from fastobstacle.geometry.transforms import compose

PathLike = str | os.PathLike

_ALIASES = {
    # raw-data names → object-benchmark names
    "P_rect_00": "P0", "P_rect_01": "P1", "P_rect_02": "P2", "P_rect_03": "P3",
    "R_rect_00": "R0_rect", "R_rect": "R0_rect", "Tr_velo_cam": "Tr_velo_to_cam", "Tr_imu_velo": "Tr_imu_to_velo",
}
_SHAPES = {"P0": (3, 4), "P1": (3, 4), "P2": (3, 4), "P3": (3, 4), "R0_rect": (3, 3), "Tr_velo_to_cam": (3, 4),
           "Tr_imu_to_velo": (3, 4)}


def read_velodyne(path: PathLike) -> np.ndarray:
    """A velodyne scan as (N, 4) float32 ``x, y, z, reflectance``."""
    raw = np.fromfile(path, dtype="<f4")
    if raw.size % 4:
        raise InvalidInputError(f"velodyne file {path}: {raw.size * 4} bytes is not a whole number of 16-byte points")
    return raw.reshape(-1, 4).astype(np.float32)


def _affine(M: np.ndarray) -> np.ndarray:
    """3×3 or 3×4 → 4×4 homogeneous."""
    T = np.eye(4)
    T[:3, : M.shape[1]] = M
    return T


@dataclass(frozen=True)
class KittiCalib:
    """The matrices of one KITTI calibration (object-benchmark names). Missing ones are None."""

    P0: np.ndarray | None = None
    P1: np.ndarray | None = None
    P2: np.ndarray | None = None
    P3: np.ndarray | None = None
    R0_rect: np.ndarray | None = None
    Tr_velo_to_cam: np.ndarray | None = None
    Tr_imu_to_velo: np.ndarray | None = None
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    def P(self, cam: int) -> np.ndarray:
        P = getattr(self, f"P{cam}", None) if cam in (0, 1, 2, 3) else None
        if P is None:
            raise InvalidInputError(f"calib: has no P{cam} (cameras 0..3)")
        return P

    def T_cam_from_velo(self, cam: int = 2) -> np.ndarray:
        """4×4 velodyne → rectified camera ``cam`` (its optical frame, before the intrinsics):
        ``kitti_P_offset(P_cam) · R0_rect · Tr_velo_to_cam``."""
        if self.Tr_velo_to_cam is None:
            raise InvalidInputError("calib: has no Tr_velo_to_cam")
        R0 = np.eye(3) if self.R0_rect is None else self.R0_rect
        return compose(kitti_P_offset(self.P(cam)), _affine(R0), _affine(self.Tr_velo_to_cam))

    def camera(self, cam: int, width: int, height: int) -> Pinhole:
        return Pinhole.from_kitti_P(self.P(cam), width, height)


def read_calib(*paths: PathLike) -> KittiCalib:
    """Parses one calibration file (object/tracking format) or several (raw-data format), merged."""
    if not paths:
        raise InvalidInputError("read_calib: needs at least one file")
    mats: dict[str, np.ndarray] = {}
    raw_R = raw_T = None
    for path in paths:
        with open(path, encoding="utf-8") as fh:
            for lineno, line in enumerate(fh, 1):
                if ":" not in line:
                    # Tracking calib files separate key and values by a space only.
                    parts = line.split()
                    if not parts:
                        continue
                    key, rest = parts[0], " ".join(parts[1:])
                else:
                    key, rest = line.split(":", 1)
                key = key.strip()
                try:
                    vals = np.array([float(v) for v in rest.split()], dtype=np.float64)
                except ValueError:
                    continue  # e.g. "calib_time: 09-Jan-2012 13:57:47"
                if key == "R" and vals.size == 9:
                    raw_R = vals.reshape(3, 3)
                    continue
                if key == "T" and vals.size == 3:
                    raw_T = vals
                    continue
                key = _ALIASES.get(key, key)
                shape = _SHAPES.get(key)
                if shape is None:
                    mats[f"extra:{key}"] = vals
                    continue
                if vals.size != shape[0] * shape[1]:
                    raise InvalidInputError(f"{path}:{lineno}: {key} needs {shape[0] * shape[1]} numbers, got {vals.size}")
                if not np.isfinite(vals).all():
                    raise InvalidInputError(f"{path}:{lineno}: {key} contains NaN or inf")
                mats[key] = vals.reshape(shape)
    if "Tr_velo_to_cam" not in mats and raw_R is not None and raw_T is not None:
        mats["Tr_velo_to_cam"] = np.hstack([raw_R, raw_T.reshape(3, 1)])
    extra = {k[6:]: v for k, v in mats.items() if k.startswith("extra:")}
    known = {k: v for k, v in mats.items() if k in _SHAPES}
    return KittiCalib(**known, extra=extra)


@dataclass(frozen=True)
class KittiFrame:
    """One KITTI frame, ready to project: ``project_points(f.points, f.T_cam_from_velo, f.camera)``.

    Attributes:
        points: (N, 4) float32 ``x, y, z, reflectance`` in the velodyne frame.
        image: (H, W, 3) uint8 in OpenCV's BGR order, or None.
        calib: the parsed calibration.
        camera: pinhole of camera ``cam`` (default 2) at the image's size.
        T_cam_from_velo: 4×4, velodyne → camera ``cam``'s optical frame.
        name: the frame's file stem (e.g. ``"000042"``).
    """

    points: np.ndarray
    image: np.ndarray | None
    calib: KittiCalib
    camera: Pinhole
    T_cam_from_velo: np.ndarray
    name: str = ""

    @property
    def image_rgb(self) -> np.ndarray | None:
        return None if self.image is None else np.ascontiguousarray(self.image[..., ::-1])

    def sparse_depth(self, **kwargs) -> np.ndarray:
        """``project_points`` of this frame (keyword arguments passed on)."""
        from fastobstacle.geometry.projection import project_points

        return project_points(self.points, self.T_cam_from_velo, self.camera, **kwargs)


_IMAGE_EXT = (".png", ".jpg", ".jpeg")


def _pick(files: list[Path], kind: str, frame: str | None) -> Path:
    if frame is not None:
        files = [f for f in files if f.stem == frame]
    if len(files) != 1:
        names = ", ".join(sorted(f.name for f in files)[:6]) or "none"
        hint = "" if frame is not None else " (pass frame=… to choose)"
        raise InvalidInputError(f"KITTI frame: expected exactly one {kind} file, found {len(files)}: {names}{hint}")
    return files[0]


def load_kitti_frame(*paths: PathLike, frame: str | int | None = None, cam: int = 2,
                     image_size: tuple[int, int] | None = None) -> KittiFrame:
    """Reads a KITTI frame from

    - three (or more) files: a ``.bin`` scan, calibration ``.txt`` file(s), optionally a ``.png`` image; or
    - a folder holding one of each (or several, with ``frame`` naming the stem); or
    - a KITTI split folder with ``velodyne/``, ``calib/`` and ``image_2/`` (``image_{cam}/``) inside.

    ``image_size = (width, height)`` is needed only when there is no image.
    """
    if not paths:
        raise InvalidInputError("load_kitti_frame: needs a folder or files")
    stem = None if frame is None else (f"{frame:06d}" if isinstance(frame, int) else str(frame))
    ps = [Path(p) for p in paths]
    for p in ps:
        if not p.exists():
            raise FileNotFoundError(f"KITTI frame: {p} does not exist")
    if len(ps) == 1 and ps[0].is_dir():
        root = ps[0]
        if (root / "velodyne").is_dir() and (root / "calib").is_dir():
            bin_path = _pick(sorted((root / "velodyne").glob("*.bin")), ".bin", stem)
            stem = bin_path.stem
            calib_paths = [_pick(sorted((root / "calib").glob("*.txt")), "calib .txt", stem)]
            img_dir = root / f"image_{cam}"
            imgs = [f for f in sorted(img_dir.glob("*")) if f.suffix.lower() in _IMAGE_EXT] if img_dir.is_dir() else []
            img_path = _pick(imgs, "image", stem) if imgs else None
        else:
            files = sorted(f for f in root.iterdir() if f.is_file())
            bin_path = _pick([f for f in files if f.suffix == ".bin"], ".bin", stem)
            # With several calib or image files beside the scan, the scan's stem chooses.
            txts = [f for f in files if f.suffix == ".txt"]
            calib_paths = [_pick(txts, "calib .txt", bin_path.stem if len(txts) > 1 else None)]
            imgs = [f for f in files if f.suffix.lower() in _IMAGE_EXT]
            img_path = _pick(imgs, "image", bin_path.stem if len(imgs) > 1 else None) if imgs else None
    else:
        bins = [p for p in ps if p.suffix == ".bin"]
        calib_paths = [p for p in ps if p.suffix == ".txt"]
        imgs = [p for p in ps if p.suffix.lower() in _IMAGE_EXT]
        if len(bins) != 1 or not calib_paths or len(imgs) > 1 or len(bins) + len(calib_paths) + len(imgs) != len(ps):
            raise InvalidInputError("KITTI frame: expected one .bin, one or more calib .txt and at most one image "
                                    f"(.png/.jpg), got {[str(p) for p in ps]}")
        bin_path, img_path = bins[0], (imgs[0] if imgs else None)
    points = read_velodyne(bin_path)
    calib = read_calib(*calib_paths)
    image = None
    if img_path is not None:
        image = cv2.imread(str(img_path), cv2.IMREAD_COLOR)
        if image is None:
            raise InvalidInputError(f"KITTI frame: could not read image {img_path}")
        height, width = image.shape[:2]
    elif image_size is not None:
        width, height = image_size
    else:
        raise InvalidInputError("KITTI frame: no image found; pass image_size=(width, height)")
    return KittiFrame(points=points, image=image, calib=calib, camera=calib.camera(cam, width, height),
                      T_cam_from_velo=calib.T_cam_from_velo(cam), name=bin_path.stem)
