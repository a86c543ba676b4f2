"""fastobstacle.parallel: the same results in this process, in worker processes and on a local Ray cluster
(started once for the module on 127.0.0.1); retries after an item raises or its worker dies; Checkpoint."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import pytest

import _items
from fastobstacle.errors import InvalidInputError
from fastobstacle.parallel import Checkpoint, ItemFailedError, Runner, atomic_write_text, ray_session, run_items

ray = pytest.importorskip("ray")
TESTS = Path(__file__).resolve().parent

SERIAL = Runner()
PROCESSES = Runner(workers=2)
RAY = Runner(workers=2, ray="local")


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray cluster for the module; run_items reuses it. Its workers import this folder's _items."""
    old = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in [str(TESTS), old] if p)
    try:
        with ray_session(RAY):
            yield RAY
    finally:
        if old is None:
            os.environ.pop("PYTHONPATH", None)
        else:
            os.environ["PYTHONPATH"] = old


@pytest.fixture(params=["serial", "processes", "ray"])
def runner(request):
    if request.param == "ray":
        return request.getfixturevalue("local_ray")
    return {"serial": SERIAL, "processes": PROCESSES}[request.param]


def runs(folder: Path, x: int) -> int:
    p = folder / f"runs-{x}.log"
    return len(p.read_text().splitlines()) if p.exists() else 0


def test_results_come_in_item_order_whatever_order_they_finish(runner, tmp_path):
    seen = []
    if runner.kind == "serial":
        out = run_items(_items.slow_square, [(0, 0.05), (1, 0.0), (2, 0.0), (3, 0.0)], runner=runner,
                        on_result=lambda i, r: seen.append((i, r)))
        assert out == [0, 1, 4, 9] and seen == [(0, 0), (1, 1), (2, 4), (3, 9)]
        return
    # item 0 finishes only after the driver has reported all the others (it waits for their marks)
    items = [(str(tmp_path), x, 4) for x in range(4)]

    def report(i, r):
        seen.append((i, r))
        (tmp_path / f"reported-{i}").touch()

    out = run_items(_items.last_of_all, items, runner=runner, on_result=report)
    assert out == [0, 1, 4, 9]
    assert sorted(seen) == [(0, 0), (1, 1), (2, 4), (3, 9)]      # every item reported once, on the driver
    assert seen[-1][0] == 0                                      # reported as they finished, not in order


def test_no_items_give_no_results():
    assert run_items(_items.square, [], runner=Runner(workers=2, ray="local")) == []


def test_an_item_that_raises_is_retried(runner, tmp_path):
    out = run_items(_items.raise_once, [(str(tmp_path), x, 2) for x in range(4)], runner=runner)
    assert out == [0, 1, 4, 9]
    assert runs(tmp_path, 2) == 2 and all(runs(tmp_path, x) == 1 for x in (0, 1, 3))


def test_an_item_that_keeps_failing_is_named_after_its_retries(runner, tmp_path):
    r = Runner(workers=runner.workers, ray=runner.ray, retries=1)
    with pytest.raises(ItemFailedError, match=r"item 1 .* failed 2 time\(s\).*item 1 is broken") as info:
        run_items(_items.always_raise, [(str(tmp_path), x, 1) for x in range(3)], runner=r)
    assert info.value.index == 1 and runs(tmp_path, 1) == 2


def test_no_retries_means_one_try(tmp_path):
    with pytest.raises(ItemFailedError, match="failed 1 time"):
        run_items(_items.always_raise, [(str(tmp_path), 0, 0)], runner=Runner(retries=0))


@pytest.mark.parametrize("which", ["processes", "ray"])
def test_a_worker_that_dies_is_replaced_and_its_item_rerun(which, tmp_path, request):
    r = request.getfixturevalue("local_ray") if which == "ray" else PROCESSES
    items = [(str(tmp_path), x, 3) for x in range(6)]
    assert run_items(_items.die_once, items, runner=r) == [x * x for x in range(6)]
    assert (tmp_path / "died-3").exists()                   # the worker really died once
    assert runs(tmp_path, 3) == 2
    assert all(1 <= runs(tmp_path, x) <= 2 for x in range(6))   # items in flight on a dying pool may run again


def test_a_worker_that_always_dies_fails_the_run(tmp_path):
    with pytest.raises(ItemFailedError, match="item 0"):
        run_items(_items.die_once, [(str(tmp_path), 0, 0)], runner=Runner(workers=2, retries=0))


@pytest.mark.parametrize("kwargs, match", [
    ({"workers": 0}, "workers"), ({"workers": -2}, "workers"), ({"workers": 1.5}, "workers"),
    ({"retries": -1}, "retries"), ({"ray": ""}, "ray"), ({"ray": 3}, "ray"),
])
def test_bad_runner_arguments_are_named(kwargs, match):
    with pytest.raises((InvalidInputError, TypeError), match=match):
        Runner(**kwargs)


def test_runner_kinds_and_descriptions():
    assert SERIAL.kind == "serial" and PROCESSES.kind == "processes" and RAY.kind == "ray"
    assert "2 worker processes" == PROCESSES.describe()
    assert "local Ray cluster (2 CPUs)" in RAY.describe()
    assert "ray-head:6379" in Runner(workers=None, ray="ray-head:6379").describe()   # a name only: nothing connects


def test_without_ray_the_message_names_the_extra(monkeypatch):
    from fastobstacle import _extras

    real = _extras.importlib.import_module

    def no_ray(name, *a):
        if name.split(".")[0] == "ray":
            raise ImportError("No module named 'ray'", name="ray")
        return real(name, *a)

    monkeypatch.setattr(_extras.importlib, "import_module", no_ray)
    with pytest.raises(ImportError, match=r"pip install 'fastobstacle\[ray\]'"):
        run_items(_items.square, [1], runner=Runner(ray="local"))


def test_cli_runner_arguments():
    from fastobstacle.cli._args import add_runner_args, runner_from_args

    p = argparse.ArgumentParser()
    add_runner_args(p)
    assert runner_from_args(p.parse_args([])) == Runner(workers=1)
    assert runner_from_args(p.parse_args(["--workers", "3"])) == Runner(workers=3)
    assert runner_from_args(p.parse_args(["--ray"])) == Runner(workers=None, ray="local")
    assert runner_from_args(p.parse_args(["--ray", "--workers", "2"])) == Runner(workers=2, ray="local")
    assert runner_from_args(p.parse_args(["--ray", "auto", "--retries", "0"])) == Runner(workers=None, ray="auto", retries=0)
    with pytest.raises(InvalidInputError, match="--workers"):
        runner_from_args(p.parse_args(["--ray", "auto", "--workers", "2"]))
    for bad in (["--workers", "0"], ["--retries", "-1"], ["--workers", "two"]):
        with pytest.raises(SystemExit):
            p.parse_args(bad)


def test_checkpoint_records_items_and_refuses_other_arguments(tmp_path):
    ck = Checkpoint(tmp_path / ".items", {"seed": 0, "count": 4})
    assert not ck.done("000001")
    ck.save("000001", {"frames": [1, 2]})
    again = Checkpoint(tmp_path / ".items", {"seed": 0, "count": 4})      # a resumed run
    assert again.done("000001") and again.load("000001") == {"frames": [1, 2]}
    assert list(again.keys()) == ["000001"]
    with pytest.raises(InvalidInputError, match=r"other arguments \(seed: 0 then, 1 now\)"):
        Checkpoint(tmp_path / ".items", {"seed": 1, "count": 4})


def test_atomic_write_leaves_no_temporary_file(tmp_path):
    p = tmp_path / "a.json"
    atomic_write_text(p, json.dumps([1]))
    atomic_write_text(p, json.dumps([2]))
    assert json.loads(p.read_text()) == [2]
    assert [f.name for f in tmp_path.iterdir()] == ["a.json"]


def _node_ip(_: int) -> str:
    import ray

    return ray.util.get_node_ip_address()


def test_a_local_cluster_lives_on_loopback(local_ray):
    """Ray registers a node at the address of the machine's interface unless told it is alone: the local
    cluster's node and its workers must all be on 127.0.0.1 (nothing beyond loopback)."""
    assert [n["NodeManagerAddress"] for n in ray.nodes()] == ["127.0.0.1"]
    assert set(run_items(_node_ip, range(4), runner=local_ray)) == {"127.0.0.1"}


@pytest.mark.parametrize("which", ["processes", "ray"])
def test_workers_take_one_thread_per_library(which, request):
    """Each worker runs one item per CPU: llvmpipe and OpenMP get one thread each, not one per core."""
    r = request.getfixturevalue("local_ray") if which == "ray" else PROCESSES
    assert run_items(_items.env_of, ["LP_NUM_THREADS", "OMP_NUM_THREADS"], runner=r) == ["1", "1"]


def test_the_callers_thread_settings_win(monkeypatch):
    monkeypatch.setenv("LP_NUM_THREADS", "3")
    assert run_items(_items.env_of, ["LP_NUM_THREADS"], runner=PROCESSES) == ["3"]
