"""Depth-estimation metrics of the DenseDepth protocol (SPEC §3), alignment for relative models, and two
trivial baselines that give the numbers a floor.

Metrics over the valid pixels (ground truth finite and in ``[min_depth, max_depth]``), pooled over all
pixels of all images as the DenseDepth evaluation does:

- δk: share of pixels with ``max(p/g, g/p) < 1.25^k``, k = 1, 2, 3
- REL: ``mean(|p − g| / g)``; the reference code's swapped variant ``mean(|p − g| / p)`` is ``rel_swapped``
- RMS: ``sqrt(mean((p − g)²))``, in the depth's units
- log10: ``mean(|log10 p − log10 g|)``
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from fastobstacle._core import InvalidInputError

Align = Literal["none", "median", "scale_shift", "scale_shift_inverse"]
ALIGNS = ("none", "median", "scale_shift", "scale_shift_inverse")

#: Table 1 of Hachaj (2022) on NYU-Depth v2, for printing beside ours.
PAPER_TABLE1 = {
    "Hachaj 2022 (6.3M)": dict(delta1=0.819, delta2=0.965, delta3=0.992, rel=0.139, rms=0.587, log10=0.059),
    "DenseDepth (42.8M)": dict(delta1=0.846, delta2=0.974, delta3=0.994, rel=0.123, rms=0.465, log10=0.053),
    "FastDepth (3.9M)": dict(delta1=0.775, delta2=0.911, delta3=0.972, rel=0.211, rms=0.599, log10=0.079),
}
METRIC_NAMES = ("delta1", "delta2", "delta3", "rel", "rel_swapped", "rms", "log10")


def align_prediction(pred: np.ndarray, gt: np.ndarray, valid: np.ndarray, how: str) -> np.ndarray:
    """``pred`` brought to ``gt``'s scale on the valid pixels: ``"median"`` scales by the median ratio,
    ``"scale_shift"`` fits ``a·p + b`` by least squares in depth, ``"scale_shift_inverse"`` fits in inverse
    depth (the MiDaS practice for disparity-like models) and inverts back."""
    if how == "none":
        return pred
    p, g = pred[valid].astype(np.float64), gt[valid].astype(np.float64)
    if p.size == 0:
        return pred
    if how == "median":
        return pred * (np.median(g) / max(np.median(p), 1e-12))
    if how == "scale_shift":
        a, b = np.linalg.lstsq(np.column_stack([p, np.ones_like(p)]), g, rcond=None)[0]
        return a * pred + b
    if how == "scale_shift_inverse":
        ip = 1.0 / np.maximum(p, 1e-12)
        a, b = np.linalg.lstsq(np.column_stack([ip, np.ones_like(ip)]), 1.0 / g, rcond=None)[0]
        inv = a / np.maximum(pred, 1e-12) + b
        return 1.0 / np.maximum(inv, 1e-6)
    raise InvalidInputError(f"align: expected one of {', '.join(ALIGNS)}, got {how!r}")


def _pair(pred: np.ndarray, gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both maps as float64, 2-D, ``pred`` resized to ``gt``'s shape (bilinear) if they differ."""
    pred = np.asarray(pred, np.float64)
    gt = np.asarray(gt, np.float64)
    if pred.ndim != 2 or gt.ndim != 2:
        raise InvalidInputError(f"pred/gt: expected 2-D depth maps, got shapes {pred.shape} and {gt.shape}")
    if pred.shape != gt.shape:
        import cv2

        pred = cv2.resize(pred, (gt.shape[1], gt.shape[0]), interpolation=cv2.INTER_LINEAR)
    return pred, gt


@dataclass
class DepthMetrics:
    """Accumulates pixel sums over images; :meth:`result` gives the pooled metrics."""

    min_depth: float = 1e-3
    max_depth: float = math.inf
    align: str = "none"
    #: Clamp predictions to [min_depth, max_depth] before scoring (the DenseDepth evaluation clips too).
    clip: bool = True
    _n: int = 0
    _sums: dict[str, float] = field(default_factory=lambda: dict.fromkeys(("d1", "d2", "d3", "rel", "rels", "sq", "log10"), 0.0))

    def __post_init__(self) -> None:
        if self.align not in ALIGNS:
            raise InvalidInputError(f"align: expected one of {', '.join(ALIGNS)}, got {self.align!r}")
        if not (self.min_depth > 0 and self.max_depth > self.min_depth):
            raise InvalidInputError(f"min_depth/max_depth: need 0 < min_depth < max_depth, got {self.min_depth}, {self.max_depth}")

    def update(self, pred: np.ndarray, gt: np.ndarray, mask: np.ndarray | None = None) -> None:
        """Adds one image. ``pred`` is resized to ``gt``'s shape if they differ (bilinear)."""
        pred, gt = _pair(pred, gt)
        valid = np.isfinite(gt) & (gt >= self.min_depth) & (gt <= self.max_depth) & np.isfinite(pred)
        if mask is not None:
            valid &= np.asarray(mask, bool)
        pred = align_prediction(pred, gt, valid, self.align)
        p, g = pred[valid], gt[valid]
        if self.clip:
            p = np.clip(p, self.min_depth, self.max_depth)
        else:
            p = np.maximum(p, 1e-12)
        ratio = np.maximum(p / g, g / p)
        s = self._sums
        s["d1"] += float((ratio < 1.25).sum())
        s["d2"] += float((ratio < 1.25**2).sum())
        s["d3"] += float((ratio < 1.25**3).sum())
        s["rel"] += float((np.abs(p - g) / g).sum())
        s["rels"] += float((np.abs(p - g) / p).sum())
        s["sq"] += float(((p - g) ** 2).sum())
        s["log10"] += float(np.abs(np.log10(p) - np.log10(g)).sum())
        self._n += int(valid.sum())

    @property
    def pixels(self) -> int:
        return self._n

    def result(self) -> dict[str, float]:
        if self._n == 0:
            raise InvalidInputError("no valid ground-truth pixels were scored")
        n, s = self._n, self._sums
        return {"delta1": s["d1"] / n, "delta2": s["d2"] / n, "delta3": s["d3"] / n, "rel": s["rel"] / n,
                "rel_swapped": s["rels"] / n, "rms": math.sqrt(s["sq"] / n), "log10": s["log10"] / n, "pixels": n}


def depth_metrics(pred: np.ndarray, gt: np.ndarray, **kwargs) -> dict[str, float]:
    """The metrics of one image (see :class:`DepthMetrics` for the keyword arguments)."""
    m = DepthMetrics(**kwargs)
    m.update(pred, gt)
    return m.result()


def _average_ranks(x: np.ndarray) -> np.ndarray:
    """Ranks 1..n of ``x``, ties given their average rank (as Spearman's coefficient needs)."""
    order = np.argsort(x, kind="stable")
    sx = x[order]
    # runs of equal values: each gets the mean of the ranks it spans
    starts = np.flatnonzero(np.r_[True, sx[1:] != sx[:-1]])
    ends = np.r_[starts[1:], sx.size]
    mean_rank = (starts + ends + 1) / 2.0          # ranks are 1-based: (start+1 + end) / 2
    ranks = np.empty(x.size, np.float64)
    ranks[order] = np.repeat(mean_rank, ends - starts)
    return ranks


def spearman(pred: np.ndarray, gt: np.ndarray, valid: np.ndarray | None = None) -> float:
    """Spearman's rank correlation of ``pred`` and ``gt`` over the ``valid`` pixels (default: both finite):
    how well a depth map *orders* the scene, whatever its scale or any monotone distortion — the fair measure
    for a relative model, and a hard one for a metric model that only gets the mean right. ``pred`` is resized
    to ``gt``'s shape (bilinear) if they differ. NaN when fewer than 2 pixels, or either side is constant."""
    pred, gt = _pair(pred, gt)
    ok = np.isfinite(pred) & np.isfinite(gt)
    if valid is not None:
        ok &= np.asarray(valid, bool)
    p, g = pred[ok], gt[ok]
    if p.size < 2:
        return float("nan")
    rp, rg = _average_ranks(p), _average_ranks(g)
    rp -= rp.mean()
    rg -= rg.mean()
    den = math.sqrt(float((rp * rp).sum()) * float((rg * rg).sum()))
    return float((rp * rg).sum() / den) if den > 0 else float("nan")


def constant_baseline(shape: tuple[int, int], depth: float) -> np.ndarray:
    """Every pixel at the same depth (use the training set's median)."""
    return np.full(shape, float(depth), np.float32)


def floor_prior_baseline(shape: tuple[int, int], *, hfov_deg: float = 82.6, camera_height: float = 1.0,
                         max_depth: float = 10.0, pitch_deg: float = 0.0) -> np.ndarray:
    """Z-depth of a flat floor ``camera_height`` below a level (or pitched) pinhole camera; rows at or
    above the horizon, and the floor beyond ``max_depth``, get ``max_depth``."""
    rows, cols = shape
    f = (cols / 2) / math.tan(math.radians(hfov_deg) / 2)
    v = (np.arange(rows) + 0.5 - rows / 2) / f  # ray's y per unit z (y down)
    t = math.radians(pitch_deg)
    # Ray (0, v, 1) in camera frame; world "down" component after pitching the camera down by t.
    down = v * math.cos(t) + math.sin(t)
    forward = math.cos(t) - v * math.sin(t)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(down > 1e-9, camera_height / down, np.inf)  # ray parameter = camera z-depth
        z = np.where(forward > 0, z, np.inf)
    z = np.minimum(z, max_depth)
    return np.repeat(z[:, None], cols, axis=1).astype(np.float32)
