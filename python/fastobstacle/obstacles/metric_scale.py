"""Relative depth made metric by the drone's own motion.

Relative models (MiDaS, Depth Anything: ``output="relative_inverse"``) give depth only up to an unknown scale
and shift in *inverse* depth, different in every frame. The motion-parallax cue
(:class:`~fastobstacle.obstacles.parallax.MotionParallax`) measures a few hundred points in metres while the
drone flies. :class:`MotionScaledDepth` fits, per frame, the map

    1 / z  =  a · (1 / r)  +  b          (r: the relative depth, larger = farther; a > 0)

to those points by least squares in inverse depth, drops the points more than ``outlier_mad`` median absolute
deviations off and fits again (up to three rounds), refuses a fit whose residual says the points disagree (a
doorway passing by, bad tracks), then smooths ``(a, b)`` over time with an exponential filter of time constant
``smoothing_s``. While hovering the cue measures nothing and the last fit is kept for ``hold_s`` seconds; after
that, and before the first fit, there is no metric depth (``None``), so the metric presets and the stop distance
never act on a guess. A map that is not affine in inverse depth is followed only approximately (the test states
how well for a power law).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fastobstacle._validate import check_int, check_number
from fastobstacle.errors import InvalidInputError


@dataclass(frozen=True)
class ScaleConfig:
    """Parameters of :class:`MotionScaledDepth`."""

    #: Metric points a frame needs for a fit of its own.
    min_points: int = 12
    #: Seconds: time constant of the smoothing of the fit (0: each frame's fit alone).
    smoothing_s: float = 0.5
    #: Seconds a fit is used without a new one (hovering); then the depth is no longer metric.
    hold_s: float = 3.0
    #: Points farther than this (m) are not used: the cue's far depths are its least precise.
    max_point_depth_m: float = 8.0
    #: Output depth is clipped to [near_m, far_m].
    near_m: float = 0.1
    far_m: float = 30.0
    #: Refit without points whose inverse-depth residual exceeds this many MADs.
    outlier_mad: float = 3.0
    #: A frame's fit whose RMS residual exceeds this share of the points' median inverse depth is not used (the
    #: points disagree: bad tracks, a doorway passing by); the last fit is kept.
    max_residual: float = 0.15

    def __post_init__(self) -> None:
        check_int(self.min_points, "min_points", min=3)
        check_number(self.smoothing_s, "smoothing_s", min=0.0)
        check_number(self.hold_s, "hold_s", min=0.0, min_open=True)
        check_number(self.max_point_depth_m, "max_point_depth_m", min=0.0, min_open=True)
        check_number(self.near_m, "near_m", min=0.0, min_open=True)
        check_number(self.far_m, "far_m", min=self.near_m, min_open=True)
        check_number(self.outlier_mad, "outlier_mad", min=0.0, min_open=True)
        check_number(self.max_residual, "max_residual", min=0.0, min_open=True)


@dataclass(frozen=True)
class ScaleFit:
    """The map in use: ``1/z = a/r + b``; ``points`` used by the latest frame's own fit, its RMS residual in
    inverse depth (1/m), and ``t`` the time of the latest fit."""

    a: float
    b: float
    points: int
    residual: float
    t: float


def fit_inverse_affine(inv_relative: np.ndarray, inv_metric: np.ndarray, *,
                       outlier_mad: float = 3.0) -> tuple[float, float, int, float] | None:
    """Least-squares ``inv_metric ≈ a · inv_relative + b`` with up to three rounds of outlier rejection; ``(a, b, used,
    rms)`` or None when the points cannot fix a positive slope."""
    x = np.asarray(inv_relative, np.float64)
    y = np.asarray(inv_metric, np.float64)
    keep = np.isfinite(x) & np.isfinite(y)
    x, y = x[keep], y[keep]
    if x.size < 3 or float(np.ptp(x)) <= 1e-9:
        return None

    def solve(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
        a, b = np.linalg.lstsq(np.column_stack([x, np.ones_like(x)]), y, rcond=None)[0]
        return float(a), float(b)

    a, b = solve(x, y)
    for _ in range(3):   # refit without the outliers of the last fit, until none are left (three rounds at most)
        res = y - (a * x + b)
        dev = np.abs(res - np.median(res))
        mad = float(np.median(dev))
        inl = dev <= outlier_mad * 1.4826 * mad
        if mad <= 0 or inl.all() or inl.sum() < 3 or float(np.ptp(x[inl])) <= 1e-9:
            break
        x, y = x[inl], y[inl]
        a, b = solve(x, y)
    if not (math.isfinite(a) and math.isfinite(b)) or a <= 0:
        return None
    rms = float(np.sqrt(np.mean((y - (a * x + b)) ** 2)))
    return float(a), float(b), int(x.size), rms


class MotionScaledDepth:
    """Relative depth → metric depth from the motion cue's metric points (module docstring). One per stream."""

    def __init__(self, config: ScaleConfig = ScaleConfig()) -> None:
        if not isinstance(config, ScaleConfig):
            raise TypeError(f"config: expected a ScaleConfig, got {type(config).__name__}")
        self.config = config
        self.fit: ScaleFit | None = None

    def reset(self) -> None:
        self.fit = None

    def update(self, relative: np.ndarray, pixels: np.ndarray, z: np.ndarray, *, image_shape: tuple[int, int],
               t: float) -> np.ndarray | None:
        """One frame: ``relative`` depth (H×W, larger = farther, > 0), the cue's ``pixels`` ((N, 2) u, v in an
        image of ``image_shape`` = (height, width)) with their metric depths ``z`` ((N,), m), at time ``t`` (s).
        Returns the metric depth (H×W float32, m), or None while there is no fit to trust."""
        rel = np.asarray(relative, np.float32)
        if rel.ndim != 2 or rel.size == 0:
            raise InvalidInputError(f"relative: expected a 2-D depth map, got shape {rel.shape}")
        px = np.asarray(pixels, np.float64).reshape(-1, 2)
        zz = np.asarray(z, np.float64).reshape(-1)
        if len(px) != len(zz):
            raise InvalidInputError(f"pixels/z: {len(px)} pixels but {len(zz)} depths")
        t = check_number(t, "t")
        cfg = self.config
        h_img, w_img = image_shape
        if len(zz) >= cfg.min_points:
            ok = np.isfinite(zz) & (zz > cfg.near_m) & (zz < cfg.max_point_depth_m)
            cols = np.clip((px[ok, 0] * rel.shape[1] / w_img).astype(int), 0, rel.shape[1] - 1)
            rows = np.clip((px[ok, 1] * rel.shape[0] / h_img).astype(int), 0, rel.shape[0] - 1)
            r = rel[rows, cols].astype(np.float64)
            good = np.isfinite(r) & (r > 0)
            if good.sum() >= cfg.min_points:
                zs = zz[ok][good]
                got = fit_inverse_affine(1.0 / r[good], 1.0 / zs, outlier_mad=cfg.outlier_mad)
                if got is not None and got[3] > cfg.max_residual * float(np.median(1.0 / zs)):
                    got = None   # the points disagree with any one map: keep the last fit
                if got is not None:
                    a, b, used, rms = got
                    if self.fit is not None and cfg.smoothing_s > 0 and t - self.fit.t <= cfg.hold_s:
                        w = 1.0 - math.exp(-max(t - self.fit.t, 0.0) / cfg.smoothing_s)
                        a, b = self.fit.a + w * (a - self.fit.a), self.fit.b + w * (b - self.fit.b)
                    self.fit = ScaleFit(a, b, used, rms, t)
        if self.fit is None or t - self.fit.t > cfg.hold_s:
            return None
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = self.fit.a / np.maximum(rel, 1e-6) + self.fit.b
            depth = np.where(inv > 1.0 / cfg.far_m, 1.0 / inv, cfg.far_m)
        return np.clip(depth, cfg.near_m, cfg.far_m).astype(np.float32)
