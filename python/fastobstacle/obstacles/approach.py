"""Time to contact: something coming at a (nearly) still camera, from the expansion of its image.

The motion-parallax cue (:mod:`fastobstacle.obstacles.parallax`) measures depth from the drone's own travel, so
it is blind while the drone hovers — exactly when a person or a thrown box comes at it. This cue covers that
gap. With the camera still, the static background does not move in the image; whatever moves is a mover. A
mover whose depth shrinks from ``Z0`` to ``Z1`` between two frames ``dt`` apart grows in the image by the
factor ``s = Z0 / Z1`` (pinhole: image size ∝ 1/Z), so, at constant speed, it reaches the camera's plane in

    TTC = Z1 / (−dZ/dt) = dt / (s − 1)      (s > 1; no metric size or depth needed)

and it expands away from the image of its own point on a collision course with the camera, its *focus of
expansion* (FOE): a track at ``a`` moves by ``(s − 1)(a − FOE)`` (plus noise).

How a frame is judged (:func:`time_to_contact`):

1. Shi–Tomasi corners in the older frame, tracked into the newer one with pyramidal Lucas–Kanade (OpenCV),
   kept where tracking back lands within ``max_fb_error_px`` (as the parallax cue does).
2. Tracks that moved at least ``min_flow_px`` are the movers' (the still camera's background does not move);
   they are grouped by single linkage (``group_link_px``): one group per mover.
3. Per group of at least ``min_points`` tracks, a least-squares fit ``flow = k · (a − FOE)`` (about the group's
   centroid, up to three rounds dropping the worst tracks): ``s = 1 + k``, ``TTC = dt / k``.
4. An obstacle when some group has ``TTC < max_ttc_s``, expands coherently (at least ``min_outward`` of its
   tracks move away from its centroid: a mover crossing the view translates, with half its tracks "inward"),
   is on a collision course (its FOE lies inside its bounding box widened by ``foe_margin`` of its size on each
   side: a mover coming straight on but beside the path expands about a focus off to the side of it) and
   overlaps the path region of the image (``path_roi``, the ``path`` preset's rows 0.35–0.75, columns 0.3–0.7).
   A receding mover contracts (``k < 0``): never an obstacle. A stream (:class:`ApproachCue`) reports an
   obstacle after ``min_hits`` such measurements in a row and releases it after ``release_s`` without.

Assumptions, stated because they limit the cue: the camera neither translates nor rotates between the two
frames (below ``max_speed_mps`` of forward speed the drone's own expansion is ignored; a faster drone is the
parallax cue's and this one holds, :attr:`ApproachResult.held`), the mover is roughly rigid and textured, and it
comes at a roughly constant speed. What it cannot see: a mover *crossing* the path at a constant depth does
not expand, so it has no time to contact at all (the simulator's ``moving_hover`` movers all cross: see the
README's "Flying" for what that means for the benchmark).
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from fastobstacle._core import InvalidInputError
from fastobstacle._validate import as_int, check_instance, check_number
from fastobstacle.geometry.camera import Pinhole
from fastobstacle.obstacles.parallax import _gray, intake

log = logging.getLogger(__name__)
log.addHandler(logging.NullHandler())


@dataclass(frozen=True)
class ApproachConfig:
    """Parameters of the time-to-contact cue (defaults: a hovering Tello, 320 × 240 video at 10–30 fps, a
    mover coming at 0.5–1.5 m/s, the ``path`` preset's 1.5 m stop distance)."""

    #: Seconds: a mover that would reach the camera sooner than this is an obstacle. ≈ the stop distance
    #: over a slow mover's speed (1.5 m / 0.6 m/s = 2.5 s): a mover at 0.75 m/s is flagged from ~1.9 m out,
    #: half a second before it enters a 1.5 m corridor (the slack the 0.5 s debouncing needs). Measured on the
    #: simulator's movers rerouted at the camera (plan seed 0): 2 s flagged the 0.75 m/s ones only as they
    #: entered the corridor, and then lost them as they filled the view; 3 s also flagged them while still
    #: 3.5–4 m away, where a 15 px striped box reads as expanding about twice as fast as it does (false events).
    max_ttc_s: float = 2.5
    #: Seconds back to the frame a new one is compared with (:class:`ApproachCue` takes the newest frame at
    #: least this old): the expansion grows with it (a mover 2 s away grows 12 % in 0.25 s, 3 px on a 25 px
    #: one), a longer one blurs a mover that speeds up and lets a fast mover outrun the tracker.
    lookback_s: float = 0.25
    #: m/s: above this forward speed (at either frame or between) the camera's own travel expands the
    #: background too; nothing is measured and the verdict is held (:attr:`ApproachResult.held`). 0.1 m/s over
    #: 0.25 s is 2.5 cm, an expansion of 1.7 % for a wall 1.5 m away — far below the 12 % of a 2 s contact.
    max_speed_mps: float = 0.1
    #: Corner detection and tracking, as the parallax cue's (a denser, finer grid than OpenCV's defaults, so
    #: that a mover 20–40 px across still holds ``min_points`` corners).
    max_corners: int = 800
    corner_quality: float = 0.005
    corner_spacing_px: float = 3.0
    #: A window larger than the parallax cue's 9 px and a pyramid of 3 levels: a mover at 1 m/s 1 m away moves
    #: ~45 px in 0.25 s at 320 px wide.
    window_px: int = 15
    pyramid_levels: int = 3
    #: Pixels: forward-backward tracking error above which a track is dropped (an occluded or disoccluded
    #: background corner at the mover's edge tracks badly).
    max_fb_error_px: float = 0.5
    #: Pixels of motion below which a track is the still background's (rendered frames: 0; H.264 noise: ~0.1–
    #: 0.3 px). The FOE of a mover coming straight on barely moves, but its outer tracks do and carry the group.
    min_flow_px: float = 0.7
    #: Pixels: moving tracks nearer than this to each other are one mover (single linkage). A striped or
    #: weakly textured mover has its corners in rows along its stripes: 12 px split the simulator's boxes into
    #: stripes too thin to place their FOE.
    group_link_px: float = 20.0
    #: Tracks a group needs to be measured (the fit has 3 unknowns; a few more make it robust).
    min_points: int = 8
    #: Share of a group's tracks (beyond 2 px of its centroid) that must move away from the centroid: 1 for a
    #: pure expansion, ~0.5 for a translation with noise.
    min_outward: float = 0.75
    #: The FOE may lie this share of the group's width (height) beyond its bounding box on either side and
    #: still count as a collision course. A 0.4 m mover whose near edge will pass 0.3 m beside the camera (the
    #: corridor's half width) has its FOE 0.75 of its width off it, but a group's box also takes in the mover's
    #: moving shadow: in the simulator 0.5 and 0.75 let a mover coming 0.9 m beside the path through (its
    #: shadow-widened box reached for the image centre), 0.25 none, and flagged the movers coming into the
    #: path as early. Smaller misses more of what will graze the corridor; it stays a trade.
    foe_margin: float = 0.25
    #: Rows (top, bottom) and columns (left, right), as fractions of the frame, of the path region a group's
    #: bounding box must overlap: the ``path`` preset's ROI.
    path_roi: tuple[float, float, float, float] = (0.35, 0.75, 0.3, 0.7)
    #: Consecutive measurements that must see the obstacle before a stream reports it: a group of bad tracks
    #: (a shadow's edge, an occlusion, a far mover a few pixels across) reads as a fast expansion now and then
    #: for a frame or two; a real approach goes on for seconds. 3 (0.3 s at 10 fps) removed the last false
    #: event of the rerouted simulator movers that 2 left, and delays a real detection by 0.1 s.
    min_hits: int = 3
    #: Seconds of clear measurements before a stream's obstacle is released: bridges a frame or two where the
    #: mover's tracks are too few (motion blur, a turn), so the 0.5 s debouncing sees one event.
    release_s: float = 0.3
    #: Pixels: frames wider than this are shrunk to it (aspect kept) before tracking, as the parallax cue does;
    #: every pixel threshold above is at 320 px wide. 0 tracks at the frames' own size.
    working_width: int = 320

    def __post_init__(self) -> None:
        for name in ("max_ttc_s", "lookback_s", "max_speed_mps", "corner_quality", "corner_spacing_px",
                     "max_fb_error_px", "min_flow_px", "group_link_px"):
            check_number(getattr(self, name), name, min=0, min_open=True)
        check_number(self.release_s, "release_s", min=0)
        check_number(self.foe_margin, "foe_margin", min=0)
        check_number(self.min_outward, "min_outward", min=0, max=1)
        check_number(self.corner_quality, "corner_quality", min=0, min_open=True, max=1, max_open=True)
        for name, lo in (("min_points", 3), ("min_hits", 1), ("max_corners", 1), ("window_px", 3), ("pyramid_levels", 0),
                         ("working_width", 0)):
            v = as_int(getattr(self, name), name)
            if v < lo:
                raise InvalidInputError(f"{name}: must be an integer ≥ {lo}, got {v}")
        roi = self.path_roi
        if not isinstance(roi, tuple) or len(roi) != 4:
            raise InvalidInputError(f"path_roi: expected (top, bottom, left, right) fractions, got {roi!r}")
        top, bottom, left, right = (check_number(v, "path_roi", min=0, max=1) for v in roi)
        if not (top < bottom and left < right):
            raise InvalidInputError(f"path_roi: needs top < bottom and left < right, got {roi!r}")


@dataclass(frozen=True)
class ApproachResult:
    """One frame's verdict and the group it rests on (pixels of the newer frame)."""

    obstacle: bool
    #: Seconds to contact of the group shown (``inf`` when nothing expands: no group, or a receding one).
    ttc_s: float
    #: ``(N, 2)`` pixel positions, in the newer frame, of the group shown: the one that made the obstacle, else
    #: the nearest to contact.
    pixels: np.ndarray
    #: ``(2,)`` the group's FOE in pixels (NaN without a group).
    foe: np.ndarray
    #: ``True`` when nothing was measured (the camera moving, the first frames) and ``obstacle`` is the
    #: stream's last verdict.
    held: bool
    #: This frame's own measurement (a stream reports an obstacle after ``min_hits`` of them in a row and
    #: releases it after ``release_s`` without).
    measured_obstacle: bool = False
    #: Scale change of the group between the frames (1: none).
    scale: float = 1.0
    #: Share of the group's tracks moving away from its centroid.
    outward: float = 0.0
    #: Seconds between the frames compared (0 when nothing was measured).
    dt: float = 0.0
    #: Tracks kept, and of them moving.
    tracked: int = 0
    moving: int = 0
    #: Groups of at least ``min_points`` tracks.
    groups: int = 0
    timings_ms: dict[str, float] = field(default_factory=dict)

    @classmethod
    def unmeasured(cls, obstacle: bool, **kw) -> ApproachResult:
        return cls(obstacle, math.inf, np.zeros((0, 2)), np.full(2, np.nan), held=True, **kw)

    @property
    def score(self) -> float:
        """The :class:`~fastobstacle.obstacles.decision.Decision` score: 1 when measured an obstacle, else 0."""
        return 1.0 if self.measured_obstacle else 0.0

    def plot(self, image: np.ndarray) -> np.ndarray:
        """BGR copy of ``image`` (RGB) with the group's tracks (red: obstacle, yellow: not), its FOE and the TTC."""
        out = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2BGR)
        colour = (0, 0, 255) if self.obstacle else (0, 220, 255)
        for u, v in np.asarray(self.pixels):
            cv2.circle(out, (int(round(u)), int(round(v))), 2, colour, -1)
        if np.all(np.isfinite(self.foe)):
            cv2.drawMarker(out, (int(round(self.foe[0])), int(round(self.foe[1]))), (255, 255, 255), cv2.MARKER_CROSS, 12, 2)
        ttc = "-" if not math.isfinite(self.ttc_s) else f"{self.ttc_s:.1f} s"
        text = f"{'APPROACH' if self.obstacle else 'clear'}  ttc {ttc}" + ("  (held)" if self.held else "")
        cv2.putText(out, text, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, colour, 1, cv2.LINE_AA)
        return out


def _groups(p: np.ndarray, link: float) -> list[np.ndarray]:
    """Index arrays of the single-linkage groups of points ``p`` (``(N, 2)``), largest first."""
    n = len(p)
    if n == 0:
        return []
    near = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2) <= link
    label = np.full(n, -1)
    k = 0
    for i in range(n):
        if label[i] >= 0:
            continue
        stack = [i]
        label[i] = k
        while stack:
            j = stack.pop()
            for m in np.flatnonzero(near[j] & (label < 0)):
                label[m] = k
                stack.append(int(m))
        k += 1
    out = [np.flatnonzero(label == g) for g in range(k)]
    return sorted(out, key=len, reverse=True)


def _fit_expansion(a: np.ndarray, flow: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """``(k, foe, kept)``: least squares ``flow = k · (a − foe)``, i.e. ``flow − mean = k · (a − mean)`` about
    the centroid, in three rounds that drop tracks off the fit by more than 3× the median residual (0.3 px at
    least). ``foe`` is NaN when ``k`` is ~0 (a translation has no focus)."""
    keep = np.ones(len(a), bool)
    k = 0.0
    for _ in range(3):
        ac = a[keep].mean(axis=0)
        fc = flow[keep].mean(axis=0)
        da, df = a - ac, flow - fc
        den = float((da[keep] ** 2).sum())
        k = float((da[keep] * df[keep]).sum()) / den if den > 0 else 0.0
        res = np.linalg.norm(df - k * da, axis=1)
        new = res <= max(3.0 * float(np.median(res[keep])), 0.3)
        if new.sum() < 3 or np.array_equal(new, keep):
            break
        keep = new
    ac, fc = a[keep].mean(axis=0), flow[keep].mean(axis=0)
    foe = ac - fc / k if abs(k) > 1e-6 else np.full(2, np.nan)
    return k, foe, keep


def _judge_group(a: np.ndarray, b: np.ndarray, dt: float, shape: tuple[int, int], config: ApproachConfig) -> dict:
    """Fit and checks of one group (tracks ``a`` in the older frame, ``b`` in the newer)."""
    k, foe, keep = _fit_expansion(a, b - a)
    a, b = a[keep], b[keep]
    ttc = dt / k if k > 1e-9 else math.inf
    d = a - a.mean(axis=0)
    far = np.linalg.norm(d, axis=1) > 2.0
    radial = ((b - a) - (b - a).mean(axis=0)) * d
    outward = float(np.mean(radial[far].sum(axis=1) > 0)) if far.any() else 0.0
    lo, hi = b.min(axis=0), b.max(axis=0)
    size = np.maximum(hi - lo, 1.0)
    on_course = bool(np.all(np.isfinite(foe)) and np.all(foe >= lo - config.foe_margin * size)
                     and np.all(foe <= hi + config.foe_margin * size))
    h, w = shape
    top, bottom, left, right = config.path_roi
    in_path = bool(hi[0] >= left * w and lo[0] <= right * w and hi[1] >= top * h and lo[1] <= bottom * h)
    hit = bool(len(a) >= config.min_points and ttc < config.max_ttc_s and outward >= config.min_outward
               and on_course and in_path)
    return {"hit": hit, "ttc": ttc, "scale": 1.0 + k, "foe": foe, "outward": outward, "pixels": b}


def time_to_contact(previous: np.ndarray, current: np.ndarray, dt: float, camera: Pinhole,
                    config: ApproachConfig = ApproachConfig()) -> ApproachResult:
    """The verdict from two frames ``dt`` seconds apart taken by a still camera: uint8 RGB or grey frames of
    the camera's size (the pixel thresholds are the working width's: :class:`ApproachCue` shrinks larger
    frames first). Pixels of the result are ``current``'s."""
    t0 = time.perf_counter()
    check_instance(camera, "camera", Pinhole)
    check_instance(config, "config", ApproachConfig)
    g0, g1 = _gray(previous, "previous"), _gray(current, "current")
    if g0.shape != g1.shape:
        raise InvalidInputError(f"current: shape {g1.shape} differs from previous {g0.shape}")
    if g1.shape != camera.shape:
        raise InvalidInputError(f"camera: is {camera.width}×{camera.height}, the frames {g1.shape[1]}×{g1.shape[0]}")
    dt = check_number(dt, "dt", min=0, min_open=True)
    p0 = cv2.goodFeaturesToTrack(g0, config.max_corners, config.corner_quality, config.corner_spacing_px)
    if p0 is None:   # no texture: measured, and nothing is there to see
        return replace(ApproachResult.unmeasured(False, dt=dt), held=False,
                       timings_ms={"total": (time.perf_counter() - t0) * 1e3})
    win, levels = (config.window_px, config.window_px), config.pyramid_levels
    p1, st, _ = cv2.calcOpticalFlowPyrLK(g0, g1, p0, None, winSize=win, maxLevel=levels)
    pb, stb, _ = cv2.calcOpticalFlowPyrLK(g1, g0, p1, None, winSize=win, maxLevel=levels)
    t1 = time.perf_counter()
    ok = (st[:, 0] == 1) & (stb[:, 0] == 1) & (np.linalg.norm((pb - p0)[:, 0], axis=1) < config.max_fb_error_px)
    a, b = p0[ok, 0].astype(np.float64), p1[ok, 0].astype(np.float64)
    moving = np.linalg.norm(b - a, axis=1) >= config.min_flow_px
    am, bm = a[moving], b[moving]
    judged = [_judge_group(am[g], bm[g], dt, g1.shape, config)
              for g in _groups(bm, config.group_link_px) if len(g) >= config.min_points]
    t2 = time.perf_counter()
    hits = [j for j in judged if j["hit"]]
    best = min(hits or judged, key=lambda j: j["ttc"]) if judged else None
    timings = {"tracking": (t1 - t0) * 1e3, "groups": (t2 - t1) * 1e3, "total": (t2 - t0) * 1e3}
    if best is None:
        return ApproachResult(False, math.inf, np.zeros((0, 2)), np.full(2, np.nan), held=False, dt=dt,
                              tracked=int(ok.sum()), moving=int(moving.sum()), timings_ms=timings)
    hit = bool(hits)
    return ApproachResult(hit, float(best["ttc"]), best["pixels"], np.asarray(best["foe"], np.float64), held=False,
                          measured_obstacle=hit, scale=float(best["scale"]), outward=float(best["outward"]), dt=dt,
                          tracked=int(ok.sum()), moving=int(moving.sum()), groups=len(judged), timings_ms=timings)


def _in_input_pixels(r: ApproachResult, scale: float) -> ApproachResult:
    if scale == 1.0:
        return r
    back = lambda p: (np.asarray(p, np.float64) + 0.5) / scale - 0.5   # noqa: E731
    return replace(r, pixels=back(r.pixels) if len(r.pixels) else r.pixels, foe=back(r.foe))


class ApproachCue:
    """The cue over a video stream: keeps the last ``history_s`` seconds of frames with their time and forward
    speed, and compares each new frame with the newest one at least ``config.lookback_s`` older. Nothing is
    measured (the last verdict is held) while the drone moves faster than ``config.max_speed_mps`` at either
    frame or between them, or before a frame that old is in the history. An obstacle is reported after
    ``config.min_hits`` consecutive measurements see it and released after ``config.release_s`` of clear ones.

    ``camera`` defaults to the Tello's (82.6° horizontal field of view) at the frames' size. Not thread-safe:
    one instance per perception thread."""

    def __init__(self, config: ApproachConfig = ApproachConfig(), *, camera: Pinhole | None = None,
                 history_s: float = 1.0) -> None:
        check_instance(config, "config", ApproachConfig)
        if camera is not None:
            check_instance(camera, "camera", Pinhole)
        h = check_number(history_s, "history_s", min=0, min_open=True)
        if h < config.lookback_s:
            raise InvalidInputError(f"history_s: must be ≥ config.lookback_s ({config.lookback_s}), got {h!r}")
        self.config = config
        self.camera = camera
        self.history_s = h
        #: (time, grey frame at working size, |speed|)
        self._frames: deque[tuple[float, np.ndarray, float]] = deque()
        self._last_verdict = False
        self._hits = 0   # consecutive measured obstacles
        self._clear_from: float | None = None
        self._input_shape: tuple[int, ...] = ()

    def reset(self) -> None:
        """Forget the stream (a new flight, a new scene)."""
        self._frames.clear()
        self._last_verdict = False
        self._hits = 0
        self._clear_from = None

    def update(self, frame: np.ndarray, *, speed_mps: float = 0.0, t: float | None = None) -> ApproachResult:
        """Judge ``frame`` (uint8 RGB or grey), captured at ``t`` (seconds, monotonic; now by default) while the
        drone flew forward at ``speed_mps``."""
        v = abs(check_number(speed_mps, "speed_mps"))
        now, gray, camera, scale = intake(self, frame, t, "approach")
        self._frames.append((now, gray, v))
        while now - self._frames[0][0] > self.history_s:
            self._frames.popleft()
        fast = v > self.config.max_speed_mps
        for i in range(len(self._frames) - 2, -1, -1):
            fast = fast or self._frames[i][2] > self.config.max_speed_mps
            dt = now - self._frames[i][0]
            if fast:
                self._hits = 0
                break
            if dt >= self.config.lookback_s - 1e-9:
                r = _in_input_pixels(time_to_contact(self._frames[i][1], gray, dt, camera, self.config), scale)
                self._hits = self._hits + 1 if r.measured_obstacle else 0
                if self._hits >= self.config.min_hits:
                    self._last_verdict, self._clear_from = True, None
                elif self._last_verdict and not r.measured_obstacle:
                    self._clear_from = now if self._clear_from is None else self._clear_from
                    if now - self._clear_from >= self.config.release_s:
                        self._last_verdict, self._clear_from = False, None
                return replace(r, obstacle=self._last_verdict)
        return ApproachResult.unmeasured(self._last_verdict)
