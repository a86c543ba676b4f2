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

Frame sources yield ``(frame_rgb, capture_time)`` with ``time.monotonic()`` clocks; the perception function
gets each newest frame as a :class:`~fastobstacle.obstacles.decision.Stamped` (frame, capture time,
sequence number) and returns a :class:`~fastobstacle.obstacles.decision.Perception`; see the ``*_source``
functions (``sim_flight_source`` renders the simulated world) and :class:`TelloSource`. A controller is anything with
``send_rc(lr, fb, ud, yaw)``, ``land()`` and either ``link_age_s() -> float`` (seconds since the last sign of
the drone; the policy's ``link_timeout_s`` is applied to it) or ``link_alive() -> bool``;
:class:`TelloController` adapts a :class:`fastobstacle.tello.TelloLink`.

Memory stays flat however long the loop runs: the per-frame and per-command history kept in
:class:`PipelineStats` is a bounded window (``history`` entries); whatever must be kept in full goes to the
``on_record`` callback (the recorder writes it to disk as JSON lines; the schema: :mod:`fastobstacle.runtime.records`).
"""

from __future__ import annotations

import inspect
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, Protocol
import numpy as np
from fastobstacle._validate import check_callable, check_instance, check_int, check_number
from fastobstacle.obstacles.debounce import DebounceConfig, Debouncer
from fastobstacle.obstacles.decision import Perceive, Perception
from fastobstacle.runtime.pipeline.mailbox import LatestFrame
from fastobstacle.runtime.records import ErrorLine, FrameLine, PipelineRecord, StateLine
from fastobstacle.runtime.pipeline.safety import RC, SafetyConfig, SafetyPolicy

log = logging.getLogger(__name__)


class AgeController(Protocol):
    """A controller that tells the age of its newest sign of the drone (the policy applies ``link_timeout_s``)."""

    def send_rc(self, lr: int, fb: int, ud: int, yaw: int) -> None: ...
    def land(self) -> None: ...
    def link_age_s(self) -> float: ...


class AliveController(Protocol):
    """A controller that only tells whether the link is alive."""

    def send_rc(self, lr: int, fb: int, ud: int, yaw: int) -> None: ...
    def land(self) -> None: ...
    def link_alive(self) -> bool: ...


#: What the pipeline commands: ``link_age_s()`` is preferred when a controller has both.
Controller = AgeController | AliveController


@dataclass
class FrameRecord:
    """One decision, kept in :attr:`PipelineStats.records` and passed to ``on_frame`` (absolute monotonic times;
    :meth:`to_line` is its JSON line, times relative to the pipeline's start)."""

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

    def to_line(self, t_start: float) -> FrameLine:
        return {"type": "frame", "seq": self.seq, "t": round(self.t_capture - t_start, 4), "raw": self.raw_obstacle,
                "confirmed": self.confirmed, "roi_fraction": round(self.roi_fraction, 4),
                "latency_ms": round(self.latency_ms, 3), "perception_ms": round(self.perception_ms, 3)}


#: Frame records and commands kept in memory by default (the newest; older ones only reach ``on_record``).
DEFAULT_HISTORY = 2000


@dataclass
class PipelineStats:
    frames_captured: int = 0
    frames_processed: int = 0
    frames_dropped: int = 0
    perception_errors: int = 0
    commands_sent: int = 0
    #: The newest frame records and commands ``(t, rc or None for land, state)``, bounded so that a long
    #: flight does not grow memory.
    records: deque[FrameRecord] = field(default_factory=lambda: deque(maxlen=DEFAULT_HISTORY))
    commands: deque[tuple[float, RC | None, str]] = field(default_factory=lambda: deque(maxlen=DEFAULT_HISTORY))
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


Pilot = Callable[[float], RC]


class Pipeline:
    """Capture, perception and control threads around one :class:`LatestFrame`.

    ``perceive(frame: Stamped) -> Perception`` runs on each newest frame (wrap a
    :class:`~fastobstacle.obstacles.monocular.MonocularObstacleDetector` with
    :func:`fastobstacle.obstacles.fusion.monocular_perception`); an exception in it, or a return value that is not
    a :class:`~fastobstacle.obstacles.decision.Perception` (a ``TypeError``), is logged, counted and treated as
    "no decision" — the video-age check then brings the
    drone to the safe state within ``safety.video_timeout_s`` (+ one control period). ``pilot(t)`` gives the
    desired rc command; the control loop runs at ``control_hz`` and sends the policy's filtered command.

    Callbacks (each called from the thread named; keep them short, an exception in one is logged and does not
    stop the loop): ``on_record(record)`` with every frame decision, safety-state change and perception error
    (:class:`~fastobstacle.runtime.records.FrameLine`, ``StateLine``, ``ErrorLine``; perception and control
    threads); ``on_frame(frame, record, detail)`` after each decision, ``detail`` being ``Perception.detail`` (perception
    thread: the recorder draws and writes the annotated video there); ``on_command(t, rc, state)`` with every
    command sent (control thread).
    """

    def __init__(self, source: Iterable[tuple[np.ndarray, float]], perceive: Perceive, controller: Controller, pilot: Pilot, *,
                 safety: SafetyConfig = SafetyConfig(), debounce: DebounceConfig = DebounceConfig(), control_hz: float = 20.0,
                 on_record: Callable[[PipelineRecord], None] | None = None,
                 on_frame: Callable[[np.ndarray, FrameRecord, object | None], None] | None = None,
                 on_command: Callable[[float, RC | None, str], None] | None = None,
                 history: int = DEFAULT_HISTORY) -> None:
        check_number(control_hz, "control_hz", min=0, min_open=True)
        check_callable(perceive, "perceive", "a callable Stamped -> Perception")
        check_callable(pilot, "pilot", "a callable t -> (lr, fb, ud, yaw)")
        for name in ("send_rc", "land"):
            if not callable(getattr(controller, name, None)):
                raise TypeError(f"controller: needs a {name}() method, got {type(controller).__name__}")
        if not (callable(getattr(controller, "link_age_s", None)) or callable(getattr(controller, "link_alive", None))):
            raise TypeError(f"controller: needs link_age_s() or link_alive(), got {type(controller).__name__}")
        check_int(history, "history", min=1)
        check_instance(safety, "safety", SafetyConfig)
        check_instance(debounce, "debounce", DebounceConfig)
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
        alive = getattr(c, "link_alive")  # noqa: B009  (the union's other member has no link_alive; the constructor checked one of the two)
        return bool(alive())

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
                out = self.perceive(item)
                if not isinstance(out, Perception):
                    raise TypeError(f"perceive: expected a Perception (fastobstacle.obstacles.decision), got "
                                    f"{type(out).__name__}: {out!r:.80}")
            except Exception as exc:
                self.stats.perception_errors += 1
                log.exception("perception failed on frame %d", item.seq)
                err: ErrorLine = {"type": "error", "seq": item.seq, "t": round(t0 - self.t_start, 4),
                                  "error": f"{type(exc).__name__}: {exc}"}
                self._emit(self.on_record, err)
                continue
            raw, roi, detail = out.obstacle, out.score, out.detail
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
            self._emit(self.on_record, rec.to_line(self.t_start))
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
                line: StateLine = {"type": "state", "t": round(t, 4), "state": state,
                                   "rc": None if rc is None else list(rc), "land": rc is None}
                self._emit(self.on_record, line)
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
