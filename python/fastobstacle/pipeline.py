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

Frame sources yield ``(frame_rgb, capture_time)`` with ``time.monotonic()`` clocks; see the ``*_source``
functions (``sim_flight_source`` renders the simulated world) and :class:`TelloSource`. A controller is anything with
``send_rc(lr, fb, ud, yaw)``, ``land()`` and either ``link_age_s() -> float`` (seconds since the last sign of
the drone; the policy's ``link_timeout_s`` is applied to it) or ``link_alive() -> bool``;
:class:`TelloController` adapts a :class:`fastobstacle.tello.TelloLink`.

Memory stays flat however long the loop runs: the per-frame and per-command history kept in
:class:`PipelineStats` is a bounded window (``history`` entries); whatever must be kept in full goes to the
``on_record`` callback (the recorder writes it to disk as JSON lines).
"""

from __future__ import annotations

import inspect
import logging
import math
import threading
import time
from collections import deque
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


#: Seconds of floating-point slack in duration comparisons.
_TIME_EPS = 1e-9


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
        # The tolerance keeps frame times like 2.3 − 2.0 (= 0.2999…) from missing an exact 0.3 s.
        if t - self._since >= need - _TIME_EPS:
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
            if out[i] == value and end - times[i] < min_duration - _TIME_EPS and not (value is False and (i == 0 or j == out.size - 1)):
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
    def link_alive(self) -> bool: ...   # or link_age_s() -> float, preferred when present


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


#: Frame records and commands kept in memory by default (the newest; older ones only reach ``on_record``).
DEFAULT_HISTORY = 2000


@dataclass
class PipelineStats:
    frames_captured: int = 0
    frames_processed: int = 0
    frames_dropped: int = 0
    perception_errors: int = 0
    commands_sent: int = 0
    #: The newest frame records and commands, bounded so that a long flight does not grow memory.
    records: deque = field(default_factory=lambda: deque(maxlen=DEFAULT_HISTORY))
    commands: deque = field(default_factory=lambda: deque(maxlen=DEFAULT_HISTORY))
    #: Every change of the safety state: (seconds since start, state), all of them (they are few).
    transitions: list[tuple[float, str]] = field(default_factory=list)
    #: Running latency totals over every processed frame (not only the window).
    latency_sum_ms: float = 0.0
    latency_max_ms: float = 0.0

    def latency_ms(self) -> np.ndarray:
        """Capture-to-decision latency of the frames in the window."""
        return np.array([r.latency_ms for r in self.records])

    @property
    def latency_mean_ms(self) -> float:
        return self.latency_sum_ms / self.frames_processed if self.frames_processed else math.nan


Perceive = Callable[[np.ndarray], tuple]
Pilot = Callable[[float], RC]


class Pipeline:
    """Capture, perception and control threads around one :class:`LatestFrame`.

    ``perceive(frame) -> (obstacle, roi_fraction[, detail])`` runs on each newest frame (wrap a
    :class:`~fastobstacle.monocular.MonocularObstacleDetector`, see ``fastobstacle.fly.monocular_perception``);
    an exception in it is logged, counted and treated as "no decision" — the video-age check then brings the
    drone to the safe state within ``safety.video_timeout_s`` (+ one control period). ``pilot(t)`` gives the
    desired rc command; the control loop runs at ``control_hz`` and sends the policy's filtered command.

    Callbacks (each called from the thread named; keep them short, an exception in one is logged and does not
    stop the loop): ``on_record(dict)`` with every frame decision, safety-state change and perception error
    (perception and control threads); ``on_frame(frame, record, detail)`` after each decision (perception
    thread: the recorder draws and writes the annotated video there); ``on_command(t, rc, state)`` with every
    command sent (control thread).
    """

    def __init__(self, source: Iterator[tuple[np.ndarray, float]], perceive: Perceive, controller: Controller, pilot: Pilot, *,
                 safety: SafetyConfig = SafetyConfig(), debounce: DebounceConfig = DebounceConfig(), control_hz: float = 20.0,
                 on_record: Callable[[dict], None] | None = None,
                 on_frame: Callable[[np.ndarray, FrameRecord, Any], None] | None = None,
                 on_command: Callable[[float, RC | None, str], None] | None = None,
                 history: int = DEFAULT_HISTORY) -> None:
        if not (isinstance(control_hz, (int, float)) and math.isfinite(control_hz) and control_hz > 0):
            raise InvalidInputError(f"control_hz: must be a finite number > 0, got {control_hz!r}")
        if not callable(perceive):
            raise InvalidInputError(f"perceive: expected a callable frame -> (obstacle, roi_fraction), got {type(perceive).__name__}")
        if not callable(pilot):
            raise InvalidInputError(f"pilot: expected a callable t -> (lr, fb, ud, yaw), got {type(pilot).__name__}")
        for name in ("send_rc", "land"):
            if not callable(getattr(controller, name, None)):
                raise InvalidInputError(f"controller: needs a {name}() method, got {type(controller).__name__}")
        if not (callable(getattr(controller, "link_age_s", None)) or callable(getattr(controller, "link_alive", None))):
            raise InvalidInputError(f"controller: needs link_age_s() or link_alive(), got {type(controller).__name__}")
        if isinstance(history, bool) or not isinstance(history, int) or history < 1:
            raise InvalidInputError(f"history: expected an integer ≥ 1, got {history!r}")
        if not isinstance(safety, SafetyConfig):
            raise InvalidInputError(f"safety: expected a SafetyConfig, got {type(safety).__name__}")
        if not isinstance(debounce, DebounceConfig):
            raise InvalidInputError(f"debounce: expected a DebounceConfig, got {type(debounce).__name__}")
        self.source, self.perceive, self.controller, self.pilot = source, perceive, controller, pilot
        self.policy = SafetyPolicy(safety)
        self.debouncer = Debouncer(debounce)
        self.control_hz = float(control_hz)
        self.on_record, self.on_frame, self.on_command = on_record, on_frame, on_command
        self.mailbox = LatestFrame()
        self.stats = PipelineStats(records=deque(maxlen=history), commands=deque(maxlen=history))
        self._stop = threading.Event()
        self._confirmed = False
        self._last_decision_capture: float | None = None
        self._lock = threading.Lock()
        self._threads: list[threading.Thread] = []
        self.state = "starting"
        self.t_start = time.monotonic()

    # --- helpers -----------------------------------------------------------------------------------------
    def _emit(self, callback: Callable | None, *args: Any) -> None:
        if callback is None:
            return
        try:
            callback(*args)
        except Exception:   # a broken recorder must not take the flight down
            log.exception("pipeline callback %r failed", getattr(callback, "__name__", callback))

    def _link_ok(self) -> bool:
        c = self.controller
        age_fn = getattr(c, "link_age_s", None)
        if callable(age_fn):
            return float(age_fn()) <= self.policy.config.link_timeout_s
        return bool(c.link_alive())

    def video_age_s(self, now: float | None = None) -> float:
        """Seconds since the capture time of the newest frame that got a decision (since start before any)."""
        now = time.monotonic() if now is None else now
        with self._lock:
            last = self._last_decision_capture
        return now - (last if last is not None else self.t_start)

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
            log.info("capture ended after %d frames", self.stats.frames_captured)

    def _perception(self) -> None:
        while not self._stop.is_set():
            item = self.mailbox.take(timeout=0.1)
            if item is None:
                continue
            t0 = time.monotonic()
            try:
                out = self.perceive(item.frame)
                raw, roi = bool(out[0]), float(out[1])
                detail = out[2] if len(out) > 2 else None
            except Exception as exc:
                self.stats.perception_errors += 1
                log.exception("perception failed on frame %d", item.seq)
                self._emit(self.on_record, {"type": "error", "seq": item.seq, "t": round(t0 - self.t_start, 4),
                                            "error": f"{type(exc).__name__}: {exc}"})
                continue
            t1 = time.monotonic()
            with self._lock:
                confirmed = self.debouncer.update(raw, item.t_capture)
                self._confirmed = confirmed
                self._last_decision_capture = item.t_capture
            rec = FrameRecord(item.seq, item.t_capture, t1, raw, confirmed, roi, (t1 - t0) * 1e3)
            st = self.stats
            st.records.append(rec)
            st.frames_processed += 1
            st.latency_sum_ms += rec.latency_ms
            st.latency_max_ms = max(st.latency_max_ms, rec.latency_ms)
            self._emit(self.on_record, {"type": "frame", "seq": rec.seq, "t": round(rec.t_capture - self.t_start, 4),
                                        "raw": rec.raw_obstacle, "confirmed": rec.confirmed, "roi_fraction": round(rec.roi_fraction, 4),
                                        "latency_ms": round(rec.latency_ms, 3), "perception_ms": round(rec.perception_ms, 3)})
            self._emit(self.on_frame, item.frame, rec, detail)

    def _control(self) -> None:
        period = 1.0 / self.control_hz
        next_t = time.monotonic()
        last_state = None
        while not self._stop.is_set():
            now = time.monotonic()
            with self._lock:
                confirmed = self._confirmed
            # Video counts as alive only while fresh decisions arrive: a frozen stream, a dead source and a
            # failing model all age it.
            try:
                link_ok = self._link_ok()
            except Exception:   # a controller that cannot tell is a lost link
                log.exception("controller health check failed")
                link_ok = False
            t = now - self.t_start
            rc, state = self.policy.filter(self.pilot(t), obstacle=confirmed, video_age_s=self.video_age_s(now),
                                           link_alive=link_ok, now=now)
            try:
                if rc is None:
                    self.controller.land()
                else:
                    self.controller.send_rc(*rc)
                self.stats.commands_sent += 1
            except Exception:   # keep commanding: the next pass may get through
                log.exception("sending %s failed", "land" if rc is None else f"rc {rc}")
            self.stats.commands.append((t, rc, state))
            self._emit(self.on_command, t, rc, state)
            self.state = state
            if state != last_state:
                if state in ("ok", "disabled"):
                    log.info("safety state: %s", state)
                else:
                    log.warning("safety state: %s (%.2f s after start)", state, t)
                self.stats.transitions.append((t, state))
                self._emit(self.on_record, {"type": "state", "t": round(t, 4), "state": state,
                                            "rc": None if rc is None else list(rc), "land": rc is None})
                last_state = state
            next_t += period
            delay = next_t - time.monotonic()
            if delay < -period:   # fell far behind (a stall): do not burst the missed passes
                next_t = time.monotonic()
            self._stop.wait(max(0.0, delay))

    # --- lifecycle ---------------------------------------------------------------------------------------
    def start(self) -> Pipeline:
        if self._threads:
            raise RuntimeError("start: this pipeline was started already (make a new one)")
        self.t_start = time.monotonic()
        for name, fn in (("capture", self._capture), ("perception", self._perception), ("control", self._control)):
            t = threading.Thread(target=fn, name=f"fastobstacle-{name}", daemon=True)
            t.start()
            self._threads.append(t)
        return self

    def stop(self, timeout: float = 2.0) -> PipelineStats:
        """Stops the three threads (a source with ``close()`` is closed so that a waiting capture ends)."""
        self._stop.set()
        self.mailbox.close()
        # A plain generator cannot be closed from another thread while it runs; it ends when the capture loop
        # sees the stop flag. Sources that can block (TelloSource) have a thread-safe close().
        close = None if inspect.isgenerator(self.source) else getattr(self.source, "close", None)
        if callable(close):
            try:
                close()
            except Exception:
                log.exception("closing the frame source failed")
        for t in self._threads:
            if t is not threading.current_thread():
                t.join(timeout)
                if t.is_alive():
                    log.warning("thread %s did not stop within %.1f s", t.name, timeout)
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


class TelloSource:
    """The newest frames of a :class:`fastobstacle.tello.TelloLink` (djitellopy's decoder thread behind it):
    yields each new frame once, with the time the link first saw it. Iterating ends on :meth:`close`; a
    silent stream just yields nothing (the pipeline's video-age check acts on that)."""

    def __init__(self, link: Any, *, poll_s: float = 0.004) -> None:
        if not callable(getattr(link, "frame", None)):
            raise InvalidInputError(f"link: expected a TelloLink (with frame()), got {type(link).__name__}")
        if not (isinstance(poll_s, (int, float)) and 0 < poll_s <= 1):
            raise InvalidInputError(f"poll_s: expected seconds in (0, 1], got {poll_s!r}")
        self.link, self.poll_s = link, float(poll_s)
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


class TelloController:
    """A :class:`fastobstacle.tello.TelloLink` as the pipeline's controller. ``land()`` runs in its own thread
    (the drone answers only once it is down, seconds later), so the control loop keeps its rate;
    ``link_age_s()`` is the age of the newest state packet."""

    def __init__(self, link: Any) -> None:
        for name in ("send_rc", "land", "state_age"):
            if not callable(getattr(link, name, None)):
                raise InvalidInputError(f"link: expected a TelloLink (with {name}()), got {type(link).__name__}")
        self.link = link
        self._landing: threading.Thread | None = None
        self.lands = 0

    def send_rc(self, lr: int, fb: int, ud: int, yaw: int) -> None:
        self.link.send_rc(lr, fb, ud, yaw)

    def land(self) -> None:
        if self._landing is not None and self._landing.is_alive():
            return
        self.lands += 1

        def go() -> None:
            try:
                self.link.land()
            except Exception as exc:   # lost link: the drone lands by itself after 15 s without commands
                log.warning("land failed: %s", exc)

        self._landing = threading.Thread(target=go, name="fastobstacle-land", daemon=True)
        self._landing.start()

    def link_age_s(self) -> float:
        return float(self.link.state_age())

    def join(self, timeout: float = 5.0) -> None:
        if self._landing is not None:
            self._landing.join(timeout)


def sim_flight_source(flight: Any, camera: Any = None, *, fps: float = 10.0, realtime: bool = True,
                      depth_out: dict | None = None) -> Iterator[tuple[np.ndarray, float]]:
    """RGB frames of a simulated flight (``fastobstacle.sim.make_flight``) rendered along its trajectory, at
    ``fps``. With ``depth_out`` (a dict), the ground-truth depth of the frame just yielded is stored under
    ``"depth"`` (for an oracle perception in the same thread order)."""
    from . import sim

    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise InvalidInputError(f"fps: must be a finite number > 0, got {fps!r}")
    camera = sim.CameraConfig(320, 240) if camera is None else camera
    t0 = time.monotonic()
    for k, (t, frame, _label) in enumerate(sim.fly(flight, camera, fps=fps)):
        if realtime:
            time.sleep(max(0.0, t0 + k / fps - time.monotonic()))
        if depth_out is not None:
            depth_out["depth"] = frame.depth
        yield frame.rgb, time.monotonic()
