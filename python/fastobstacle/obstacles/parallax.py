"""Motion parallax: what the drone's own forward motion shows near in its path.

A second obstacle cue beside the monocular depth network, for what the network misses (thin table legs, a box
with a photo printed on it: see the README's "Flying"). When the camera moves forward by ``d`` metres without
turning, every static point slides away from the image centre (the focus of expansion, FOE) along its ray. A
point ``r0`` pixels from the FOE that moves out to ``r1`` lies at depth ``Z = d · r0 / (r1 − r0)`` in the newer
frame — geometry, not learning, so it needs texture but no training and holds for any look of the obstacle.
With the depth and the pixel, the point's lateral offset from the flight path follows, so the cue asks the
question that matters, "is something within the drone's corridor and nearer than the stop distance?", rather
than "is part of an image window near?".

How a frame is judged (:meth:`MotionParallax.update`):

1. Shi–Tomasi corners in the reference frame (the newest at least ``baseline_m`` of travel back), tracked into the newest
   with pyramidal Lucas–Kanade (OpenCV), kept only where tracking back lands within ``max_fb_error_px``.
2. Each track split into its radial (along the ray from the FOE) and tangential components. Pure forward
   motion has none tangential; a track whose tangential part is large (a moving obstacle, a yaw, a bad
   track) is dropped, as is one too near the FOE (``min_radius_px``: the expansion there is too small to
   measure) or with too little radial motion (``min_radial_px``).
3. ``Z`` from the expansion, ``X, Y`` from the pixel: an obstacle when at least ``min_points`` points lie in
   the corridor (``corridor_half_width`` × ``corridor_half_height`` about the optical axis) nearer than
   ``stop_distance``, unless they all lie along one ray from the FOE (``max_coherence``: what an object
   crossing the view looks like).

Assumptions, stated because they limit the cue: the camera translates along its optical axis (the forward
speed comes from the drone's state, ``vgx``), without rotating between the two frames, and the FOE is the
principal point. While the drone brakes and hovers there is little or no baseline and so no new evidence: an
obstacle the stream saw is released only after ``release_travel_m`` (0.05 m) of travel with clear measurements (a drone
stopped in front of something stays stopped until it backs off, so the policy does not let it creep into it).
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from fastobstacle._validate import as_int, check_instance, check_number
from fastobstacle._core import InvalidInputError
from fastobstacle.geometry.camera import TELLO_HFOV_DEG, Pinhole

log = logging.getLogger(__name__)
log.addHandler(logging.NullHandler())



@dataclass(frozen=True)
class ParallaxConfig:
    """Parameters of the motion-parallax cue (defaults: a Tello flying at 0.3–1 m/s, 320 × 240 video)."""

    #: Metres: a point in the corridor nearer than this is an obstacle (the ``path`` preset's stop distance).
    stop_distance: float = 1.5
    #: Metres either side of the optical axis, and above/below it, that the drone sweeps (0.15 m body + margin).
    corridor_half_width: float = 0.30
    corridor_half_height: float = 0.25
    #: Points in the corridor that make an obstacle (one could be a bad track).
    min_points: int = 3
    #: Metres of travel between the two frames a stream compares (:class:`MotionParallax` picks the newest
    #: frame at least this far back): the expansion, and so the precision, grows with it; 0.12 m is 0.2 s at
    #: 0.6 m/s.
    baseline_m: float = 0.12
    #: Metres: below this travel between two frames there is nothing to measure (hover) and the verdict is held.
    min_baseline_m: float = 0.05
    #: Metres of travel with clear measurements before a stream's obstacle is released: hovering is no
    #: evidence that the obstacle went away, so a drone stopped by the cue stays stopped until it has moved,
    #: e.g. backed off. Longer holds more firmly but also stretches a spurious detection (0.15 m doubled the
    #: early stops in the closed loop, where H.264 noise makes the odd frame of near points).
    release_travel_m: float = 0.05
    #: Corner detection and tracking. Dense corners and a small window, because thin structures (table legs,
    #: frames) are few pixels wide: a 15 px window tracks the wall behind them instead (measured on the
    #: closed-loop scenarios: the table was confirmed 0.42 m ahead with 400 corners 4 px apart and a 15 px
    #: window, 0.81 m ahead with these).
    max_corners: int = 800
    corner_quality: float = 0.005
    corner_spacing_px: float = 2.0
    window_px: int = 9
    pyramid_levels: int = 3
    #: Pixels: forward-backward tracking error above which a track is dropped.
    max_fb_error_px: float = 0.3
    #: Pixels from the FOE inside which the expansion is too small to measure.
    min_radius_px: float = 6.0
    #: Pixels of radial motion below which a track says nothing.
    min_radial_px: float = 0.3
    #: A track is dropped when its tangential motion exceeds ``tangential_px + tangential_ratio · |radial|``.
    tangential_px: float = 0.5
    tangential_ratio: float = 0.3
    #: Estimate the camera's rotation between the frames (a drone pitches as it speeds up and slows down)
    #: from the tracks and take it out of their motion before measuring the expansion.
    derotate: bool = True
    #: Radians: a fitted rotation larger than this (a drone pitching hard as it speeds up or brakes) leaves
    #: too much first-order error behind; such a pair of frames is not measured (the verdict is held).
    max_rotation_rad: float = 0.03
    #: In-path points whose directions from the FOE all agree (resultant length above this) are not an
    #: obstacle: an object crossing the line of sight moves sideways, which passes the tangential check only
    #: in a thin wedge along its direction of motion, and there its sideways speed reads as a fast expansion,
    #: i.e. something a few centimetres away (measured on `eval flights`' movers: 0.977–1.00). A real obstacle
    #: fills the corridor or spans its height, so its points spread around the FOE (the table of the closed
    #: loop: 0.2–0.96 in all but two of its frames).
    max_coherence: float = 0.97
    #: Pixels: frames wider than this are shrunk to this width (aspect kept, INTER_AREA) before tracking, and
    #: the camera with them. Every pixel threshold above was tuned at 320 × 240, so the cue judges a 960 × 720
    #: Tello frame the way it judges a 320 × 240 one (and 9× faster than at full size); results come back in
    #: the input frame's pixels. 0 tracks at the frames' own size.
    working_width: int = 320

    def __post_init__(self) -> None:
        for name in ("stop_distance", "corridor_half_width", "corridor_half_height", "baseline_m", "min_baseline_m",
                     "release_travel_m", "max_rotation_rad", "max_coherence",
                     "corner_quality", "corner_spacing_px", "max_fb_error_px", "min_radius_px", "min_radial_px",
                     "tangential_px"):
            check_number(getattr(self, name), name, min=0, min_open=True)
        check_number(self.tangential_ratio, "tangential_ratio", min=0)
        for name, lo in (("min_points", 1), ("max_corners", 1), ("window_px", 3), ("pyramid_levels", 0), ("working_width", 0)):
            v = as_int(getattr(self, name), name)
            if v < lo:
                raise InvalidInputError(f"{name}: must be an integer ≥ {lo}, got {v}")
        check_number(self.corner_quality, "corner_quality", min=0, min_open=True, max=1, max_open=True)
        check_number(self.max_coherence, "max_coherence", min=0, min_open=True, max=1)
        if self.baseline_m < self.min_baseline_m:
            raise InvalidInputError(f"baseline_m: must be ≥ min_baseline_m ({self.min_baseline_m}), got {self.baseline_m!r}")


@dataclass(frozen=True)
class ParallaxResult:
    """One frame's verdict, with the points it rests on (parallel arrays, camera frame: x right, y down, z
    forward, metres, at the newest frame's pose)."""

    obstacle: bool
    #: ``(N, 3)`` float64 positions of the tracks that passed every check.
    points: np.ndarray
    #: ``(N, 2)`` pixel positions of those points in the newest frame.
    pixels: np.ndarray
    #: ``(N,)`` bool: the point lies in the corridor nearer than the stop distance.
    in_path: np.ndarray
    #: Forward travel (m) between the frames compared; 0 when nothing was measured.
    baseline_m: float
    #: ``True`` when there was no baseline (hover, first frames) and ``obstacle`` is the stream's last verdict.
    held: bool
    #: This frame's own measurement: at least ``min_points`` points in the path (``obstacle`` may differ in a
    #: stream: an obstacle is released only after ``release_travel_m`` of clear measurements).
    measured_obstacle: bool = False
    #: Radians: the camera rotation fitted between the two frames (and taken out of the tracks).
    rotation_rad: float = 0.0
    #: How one-sided the in-path points lie around the FOE: 1 = all along one ray (see ``max_coherence``).
    coherence: float = 0.0
    #: Tracks tried and kept.
    tracked: int = 0
    timings_ms: dict[str, float] = field(default_factory=dict)

    @classmethod
    def unmeasured(cls, obstacle: bool, baseline_m: float, **kw) -> ParallaxResult:
        """No points: nothing could be measured (``held``) and ``obstacle`` is what the caller keeps."""
        return cls(obstacle, np.zeros((0, 3)), np.zeros((0, 2)), np.zeros(0, bool), baseline_m=baseline_m, held=True, **kw)

    @property
    def score(self) -> float:
        """The :class:`~fastobstacle.obstacles.decision.Decision` score: the share of the measured points that
        lie in the path nearer than the stop distance (0 when nothing was measured)."""
        return self.count / len(self.in_path) if len(self.in_path) else 0.0

    @property
    def count(self) -> int:
        """Points in the corridor nearer than the stop distance."""
        return int(self.in_path.sum())

    @property
    def nearest_m(self) -> float:
        """Depth of the nearest point in the corridor (``inf`` when there is none)."""
        return float(self.points[self.in_path, 2].min()) if self.count else math.inf

    def plot(self, image: np.ndarray, *, max_depth: float = 5.0) -> np.ndarray:
        """BGR copy of ``image`` (RGB) with the measured points in JET on ``0 .. max_depth`` m (blue = near, red
        = far), ringed white where they are in the path, and the verdict."""
        from fastobstacle.obstacles.plot import parallax_overlay

        return parallax_overlay(self, image, max_depth=max_depth)


def _gray(frame: object, name: str) -> np.ndarray:
    if not isinstance(frame, np.ndarray):
        raise TypeError(f"{name}: expected a numpy array, got {type(frame).__name__}")
    if frame.dtype != np.uint8:
        raise TypeError(f"{name}: expected dtype uint8, got {frame.dtype}")
    if frame.ndim == 3 and frame.shape[2] == 3:
        if frame.shape[0] < 8 or frame.shape[1] < 8:
            raise InvalidInputError(f"{name}: image too small, shape {frame.shape}")
        return cv2.cvtColor(np.ascontiguousarray(frame), cv2.COLOR_RGB2GRAY)
    if frame.ndim == 2:
        if frame.shape[0] < 8 or frame.shape[1] < 8:
            raise InvalidInputError(f"{name}: image too small, shape {frame.shape}")
        return np.ascontiguousarray(frame)
    raise InvalidInputError(f"{name}: expected an (H, W, 3) RGB or (H, W) grey image, got shape {frame.shape}")


def _rotation_flow(a: np.ndarray, fx: float, fy: float) -> np.ndarray:
    """``(N, 2, 3)``: the image motion (pixels) of points at offsets ``a`` from the principal point per radian
    of camera rotation about its x (pitch), y (yaw) and z (roll) axes, to first order. It does not depend on
    depth, which is why a rotation can be told apart from the depth-dependent radial expansion."""
    x, y = a[:, 0] / fx, a[:, 1] / fy
    out = np.empty((len(a), 2, 3))
    out[:, 0, 0], out[:, 1, 0] = fx * x * y, fy * (1.0 + y * y)
    out[:, 0, 1], out[:, 1, 1] = -fx * (1.0 + x * x), -fy * x * y
    out[:, 0, 2], out[:, 1, 2] = fx * y, -fy * x
    return out


def _fit_rotation(basis: np.ndarray, flow: np.ndarray, unit: np.ndarray) -> np.ndarray:
    """The camera's small rotation between the frames, from the tracks' *tangential* motion: forward translation
    moves every point along its ray from the FOE, so whatever crosses the rays is rotation (or a moving object,
    or a bad track — hence two rounds that drop the worst-fitting tracks). Least squares, 3 unknowns.
    ``basis``: :func:`_rotation_flow` of the tracks."""
    if len(flow) < 8:
        return np.zeros(3)
    normal = np.stack([-unit[:, 1], unit[:, 0]], axis=1)
    A = np.einsum("nk,nkj->nj", normal, basis)
    t = (normal * flow).sum(axis=1)
    keep = np.ones(len(flow), bool)
    omega = np.zeros(3)
    for _ in range(3):
        if keep.sum() < 8:
            break
        omega = np.linalg.lstsq(A[keep], t[keep], rcond=None)[0]
        res = np.abs(A @ omega - t)
        keep = res <= max(3.0 * float(np.median(res[keep])), 0.2)
    return omega


def parallax_points(previous: np.ndarray, current: np.ndarray, baseline_m: float, camera: Pinhole,
                    config: ParallaxConfig = ParallaxConfig()) -> ParallaxResult:
    """Points and verdict from two frames ``baseline_m`` metres apart along the optical axis (positive: the
    camera moved forward from ``previous`` to ``current``; negative: backward). Uint8 RGB or grey frames of the
    camera's size."""
    t0 = time.perf_counter()
    g0, g1 = _gray(previous, "previous"), _gray(current, "current")
    if g0.shape != g1.shape:
        raise InvalidInputError(f"current: shape {g1.shape} differs from previous {g0.shape}")
    if g1.shape != camera.shape:
        raise InvalidInputError(f"camera: is {camera.width}×{camera.height}, the frames {g1.shape[1]}×{g1.shape[0]}")
    d = check_number(baseline_m, "baseline_m")
    if abs(d) < config.min_baseline_m:
        return ParallaxResult.unmeasured(False, d, timings_ms={"total": (time.perf_counter() - t0) * 1e3})
    p0 = cv2.goodFeaturesToTrack(g0, config.max_corners, config.corner_quality, config.corner_spacing_px)
    if p0 is None:   # no texture: measured, and nothing is there to see
        return replace(ParallaxResult.unmeasured(False, d, timings_ms={"total": (time.perf_counter() - t0) * 1e3}), held=False)
    win, levels = (config.window_px, config.window_px), config.pyramid_levels
    p1, st, _ = cv2.calcOpticalFlowPyrLK(g0, g1, p0, None, winSize=win, maxLevel=levels)
    pb, stb, _ = cv2.calcOpticalFlowPyrLK(g1, g0, p1, None, winSize=win, maxLevel=levels)
    t1 = time.perf_counter()
    ok = (st[:, 0] == 1) & (stb[:, 0] == 1) & (np.linalg.norm((pb - p0)[:, 0], axis=1) < config.max_fb_error_px)
    centre = np.array([camera.cx, camera.cy])
    a = p0[ok, 0].astype(np.float64) - centre
    b = p1[ok, 0].astype(np.float64) - centre
    r0 = np.linalg.norm(a, axis=1)
    flow = b - a
    safe_r0 = np.maximum(r0, 1e-9)
    unit = a / safe_r0[:, None]
    omega = np.zeros(3)
    if config.derotate:
        basis = _rotation_flow(a, camera.fx, camera.fy)
        omega = _fit_rotation(basis, flow, unit)
        turned = float(np.linalg.norm(omega))
        if turned > config.max_rotation_rad:
            return replace(ParallaxResult.unmeasured(False, d, timings_ms={"tracking": (t1 - t0) * 1e3,
                                                                            "total": (time.perf_counter() - t0) * 1e3}),
                           tracked=int(ok.sum()), rotation_rad=turned)
        flow = flow - basis @ omega
    radial = (flow * unit).sum(axis=1)
    tangential = np.abs(flow[:, 0] * unit[:, 1] - flow[:, 1] * unit[:, 0])
    # Expansion when moving forward, contraction backward: the radial motion must have the baseline's sign.
    good = ((r0 >= config.min_radius_px) & (np.sign(radial) == np.sign(d)) & (np.abs(radial) >= config.min_radial_px)
            & (tangential <= config.tangential_px + config.tangential_ratio * np.abs(radial)))
    z = d * r0[good] / radial[good]
    fx, fy = camera.fx, camera.fy
    pts = np.stack([b[good, 0] * z / fx, b[good, 1] * z / fy, z], axis=1)
    in_path = ((np.abs(pts[:, 0]) <= config.corridor_half_width) & (np.abs(pts[:, 1]) <= config.corridor_half_height)
               & (pts[:, 2] < config.stop_distance))
    # How one-sided the in-path points sit around the FOE (resultant length of their directions, 0..1).
    ray = a[good][in_path]
    coherence = float(np.abs(np.mean(np.exp(1j * np.arctan2(ray[:, 1], ray[:, 0]))))) if len(ray) else 0.0
    t2 = time.perf_counter()
    hit = bool(in_path.sum() >= config.min_points and coherence <= config.max_coherence)
    return ParallaxResult(hit, pts, b[good] + centre, in_path, baseline_m=d, held=False, measured_obstacle=hit,
                          rotation_rad=float(np.linalg.norm(omega)), coherence=coherence,
                          tracked=int(ok.sum()), timings_ms={"tracking": (t1 - t0) * 1e3, "geometry": (t2 - t1) * 1e3,
                                                              "total": (t2 - t0) * 1e3})


def _to_working(gray: np.ndarray, camera: Pinhole, width: int) -> tuple[np.ndarray, Pinhole, float]:
    """``gray`` and ``camera`` shrunk to ``width`` pixels wide (if wider), and the scale applied. Pixel
    coordinates follow OpenCV's resize: ``u' = (u + 0.5) · s − 0.5``."""
    h, w = gray.shape
    if not width or w <= width:
        return gray, camera, 1.0
    s = width / w
    size = (int(width), max(1, int(round(h * s))))
    small = cv2.resize(gray, size, interpolation=cv2.INTER_AREA)
    cam = Pinhole(camera.fx * s, camera.fy * s, (camera.cx + 0.5) * s - 0.5, (camera.cy + 0.5) * s - 0.5, size[0], size[1])
    return small, cam, s


def intake(cue, frame: np.ndarray, t: float | None, name: str) -> tuple[float, np.ndarray, Pinhole, float]:
    """What every stream cue (``MotionParallax``, ``ApproachCue``) does with a new frame first: the capture time
    (now by default; it must increase), the grey frame, the history cleared when the frame size changes, the
    camera (the Tello's at the frames' size unless one was given for it) and the frame and camera at the working
    width with the scale between them. ``cue`` has ``_frames`` (newest last, time first), ``_input_shape``,
    ``camera`` and ``config.working_width``."""
    now = time.monotonic() if t is None else check_number(t, "t")
    gray = _gray(frame, "frame")
    if cue._frames and gray.shape != cue._input_shape:
        log.info("%s: frame size changed %s -> %s, history cleared", name, cue._input_shape, gray.shape)
        cue._frames.clear()
    cue._input_shape = gray.shape
    if cue._frames and now <= cue._frames[-1][0]:
        raise InvalidInputError(f"t: must increase from frame to frame, got {now} after {cue._frames[-1][0]}")
    if cue.camera is None or cue.camera.shape != gray.shape:
        cue.camera = Pinhole.from_fov(TELLO_HFOV_DEG, gray.shape[1], gray.shape[0])
    small, camera, scale = _to_working(gray, cue.camera, cue.config.working_width)
    return now, small, camera, scale


def _in_input_pixels(r: ParallaxResult, scale: float) -> ParallaxResult:
    if scale == 1.0 or len(r.pixels) == 0:
        return r
    return replace(r, pixels=(np.asarray(r.pixels, np.float64) + 0.5) / scale - 0.5)


class MotionParallax:
    """The cue over a video stream: keeps the last ``history_s`` seconds of frames with their time and forward
    speed, and compares each new frame with the newest one at least ``config.baseline_m`` of travel back
    (travel = the speeds integrated over time). When no frame in the history is that far back (hovering,
    creeping, the first frames), nothing new is measured and the last verdict is held.

    ``camera`` defaults to the Tello's (82.6° horizontal field of view, principal point at the centre) at the
    frames' size. Not thread-safe: one instance per perception thread."""

    def __init__(self, config: ParallaxConfig = ParallaxConfig(), *, camera: Pinhole | None = None,
                 history_s: float = 1.0) -> None:
        check_instance(config, "config", ParallaxConfig)
        if camera is not None:
            check_instance(camera, "camera", Pinhole)
        h = check_number(history_s, "history_s", min=0, min_open=True)
        self.config = config
        self.camera = camera
        self.history_s = h
        #: (time, grey frame, travel from the first frame kept, in metres)
        self._frames: deque[tuple[float, np.ndarray, float]] = deque()
        self._speed = 0.0
        self._last_verdict = False
        self._clear_from: float | None = None   # travel at the first clear measurement after an obstacle
        self._input_shape: tuple[int, ...] = ()  # the frames' own size (the history holds them at working size)

    def reset(self) -> None:
        """Forget the stream (a new flight, a new scene)."""
        self._frames.clear()
        self._last_verdict = False
        self._clear_from = None

    def update(self, frame: np.ndarray, *, speed_mps: float, t: float | None = None) -> ParallaxResult:
        """Judge ``frame`` (uint8 RGB or grey), captured at ``t`` (seconds, monotonic; now by default) while
        the drone flew forward at ``speed_mps`` (negative: backward)."""
        v = check_number(speed_mps, "speed_mps")
        now, gray, camera, scale = intake(self, frame, t, "parallax")
        # Trapezoidal travel since the previous frame (the state's speed and the video are not in lockstep).
        travel = 0.0 if not self._frames else self._frames[-1][2] + 0.5 * (v + self._speed) * (now - self._frames[-1][0])
        self._speed = v
        self._frames.append((now, gray, travel))
        while now - self._frames[0][0] > self.history_s:
            self._frames.popleft()
        for i in range(len(self._frames) - 2, -1, -1):
            d = travel - self._frames[i][2]
            if abs(d) >= self.config.baseline_m:
                r = _in_input_pixels(parallax_points(self._frames[i][1], gray, d, camera, self.config), scale)
                if r.held:   # turned too much to measure
                    return replace(r, obstacle=self._last_verdict)
                if r.measured_obstacle:
                    self._last_verdict, self._clear_from = True, None
                elif self._last_verdict:
                    self._clear_from = travel if self._clear_from is None else self._clear_from
                    if abs(travel - self._clear_from) >= self.config.release_travel_m:
                        self._last_verdict, self._clear_from = False, None
                return replace(r, obstacle=self._last_verdict)
        return ParallaxResult.unmeasured(self._last_verdict, travel - self._frames[0][2])
