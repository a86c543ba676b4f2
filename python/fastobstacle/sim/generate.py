"""Seeded random scenes: rooms of several sizes, SPEC §8's obstacles, furniture, walls with doors and
windows, textures (procedural and photographs) and lights.

Every function takes a ``numpy.random.Generator`` or an integer seed and draws only from it, so the same
seed gives the same :class:`~fastobstacle.sim.scene.Scene` (and the same MJCF, and the same pictures).
"""

from __future__ import annotations

import math

import numpy as np

from fastobstacle.sim.scene import (Light, Obstacle, Opening, Part, Path, Room, Scene, box, chair, field_test_box,
                                    pillar, quadrotor, shelf, table, tall_object, valley, wall)
from fastobstacle.sim.textures import random_spec


def as_rng(seed: int | np.random.Generator) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed: expected an integer or a numpy Generator, got {type(seed).__name__}")
    return np.random.default_rng(int(seed))


def random_room(rng: np.random.Generator, *, lab_share: float = 0.4) -> Room:
    """The paper's lab (share ``lab_share``) or a room of another size, with random surface textures."""
    kw = dict(floor_texture=random_spec(rng), wall_texture=random_spec(rng),
              ceiling_texture=None if rng.random() < 0.5 else random_spec(rng, photo_share=0.0))
    if rng.random() < lab_share:
        return Room.lab(**kw)
    return Room(length=float(rng.uniform(4.0, 14.0)), width=float(rng.uniform(3.0, 9.0)),
                height=float(rng.uniform(2.2, 4.0)), **kw)


def random_lights(rng: np.random.Generator, room: Room, *, max_lights: int = 3) -> tuple[Light, ...]:
    """1..max_lights ceiling spots of random colour temperature and strength; the first casts shadows."""
    n = int(rng.integers(1, max_lights + 1))
    lights = []
    for i in range(n):
        warm = rng.uniform(-0.1, 0.1)
        level = rng.uniform(0.35, 0.8)
        pos = (float(rng.uniform(0.1, 0.9) * room.length), float(rng.uniform(-0.4, 0.4) * room.width), room.height - 0.05)
        d = (float(rng.uniform(-0.3, 0.3)), float(rng.uniform(-0.3, 0.3)), -1.0)
        lights.append(Light(pos, d, (level + warm, level, level - warm), castshadow=(i == 0)))
    return tuple(lights)


def _free(spot: tuple[float, float], radius: float, taken: list[tuple[float, float, float]]) -> bool:
    return all(math.hypot(spot[0] - x, spot[1] - y) > radius + r for x, y, r in taken)


def random_obstacles(rng: np.random.Generator, room: Room, n: int, *, keep_clear: list[tuple[float, float, float]] | None = None,
                     prefix: str = "ob") -> tuple[Obstacle, ...]:
    """``n`` static obstacles of SPEC §8's kinds and furniture, placed without overlap and outside the
    ``keep_clear`` discs ``(x, y, radius)``."""
    taken = list(keep_clear or [])
    out: list[Obstacle] = []
    kinds = ("box75", "box80", "tall", "valley", "pillar", "table", "shelf", "chair", "box_any")
    tries = 0
    while len(out) < n and tries < 40 * max(n, 1):
        tries += 1
        kind = kinds[int(rng.integers(len(kinds)))]
        r = {"valley": 0.85, "table": 0.75, "shelf": 0.6, "pillar": 0.35}.get(kind, 0.45)
        x = float(rng.uniform(r + 0.1, room.length - r - 0.1))
        y = float(rng.uniform(-room.width / 2 + r + 0.1, room.width / 2 - r - 0.1)) if room.width / 2 > r + 0.1 else 0.0
        if not _free((x, y), r, taken):
            continue
        taken.append((x, y, r))
        name = f"{prefix}{len(out)}"
        yaw = float(rng.uniform(-math.pi, math.pi))
        tex = random_spec(rng)
        if kind == "box75":
            ob = field_test_box(name, (x, y), "60x50x75", yaw=yaw, texture=tex)
        elif kind == "box80":
            ob = field_test_box(name, (x, y), "60x40x80", yaw=yaw, texture=tex)
        elif kind == "tall":
            ob = tall_object(name, (x, y), width=float(rng.uniform(0.3, 0.6)), yaw=yaw, texture=tex)
        elif kind == "valley":
            ob = valley(name, (x, y), yaw=float(rng.uniform(-0.4, 0.4)), height=float(rng.uniform(0.8, 1.6)), texture=tex)
        elif kind == "pillar":
            ob = pillar(name, (x, y), radius=float(rng.uniform(0.12, 0.3)), height=room.height, texture=tex)
        elif kind == "table":
            ob = table(name, (x, y), yaw=yaw, texture=tex)
        elif kind == "shelf":
            ob = shelf(name, (x, y), size=(0.4, 1.0, float(min(1.9, room.height - 0.1))), yaw=yaw, texture=tex)
        elif kind == "chair":
            ob = chair(name, (x, y), yaw=yaw, texture=tex)
        else:
            size = tuple(float(v) for v in rng.uniform([0.2, 0.2, 0.2], [0.8, 0.8, 1.5]))
            ob = box(name, (x, y), size, yaw=yaw, texture=tex)  # type: ignore[arg-type]
        out.append(ob)
    return tuple(out)


def random_partition(rng: np.random.Generator, room: Room, x: float, *, name: str = "partition") -> Obstacle:
    """A wall across the room at ``x`` with a window (with or without a pane) and a door (open or closed)."""
    w = room.width
    win_w = float(rng.uniform(0.6, min(1.6, w * 0.35)))
    door_w = float(rng.uniform(0.8, 1.0))
    win_c = float(rng.uniform(win_w / 2 + 0.1, w / 2 - 0.1))
    door_c = float(rng.uniform(w / 2 + door_w / 2 + 0.1, w - door_w / 2 - 0.1))
    bottom = float(rng.uniform(0.5, 0.9))
    top = float(min(room.height - 0.1, bottom + rng.uniform(0.6, 1.2)))
    openings = [Opening("window", win_c, win_w, bottom, top, fill=bool(rng.random() < 0.7)),
                Opening("door", door_c, door_w, 0.0, float(min(2.0, room.height - 0.05)), fill=bool(rng.random() < 0.5))]
    if rng.random() < 0.5:
        openings = [Opening(o.kind, w - o.center, o.width, o.bottom, o.top, o.fill) for o in openings]
    return wall(name, (x, w / 2), (x, -w / 2), height=room.height, openings=tuple(openings), texture=random_spec(rng))


def random_scene(seed: int | np.random.Generator, *, n_obstacles: tuple[int, int] = (3, 9), partition_share: float = 0.3,
                 target: bool = False, room: Room | None = None) -> Scene:
    """A random room with static obstacles (and sometimes a partition wall with a door and a window; with
    ``target=True`` a quadrotor named ``"target"`` hovers somewhere in it)."""
    rng = as_rng(seed)
    room = random_room(rng) if room is None else room
    n = int(rng.integers(n_obstacles[0], n_obstacles[1] + 1))
    obstacles = list(random_obstacles(rng, room, n))
    if rng.random() < partition_share and room.length > 4.0:
        obstacles.append(random_partition(rng, room, float(rng.uniform(0.4, 0.7) * room.length)))
    if target:
        obstacles.append(quadrotor("target", (float(rng.uniform(1, room.length - 1)), float(rng.uniform(-0.4, 0.4) * room.width),
                                              float(rng.uniform(0.5, room.height - 0.4))), yaw=float(rng.uniform(-math.pi, math.pi))))
    return Scene(room=room, obstacles=tuple(obstacles), lights=random_lights(rng, room),
                 seed=int(rng.integers(2**31)), ambient=float(rng.uniform(0.15, 0.4)))


def footprint_discs(scene: Scene, *, max_part_size: float = math.inf) -> list[tuple[float, float, float]]:
    """The static obstacles' parts as ``(x, y, radius)`` bounding discs on the floor plan; parts longer than
    ``max_part_size`` in plan (a partition wall, whose disc would cover the room) are left out."""
    discs = []
    for ob in scene.obstacles:
        if ob.mocap:
            continue
        c, s = math.cos(ob.yaw), math.sin(ob.yaw)
        for p in ob.parts:
            if max(p.size[0], p.size[1]) > max_part_size:
                continue
            px = ob.position[0] + c * p.pos[0] - s * p.pos[1]
            py = ob.position[1] + s * p.pos[0] + c * p.pos[1]
            discs.append((px, py, math.hypot(p.size[0], p.size[1]) / 2))
    return discs


def random_free_pose(rng: np.random.Generator, scene: Scene, *, margin: float = 0.35, z: tuple[float, float] = (0.5, 1.6),
                     tries: int = 200) -> tuple[np.ndarray, float]:
    """A camera position inside the room at least ``margin`` metres from every obstacle's footprint, and a
    yaw. Footprints are judged by the obstacle's parts' bounding discs."""
    room = scene.room
    discs = footprint_discs(scene)
    for _ in range(tries):
        x = float(rng.uniform(margin, room.length - margin))
        y = float(rng.uniform(-room.width / 2 + margin, room.width / 2 - margin))
        if _free((x, y), margin, discs):
            zz = float(rng.uniform(z[0], min(z[1], room.height - margin)))
            return np.array([x, y, zz]), float(rng.uniform(-math.pi, math.pi))
    raise RuntimeError(f"no free camera pose found in {tries} tries (scene too crowded)")


def mover(name: str, start: tuple[float, float, float], end: tuple[float, float, float], *, speed: float = 0.8,
          size: tuple[float, float, float] = (0.4, 0.4, 0.4), texture: str | None = "stripes", delay: float = 0.0) -> Obstacle:
    """A box moving back and forth between ``start`` and ``end`` (its centre; a mocap body)."""
    return Obstacle(name, "mover", start, (Part("box", (0, 0, 0), size, texture=texture),),
                    path=Path((start, end), speed=speed, mode="pingpong", delay=delay))


__all__ = ["as_rng", "mover", "random_free_pose", "random_lights", "random_obstacles",
           "random_partition", "random_room", "random_scene"]
