"""The depth sequence the package ships, and the code that made it.

Until a depth network ships, the main job (``fastobstacle demo``) runs Algorithm 1 on depth maps that this
module renders analytically: a pinhole camera with the Tello's 82.6° horizontal field of view flies down a
7.2 m long room past boxes of the sizes the paper's field test used (SPEC §8). Depth is z-depth in metres
at the depth network's output size, 240 × 320. Regenerate the shipped file with::

    fastobstacle dev samples depth python/fastobstacle/data/demo_depth.npz

The drone-detection frames of ``fastobstacle detect-drones`` (RGB + LiDAR from the simulator) are made by::

    fastobstacle dev samples drones python/fastobstacle/data/demo_drones.npz     # seed 21, 6 frames
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
import numpy as np
from fastobstacle._core import InvalidInputError
from fastobstacle.geometry.camera import TELLO_HFOV_DEG
from fastobstacle.io.depth_files import load_sequence


DEMO_FILE = "demo_depth.npz"
FLIGHT_FILE = "demo_flight.npz"
DRONES_FILE = "demo_drones.npz"


@dataclass(frozen=True)
class Box:
    """An axis-aligned box: centre (x right, y down, z forward; metres) and size (width, height, depth)."""

    center: tuple[float, float, float]
    size: tuple[float, float, float]


@dataclass(frozen=True)
class Room:
    """The inside of a room: x in [-width/2, width/2], y from ``-(height - floor)`` to ``floor`` (y down,
    the camera at y = 0, ``floor`` metres above the floor), z in [0, length]."""

    width: float = 4.0
    height: float = 2.0
    length: float = 7.2
    floor: float = 1.0


def _rays(shape: tuple[int, int], hfov_deg: float) -> np.ndarray:
    rows, cols = shape
    f = (cols / 2) / math.tan(math.radians(hfov_deg) / 2)
    u = (np.arange(cols) + 0.5 - cols / 2) / f
    v = (np.arange(rows) + 0.5 - rows / 2) / f
    d = np.empty((rows, cols, 3))
    d[..., 0] = u[None, :]
    d[..., 1] = v[:, None]
    d[..., 2] = 1.0  # z-component 1: the ray parameter is the z-depth
    return d


def render_depth(camera: tuple[float, float, float], boxes: list[Box], *, room: Room = Room(),
                 shape: tuple[int, int] = (240, 320), hfov_deg: float = TELLO_HFOV_DEG) -> np.ndarray:
    """Z-depth (metres, float32) seen by a forward-looking camera at ``camera`` inside ``room``."""
    d = _rays(shape, hfov_deg)
    o = np.asarray(camera, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d
        # Leaving the room: for each axis the wall the ray points at.
        lo = np.array([-room.width / 2, -(room.height - room.floor), 0.0])
        hi = np.array([room.width / 2, room.floor, room.length])
        t_wall = np.where(d > 0, (hi - o) * inv, np.where(d < 0, (lo - o) * inv, np.inf)).min(axis=-1)
        depth = t_wall
        for b in boxes:
            c, s = np.asarray(b.center), np.asarray(b.size) / 2
            t1, t2 = (c - s - o) * inv, (c + s - o) * inv
            t_near = np.minimum(t1, t2).max(axis=-1)
            t_far = np.maximum(t1, t2).min(axis=-1)
            hit = (t_near <= t_far) & (t_near > 0)
            depth = np.where(hit, np.minimum(depth, t_near), depth)
    return depth.astype(np.float32)


def demo_scene() -> tuple[list[Box], list[tuple[float, float, float]]]:
    """Boxes and camera positions of the shipped sequence: a straight flight 0.9 m above the floor toward a
    120 cm tall object, past a 60×50×75 cm box on the left and a 60×40×80 cm box on the right."""
    boxes = [
        Box((0.1, 1.0 - 0.60, 5.0), (0.6, 1.2, 0.5)),     # in the path, 120 cm tall
        Box((-1.4, 1.0 - 0.375, 2.6), (0.6, 0.75, 0.5)),  # left, passed early
        Box((1.45, 1.0 - 0.40, 3.8), (0.6, 0.8, 0.4)),    # right
    ]
    cams = [(0.0, 0.1, z) for z in np.linspace(0.3, 4.2, 24)]
    return boxes, cams


def make_demo_sequence(shape: tuple[int, int] = (240, 320)) -> np.ndarray:
    """(24, H, W) float32 metres, as shipped (before millimetre quantisation)."""
    boxes, cams = demo_scene()
    return np.stack([render_depth(c, boxes, shape=shape) for c in cams])


def save_sequence(path: str | Path, depth: np.ndarray) -> None:
    """Saves depth in metres as uint16 millimetres in a compressed ``.npz`` (key ``depth_mm``)."""
    mm = np.clip(np.rint(np.asarray(depth) * 1000.0), 1, 65535).astype(np.uint16)
    np.savez_compressed(path, depth_mm=mm)


def demo_sequence() -> np.ndarray:
    """The shipped demo sequence: (24, 240, 320) float32 metres."""
    with resources.as_file(resources.files("fastobstacle") / "data" / DEMO_FILE) as p:
        return load_sequence(p)


def demo_sequence_path() -> Path:
    return Path(str(resources.files("fastobstacle") / "data" / DEMO_FILE))


@dataclass(frozen=True)
class Flight:
    """A short RGB flight with its per-frame ground truth: is an obstacle in the forward corridor?"""

    frames: list[np.ndarray]  # uint8 H×W×3, RGB order
    fps: float
    obstacle_ahead: np.ndarray  # bool per frame, from the simulator's geometry
    description: str


def save_flight(path: str | Path, frames: list[np.ndarray], fps: float, obstacle_ahead, description: str, quality: int = 90) -> None:
    """Frames as JPEG (RGB in, stored the JPEG way) packed into one ``.npz`` without pickles."""
    import cv2

    blobs = [cv2.imencode(".jpg", np.ascontiguousarray(f[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, quality])[1].ravel() for f in frames]
    offsets = np.cumsum([0] + [len(b) for b in blobs]).astype(np.int64)
    np.savez(path, jpeg=np.concatenate(blobs).astype(np.uint8), offsets=offsets, fps=np.float64(fps),
             obstacle_ahead=np.asarray(obstacle_ahead, bool), description=np.str_(description))


def _decode_rgb(data: np.ndarray, offsets: np.ndarray, path: str | Path) -> list[np.ndarray]:
    """The images encoded back to back in ``data`` (image ``i`` is ``data[offsets[i]:offsets[i + 1]]``),
    decoded to RGB arrays."""
    import cv2

    frames: list[np.ndarray] = []
    for i in range(len(offsets) - 1):
        img = cv2.imdecode(data[offsets[i]:offsets[i + 1]], cv2.IMREAD_COLOR)
        if img is None:
            raise InvalidInputError(f"{path}: frame {i} is not a decodable image")
        frames.append(img[..., ::-1].copy())
    return frames


def load_flight(path: str | Path) -> Flight:
    with np.load(path, allow_pickle=False) as z:
        data, off = z["jpeg"], z["offsets"]
        frames = _decode_rgb(data, off, path)
        return Flight(frames=frames, fps=float(z["fps"]), obstacle_ahead=z["obstacle_ahead"].copy(), description=str(z["description"]))


def demo_flight() -> Flight:
    """The shipped RGB flight of ``fastobstacle demo`` (made by ``fastobstacle dev samples flight``)."""
    with resources.as_file(resources.files("fastobstacle") / "data" / FLIGHT_FILE) as p:
        return load_flight(p)


@dataclass(frozen=True)
class DroneFrames:
    """RGB + LiDAR frames of the simulated drone-detection set (``fastobstacle detect-drones``' sample)."""

    names: list[str]
    rgb: list[np.ndarray]  # (H, W, 3) uint8, RGB order
    points: list[np.ndarray]  # (N, 3) float32 LiDAR frame; only the points that win an image pixel are kept
    boxes: list[np.ndarray]  # (n, 4) ground truth x1 y1 x2 y2 pixels (empty: target not visible)
    distance: np.ndarray  # target distance per frame, m
    camera: tuple[float, float, float, float, int, int]  # fx, fy, cx, cy, width, height
    T_cam_from_lidar: np.ndarray  # 4×4
    description: str

    def pinhole(self):
        from fastobstacle.geometry.camera import Pinhole

        fx, fy, cx, cy, w, h = self.camera
        return Pinhole(fx=fx, fy=fy, cx=cx, cy=cy, width=int(w), height=int(h))


def load_drone_frames(path: str | Path | None = None) -> DroneFrames:
    """The shipped drone frames (``path=None``) or a file written by :func:`make_drone_frames`."""
    if path is None:
        with resources.as_file(resources.files("fastobstacle") / "data" / DRONES_FILE) as p:
            return load_drone_frames(p)
    with np.load(path, allow_pickle=False) as z:
        off, poff, boff = z["png_offsets"], z["point_offsets"], z["box_offsets"]
        data, points, boxes = z["png"], z["points"], z["boxes"]
        n = len(off) - 1
        cam = z["camera"]
        return DroneFrames(
            names=[str(v) for v in z["names"]],
            rgb=_decode_rgb(data, off, path),
            points=[points[poff[i]:poff[i + 1]].copy() for i in range(n)],
            boxes=[boxes[boff[i]:boff[i + 1]].copy() for i in range(n)],
            distance=z["distance"].copy(), camera=(float(cam[0]), float(cam[1]), float(cam[2]), float(cam[3]),
                                                   int(cam[4]), int(cam[5])),
            T_cam_from_lidar=z["T_cam_from_lidar"].copy(), description=str(z["description"]))
