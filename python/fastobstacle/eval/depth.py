"""``fastobstacle eval depth``: a depth model, and trivial baselines, on an RGB + depth set with SPEC §3's
metrics, printed beside the paper's Table 1."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
from tqdm import tqdm

from fastobstacle._report import format_table as format_table_, write_json as write_json_
from fastobstacle.depth.metrics import PAPER_TABLE1, DepthMetrics, constant_baseline, floor_prior_baseline

Predictor = Callable[[np.ndarray], np.ndarray]


def evaluate(samples: Iterable[tuple[np.ndarray, np.ndarray]], predictors: dict[str, Predictor], *,
             align: str = "none", min_depth: float = 0.1, max_depth: float = 10.0, total: int | None = None,
             progress: bool = True) -> dict[str, dict[str, float]]:
    """Runs each predictor on each ``(rgb, depth)`` sample and pools the metrics per predictor."""
    acc = {name: DepthMetrics(min_depth=min_depth, max_depth=max_depth, align=align) for name in predictors}
    for rgb, gt in tqdm(samples, total=total, desc="eval depth", unit="image", disable=not progress):
        for name, fn in predictors.items():
            acc[name].update(fn(rgb), gt)
    return {name: a.result() for name, a in acc.items()}


def baselines(median_depth: float, *, camera_height: float = 1.0, hfov_deg: float = 82.6, max_depth: float = 10.0) -> dict[str, Predictor]:
    """A constant depth (the set's median) and a flat floor seen from ``camera_height``."""
    return {
        f"constant {median_depth:.2f} m": lambda rgb: constant_baseline(rgb.shape[:2], median_depth),
        f"floor prior (h {camera_height:.1f} m)": lambda rgb: floor_prior_baseline(
            rgb.shape[:2], camera_height=camera_height, hfov_deg=hfov_deg, max_depth=max_depth),
    }


def format_table(results: dict[str, dict[str, float]], *, swapped_rel: bool = False, with_paper: bool = True) -> str:
    """A markdown table of our rows, then the paper's Table 1 (NYU-Depth v2) for comparison."""
    rel_key = "rel_swapped" if swapped_rel else "rel"
    header = ["method", "δ1 ↑", "δ2 ↑", "δ3 ↑", f"REL{' (swapped)' if swapped_rel else ''} ↓", "RMS ↓", "log10 ↓"]
    row = lambda name, m, rel: [name] + [f"{m[k]:.3f}" for k in ("delta1", "delta2", "delta3", rel, "rms", "log10")]  # noqa: E731
    rows = [row(name, m, rel_key) for name, m in results.items()]
    if with_paper:
        rows += [row(f"*{name}, NYU-Depth v2 (paper)*", m, "rel") for name, m in PAPER_TABLE1.items()]
    return format_table_(header, rows, markdown=True)


def write_json(path: Path, results: dict, **meta) -> None:
    """``{"results": results, **meta}`` as JSON (:func:`fastobstacle._report.write_json`)."""
    write_json_(path, {"results": results, **meta})
