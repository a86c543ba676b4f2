"""The benchmarks on the shared runner (fastobstacle.parallel, issue 15): `eval flights` and `eval detect` give the
same tables serially, in worker processes and on a local Ray cluster; `eval flights --json` resumes an
interrupted run; sweeps choose their best cell on seeds they do not report it on."""

from __future__ import annotations

import copy
import importlib.util
import json
from pathlib import Path

import pytest

from fastobstacle import InvalidInputError
from fastobstacle.cli import main
from fastobstacle.eval import flights as ef
from fastobstacle.eval import sweep as es
from fastobstacle.parallel import Runner

#: Flights render with MuJoCo (the sim extra); the grid, seed and eval detect tests need none of it.
needs_sim = pytest.mark.skipif(importlib.util.find_spec("mujoco") is None, reason="needs mujoco (the sim extra)")

#: The flights every runner must agree on: the first three of the plan, rendered small and slowly.
PLAN_LIMIT = 3
FLIGHT_KW = dict(rule="offline", modes=("model-path", "model+motion-path", "oracle-center", "oracle-reference"), fps=2.0, width=160,
                 height=120)
#: What `evaluate_flights` gave for them before it ran on the runner (threads=1): the verdict rules are unchanged.
#: (category, index, seed, mode, frames, potential_collision, verdict, missed, false, gt_events, detected_events)
RECORDED = [
    ('static', 0, 1315304565, 'model-path', 21, False, 'correct', 0, 0, 0, 0),
    ('static', 0, 1315304565, 'model+motion-path', 21, False, 'correct', 0, 0, 0, 0),
    ('static', 0, 1315304565, 'oracle-center', 21, False, 'correct', 0, 0, 0, 0),
    ('static', 0, 1315304565, 'oracle-reference', 21, False, 'correct', 0, 0, 0, 0),
    ('walls_windows', 0, 2034094366, 'model-path', 12, True, 'fp', 0, 2, 1, 3),
    ('walls_windows', 0, 2034094366, 'model+motion-path', 12, True, 'fp', 0, 2, 1, 3),
    ('walls_windows', 0, 2034094366, 'oracle-center', 12, True, 'correct', 0, 0, 1, 1),
    ('walls_windows', 0, 2034094366, 'oracle-reference', 12, True, 'fn', 1, 0, 1, 0),
    ('moving_hover', 0, 959355192, 'model-path', 13, False, 'correct', 0, 0, 0, 0),
    ('moving_hover', 0, 959355192, 'model+motion-path', 13, False, 'correct', 0, 0, 0, 0),
    ('moving_hover', 0, 959355192, 'oracle-center', 13, False, 'correct', 0, 0, 0, 0),
    ('moving_hover', 0, 959355192, 'oracle-reference', 13, False, 'correct', 0, 0, 0, 0),
]
#: A cheap run for the resume tests: oracle depth only (no model), three flights.
CHEAP = dict(modes=("oracle-center",), fps=2.0, width=160, height=120)


def _untimed(report: dict) -> dict:
    """The report as JSON values, without its timings (the only part that may differ between runs)."""
    out = json.loads(json.dumps(report, default=str))
    out.pop("timing_s")
    return out


@pytest.fixture(scope="module")
def ray_runner():
    """One local Ray cluster (127.0.0.1, 2 CPUs) for the module; run_items reuses the initialised Ray."""
    pytest.importorskip("ray")
    from fastobstacle.parallel import ray_session

    runner = Runner(workers=2, ray="local")
    with ray_session(runner):
        yield runner


@pytest.fixture(scope="module")
def serial_report():
    pytest.importorskip("mujoco")
    return ef.evaluate_flights(ef.flight_plan(limit=PLAN_LIMIT), threads=1, **FLIGHT_KW)


# ------------------------------------------------------------------------------------------ eval flights

@needs_sim
def test_the_serial_run_gives_the_verdicts_recorded_before_the_runner(serial_report):
    got = [tuple(v.values()) for v in serial_report["verdicts"]]
    assert got == RECORDED
    assert serial_report["frames"] == 21 + 12 + 13 and serial_report["flights"] == 3
    assert serial_report["tables"]["oracle-reference"]["total"] == {"flights": 3, "correct": 2, "fp": 0, "fn": 1,
                                                                    "with_collision": 1}
    assert serial_report["tables"]["model-path"]["total"]["fp"] == 1
    assert serial_report["complete"] is True
    assert serial_report["timing_s"]["timed_flights"] == 3 and serial_report["timing_s"]["threads_per_process"] == 1


@needs_sim
def test_worker_processes_and_ray_give_the_serial_report(serial_report, ray_runner):
    plan = ef.flight_plan(limit=PLAN_LIMIT)
    seen: list[tuple] = []
    workers = ef.evaluate_flights(plan, runner=Runner(workers=2), on_flight=lambda r: seen.append(tuple(r["key"])),
                                  **FLIGHT_KW)
    assert _untimed(workers) == _untimed(serial_report)
    assert sorted(seen) == sorted(plan)            # progress: every flight reported here as it finished
    assert workers["timing_s"]["threads_per_process"] == 1   # one onnxruntime thread per worker by default
    ticks: list[int] = []
    on_ray = ef.evaluate_flights(plan, runner=ray_runner, progress=ticks.append, **FLIGHT_KW)
    assert _untimed(on_ray) == _untimed(serial_report)
    assert sum(ticks) == len(plan)
    assert ef.format_tables(on_ray) == ef.format_tables(serial_report)


@needs_sim
def test_a_flight_is_a_picklable_item_run_by_a_module_level_function():
    import pickle

    spec = ef.FlightSpec(*ef.flight_plan(limit=1)[0], modes=("oracle-center",), fps=2.0, width=160, height=120)
    assert pickle.loads(pickle.dumps(spec)) == spec
    r = ef.run_flight(spec)
    assert r["key"] == spec.key and [v.mode for v in r["verdicts"]] == ["oracle-center"] and r["frames"] == 21
    assert set(r["timing_s"]) == {"render_and_labels", "depth_model", "algorithm1_all_modes", "motion_cue"}
    # the detectors (and the depth model) are built once per process, not per flight
    before = ef._detectors.cache_info().hits
    ef.run_flight(spec)
    assert ef._detectors.cache_info().hits == before + 1


@needs_sim
def test_an_interrupted_run_resumes_from_its_json(tmp_path):
    plan = ef.flight_plan(limit=3)
    whole = ef.evaluate_flights(plan, json_path=tmp_path / "whole.json", **CHEAP)
    assert json.loads((tmp_path / "whole.json").read_text())["complete"] is True

    path = tmp_path / "run.json"

    class Stop(Exception):
        pass

    def stop_after_one(result):
        raise Stop

    with pytest.raises(Stop):
        ef.evaluate_flights(plan, json_path=path, on_flight=stop_after_one, **CHEAP)
    partial = json.loads(path.read_text())
    assert partial["complete"] is False and partial["flights"] == 1
    assert {(v["category"], v["index"], v["seed"]) for v in partial["verdicts"]} == {plan[0]}
    assert partial["arguments"]["plan"] == [list(k) for k in plan]

    ran: list[tuple] = []
    resumed = ef.evaluate_flights(plan, json_path=path, on_flight=lambda r: ran.append(tuple(r["key"])), **CHEAP)
    assert ran == plan[1:]                          # the flight the JSON held was not run again
    assert _untimed(resumed) == _untimed(whole)
    assert _untimed(json.loads(path.read_text())) == _untimed(json.loads((tmp_path / "whole.json").read_text()))
    assert resumed["timing_s"]["timed_flights"] == 2

    # a JSON cut down to some flights: only the others run; a complete one: none
    cut = copy.deepcopy(json.loads((tmp_path / "whole.json").read_text()))
    cut["verdicts"] = [v for v in cut["verdicts"] if (v["category"], v["index"], v["seed"]) != plan[1]]
    cut["complete"] = False
    path.write_text(json.dumps(cut))
    ran.clear()
    again = ef.evaluate_flights(plan, json_path=path, on_flight=lambda r: ran.append(tuple(r["key"])), **CHEAP)
    assert ran == [plan[1]] and _untimed(again) == _untimed(whole)
    ran.clear()
    ef.evaluate_flights(plan, json_path=path, on_flight=lambda r: ran.append(r), **CHEAP)
    assert ran == []

    # other arguments: refused, naming the difference, unless restart
    with pytest.raises(InvalidInputError, match="other arguments.*fps: 2.0 then, 3.0 now"):
        ef.evaluate_flights(plan, json_path=path, **{**CHEAP, "fps": 3.0})
    with pytest.raises(InvalidInputError, match="other arguments.*plan"):
        ef.evaluate_flights(plan[:2], json_path=path, **CHEAP)
    fresh = ef.evaluate_flights(plan[:2], json_path=path, restart=True, on_flight=lambda r: ran.append(r), **CHEAP)
    assert len(ran) == 2 and fresh["flights"] == 2 and json.loads(path.read_text())["flights"] == 2
    path.write_text("{not json")
    with pytest.raises(InvalidInputError, match="restart"):
        ef.evaluate_flights(plan, json_path=path, **CHEAP)


@needs_sim
def test_the_cli_resumes_refuses_and_restarts(tmp_path, capsys):
    out = tmp_path / "flights.json"
    args = ["eval", "flights", "--limit", "2", "--fps", "2", "--size", "160x120", "--modes", "oracle-center",
            "--json", str(out)]
    assert main(args) == 0
    first = json.loads(out.read_text())
    assert first["complete"] is True and first["flights"] == 2
    capsys.readouterr()
    assert main(args) == 0                                    # everything already there: nothing runs
    assert "for the 0 flights not already in" in capsys.readouterr().out
    assert _untimed(json.loads(out.read_text())) == _untimed(first)
    assert main(args[:-2] + ["--fps", "3", "--json", str(out)]) == 1      # the library's refusal, one line
    err = capsys.readouterr().err
    assert "holds a run with other arguments (fps: 2.0 then, 3.0 now)" in err and "--restart" in err
    assert main(args[:-2] + ["--fps", "3", "--json", str(out), "--restart"]) == 0
    assert json.loads(out.read_text())["fps"] == 3.0


def test_the_cli_takes_the_runner_arguments():
    from fastobstacle.cli import build_parser

    p = build_parser()
    a = p.parse_args(["eval", "flights", "--workers", "2", "--ray"])
    assert (a.workers, a.ray, a.retries, a.threads) == (2, "local", 2, None)
    a = p.parse_args(["eval", "detect", "--data", ".", "--workers", "3"])
    assert (a.workers, a.ray) == (3, None)
    assert main(["eval", "flights", "--seeds", "0..3"]) == 2          # sweep options without --sweep
    assert main(["eval", "flights", "--sweep", "preset=path", "--modes", "oracle-path"]) == 2


# ------------------------------------------------------------------------------------------------- sweeps

def test_the_grid_parser_and_its_errors():
    g = es.Sweep.parse(["preset=path,center", "stop_distance=1.0,1.5,2.0"])
    cells = g.cells()
    assert len(cells) == 6 and cells[0] == {"preset": "path", "stop_distance": 1.0, "corridor": 1.5}
    assert cells[-1]["preset"] == "center" and cells[-1]["stop_distance"] == 2.0
    assert es.label(cells[1], g) == "preset=path stop_distance=1.5"
    c = es.Sweep.parse(["corridor=1.2,1.8", "min_samples=5,10", "roi_threshold=0.1"]).cells()
    assert c[0] == {"preset": "path", "stop_distance": 1.5, "corridor": 1.2, "min_samples": 5, "roi_threshold": 0.1}
    assert isinstance(c[0]["min_samples"], int)
    for specs, message in [
        ([], "empty grid"),
        (["speed=1,2"], "unknown field 'speed'"),
        (["stop_distance"], "expected FIELD=V1,V2"),
        (["stop_distance="], "expected FIELD=V1,V2"),
        (["stop_distance=1,,2"], "empty value"),
        (["stop_distance=abc"], "stop_distance: expected a number, got 'abc'"),
        (["min_samples=2.5"], "min_samples: expected an integer"),
        (["preset=path,metrik"], "preset: expected one of"),
        (["stop_distance=1,1"], "twice"),
        (["eps=1", "eps=2"], "eps is given twice"),
        (["stop_distance=0"], "stop_distance"),
        (["stop_distance=20"], r"cell stop_distance=20: stop_distance: must lie in"),
        (["eps=nan"], "eps"),
    ]:
        with pytest.raises(InvalidInputError, match=message):
            es.Sweep.parse(specs)


def test_seeds_and_their_split():
    assert es.parse_seeds("0..4") == (0, 1, 2, 3, 4)
    assert es.parse_seeds("0,3,7") == (0, 3, 7)
    assert es.parse_seeds("0..2,9") == (0, 1, 2, 9)
    for bad, message in [("4..0", "backwards"), ("a", "expected integers"), ("1,1", "twice"), ("", "expected")]:
        with pytest.raises(InvalidInputError, match=message):
            es.parse_seeds(bad)
    assert es.split_seeds((0, 1, 2, 3, 4)) == ((0, 1), (2, 3, 4))     # the first half (rounded down) selects
    assert es.split_seeds((5, 6)) == ((5,), (6,))
    assert es.split_seeds((0, 1, 2), select=(2,)) == ((2,), (0, 1))
    assert es.split_seeds((0, 1, 2), report=(0,)) == ((1, 2), (0,))
    with pytest.raises(InvalidInputError, match="at least two seeds"):
        es.split_seeds((0,))
    with pytest.raises(InvalidInputError, match="overlap"):
        es.split_seeds((0, 1, 2), select=(0, 1), report=(1, 2))
    with pytest.raises(InvalidInputError, match="not among the seeds"):
        es.split_seeds((0, 1), select=(7,))
    with pytest.raises(InvalidInputError, match="at least one selection and one report seed"):
        es.split_seeds((0, 1), select=(0, 1))
    with pytest.raises(InvalidInputError, match="neither"):
        es.split_seeds((0, 1, 2), select=(0,), report=(1,))


def test_the_best_cell_is_chosen_on_the_selection_seeds_only():
    """Cell A wins on seed 0 (selection), cell B on seeds 1 and 2 (report): A is chosen — B would be if the
    report seeds fed the choice — and A's numbers are given on the report seeds."""
    n = lambda correct, fp: {"flights": 4, "correct": correct, "fp": fp, "fn": 4 - correct - fp}  # noqa: E731
    counts = [{0: n(4, 0), 1: n(1, 2), 2: n(2, 1)},     # A
              {0: n(3, 1), 1: n(4, 0), 2: n(4, 0)},     # B
              {0: n(4, 0), 1: n(4, 0), 2: n(4, 0)}]     # C: ties A on seed 0 (same FP): A, the first, wins
    out = es.summarize(["A", "B", "C"], counts, (0,), (1, 2))
    assert out["best"]["label"] == "A" and out["best"]["chosen_on_seeds"] == [0] and out["best"]["report_seeds"] == [1, 2]
    assert out["best"]["report"]["correct"] == {"mean": 1.5, "min": 1.0, "max": 2.0, "std": 0.5}
    assert out["cells"][1]["report"]["correct"]["mean"] == 4.0 > out["best"]["report"]["correct"]["mean"]
    # a tie on mean correct goes to the fewer false positives
    counts[0][0] = n(3, 1)
    counts[1][0] = n(3, 0)
    counts[2][0] = n(2, 0)
    assert es.summarize(["A", "B", "C"], counts, (0,), (1, 2))["best"]["label"] == "B"
    with pytest.raises(InvalidInputError, match="overlap"):
        es.summarize(["A"], counts[:1], (0, 1), (1, 2))


@needs_sim
def test_a_tiny_sweep_on_the_cli(tmp_path, capsys):
    out = tmp_path / "sweep.json"
    assert main(["eval", "flights", "--sweep", "stop_distance=1.0,2.0", "--seeds", "0,3", "--limit", "2", "--fps", "2",
                 "--size", "160x120", "--source", "oracle", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    res = json.loads(out.read_text())
    assert res["items"] == 2 * 2 * 2 and res["source"] == "oracle"
    assert res["select_seeds"] == [0] and res["report_seeds"] == [3] and res["best"]["chosen_on_seeds"] == [0]
    labels = [c["label"] for c in res["cells"]]
    assert labels == ["stop_distance=1", "stop_distance=2"]
    for label in labels:
        assert label in printed
    assert "select 0" in printed and "report 3" in printed and "Best cell (*)" in printed
    # the choice is the one the selection seed's numbers give, and its report is the report seed's numbers
    key = lambda c: (c["per_seed"]["0"]["correct"], -c["per_seed"]["0"]["fp"])  # noqa: E731
    best = max(range(2), key=lambda k: (key(res["cells"][k]), -k))
    assert res["best"]["index"] == best
    assert res["best"]["report"]["correct"]["mean"] == res["cells"][best]["per_seed"]["3"]["correct"]
    for c in res["cells"]:
        assert c["mode"] == "oracle-path" and c["per_seed"]["0"]["flights"] == 2
        assert c["per_seed"]["0"]["correct"] + c["per_seed"]["0"]["fp"] + c["per_seed"]["0"]["fn"] == 2
    assert len(res["verdicts"]) == 8 and {v["plan_seed"] for v in res["verdicts"]} == {0, 3}
    # the sweep's flights are eval flights' own: the same verdicts as a plain run of that configuration
    plain = ef.evaluate_flights(ef.flight_plan(limit=2, seed=3), modes=("oracle-path",), fps=2.0, width=160, height=120,
                                stop_distance=2.0)
    swept = [{k: v for k, v in d.items() if k not in ("cell", "plan_seed")} for d in res["verdicts"]
             if d["cell"] == 1 and d["plan_seed"] == 3]
    assert swept == plain["verdicts"]


def test_a_sweep_refuses_a_single_seed(capsys):
    assert main(["eval", "flights", "--sweep", "preset=path,center", "--limit", "1", "--source", "oracle"]) == 1
    assert "at least two seeds" in capsys.readouterr().err
    with pytest.raises(InvalidInputError, match="source"):
        es.plan_sweep(es.Sweep.parse(["preset=path"]), (0, 1), source="lidar")


# ------------------------------------------------------------------------------------------ eval detect

@pytest.fixture(scope="module")
def drone_set(tmp_path_factory) -> Path:
    from fastobstacle.io.samples import load_drone_frames
    from test_drones import write_set

    return write_set(load_drone_frames(), tmp_path_factory.mktemp("drones") / "set")


def _untimed_detect(results: dict) -> dict:
    from fastobstacle._report import to_json

    out = to_json(results)
    for r in out.values():
        for key in ("ms_median", "ms_mean", "stages_ms_median"):
            r.pop(key)
    return out


def test_eval_detect_is_the_same_serially_in_workers_and_on_ray(drone_set, ray_runner):
    from fastobstacle.detection.drones import INPUTS, build_finders
    from fastobstacle.eval.detect import evaluate_drone_set, evaluate_inputs
    from fastobstacle.io.drone_set import load_drone_set

    ds = load_drone_set(drone_set)
    direct = evaluate_inputs(ds, build_finders(INPUTS, conf=0.001, threads=2), ap_conf=0.001)
    seen: list[int] = []
    serial = evaluate_drone_set(drone_set, chunk_frames=4, on_frames=seen.append)
    assert seen == [4, 2]
    assert _untimed_detect(serial) == _untimed_detect(direct)      # the chunks change nothing in this process
    workers = evaluate_drone_set(drone_set, chunk_frames=2, runner=Runner(workers=2))
    assert _untimed_detect(workers) == _untimed_detect(direct)
    on_ray = evaluate_drone_set(drone_set, ("rgb", "s2d_filtered"), chunk_frames=3, runner=ray_runner)
    assert _untimed_detect(on_ray) == {k: v for k, v in _untimed_detect(direct).items() if k in ("rgb", "s2d_filtered")}
    assert all(r["frames"] == 6 and r["ms_median"] > 0 for r in workers.values())


def test_a_detect_chunk_reads_only_its_frames(drone_set):
    from fastobstacle.eval.detect import DetectChunk, DetectSpec, detect_chunk
    from fastobstacle.io.drone_set import frame_names

    names = frame_names(drone_set)
    assert len(names) == 6 and frame_names(drone_set, max_images=2) == names[:2]
    out = detect_chunk(DetectChunk(DetectSpec(str(drone_set), ("rgb",), threads=1), tuple(names[2:4])))
    assert [f["name"] for f in out] == names[2:4]
    assert set(out[0]["detections"]) == {"rgb"} and out[0]["detections"]["rgb"].image is None
    with pytest.raises(InvalidInputError, match="inputs"):
        from fastobstacle.eval.detect import evaluate_drone_set

        evaluate_drone_set(drone_set, ("lidar",))


def test_eval_detect_resumes_from_its_finished_chunks(drone_set, tmp_path, monkeypatch):
    import fastobstacle.eval.detect as ed

    whole = ed.evaluate_drone_set(drone_set, ("rgb",), chunk_frames=2)
    ran: list[tuple[str, ...]] = []
    real = ed.detect_chunk

    def counting(chunk):
        ran.append(chunk.names)
        return real(chunk)

    monkeypatch.setattr(ed, "detect_chunk", counting)

    def stop_after_one(n):
        raise KeyboardInterrupt   # the user's ^C after the first chunk

    with pytest.raises(KeyboardInterrupt):
        ed.evaluate_drone_set(drone_set, ("rgb",), chunk_frames=2, resume_dir=tmp_path / "r.items", on_frames=stop_after_one)
    assert len(ran) == 1
    ran.clear()
    resumed = ed.evaluate_drone_set(drone_set, ("rgb",), chunk_frames=2, resume_dir=tmp_path / "r.items")
    assert len(ran) == 2                                          # only the two chunks not kept
    assert _untimed_detect(resumed) == _untimed_detect(whole)
    ran.clear()
    ed.evaluate_drone_set(drone_set, ("rgb",), chunk_frames=2, resume_dir=tmp_path / "r.items")
    assert ran == []                                              # everything kept: nothing runs
    with pytest.raises(InvalidInputError, match="other arguments"):
        ed.evaluate_drone_set(drone_set, ("rgb", "inpaint"), chunk_frames=2, resume_dir=tmp_path / "r.items")


def test_a_sweep_resumes_from_the_flights_it_kept(tmp_path, monkeypatch):
    import fastobstacle.eval.flights as flights_mod

    grid = es.Sweep.parse(["stop_distance=1.0,2.0"])
    plan = es.plan_sweep(grid, (0, 3), source="oracle", limit=2, fps=2.0, width=160, height=120)
    whole = es.run_sweep(plan)
    ran: list = []
    real = flights_mod.run_flight

    def counting(spec):
        ran.append(spec.key)
        return real(spec)

    monkeypatch.setattr(es, "run_flight", counting)

    def stop_after(i, r, n=[0]):   # noqa: B006  (a counter across calls)
        n[0] += 1
        if n[0] == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        es.run_sweep(plan, resume_dir=tmp_path / "s.items", on_result=stop_after)
    assert len(ran) == 3
    ran.clear()
    resumed = es.run_sweep(plan, resume_dir=tmp_path / "s.items")
    assert len(ran) == 8 - 3                                   # only the flights not kept
    drop = lambda r: {k: v for k, v in r.items() if k != "timing_s"}  # noqa: E731
    assert json.loads(json.dumps(drop(resumed), default=str)) == json.loads(json.dumps(drop(whole), default=str))
    other = es.plan_sweep(grid, (0, 3), source="oracle", limit=2, fps=3.0, width=160, height=120)
    with pytest.raises(InvalidInputError, match="other arguments"):
        es.run_sweep(other, resume_dir=tmp_path / "s.items")
