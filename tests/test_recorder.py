"""FlightRecorder off the critical path: its video thread and bounded queue, a context manager that never leaks
files, and a failure of the video thread that is seen, not silent."""

from __future__ import annotations

import json
import os
import threading
import time

import numpy as np
import pytest

from fastobstacle.obstacles.decision import Perception
from fastobstacle.runtime.pipeline.loop import FrameRecord, Pipeline
from fastobstacle.runtime.pipeline.safety import SafetyConfig
from fastobstacle.runtime.recorder import FlightRecorder


def record(seq: int = 0) -> FrameRecord:
    t = time.monotonic()
    return FrameRecord(seq, t, t, False, False, 0.0, 1.0)


FRAME = np.zeros((48, 64, 3), np.uint8)


def open_files_under(folder) -> list[str]:
    out = []
    for fd in os.listdir("/proc/self/fd"):
        try:
            target = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            continue
        if target.startswith(str(folder)):
            out.append(target)
    return out


@pytest.mark.skipif(not os.path.isdir("/proc/self/fd"), reason="needs /proc (Linux)")
def test_the_recorder_closes_both_files_when_the_flight_raises(tmp_path):
    with pytest.raises(RuntimeError, match="mid-flight"):
        with FlightRecorder(tmp_path, "crash", fps=10) as rec:
            rec.record({"type": "state", "t": 0.0, "state": "ok", "rc": [0, 0, 0, 0], "land": False})
            for k in range(3):
                rec.frame(FRAME, record(k))
            assert wait(lambda: rec.frames_written == 3, 5.0)
            assert open_files_under(tmp_path)                   # both files are open now …
            raise RuntimeError("mid-flight")
    assert open_files_under(tmp_path) == []                     # … and closed by the with, whatever happened
    assert not rec._thread.is_alive()
    assert json.loads(rec.jsonl_path.read_text().splitlines()[0])["state"] == "ok"
    assert rec.video_path.stat().st_size > 0
    rec.close()                                                 # idempotent
    rec.frame(FRAME, record(9))                                 # after close: ignored, nothing reopened
    assert open_files_under(tmp_path) == []


def test_frame_never_waits_for_a_slow_video_thread_and_drops_are_counted(tmp_path, monkeypatch):
    rec = FlightRecorder(tmp_path, "slow", queue_size=4)
    real_write = rec._write

    def slow(*a):
        time.sleep(0.1)
        real_write(*a)

    monkeypatch.setattr(rec, "_write", slow)
    with rec:
        t0 = time.monotonic()
        for k in range(40):
            rec.frame(FRAME, record(k))
        elapsed = time.monotonic() - t0
        h = rec.health()
    assert elapsed < 0.5                                        # 40 frames at 0.1 s each would be 4 s
    assert h["video_frames_dropped"] >= 40 - 4 - 2 and h["video_thread_alive"]
    assert rec.frames_written + rec.video_frames_dropped == 40  # close() wrote what was queued


def test_a_failing_video_thread_is_logged_counted_and_raised_once_from_frame(tmp_path, monkeypatch, caplog):
    rec = FlightRecorder(tmp_path, "bad")

    def broken(*a):
        raise OSError("disk full")

    monkeypatch.setattr(rec, "_write", broken)
    with rec:
        rec.frame(FRAME, record(0))
        assert wait(lambda: rec.video_errors == 1, 5.0)
        with pytest.raises(RuntimeError, match="disk full"):
            rec.frame(FRAME, record(1))
        rec.frame(FRAME, record(2))                             # once: then recording goes on without video
        rec.record({"type": "state", "t": 1.0, "state": "ok", "rc": [0, 0, 0, 0], "land": False})
    assert rec.health()["last_video_error"] == "OSError: disk full" and "disk full" in caplog.text
    assert rec.jsonl_path.read_text().strip()


def test_a_slow_recorder_does_not_slow_the_perception_thread(tmp_path, monkeypatch):
    """Each annotated frame takes 0.1 s to write; the perception thread still decides on nearly every frame."""
    rec = FlightRecorder(tmp_path, "loop")
    real_write = rec._write
    monkeypatch.setattr(rec, "_write", lambda *a: (time.sleep(0.1), real_write(*a)))

    class Ctl:
        def send_rc(self, *rc): ...
        def land(self): ...
        def link_alive(self): return True

    def source():
        for _ in range(100):
            yield FRAME, time.monotonic()
            time.sleep(0.02)

    with rec:
        pipe = Pipeline(source(), lambda f: Perception(False, 0.0), Ctl(), lambda t: (0, 0, 0, 0),
                        on_record=rec.record, on_frame=rec.frame, safety=SafetyConfig(video_timeout_s=5.0))
        with pipe:
            assert wait(lambda: pipe.stats.frames_captured == 100, 10.0)
            time.sleep(0.1)
    st = pipe.stats
    # Synchronous writing would decide on about 1 frame in 5 (0.1 s each, frames 0.02 s apart).
    assert st.frames_processed >= 70, (st.frames_processed, st.frames_dropped)
    assert rec.video_frames_dropped > 0 and pipe.health().faults == 0


def wait(pred, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.01)
    return pred()


def test_recorder_threads_end(tmp_path):
    with FlightRecorder(tmp_path, "t") as rec:
        rec.frame(FRAME, record(0))
    assert not [t for t in threading.enumerate() if t.name == "fastobstacle-recorder" and t.is_alive()]
