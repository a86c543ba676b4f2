"""The real-time loop: capture → perception → control, each in its own thread, the newest frame always wins.

Pieces, each usable alone:

- :class:`LatestFrame` — a one-slot mailbox. The capture thread overwrites it; perception takes whatever is
  newest. Frames that were overwritten before anyone took them are *dropped* and counted, never queued, so a
  slow detector never works on the past.
- :class:`Debouncer` — the paper's 0.5 s rule with hysteresis: an obstacle is *confirmed* only after the raw
  per-frame decision has said "obstacle" for ``on_after_s``, and released only after it has said "clear" for
  ``off_after_s``. Events shorter than that are ignored (SPEC §1, temporal rule).
- :class:`SafetyPolicy` — what the drone does on a confirmed obstacle, on lost video, on a lost link and on a
  fault of the loop itself: ``"hover"`` (cancel all motion), ``"back_off"`` (fly backwards for a while, then
  hover) or ``"land"``. Forward motion is always cancelled while an obstacle is confirmed; after ``land`` no
  rc goes out and the state follows the controller's landing (``landing`` → ``landed`` or ``land_unconfirmed``).
- :class:`Pipeline` — the threads and a watchdog over them, the per-frame latency from capture to decision,
  :meth:`Pipeline.health` (per-thread records) and the record of it all. No thread dies silently; the safe
  states and the times they are reached in are in :class:`Pipeline`'s docstring.

Frame sources yield ``(frame_rgb, capture_time)`` with ``time.monotonic()`` clocks; the perception function
gets each newest frame as a :class:`~fastobstacle.obstacles.decision.Stamped` (frame, capture time,
sequence number) and returns a :class:`~fastobstacle.obstacles.decision.Perception`; see the ``*_source``
functions (``sim_flight_source`` renders the simulated world) and :class:`TelloSource`. A controller is anything with
``send_rc(lr, fb, ud, yaw)``, ``land()`` and either ``link_age_s() -> float`` (seconds since the last sign of
the drone; the policy's ``link_timeout_s`` is applied to it) or ``link_alive() -> bool``, and optionally
``landing_status() -> str`` (``landing``, ``landed`` or ``land_unconfirmed``; without it a sent ``land`` is
taken as landed); :class:`TelloController` adapts a :class:`fastobstacle.tello.TelloLink`.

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
    #: ``perceive`` raised or returned no Perception (no decision for that frame).
    perception_errors: int = 0
    #: Every other exception in the loop, and every dead or stalled thread (:meth:`Pipeline.health` has them
    #: per thread).
    faults: int = 0
    commands_sent: int = 0
    #: The newest frame records and commands sent ``(t, rc or None for land, state)``, bounded so that a long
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

#: The pipeline's threads, in :meth:`Pipeline.health`'s order.
THREADS = ("capture", "perception", "control", "watchdog")
#: Safety states of a loop working as it should (an obstacle is the loop doing its job).
NOMINAL_STATES = ("ok", "obstacle", "disabled")
#: How often the watchdog looks (s).
WATCHDOG_PERIOD_S = 0.05


@dataclass(frozen=True)
class ThreadHealth:
    """One of the pipeline's threads, now."""

    name: str
    alive: bool
    #: Loop passes so far (capture: frames; perception: takes, with or without a frame; control: commands).
    passes: int
    #: Seconds since the last pass (since start before the first; inf before start).
    last_pass_age_s: float
    #: Exceptions caught in it (each also logged and recorded as an ``error`` line).
    errors: int
    last_error: str | None
    #: The watchdog's verdicts: no pass for longer than its limit, or ended while the pipeline runs (a source
    #: that simply ran out of frames ends the capture thread without being dead).
    stalled: bool
    dead: bool


@dataclass(frozen=True)
class PipelineHealth:
    """:meth:`Pipeline.health`: every thread, the safety state and an overall verdict."""

    #: True while every thread runs (or ended normally), none is stalled, no fault is active, no ``perceive``
    #: failed within ``fault_hold_s`` and the safety state is a nominal one (:data:`NOMINAL_STATES`: not lost
    #: video or link, not a fault, not landing).
    ok: bool
    state: str
    threads: tuple[ThreadHealth, ...]
    #: The controller's landing status (``idle``, ``landing``, ``landed``, ``land_unconfirmed``).
    landing: str
    #: Faults so far (exceptions and watchdog events) and whether one is active now.
    faults: int
    fault_active: bool
    frames_dropped: int

    def thread(self, name: str) -> ThreadHealth:
        return next(t for t in self.threads if t.name == name)


class _ThreadStat:
    """A thread's counters, written by it (and by the watchdog for its verdicts)."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.thread: threading.Thread | None = None
        self.passes = 0
        self.last_pass: float | None = None
        self.errors = 0
        self.last_error: str | None = None
        self.ended_normally = False
        self.stalled = False
        self.dead = False

    def tick(self) -> None:
        self.passes += 1
        self.last_pass = time.monotonic()


class Pipeline:
    """Capture, perception and control threads around one :class:`LatestFrame`, and a watchdog over them.

    ``perceive(frame: Stamped) -> Perception`` runs on each newest frame (wrap a
    :class:`~fastobstacle.obstacles.monocular.MonocularObstacleDetector` with
    :func:`fastobstacle.obstacles.fusion.monocular_perception`). ``pilot(t)`` gives the desired rc command; the
    control loop runs at ``control_hz`` and sends the policy's filtered command.

    **Safe state.** No thread dies silently; every exception is caught, counted in :meth:`health`, logged
    (with its traceback) and recorded as an ``error`` line naming its thread. What the drone does then (times
    with the defaults: ``control_hz`` 20, :class:`SafetyConfig`'s ``video_timeout_s`` 1.0, ``fault_hold_s`` 1.0,
    ``stall_s`` 2.0, ``control_stall_s`` 0.5, ``fault_land_after_s`` 5.0; the watchdog looks every 0.05 s):

    - ``perceive`` raises, or returns something other than a
      :class:`~fastobstacle.obstacles.decision.Perception` (a ``TypeError``): no decision for that frame; the
      video-age check brings the drone to ``video_lost`` (``on_video_loss``: hover, ``rc 0 0 0 0``) within
      ``video_timeout_s`` + one control period;
    - the pilot, the debouncer, a callback (the recorder) or the controller's ``send_rc`` raises, or the frame
      source raises: state ``fault`` (``on_fault``: hover, ``rc 0 0 0 0``; a failing pilot's command counts as
      ``(0, 0, 0, 0)``) from the next control pass — within one control period, 0.05 s — for ``fault_hold_s``
      after the last such exception;
    - a dead thread (the source raised, so the capture thread ended; any thread ending while the pipeline
      runs) or a stalled one (perception: no pass for ``stall_s``; control: none for ``control_stall_s``) is
      a lasting fault, seen by the watchdog within 0.05 s of the limit: ``fault`` (hover) at once, and
      ``land`` once it has lasted ``fault_land_after_s``. A stalled control thread cannot command, so the
      watchdog sends the ``rc 0 0 0 0`` itself, and the ``land``;
    - a lost link: ``link_lost`` (``on_link_loss``: land) after ``link_timeout_s``. After ``land`` the loop sends
      no rc; the state follows the controller's landing machine (``landing`` → ``landed``, or
      ``land_unconfirmed``: see :mod:`fastobstacle.runtime.tello.controller`).

    A source that merely stalls (no frames) is lost video: ``video_lost`` within ``video_timeout_s``.

    Callbacks (each called from the thread named; keep them short): ``on_record(record)`` with every frame
    decision, safety-state change and error (:class:`~fastobstacle.runtime.records.FrameLine`, ``StateLine``,
    ``ErrorLine``; perception, control and watchdog threads); ``on_frame(frame, record, detail)`` after each
    decision, ``detail`` being ``Perception.detail`` (perception thread: the recorder queues the frame for its
    video thread there); ``on_command(t, rc, state)`` with every command sent (control thread).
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
        self._stat = {name: _ThreadStat(name) for name in THREADS}
        self._last_error_time: float | None = None
        self._lasting_since: float | None = None   # a dead or stalled thread, since
        self._land_sent = False
        self._watchdog_landed = False
        self._last_perceive_error_time: float | None = None
        self._last_state: str | None = None
        self.state = "starting"
        self.t_start = time.monotonic()

    # --- helpers -----------------------------------------------------------------------------------------
    def _fault(self, thread: str, exc: BaseException | str, what: str, seq: int | None = None) -> None:
        """Counts, logs and records a fault of ``thread``; the control loop turns it into ``fault``."""
        now = time.monotonic()
        text = exc if isinstance(exc, str) else f"{type(exc).__name__}: {exc}"
        st = self._stat.get(thread) or self._stat["control"]
        with self._lock:
            st.errors += 1
            st.last_error = f"{what}: {text}"
            self.stats.faults += 1
            self._last_error_time = now
        if isinstance(exc, BaseException):
            log.error("%s thread: %s failed: %s", thread, what, text, exc_info=exc)
        else:
            log.error("%s thread: %s: %s", thread, what, text)
        err: ErrorLine = {"type": "error", "thread": thread, "seq": -1 if seq is None else seq,
                          "t": round(now - self.t_start, 4), "error": f"{what}: {text}" if what != "perceive" else text}
        if self.on_record is not None:
            try:
                self.on_record(err)
            except Exception:   # the recorder itself is what failed: logged, never recursed
                log.exception("recording the error failed too")

    def _emit(self, thread: str, callback: Callable | None, *args: Any) -> None:
        if callback is None:
            return
        try:
            callback(*args)
        except Exception as exc:   # a broken recorder is a fault (hover), not the end of the flight
            self._fault(thread, exc, f"callback {getattr(callback, '__name__', callback)!r}")

    def _link_ok(self) -> bool:
        c = self.controller
        age_fn = getattr(c, "link_age_s", None)
        if callable(age_fn):
            return float(age_fn()) <= self.policy.config.link_timeout_s
        alive = getattr(c, "link_alive")  # noqa: B009  (the union's other member has no link_alive; the constructor checked one of the two)
        return bool(alive())

    def _landing_status(self) -> str:
        fn = getattr(self.controller, "landing_status", None)
        if not callable(fn):   # a controller that cannot tell: land is taken as done
            return "landed"
        try:
            return str(fn())
        except Exception as exc:
            self._fault("control", exc, "landing_status")
            return "landing"

    def video_age_s(self, now: float | None = None) -> float:
        """Seconds since the capture time of the newest frame that got a decision (since start before any)."""
        now = time.monotonic() if now is None else now
        with self._lock:
            last = self._last_decision_capture
        return now - (last if last is not None else self.t_start)

    def _fault_now(self, now: float) -> tuple[bool, float]:
        """(a fault is active, how long a lasting one has lasted)."""
        hold = self.policy.config.fault_hold_s
        with self._lock:
            recent = self._last_error_time is not None and now - self._last_error_time <= hold
            lasting = self._lasting_since
        if lasting is not None:
            return True, now - lasting
        return recent, 0.0

    # --- health --------------------------------------------------------------------------------------------
    def health(self) -> PipelineHealth:
        """Per-thread records (alive, passes, age of the last pass, errors, the last error), the state and an
        overall ``ok``. Cheap; call it as often as you like."""
        now = time.monotonic()
        threads = []
        for name in THREADS:
            st = self._stat[name]
            th = st.thread
            last = st.last_pass if st.last_pass is not None else (self.t_start if th is not None else None)
            threads.append(ThreadHealth(name, th is not None and th.is_alive(), st.passes,
                                        math.inf if last is None else now - last, st.errors, st.last_error,
                                        st.stalled, st.dead))
        fault, _ = self._fault_now(now)
        perr = self._last_perceive_error_time
        recent_perceive_error = perr is not None and now - perr <= self.policy.config.fault_hold_s
        landing = self._landing_status() if self._land_sent else "idle"
        started = bool(self._threads)
        running_ok = all(t.alive or self._stat[t.name].ended_normally or self._stop.is_set() for t in threads)
        ok = (started and running_ok and not any(t.stalled or t.dead for t in threads) and not fault
              and not recent_perceive_error and self.state in NOMINAL_STATES)
        return PipelineHealth(ok, self.state, tuple(threads), landing, self.stats.faults, fault, self.mailbox.dropped)

    @property
    def alive(self) -> bool:
        """Every thread that should run does."""
        return self.health().ok

    # --- threads -----------------------------------------------------------------------------------------
    def _capture(self) -> None:
        st = self._stat["capture"]
        try:
            for frame, t in self.source:
                if self._stop.is_set():
                    break
                self.mailbox.put(frame, t)
                self.stats.frames_captured += 1
                st.tick()
            st.ended_normally = True
        except Exception as exc:  # the source is broken for good: a lasting fault (the watchdog sees it dead)
            self._fault("capture", exc, "frame source")
        finally:
            log.info("capture ended after %d frames", self.stats.frames_captured)

    def _perception(self) -> None:
        st = self._stat["perception"]
        while not self._stop.is_set():
            st.tick()
            try:
                self._perception_pass()
            except Exception as exc:   # the debouncer, the stats: no decision, and a fault
                self._fault("perception", exc, "perception pass")
        st.ended_normally = True

    def _perception_pass(self) -> None:
        item = self.mailbox.take(timeout=0.1)
        if item is None:
            return
        t0 = time.monotonic()
        try:
            out = self.perceive(item)
            if not isinstance(out, Perception):
                raise TypeError(f"perceive: expected a Perception (fastobstacle.obstacles.decision), got "
                                f"{type(out).__name__}: {out!r:.80}")
        except Exception as exc:   # no decision: the video-age check handles it (video_lost)
            self.stats.perception_errors += 1
            pst = self._stat["perception"]
            text = f"{type(exc).__name__}: {exc}"
            with self._lock:
                pst.errors += 1
                pst.last_error = f"perceive: {text}"
                self._last_perceive_error_time = t0
            log.exception("perception failed on frame %d", item.seq)
            err: ErrorLine = {"type": "error", "thread": "perception", "seq": item.seq,
                              "t": round(t0 - self.t_start, 4), "error": text}
            self._emit("perception", self.on_record, err)
            return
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
        self._emit("perception", self.on_record, rec.to_line(self.t_start))
        self._emit("perception", self.on_frame, item.frame, rec, detail)

    def _control(self) -> None:
        period = 1.0 / self.control_hz
        next_t = time.monotonic()
        st = self._stat["control"]
        while not self._stop.is_set():
            st.tick()
            try:
                self._control_pass()
            except Exception as exc:   # never silently: counted, and the next pass goes on
                self._fault("control", exc, "control pass")
            next_t += period
            delay = next_t - time.monotonic()
            if delay < -period:   # fell far behind (a stall): do not burst the missed passes
                next_t = time.monotonic()
            self._stop.wait(max(0.0, delay))
        st.ended_normally = True

    def _control_pass(self) -> None:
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
        try:
            pilot_rc = self.pilot(t)
        except Exception as exc:   # a failing pilot commands nothing, and is a fault
            self._fault("control", exc, "pilot")
            pilot_rc = (0, 0, 0, 0)
        fault, fault_age = self._fault_now(time.monotonic())
        if self._land_sent:
            self.policy.landing(self._landing_status())
        rc, state = self.policy.filter(pilot_rc, obstacle=confirmed, video_age_s=self.video_age_s(now),
                                       link_alive=link_ok, now=now, fault=fault, fault_age_s=fault_age)
        sent = True
        try:
            if rc is None:
                if self._land_sent:
                    sent = False   # landing: nothing goes out (an rc would reset the drone's own auto-land)
                else:
                    self._land_sent = True
                    self.controller.land()
            else:
                self.controller.send_rc(*rc)
        except Exception as exc:   # a fault (hover); the next pass tries again
            self._fault("control", exc, "sending " + ("land" if rc is None else f"rc {rc}"))
        if sent:
            self.stats.commands_sent += 1
            self.stats.commands.append((t, rc, state))
            self._emit("control", self.on_command, t, rc, state)
        self._set_state(state, t, rc)

    def _set_state(self, state: str, t: float, rc: RC | None) -> None:
        self.state = state
        if state == self._last_state:
            return
        if state in ("ok", "disabled", "landed"):
            log.info("safety state: %s (%.2f s after start)", state, t)
        elif state in ("fault", "land_unconfirmed"):
            log.error("safety state: %s (%.2f s after start)", state, t)
        else:
            log.warning("safety state: %s (%.2f s after start)", state, t)
        self.stats.transitions.append((t, state))
        line: StateLine = {"type": "state", "t": round(t, 4), "state": state,
                           "rc": None if rc is None else list(rc), "land": rc is None}
        self._emit(threading.current_thread().name.removeprefix("fastobstacle-"), self.on_record, line)
        self._last_state = state

    def _watchdog(self) -> None:
        """Marks dead and stalled threads and makes them a lasting fault; commands itself when the control
        thread cannot."""
        cfg = self.policy.config
        limits = {"perception": cfg.stall_s, "control": cfg.control_stall_s}
        wd = self._stat["watchdog"]
        control_lost_since: float | None = None
        while not self._stop.wait(WATCHDOG_PERIOD_S):
            wd.tick()
            try:
                now = time.monotonic()
                bad = []
                for name in ("capture", "perception", "control"):
                    st = self._stat[name]
                    th = st.thread
                    dead = th is not None and not th.is_alive() and not st.ended_normally and not self._stop.is_set()
                    last = st.last_pass if st.last_pass is not None else self.t_start
                    stalled = name in limits and not dead and now - last > limits[name]
                    if dead and not st.dead:
                        self._fault(name, "the thread ended" if name != "capture" else "the frame source failed; no more frames", "watchdog")
                    if stalled and not st.stalled:
                        self._fault(name, f"no pass for {now - last:.2f} s (limit {limits[name]:.2f} s)", "watchdog")
                    if st.stalled and not stalled and not dead:
                        log.warning("%s thread: passes again after a stall", name)
                    st.dead, st.stalled = dead, stalled
                    if dead or stalled:
                        bad.append(name)
                with self._lock:
                    if bad and self._lasting_since is None:
                        self._lasting_since = now
                    elif not bad:
                        self._lasting_since = None
                    lasting = self._lasting_since
                if "control" in bad:
                    control_lost_since = control_lost_since if control_lost_since is not None else now
                    self._command_for_control(now, now - (lasting or now), first=control_lost_since == now)
                else:
                    control_lost_since = None
            except Exception as exc:   # pragma: no cover - the watchdog must outlive any one bad pass
                log.exception("watchdog pass failed")
                wd.errors += 1
                wd.last_error = f"{type(exc).__name__}: {exc}"
        wd.ended_normally = True

    def _command_for_control(self, now: float, lasting_s: float, *, first: bool) -> None:
        """The control thread is dead or stalled: the watchdog sends the safe state itself (``rc 0 0 0 0``
        once, then ``land`` once the fault has lasted ``fault_land_after_s``)."""
        cfg = self.policy.config
        t = now - self.t_start
        if self._land_sent or self._watchdog_landed:
            return
        if cfg.fault_land_after_s is not None and lasting_s >= cfg.fault_land_after_s:
            self._watchdog_landed = self._land_sent = True
            self.policy._land_sent, self.policy.state = True, "landing"
            log.error("watchdog: the control thread is not running; landing")
            try:
                self.controller.land()
            except Exception:
                log.exception("watchdog: land failed")
            self.stats.commands.append((t, None, "fault"))
            self._emit("watchdog", self.on_command, t, None, "fault")
            self._set_state("fault", t, None)
        elif first:
            log.error("watchdog: the control thread is not running; sending rc 0 0 0 0")
            try:
                self.controller.send_rc(0, 0, 0, 0)
            except Exception:
                log.exception("watchdog: hover failed")
            self.stats.commands.append((t, (0, 0, 0, 0), "fault"))
            self._emit("watchdog", self.on_command, t, (0, 0, 0, 0), "fault")
            self._set_state("fault", t, (0, 0, 0, 0))

    # --- lifecycle ---------------------------------------------------------------------------------------
    def start(self) -> Pipeline:
        if self._threads:
            raise RuntimeError("start: this pipeline was started already (make a new one)")
        self.t_start = time.monotonic()
        for name, fn in (("capture", self._capture), ("perception", self._perception), ("control", self._control),
                         ("watchdog", self._watchdog)):
            t = threading.Thread(target=fn, name=f"fastobstacle-{name}", daemon=True)
            self._stat[name].thread = t
            t.start()
            self._threads.append(t)
        return self

    def stop(self, timeout: float = 2.0) -> PipelineStats:
        """Stops the threads (a source with ``close()`` is closed so that a waiting capture ends)."""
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
