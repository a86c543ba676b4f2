"""The data-set writers in items (issue 15): the same bytes serially, in two worker processes and on a local
Ray cluster; the same bytes as before items existed (depth, flights, drones); resuming an interrupted run
renders only what is missing and ends with the same folder; a run with other arguments is refused."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("mujoco")

from fastobstacle import InvalidInputError, sim  # noqa: E402
from fastobstacle.parallel import Runner, ray_session  # noqa: E402
from fastobstacle.sim import datasets  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
#: The last commit whose writers ran without items: what depth, flights and drones sets must still match.
BEFORE_ITEMS = "e7d279e4144acd6ed710388c938531d61c342e74"

CAM = sim.CameraConfig(64, 48)
LIDAR = sim.LidarConfig.preset("16x900", max_range=60.0, range_noise_std=0.01, dropout=0.05)  # the CLI's

#: Each writer on a tiny set (several items, a short last one), and the views of each of its items.
WRITERS = {
    "depth": (lambda m, out, **kw: m.write_depth_set(out, splits={"train": 3, "val": 2}, seed=5, camera=CAM,
                                                       views_per_scene=2, **kw)),
    "approach": (lambda m, out, **kw: m.write_approach_set(out, count=5, seed=3, camera=CAM, views_per_flight=2, **kw)),
    "flights": (lambda m, out, **kw: m.write_flights(out, per_category=1, categories=("static", "moving_hover"),
                                                     seed=1, camera=CAM, fps=2.0, **kw)),
    "drones": (lambda m, out, **kw: m.write_drone_set(out, count=3, seed=2, camera=CAM, lidar=LIDAR,
                                                      views_per_scene=2, **kw)),
}


def digest(folder: Path, *, items: bool = True) -> dict[str, str]:
    """sha256 of every file under ``folder`` (``.items/``, the checkpoint, included unless ``items=False``)."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.rglob("*"))
            if p.is_file() and (items or datasets.ITEMS_FOLDER not in p.relative_to(folder).parts)}


@pytest.fixture(scope="module")
def ray_cluster():
    """One local Ray cluster (2 CPUs, 127.0.0.1) for the module: ``run_items`` uses the open connection. None
    without the ray extra (the tests that need it skip; the others still compare serial with processes)."""
    if importlib.util.find_spec("ray") is None:
        yield None
        return
    with ray_session(Runner(workers=2, ray="local")):
        yield Runner(workers=2, ray="local")


@pytest.fixture(scope="module")
def serial_sets(tmp_path_factory):
    """Each writer's tiny set written in this process, once for the module."""
    root = tmp_path_factory.mktemp("serial")
    for name, write in WRITERS.items():
        write(datasets, root / name)
    return root


@pytest.fixture(scope="module")
def before_items(tmp_path_factory):
    """``fastobstacle.sim.datasets`` as it was before items, from git."""
    try:
        text = subprocess.run(["git", "show", f"{BEFORE_ITEMS}:python/fastobstacle/sim/datasets.py"], cwd=ROOT,
                              capture_output=True, text=True, check=True, timeout=30).stdout
    except (OSError, subprocess.SubprocessError):
        pytest.skip(f"needs the git history (commit {BEFORE_ITEMS})")
    path = tmp_path_factory.mktemp("before") / "datasets_before_items.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location("fastobstacle.sim._datasets_before_items", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module   # dataclasses look their module up
    spec.loader.exec_module(module)
    yield module
    del sys.modules[spec.name]


@pytest.mark.parametrize("name", list(WRITERS))
def test_same_bytes_serially_in_worker_processes_and_on_ray(name, serial_sets, ray_cluster, tmp_path):
    expect = digest(serial_sets / name)
    assert any(k.startswith(datasets.ITEMS_FOLDER) for k in expect)   # the checkpoint is kept, and it is the same too
    views = []
    WRITERS[name](datasets, tmp_path / "processes", runner=Runner(workers=2), progress=views.append)
    assert digest(tmp_path / "processes") == expect
    if ray_cluster is not None:
        WRITERS[name](datasets, tmp_path / "ray", runner=ray_cluster)
        assert digest(tmp_path / "ray") == expect
    # progress: called on this side once per item, with the views (frames) it wrote
    index = {"depth": "train/frames.jsonl", "approach": "frames.jsonl", "flights": "index.jsonl", "drones": "meta.jsonl"}[name]
    lines = (serial_sets / name / index).read_text().splitlines()
    if name == "flights":
        assert sorted(views) == sorted(json.loads(x)["frames"] for x in lines)
    else:
        assert sorted(views) == {"depth": [1, 2, 2], "approach": [1, 2, 2], "drones": [1, 2]}[name]
        assert name == "depth" or sum(views) == len(lines)


@pytest.mark.parametrize("name", ["depth", "flights", "drones"])
def test_same_bytes_as_before_items(name, serial_sets, before_items, tmp_path):
    WRITERS[name](before_items, tmp_path / "before")
    before = digest(tmp_path / "before")
    assert before and digest(serial_sets / name, items=False) == before


def test_approach_flights_have_their_own_generators(serial_sets, tmp_path):
    """Flight k's views come from approach_rng(seed, k) alone: a shorter set is a prefix of a longer one."""
    datasets.write_approach_set(tmp_path / "a", count=4, seed=3, camera=CAM, views_per_flight=2)
    short, full = digest(tmp_path / "a", items=False), digest(serial_sets / "approach", items=False)
    assert len(short) == 2 * 4 + 2
    assert all(full[k] == v for k, v in short.items() if k.startswith(("rgb/", "depth/")))
    lines = (serial_sets / "approach" / "frames.jsonl").read_text().splitlines()
    assert (tmp_path / "a" / "frames.jsonl").read_text().splitlines() == lines[:4]


class _Stop(Exception):
    pass


def _count_renders(monkeypatch) -> list[int]:
    """Counts World.render calls in this process (serial runs)."""
    calls: list[int] = []
    render = sim.World.render

    def counted(self, *a, **kw):
        calls.append(1)
        return render(self, *a, **kw)

    monkeypatch.setattr(sim.World, "render", counted)
    return calls


def test_resume_renders_only_the_missing_items_and_writes_the_same_bytes(serial_sets, monkeypatch, tmp_path):
    expect = digest(serial_sets / "depth")
    out = tmp_path / "depth"
    done: list[int] = []

    def stop_after_two_items(n: int) -> None:   # an interruption after the second item is recorded
        done.append(n)
        if len(done) == 2:
            raise _Stop

    with pytest.raises(_Stop):
        WRITERS["depth"](datasets, out, progress=stop_after_two_items)
    assert not (out / "meta.json").exists() and not (out / "train" / "frames.jsonl").exists()  # written at the end
    assert sorted(p.name for p in (out / ".items").iterdir()) == ["000000.json", "000001.json", "run.json"]
    (out / "val" / "rgb" / ".000000.png.k1l2.tmp").write_bytes(b"half a PNG")   # a worker killed mid-write
    renders = _count_renders(monkeypatch)
    views: list[int] = []
    WRITERS["depth"](datasets, out, progress=views.append)
    assert len(renders) == 2                      # only the third item (the val split's two views) rendered again
    assert sum(views) == 5                        # the bar counts the recorded items' views too
    assert digest(out) == expect
    # An item whose record is lost is rendered again, the same bytes; a finished set is not rendered at all.
    (out / ".items" / "000001.json").unlink()
    (out / "train" / "rgb" / "000002.png").unlink()
    WRITERS["depth"](datasets, out)
    assert len(renders) == 3 and digest(out) == expect
    WRITERS["depth"](datasets, out)
    assert len(renders) == 3 and digest(out) == expect


def test_resume_on_ray_after_losing_a_flight(serial_sets, ray_cluster, tmp_path):
    if ray_cluster is None:
        pytest.skip("needs the ray extra")
    out = tmp_path / "flights"
    shutil.copytree(serial_sets / "flights", out)
    shutil.rmtree(out / "moving_hover")
    (out / ".items" / "000001.json").unlink()
    (out / "index.jsonl").unlink()
    views: list[int] = []
    WRITERS["flights"](datasets, out, runner=ray_cluster, progress=views.append)
    assert digest(out) == digest(serial_sets / "flights")
    assert len(views) == 2


def test_another_runs_folder_is_refused(serial_sets, tmp_path):
    out = tmp_path / "depth"
    shutil.copytree(serial_sets / "depth", out)
    before = digest(out)
    with pytest.raises(InvalidInputError, match=f"{out}.*other arguments.*seed"):
        datasets.write_depth_set(out, splits={"train": 3, "val": 2}, seed=6, camera=CAM, views_per_scene=2)
    with pytest.raises(InvalidInputError, match="other arguments.*splits"):
        datasets.write_depth_set(out, splits={"train": 3, "val": 2, "extra": 1}, seed=5, camera=CAM, views_per_scene=2)
    assert digest(out) == before and not (out / "extra").exists()   # refused before anything is written
    out = tmp_path / "drones"
    shutil.copytree(serial_sets / "drones", out)
    with pytest.raises(InvalidInputError, match="other arguments"):
        datasets.write_drone_set(out, count=3, seed=2, camera=CAM, lidar=sim.LidarConfig.preset("32x1024"), views_per_scene=2)


def test_drone_calib_lidar_pose_comes_from_the_last_item(serial_sets):
    root = serial_sets / "drones"
    calib = json.loads((root / "calib.json").read_text())
    last = json.loads((root / ".items" / "000001.json").read_text())
    assert calib["T_camera_from_lidar"] == last["T_camera_from_lidar"] is not None


def test_cli_runs_on_ray_and_says_where(serial_sets, ray_cluster, tmp_path, capsys):
    from fastobstacle.cli import build_parser, main

    if ray_cluster is None:
        pytest.skip("needs the ray extra")
    out = tmp_path / "cli"
    assert main(["sim", "drones", "--size", "64x48", "--count", "3", "--views-per-scene", "2", "--lidar", "16x900",
                 "--seed", "2", "--out", str(out), "--ray"]) == 0
    assert "(ran in a local Ray cluster)" in capsys.readouterr().out
    assert digest(out, items=False) == digest(serial_sets / "drones", items=False)
    for command in ("depth", "approach", "flights", "drones"):
        args = build_parser().parse_args(["sim", command, "--workers", "3", "--retries", "0"])
        assert (args.workers, args.ray, args.retries) == (3, None, 0)


def test_shards_of_many_runs_read_in_place_as_one_set(tmp_path):
    """Point 4: `sim depth --seed S --out sets/shard-S` on several nodes, then one training set of all of them."""
    from fastobstacle.io.depth_files import find_rgbd_pairs, find_rgbd_set
    from fastobstacle.train.depth import train
    from fastobstacle.train.provenance import data_record

    sets = tmp_path / "sets"
    for s in (0, 1):
        datasets.write_depth_set(sets / f"shard-{s}", splits={"train": 2, "val": 1}, seed=s, camera=CAM, views_per_scene=2)
    one = find_rgbd_set(sets)
    assert one.sets == (sets / "shard-0", sets / "shard-1") and one.size == (64, 48)
    each = [find_rgbd_pairs(sets / f"shard-{s}") for s in (0, 1)]
    assert list(one.pairs) == each[0] + each[1] and len(one.pairs) == 6   # the sum, in a fixed order
    assert all((sets / "shard-0") in r.parents or (sets / "shard-1") in r.parents for r, _ in one.pairs)  # not copied
    assert all(d.is_file() and d.parent.name == "depth" for _, d in one.pairs)
    assert find_rgbd_set([sets / "shard-0", sets / "shard-1"]) == one
    assert find_rgbd_set([sets / "shard-1" / "train"]).pairs == tuple(find_rgbd_pairs(sets / "shard-1" / "train"))
    assert data_record(sets) == {"shards": [{"shard": f"shard-{s}", "kind": "depth", "seed": s, "splits": {"train": 2, "val": 1},
                                             "views_per_scene": 2} for s in (0, 1)]}
    with pytest.raises(InvalidInputError, match="overlap"):
        find_rgbd_set([sets, sets / "shard-1"])
    # A shard that is not finished yet (no meta.json) is refused, not read half-written.
    with pytest.raises(_Stop):
        datasets.write_depth_set(sets / "shard-2", splits={"train": 4}, seed=2, camera=CAM, views_per_scene=2,
                                 progress=lambda n: (_ for _ in ()).throw(_Stop()))
    with pytest.raises(InvalidInputError, match="shard-2 is an unfinished data set"):
        find_rgbd_set(sets)
    shutil.rmtree(sets / "shard-2")
    # Shards of another image size are refused, by train too (before it needs torch).
    datasets.write_depth_set(sets / "shard-3", splits={"train": 1}, seed=3, camera=sim.CameraConfig(32, 24))
    with pytest.raises(InvalidInputError, match=r"differ in size: .*shard-0 holds 64x48, .*shard-3 32x24"):
        find_rgbd_set(sets)
    with pytest.raises(InvalidInputError, match="differ in size"):
        train(sets, tmp_path / "model.onnx", epochs=1)
