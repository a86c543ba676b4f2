"""The flight record's schema: one JSON object a line in ``<name>.jsonl``, told apart by ``"type"``.

The pipeline's ``on_record`` callback gets :class:`FrameLine`, :class:`StateLine` and :class:`ErrorLine`; the
:class:`~fastobstacle.runtime.recorder.FlightRecorder` adds :class:`CommandLine`, :class:`PoseLine` and, at the
end of a simulated run, :class:`SummaryLine`. They are ``TypedDict``\\ s: plain dicts at run time (what
``json.dumps`` writes), with the keys and their types spelt out here. ``t`` is always seconds since the
flight (the pipeline) started.
"""

from __future__ import annotations

from typing import Literal, TypedDict


class FrameLine(TypedDict):
    """One perception decision (perception thread)."""

    type: Literal["frame"]
    seq: int
    #: The frame's capture time.
    t: float
    #: The frame's own (raw) decision, and the debounced state after it.
    raw: bool
    confirmed: bool
    #: ``Perception.score``: the ROI share.
    roi_fraction: float
    #: Capture → decision, and the ``perceive`` call alone.
    latency_ms: float
    perception_ms: float


class StateLine(TypedDict):
    """A change of the safety state (control thread) and the command sent with it."""

    type: Literal["state"]
    t: float
    #: ``ok``, ``obstacle``, ``video_lost``, ``link_lost``, ``fault``, ``landing``, ``landed``,
    #: ``land_unconfirmed`` or ``disabled`` (:mod:`fastobstacle.runtime.pipeline.safety`).
    state: str
    #: The rc command ``[lr, fb, ud, yaw]``; None when ``land`` was sent instead, or nothing (landing).
    rc: list[int] | None
    land: bool


class ErrorLine(TypedDict):
    """An exception in one of the pipeline's threads, or the watchdog's verdict on one: ``perceive`` raised
    (or returned something other than a Perception) on frame ``seq``; or the pilot, the debouncer, a callback,
    the controller or the frame source raised; or a thread died or stalled."""

    type: Literal["error"]
    #: ``capture``, ``perception``, ``control`` or ``watchdog`` (the thread it happened in).
    thread: str
    #: The frame (perceive errors); −1 for the others.
    seq: int
    #: When perception started on the frame; when the error was caught for the others.
    t: float
    #: ``"ExceptionType: message"`` for perceive; ``"what: ExceptionType: message"`` for the others
    #: (``what``: ``pilot``, ``perception pass``, ``callback 'record'``, ``frame source``, ``watchdog`` …).
    error: str


class CommandLine(TypedDict):
    """Every command the control loop sent (the recorder's ``on_command``)."""

    type: Literal["command"]
    t: float
    rc: list[int] | None
    land: bool
    state: str


class PoseLine(TypedDict):
    """The simulated drone's pose (``fly --sim``, every 20 ms)."""

    type: Literal["pose"]
    t: float
    x: float
    y: float
    z: float
    vx: float
    #: FakeTello's flight mode (``landed``, ``flying``, …).
    mode: str
    #: Metres from the body to the nearest obstacle.
    clearance: float


class SummaryLine(TypedDict, total=False):
    """The last line of a simulated run: ``type`` and every field of
    :meth:`fastobstacle.runtime.closed_loop.RunResult.to_dict` (scenario, outcome, clearance_m, …)."""

    type: Literal["summary"]


#: Any line of the flight record.
Record = FrameLine | StateLine | ErrorLine | CommandLine | PoseLine | SummaryLine
#: What the pipeline itself emits through ``on_record``.
PipelineRecord = FrameLine | StateLine | ErrorLine
