"""Speed of the simulated world: RGB + metric depth frames per second at 320×240 (the target: ≥ 25 fps on the
development machine, software rendering), plus segmentation, labels and LiDAR scans.

    python benches/bench_sim.py [--frames 200] [--size 320x240] [--seeds 0 1 2]

Each scene is a random room (textures, lights, obstacles) with the ego drone flying a straight line through
it, so every frame re-renders a moving view. Times are medians over the frames of each scene; fps = 1 / median.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np

from fastobstacle import sim  # sets MUJOCO_GL before mujoco loads


def _median_ms(fn, n: int) -> float:
    times = []
    for k in range(n):
        t0 = time.perf_counter()
        fn(k)
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1000.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--size", default="320x240")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = ap.parse_args()
    w, h = (int(v) for v in args.size.split("x"))
    import mujoco
    from OpenGL import GL

    cam = sim.CameraConfig(w, h)
    print(f"mujoco {mujoco.__version__}, MUJOCO_GL={os.environ.get('MUJOCO_GL')}, {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} CPUs, image {w}×{h}, {args.frames} frames per scene")
    rows = []
    for seed in args.seeds:
        scene = sim.random_scene(seed, target=True)
        t0 = time.perf_counter()
        world = sim.World(scene, cam)
        world.render()  # the first draw compiles shaders and uploads textures
        build_ms = (time.perf_counter() - t0) * 1000.0
        if seed == args.seeds[0]:
            print(f"OpenGL: {GL.glGetString(GL.GL_RENDERER).decode()} — {GL.glGetString(GL.GL_VERSION).decode()}")
        L = scene.room.length

        def move(k: int) -> None:
            world.set_time(k / 30.0)
            world.set_ego((0.3 + (L - 0.6) * k / args.frames, 0.0, 1.0), yaw=0.0)

        rgbd = _median_ms(lambda k: (move(k), world.render()), args.frames)
        rgb_only = _median_ms(lambda k: (move(k), world.render(depth=False)), args.frames // 2)
        seg = _median_ms(lambda k: (move(k), world.render(depth=False, segmentation=True)), args.frames // 4)
        lab = _median_ms(lambda k: (move(k), sim.corridor(world, 1.5)), args.frames // 4)
        lidar = {}
        for pattern in ("16x900", "32x1024", "64x2048"):
            sensor = sim.Lidar(world, sim.LidarConfig.preset(pattern))
            lidar[pattern] = _median_ms(lambda k: (move(k), sensor.scan()), 10)
        world.close()
        rows.append((seed, len(scene.obstacles), len(scene.lights), build_ms, rgbd, rgb_only, seg, lab, lidar))

    print(f"{'scene':>5} {'obst':>4} {'lights':>6} {'build ms':>8} {'RGB+D ms':>8} {'fps':>6} {'RGB ms':>7} {'+seg ms':>7} "
          f"{'corr ms':>7} {'16x900':>7} {'32x1024':>7} {'64x2048':>7}")
    for seed, n_ob, n_li, build_ms, rgbd, rgb_only, seg, lab, lidar in rows:
        print(f"{seed:>5} {n_ob:>4} {n_li:>6} {build_ms:>8.0f} {rgbd:>8.2f} {1000 / rgbd:>6.1f} {rgb_only:>7.2f} {seg:>7.2f} "
              f"{lab:>7.2f} {lidar['16x900']:>7.2f} {lidar['32x1024']:>7.2f} {lidar['64x2048']:>7.2f}")
    fps = [1000 / r[4] for r in rows]
    print(f"RGB + depth at {w}×{h}: median {np.median(fps):.1f} fps (worst scene {min(fps):.1f}); target ≥ 25 fps: "
          f"{'met' if min(fps) >= 25 else 'NOT met'}")


if __name__ == "__main__":
    main()
