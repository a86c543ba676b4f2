"""FlightRecorder: every frame decision, safety event, command and pose of a flight, as JSON lines and an annotated video."""

from __future__ import annotations

import logging
import queue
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
    ``<name>.mp4`` (annotated video, mp4v, at ``fps``). Thread-safe.

    Off the critical path: :meth:`frame` only puts the frame into a bounded queue (``queue_size`` frames) and
    returns; the video thread (``fastobstacle-recorder``) draws and encodes. When it falls behind, new frames
    are dropped, never waited for, and counted (:attr:`video_frames_dropped`, :meth:`health`), so recording
    never adds to capture → decision latency. A failure of the video thread is logged, counted, ends the video
    (the JSON lines go on) and is raised once from the next :meth:`frame` call, so the pipeline sees it.

    A context manager: ``with FlightRecorder(out, name) as rec: ...`` closes both files whatever happens;
    :meth:`close` is idempotent and waits at most ``close_timeout_s`` for the video thread."""

    def __init__(self, out: str | Path, name: str, *, fps: float = 30.0, config: ObstacleConfig | None = None,
                 video: bool = True, queue_size: int = 8, close_timeout_s: float = 5.0) -> None:
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.name = name
        self.fps = float(fps)
        self.config = config
        self.close_timeout_s = float(close_timeout_s)
        self._lock = threading.Lock()
        self.video_path = self.out / f"{name}.mp4"
        self.jsonl_path = self.out / f"{name}.jsonl"
        self._jsonl = open(self.jsonl_path, "w", encoding="utf-8")
        self._video_enabled = video
        self._writer: cv2.VideoWriter | None = None
        self._queue: queue.Queue[tuple[np.ndarray, FrameRecord, object | None, str] | None] = queue.Queue(maxsize=max(1, int(queue_size)))
        self._thread: threading.Thread | None = None
        self._closed = False
        self._released = False
        self._error_to_raise: str | None = None
        self.state = "-"
        self.frames_written = 0
        #: Frames not recorded because the video thread was behind (the queue was full).
        self.video_frames_dropped = 0
        self.video_errors = 0
        self.last_video_error: str | None = None
        self.t0 = time.monotonic()

    def __enter__(self) -> FlightRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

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

    def health(self) -> dict[str, Any]:
        """The video thread's counters: frames written, dropped (queue full) and queued, errors, the last one."""
        th = self._thread
        return {"video_thread_alive": th is not None and th.is_alive(), "video_frames_written": self.frames_written,
                "video_frames_dropped": self.video_frames_dropped, "video_frames_queued": self._queue.qsize(),
                "video_errors": self.video_errors, "last_video_error": self.last_video_error}

    def frame(self, frame: np.ndarray, rec: FrameRecord, detail: object | None = None) -> None:
        """Queues the frame for the video thread; never waits (a full queue drops it, counted)."""
        if self._error_to_raise is not None:
            msg, self._error_to_raise = self._error_to_raise, None
            raise RuntimeError(f"recorder: the video thread failed ({msg}); recording without video")
        if not self._video_enabled or self._closed:
            return
        if self._thread is None:
            with self._lock:
                if self._thread is None and not self._closed:
                    self._thread = threading.Thread(target=self._video_loop, name="fastobstacle-recorder", daemon=True)
                    self._thread.start()
        try:
            self._queue.put_nowait((frame, rec, detail, self.state))
        except queue.Full:
            self.video_frames_dropped += 1

    def _video_loop(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            try:
                self._write(*item)
            except Exception as exc:   # never a silent dead thread: logged, counted, raised from frame()
                self.video_errors += 1
                self.last_video_error = f"{type(exc).__name__}: {exc}"
                log.exception("recorder: writing %s failed; recording without video", self.video_path)
                self._video_enabled = False
                self._error_to_raise = self.last_video_error
                return

    def _write(self, frame: np.ndarray, rec: FrameRecord, detail: object | None, state: str) -> None:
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
        text = f"{'OBSTACLE' if rec.confirmed else 'clear'}  roi {rec.roi_fraction:.2f}  {rec.latency_ms:.0f} ms  {state}"
        caption(bgr, text, (6, 18))
        with self._lock:
            if self._released:   # close() gave up waiting for this thread
                return
            if self._writer is None:
                self._writer = cv2.VideoWriter(str(self.video_path), cv2.VideoWriter.fourcc(*"mp4v"), self.fps, (w, h))
                if not self._writer.isOpened():
                    log.warning("cannot write %s; the flight is recorded without video", self.video_path)
                    self._video_enabled = False
                    return
            self._writer.write(bgr)
            self.frames_written += 1

    def close(self) -> None:
        """Lets the video thread write what is queued (at most ``close_timeout_s``), then closes both files."""
        if self._closed:
            return
        self._closed = True
        th = self._thread
        if th is not None:
            try:
                self._queue.put(None, timeout=self.close_timeout_s)
            except queue.Full:
                log.warning("recorder: the video thread is stuck; closing without the queued frames")
            th.join(self.close_timeout_s)
            if th.is_alive():
                log.warning("recorder: the video thread did not end within %.1f s", self.close_timeout_s)
        with self._lock:
            self._released = True
            if self._writer is not None:
                self._writer.release()
                self._writer = None
            if not self._jsonl.closed:
                self._jsonl.close()
        if self.video_frames_dropped:
            log.info("recorder: %d video frames dropped (the video thread was behind)", self.video_frames_dropped)
