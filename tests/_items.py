"""Item functions for tests/test_parallel.py: module-level (so worker processes and Ray workers can import them),
with fault injection through marker files, since a worker cannot share a counter with the test."""

from __future__ import annotations

import os
from pathlib import Path


def square(x: int) -> int:
    return x * x


def slow_square(item: tuple[int, float]) -> int:
    import time

    x, delay = item
    time.sleep(delay)
    return x * x


def last_of_all(item: tuple[str, int, int]) -> int:
    """Item 0 waits (up to 60 s) until the driver has reported every other item (the test's ``on_result`` leaves
    a ``reported-K`` mark), so it finishes last whatever the workers' start-up times."""
    import time

    folder, x, n = item
    if x != 0:
        return x * x
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not all((Path(folder) / f"reported-{k}").exists() for k in range(1, n)):
        time.sleep(0.01)
    return 0


def _first_time(marker: Path) -> bool:
    """True the first time it is called for ``marker`` in any process (O_EXCL makes it atomic)."""
    try:
        os.close(os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        return True
    except FileExistsError:
        return False


def count_run(marker_dir: Path, x: int) -> None:
    with open(Path(marker_dir) / f"runs-{x}.log", "a", encoding="utf-8") as f:
        f.write("x\n")


def raise_once(item: tuple[str, int, int]) -> int:
    """Raises on the first try of item ``bad``, then succeeds."""
    folder, x, bad = item
    count_run(Path(folder), x)
    if x == bad and _first_time(Path(folder) / f"raised-{x}"):
        raise RuntimeError(f"injected failure of item {x}")
    return x * x


def always_raise(item: tuple[str, int, int]) -> int:
    folder, x, bad = item
    count_run(Path(folder), x)
    if x == bad:
        raise ValueError(f"item {x} is broken")
    return x * x


def die_once(item: tuple[str, int, int]) -> int:
    """Kills its own worker process on the first try of item ``bad`` (as an out-of-memory kill would)."""
    folder, x, bad = item
    count_run(Path(folder), x)
    if x == bad and _first_time(Path(folder) / f"died-{x}"):
        os._exit(17)
    return x * x


def env_of(name: str) -> str | None:
    return os.environ.get(name)
