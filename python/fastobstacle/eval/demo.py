"""``fastobstacle demo``: RGB → the shipped depth model → Algorithm 1 on the shipped simulated flight, each
decision beside the simulator's corridor label."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import cv2

from fastobstacle._report import json_line
from fastobstacle.obstacles.config import obstacle_config


def monocular_demo(out: str | Path, *, preset: str = "reference", stop_distance: float = 1.5, threads: int = 2,
                   progress: Callable[[Iterable], Iterable] | None = None) -> dict[str, Any]:
    """Writes into ``out``: ``demo.mp4`` in the paper's layout (frame | depth in JET | obstacle map), every
    tenth frame (and the last) as a PNG, and ``summary.jsonl``, one record per frame with the simulator's
    ground truth (``obstacle_ahead_truth``). Returns ``{"description", "records", "agree", "video"}``."""
    from fastobstacle.depth.model import DepthModel
    from fastobstacle.io.samples import demo_flight
    from fastobstacle.obstacles.monocular import MonocularObstacleDetector

    out = Path(out)
    det = MonocularObstacleDetector(DepthModel.default(threads=threads),
                                    obstacle_config(preset, stop_distance=stop_distance))
    flight = demo_flight()
    out.mkdir(parents=True, exist_ok=True)
    video = out / "demo.mp4"
    writer = None
    records = []
    frames: Iterable = flight.frames if progress is None else progress(flight.frames)
    try:
        with open(out / "summary.jsonl", "w", encoding="utf-8") as summary:
            for i, frame in enumerate(frames):
                r = det.detect(frame, color="rgb")
                pic = r.plot(frame)
                if writer is None:
                    fourcc = cv2.VideoWriter.fourcc(*"mp4v")  # in cv2, not in its stubs
                    writer = cv2.VideoWriter(str(video), fourcc, flight.fps,
                                             (pic.shape[1], pic.shape[0]))
                    if not writer.isOpened():
                        raise OSError(f"cannot write {video} (no mp4v encoder in this OpenCV)")
                writer.write(pic)
                if i % 10 == 0 or i == len(flight.frames) - 1:
                    cv2.imwrite(str(out / f"frame_{i:04d}.png"), pic)
                rec = {"frame": i, "time_s": round(i / flight.fps, 3), **r.algorithm1.to_dict(),
                       "timings_ms": {k: round(v, 3) for k, v in r.timings_ms.items()},
                       "obstacle_ahead_truth": bool(flight.obstacle_ahead[i])}
                records.append(rec)
                summary.write(json_line(rec))
    finally:
        if writer is not None:
            writer.release()
    agree = sum(r["obstacle"] == r["obstacle_ahead_truth"] for r in records)
    return {"description": flight.description, "records": records, "agree": agree, "video": video}
