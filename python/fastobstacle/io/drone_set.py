"""The drone data set on disk (``fastobstacle sim drones``): frames, YOLO labels, LiDAR."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
import cv2
import numpy as np
from fastobstacle._core import InvalidInputError
from fastobstacle.geometry.camera import Pinhole


@dataclass(frozen=True)
class Frame:
    """One frame of a drone set: RGB (RGB order), LiDAR points, ground-truth boxes (x1 y1 x2 y2 pixels) and
    the target's distance in metres."""

    name: str
    rgb: np.ndarray
    points: np.ndarray
    boxes: np.ndarray
    distance: float


@dataclass(frozen=True)
class DroneSet:
    frames: tuple[Frame, ...]
    camera: Pinhole
    T_cam_from_lidar: np.ndarray


def read_yolo_labels(path: Path, width: int, height: int) -> np.ndarray:
    """A YOLO label file (``class cx cy w h``, fractions) → (N, 4) x1 y1 x2 y2 pixels; a missing or empty file
    gives no boxes."""
    if not path.is_file():
        return np.zeros((0, 4))
    rows = [line.split() for line in path.read_text().splitlines() if line.strip()]
    if not rows:
        return np.zeros((0, 4))
    a = np.array(rows, np.float64)
    if a.ndim != 2 or a.shape[1] != 5:
        raise InvalidInputError(f"labels: {path} is not YOLO format (class cx cy w h per line)")
    cx, cy, w, h = a[:, 1] * width, a[:, 2] * height, a[:, 3] * width, a[:, 4] * height
    return np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], 1)


def frame_names(data: str | Path, *, max_images: int | None = None) -> list[str]:
    """The frames of a ``fastobstacle sim drones`` folder, in the order :func:`load_drone_set` reads them
    (sorted by name; the first ``max_images``)."""
    root = Path(data)
    names = sorted(p.stem for p in (root / "images").glob("*.png"))
    if not names:
        raise InvalidInputError(f"data: no images under {root / 'images'}")
    return names[:max_images] if max_images else names


def load_drone_set(data: str | Path, *, max_images: int | None = None, names: Sequence[str] | None = None) -> DroneSet:
    """Reads a set written by ``fastobstacle sim drones`` (images, lidar, labels, meta.jsonl, calib.json).
    ``names``: only these frames (of :func:`frame_names`), in this order — a worker reads just its share."""
    root = Path(data)
    calib_path = root / "calib.json"
    if not calib_path.is_file():
        raise FileNotFoundError(f"data: {root} has no calib.json (expected a `fastobstacle sim drones` folder)")
    calib = json.loads(calib_path.read_text())
    c = calib["camera"]
    camera = Pinhole(fx=c["fx"], fy=c["fy"], cx=c["cx"], cy=c["cy"], width=c["width"], height=c["height"])
    T = np.array(calib["T_camera_from_lidar"], np.float64)
    distance: dict[str, float] = {}
    meta = root / "meta.jsonl"
    if meta.is_file():
        for line in meta.read_text().splitlines():
            if line.strip():
                rec = json.loads(line)
                distance[rec["frame"]] = float(rec["distance"])
    names = frame_names(root, max_images=max_images) if names is None else list(names)
    frames = []
    for n in names:
        bgr = cv2.imread(str(root / "images" / f"{n}.png"), cv2.IMREAD_COLOR)
        if bgr is None:
            raise OSError(f"data: cannot read {root / 'images' / (n + '.png')}")
        points = np.load(root / "lidar" / f"{n}.npy")
        frames.append(Frame(name=n, rgb=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), points=points,
                            boxes=read_yolo_labels(root / "labels" / f"{n}.txt", camera.width, camera.height),
                            distance=distance.get(n, float("nan"))))
    return DroneSet(frames=tuple(frames), camera=camera, T_cam_from_lidar=T)
