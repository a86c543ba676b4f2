"""The Rust core runs with the GIL released, and one detector can be shared between threads."""

from __future__ import annotations

import threading

import numpy as np

import fastobstacle as fo
from fastobstacle.io.samples import demo_sequence


def test_gil_is_released_during_a_long_kernel():
    rng = np.random.default_rng(0)
    grid = rng.random((320, 240)).astype(np.float32)
    counter = [0]
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            counter[0] += 1

    t = threading.Thread(target=spin)
    t.start()
    try:
        while counter[0] == 0:
            pass
        # A large window (eps 6 at coord scale 0.5: ~450 offsets) keeps the kernel busy for a while.
        before = counter[0]
        fo.dbscan_grid(grid, 6.0, 5, coord_scale=(0.5, 0.5), value_scale=10.0)
        during = counter[0] - before
    finally:
        stop.set()
        t.join()
    # Holding the GIL, the spinning thread could not have counted while the kernel ran.
    assert during > 1000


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
