"""The same work in one process, in two local worker processes and on a local 2-CPU Ray cluster.

Two jobs, each run three ways in this process's session, their results compared for equality and their wall
times printed with the speed-up over the single process:

- ``eval flights``: the first ``--flights`` flights of SPEC §8's plan (round-robin over the categories), in
  the flying default's mode ``model+motion-path``. The single process runs the depth model with onnxruntime on
  ``--threads`` threads (default 2, the command's default: both cores); each worker of the parallel runs uses 1.
- ``sim approach``: ``--views`` RGB + depth views down SPEC §8's flight paths (MuJoCo renders on one thread).

Ray is timed twice: *cold*, with the start of a local cluster added (measured once, before the first job), and
*warm*, the same work again on the running cluster (its workers up, models loaded): what each further item of
a long run costs. Usage::

    python benches/bench_parallel.py [--flights 8] [--views 400]
"""

from __future__ import annotations

import argparse
import hashlib
import shutil
import tempfile
import time
from pathlib import Path

from _harness import machine

from fastobstacle.parallel import Runner, ray_session


def folder_digest(folder: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        if p.is_file() and ".items" not in p.parts:
            h.update(str(p.relative_to(folder)).encode())
            h.update(p.read_bytes())
    return h.hexdigest()[:16]


def flights_job(n: int, threads: int):
    from fastobstacle.eval.flights import evaluate_flights, flight_plan

    plan = flight_plan(seed=0, limit=n)

    def run(runner: Runner):
        res = evaluate_flights(plan, modes=("model+motion-path",), threads=threads if runner.kind == "serial" else 1,
                               runner=runner)
        return [(v["category"], v["index"], v["verdict"]) for v in res["verdicts"]]

    return run, f"eval flights: {n} flights, model+motion-path", "flight", n


def approach_job(n: int, scratch: Path):
    from fastobstacle.sim import write_approach_set

    def run(runner: Runner):
        out = scratch / f"approach-{runner.kind}"
        shutil.rmtree(out, ignore_errors=True)
        write_approach_set(out, count=n, seed=0, runner=runner)
        return folder_digest(out)

    return run, f"sim approach: {n} views", "view", n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--flights", type=int, default=8, help="flights of eval flights (default: %(default)s)")
    ap.add_argument("--views", type=int, default=400, help="views of sim approach (default: %(default)s)")
    ap.add_argument("--threads", type=int, default=2, help="onnxruntime threads of the single process (default: %(default)s)")
    args = ap.parse_args()
    print(machine())
    ray_runner = Runner(workers=2, ray="local")
    t0 = time.perf_counter()
    with ray_session(ray_runner):
        pass
    started = time.perf_counter() - t0   # what starting a local cluster costs, added to the cold row
    with tempfile.TemporaryDirectory() as tmp:
        jobs = [flights_job(args.flights, args.threads), approach_job(args.views, Path(tmp))]
        for run, title, unit, count in jobs:
            print(f"\n{title}")
            rows = []
            for name, runner in [("one process", Runner()), ("--workers 2", Runner(workers=2))]:
                t0 = time.perf_counter()
                result = run(runner)
                rows.append((name, time.perf_counter() - t0, result))
            with ray_session(ray_runner):   # started outside the timing: the cold row adds the start measured above
                t0 = time.perf_counter()
                result = run(ray_runner)
                rows.append(("--ray, cold (local, 2 CPUs)", time.perf_counter() - t0 + started, result))
                t0 = time.perf_counter()
                result = run(ray_runner)
                rows.append(("--ray, warm (cluster up)", time.perf_counter() - t0, result))
            base = rows[0][1]
            for name, wall, result in rows:
                same = "same result" if result == rows[0][2] else "DIFFERENT RESULT"
                print(f"  {name:28s} {wall:7.1f} s  {1e3 * wall / count:8.0f} ms/{unit}  {base / wall:4.2f}x  {same}")


if __name__ == "__main__":
    main()
