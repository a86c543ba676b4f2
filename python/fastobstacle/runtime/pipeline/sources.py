"""Frame sources for the loop: video files, cameras, image folders, arrays and the Tello."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Protocol, TypeVar
import numpy as np
from fastobstacle._core import InvalidInputError
from fastobstacle._validate import check_number


T = TypeVar("T")


def paced(items: Iterable[T], fps: float, *, realtime: bool = True, clock: Callable[[], float] = time.monotonic,
          sleep: Callable[[float], object] = time.sleep) -> Iterator[T]:
    """``items``, the ``k``-th not before ``t0 + k / fps`` (``t0``: when pacing started), the one pacing loop of
    every frame source. A consumer that falls behind gets the late items at once, until it has caught up with
    the schedule (the schedule does not slip). ``realtime=False`` passes the items through unpaced. ``clock``
    and ``sleep`` are for tests."""
    fps = check_number(fps, "fps", min=0, min_open=True)
    if not realtime:
        yield from items
        return
    t0 = clock()
    for k, item in enumerate(items):
        delay = t0 + k / fps - clock()
        if delay > 0:
            sleep(delay)
        yield item


class FrameLink(Protocol):
    """What :class:`TelloSource` needs of a :class:`~fastobstacle.runtime.tello.link.TelloLink`: the newest
    decoded RGB frame (the same object until a new one arrives), or None."""

    def frame(self) -> np.ndarray | None: ...


# --- frame sources --------------------------------------------------------------------------------------------

def video_file_source(path: str | Path, *, realtime: bool = True) -> Iterator[tuple[np.ndarray, float]]:
    """RGB frames of a video file, paced at its frame rate when ``realtime``."""
    import cv2

    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise InvalidInputError(f"path: cannot open video {path}")
    fps = cap.get(cv2.CAP_PROP_FPS) or 30.0

    def read() -> Iterator[np.ndarray]:
        while True:
            ok, bgr = cap.read()
            if not ok:
                return
            yield bgr

    try:
        for bgr in paced(read(), fps, realtime=realtime):
            yield np.ascontiguousarray(bgr[..., ::-1]), time.monotonic()
    finally:
        cap.release()


def camera_source(index: int = 0) -> Iterator[tuple[np.ndarray, float]]:
    """RGB frames of a local camera (OpenCV index)."""
    import cv2

    cap = cv2.VideoCapture(int(index))
    if not cap.isOpened():
        raise InvalidInputError(f"index: no camera {index}")
    try:
        while True:
            ok, bgr = cap.read()
            if not ok:
                return
            yield np.ascontiguousarray(bgr[..., ::-1]), time.monotonic()
    finally:
        cap.release()


def image_folder_source(folder: str | Path, *, fps: float = 10.0, realtime: bool = True) -> Iterator[tuple[np.ndarray, float]]:
    """RGB frames of the images in a folder, in name order, at ``fps``."""
    import cv2

    files = sorted(p for p in Path(folder).iterdir() if p.suffix.lower() in (".png", ".jpg", ".jpeg"))
    if not files:
        raise InvalidInputError(f"folder: {folder} holds no .png or .jpg images")
    for p in paced(files, fps, realtime=realtime):
        bgr = cv2.imread(str(p), cv2.IMREAD_COLOR)
        if bgr is None:
            raise InvalidInputError(f"folder: cannot read {p}")
        yield np.ascontiguousarray(bgr[..., ::-1]), time.monotonic()


def array_source(frames: list[np.ndarray], *, fps: float = 30.0, realtime: bool = True) -> Iterator[tuple[np.ndarray, float]]:
    """Frames from memory (RGB), at ``fps``."""
    for f in paced(frames, fps, realtime=realtime):
        yield f, time.monotonic()


class TelloSource:
    """The newest frames of a :class:`fastobstacle.tello.TelloLink` (djitellopy's decoder thread behind it):
    yields each new frame once, with the time the link first saw it. Iterating ends on :meth:`close`; a
    silent stream just yields nothing (the pipeline's video-age check acts on that)."""

    def __init__(self, link: FrameLink, *, poll_s: float = 0.004) -> None:
        if not callable(getattr(link, "frame", None)):
            raise TypeError(f"link: expected a TelloLink (with frame()), got {type(link).__name__}")
        self.link, self.poll_s = link, check_number(poll_s, "poll_s", min=0, min_open=True, max=1)
        self._closed = threading.Event()

    def __iter__(self) -> Iterator[tuple[np.ndarray, float]]:
        last = None
        while not self._closed.is_set():
            frame = self.link.frame()
            if frame is not None and frame is not last:
                last = frame
                yield frame, time.monotonic()
            else:
                self._closed.wait(self.poll_s)

    def close(self) -> None:
        self._closed.set()
