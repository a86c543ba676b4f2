"""FlightRecorder: every frame decision, safety event, command and pose of a flight, as JSON lines and an annotated video."""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path
from typing import Any
import cv2
import numpy as np
from fastobstacle._report import json_line
from fastobstacle._drawing import caption
from fastobstacle.obstacles.config import ObstacleConfig
from fastobstacle.runtime.pipeline.loop import FrameRecord
from fastobstacle.runtime.records import CommandLine, PoseLine, Record, SummaryLine

log = logging.getLogger(__name__)


# ------------------------------------------------------------------------------------------------ recording

class FlightRecorder:
    """Writes one flight: ``<name>.jsonl`` (one JSON object a line: ``frame``, ``state``, ``error``,
    ``command``, ``pose`` and ``summary`` records, each with ``t`` in seconds since the flight started; the
    schema is :mod:`fastobstacle.runtime.records`) and
    ``<name>.mp4`` (annotated video, mp4v, at ``fps``). Thread-safe; :meth:`close` flushes both."""

    def __init__(self, out: str | Path, name: str, *, fps: float = 30.0, config: ObstacleConfig | None = None,
                 video: bool = True) -> None:
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.name = name
        self.fps = float(fps)
        self.config = config
        self._lock = threading.Lock()
        self._jsonl = open(self.out / f"{name}.jsonl", "w", encoding="utf-8")
        self._video_enabled = video
        self._writer: cv2.VideoWriter | None = None
        self.video_path = self.out / f"{name}.mp4"
        self.jsonl_path = self.out / f"{name}.jsonl"
        self.state = "-"
        self.frames_written = 0
        self.t0 = time.monotonic()

    def record(self, rec: Record) -> None:
        if rec.get("type") == "state":
            self.state = rec["state"]   # type: ignore[typeddict-item]
        line = json_line(rec)   # the one JSON writer: numpy → Python, NaN → null
        with self._lock:
            if not self._jsonl.closed:
                self._jsonl.write(line)

    def command(self, t: float, rc: tuple[int, int, int, int] | None, state: str) -> None:
        line: CommandLine = {"type": "command", "t": round(t, 4), "rc": None if rc is None else list(rc), "land": rc is None,
                             "state": state}
        self.record(line)

    def pose(self, t: float, *, x: float, y: float, z: float, vx: float, mode: str, clearance: float) -> None:
        line: PoseLine = {"type": "pose", "t": round(t, 4), "x": x, "y": y, "z": z, "vx": vx, "mode": mode,
                          "clearance": clearance}
        self.record(line)

    def summary(self, result: dict[str, Any]) -> None:
        """The run's last line: ``type`` ``"summary"`` and ``result`` (a ``RunResult.to_dict()``)."""
        line: SummaryLine = {"type": "summary", **result}   # type: ignore[typeddict-item]
        self.record(line)

    def frame(self, frame: np.ndarray, rec: FrameRecord, detail: object | None = None) -> None:
        if not self._video_enabled:
            return
        bgr = np.ascontiguousarray(frame[..., ::-1])
        h, w = bgr.shape[:2]
        if self.config is not None:
            r0, r1, c0, c1 = self.config.roi.resolve(self.config.grid_shape)
            gr, gc = self.config.grid_shape
            colour = (0, 0, 255) if rec.raw_obstacle else (0, 200, 0)
            cv2.rectangle(bgr, (int(c0 * w / gc), int(r0 * h / gr)), (int(c1 * w / gc) - 1, int(r1 * h / gr) - 1), colour, 2)
        par = getattr(detail, "parallax", None)
        if par is not None and par.count:
            # The motion cue's points in the drone's path, nearer than the stop distance.
            for u, v in par.pixels[par.in_path]:
                cv2.circle(bgr, (int(round(u)), int(round(v))), 3, (0, 0, 255), -1, cv2.LINE_AA)
        text = f"{'OBSTACLE' if rec.confirmed else 'clear'}  roi {rec.roi_fraction:.2f}  {rec.latency_ms:.0f} ms  {self.state}"
        caption(bgr, text, (6, 18))
        with self._lock:
            if self._writer is None:
                self._writer = cv2.VideoWriter(str(self.video_path), cv2.VideoWriter.fourcc(*"mp4v"), self.fps, (w, h))
                if not self._writer.isOpened():
                    log.warning("cannot write %s; the flight is recorded without video", self.video_path)
                    self._video_enabled = False
                    return
            self._writer.write(bgr)
            self.frames_written += 1

    def close(self) -> None:
        with self._lock:
            if self._writer is not None:
                self._writer.release()
                self._writer = None
            if not self._jsonl.closed:
                self._jsonl.close()

