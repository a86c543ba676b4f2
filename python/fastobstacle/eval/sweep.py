"""Sweeps of the flight benchmark (``fastobstacle eval flights --sweep``): a grid of configurations × seed
streams, every (cell, seed, flight) one item of :func:`fastobstacle.parallel.run_items`, all submitted at once.

A *cell* is one value of each swept field (:class:`Sweep`): ``preset``, ``stop_distance``, ``corridor`` (the
ground truth's corridor distance and the flights' clearance, m) or a numeric Algorithm 1 field
(:data:`fastobstacle.eval.flights.OVERRIDABLE`, set on top of the preset). A *seed* is a flight plan's seed
(:func:`fastobstacle.eval.flights.flight_plan`): each seed is its own set of flights. Each cell runs one mode,
``SOURCE-PRESET`` (``source`` fixed for the sweep).

The best cell is never chosen on the seeds it is reported on: the seeds are split into *selection* seeds and
*report* seeds (:func:`split_seeds`; by default the first half of the list, at least one each), the best cell
is the one with the highest mean number of correct flights on the selection seeds (ties: the fewer false
positives, then the first in the grid), and its numbers are given on the report seeds.
"""

from __future__ import annotations

import itertools
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fastobstacle._core import InvalidInputError
from fastobstacle._report import format_table
from fastobstacle._validate import check_int, check_number
from fastobstacle.eval.flights import (COUNTS, OVERRIDABLE, RULES, SOURCES, FlightSpec, confusion, default_threads, flight_config,
                                       flight_plan, run_flight)
from fastobstacle.obstacles.config import PRESETS
from fastobstacle.parallel import Checkpoint, Runner, run_resumable

#: The depth source of a sweep's mode unless told otherwise (the flying default's perception, model+motion-path).
DEFAULT_SOURCE = "model+motion"
#: The value of a field the grid does not sweep.
DEFAULTS: dict[str, Any] = {"preset": "path", "stop_distance": 1.5, "corridor": 1.5}
#: Every field a grid may sweep.
FIELDS = ("preset", "stop_distance", "corridor") + OVERRIDABLE
_INTEGER_FIELDS = ("min_samples",)
#: The numbers per seed a sweep reports (of the confusion table's total).
COUNTED = ("correct", "fp", "fn")


@dataclass(frozen=True)
class Sweep:
    """A grid: ``(field, values)`` pairs, swept as their product (first field slowest)."""

    fields: tuple[tuple[str, tuple[Any, ...]], ...]

    def __post_init__(self) -> None:
        if not self.fields:
            raise InvalidInputError("sweep: an empty grid; give at least one FIELD=V1,V2,...")
        seen = set()
        for name, values in self.fields:
            if name not in FIELDS:
                raise InvalidInputError(f"sweep: unknown field {name!r}; fields: {', '.join(FIELDS)}")
            if name in seen:
                raise InvalidInputError(f"sweep: {name} is given twice; list its values once, comma-separated")
            seen.add(name)
            if not values:
                raise InvalidInputError(f"sweep: {name} has no values")
            if len(set(values)) != len(values):
                raise InvalidInputError(f"sweep: {name} lists a value twice: {list(values)}")
            for v in values:
                _check_value(name, v)
        for cell in self.cells():   # every combination must be a valid configuration
            try:
                flight_config(cell["preset"], stop_distance=cell["stop_distance"], overrides=_overrides(cell))
            except (InvalidInputError, TypeError) as exc:
                raise InvalidInputError(f"sweep: cell {label(cell, self)}: {exc}") from None

    @classmethod
    def parse(cls, specs: Sequence[str]) -> Sweep:
        """``["preset=path,center", "stop_distance=1.0,1.5"]`` → the grid; values are checked."""
        fields = []
        for spec in specs:
            name, sep, text = str(spec).partition("=")
            name = name.strip()
            if name == "corridor_distance":
                name = "corridor"
            if not sep or not name or not text.strip():
                raise InvalidInputError(f"sweep: expected FIELD=V1,V2,..., got {spec!r}")
            if name not in FIELDS:
                raise InvalidInputError(f"sweep: unknown field {name!r}; fields: {', '.join(FIELDS)}")
            parts = [p.strip() for p in text.split(",")]
            if any(not p for p in parts):
                raise InvalidInputError(f"sweep: {name}: an empty value in {text!r}")
            fields.append((name, tuple(_convert(name, p) for p in parts)))
        return cls(tuple(fields))

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.fields)

    def cells(self) -> list[dict[str, Any]]:
        """Every combination, each a full ``{field: value}`` (unswept fields at :data:`DEFAULTS`)."""
        names = self.names
        return [{**DEFAULTS, **dict(zip(names, combo))} for combo in itertools.product(*(v for _, v in self.fields))]


def _convert(name: str, text: str) -> Any:
    if name == "preset":
        return text
    try:
        return int(text) if name in _INTEGER_FIELDS else float(text)
    except ValueError:
        kind = "an integer" if name in _INTEGER_FIELDS else "a number"
        raise InvalidInputError(f"sweep: {name}: expected {kind}, got {text!r}") from None


def _check_value(name: str, v: Any) -> None:
    if name == "preset":
        if v not in PRESETS:
            raise InvalidInputError(f"sweep: preset: expected one of {', '.join(PRESETS)}, got {v!r}")
    elif name in _INTEGER_FIELDS:
        check_int(v, f"sweep: {name}", min=1)
    elif name in ("stop_distance", "corridor"):
        check_number(v, f"sweep: {name}", min=0.0, min_open=True)
    else:
        check_number(v, f"sweep: {name}")


def _overrides(cell: dict[str, Any]) -> tuple[tuple[str, Any], ...]:
    return tuple(sorted((k, v) for k, v in cell.items() if k in OVERRIDABLE))


def label(cell: dict[str, Any], grid: Sweep) -> str:
    """``preset=path stop_distance=1.5``: the swept fields of a cell."""
    return " ".join(f"{n}={cell[n]:g}" if isinstance(cell[n], float) else f"{n}={cell[n]}" for n in grid.names)


# ------------------------------------------------------------------------------------------------------- seeds

_RANGE = re.compile(r"^(-?\d+)\.\.(-?\d+)$")


def parse_seeds(text: str) -> tuple[int, ...]:
    """``"0..4"`` → (0, 1, 2, 3, 4) (both ends included); ``"0,3,7"`` → (0, 3, 7); the forms mix (``0..2,9``)."""
    seeds: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        m = _RANGE.match(part)
        if m:
            lo, hi = int(m.group(1)), int(m.group(2))
            if lo > hi:
                raise InvalidInputError(f"seeds: {part!r} runs backwards; write {hi}..{lo}")
            seeds.extend(range(lo, hi + 1))
        elif re.fullmatch(r"-?\d+", part):
            seeds.append(int(part))
        else:
            raise InvalidInputError(f"seeds: expected integers and ranges like 0..4 or 0,3,7, got {text!r}")
    if len(set(seeds)) != len(seeds):
        raise InvalidInputError(f"seeds: a seed is listed twice in {text!r}")
    return tuple(seeds)


def split_seeds(seeds: Sequence[int], *, select: Sequence[int] | None = None,
                report: Sequence[int] | None = None) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """``(selection seeds, report seeds)``: disjoint, neither empty, together ``seeds``. Default: the first half
    of ``seeds`` (at least one) selects, the rest report; given one, the other is the rest."""
    seeds = tuple(int(s) for s in seeds)
    if len(set(seeds)) != len(seeds):
        raise InvalidInputError(f"seeds: a seed is listed twice in {list(seeds)}")
    if len(seeds) < 2:
        raise InvalidInputError(f"seeds: a sweep needs at least two seeds, to choose the best cell on some and report "
                                f"it on others; got {list(seeds)} (e.g. --seeds 0..3)")
    for name, given in (("select_seeds", select), ("report_seeds", report)):
        if given is not None:
            if not given:
                raise InvalidInputError(f"{name}: empty")
            outside = [s for s in given if s not in seeds]
            if outside:
                raise InvalidInputError(f"{name}: {outside} are not among the seeds {list(seeds)}")
    if select is not None and report is not None:
        both = sorted(set(select) & set(report))
        if both:
            raise InvalidInputError(f"select_seeds and report_seeds overlap: {both}; the best cell must not be chosen "
                                    f"on the seeds it is reported on")
        unused = [s for s in seeds if s not in select and s not in report]
        if unused:
            raise InvalidInputError(f"seeds: {unused} are neither selection nor report seeds")
        sel, rep = tuple(select), tuple(report)
    elif select is not None:
        sel = tuple(select)
        rep = tuple(s for s in seeds if s not in sel)
    elif report is not None:
        rep = tuple(report)
        sel = tuple(s for s in seeds if s not in rep)
    else:
        k = max(1, len(seeds) // 2)
        sel, rep = seeds[:k], seeds[k:]
    if not sel or not rep:
        raise InvalidInputError(f"seeds: need at least one selection and one report seed, got {list(sel)} and {list(rep)}")
    return sel, rep


# ----------------------------------------------------------------------------------------------------- running

@dataclass(frozen=True)
class SweepPlan:
    """What :func:`run_sweep` runs: the grid, the seeds (split), each seed's flights and the flight settings."""

    grid: Sweep
    seeds: tuple[int, ...]
    select_seeds: tuple[int, ...]
    report_seeds: tuple[int, ...]
    source: str
    plans: dict[int, list[tuple[str, int, int]]]
    fps: float
    width: int
    height: int
    threads: int | None
    #: ``"causal"`` (as in flight) or ``"offline"``: :func:`~fastobstacle.eval.flights.evaluate_flights`'s rule.
    rule: str = "causal"

    @property
    def n_items(self) -> int:
        return len(self.grid.cells()) * sum(len(p) for p in self.plans.values())


def plan_sweep(grid: Sweep, seeds: Sequence[int], *, source: str = DEFAULT_SOURCE, counts: dict[str, int] | None = None,
               limit: int | None = None, fps: float = 10.0, width: int = 320, height: int = 240,
               threads: int | None = None, select_seeds: Sequence[int] | None = None,
               report_seeds: Sequence[int] | None = None, rule: str = "causal") -> SweepPlan:
    """Checks everything and lays the sweep out; nothing runs yet. ``counts``, ``limit``: each seed's flight plan
    (:func:`~fastobstacle.eval.flights.flight_plan`); ``threads``: onnxruntime threads per process (default
    :func:`~fastobstacle.eval.flights.default_threads` of the runner)."""
    if source not in SOURCES:
        raise InvalidInputError(f"source: expected one of {', '.join(SOURCES)}, got {source!r}")
    check_number(fps, "fps", min=0, min_open=True)
    if threads is not None:
        check_int(threads, "threads", min=1)
    sel, rep = split_seeds(seeds, select=select_seeds, report=report_seeds)
    seeds = tuple(int(s) for s in seeds)
    plans = {s: flight_plan(dict(COUNTS if counts is None else counts), seed=s, limit=limit) for s in seeds}
    if not any(plans.values()):
        raise InvalidInputError("sweep: the flight plan is empty (counts all 0)")
    if rule not in RULES:
        raise InvalidInputError(f"rule: expected one of {RULES}, got {rule!r}")
    return SweepPlan(grid, seeds, sel, rep, source, plans, fps, width, height, threads, rule)


def run_sweep(plan: SweepPlan, *, runner: Runner | None = None,
              on_result: Callable[[int, dict], object] | None = None, resume_dir: str | Path | None = None) -> dict:
    """Runs every (cell, seed, flight) of ``plan`` as one item on ``runner``, all at once; returns per cell the
    correct / FP / FN counts per seed, their mean, min, max and std on the selection and on the report seeds,
    the best cell (:func:`summarize`) and every verdict. Everything but ``timing_s`` is the same whatever the
    runner. ``on_result(index, flight_result)`` runs here as each flight finishes. ``resume_dir``: each finished
    flight is kept there (:func:`fastobstacle.parallel.run_resumable`; the CLI keeps it beside the JSON as
    ``REPORT.items/``), so a sweep started again with the same plan runs only the flights not yet there."""
    threads = plan.threads if plan.threads is not None else default_threads(runner)
    cells = plan.grid.cells()
    specs, where = [], []
    for k, cell in enumerate(cells):
        mode = f"{plan.source}-{cell['preset']}"
        for seed in plan.seeds:
            for c, i, s in plan.plans[seed]:
                specs.append(FlightSpec(c, i, s, (mode,), plan.fps, plan.width, plan.height, float(cell["corridor"]),
                                        float(cell["stop_distance"]), threads, _overrides(cell), plan.rule))
                where.append((k, seed))
    t0 = time.perf_counter()
    ckpt = None
    if resume_dir is not None:
        ckpt = Checkpoint(resume_dir, {"cells": cells, "seeds": list(plan.seeds), "plans": {str(k): v for k, v in plan.plans.items()},
                                       "source": plan.source, "fps": plan.fps, "camera": [plan.width, plan.height],
                                       "rule": plan.rule})
    results = run_resumable(run_flight, specs, ckpt, runner=runner, on_result=on_result)
    wall = time.perf_counter() - t0
    verdicts: dict[tuple[int, int], list] = {(k, s): [] for k in range(len(cells)) for s in plan.seeds}
    for (k, seed), r in zip(where, results):
        verdicts[(k, seed)].extend(r["verdicts"])
    counts = [{seed: {key: confusion(verdicts[(k, seed)])["total"][key] for key in ("flights",) + COUNTED}
               for seed in plan.seeds} for k in range(len(cells))]
    out = summarize([label(c, plan.grid) for c in cells], counts, plan.select_seeds, plan.report_seeds)
    for entry, cell in zip(out["cells"], cells):
        entry["cell"] = cell
        entry["mode"] = f"{plan.source}-{cell['preset']}"
    out["best"]["cell"] = cells[out["best"]["index"]]
    return {"source": plan.source, "fields": {n: list(v) for n, v in plan.grid.fields}, "seeds": list(plan.seeds),
            "flights_per_seed": {str(s): len(p) for s, p in plan.plans.items()}, "fps": plan.fps,
            "camera": [plan.width, plan.height], "rule": plan.rule, **out, "items": len(specs),
            "timing_s": {"wall": round(wall, 1), "threads_per_process": threads},
            "verdicts": [{"cell": k, "plan_seed": seed, **v.__dict__}
                         for k in range(len(cells)) for seed in plan.seeds for v in verdicts[(k, seed)]]}


def _stats(values: Sequence[float]) -> dict[str, float]:
    a = np.asarray(values, float)
    return {"mean": float(a.mean()), "min": float(a.min()), "max": float(a.max()), "std": float(a.std())}


def summarize(labels: Sequence[str], counts: Sequence[dict[int, dict[str, int]]], select_seeds: Sequence[int],
              report_seeds: Sequence[int]) -> dict:
    """Per cell (``counts[k][seed] = {"correct": .., "fp": .., "fn": .., "flights": ..}``) the statistics over
    the selection seeds and over the report seeds; the best cell by mean correct on the *selection* seeds only
    (ties: lower mean FP, then the first), with its numbers on the *report* seeds."""
    if not labels:
        raise InvalidInputError("sweep: no cells")
    if set(select_seeds) & set(report_seeds):
        raise InvalidInputError(f"select_seeds and report_seeds overlap: {sorted(set(select_seeds) & set(report_seeds))}")
    cells = []
    for name, per_seed in zip(labels, counts):
        entry: dict[str, Any] = {"label": name, "per_seed": {str(s): dict(per_seed[s]) for s in per_seed}}
        for part, seeds in (("select", select_seeds), ("report", report_seeds)):
            entry[part] = {key: _stats([per_seed[s][key] for s in seeds]) for key in COUNTED}
        cells.append(entry)
    best = max(range(len(cells)), key=lambda k: (cells[k]["select"]["correct"]["mean"], -cells[k]["select"]["fp"]["mean"], -k))
    return {"select_seeds": list(select_seeds), "report_seeds": list(report_seeds), "cells": cells,
            "best": {"index": best, "label": cells[best]["label"], "chosen_on_seeds": list(select_seeds),
                     "rule": "highest mean correct on the selection seeds; ties: lower mean FP, then the first cell",
                     "report_seeds": list(report_seeds), "report": cells[best]["report"]}}


def _ms(s: dict[str, float]) -> str:
    return f"{s['mean']:.2f} ({s['min']:g}–{s['max']:g})"


def format_sweep(result: dict) -> str:
    """The table (per cell: correct / FP / FN as mean (min–max) over the selection and over the report seeds,
    the best cell starred) and a line naming the best cell, the seeds it was chosen on and its report numbers."""
    sel, rep = result["select_seeds"], result["report_seeds"]
    seeds = lambda xs: ",".join(str(s) for s in xs)  # noqa: E731
    header = ["cell", f"correct [select {seeds(sel)}]", "FP [select]", "FN [select]",
              f"correct [report {seeds(rep)}]", "FP [report]", "FN [report]"]
    best = result["best"]["index"]
    rows = [[("* " if k == best else "  ") + c["label"], *(_ms(c["select"][key]) for key in COUNTED),
             *(_ms(c["report"][key]) for key in COUNTED)] for k, c in enumerate(result["cells"])]
    b = result["best"]["report"]
    n = sorted(set(result.get("flights_per_seed", {}).values()))
    per = f" of {n[0]} flights per seed" if len(n) == 1 else ""
    footer = (f"mode {result['source']}-PRESET; mean (min–max) over seeds. Best cell (*), chosen on the selection seeds "
              f"{seeds(sel)} by mean correct (ties: fewer FP): {result['best']['label']}; on the report seeds "
              f"{seeds(rep)}: correct {_ms(b['correct'])}, FP {_ms(b['fp'])}, FN {_ms(b['fn'])}{per}.")
    return format_table(header, rows, align="<" + ">" * 6, footer=footer)


__all__ = ["DEFAULTS", "DEFAULT_SOURCE", "FIELDS", "Sweep", "SweepPlan", "format_sweep", "label", "parse_seeds",
           "plan_sweep", "run_sweep", "split_seeds", "summarize"]
