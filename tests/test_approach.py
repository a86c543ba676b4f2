"""The time-to-contact cue (``fastobstacle.obstacles.approach``): closed-form expansions of a textured patch on
a still textured background, then the simulator's movers, as they fly in ``eval flights`` (crossing or passing:
nothing to flag) and rerouted to come at the hovering camera, into the corridor or beside it."""

from __future__ import annotations

import math
from dataclasses import replace

import cv2
import numpy as np
import pytest

from fastobstacle.errors import InvalidInputError
from fastobstacle.geometry.camera import Pinhole
from fastobstacle.obstacles.approach import ApproachConfig, ApproachCue, ApproachResult, time_to_contact

CAM = Pinhole.from_fov(82.6, 320, 240)
DT = 0.25


def texture(seed: int, shape: tuple[int, int]) -> np.ndarray:
    """Blobs at several scales: corners everywhere."""
    rng = np.random.default_rng(seed)
    img = np.zeros(shape, np.float32)
    for k in (3, 7, 15):
        img += cv2.GaussianBlur(rng.random(shape, dtype=np.float32), (0, 0), k) * k
    img = (img - img.min()) / (img.max() - img.min()) * 255
    return np.ascontiguousarray(np.repeat(img.astype(np.uint8)[..., None], 3, axis=2))


BACKGROUND = texture(10, (240, 320))
PATCH = texture(8, (80, 80))


def scene(size: float, centre: tuple[float, float], background: np.ndarray = BACKGROUND) -> np.ndarray:
    """``background`` with the patch pasted ``size`` px square about ``centre`` (sub-pixel, bicubic): the image
    of a textured mover ``size`` px across."""
    h, w = background.shape[:2]
    s = size / PATCH.shape[1]
    c = (PATCH.shape[1] - 1) / 2
    M = np.array([[s, 0, centre[0] - s * c], [0, s, centre[1] - s * c]])
    warped = cv2.warpAffine(PATCH, M, (w, h), flags=cv2.INTER_CUBIC)
    mask = cv2.warpAffine(np.full(PATCH.shape[:2], 255, np.uint8), M, (w, h), flags=cv2.INTER_NEAREST) > 0
    out = background.copy()
    out[mask] = warped[mask]
    return out


def expanded(size: float, centre: tuple[float, float], scale: float, foe: tuple[float, float]) -> np.ndarray:
    """The mover of :func:`scene` after its image grew by ``scale`` about ``foe``."""
    c = (foe[0] + scale * (centre[0] - foe[0]), foe[1] + scale * (centre[1] - foe[1]))
    return scene(size * scale, c)


@pytest.mark.parametrize("scale", [1.08, 1.12, 1.15, 1.25])
@pytest.mark.parametrize("centre", [(160.0, 120.0), (145.0, 132.0)])
def test_ttc_is_recovered_from_a_closed_form_expansion(scale, centre):
    """A 50 px mover grows by ``scale`` about its own centre in 0.25 s: TTC = 0.25 / (scale − 1), 1–3.1 s.
    Measured: the scale within 0.9 %, TTC within 4.2 %; stated: 1.5 % and 8 %."""
    r = time_to_contact(scene(50, centre), expanded(50, centre, scale, centre), DT, CAM)
    true = DT / (scale - 1)
    assert not r.held and r.groups >= 1 and len(r.pixels) >= 30
    assert r.scale == pytest.approx(scale, rel=0.015)
    assert r.ttc_s == pytest.approx(true, rel=0.08)
    assert r.outward == 1.0
    np.testing.assert_allclose(r.foe, centre, atol=3.0)
    assert r.obstacle == (true < ApproachConfig().max_ttc_s) and r.measured_obstacle == r.obstacle


def test_the_ttc_threshold_decides():
    a, b = scene(50, (160, 120)), expanded(50, (160, 120), 1.12, (160, 120))   # TTC 2.08 s
    assert time_to_contact(a, b, DT, CAM).obstacle
    assert not time_to_contact(a, b, DT, CAM, ApproachConfig(max_ttc_s=1.5)).obstacle
    slow = time_to_contact(a, expanded(50, (160, 120), 1.04, (160, 120)), DT, CAM)   # 6.25 s
    assert not slow.obstacle and slow.ttc_s == pytest.approx(6.25, rel=0.15)


@pytest.mark.parametrize("shift", [(12.0, 0.0), (-8.0, 5.0), (0.0, 20.0)])
def test_a_translating_mover_is_not_an_obstacle(shift):
    """A mover crossing the view at a constant depth translates without growing: no time to contact."""
    centre = (150.0, 125.0)
    r = time_to_contact(scene(50, centre), scene(50, (centre[0] + shift[0], centre[1] + shift[1])), DT, CAM)
    assert r.groups >= 1 and not r.obstacle
    assert abs(r.scale - 1) < 0.01 and (r.ttc_s > 20 or math.isinf(r.ttc_s))


@pytest.mark.parametrize("scale", [0.9, 0.8])
def test_a_receding_mover_is_not_an_obstacle(scale):
    centre = (160.0, 120.0)
    r = time_to_contact(scene(60, centre), expanded(60, centre, scale, centre), DT, CAM)
    assert r.groups >= 1 and not r.obstacle and math.isinf(r.ttc_s)
    assert r.scale == pytest.approx(scale, rel=0.02) and r.outward == 0.0


def test_a_static_scene_is_not_an_obstacle():
    a = scene(50, (160, 120))
    r = time_to_contact(a, a.copy(), DT, CAM)
    assert not r.held and r.tracked > 100 and r.moving == 0 and r.groups == 0
    assert not r.obstacle and math.isinf(r.ttc_s) and len(r.pixels) == 0
    flat = np.full((240, 320, 3), 128, np.uint8)
    r = time_to_contact(flat, flat, DT, CAM)
    assert not r.held and not r.obstacle and r.tracked == 0


def test_a_mover_coming_beside_the_path_is_not_an_obstacle():
    """Coming straight on (image centre = FOE) but 0.9 m to the side: it grows about the image centre, which
    lies two of its widths off it, so it will pass — measured (TTC 1.7 s), not an obstacle."""
    centre = (85.0, 120.0)
    r = time_to_contact(scene(40, centre), expanded(40, centre, 1.15, (160, 120)), DT, CAM)
    assert r.groups >= 1 and not r.obstacle
    assert r.ttc_s == pytest.approx(DT / 0.15, rel=0.1)
    np.testing.assert_allclose(r.foe, (160, 120), atol=10.0)   # extrapolated 75 px off the mover: measured 7 px
    # On the same course with a wide margin it counts (the margin is what decides).
    assert time_to_contact(scene(40, centre), expanded(40, centre, 1.15, (160, 120)), DT, CAM,
                           ApproachConfig(foe_margin=2.5)).obstacle


def test_a_mover_outside_the_path_region_is_not_an_obstacle():
    """On a collision course but up in the corner of the view (above the path): outside ``path_roi``."""
    centre = (45.0, 35.0)
    a, b = scene(40, centre), expanded(40, centre, 1.15, centre)
    r = time_to_contact(a, b, DT, CAM)
    assert r.groups >= 1 and not r.obstacle and r.ttc_s < 2.0
    assert time_to_contact(a, b, DT, CAM, ApproachConfig(path_roi=(0.0, 1.0, 0.0, 1.0))).obstacle


def _approach(n: int, *, size0: float = 40.0, ttc0: float = 3.0, fps: float = 10.0, centre=(160.0, 120.0)):
    """Frames of a mover coming at constant speed: its size ∝ 1 / (TTC0 − t)."""
    for k in range(n):
        t = k / fps
        yield t, scene(size0 * ttc0 / (ttc0 + 1.0 - t), centre)   # TTC at frame k: ttc0 + 1 − t


def test_the_stream_compares_frames_a_lookback_apart_confirms_and_releases():
    cue = ApproachCue(camera=CAM)
    out = [cue.update(f, speed_mps=0.0, t=t) for t, f in _approach(24, size0=50.0, ttc0=2.5)]
    # Nothing measured before a frame 0.25 s back is in the history (10 fps: the fourth frame).
    assert all(r.held for r in out[:3]) and not any(r.held for r in out[3:])
    assert all(r.dt == pytest.approx(0.3) for r in out[3:])
    ttc = np.array([r.ttc_s for r in out[3:]])
    true = 2.5 + 1.0 - np.arange(3, 24) / 10          # 3.2 … 1.2 s
    # A 39-104 px mover growing 10-33 % per comparison: measured errors −11 … +7 %, median 2 %.
    err = np.abs(ttc / true - 1)
    assert np.median(err) < 0.06 and err.max() < 0.25
    measured = np.array([r.measured_obstacle for r in out])
    reported = np.array([r.obstacle for r in out])
    # Reported once min_hits consecutive measurements saw it, and from then on.
    h = ApproachConfig().min_hits
    first = int(np.argmax(reported))
    assert reported.any() and not reported[:first].any() and reported[first:].all()
    assert measured[first - h + 1:first + 1].all() and not measured[first - h]
    assert measured[3:][true < 2.2].all()
    # The mover stops: released after release_s (0.3 s) of clear measurements.
    last = scene(50 * 2.5 / (3.5 - 2.3), (160.0, 120.0))
    after = [cue.update(last, speed_mps=0.0, t=2.4 + k / 10) for k in range(8)]
    assert after[0].obstacle
    assert not after[-1].obstacle and not after[-1].measured_obstacle
    cue.reset()
    assert cue.update(last, speed_mps=0.0, t=10.0).held


def test_the_stream_holds_while_the_drone_moves():
    """Above ``max_speed_mps`` the drone's own travel expands the background: nothing measured, verdict held."""
    cue = ApproachCue(camera=CAM)
    frames = list(_approach(18, ttc0=2.0))   # TTC 3 s at first, 1.3 s at the end
    for t, f in frames[:10]:
        r = cue.update(f, speed_mps=0.0, t=t)
    assert r.obstacle
    for t, f in frames[10:13]:
        r = cue.update(f, speed_mps=0.5, t=t)
        assert r.held and r.obstacle and len(r.pixels) == 0
    # Measuring again once a frame 0.25 s back (here 0.3 s: 10 fps) was taken still.
    res = [cue.update(f, speed_mps=0.05, t=t) for t, f in frames[13:]]
    assert [r.held for r in res] == [True, True, True, False, False]
    assert res[-1].obstacle and res[-1].measured_obstacle


def test_the_tello_resolution_gives_the_verdicts_of_the_working_one():
    big = ApproachCue()
    small = ApproachCue()
    for t, f in _approach(12):
        rs = small.update(f, t=t)
        rb = big.update(cv2.resize(f, (960, 720), interpolation=cv2.INTER_CUBIC), t=t)
        assert rb.obstacle == rs.obstacle and rb.held == rs.held
        if not rs.held:
            assert rb.ttc_s == pytest.approx(rs.ttc_s, rel=0.1)
            np.testing.assert_allclose(rb.foe, (np.asarray(rs.foe) + 0.5) * 3 - 0.5, atol=6.0)   # input pixels
    assert big.camera is not None and big.camera.shape == (720, 960)


def test_fused_perception_ors_in_the_approach_cue():
    """``fused_perception(..., approach=cue)``: the depth model, the motion cue (blind while hovering) or the
    time-to-contact cue; without ``approach`` the fusion is as before."""
    from types import SimpleNamespace

    from fastobstacle.obstacles.decision import Perception, Stamped
    from fastobstacle.obstacles.fusion import FusedDetail, fused_perception
    from fastobstacle.obstacles.parallax import MotionParallax

    class Clear:
        def detect(self, image, *, color=None):
            return SimpleNamespace(obstacle=False, score=0.0, timings_ms={"total": 1.0})

    with_ttc = fused_perception(Clear(), MotionParallax(camera=CAM), lambda: 0.0, approach=ApproachCue(camera=CAM))
    without = fused_perception(Clear(), MotionParallax(camera=CAM), lambda: 0.0)
    outs = [(with_ttc(Stamped(f, t, k)), without(Stamped(f, t, k))) for k, (t, f) in enumerate(_approach(20, ttc0=2.0))]
    assert all(isinstance(o, Perception) and isinstance(o.detail, FusedDetail) for pair in outs for o in pair)
    assert not any(b.obstacle for _, b in outs) and all(b.detail.approach is None for _, b in outs)
    assert outs[-1][0].obstacle and not outs[0][0].obstacle
    assert outs[-1][0].detail.approach.obstacle and not outs[-1][0].detail.parallax.obstacle
    assert set(outs[-1][0].detail.timings_ms) == {"monocular", "parallax", "approach", "total"}
    assert set(outs[-1][1].detail.timings_ms) == {"monocular", "parallax", "total"}


def test_plot_marks_the_group():
    centre = (160.0, 120.0)
    a = scene(50, centre)
    r = time_to_contact(a, expanded(50, centre, 1.15, centre), DT, CAM)
    img = r.plot(a)
    assert img.shape == a.shape and img.dtype == np.uint8
    red = (img[..., 2] == 255) & (img[..., 1] == 0) & (img[..., 0] == 0)
    assert red.sum() > 50
    assert ApproachResult.unmeasured(False).plot(a).shape == a.shape


def test_bad_input_is_named():
    a = scene(50, (160, 120))
    with pytest.raises(TypeError, match="previous"):
        time_to_contact([[0]], a, DT, CAM)   # type: ignore[arg-type]
    with pytest.raises(TypeError, match="current"):
        time_to_contact(a, a.astype(np.float32), DT, CAM)
    with pytest.raises(InvalidInputError, match="current"):
        time_to_contact(a, a[:100], DT, CAM)
    with pytest.raises(InvalidInputError, match="camera"):
        time_to_contact(a, a, DT, Pinhole.from_fov(82.6, 640, 480))
    with pytest.raises(InvalidInputError, match="previous"):
        time_to_contact(a[:4, :4], a[:4, :4], DT, CAM)
    for dt in (0.0, -0.1, float("nan")):
        with pytest.raises(InvalidInputError, match="dt"):
            time_to_contact(a, a, dt, CAM)
    with pytest.raises(TypeError, match="config"):
        time_to_contact(a, a, DT, CAM, {"max_ttc_s": 2})   # type: ignore[arg-type]
    for bad in (dict(max_ttc_s=0), dict(lookback_s=-1), dict(min_outward=1.5), dict(min_points=2), dict(min_hits=0),
                dict(foe_margin=-0.1), dict(path_roi=(0.5, 0.4, 0.3, 0.7)), dict(path_roi=(0.1, 0.2)),
                dict(working_width=-1), dict(corner_quality=1.0), dict(release_s=float("nan"))):
        with pytest.raises(InvalidInputError, match=next(iter(bad))):
            ApproachConfig(**bad)   # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="history_s"):
        ApproachCue(history_s=0.1)
    cue = ApproachCue()
    cue.update(a, t=1.0)
    with pytest.raises(InvalidInputError, match="t:"):
        cue.update(a, t=1.0)
    with pytest.raises(InvalidInputError, match="speed_mps"):
        cue.update(a, speed_mps=float("nan"), t=2.0)


# ----------------------------------------------------------------------------------------------- simulator

def _judge(flight) -> tuple[bool, bool, str]:
    """(label ever true, cue ever reported, the benchmark's verdict of the cue's raw decisions)."""
    from fastobstacle import sim
    from fastobstacle.eval.flights import _forward_speed, verdict

    cue = ApproachCue()
    times, gt, raw = [], [], []
    for t, frame, label in sim.fly(flight, sim.CameraConfig(320, 240), fps=10):
        times.append(t)
        gt.append(label.obstacle)
        raw.append(cue.update(frame.rgb, speed_mps=_forward_speed(flight.trajectory, t), t=t).obstacle)
    return bool(any(gt)), bool(any(raw)), verdict(np.array(times), np.array(gt), np.array(raw))[0]


def _hover_flights(n: int):
    from fastobstacle import sim
    from fastobstacle.eval.flights import flight_plan

    return [sim.make_flight(c, s) for c, _, s in [p for p in flight_plan(seed=0) if p[0] == "moving_hover"][:n]]


def test_the_benchmarks_movers_cross_and_are_not_flagged():
    """``eval flights``' moving_hover movers all cross the view at a constant depth (in the path, above it or
    beyond reach): none comes at the camera, so the cue must stay quiet — and it is blind to the crossing ones
    that the corridor labels (what it cannot see, stated). Plan seed 0, the first 10: 6 labelled, 0 flagged
    (the first 16: 10 labelled, 0 flagged)."""
    pytest.importorskip("mujoco")
    flagged = labelled = 0
    for f in _hover_flights(10):
        gt, fired, _ = _judge(f)
        flagged += fired
        labelled += gt
    assert labelled >= 4          # crossing the corridor: in the labels, not in the cue's reach
    assert flagged <= 1


def test_the_simulators_movers_coming_at_the_camera_are_flagged():
    """The same flights (room, lights, clutter, mover's speed 0.6–1.2 m/s), the mover rerouted to come at the
    hovering drone from 4 m: along the path (y = 0 and −0.05 m: into the corridor, labelled) or beside it
    (y = 0.9 and −1.0 m: its near edge 0.7–0.8 m off the axis, never labelled). Judged as ``eval flights``
    judges a mode (0.5 s debouncing, ±0.5 s slack). Measured on plan seed 0's first 8: the 4 into the
    corridor flagged and correct, none of the 4 beside flagged (the first 16: 8 of 8 and 0 of 8); stated with
    one of slack each way."""
    pytest.importorskip("mujoco")
    from fastobstacle import sim

    into = beside = correct = 0
    n_into = n_beside = 0
    for k, f in enumerate(_hover_flights(8)):
        y = (0.0, 0.9, -0.05, -1.0)[k % 4]
        mover = next(o for o in f.scene.obstacles if o.name == "mover")
        assert mover.path is not None
        path = sim.Path(((4.6, y, 0.9), (0.75, y, 0.9)), speed=mover.path.speed, mode="once", delay=0.5)
        obstacles = tuple(replace(o, path=path) if o.name == "mover" else o for o in f.scene.obstacles)
        gt, fired, v = _judge(replace(f, trajectory=sim.Trajectory.hover((0.4, 0.0, 0.9)), scene=replace(f.scene, obstacles=obstacles)))
        assert gt == (k % 2 == 0), (k, y)    # the labels agree with the routes
        if gt:
            n_into += 1
            into += fired
            correct += v == "correct"
        else:
            n_beside += 1
            beside += fired
    assert into >= n_into - 1 and correct >= n_into - 1
    assert beside <= 1


def test_eval_flights_mode_ors_in_the_cue(monkeypatch):
    """``eval flights --modes model+motion+ttc-path``: ``model+motion-path`` OR the cue, frame by frame. One
    moving_hover flight of the plan with its mover rerouted at the camera (``sim.make_flight`` patched in this
    process): the new mode flags it and is judged correct; its frames and ground truth are the other mode's."""
    pytest.importorskip("mujoco")
    from fastobstacle import sim
    from fastobstacle.eval import flights as ef

    plan = [p for p in ef.flight_plan(seed=0) if p[0] == "moving_hover"][:1]
    make = sim.make_flight

    def rerouted(category, seed, **kw):
        f = make(category, seed, **kw)
        mover = next(o for o in f.scene.obstacles if o.name == "mover")
        assert mover.path is not None
        path = sim.Path(((4.6, 0.0, 0.9), (0.75, 0.0, 0.9)), speed=mover.path.speed, mode="once", delay=0.5)
        obstacles = tuple(replace(o, path=path) if o.name == "mover" else o for o in f.scene.obstacles)
        return replace(f, scene=replace(f.scene, obstacles=obstacles))

    monkeypatch.setattr(sim, "make_flight", rerouted)
    res = ef.evaluate_flights(plan, modes=("model+motion-path", "model+motion+ttc-path"), threads=1)
    fused, ttc = res["verdicts"]
    assert ttc["mode"] == "model+motion+ttc-path" and ttc["frames"] == fused["frames"]
    assert ttc["potential_collision"] and ttc["verdict"] == "correct" and ttc["detected_events"] >= 1
    assert ttc["missed_events"] <= fused["missed_events"]
    assert "model+motion+ttc" in ef.SOURCES and "model+motion+ttc-path" not in ef.DEFAULT_MODES
    ef.check_modes(("model+motion+ttc-center",))
    with pytest.raises(InvalidInputError, match="model\\+motion\\+ttc-"):
        ef.check_modes(("ttc-path",))
