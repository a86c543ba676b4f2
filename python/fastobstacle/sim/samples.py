"""Regenerating the shipped samples from the simulated world (``fastobstacle dev samples flight | drones OUT``)."""

from __future__ import annotations

from pathlib import Path
import numpy as np
from fastobstacle.io.samples import Flight


def make_demo_flight(seed: int = 9, size: tuple[int, int] = (640, 480)) -> Flight:
    """Renders the demo flight with the simulator (extra ``sim``): a static-obstacle flight of SPEC §8."""
    from fastobstacle.sim import CameraConfig
    from fastobstacle.sim.datasets import fly, make_flight

    flight = make_flight("static", seed)
    frames, ahead = [], []
    for _t, frame, label in fly(flight, CameraConfig(size[0], size[1]), fps=10.0):
        frames.append(frame.rgb)
        ahead.append(label.obstacle)
    names = ", ".join(ob.name for ob in flight.scene.obstacles) or "no obstacles"
    desc = (f"Simulated flight (fastobstacle.sim, seed {seed}): {flight.category} obstacles ({names}) in a "
            f"{flight.scene.room.length:.1f} × {flight.scene.room.width:.1f} × {flight.scene.room.height:.1f} m room, "
            f"{len(frames)} frames at 10 fps, {size[0]}×{size[1]}, Tello field of view")
    return Flight(frames=frames, fps=10.0, obstacle_ahead=np.asarray(ahead, bool), description=desc)


def make_drone_frames(out: str | Path, *, seed: int = 21, count: int = 6) -> None:
    """Renders ``count`` drone-set frames with the simulator (extra ``sim``) and packs them into one ``.npz``
    (no pickles): PNG-encoded RGB, the LiDAR points that win a pixel of the image (the rest of the 360° scan
    projects nowhere or is hidden, so it is dropped to keep the file small; the sparse depth is unchanged),
    boxes, distances and the calibration."""
    import json
    import tempfile

    import cv2

    from fastobstacle.io.drone_set import load_drone_set
    from fastobstacle.geometry.projection import project_points_full
    from fastobstacle.sim.datasets import write_drone_set

    with tempfile.TemporaryDirectory() as tmp:
        write_drone_set(tmp, count=count, seed=seed)
        ds = load_drone_set(tmp)
        calib = json.loads((Path(tmp) / "calib.json").read_text())
    cam = ds.camera
    blobs, pts, boxes = [], [], []
    for fr in ds.frames:
        blobs.append(cv2.imencode(".png", np.ascontiguousarray(fr.rgb[..., ::-1]))[1].ravel())
        proj = project_points_full(fr.points, ds.T_cam_from_lidar, cam, rounding="floor")
        # the points that win a pixel, in scan order: re-projecting them gives the same sparse depth
        pts.append(fr.points[np.sort(proj.index[proj.index >= 0]), :3].astype(np.float32))
        boxes.append(fr.boxes.astype(np.float32))
    off = np.cumsum([0] + [len(b) for b in blobs]).astype(np.int64)
    poff = np.cumsum([0] + [len(p) for p in pts]).astype(np.int64)
    boff = np.cumsum([0] + [len(b) for b in boxes]).astype(np.int64)
    desc = (f"Simulated drone-detection frames (fastobstacle.sim write_drone_set, seed {seed}, {count} frames, "
            f"{cam.width}×{cam.height}, {calib['lidar']['channels']}-beam LiDAR)")
    np.savez_compressed(out, png=np.concatenate(blobs).astype(np.uint8), png_offsets=off,
                        points=np.concatenate(pts), point_offsets=poff, boxes=np.concatenate(boxes).reshape(-1, 4),
                        box_offsets=boff, distance=np.array([f.distance for f in ds.frames]),
                        names=np.array([f.name for f in ds.frames]), camera=np.array(cam.as_tuple(), np.float64),
                        T_cam_from_lidar=ds.T_cam_from_lidar, description=np.str_(desc))
