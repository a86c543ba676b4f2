"""Work split into items and run in this process, in worker processes, or on a Ray cluster — with the same results.

Data sets, flight benchmarks and sweeps are made of independent *items* (a room's views, a flight, a frame),
each seeded by its index and nothing else, so where an item runs never changes what it gives. A
:class:`Runner` says where items run:

- ``Runner()`` — one by one in this process (the default; nothing is started);
- ``Runner(workers=N)`` — ``N`` local worker processes (``spawn``ed, so no thread state of the caller is forked);
- ``Runner(ray="local")`` — a Ray cluster started for the run on 127.0.0.1 with ``workers`` CPUs (or all of them);
  ``Runner(ray="ADDRESS")`` — a running cluster (``ray start --head`` / KubeRay): ``auto`` or ``HOST:PORT``.

:func:`run_items` gives the results in item order, whatever order they finished in, and calls
``on_result(index, result)`` on the driver as each one finishes (the progress bar, a checkpoint). An item that
raises, or whose worker dies, is run again up to ``retries`` more times; then :class:`ItemFailedError` names it.
Items are deterministic, so a retried item writes the same bytes as its first try would have.

:class:`Checkpoint` is the record of finished items that makes an interrupted run resumable: one small JSON
file per item, written atomically after the item's own files, so a file present means the item is complete.

Ray is the ``ray`` extra and is imported only when a runner asks for it.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import tempfile
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from fastobstacle._extras import require
from fastobstacle._validate import check_int
from fastobstacle.errors import FastObstacleError, InvalidInputError

log = logging.getLogger(__name__)

T = TypeVar("T")
R = TypeVar("R")

#: Environment of every worker process (unless the caller's environment sets the variable): a worker runs one
#: item per CPU, so the libraries that would spread over every core — Mesa's software rasteriser (llvmpipe)
#: drawing the simulator, OpenMP — take one thread each; onnxruntime gets its thread count from the item.
#: Results do not change, only oversubscription goes.
WORKER_ENV = {"LP_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}


def _worker_env() -> dict[str, str]:
    return {k: os.environ.get(k, v) for k, v in WORKER_ENV.items()}


def _init_worker(env: dict[str, str]) -> None:
    os.environ.update(env)


class ItemFailedError(FastObstacleError, RuntimeError):
    """An item still failed after every retry. ``.index`` is its position, ``.item`` the item itself."""

    def __init__(self, index: int, item: Any, attempts: int, cause: BaseException) -> None:
        self.index = index
        self.item = item
        self.attempts = attempts
        super().__init__(f"item {index} ({item!r}) failed {attempts} time(s); last error: {type(cause).__name__}: {cause}")


@dataclass(frozen=True)
class Runner:
    """Where items run. ``workers``: processes (or, with ``ray="local"``, the local cluster's CPUs; None = all);
    ``ray``: None, ``"local"`` or a cluster address; ``retries``: extra tries of a failed item."""

    workers: int | None = 1
    ray: str | None = None
    retries: int = 2

    def __post_init__(self) -> None:
        if self.workers is not None:
            check_int(self.workers, "workers", min=1)
        check_int(self.retries, "retries", min=0)
        if self.ray is not None and (not isinstance(self.ray, str) or not self.ray.strip()):
            raise InvalidInputError(f"ray: expected 'local' or a cluster address, got {self.ray!r}")

    @property
    def kind(self) -> str:
        """``"serial"``, ``"processes"`` or ``"ray"``."""
        if self.ray is not None:
            return "ray"
        return "processes" if (self.workers or 1) > 1 else "serial"

    def describe(self) -> str:
        if self.kind == "ray":
            where = "a local Ray cluster" if self.ray == "local" else f"the Ray cluster at {self.ray}"
            return f"{where}{'' if self.workers is None else f' ({self.workers} CPUs)'}"
        return "this process" if self.kind == "serial" else f"{self.workers} worker processes"


def run_items(fn: Callable[[T], R], items: Sequence[T], *, runner: Runner | None = None,
              on_result: Callable[[int, R], object] | None = None) -> list[R]:
    """``[fn(item) for item in items]``, run where ``runner`` says (module docstring). ``fn`` and the items must
    pickle (a module-level function and plain values) unless the runner is serial."""
    runner = Runner() if runner is None else runner
    items = list(items)
    if not items:
        return []
    if runner.kind == "serial":
        return _run_serial(fn, items, runner.retries, on_result)
    if runner.kind == "processes":
        return _run_processes(fn, items, runner, on_result)
    return _run_ray(fn, items, runner, on_result)


def _run_serial(fn, items, retries, on_result):
    out = []
    for i, item in enumerate(items):
        for attempt in range(1, retries + 2):
            try:
                r = fn(item)
                break
            except Exception as exc:   # an item's error, retried as on a worker
                if attempt > retries:
                    raise ItemFailedError(i, item, attempt, exc) from exc
                log.warning("item %d failed (try %d of %d): %s", i, attempt, retries + 1, exc)
        out.append(r)
        if on_result is not None:
            on_result(i, r)
    return out


def _run_processes(fn, items, runner: Runner, on_result):
    import multiprocessing

    results: dict[int, Any] = {}
    attempts = [0] * len(items)
    pending = list(range(len(items)))
    ctx = multiprocessing.get_context("spawn")
    while pending:
        # A worker that dies breaks the whole pool (BrokenProcessPool): start a new one for what is left.
        with ProcessPoolExecutor(max_workers=runner.workers, mp_context=ctx, initializer=_init_worker,
                                 initargs=(_worker_env(),)) as pool:
            futures: dict[Future, int] = {}

            def submit(i: int, pool=pool, futures=futures) -> None:
                attempts[i] += 1
                futures[pool.submit(fn, items[i])] = i

            for i in pending:
                submit(i)
            pending = []
            broken = False
            while futures:
                done, _ = wait(futures, return_when=FIRST_COMPLETED)
                for fut in done:
                    i = futures.pop(fut)
                    try:
                        r = fut.result()
                    except BrokenProcessPool as exc:
                        broken = True
                        _retry_or_raise(i, items[i], attempts[i], runner.retries, exc)
                        pending.append(i)
                        continue
                    except Exception as exc:
                        _retry_or_raise(i, items[i], attempts[i], runner.retries, exc)
                        if broken:
                            pending.append(i)
                        else:
                            submit(i)
                        continue
                    results[i] = r
                    if on_result is not None:
                        on_result(i, r)
            pending.sort()
    return [results[i] for i in range(len(items))]


def _retry_or_raise(index: int, item: Any, attempts: int, retries: int, exc: BaseException) -> None:
    if attempts > retries:
        raise ItemFailedError(index, item, attempts, exc) from exc
    log.warning("item %d failed (try %d of %d): %s: %s", index, attempts, retries + 1, type(exc).__name__, exc)


#: Ray's switch between a one-machine cluster (every address 127.0.0.1) and a multi-node one (addresses of the
#: machine's interfaces). A local cluster turns it off, so nothing of it listens or talks beyond loopback.
_RAY_CLUSTER_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


def ray_session(runner: Runner):
    """A context manager: connects to (or starts) the runner's Ray cluster and shuts the connection down after.
    Nested uses share the outer connection. A local cluster lives on 127.0.0.1 only: its node, raylet and
    workers register and listen there (Ray would otherwise take the address of the machine's network interface)."""

    @contextlib.contextmanager
    def session():
        local = runner.ray == "local"
        saved_env = os.environ.get(_RAY_CLUSTER_ENV)
        if local:
            os.environ[_RAY_CLUSTER_ENV] = "0"   # read by Ray when imported, and by every process it starts
        ray = require("ray", "--ray (a Ray cluster)", extra="ray")
        if ray.is_initialized():
            _restore_env(saved_env)
            yield ray
            return
        constants = None
        if local:
            # Ray may have been imported before the variable was set: its driver-side switch too.
            from ray._private import ray_constants as constants
            saved_switch = constants.ENABLE_RAY_CLUSTER
            constants.ENABLE_RAY_CLUSTER = False
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
        # Workers import fastobstacle the way this process did (a source checkout on PYTHONPATH, or the wheel).
        env_vars = {"PYTHONPATH": os.pathsep.join(p for p in [str(Path(__file__).resolve().parents[1]),
                                                              os.environ.get("PYTHONPATH", "")] if p), **_worker_env()}
        if local:
            env_vars[_RAY_CLUSTER_ENV] = "0"
            kwargs.update(address="local", num_cpus=runner.workers, _node_ip_address="127.0.0.1",
                          runtime_env={"env_vars": env_vars})
        else:
            kwargs.update(address=runner.ray, runtime_env={"env_vars": _worker_env()})
        log.info("connecting to Ray (%s)", runner.describe())
        try:
            ray.init(**kwargs)
            try:
                yield ray
            finally:
                ray.shutdown()
        finally:
            if constants is not None:
                constants.ENABLE_RAY_CLUSTER = saved_switch
            _restore_env(saved_env)

    return session()


def _restore_env(saved: str | None) -> None:
    if saved is None:
        os.environ.pop(_RAY_CLUSTER_ENV, None)
    else:
        os.environ[_RAY_CLUSTER_ENV] = saved


def _run_ray(fn, items, runner: Runner, on_result):
    with ray_session(runner) as ray:
        # Ray re-runs a task whose worker died (max_retries) and, with retry_exceptions, one that raised.
        remote = ray.remote(num_cpus=1, max_retries=runner.retries, retry_exceptions=True)(fn)
        refs = {remote.remote(item): i for i, item in enumerate(items)}
        results: dict[int, Any] = {}
        waiting = list(refs)
        while waiting:
            done, waiting = ray.wait(waiting, num_returns=1)
            for ref in done:
                i = refs[ref]
                try:
                    r = ray.get(ref)
                except Exception as exc:
                    cause = getattr(exc, "cause", None) or exc
                    for other in waiting:
                        ray.cancel(other)
                    raise ItemFailedError(i, items[i], runner.retries + 1, cause) from exc
                results[i] = r
                if on_result is not None:
                    on_result(i, r)
    return [results[i] for i in range(len(items))]


# ------------------------------------------------------------------------------------------------ resuming

class Checkpoint:
    """The finished items of one run, in ``folder``: ``<key>.json`` per item (atomic), plus ``run.json`` with the
    run's arguments, so a folder left by a run with other arguments is refused rather than mixed in."""

    def __init__(self, folder: str | Path, arguments: dict) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.arguments = json.loads(json.dumps(arguments, default=str))
        run = self.folder / "run.json"
        if run.exists():
            before = json.loads(run.read_text(encoding="utf-8"))
            if before != self.arguments:
                raise InvalidInputError(f"{self.folder.parent}: holds part of a run with other arguments "
                                        f"({_difference(before, self.arguments)}); write to another folder or delete it")
        else:
            atomic_write_text(run, json.dumps(self.arguments, indent=1, sort_keys=True))

    def _path(self, key: str) -> Path:
        return self.folder / f"{key}.json"

    def done(self, key: str) -> bool:
        return self._path(key).exists()

    def load(self, key: str) -> Any:
        return json.loads(self._path(key).read_text(encoding="utf-8"))

    def save(self, key: str, value: Any) -> None:
        atomic_write_text(self._path(key), json.dumps(value))

    def keys(self) -> Iterable[str]:
        return sorted(p.stem for p in self.folder.glob("*.json") if p.name != "run.json")

    # Results that are not plain JSON (dataclasses, arrays) are kept pickled. Only load a folder this library
    # wrote: a pickle runs code when loaded.
    def done_object(self, key: str) -> bool:
        return (self.folder / f"{key}.pkl").exists()

    def save_object(self, key: str, value: Any) -> None:
        import pickle

        atomic_write_bytes(self.folder / f"{key}.pkl", pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL))

    def load_object(self, key: str) -> Any:
        import pickle

        return pickle.loads((self.folder / f"{key}.pkl").read_bytes())


def run_resumable(fn: Callable[[T], R], items: Sequence[T], checkpoint: Checkpoint | None, *, runner: Runner | None = None,
                  on_result: Callable[[int, R], object] | None = None, as_json: bool = False) -> list[R]:
    """:func:`run_items`, keeping each finished result in ``checkpoint`` (key = the item's index; pickled, or with
    ``as_json`` a JSON record — then every result is returned as its JSON values, so a fresh one and one read
    back are alike): a run started again with the same checkpoint folder loads what is there and runs only the
    rest. Results come in item order; ``on_result`` is called for loaded results too (first, in order). Without
    a checkpoint it is :func:`run_items`."""
    if checkpoint is None:
        return run_items(fn, items, runner=runner, on_result=on_result)
    items = list(items)
    results: list[Any] = [None] * len(items)
    todo = []
    for i in range(len(items)):
        key = f"{i:06d}"
        if checkpoint.done(key) if as_json else checkpoint.done_object(key):
            results[i] = checkpoint.load(key) if as_json else checkpoint.load_object(key)
            if on_result is not None:
                on_result(i, results[i])
        else:
            todo.append(i)
    if len(todo) < len(items):
        log.info("%s: %d of %d items already done, running the other %d", checkpoint.folder, len(items) - len(todo),
                 len(items), len(todo))

    def finished(j: int, r: Any) -> None:
        i = todo[j]
        if as_json:
            r = json.loads(json.dumps(r))
            checkpoint.save(f"{i:06d}", r)   # after the item's own files: a record means the item is complete
        else:
            checkpoint.save_object(f"{i:06d}", r)
        results[i] = r
        if on_result is not None:
            on_result(i, r)

    run_items(fn, [items[i] for i in todo], runner=runner, on_result=finished)
    return results


def _difference(a: dict, b: dict) -> str:
    keys = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    return ", ".join(f"{k}: {a.get(k)!r} then, {b.get(k)!r} now" for k in keys[:3]) or "different"


def atomic_write_text(path: str | Path, text: str) -> None:
    """Writes ``text`` to ``path`` through a temporary file in the same folder and a rename: a reader (or a
    resumed run) sees the old file or the whole new one, never a torn one."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


__all__ = ["Checkpoint", "ItemFailedError", "Runner", "atomic_write_bytes", "atomic_write_text", "ray_session", "run_items",
           "run_resumable"]
