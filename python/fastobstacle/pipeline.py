"""The real-time loop: capture → perception → control, each in its own thread, the newest frame always wins.

Pieces, each usable alone:

- :class:`LatestFrame` — a one-slot mailbox. The capture thread overwrites it; perception takes whatever is
  newest. Frames that were overwritten before anyone took them are *dropped* and counted, never queued, so a
  slow detector never works on the past.
- :class:`Debouncer` — the paper's 0.5 s rule with hysteresis: an obstacle is *confirmed* only after the raw
  per-frame decision has said "obstacle" for ``on_after_s``, and released only after it has said "clear" for
  ``off_after_s``. Events shorter than that are ignored (SPEC §1, temporal rule).
- :class:`SafetyPolicy` — what the drone does on a confirmed obstacle, on lost video and on a lost link:
  ``"hover"`` (cancel all motion), ``"back_off"`` (fly backwards for a while, then hover) or ``"land"``.
  Forward motion is always cancelled while an obstacle is confirmed.
- :class:`Pipeline` — the threads, the per-frame latency from capture to decision, and the record of it all.

Frame sources yield ``(frame_rgb, capture_time)`` with ``time.monotonic()`` clocks; see the ``*Source``
classes. A controller is anything with ``send_rc(lr, fb, ud, yaw)``, ``land()`` and ``link_alive() -> bool``
(``fastobstacle.tello.TelloLink`` is one).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np

from ._core import InvalidInputError

log = logging.getLogger(__name__)

Action = Literal["hover", "back_off", "land"]
ACTIONS = ("hover", "back_off", "land")


@dataclass
class Stamped:
    """A frame and when it was captured (``time.monotonic()``), with its sequence number."""

    frame: np.ndarray
    t_capture: float
    seq: int


class LatestFrame:
    """One-slot, thread-safe mailbox: ``put`` overwrites, ``take`` waits for something newer than what the
    caller saw last. Overwritten, never-taken frames are counted in :attr:`dropped`."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._item: Stamped | None = None
        self._taken_seq = -1
        self._seq = 0
        self.dropped = 0
        self.closed = False

    def put(self, frame: np.ndarray, t_capture: float | None = None) -> None:
        with self._cond:
            if self._item is not None and self._item.seq > self._taken_seq:
                self.dropped += 1
            self._item = Stamped(frame, time.monotonic() if t_capture is None else t_capture, self._seq)
            self._seq += 1
            self._cond.notify_all()

    def take(self, timeout: float | None = None) -> Stamped | None:
        """The newest frame not taken yet, waiting up to ``timeout`` s; None on timeout or when closed."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            while not self.closed and (self._item is None or self._item.seq <= self._taken_seq):
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    return None
                self._cond.wait(left)
            if self._item is None or self._item.seq <= self._taken_seq:
                return None
            self._taken_seq = self._item.seq
            return self._item

    @property
    def last_put_time(self) -> float | None:
        with self._cond:
            return None if self._item is None else self._item.t_capture

    def close(self) -> None:
        with self._cond:
            self.closed = True
            self._cond.notify_all()


@dataclass(frozen=True)
class DebounceConfig:
    #: The raw decision must say "obstacle" this long before the obstacle is confirmed (the paper's 0.5 s).
    on_after_s: float = 0.5
    #: … and "clear" this long before it is released (hysteresis; 0.5 s by default too).
    off_after_s: float = 0.5

    def __post_init__(self) -> None:
        for name in ("on_after_s", "off_after_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise InvalidInputError(f"{name}: must be a finite number ≥ 0, got {v!r}")


class Debouncer:
    """Turns raw per-frame decisions into a confirmed state with the 0.5 s rule and hysteresis."""

    def __init__(self, config: DebounceConfig = DebounceConfig()) -> None:
        self.config = config
        self.confirmed = False
        self._since: float | None = None  # when the raw decision started to disagree with ``confirmed``

    def update(self, raw: bool, t: float) -> bool:
        """Feeds the decision of the frame captured at ``t``; returns the confirmed state."""
        if raw == self.confirmed:
            self._since = None
            return self.confirmed
        if self._since is None:
            self._since = t
        need = self.config.on_after_s if raw else self.config.off_after_s
        if t - self._since >= need:
            self.confirmed = raw
            self._since = None
        return self.confirmed


def debounce_events(times: np.ndarray, raw: np.ndarray, min_duration: float = 0.5) -> np.ndarray:
    """Offline version for evaluation: ``raw`` with every run (of True or False) shorter than
    ``min_duration`` seconds merged into its surroundings — the paper's "events under 0.5 s are ignored"."""
    times = np.asarray(times, float)
    out = np.asarray(raw, bool).copy()
    if out.size == 0:
        return out
    # Short obstacle events are removed first, then short gaps between obstacle events are filled.
    for value in (True, False):
        i = 0
        while i < out.size:
            j = i
            while j + 1 < out.size and out[j + 1] == out[i]:
                j += 1
            end = times[j + 1] if j + 1 < out.size else times[j] + (times[j] - times[j - 1] if j > 0 else 0.0)
            if out[i] == value and end - times[i] < min_duration and not (value is False and (i == 0 or j == out.size - 1)):
                out[i:j + 1] = not value
            i = j + 1
    return out


@dataclass(frozen=True)
class SafetyConfig:
    """What to do, and when."""

    #: Response to a confirmed obstacle.
    on_obstacle: Action = "hover"
    #: Response to no new video frame for ``video_timeout_s``.
    on_video_loss: Action = "hover"
    #: Response to no sign of the link (state packets) for ``link_timeout_s``.
    on_link_loss: Action = "land"
    video_timeout_s: float = 1.0
    link_timeout_s: float = 1.5
    #: rc speed (0..100) and duration of a back-off.
    back_off_speed: int = 30
    back_off_s: float = 1.0
    #: With the policy disabled the pilot's commands pass unchanged (for the with/without comparison).
    enabled: bool = True

    def __post_init__(self) -> None:
        for name in ("on_obstacle", "on_video_loss", "on_link_loss"):
            if getattr(self, name) not in ACTIONS:
                raise InvalidInputError(f"{name}: expected one of {ACTIONS}, got {getattr(self, name)!r}")
        for name in ("video_timeout_s", "link_timeout_s", "back_off_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise InvalidInputError(f"{name}: must be a finite number > 0, got {v!r}")
        if not (isinstance(self.back_off_speed, int) and 0 < self.back_off_speed <= 100):
            raise InvalidInputError(f"back_off_speed: must be an integer in 1..100, got {self.back_off_speed!r}")


RC = tuple[int, int, int, int]  # left/right, forward/back, up/down, yaw, each −100..100


class SafetyPolicy:
    """Filters the pilot's rc command given the confirmed obstacle state and the health of video and link.
    Returns the command to send and, when it changes, the reason (for the record)."""

    def __init__(self, config: SafetyConfig = SafetyConfig()) -> None:
        self.config = config
        self.state = "ok"  # ok | obstacle | video_lost | link_lost | landed
        self._back_off_until = 0.0
        self._land_sent = False

    def filter(self, pilot: RC, *, obstacle: bool, video_age_s: float, link_alive: bool, now: float) -> tuple[RC | None, str]:
        """``(rc, state)``; rc None means "send land instead" (once)."""
        c = self.config
        if not c.enabled:
            return pilot, "disabled"
        if self.state == "landed":
            return (0, 0, 0, 0), "landed"
        if not link_alive:
            return self._act(c.on_link_loss, "link_lost", now)
        if video_age_s > c.video_timeout_s:
            return self._act(c.on_video_loss, "video_lost", now)
        if obstacle:
            return self._act(c.on_obstacle, "obstacle", now, pilot)
        self.state = "ok"
        return pilot, "ok"

    def _act(self, action: str, state: str, now: float, pilot: RC = (0, 0, 0, 0)) -> tuple[RC | None, str]:
        entering = self.state != state
        self.state = state
        if action == "land":
            if not self._land_sent:
                self._land_sent = True
                self.state = "landed"
                return None, state
            return (0, 0, 0, 0), state
        if action == "back_off":
            if entering:
                self._back_off_until = now + self.config.back_off_s
            if now < self._back_off_until:
                return (0, -self.config.back_off_speed, 0, 0), state
            return (0, 0, 0, 0), state
        # hover: no forward motion; sideways, vertical and yaw commands of the pilot are cancelled too, so
        # the drone holds where it is until the pilot (or the obstacle) changes.
        lr, fb, ud, yaw = pilot
        return (0, min(fb, 0), 0, 0), state


class Controller(Protocol):
    def send_rc(self, lr: int, fb: int, ud: int, yaw: int) -> None: ...
    def land(self) -> None: ...
    def link_alive(self) -> bool: ...


@dataclass
class FrameRecord:
    seq: int
    t_capture: float
    t_decision: float
    raw_obstacle: bool
    confirmed: bool
    roi_fraction: float
    perception_ms: float

    @property
    def latency_ms(self) -> float:
        return (self.t_decision - self.t_capture) * 1e3


@dataclass
class PipelineStats:
    frames_captured: int = 0
    frames_processed: int = 0
    frames_dropped: int = 0
    perception_errors: int = 0
    records: list[FrameRecord] = field(default_factory=list)
    commands: list[tuple[float, RC | None, str]] = field(default_factory=list)

    def latency_ms(self) -> np.ndarray:
        return np.array([r.latency_ms for r in self.records])


Perceive = Callable[[np.ndarray], tuple[bool, float]]
Pilot = Callable[[float], RC]


class Pipeline:
    """Capture, perception and control threads around one :class:`LatestFrame`.

    ``perceive(frame) -> (obstacle, roi_fraction)`` runs on each newest frame (wrap a
    :class:`~fastobstacle.monocular.MonocularObstacleDetector`); an exception in it is logged, counted and
    treated as "no decision" — the video-age check then brings the drone to the safe state. ``pilot(t)`` gives
    the desired rc command; the control loop runs at ``control_hz`` and sends the policy's filtered command.
    """

    def __init__(self, source: Iterator[tuple[np.ndarray, float]], perceive: Perceive, controller: Controller, pilot: Pilot, *,
                 safety: SafetyConfig = SafetyConfig(), debounce: DebounceConfig = DebounceConfig(), control_hz: float = 20.0,
                 on_record: Callable[[dict], None] | None = None) -> None:
        if not control_hz > 0:
            raise InvalidInputError(f"control_hz: must be > 0, got {control_hz}")
        self.source, self.perceive, self.controller, self.pilot = source, perceive, controller, pilot
        self.policy = SafetyPolicy(safety)
        self.debouncer = Debouncer(debounce)
        self.control_hz = float(control_hz)
        self.on_record = on_record
        self.mailbox = LatestFrame()
        self.stats = PipelineStats()
        self._stop = threading.Event()
        self._confirmed = False
        self._last_decision_capture: float | None = None
        self._lock = threading.Lock()
        self._threads: list[threading.Thread] = []
        self.t_start = time.monotonic()

    # --- threads -----------------------------------------------------------------------------------------
    def _capture(self) -> None:
        try:
            for frame, t in self.source:
                if self._stop.is_set():
                    break
                self.mailbox.put(frame, t)
                self.stats.frames_captured += 1
        except Exception:  # a broken source is a lost video, which the control loop handles
            log.exception("frame source failed")
        finally:
            log.info("capture ended")

    def _perception(self) -> None:
        while not self._stop.is_set():
            item = self.mailbox.take(timeout=0.1)
            if item is None:
                continue
            t0 = time.monotonic()
            try:
                raw, roi = self.perceive(item.frame)
            except Exception:
                self.stats.perception_errors += 1
                log.exception("perception failed on frame %d", item.seq)
                continue
            t1 = time.monotonic()
            with self._lock:
                confirmed = self.debouncer.update(bool(raw), item.t_capture)
                self._confirmed = confirmed
                self._last_decision_capture = item.t_capture
            rec = FrameRecord(item.seq, item.t_capture, t1, bool(raw), confirmed, float(roi), (t1 - t0) * 1e3)
            self.stats.records.append(rec)
            self.stats.frames_processed += 1
            if self.on_record:
                self.on_record({"type": "frame", "seq": rec.seq, "t": round(rec.t_capture - self.t_start, 4),
                                "raw": rec.raw_obstacle, "confirmed": rec.confirmed, "roi_fraction": round(rec.roi_fraction, 4),
                                "latency_ms": round(rec.latency_ms, 3), "perception_ms": round(rec.perception_ms, 3)})

    def _control(self) -> None:
        period = 1.0 / self.control_hz
        next_t = time.monotonic()
        last_state = None
        while not self._stop.is_set():
            now = time.monotonic()
            with self._lock:
                confirmed = self._confirmed
                last = self._last_decision_capture
            # Video counts as alive only while fresh decisions arrive: a frozen stream, a dead source and a
            # failing model all age it.
            age = (now - last) if last is not None else (now - self.t_start)
            rc, state = self.policy.filter(self.pilot(now - self.t_start), obstacle=confirmed, video_age_s=age,
                                           link_alive=self.controller.link_alive(), now=now)
            if rc is None:
                self.controller.land()
            else:
                self.controller.send_rc(*rc)
            self.stats.commands.append((now - self.t_start, rc, state))
            if state != last_state:
                log.warning("safety state: %s", state) if state not in ("ok", "disabled") else log.info("safety state: %s", state)
                if self.on_record:
                    self.on_record({"type": "state", "t": round(now - self.t_start, 4), "state": state, "rc": rc})
                last_state = state
            next_t += period
            time.sleep(max(0.0, next_t - time.monotonic()))

    # --- lifecycle ---------------------------------------------------------------------------------------
    def start(self) -> Pipeline:
        self.t_start = time.monotonic()
        for name, fn in (("capture", self._capture), ("perception", self._perception), ("control", self._control)):
            t = threading.Thread(target=fn, name=f"fastobstacle-{name}", daemon=True)
            t.start()
            self._threads.append(t)
        return self

    def stop(self, timeout: float = 2.0) -> PipelineStats:
        self._stop.set()
        self.mailbox.close()
        for t in self._threads:
            t.join(timeout)
        self.stats.frames_dropped = self.mailbox.dropped
        return self.stats

    def run(self, duration_s: float) -> PipelineStats:
        self.start()
        try:
            time.sleep(duration_s)
        finally:
            stats = self.stop()
        return stats

    def __enter__(self) -> Pipeline:
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.stop()


# --- frame sources --------------------------------------------------------------------------------------------

def video_file_source(path: str | Path, *, realtime: bool = True) -> Iterator[tuple[np.ndarray, float]]:
    """RGB frames of a video file, paced at its frame rate when ``realtime``."""
    import cv2

    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise InvalidInputError(f"path: cannot open video {path}")
    fps = cap.get(cv2.CAP_PROP_FPS) or 30.0
    t0 = time.monotonic()
    k = 0
    try:
        while True:
            ok, bgr = cap.read()
            if not ok:
                return
            if realtime:
                time.sleep(max(0.0, t0 + k / fps - time.monotonic()))
            k += 1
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
    t0 = time.monotonic()
    for k, p in enumerate(files):
        if realtime:
            time.sleep(max(0.0, t0 + k / fps - time.monotonic()))
        bgr = cv2.imread(str(p), cv2.IMREAD_COLOR)
        if bgr is None:
            raise InvalidInputError(f"folder: cannot read {p}")
        yield np.ascontiguousarray(bgr[..., ::-1]), time.monotonic()


def array_source(frames: list[np.ndarray], *, fps: float = 30.0, realtime: bool = True) -> Iterator[tuple[np.ndarray, float]]:
    """Frames from memory (RGB), at ``fps``."""
    t0 = time.monotonic()
    for k, f in enumerate(frames):
        if realtime:
            time.sleep(max(0.0, t0 + k / fps - time.monotonic()))
        yield f, time.monotonic()
