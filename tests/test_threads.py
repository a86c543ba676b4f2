"""The Rust core runs with the GIL released, and one detector can be shared between threads."""

from __future__ import annotations

import sys
import threading
import time

import numpy as np

import fastobstacle as fo
from fastobstacle.io.samples import demo_sequence


# A spinning Python thread counts while the main thread makes one call. If the call releases the GIL the
# spinner keeps (most of) its solo rate; if the call holds the GIL the spinner only runs in the few
# milliseconds around it (the switch interval after the call returns), so its count during the call is a
# small fraction of what it manages alone. The bar is on that fraction, so it compares rates and not
# absolute times; each measurement takes its own solo rate just before the call, and the best of a few
# tries is kept, so that a loaded machine (a busy second core) can lower the ratio but not fail the test.
BAR = 0.3
TRIES = 5


def _best_spinner_ratio(call, stop_at: float = float("inf")) -> tuple[float, list[float]]:
    """Best over TRIES of (spinner count during `call`) / (spinner solo rate × duration of `call`);
    stops early once a ratio reaches `stop_at`."""
    counter = [0]
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            counter[0] += 1

    # A short switch interval shortens the spinner's turn after a GIL-holding call returns (its leak into
    # the measurement); it changes nothing for a call that releases the GIL.
    old_interval = sys.getswitchinterval()
    sys.setswitchinterval(0.001)
    t = threading.Thread(target=spin, daemon=True)
    t.start()
    ratios = []
    try:
        while counter[0] == 0:
            time.sleep(0.001)
        for _ in range(TRIES):
            c0, s0 = counter[0], time.perf_counter()
            time.sleep(0.1)  # releases the GIL: the spinner alone
            solo_rate = (counter[0] - c0) / (time.perf_counter() - s0)
            c0, s0 = counter[0], time.perf_counter()
            call()
            duration = time.perf_counter() - s0
            during = counter[0] - c0
            ratios.append(during / (solo_rate * duration))
            if ratios[-1] >= stop_at:
                break
    finally:
        stop.set()
        t.join()
        sys.setswitchinterval(old_interval)
    return max(ratios), ratios


def test_gil_is_released_during_a_long_kernel():
    rng = np.random.default_rng(0)
    grid = rng.random((160, 120)).astype(np.float32)
    # A large window (eps 6 at coord scale 0.5: ~450 offsets) keeps the kernel busy for a while.
    best, ratios = _best_spinner_ratio(lambda: fo.dbscan_grid(grid, 6.0, 5, coord_scale=(0.5, 0.5), value_scale=10.0), stop_at=BAR)
    assert best >= BAR, f"spinner ran at {ratios} of its solo rate during the Rust call"


def test_control_a_call_that_holds_the_gil_does_not_meet_the_bar():
    # The criterion must be able to fail: sorted() of a large list is one C call that holds the GIL for
    # about as long as the kernel above. (A pure-Python loop would not do: the interpreter hands the GIL
    # over every 5 ms switch interval, so the spinner would get about half of its rate.)
    rng = np.random.default_rng(1)
    data = rng.random(400_000).tolist()
    best, ratios = _best_spinner_ratio(lambda: sorted(data))
    assert best < BAR, f"spinner ran at {ratios} of its solo rate during a GIL-holding call"


def test_one_detector_shared_by_threads_gives_the_same_answers():
    seq = demo_sequence()
    det = fo.ObstacleDetector()
    want = [det.detect(d).roi_fraction for d in seq]
    got: dict[int, list[float]] = {}

    def work(k: int):
        got[k] = [det.detect(d).roi_fraction for d in seq]

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(v == want for v in got.values())
