"""FakeTello's kinematics, its poses and collisions, and the simplest world."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol
from fastobstacle._validate import check_positive


@dataclass(frozen=True)
class Pose:
    """Where the camera is: position (m, world frame), yaw (degrees, clockwise positive), pitch and roll
    (degrees, nose down and right wing down negative)."""

    x: float
    y: float
    z: float
    yaw: float
    pitch: float = 0.0
    roll: float = 0.0

    @property
    def position(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.z)


@dataclass(frozen=True)
class Kinematics:
    """A snapshot of the simulated drone."""

    pose: Pose
    #: World-frame velocity, m/s.
    velocity: tuple[float, float, float]
    #: Yaw rate, degrees per second (clockwise positive).
    yaw_rate: float
    #: "landed", "taking_off", "flying", "landing" or "crashed".
    mode: str
    battery: float
    #: Seconds the motors have run.
    motor_time: float
    #: The last accepted rc command (right, forward, up, clockwise).
    rc: tuple[int, int, int, int]

    @property
    def flying(self) -> bool:
        return self.mode in ("taking_off", "flying", "landing")


class World(Protocol):
    """What FakeTello needs from a simulated world."""

    def collides(self, position: tuple[float, float, float]) -> bool: ...


@dataclass(frozen=True)
class BoxRoom:
    """An empty box room with its floor at z = 0: x from 0 to ``length``, y from −width/2 to width/2.
    The drone (a sphere of ``drone_radius``) collides with the walls and the ceiling; the floor is where
    it lands, which is not a collision."""

    length: float = 7.2
    width: float = 4.0
    height: float = 3.0
    drone_radius: float = 0.1

    def __post_init__(self) -> None:
        for name in ("length", "width", "height"):
            check_positive(getattr(self, name), name)
        check_positive(self.drone_radius, "drone_radius", allow_zero=True)

    def collides(self, position: tuple[float, float, float]) -> bool:
        x, y, z = position
        r = self.drone_radius
        return not (r <= x <= self.length - r and abs(y) <= self.width / 2 - r and z <= self.height - r)


@dataclass(frozen=True)
class Collision:
    time: float
    position: tuple[float, float, float]
