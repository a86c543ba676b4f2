"""What every Python comparison benchmark shares: a median timer and a description of the machine."""

from __future__ import annotations

import os
import platform
import statistics
import time
from pathlib import Path


def median_ms(fn, repeats: int, min_time: float = 0.0) -> float:
    """Median wall time of ``fn()`` in ms over at least ``repeats`` calls and ``min_time`` seconds, after one
    warm-up call."""
    fn()
    times = []
    t_end = time.perf_counter() + min_time
    while len(times) < repeats or time.perf_counter() < t_end:
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def machine() -> str:
    """CPU model, logical CPUs, Python, NumPy and fastobstacle versions."""
    import numpy as np

    import fastobstacle as fo

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (f"{cpu}, {os.cpu_count()} logical CPUs, Python {platform.python_version()}, NumPy {np.__version__}, "
            f"fastobstacle {fo.__version__}")
