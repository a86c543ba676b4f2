"""The soak test: many frames through the whole loop, memory and drops sampled as it runs."""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path
from collections.abc import Callable
import numpy as np
from fastobstacle._validate import check_int
from fastobstacle.obstacles.algorithm1 import ObstacleDetector
from fastobstacle.runtime.pipeline.loop import Pipeline
from fastobstacle.runtime.tello.controller import TelloController
from fastobstacle.runtime.pipeline.sources import TelloSource
from fastobstacle.runtime.recorder import FlightRecorder
from fastobstacle.obstacles.decision import Perceive, Perception
from fastobstacle.obstacles.fusion import link_perception
from fastobstacle.obstacles.decision import Stamped
from fastobstacle.obstacles.config import obstacle_config

log = logging.getLogger(__name__)


# ------------------------------------------------------------------------------------------------ soak

def _rss_bytes() -> int:
    """Resident set size of this process (Linux /proc; 0 elsewhere)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def soak(frames: int = 10_000, *, out: Path | None = None, fps: float = 30.0, sample_every: int = 500,
         perception: str = "model", threads: int = 1, progress: Callable[[dict], object] | None = None) -> dict:
    """The whole loop — FakeTello (HorizonRenderer video, H.264), the real djitellopy through TelloLink, the
    pipeline with the depth model and Algorithm 1, the recorder — hovering until ``frames`` frames were
    captured. Samples RSS and tracemalloc's traced Python memory every ``sample_every`` frames; the verdict
    compares the second half's growth with the first sample after warm-up."""
    import tracemalloc

    from fastobstacle.runtime.tello.link import TelloLink, TelloLinkConfig
    from fastobstacle.runtime.fake_tello.server import FakeTello
    from fastobstacle.runtime.fake_tello.config import FakeTelloConfig

    check_int(frames, "frames", min=100)
    # FakeTello keeps a log of received commands; a short one, so that the soak measures the flight code.
    # Ports 0: the system's choice, held from the bind on (the link names its own to FakeTello with ``port``).
    fake = FakeTello(FakeTelloConfig(command_port=0, state_port=0, video_port=0,
                                     video_size=(320, 240), fps=fps, received_log=500)).start()
    tracemalloc.start()
    samples: list[dict] = []
    try:
        fc = fake.config
        with TelloLink(TelloLinkConfig(host="127.0.0.1", command_port=fake.command_port, state_port=fc.state_port,
                                       video_port=fc.video_port)) as link:
            link.streamon()
            fake.reset(position=(2.0, 0.0, 0.9), yaw=0.0)
            ocfg = obstacle_config("path")
            if perception == "model":
                from fastobstacle.depth.model import DepthModel
                from fastobstacle.obstacles.monocular import MonocularObstacleDetector

                # The flying default: depth model and motion cue (hovering, the cue holds its verdict).
                perceive: Perceive = link_perception(MonocularObstacleDetector(DepthModel.default(threads=threads), ocfg), link)
            else:   # "algorithm1": Algorithm 1 on a fixed depth map, to soak the loop without the model's cost
                det = ObstacleDetector(ocfg)
                depth = np.full((240, 320), 3.0, np.float32)

                def perceive(frame: Stamped) -> Perception:
                    return Perception.of(det.detect(depth))
            rec = FlightRecorder(out, "soak", fps=fps, config=ocfg) if out is not None else None
            pipe = Pipeline(TelloSource(link), perceive, TelloController(link), lambda t: (0, 0, 0, 0),
                            on_record=rec.record if rec else None, on_frame=rec.frame if rec else None,
                            on_command=rec.command if rec else None)
            t0 = time.monotonic()
            pipe.start()
            next_sample = 0
            try:
                while pipe.stats.frames_captured < frames:
                    time.sleep(0.2)
                    n = pipe.stats.frames_captured
                    if n >= next_sample:
                        cur, _peak = tracemalloc.get_traced_memory()
                        samples.append({"frames": n, "t_s": round(time.monotonic() - t0, 1), "rss_mb": round(_rss_bytes() / 2**20, 2),
                                        "traced_mb": round(cur / 2**20, 3), "processed": pipe.stats.frames_processed})
                        next_sample += sample_every
                        if progress:
                            progress(samples[-1])
                    if time.monotonic() - t0 > frames / fps * 3 + 60:
                        log.warning("soak: the stream is too slow; stopping at %d frames", n)
                        break
            finally:
                stats = pipe.stop()
                if rec:
                    rec.close()
                video_dropped = rec.video_frames_dropped if rec else 0
                health = pipe.health()
            cur, _ = tracemalloc.get_traced_memory()
            samples.append({"frames": stats.frames_captured, "t_s": round(time.monotonic() - t0, 1),
                            "rss_mb": round(_rss_bytes() / 2**20, 2), "traced_mb": round(cur / 2**20, 3),
                            "processed": stats.frames_processed})
    finally:
        tracemalloc.stop()
        fake.stop()
    # Warm-up (model session, decoder, encoder buffers) is over after the first fifth.
    base = samples[min(len(samples) - 1, max(1, len(samples) // 5))]
    mid = samples[len(samples) // 2]
    last = samples[-1]
    return {"frames_captured": stats.frames_captured, "frames_processed": stats.frames_processed,
            "frames_dropped": stats.frames_dropped, "perception_errors": stats.perception_errors,
            "faults": stats.faults, "video_frames_dropped": video_dropped,
            "thread_errors": {t.name: t.errors for t in health.threads},
            "latency_mean_ms": round(stats.latency_mean_ms, 2), "latency_max_ms": round(stats.latency_max_ms, 2),
            "rss_mb": {"after_warmup": base["rss_mb"], "middle": mid["rss_mb"], "end": last["rss_mb"],
                       "growth_after_warmup": round(last["rss_mb"] - base["rss_mb"], 2),
                       "growth_second_half": round(last["rss_mb"] - mid["rss_mb"], 2)},
            "traced_mb": {"after_warmup": base["traced_mb"], "middle": mid["traced_mb"], "end": last["traced_mb"],
                          "growth_after_warmup": round(last["traced_mb"] - base["traced_mb"], 3),
                          "growth_second_half": round(last["traced_mb"] - mid["traced_mb"], 3)},
            "samples": samples}
