"""FakeTello: a Tello drone on 127.0.0.1 that the real djitellopy (and :class:`fastobstacle.tello.TelloLink`)
talks to, with kinematics, H.264 video and fault injection.

It speaks the SDK as SPEC §4 describes:

- commands arrive as UDP datagrams on ``127.0.0.1:command_port``; each gets exactly one reply (``ok``,
  ``error …`` or a value), sent back to the sender's address; ``rc`` gets none; before ``command`` (SDK
  mode) nothing is answered, as on the drone;
- once ``command`` was received, a state line goes to the client's ``state_port`` at ``state_hz`` in the
  drone's exact format (integers as integers);
- after ``streamon``, raw H.264 Annex-B (libx264 through PyAV: ``tune=zerolatency``, no B-frames, SPS/PPS
  repeated before every key frame, a key frame every ``keyframe_interval`` frames so a late decoder
  starts) goes to the client's ``video_port`` in datagrams of at most 1460 bytes;
- after ``auto_land_s`` (15 s on the drone) without any command, including ``rc``, it lands by itself.

Value replies are plain integers wherever djitellopy parses them as ints (``battery?``, ``height?`` in cm,
``time?`` in s, ``speed?``, ``temp?``, ``baro?``) and ``tof?`` is ``NNNmm`` as djitellopy expects; drone
firmwares differ in units and suffixes there.

Kinematics (world frame: x forward at yaw 0, y left, z up, metres; yaw in degrees, clockwise positive as
the drone reports it). ``rc a b c d`` (each −100…100: right, forward, up, clockwise) sets a target velocity
of ``v/100 × max_speed`` in the body frame; the drone follows with a first-order lag,
``dv/dt = (v_target − v) / tau``. Defaults: rc 100 ≈ 3 m/s horizontally (tau 0.4 s: 63 % of a step after
0.4 s, 95 % after 1.2 s), 1 m/s vertically (tau 0.3 s), 90 °/s of yaw (tau 0.2 s) — close to a Tello in
its normal (not sport) mode. Pitch and roll are the tilt that the horizontal acceleration needs
(``atan(a / g)``), nose down negative. ``takeoff`` climbs to ``takeoff_height_m`` and answers ``ok`` when
there; ``land`` descends and answers when down; ``emergency`` stops the motors at once.

The pose is exposed (:meth:`FakeTello.kinematics`) and two hooks let a simulator take over the world:
``render(pose) -> RGB uint8 H×W×3`` makes the video frames (default: :class:`HorizonRenderer`, a sky with
bearing marks over a checkered floor, seen from the pose), and ``world.collides(position) -> bool``
decides collisions (default: :class:`BoxRoom`). A collision cuts the motors; the drone drops to the floor
and the event is recorded in :attr:`FakeTello.collisions`.

Faults (:class:`Faults`, changeable while running with :meth:`FakeTello.set_faults`): a probability of
dropping each reply and each state packet (seeded, so a run is repeatable), a delay before every reply,
a video freeze (no datagrams; the stream resumes with a key frame), the replies to chosen commands dropped
(``drop_replies_to=("land",)``: carried out, never answered), chosen commands answered ``error`` and not
carried out (``error_replies_to``), and a link that is down (``link_down``: nothing is carried out, answered
or sent, so the drone's own auto-land takes over).

Ports: ``state_port`` / ``video_port`` 0 mean "not known yet": nothing is sent until the client names its
ports with ``port <state> <video>``, so a client binds its sockets at port 0 and keeps them (no port is picked
by binding, closing and binding again).

The server binds 127.0.0.1 only; there is no option for another address.
"""

from fastobstacle._lazy import attach

_EXPORTS = {
    "config": ".config",
    "LOOPBACK": ".config",
    "DEFAULT_COMMAND_PORT": ".config",
    "MAX_VIDEO_DATAGRAM": ".config",
    "GRAVITY": ".config",
    "Faults": ".config",
    "FakeTelloConfig": ".config",
    "physics": ".physics",
    "Pose": ".physics",
    "Kinematics": ".physics",
    "World": ".physics",
    "BoxRoom": ".physics",
    "Collision": ".physics",
    "server": ".server",
    "FakeTello": ".server",
    "video": ".video",
    "HorizonRenderer": ".video",
}

__getattr__, __dir__, __all__ = attach(__name__, _EXPORTS)
