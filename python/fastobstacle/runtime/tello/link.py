"""TelloLink: a Tello drone through the real djitellopy 2.5, with configurable host and ports, keep-alive,
clamped integer rc, fault detection, reconnect and a shutdown that never hangs (``close()`` waits at most
``shutdown_timeout_s`` behind a command still waiting for its reply).

Ports 0 (``state_port``, ``video_port``): the link binds free ports and keeps them, and names them to the drone
with ``port <state> <video>`` after ``command``; the video socket is then read by the link's
:class:`~fastobstacle.runtime.tello._djitellopy.UdpVideoSource`, which djitellopy's PyAV decoder opens like a
file instead of binding ``udp://@host:port`` itself, and which ends the decoder by end-of-file on close.

Why djitellopy needs care here (SPEC §4). djitellopy 2.5 keeps one module-global UDP socket for every
``Tello``, bound to local port 8889 on all addresses, started together with two receiver threads that run
forever (one of them binds state port 8890 on all addresses). So a simulator on 127.0.0.1:8889 cannot run
beside it, its ports cannot change, and its threads cannot stop. :class:`DjiSockets` takes that part over
before the first ``Tello`` is made, in a few lines and without touching djitellopy's files:

- it binds its own command socket to ``(bind_host, 0)`` — an ephemeral port on 127.0.0.1 for a local
  drone — and stores it as ``djitellopy.tello.client_socket``; setting
  ``djitellopy.tello.threads_initialized = True`` makes ``Tello.__init__`` skip binding 8889 and starting
  its receivers, and every command djitellopy sends (``client_socket.sendto``) leaves from our socket;
- one stoppable receiver thread of ours fills djitellopy's own structures from that socket and from the
  state socket (bound to ``(bind_host, state_port)``): replies go to ``drones[host]['responses']``, where
  ``send_command_with_return`` waits for them, and state lines go through ``Tello.parse_state`` into
  ``drones[host]['state']``. Replies are accepted only from ``(host, command_port)``.

Everything else — sending commands, waiting for replies, ``connect()``, ``send_rc_control``, parsing
state, and video through ``get_frame_read()`` (PyAV on ``udp://@{video_bind}:{video_port}``) — is djitellopy's
own code. Video binds 127.0.0.1 for a local drone: the instance attribute ``VS_UDP_IP`` shadows the class's
``'0.0.0.0'`` that ``get_udp_video_address`` reads.

Stopping djitellopy's frame reader: it checks its stop flag only after decoding a frame, so on a silent
stream it would wait in PyAV forever, holding the video port; the link then sends three black H.264 frames
of its own to 127.0.0.1:video_port (loopback, whatever the drone's address) and the reader ends.

Default host: :data:`TELLO_ADDRESS`, 192.168.10.1, the real drone's address on its own Wi-Fi (used by
``fly --tello``). Tests and simulators pass ``host="127.0.0.1"`` and FakeTello's ports.

Fault detection (each logged once when it starts and once when it ends, and visible in :meth:`TelloLink.health`):

- no state packet for ``state_timeout_s`` (0.5 s = 5 missed packets at 10 Hz): ``state_ok`` is False —
  the link is considered lost; reported at most ``monitor_period_s`` (0.05 s) after the timeout;
- no new video frame for ``video_timeout_s`` (0.5 s) while streaming: ``video_ok`` is False, reported
  within ``video_timeout_s + 2 × monitor_period_s`` of the last frame;
- a command with no reply within ``command_timeout_s`` (whole seconds: djitellopy's type check demands an
  int) raises :class:`TelloTimeout`; the SDK has no sequence numbers and djitellopy takes the first reply
  that comes for the next command, so for ``late_reply_window_s`` after a time-out incoming replies are
  discarded (counted in ``late_replies``) and the next command waits for the window to end. ``rc`` has
  no reply and is never held back, so hovering stays possible.
"""

from __future__ import annotations

import atexit
import logging
import math
import threading
import time
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any
import numpy as np
from fastobstacle.runtime.tello._djitellopy import DjiSockets, _dji, _link_tello_class, _wake_video_reader
from fastobstacle.errors import TelloCommandError, TelloLinkError, TelloTimeout
from fastobstacle._core import InvalidInputError
from fastobstacle._validate import check_host, check_int, check_number, check_port, check_seconds, is_loopback

log = logging.getLogger(__name__)


#: The real Tello's address on its own Wi-Fi network. Only ``fly --tello`` uses it; no test does.
TELLO_ADDRESS = "192.168.10.1"


@dataclass(frozen=True)
class TelloLinkConfig:
    """Where the drone is and how the link watches it."""

    #: The drone's IPv4 address. The default is the real Tello's; use "127.0.0.1" for FakeTello.
    host: str = TELLO_ADDRESS
    #: The drone's command port (the Tello's is 8889; FakeTello's is its ``command_port``).
    command_port: int = 8889
    #: Local ports the drone sends state and video to (the Tello's fixed 8890 and 11111). 0: the link binds a
    #: free port itself and names it to the drone with ``port <state> <video>`` after ``command`` (SDK 3.0 and
    #: FakeTello; the SDK 2.0 Tello answers ``error`` and connect() fails saying so). With ``video_port=0`` the
    #: link also reads the video socket itself and hands its datagrams to djitellopy's PyAV decoder.
    state_port: int = 8890
    video_port: int = 11111
    #: Local address to bind; None: 127.0.0.1 for a loopback host, else all addresses (the drone's Wi-Fi).
    bind_host: str | None = None
    #: Whole seconds to wait for a reply (djitellopy's ``timeout`` must be an int).
    command_timeout_s: int = 1
    #: Take-off and landing take seconds on the drone before it answers.
    takeoff_timeout_s: int = 20
    #: Tries per control command (djitellopy resends after an error or a time-out; 1 = never resend).
    retry_count: int = 1
    #: Send ``keepalive_command`` when nothing was sent for this long (the drone lands after 15 s of
    #: silence); None disables it.
    keepalive_s: float | None = 5.0
    #: "command" is answered by every SDK version (1.3 and 2.0); SDK 2.0 also has "keepalive".
    keepalive_command: str = "command"
    state_timeout_s: float = 0.5
    video_timeout_s: float = 0.5
    #: After a timed-out command, replies are discarded this long (see the module docstring).
    late_reply_window_s: float = 1.0
    monitor_period_s: float = 0.05
    #: Tries of ``command`` + first state packet in connect().
    connect_attempts: int = 3
    #: Wait this long for the first state packet after ``command`` (djitellopy's connect() waits 1 s).
    first_state_s: float = 1.0
    #: Per command during close(): one try each, this long (whole seconds).
    shutdown_timeout_s: int = 1
    #: Land (one try) on close() and at interpreter exit if still flying.
    land_on_close: bool = True
    #: djitellopy logs every command at INFO to its own stderr handler (30 lines a second with rc); the link
    #: sets its logger to this level on connect. None leaves djitellopy's logging alone.
    djitellopy_log_level: int | None = logging.WARNING

    def __post_init__(self) -> None:
        check_host(self.host, "host")
        if self.bind_host is not None:
            check_host(self.bind_host, "bind_host")
        check_port(self.command_port, "command_port")
        check_port(self.state_port, "state_port", allow_zero=True)
        check_port(self.video_port, "video_port", allow_zero=True)
        check_seconds(self.command_timeout_s, "command_timeout_s", integer=True)
        check_seconds(self.takeoff_timeout_s, "takeoff_timeout_s", integer=True)
        check_seconds(self.shutdown_timeout_s, "shutdown_timeout_s", integer=True)
        check_seconds(self.keepalive_s, "keepalive_s", optional=True)
        for name in ("state_timeout_s", "video_timeout_s", "late_reply_window_s", "monitor_period_s", "first_state_s"):
            check_seconds(getattr(self, name), name)
        for name in ("retry_count", "connect_attempts"):
            check_int(getattr(self, name), name, min=1)
        if not isinstance(self.keepalive_command, str):
            raise TypeError(f"keepalive_command: expected an SDK command string, got {self.keepalive_command!r}")
        if not self.keepalive_command.strip():
            raise InvalidInputError(f"keepalive_command: expected an SDK command, got {self.keepalive_command!r}")

    @property
    def local_address(self) -> str:
        """The address the link binds: ``bind_host``, or 127.0.0.1 for a loopback drone, else 0.0.0.0."""
        if self.bind_host is not None:
            return self.bind_host
        return "127.0.0.1" if is_loopback(self.host) else "0.0.0.0"


def clamp_rc(value: object, name: str) -> int:
    """An rc channel as the SDK wants it: a plain Python int in −100…100 (djitellopy's type check rejects
    floats and NumPy numbers; the drone ignores out-of-range values). Rounds floats; NaN, ±inf and non-numbers
    are errors naming the channel."""
    v = check_number(value, name)
    return int(max(-100, min(100, round(v))))


@dataclass(frozen=True)
class LinkHealth:
    """What the link knows about the drone, now."""

    connected: bool
    #: Seconds since the last state packet (inf before the first).
    state_age_s: float
    state_ok: bool
    streaming: bool
    #: Seconds since the last new video frame (inf before the first).
    video_age_s: float
    video_ok: bool
    frames: int
    state_packets: int
    commands_sent: int
    command_timeouts: int
    late_replies: int
    keepalives: int
    last_error: str | None


@dataclass(frozen=True)
class LinkEvent:
    """A fault starting or ending, as the link saw it."""

    #: "state_lost", "state_back", "video_stale", "video_back" or "command_timeout".
    kind: str
    #: time.monotonic() when the link noticed.
    time: float
    #: For state and video: seconds since the last packet or frame when noticed; for a time-out: its length.
    age_s: float
    detail: str = ""


_open_links: weakref.WeakSet = weakref.WeakSet()


@atexit.register
def _close_open_links() -> None:
    # Runs before module teardown, while threads still run: close each link with its bounded steps, so
    # djitellopy's __del__ at teardown finds nothing to do.
    for link in list(_open_links):
        try:
            link.close()
        except Exception:   # pragma: no cover - exit must go on
            log.exception("closing a TelloLink at exit failed")


class TelloLink:
    """One drone through djitellopy. ``with TelloLink(TelloLinkConfig(host=...)) as link: ...``

    Thread-safe: commands with a reply are serialised (djitellopy cannot match replies to commands);
    :meth:`send_rc` never waits for them.
    """

    def __init__(self, config: TelloLinkConfig | None = None, *,
                 on_event: Callable[[LinkEvent], None] | None = None) -> None:
        """``on_event`` is called (from the link's monitor thread, or the thread whose command timed out)
        with each :class:`LinkEvent`; keep it short. :meth:`events` lists them all."""
        self.config = config if config is not None else TelloLinkConfig()
        if not isinstance(self.config, TelloLinkConfig):
            raise TypeError(f"config: expected a TelloLinkConfig, got {type(config).__name__}")
        if on_event is not None and not callable(on_event):
            raise TypeError(f"on_event: expected a callable taking a LinkEvent, got {type(on_event).__name__}")
        self._on_event = on_event
        self._events: list[LinkEvent] = []
        self._cmd_lock = threading.Lock()
        self._state_lock = threading.Lock()
        self._sockets: DjiSockets | None = None
        self._tello: Any = None
        self._reader: Any = None
        self._monitor: threading.Thread | None = None
        self._stop = threading.Event()
        self._last_sent = time.monotonic()
        self._frame: np.ndarray | None = None
        self._frame_time: float | None = None
        self._frames = 0
        self._commands_sent = 0
        self._timeouts = 0
        self._keepalives = 0
        self._last_error: str | None = None
        self._state_was_ok = True
        self._video_was_ok = True
        self._keepalive_paused = False

    # ------------------------------------------------------------------ life cycle
    @property
    def tello(self):
        """The djitellopy ``Tello`` (for what the link does not wrap)."""
        if self._tello is None:
            raise TelloLinkError("tello: not connected; call connect() first")
        return self._tello

    @property
    def connected(self) -> bool:
        return self._tello is not None

    @property
    def state_port(self) -> int:
        """The local state port (the system's choice when the config said 0)."""
        return self.sockets.state_port

    @property
    def video_port(self) -> int:
        """The local video port (the system's choice when the config said 0)."""
        s = self.sockets
        return s.video_port if s.video_port else self.config.video_port

    @property
    def sockets(self) -> DjiSockets:
        if self._sockets is None:
            raise TelloLinkError("sockets: not connected; call connect() first")
        return self._sockets

    def connect(self) -> TelloLink:
        """Binds the sockets, enters SDK mode (``command`` → ``ok``, then a state packet, as djitellopy's
        ``connect()`` but with ``command_timeout_s``) and starts the monitor (keep-alive, fault detection).
        Raises :class:`TelloLinkError` after ``connect_attempts`` failures."""
        if self._tello is not None:
            raise TelloLinkError("connect: already connected (use reconnect())")
        cfg = self.config
        local = cfg.local_address
        if cfg.djitellopy_log_level is not None:
            _dji()   # importing djitellopy sets its logger to INFO; set ours after that
            logging.getLogger("djitellopy").setLevel(cfg.djitellopy_log_level)
        self._sockets = DjiSockets(cfg.host, cfg.command_port, cfg.state_port, local,
                                   video_port=0 if cfg.video_port == 0 else None)
        try:
            s = self._sockets
            self._tello = _link_tello_class()(cfg.host, cfg.command_port, s.video_port or cfg.video_port, local,
                                              cfg.retry_count, video_socket=s.video_socket)
            err: Exception | None = None
            for attempt in range(cfg.connect_attempts):
                # What djitellopy's connect() does — "command", then wait for a state packet — but with the
                # link's time-out: connect() itself waits djitellopy's fixed 7 s for the reply.
                try:
                    self._control("command", cfg.command_timeout_s, retries=1)
                    if cfg.state_port == 0 or cfg.video_port == 0:   # name the ports we bound
                        self._control(f"port {self.state_port} {self.video_port}", cfg.command_timeout_s, retries=1)
                except TelloLinkError as exc:
                    err = exc
                    log.warning("connect attempt %d of %d: %s", attempt + 1, cfg.connect_attempts, exc)
                    continue
                deadline = time.monotonic() + cfg.first_state_s
                while not self._dji_drone().get("state") and time.monotonic() < deadline:
                    time.sleep(0.02)
                if self._dji_drone().get("state"):
                    err = None
                    break
                err = TelloLinkError(f"no state packet on {local}:{cfg.state_port} within {cfg.first_state_s} s")
                log.warning("connect attempt %d of %d: %s", attempt + 1, cfg.connect_attempts, err)
            if err is not None:
                raise TelloLinkError(f"connect: no answer from {cfg.host}:{cfg.command_port} "
                                     f"after {cfg.connect_attempts} attempts: {err}") from err
        except BaseException:
            self._teardown()
            raise
        self._stop.clear()
        self._state_was_ok = self._video_was_ok = True
        self._monitor = threading.Thread(target=self._monitor_loop, name="TelloLink-monitor", daemon=True)
        self._monitor.start()
        _open_links.add(self)
        log.info("connected to %s:%d (commands from %s:%d)", cfg.host, cfg.command_port,
                 *self._sockets.local_command_address)
        return self

    def reconnect(self) -> TelloLink:
        """Drops sockets and threads without landing, then connects again (the drone keeps its state)."""
        log.info("reconnecting to %s", self.config.host)
        self._teardown()
        return self.connect()

    def close(self) -> None:
        """Lands if flying (one try), stops the video, stops every thread and closes the sockets, each step
        bounded by ``shutdown_timeout_s``. Idempotent. Behind a command still waiting for its reply (a
        landing waits up to ``takeoff_timeout_s``) it waits at most ``shutdown_timeout_s`` for it, then sends
        nothing more and tears down: close() returns within about ``shutdown_timeout_s`` + 0.5 s then."""
        tello = self._tello
        if tello is None:
            return
        cfg = self.config
        try:
            if tello.is_flying and cfg.land_on_close:
                try:
                    self._control("land", cfg.shutdown_timeout_s, retries=1, closing=True)
                except TelloLinkError as exc:
                    log.warning("close: land failed: %s", exc)
            self._stop_video_reader()
            if tello.stream_on and not self._cmd_lock.locked():   # not again behind a command in flight
                try:
                    self._control("streamoff", cfg.shutdown_timeout_s, retries=1, closing=True)
                except TelloLinkError as exc:
                    log.info("close: streamoff failed: %s", exc)
        finally:
            self._teardown()
        log.info("link to %s closed", cfg.host)

    def _teardown(self) -> None:
        self._stop.set()
        if self._monitor is not None and self._monitor is not threading.current_thread():
            self._monitor.join(timeout=2.0)
        self._monitor = None
        self._stop_video_reader()
        if self._tello is not None:
            self._tello.end()   # ours: never blocks
            self._tello = None
        if self._sockets is not None:
            self._sockets.close()
            self._sockets = None
        _open_links.discard(self)

    def __enter__(self) -> TelloLink:
        return self.connect() if self._tello is None else self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ commands
    def _note_sent(self) -> None:
        self._last_sent = time.monotonic()
        self._commands_sent += 1

    def _wait_out_late_replies(self) -> None:
        s = self.sockets
        delay = s.discard_until - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        self._dji_drone()["responses"].clear()   # nothing stale may answer the next command

    def _dji_drone(self) -> dict:
        return _dji().drones.setdefault(self.config.host, {"responses": [], "state": {}})

    def _request(self, command: str, timeout: int, *, closing: bool = False) -> str:
        """Sends ``command`` and returns its reply text (djitellopy's send_command_with_return); raises
        TelloTimeout when none came. ``closing``: do not wait out a late-reply window (close() must be
        quick, and a misread reply costs nothing there)."""
        tello = self.tello
        s = self.sockets
        # Closing never waits behind a command in flight (a take-off or landing waits up to
        # takeoff_timeout_s for its reply): at most shutdown_timeout_s for the lock, then it gives up.
        if not self._cmd_lock.acquire(timeout=self.config.shutdown_timeout_s if closing else -1):
            raise TelloTimeout(f"command {command!r}: another command is still waiting for its reply after "
                               f"{self.config.shutdown_timeout_s} s; not sent")
        try:
            if closing:
                self._dji_drone()["responses"].clear()
            else:
                self._wait_out_late_replies()
            before = s.replies_received
            self._note_sent()
            reply = tello.send_command_with_return(command, timeout=timeout)
            if s.replies_received == before and reply.startswith("Aborting command"):
                self._timeouts += 1
                s.discard_until = time.monotonic() + self.config.late_reply_window_s
                self._last_error = f"{command!r}: no reply within {timeout} s"
                log.warning("command %r: no reply within %d s", command, timeout)
                self._event("command_timeout", float(timeout), command)
                raise TelloTimeout(f"command {command!r}: no reply from {self.config.host} within {timeout} s")
            return reply
        finally:
            self._cmd_lock.release()

    def _control(self, command: str, timeout: int, *, retries: int | None = None, closing: bool = False) -> None:
        last: TelloLinkError | None = None
        for _ in range(retries or self.config.retry_count):
            try:
                reply = self._request(command, timeout, closing=closing)
            except TelloTimeout as exc:
                last = exc
                continue
            if reply.strip().lower() == "ok":
                return
            last = TelloCommandError(f"command {command!r}: the drone answered {reply!r}")
            self._last_error = str(last)
        assert last is not None
        raise last

    def query(self, command: str) -> str:
        """A read command (``battery?``, ``sdk?``, …); returns the reply text."""
        if not isinstance(command, str):
            raise TypeError(f"command: expected a read command string ending in '?', got {command!r}")
        if not command.endswith("?"):
            raise InvalidInputError(f"command: expected a read command ending in '?', got {command!r}")
        reply = self._request(command, self.config.command_timeout_s)
        if "error" in reply.lower():
            raise TelloCommandError(f"command {command!r}: the drone answered {reply!r}")
        return reply

    def takeoff(self) -> None:
        self._keepalive_paused = False
        self._control("takeoff", self.config.takeoff_timeout_s)
        self.tello.is_flying = True

    def land(self) -> None:
        self._control("land", self.config.takeoff_timeout_s)
        self.tello.is_flying = False

    def land_once(self, timeout: int) -> str:
        """One ``land`` and the drone's reply text (``ok``, ``error …``) within ``timeout`` whole seconds;
        raises :class:`TelloTimeout` when none came. The landing state machine of
        :class:`~fastobstacle.runtime.tello.controller.TelloController` retries it and confirms by height."""
        check_seconds(timeout, "timeout", integer=True)
        reply = self._request("land", timeout)
        if reply.strip().lower() == "ok":
            self.tello.is_flying = False
        return reply

    def height_cm(self) -> tuple[int | None, float]:
        """``h`` of the newest state packet (cm above the take-off point) and that packet's age in s;
        ``(None, inf)`` before the first."""
        state = self.state()
        h = state.get("h")
        return (int(h) if isinstance(h, (int, float)) else None), self.state_age()

    def mark_landed(self) -> None:
        """The drone was seen on the ground (by its height): close() then does not send ``land`` again."""
        if self._tello is not None:
            self._tello.is_flying = False

    def pause_keepalive(self, paused: bool = True) -> None:
        """Stops (or resumes) the keep-alive. While landing nothing but ``land`` may go out, so that a lost link
        still gets the drone's own auto-land (15 s without a command); :meth:`takeoff` resumes it."""
        self._keepalive_paused = bool(paused)

    def emergency(self) -> None:
        """Motors off at once (no reply awaited: it must not wait behind anything)."""
        self._note_sent()
        self.tello.send_command_without_return("emergency")
        self.tello.is_flying = False

    def send_rc(self, left_right: object, forward_back: object, up_down: object, yaw: object) -> tuple[int, int, int, int]:
        """``rc`` through djitellopy's ``send_rc_control``, each channel coerced to an int and clamped to
        ±100. Never waits. Returns what was sent."""
        values = (clamp_rc(left_right, "left_right"), clamp_rc(forward_back, "forward_back"),
                  clamp_rc(up_down, "up_down"), clamp_rc(yaw, "yaw"))
        tello = self.tello
        # djitellopy drops an rc sent within TIME_BTW_RC_CONTROL_COMMANDS (1 ms) of the previous one; the
        # newest command must win, so wait that out instead.
        wait = tello.TIME_BTW_RC_CONTROL_COMMANDS - (time.time() - tello.last_rc_control_timestamp)
        if wait > 0:
            time.sleep(wait + 1e-4)
        self._note_sent()
        tello.send_rc_control(*values)
        return values

    def hover(self) -> None:
        self.send_rc(0, 0, 0, 0)

    # ------------------------------------------------------------------ video
    def streamon(self, *, wait_s: float = 10.0) -> None:
        """``streamon``, then djitellopy's ``get_frame_read()`` (PyAV on the video port; it blocks until the
        decoder found the stream, up to djitellopy's 5 s), and waits up to ``wait_s`` for a first frame."""
        self._control("streamon", self.config.command_timeout_s)
        tello = self.tello
        tello.stream_on = True
        try:
            self._reader = tello.get_frame_read()
        except Exception as exc:   # TelloException or a PyAV error: no decodable stream arrived
            self._last_error = f"video: {exc}"
            raise TelloLinkError(f"streamon: no H.264 stream on {self.config.local_address}:"
                                 f"{self.config.video_port}: {exc}") from exc
        deadline = time.monotonic() + wait_s
        while self._frame_time is None and time.monotonic() < deadline:
            self._poll_frame()
            time.sleep(0.01)
        if self._frame_time is None:
            raise TelloTimeout(f"streamon: no video frame within {wait_s} s")

    def streamoff(self) -> None:
        self._stop_video_reader()
        self._control("streamoff", self.config.command_timeout_s)
        self.tello.stream_on = False

    def _stop_video_reader(self) -> None:
        reader = self._reader
        if reader is None:
            return
        self._reader = None
        # djitellopy's reader checks its flag after each decoded frame: while video flows it ends at once.
        # On a silent stream (video lost, drone gone) it would wait in PyAV forever, holding the video port,
        # so hand it a few frames of our own over loopback: it decodes one, sees the flag and ends.
        reader.stop()
        source = getattr(self._tello, "video_source", None)
        if source is not None:   # our own video socket: end its stream, and the decoder ends with it
            source.stop()
        reader.worker.join(timeout=0.3)
        if reader.worker.is_alive():
            with self._state_lock:
                shape = self._frame.shape if self._frame is not None else (240, 320, 3)
            try:
                _wake_video_reader(self.config.video_port, shape)
            except Exception as exc:   # best effort; the thread is a daemon either way
                log.info("could not wake the video reader: %s", exc)
            reader.worker.join(timeout=1.0)
        if reader.worker.is_alive():
            log.warning("video reader still waiting on a silent stream; it ends with the process")
        if self._tello is not None:
            self._tello.background_frame_read = None
        with self._state_lock:
            self._frame = None
            self._frame_time = None

    def _poll_frame(self) -> None:
        reader = self._reader
        if reader is None:
            return
        frame = reader.frame
        # djitellopy makes a new array for every decoded frame; its placeholder is 300×400.
        if frame is None or frame.shape == (300, 400, 3):
            return
        with self._state_lock:
            if frame is not self._frame:
                self._frame = frame
                self._frame_time = time.monotonic()
                self._frames += 1

    def frame(self) -> np.ndarray | None:
        """The newest decoded frame (RGB, djitellopy ≥ 2.5), or None before the first."""
        self._poll_frame()
        with self._state_lock:
            return self._frame

    def video_age(self) -> float:
        self._poll_frame()
        with self._state_lock:
            t = self._frame_time
        return math.inf if t is None else time.monotonic() - t

    # ------------------------------------------------------------------ state and health
    def state(self) -> dict:
        """The last state packet as djitellopy parsed it (``bat``, ``h``, ``pitch``, ``roll``, ``yaw``, …)."""
        _ = self.tello   # raises TelloLinkError when not connected
        return dict(self._dji_drone().get("state", {}))

    def state_age(self) -> float:
        s = self._sockets
        if s is None or s.last_state_time is None:
            return math.inf
        return time.monotonic() - s.last_state_time

    def health(self) -> LinkHealth:
        cfg = self.config
        state_age = self.state_age()
        video_age = self.video_age()
        streaming = self._reader is not None
        s = self._sockets
        return LinkHealth(connected=self.connected, state_age_s=state_age, state_ok=state_age <= cfg.state_timeout_s,
                          streaming=streaming, video_age_s=video_age,
                          video_ok=streaming and video_age <= cfg.video_timeout_s, frames=self._frames,
                          state_packets=s.state_packets if s else 0, commands_sent=self._commands_sent,
                          command_timeouts=self._timeouts, late_replies=s.late_replies if s else 0,
                          keepalives=self._keepalives, last_error=self._last_error)

    def _monitor_loop(self) -> None:
        cfg = self.config
        while not self._stop.wait(cfg.monitor_period_s):
            try:
                self._poll_frame()
                self._watch_faults()
                if (cfg.keepalive_s is not None and not self._keepalive_paused
                        and time.monotonic() - self._last_sent > cfg.keepalive_s):
                    self._keepalive()
            except Exception:   # the monitor must outlive any one bad pass
                log.exception("TelloLink monitor pass failed")

    def events(self) -> list[LinkEvent]:
        """Every fault event since the link was made, oldest first."""
        with self._state_lock:
            return list(self._events)

    def _event(self, kind: str, age_s: float, detail: str = "") -> None:
        ev = LinkEvent(kind, time.monotonic(), age_s, detail)
        with self._state_lock:
            self._events.append(ev)
        if self._on_event is not None:
            try:
                self._on_event(ev)
            except Exception:   # a faulty callback must not take the monitor down
                log.exception("TelloLink on_event callback failed for %s", ev)

    def _watch_faults(self) -> None:
        cfg = self.config
        state_age = self.state_age()
        ok = state_age <= cfg.state_timeout_s
        if ok != self._state_was_ok:
            if ok:
                log.info("state packets are back")
                self._event("state_back", state_age)
            else:
                self._last_error = f"no state packet for {state_age:.2f} s"
                log.warning("link lost: no state packet for %.2f s (timeout %.2f s)", state_age, cfg.state_timeout_s)
                self._event("state_lost", state_age)
            self._state_was_ok = ok
        if self._reader is not None and self._frame_time is not None:
            video_age = self.video_age()
            vok = video_age <= cfg.video_timeout_s
            if vok != self._video_was_ok:
                if vok:
                    log.info("video is back")
                    self._event("video_back", video_age)
                else:
                    self._last_error = f"no video frame for {video_age:.2f} s"
                    log.warning("video stale: no new frame for %.2f s (timeout %.2f s)", video_age, cfg.video_timeout_s)
                    self._event("video_stale", video_age)
                self._video_was_ok = vok

    def _keepalive(self) -> None:
        # Never wait behind a command in flight: that command keeps the drone awake by itself.
        if not self._cmd_lock.acquire(blocking=False):
            return
        self._cmd_lock.release()
        try:
            self._control(self.config.keepalive_command, self.config.command_timeout_s, retries=1)
            self._keepalives += 1
            log.debug("keep-alive sent")
        except TelloLinkError as exc:
            log.warning("keep-alive failed: %s", exc)
