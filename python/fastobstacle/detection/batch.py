"""Drone detection over a batch of RGB + LiDAR frames (``fastobstacle detect-drones``): one annotated PNG per
frame (detections in colour, ground truth in white, the depth channel beside) and ``detections.jsonl``."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from fastobstacle._drawing import depth_to_jet
from fastobstacle._report import json_line


def detect_drone_frames(frames: Iterable[tuple], finder: Any, out: str | Path, *, camera: Any = None,
                        T_cam_from_lidar: np.ndarray | None = None, draw_truth: bool = True) -> list[dict]:
    """Runs ``finder`` (a :class:`~fastobstacle.detection.drones.DroneFinder`) over ``(name, rgb, points,
    ground-truth boxes)`` frames — or ``(name, rgb, points, boxes, camera, T_cam_from_lidar)`` where each frame
    has its own calibration (KITTI) — and writes ``<name>.png`` and ``detections.jsonl`` into ``out``. ``points``
    may be None for the RGB-only input. Returns the per-frame records."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    kind = finder.config.input
    records = []
    with (out / "detections.jsonl").open("w", encoding="utf-8") as fh:
        for frame in frames:
            name, rgb, points, gt = frame[:4]
            cam, T = (frame[4], frame[5]) if len(frame) == 6 else (camera, T_cam_from_lidar)
            dets = finder.detect(rgb, points=points, T_cam_from_lidar=T, camera=cam)
            picture = dets.plot(color="rgb")[..., ::-1].copy()  # drawn in RGB, written as BGR
            if draw_truth:
                for b in gt:
                    x1, y1, x2, y2 = (int(round(v)) for v in b)
                    cv2.rectangle(picture, (x1, y1), (x2, y2), (255, 255, 255), 1, cv2.LINE_AA)
            if kind != "rgb":
                # the depth channel the detector saw, beside the picture
                depth = depth_to_jet(dets.image[..., 3], range=(0, 255))  # code 0 = no depth: black
                picture = np.concatenate([picture, depth], axis=1)
            path = out / f"{name}.png"
            if not cv2.imwrite(str(path), picture):
                raise OSError(f"could not write {path}")
            rec = {"frame": name, "input": kind, "detections": dets.to_list(),
                   "ground_truth_xyxy": [[float(v) for v in b] for b in gt],
                   "timings_ms": {k: round(v, 3) for k, v in dets.timings_ms.items()}}
            records.append(rec)
            fh.write(json_line(rec))
    return records
