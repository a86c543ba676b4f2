"""RGB frames from what a user holds: image files, folders of them, video files and cameras.

:func:`iter_rgb_frames` turns a list of sources into one stream of :class:`RgbFrame` (name, time, RGB), in
order: an image file is one frame; a folder is its images sorted by name (a photo series or an exported
sequence); a video file (``.mp4``, ``.avi``, ``.mov``, ``.mkv``, ``.h264``, …) is its frames with the container's
timestamps; a camera index (``"0"``, ``"1"``, …) is a live camera read until it stops or ``max_frames``.
Images carry no time: they are spaced ``1 / fps`` apart, so a folder exported from a video at a known rate can
still feed the motion cue.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from fastobstacle._validate import check_int, check_number
from fastobstacle.errors import InvalidInputError

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".ppm", ".pgm")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".m4v", ".webm", ".h264", ".264", ".mpg", ".mpeg", ".ts")


@dataclass(frozen=True)
class RgbFrame:
    """One frame: ``name`` (file stem, or ``<video stem>_<n>``), ``t`` (seconds from the start of its source),
    ``rgb`` (H×W×3 uint8, RGB order) and ``source`` (the path or camera it came from)."""

    name: str
    t: float
    rgb: np.ndarray
    source: str


def _read_image(path: Path) -> np.ndarray:
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise InvalidInputError(f"sources: cannot read {path} as an image")
    return np.ascontiguousarray(bgr[..., ::-1])


def _is_camera(source: str) -> bool:
    return source.isdigit() and not Path(source).exists()


def _video_frames(capture, label: str, stem: str, fps: float, max_frames: int | None) -> Iterator[RgbFrame]:
    native = float(capture.get(cv2.CAP_PROP_FPS) or 0.0)
    rate = native if 1.0 <= native <= 1000.0 else fps
    n = 0
    try:
        while max_frames is None or n < max_frames:
            ok, bgr = capture.read()
            if not ok or bgr is None:
                break
            ms = float(capture.get(cv2.CAP_PROP_POS_MSEC) or 0.0)
            # containers without timestamps (and cameras) report 0 for every frame: count frames at the rate
            t = ms / 1e3 if ms > 0 else n / rate
            yield RgbFrame(f"{stem}_{n:06d}", t, np.ascontiguousarray(bgr[..., ::-1]), label)
            n += 1
    finally:
        capture.release()
    if n == 0:
        raise InvalidInputError(f"sources: {label} gave no frames (not a video this OpenCV can decode?)")


def iter_rgb_frames(sources: Sequence[str | Path], *, fps: float = 30.0, max_frames: int | None = None) -> Iterator[RgbFrame]:
    """Every frame of ``sources`` in order (module docstring). ``fps`` spaces image frames (and videos without
    a frame rate); ``max_frames`` caps the whole stream (a camera runs until it does). Raises
    :class:`~fastobstacle.errors.InvalidInputError` naming a source that does not exist, is empty or cannot
    be decoded — before any frame of a later source is read."""
    check_number(fps, "fps", min=0.0, min_open=True)
    if max_frames is not None:
        check_int(max_frames, "max_frames", min=1)
    if isinstance(sources, (str, Path)):
        sources = [sources]
    if not sources:
        raise InvalidInputError("sources: give at least one image, folder, video or camera index")
    plan: list[tuple[str, object]] = []
    for s in sources:
        text = str(s)
        if _is_camera(text):
            plan.append(("camera", int(text)))
            continue
        p = Path(text)
        if not p.exists():
            raise InvalidInputError(f"sources: {p} does not exist (give an image, a folder, a video or a camera index)")
        if p.is_dir():
            images = sorted(f for f in p.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES)
            if not images:
                raise InvalidInputError(f"sources: {p} holds no images ({', '.join(IMAGE_SUFFIXES)})")
            plan.extend(("image", f) for f in images)
        elif p.suffix.lower() in IMAGE_SUFFIXES:
            plan.append(("image", p))
        elif p.suffix.lower() in VIDEO_SUFFIXES:
            plan.append(("video", p))
        else:
            raise InvalidInputError(f"sources: {p} is neither an image ({', '.join(IMAGE_SUFFIXES)}) nor a video "
                                    f"({', '.join(VIDEO_SUFFIXES)})")
    return _frames(plan, fps, max_frames)


def _frames(plan, fps: float, max_frames: int | None) -> Iterator[RgbFrame]:
    n = 0
    k_image = 0
    for kind, what in plan:
        left = None if max_frames is None else max_frames - n
        if left is not None and left <= 0:
            return
        if kind == "image":
            path = Path(what)   # type: ignore[arg-type]
            yield RgbFrame(path.stem, k_image / fps, _read_image(path), str(path))
            k_image += 1
            n += 1
            continue
        if kind == "video":
            path = Path(what)   # type: ignore[arg-type]
            capture = cv2.VideoCapture(str(path))
            label, stem = str(path), path.stem
        else:
            capture = cv2.VideoCapture(int(what))   # type: ignore[call-overload]
            label, stem = f"camera {what}", f"camera{what}"
        if not capture.isOpened():
            raise InvalidInputError(f"sources: cannot open {label}")
        for frame in _video_frames(capture, label, stem, fps, left):
            yield frame
            n += 1
