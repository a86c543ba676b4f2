"""Algorithm 1 over a batch of named depth maps (``fastobstacle detect``, ``fastobstacle demo --depth-only``):
one annotated picture per frame and ``summary.jsonl``, one JSON record per frame."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import cv2
import numpy as np

from fastobstacle._core import InvalidInputError
from fastobstacle._report import json_line
from fastobstacle.obstacles.algorithm1 import ObstacleDetector
from fastobstacle.obstacles.config import obstacle_config


def detect_depth_frames(frames: Iterable[tuple[str, np.ndarray]], out: str | Path, *, preset: str = "reference",
                        depth_range: tuple[float, float] | None = None, stop_distance: float = 1.5,
                        write_images: bool = True) -> list[dict]:
    """Runs Algorithm 1 with ``preset`` (:func:`~fastobstacle.obstacles.config.obstacle_config`, one detector per
    depth-map shape) over ``(name, depth)`` frames; writes ``<name>.png`` pictures (unless ``write_images`` is
    false) and ``summary.jsonl`` into ``out``. Returns the per-frame records (``{"frame": name, **to_dict()}``)."""
    out = Path(out)
    obstacle_config(preset, stop_distance=stop_distance, depth_range=depth_range)   # a wrong preset fails first
    out.mkdir(parents=True, exist_ok=True)
    detectors: dict[tuple[int, ...], ObstacleDetector] = {}
    records = []
    with open(out / "summary.jsonl", "w", encoding="utf-8") as summary:
        for name, depth in frames:
            det = detectors.get(depth.shape)
            if det is None:
                if depth.ndim != 2:
                    raise InvalidInputError(f"frames: {name!r} is not a 2-D depth map (shape {depth.shape})")
                det = detectors[depth.shape] = ObstacleDetector(obstacle_config(
                    preset, input_shape=depth.shape, stop_distance=stop_distance, depth_range=depth_range))
            result = det.detect(depth)
            rec = {"frame": name, **result.to_dict()}
            records.append(rec)
            summary.write(json_line(rec))
            if write_images:
                path = out / f"{name}.png"
                if not cv2.imwrite(str(path), result.plot(depth)):
                    raise OSError(f"could not write {path}")
    return records
