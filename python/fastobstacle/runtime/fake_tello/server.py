"""FakeTello itself: the UDP server, the SDK parser, the simulated state and the H.264 stream (the package
docstring, :mod:`fastobstacle.runtime.fake_tello`, says what it speaks and how to use it)."""

from __future__ import annotations

import heapq
import logging
import math
import socket
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from fractions import Fraction
import numpy as np
from fastobstacle._extras import require
from fastobstacle.runtime.fake_tello.physics import BoxRoom, Collision, Kinematics, Pose, World
from fastobstacle.runtime.fake_tello.config import FakeTelloConfig, Faults, GRAVITY, LOOPBACK, MAX_VIDEO_DATAGRAM, _STATE_FORMAT
from fastobstacle.runtime.fake_tello.video import HorizonRenderer
from fastobstacle._validate import check_port, check_positive
from fastobstacle._core import InvalidInputError

log = logging.getLogger(__name__)


@dataclass
class _Counters:
    commands: int = 0
    replies_sent: int = 0
    replies_dropped: int = 0
    state_sent: int = 0
    state_dropped: int = 0
    video_frames: int = 0
    video_datagrams: int = 0
    rc_accepted: int = 0
    rc_rejected: int = 0
    keepalives: int = 0
    auto_landings: int = 0
    #: Datagrams that arrived while ``Faults.link_down``.
    ignored: int = 0
    by_command: dict = field(default_factory=dict)


class FakeTello:
    """The simulated drone. Use as a context manager, or :meth:`start` and :meth:`stop`.

    ``with FakeTello(FakeTelloConfig(command_port=0, state_port=9890, video_port=12111)) as drone:`` — then
    point djitellopy or :class:`~fastobstacle.tello.TelloLink` at ``("127.0.0.1", drone.command_port)`` with
    state port 9890 and video port 12111.
    """

    def __init__(self, config: FakeTelloConfig | None = None, *,
                 render: Callable[[Pose], np.ndarray] | None = None, world: World | None = None) -> None:
        self.config = config if config is not None else FakeTelloConfig()
        if not isinstance(self.config, FakeTelloConfig):
            raise TypeError(f"config: expected a FakeTelloConfig, got {type(config).__name__}")
        w, h = self.config.video_size
        self.render = render if render is not None else HorizonRenderer(w, h)
        if not callable(self.render):
            raise TypeError(f"render: expected a callable pose -> image, got {type(render).__name__}")
        self.world = world if world is not None else BoxRoom()
        if not callable(getattr(self.world, "collides", None)):
            raise TypeError(f"world: expected an object with collides(position), got {type(world).__name__}")
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._sock: socket.socket | None = None
        self._out: socket.socket | None = None    # sends state and video
        self._faults = Faults()
        self._reply_rng = np.random.default_rng([self.config.seed, 1])
        self._state_rng = np.random.default_rng([self.config.seed, 2])
        self._pending: list[tuple[float, int, bytes, tuple[str, int]]] = []   # (due, seq, reply, address)
        self._seq = 0
        self.counters = _Counters()
        self.collisions: list[Collision] = []
        #: The newest ``received_log`` command lines received, in order (rc included), with their arrival
        #: time (monotonic). Bounded: rc at 20 Hz would otherwise grow it by ~3 kB/s for as long as it runs.
        self.received: deque[tuple[float, str]] = deque(maxlen=self.config.received_log)
        self._client: str | None = None   # the address that sent "command": state and video go there
        self._streaming = False
        self._reset_flight_state()

    # ---------------------------------------------------------------- public
    @property
    def command_port(self) -> int:
        """The port FakeTello listens on (the system's choice when the config said 0)."""
        if self._sock is None:
            raise RuntimeError("command_port: FakeTello is not running; call start() first")
        return self._sock.getsockname()[1]

    @property
    def address(self) -> tuple[str, int]:
        return (LOOPBACK, self.command_port)

    @property
    def faults(self) -> Faults:
        return self._faults

    def set_faults(self, faults: Faults | None = None, **changes) -> Faults:
        """Replaces the fault settings (``set_faults(reply_delay_s=1.0)``, ``set_faults(Faults())`` clears
        them). Takes effect at once. Returns the new settings."""
        with self._lock:
            new = replace(faults if faults is not None else self._faults, **changes)
            if new != self._faults:
                log.info("FakeTello faults: %s", new)
            self._faults = new
            return new

    def kinematics(self) -> Kinematics:
        with self._lock:
            vx, vy, vz = (float(v) for v in self._vel)
            return Kinematics(pose=self._pose(), velocity=(vx, vy, vz),
                              yaw_rate=self._yaw_rate, mode=self._mode, battery=self._battery,
                              motor_time=self._motor_time, rc=self._rc)

    @property
    def sdk_mode(self) -> bool:
        return self._client is not None

    @property
    def streaming(self) -> bool:
        return self._streaming

    def reset(self, position: tuple[float, float, float] | None = None, yaw: float | None = None) -> None:
        """Puts the drone back on the ground (or at ``position``, flying if z > 0), motors off unless
        flying, battery as configured; the SDK session and the stream go on. For simulators placing the
        drone before a run."""
        with self._lock:
            self._reset_flight_state()
            if position is not None:
                self._pos = np.array([float(v) for v in position], dtype=float)
                if self._pos[2] > 0:
                    self._mode = "flying"
            if yaw is not None:
                self._yaw = float(yaw)

    def start(self) -> FakeTello:
        if self._sock is not None:
            raise RuntimeError("FakeTello is already running")
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((LOOPBACK, self.config.command_port))
        except OSError as exc:
            sock.close()
            raise OSError(exc.errno, f"command_port: cannot bind {LOOPBACK}:{self.config.command_port}: "
                                     f"{exc.strerror}") from None
        sock.settimeout(0.05)   # the receive loop checks for stop() this often
        self._sock = sock
        self._out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._out.bind((LOOPBACK, 0))
        self._stop.clear()
        for name, target in (("commands", self._command_loop), ("physics", self._physics_loop),
                             ("state", self._state_loop), ("video", self._video_loop)):
            t = threading.Thread(target=target, name=f"FakeTello-{name}", daemon=True)
            self._threads.append(t)
            t.start()
        log.info("FakeTello listening on %s:%d", LOOPBACK, self.command_port)
        return self

    def stop(self) -> None:
        """Stops every thread (each waits at most ~0.1 s for the flag) and closes both sockets."""
        self._stop.set()
        for t in self._threads:
            t.join(timeout=5.0)
            if t.is_alive():   # pragma: no cover - would be a bug; say so rather than hang
                log.error("FakeTello thread %s did not stop", t.name)
        self._threads.clear()
        for s in (self._sock, self._out):
            if s is not None:
                s.close()
        self._sock = self._out = None
        with self._lock:
            self._streaming = False
            self._client = None

    def __enter__(self) -> FakeTello:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # ---------------------------------------------------------------- flight state
    def _reset_flight_state(self) -> None:
        cfg = self.config
        self._pos = np.array([cfg.start_position[0], cfg.start_position[1], 0.0])
        self._vel = np.zeros(3)
        self._acc = np.zeros(3)
        self._yaw = float(cfg.start_yaw)
        self._yaw_rate = 0.0
        self._mode = "landed"
        self._rc = (0, 0, 0, 0)
        self._battery = float(cfg.battery_start)
        self._motor_time = 0.0
        self._last_command = time.monotonic()
        self._deferred: tuple[str, tuple[str, int], str] | None = None   # (mode awaited, reply address, command)
        self._start_time = time.monotonic()

    def _pose(self) -> Pose:
        # The tilt that the horizontal acceleration needs, in the body frame.
        yaw = math.radians(self._yaw)
        a_fwd = self._acc[0] * math.cos(yaw) - self._acc[1] * math.sin(yaw)
        a_right = -self._acc[0] * math.sin(yaw) - self._acc[1] * math.cos(yaw)
        pitch = -math.degrees(math.atan2(a_fwd, GRAVITY))
        roll = math.degrees(math.atan2(a_right, GRAVITY))
        return Pose(float(self._pos[0]), float(self._pos[1]), float(self._pos[2]), self._yaw_signed(), pitch, roll)

    def _yaw_signed(self) -> float:
        return (self._yaw + 180.0) % 360.0 - 180.0

    # ---------------------------------------------------------------- commands
    def _command_loop(self) -> None:
        assert self._sock is not None
        sock = self._sock
        while not self._stop.is_set():
            try:
                data, addr = sock.recvfrom(2048)
            except TimeoutError:
                continue
            except OSError as exc:
                if self._stop.is_set():
                    break
                log.debug("FakeTello: receive failed (%s); listening on", exc)   # e.g. an ICMP error
                continue
            try:
                line = data.decode("utf-8").strip()
            except UnicodeDecodeError:
                log.debug("FakeTello: undecodable datagram from %s", addr)
                continue
            reply = self._handle(line, addr)
            if reply is not None:
                self._reply(reply, addr, line.split(" ", 1)[0])

    def _reply(self, text: str, addr: tuple[str, int], command: str = "") -> None:
        with self._lock:
            faults = self._faults
            if command in faults.drop_replies_to or faults.link_down:
                self.counters.replies_dropped += 1
                log.debug("FakeTello: dropped reply %r to %r (fault)", text, command)
                return
            if faults.reply_loss > 0 and self._reply_rng.random() < faults.reply_loss:
                self.counters.replies_dropped += 1
                log.debug("FakeTello: dropped reply %r (fault)", text)
                return
            due = time.monotonic() + faults.reply_delay_s
            self._seq += 1
            heapq.heappush(self._pending, (due, self._seq, text.encode("utf-8"), addr))
        if faults.reply_delay_s == 0:
            self._flush_replies()

    def _flush_replies(self) -> None:
        now = time.monotonic()
        while True:
            with self._lock:
                if not self._pending or self._pending[0][0] > now:
                    return
                _, _, payload, addr = heapq.heappop(self._pending)
                self.counters.replies_sent += 1
            if self._sock is not None:
                try:
                    self._sock.sendto(payload, addr)
                except OSError as exc:   # the client went away; a real drone would not notice either
                    log.debug("FakeTello: reply to %s failed: %s", addr, exc)

    def _handle(self, line: str, addr: tuple[str, int]) -> str | None:
        now = time.monotonic()
        with self._lock:
            self.received.append((now, line))
            if self._faults.link_down:
                self.counters.ignored += 1
                return None
            self.counters.commands += 1
            word, _, rest = line.partition(" ")
            self.counters.by_command[word] = self.counters.by_command.get(word, 0) + 1
            if word == "command":
                if self._client != addr[0]:
                    log.info("FakeTello: SDK mode for %s", addr[0])
                self._client = addr[0]
                self._last_command = now
                return "ok"
            if self._client is None:
                log.debug("FakeTello: %r before 'command' ignored, as the drone does", line)
                return None
            self._last_command = now
            if word in self._faults.error_replies_to:
                log.info("FakeTello: %r answered 'error' (fault)", line)
                return "error"
            if word == "rc":
                self._rc_command(rest)
                return None
            return self._sdk_command(word, rest, addr)

    def _rc_command(self, rest: str) -> None:
        parts = rest.split()
        try:
            values = tuple(int(p) for p in parts)
        except ValueError:
            values = ()
        if len(values) != 4 or any(not -100 <= v <= 100 for v in values):
            # The drone ignores a malformed rc (floats, wrong count, out of range) without a word.
            self.counters.rc_rejected += 1
            log.warning("FakeTello: malformed rc %r ignored", rest)
            return
        self.counters.rc_accepted += 1
        self._rc = values   # type: ignore[assignment]

    def _sdk_command(self, word: str, rest: str, addr: tuple[str, int]) -> str | None:
        cfg = self.config
        k = self._pose()
        height_cm = int(round(k.z * 100))
        if word == "keepalive":
            self.counters.keepalives += 1
            return "ok"
        if word == "takeoff":
            if self._mode != "landed" and self._mode != "crashed":
                return "error"
            if self._battery < cfg.min_takeoff_battery:
                return "error low battery"
            self._mode = "taking_off"
            self._rc = (0, 0, 0, 0)
            self._deferred = ("flying", addr, "takeoff")
            log.info("FakeTello: taking off")
            return None
        if word == "land":
            if self._mode not in ("flying", "taking_off"):
                return "error"
            self._mode = "landing"
            self._deferred = ("landed", addr, "land")
            log.info("FakeTello: landing")
            return None
        if word == "emergency":
            self._cut_motors("emergency")
            return "ok"
        if word == "streamon":
            self._streaming = True
            return "ok"
        if word == "streamoff":
            self._streaming = False
            return "ok"
        if word == "port":
            try:
                state_port, video_port = (int(p) for p in rest.split())
                check_port(state_port, "state_port", allow_zero=False)
                check_port(video_port, "video_port", allow_zero=False)
            except (ValueError, TypeError):
                return "error"
            self.config = replace(self.config, state_port=state_port, video_port=video_port)
            return "ok"
        if word == "speed":
            return "ok"
        values = {
            "battery?": str(int(round(self._battery))),
            "speed?": "100",
            "time?": str(int(self._motor_time)),
            "height?": str(height_cm),
            "temp?": str(self._temperature()[1]),
            "attitude?": f"pitch:{int(round(k.pitch))};roll:{int(round(k.roll))};yaw:{int(round(k.yaw))};",
            "baro?": str(int(round(self._baro()))),
            "tof?": f"{self._tof_cm() * 10}mm",
            "wifi?": "90",
            "sdk?": cfg.sdk_version,
            "sn?": cfg.serial_number,
            "active?": "ok",
        }
        if word in values:
            return values[word]
        return f"unknown command: {word}"

    def _cut_motors(self, why: str) -> None:
        log.warning("FakeTello: motors off (%s)", why)
        self._mode = "crashed" if why == "collision" else "landed"
        self._pos[2] = 0.0
        self._vel[:] = 0.0
        self._acc[:] = 0.0
        self._yaw_rate = 0.0
        self._rc = (0, 0, 0, 0)
        if self._deferred is not None:
            # The awaited take-off or landing will not finish; its one reply is an error.
            _, addr, word = self._deferred
            self._deferred = None
            self._reply("error", addr, word)

    def _temperature(self) -> tuple[int, int]:
        base = 40 + min(self._motor_time / 20.0, 30.0)
        return int(base), int(base) + 2

    def _baro(self) -> float:
        return 100.0 + float(self._pos[2])

    def _tof_cm(self) -> int:
        # The drone's downward time-of-flight sensor reads 10 cm on the ground and above ~8 m.
        return max(10, min(800, int(round(self._pos[2] * 100))))

    # ---------------------------------------------------------------- physics
    def _physics_loop(self) -> None:
        period = 1.0 / self.config.physics_hz
        last = time.monotonic()
        while not self._stop.wait(period):
            now = time.monotonic()
            dt, last = min(now - last, 0.1), now   # a stalled thread does not teleport the drone
            if self.config.realtime:
                self.step(dt)
            else:
                self._flush_replies()

    def step(self, dt: float) -> None:
        """Advances the simulated drone by ``dt`` seconds: what the physics thread does at ``physics_hz``
        when ``realtime`` is on, and what a simulator calls itself (lock-step) when it is off."""
        dt = check_positive(dt, "dt")
        replies = []
        with self._lock:
            self._step(dt, time.monotonic())
            if self._deferred is not None and self._mode == self._deferred[0]:
                replies.append(("ok", self._deferred[1], self._deferred[2]))
                self._deferred = None
        for text, addr, word in replies:
            self._reply(text, addr, word)
        self._flush_replies()

    def _step(self, dt: float, now: float) -> None:
        cfg = self.config
        mode = self._mode
        flying = mode in ("taking_off", "flying", "landing")
        self._battery = max(0.0, self._battery - dt * (cfg.drain_flying_pct_s if flying else cfg.drain_idle_pct_s))
        if not flying:
            return
        self._motor_time += dt
        if mode == "flying" and now - self._last_command > cfg.auto_land_s:
            log.warning("FakeTello: no command for %.1f s: landing by itself", now - self._last_command)
            self.counters.auto_landings += 1
            self._mode = mode = "landing"
        if mode == "flying" and self._battery <= 5.0:
            log.warning("FakeTello: battery at %.0f %%: landing", self._battery)
            self._mode = mode = "landing"
        yaw = math.radians(self._yaw)
        heading = np.array([math.cos(yaw), -math.sin(yaw)])
        right = np.array([-math.sin(yaw), -math.cos(yaw)])
        if mode == "flying":
            a, b, c, d = self._rc
            horiz = (b * heading + a * right) / 100.0 * cfg.max_speed_mps
            target = np.array([horiz[0], horiz[1], c / 100.0 * cfg.max_vertical_mps])
            target_yaw_rate = d / 100.0 * cfg.max_yaw_dps
        else:
            vz = cfg.takeoff_speed_mps if mode == "taking_off" else -cfg.land_speed_mps
            target = np.array([0.0, 0.0, vz])
            target_yaw_rate = 0.0
        # First-order lag toward the target (exact discretisation, stable for any dt).
        tau = np.array([cfg.tau_horizontal_s, cfg.tau_horizontal_s, cfg.tau_vertical_s])
        alpha = 1.0 - np.exp(-dt / tau)
        new_vel = self._vel + (target - self._vel) * alpha
        self._acc = (new_vel - self._vel) / dt if dt > 0 else np.zeros(3)
        if mode != "flying":
            new_vel[2] = target[2]   # take-off and landing run at their set speed
        self._vel = new_vel
        self._yaw_rate += (target_yaw_rate - self._yaw_rate) * (1.0 - math.exp(-dt / cfg.tau_yaw_s))
        self._yaw = (self._yaw + self._yaw_rate * dt) % 360.0
        new_pos = self._pos + self._vel * dt
        if mode == "taking_off" and new_pos[2] >= cfg.takeoff_height_m:
            new_pos[2] = cfg.takeoff_height_m
            self._vel[2] = 0.0
            self._mode = "flying"
            log.info("FakeTello: airborne at %.2f m", new_pos[2])
        elif mode == "landing" and new_pos[2] <= 0.0:
            new_pos[2] = 0.0
            self._vel[:] = 0.0
            self._acc[:] = 0.0
            self._yaw_rate = 0.0
            self._mode = "landed"
            self._rc = (0, 0, 0, 0)
            log.info("FakeTello: landed")
        elif mode == "flying" and new_pos[2] < cfg.min_height_m:
            new_pos[2] = cfg.min_height_m
            self._vel[2] = max(self._vel[2], 0.0)
        self._pos = new_pos
        at = (float(new_pos[0]), float(new_pos[1]), float(new_pos[2]))
        if self._mode in ("flying", "taking_off", "landing") and self.world.collides(at):
            self.collisions.append(Collision(now, at))
            self._cut_motors("collision")

    # ---------------------------------------------------------------- state
    def state_line(self) -> str:
        """The state line the drone would send now."""
        with self._lock:
            k = self._pose()
            yaw = math.radians(self._yaw)
            # Body-frame speeds in dm/s (the drone's unit): x forward, y right, z up.
            vf = self._vel[0] * math.cos(yaw) - self._vel[1] * math.sin(yaw)
            vr = -self._vel[0] * math.sin(yaw) - self._vel[1] * math.cos(yaw)
            templ, temph = self._temperature()
            flying = self._mode in ("taking_off", "flying", "landing")
            # Accelerations in milli-g, as the drone reports them (about −1000 on z at rest).
            agx = self._acc[0] / GRAVITY * 1000 if flying else 0.0
            agy = self._acc[1] / GRAVITY * 1000 if flying else 0.0
            agz = -1000.0 + self._acc[2] / GRAVITY * 1000
            return _STATE_FORMAT % (int(round(k.pitch)), int(round(k.roll)), int(round(k.yaw)),
                                    int(round(vf * 10)), int(round(vr * 10)), int(round(self._vel[2] * 10)),
                                    templ, temph, self._tof_cm(), int(round(self._pos[2] * 100)),
                                    int(round(self._battery)), self._baro(), int(self._motor_time), agx, agy, agz)

    def _state_loop(self) -> None:
        period = 1.0 / self.config.state_hz
        next_due = time.monotonic()
        while not self._stop.is_set():
            next_due += period
            if self._stop.wait(max(0.0, next_due - time.monotonic())):
                break
            with self._lock:
                client = self._client
                port = self.config.state_port
                faults = self._faults
                drop = faults.link_down or (faults.state_loss > 0 and self._state_rng.random() < faults.state_loss)
            if client is None or port == 0:   # port 0: the client has not named its state port yet
                continue
            if drop:
                self.counters.state_dropped += 1
                continue
            try:
                assert self._out is not None
                self._out.sendto(self.state_line().encode("ascii"), (client, port))
                self.counters.state_sent += 1
            except OSError as exc:
                log.debug("FakeTello: state to %s:%d failed: %s", client, port, exc)

    # ---------------------------------------------------------------- video
    def _make_encoder(self):
        av = require("av", "FakeTello's H.264 video", extra="tello")   # PyAV; its wheels carry libx264

        w, h = self.config.video_size
        fps = Fraction(self.config.fps).limit_denominator(1001)
        enc = av.codec.CodecContext.create("libx264", "w")
        enc.width, enc.height = w, h
        enc.pix_fmt = "yuv420p"
        enc.time_base = 1 / fps
        enc.framerate = fps
        enc.gop_size = self.config.keyframe_interval
        enc.max_b_frames = 0
        kf = self.config.keyframe_interval
        # zerolatency: no frame delay and no B-frames; repeat-headers: SPS/PPS before every key frame, so a
        # decoder that joins late starts at the next key frame; no scene-cut key frames, for a steady rate.
        enc.options = {"preset": "ultrafast", "tune": "zerolatency",
                       "x264-params": f"repeat-headers=1:keyint={kf}:min-keyint={kf}:scenecut=0:bframes=0"}
        enc.open()
        return enc

    def _video_loop(self) -> None:
        import av

        period = 1.0 / self.config.fps
        enc = None
        pts = 0
        was_frozen = False
        next_due = time.monotonic()
        try:
            while not self._stop.is_set():
                next_due += period
                if self._stop.wait(max(0.0, next_due - time.monotonic())):
                    break
                now = time.monotonic()
                if next_due < now - 1.0:   # far behind (a stall): skip frames rather than burst them
                    next_due = now
                with self._lock:
                    streaming, client = self._streaming, self._client
                    frozen = self._faults.video_frozen or self._faults.link_down
                    port = self.config.video_port
                    pose = self._pose()
                if not streaming or client is None or port == 0:
                    enc = None   # a new stream starts with a fresh encoder, headers first
                    continue
                if frozen:
                    was_frozen = True
                    continue
                if enc is None:
                    enc = self._make_encoder()
                    pts = 0
                image = self.render(pose)
                w, h = self.config.video_size
                if not (isinstance(image, np.ndarray) and image.dtype == np.uint8 and image.shape == (h, w, 3)):
                    raise InvalidInputError(f"render: expected an RGB uint8 array of shape {(h, w, 3)}, got "
                                     f"{getattr(image, 'dtype', type(image).__name__)} {getattr(image, 'shape', '')}")
                frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format="rgb24").reformat(format="yuv420p")
                frame.pts = pts
                pts += 1
                if was_frozen:
                    frame.pict_type = av.video.frame.PictureType.I   # resume where a decoder can start
                    was_frozen = False
                self._send_video(b"".join(bytes(p) for p in enc.encode(frame)), (client, port))
                self.counters.video_frames += 1
        except Exception:   # a broken renderer must be visible, not a silent dead thread
            log.exception("FakeTello video thread failed")
            raise

    def _send_video(self, payload: bytes, dest: tuple[str, int]) -> None:
        assert self._out is not None
        for i in range(0, len(payload), MAX_VIDEO_DATAGRAM):
            try:
                self._out.sendto(payload[i:i + MAX_VIDEO_DATAGRAM], dest)
                self.counters.video_datagrams += 1
            except OSError as exc:
                log.debug("FakeTello: video to %s failed: %s", dest, exc)
                return
