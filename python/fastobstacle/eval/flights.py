"""The flight benchmark (``fastobstacle eval flights``): SPEC §8's field test, in the simulated world.

Flights come from :func:`fastobstacle.sim.make_flight` in SPEC §8's counts — 34 with static obstacles (here
24 ``static`` + 10 ``walls_windows``: walls, closed and open doors, windows with and without a pane), 54
``moving_hover`` and 24 ``moving_flying`` — seeded per category exactly as ``fastobstacle sim flights`` seeds
them. Each is rendered frame by frame along its trajectory (no UDP: this is offline) with the ground truth of
:func:`fastobstacle.sim.corridor` (an obstacle in the 0.6 × 0.4 m corridor within 1.5 m).

Every mode turns each frame into a raw decision; :func:`fastobstacle.obstacles.debounce.debounce_events` applies the
0.5 s rule; then one verdict per flight, as in the paper: *correct* only if every potential collision (every
run of ground-truth frames) was flagged — a detection event overlapping it, give or take ``tolerance_s`` —
and nothing was falsely flagged (a detection event overlapping no ground-truth run, with the same slack). A
flight with a missed collision is a false negative (FN), else one with a false event a false positive (FP).

Modes: ``model-<preset>`` = RGB → the shipped depth model → Algorithm 1 with that preset;
``model+motion-<preset>`` = that, or the motion-parallax cue (:mod:`fastobstacle.parallax`, fed the
trajectory's forward speed) — the flying default's perception (``fastobstacle.fly.fused_perception``);
``oracle-<preset>`` = the renderer's true depth → Algorithm 1 (what perfect depth would give: an upper bound
for the algorithm, not a result of the model).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fastobstacle._core import InvalidInputError
from fastobstacle._report import format_table
from fastobstacle._validate import check_int, check_number
from fastobstacle.obstacles.config import obstacle_config
from fastobstacle.obstacles.algorithm1 import ObstacleDetector
from fastobstacle.obstacles.parallax import MotionParallax, ParallaxConfig
from fastobstacle.obstacles.debounce import debounce_events

log = logging.getLogger(__name__)

#: SPEC §8's counts; its 34 static flights split into boxes/furniture and walls/doors/windows.
COUNTS = {"static": 24, "walls_windows": 10, "moving_hover": 54, "moving_flying": 24}
#: The paper's result (SPEC §8).
PAPER = {"flights": 112, "correct": 96, "fp": 1, "fn": 15}
DEFAULT_MODES = ("model-reference", "model-center", "model-path", "model+motion-path", "oracle-reference", "oracle-center",
                 "oracle-path")
SOURCES = ("model", "model+motion", "oracle")


@dataclass(frozen=True)
class FlightVerdict:
    category: str
    index: int
    seed: int
    mode: str
    frames: int
    potential_collision: bool
    verdict: str          # "correct", "fp" or "fn"
    missed_events: int
    false_events: int
    gt_events: int
    detected_events: int


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index pairs of the True runs."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.flatnonzero(np.diff(m.astype(np.int8)))
    return list(zip(d[::2], d[1::2]))


def verdict(times: np.ndarray, gt: np.ndarray, raw: np.ndarray, *, min_duration: float = 0.5,
            tolerance_s: float = 0.5) -> tuple[str, int, int, int, int]:
    """``(verdict, missed, false, gt_events, detected_events)`` of one flight (module docstring)."""
    times = np.asarray(times, float)
    det = debounce_events(times, raw, min_duration)
    dt = float(np.median(np.diff(times))) if times.size > 1 else 0.0
    spans = lambda runs: [(times[a], times[b - 1] + dt) for a, b in runs]   # noqa: E731
    g, d = spans(_runs(gt)), spans(_runs(det))
    overlaps = lambda s, others: any(s[0] - tolerance_s <= o[1] and o[0] <= s[1] + tolerance_s for o in others)  # noqa: E731
    missed = sum(not overlaps(s, d) for s in g)
    false = sum(not overlaps(s, g) for s in d)
    v = "fn" if missed else ("fp" if false else "correct")
    return v, missed, false, len(g), len(d)


def flight_plan(counts: dict[str, int] | None = None, *, seed: int = 0, limit: int | None = None) -> list[tuple[str, int, int]]:
    """``(category, index, flight_seed)`` for every flight, seeded as ``fastobstacle sim flights`` does. With
    ``limit``, the first ``limit`` flights taken round-robin over the categories (so every category shows)."""
    from fastobstacle.sim import CATEGORIES
    from fastobstacle.sim.datasets import split_rng

    counts = dict(COUNTS if counts is None else counts)
    for c, n in counts.items():
        if c not in CATEGORIES:
            raise InvalidInputError(f"counts: {c!r} is not one of {CATEGORIES}")
        check_int(n, f"counts[{c!r}]", min=0)
    per: dict[str, list[tuple[str, int, int]]] = {}
    for c, n in counts.items():
        rng = split_rng(seed, c)
        per[c] = [(c, i, int(rng.integers(2**31))) for i in range(n)]
    plan: list[tuple[str, int, int]] = []
    k = 0
    while any(k < len(v) for v in per.values()):
        plan.extend(v[k] for v in per.values() if k < len(v))
        k += 1
    if limit is not None:
        check_int(limit, "limit", min=1)
        plan = plan[:limit]
    return plan


def evaluate_flights(plan: list[tuple[str, int, int]], *, modes: tuple[str, ...] = DEFAULT_MODES, fps: float = 10.0,
                     width: int = 320, height: int = 240, corridor_distance: float = 1.5, stop_distance: float = 1.5,
                     threads: int = 2, progress: Callable[[int], object] | None = None) -> dict:
    """Runs every mode over every flight of ``plan``; returns per-flight verdicts, confusion tables and timings."""
    from fastobstacle import sim
    from fastobstacle.depth.model import DepthModel

    for m in modes:
        src, _, preset = m.partition("-")
        if src not in SOURCES:
            raise InvalidInputError(f"modes: {m!r} must start with 'model-', 'model+motion-' or 'oracle-'")
        obstacle_config(preset)   # names the preset if it is wrong
    check_number(fps, "fps", min=0, min_open=True)
    camera = sim.CameraConfig(width, height)
    model = DepthModel.default(threads=threads) if any(m.startswith("model") for m in modes) else None
    motion = any(m.startswith("model+motion-") for m in modes)
    # Algorithm 1 once per (depth source, preset): ``model-path`` and ``model+motion-path`` share the model's.
    def source_of(mode: str) -> tuple[str, str]:
        src, _, preset = mode.partition("-")
        return ("oracle" if src == "oracle" else "model", preset)

    dets = {key: ObstacleDetector(obstacle_config(key[1], stop_distance=stop_distance)) for key in {source_of(m) for m in modes}}
    verdicts: list[FlightVerdict] = []
    t_render = t_model = t_alg = t_motion = 0.0
    n_frames = 0
    t0 = time.perf_counter()
    for category, index, fseed in plan:
        flight = sim.make_flight(category, fseed, clearance=corridor_distance)
        parallax = MotionParallax(ParallaxConfig(stop_distance=stop_distance), camera=camera.pinhole()) if motion else None
        times, gt = [], []
        raw: dict[str, list[bool]] = {m: [] for m in modes}
        a = time.perf_counter()
        for t, frame, label in sim.fly(flight, camera, fps=fps, corridor_distance=corridor_distance):
            b = time.perf_counter()
            t_render += b - a
            times.append(t)
            gt.append(label.obstacle)
            depth_model = None
            if model is not None:
                d = model.predict(frame.rgb, color="rgb").depth
                depth_model = d if d.shape == (240, 320) else _resize(d)
            c = time.perf_counter()
            t_model += c - b
            moving = parallax.update(frame.rgb, speed_mps=_forward_speed(flight.trajectory, t), t=t).obstacle if parallax else False
            c2 = time.perf_counter()
            t_motion += c2 - c
            depth_true = np.where(np.isfinite(frame.depth), frame.depth, 60.0).astype(np.float32)
            if depth_true.shape != (240, 320):
                depth_true = _resize(depth_true)
            hits = {}
            for key, det in dets.items():
                depth = depth_true if key[0] == "oracle" else depth_model
                assert depth is not None, key   # model modes are only planned when a model is loaded
                hits[key] = det.detect(depth).obstacle
            for m in modes:
                raw[m].append(hits[source_of(m)] or (moving and m.startswith("model+motion-")))
            a = time.perf_counter()
            t_alg += a - c2
            n_frames += 1
        tt, gg = np.asarray(times), np.asarray(gt, bool)
        for m in modes:
            v, missed, false, ng, nd = verdict(tt, gg, np.asarray(raw[m], bool))
            verdicts.append(FlightVerdict(category, index, fseed, m, len(tt), bool(gg.any()), v, missed, false, ng, nd))
        if progress:
            progress(1)
    wall = time.perf_counter() - t0
    return {"flights": len(plan), "frames": n_frames, "fps": fps, "camera": [width, height],
            "corridor_distance_m": corridor_distance, "stop_distance_m": stop_distance, "modes": list(modes),
            "tables": {m: confusion([v for v in verdicts if v.mode == m]) for m in modes},
            "paper": PAPER,
            "timing_s": {"wall": round(wall, 1), "render_and_labels": round(t_render, 1), "depth_model": round(t_model, 1),
                         "algorithm1_all_modes": round(t_alg, 1), "motion_cue": round(t_motion, 1),
                         "per_frame_ms": round(1e3 * wall / max(n_frames, 1), 2)},
            "verdicts": [v.__dict__ for v in verdicts]}


def _forward_speed(trajectory, t: float, dt: float = 0.05) -> float:
    """The ego drone's speed along its heading at ``t`` (m/s), what its state's ``vgx`` would say."""
    (p0, _), (p1, _) = trajectory.pose(max(t - dt, 0.0)), trajectory.pose(t + dt)
    _, yaw = trajectory.pose(t)
    span = (t + dt) - max(t - dt, 0.0)
    v = (np.asarray(p1) - np.asarray(p0)) / span
    return float(v[0] * math.cos(yaw) + v[1] * math.sin(yaw))


def _resize(d: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.resize(d, (320, 240), interpolation=cv2.INTER_LINEAR)


def confusion(verdicts: list[FlightVerdict]) -> dict:
    """Per category and in total: flights, correct, FP, FN, and the flights with a potential collision."""
    out: dict[str, dict] = {}
    cats = sorted({v.category for v in verdicts})
    for c in cats + ["total"]:
        vs = [v for v in verdicts if c == "total" or v.category == c]
        out[c] = {"flights": len(vs), "correct": sum(v.verdict == "correct" for v in vs),
                  "fp": sum(v.verdict == "fp" for v in vs), "fn": sum(v.verdict == "fn" for v in vs),
                  "with_collision": sum(v.potential_collision for v in vs)}
    return out


def format_tables(result: dict) -> str:
    """The confusion tables beside the paper's, as text."""
    p = result["paper"]
    rows = [["paper (SPEC §8)", "total", p["flights"], p["correct"], p["fp"], p["fn"]]]
    for m, table in result["tables"].items():
        rows += [[m, c, row["flights"], row["correct"], row["fp"], row["fn"]] for c, row in table.items()]
    return format_table(["mode", "category", "flights", "correct", "FP", "FN"], rows, align="<<>>>>")
