"""djitellopy 2.5 taken over: its module-global sockets and threads replaced by ours (see :mod:`.link`)."""

from __future__ import annotations

import functools
import logging
import select
import socket
import threading
import time
from fractions import Fraction
import numpy as np
from fastobstacle._extras import require
from fastobstacle.errors import TelloLinkError
from fastobstacle._validate import check_host, check_port

log = logging.getLogger(__name__)


def _dji():
    # The hint says --no-deps: djitellopy's opencv-python requirement would shadow opencv-python-headless.
    dj = require("djitellopy.tello", "fastobstacle.runtime.tello (djitellopy 2.5)", extra="tello")
    _check_dji_version()
    return dj


@functools.cache
def _check_dji_version() -> None:
    # DjiSockets relies on djitellopy 2.5's module globals (client_socket, threads_initialized, drones).
    from importlib.metadata import PackageNotFoundError, version

    try:
        v = version("djitellopy")
    except PackageNotFoundError:   # pragma: no cover - imported from a source tree
        return
    if not v.startswith("2.5"):
        log.warning("djitellopy %s is installed; TelloLink was written for 2.5 and reaches into its module "
                    "globals (client_socket, threads_initialized, drones)", v)

class DjiSockets:
    """djitellopy's command socket and receivers, replaced by ours (see the module docstring). One at a
    time per process: djitellopy has one global socket."""

    _active: DjiSockets | None = None
    _guard = threading.Lock()

    def __init__(self, host: str, command_port: int, state_port: int, bind_host: str, *,
                 video_port: int | None = None) -> None:
        """``state_port`` 0 binds a free port (read :attr:`state_port`); ``video_port`` 0 also binds a video
        socket on a free port (:attr:`video_socket`, :attr:`video_port`), None leaves video to PyAV."""
        self.host = check_host(host, "host")
        self.command_port = check_port(command_port, "command_port")
        self.bind_host = check_host(bind_host, "bind_host")
        dj = _dji()
        with DjiSockets._guard:
            if DjiSockets._active is not None:
                raise TelloLinkError("DjiSockets: another link is open in this process; djitellopy has one "
                                     "global command socket, so close() that one first")
            if dj.threads_initialized:
                raise TelloLinkError("DjiSockets: djitellopy was already initialised by a Tello() made outside "
                                     "fastobstacle: its own threads hold port 8889 and cannot be stopped")
            cmd = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            state = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            video = socket.socket(socket.AF_INET, socket.SOCK_DGRAM) if video_port is not None else None
            try:
                cmd.bind((bind_host, 0))
                try:
                    state.bind((bind_host, state_port))
                except OSError as exc:
                    raise OSError(exc.errno, f"state_port: cannot bind {bind_host}:{state_port}: {exc.strerror}") from None
                if video is not None:
                    video.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
                    video.bind((bind_host, video_port))
            except BaseException:
                cmd.close()
                state.close()
                if video is not None:
                    video.close()
                raise
            self.command_socket, self.state_socket, self.video_socket = cmd, state, video
            self.state_port: int = state.getsockname()[1]
            self.video_port: int | None = None if video is None else video.getsockname()[1]
            self._dj = dj
            dj.client_socket = cmd
            dj.threads_initialized = True   # Tello.__init__ now skips binding 8889 and its receiver threads
            dj.drones.setdefault(host, {"responses": [], "state": {}})
            DjiSockets._active = self
        self.replies_received = 0
        self.state_packets = 0
        self.late_replies = 0
        self.last_state_time: float | None = None
        self.discard_until = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._receive, name="TelloLink-receiver", daemon=True)
        self._thread.start()
        log.debug("djitellopy's command socket is %s:%d", *cmd.getsockname())

    @property
    def local_command_address(self) -> tuple[str, int]:
        return self.command_socket.getsockname()

    def _receive(self) -> None:
        dj = self._dj
        socks = [self.command_socket, self.state_socket]
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select(socks, [], [], 0.05)
            except (OSError, ValueError):   # closed under us during close()
                break
            for s in ready:
                try:
                    data, addr = s.recvfrom(2048)
                except OSError:
                    continue
                drone = dj.drones.get(self.host)
                if drone is None:
                    continue
                if s is self.command_socket:
                    if addr != (self.host, self.command_port):
                        log.debug("reply from unexpected %s ignored", addr)
                        continue
                    if time.monotonic() < self.discard_until:
                        self.late_replies += 1
                        log.info("late reply %r discarded (after a timed-out command)", data[:40])
                        continue
                    self.replies_received += 1
                    drone["responses"].append(data)
                elif addr[0] == self.host:
                    try:
                        drone["state"] = dj.Tello.parse_state(data.decode("ascii"))
                    except UnicodeDecodeError:
                        continue
                    self.state_packets += 1
                    self.last_state_time = time.monotonic()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.command_socket.close()
        self.state_socket.close()
        if self.video_socket is not None:
            self.video_socket.close()
        with DjiSockets._guard:
            if DjiSockets._active is self:
                DjiSockets._active = None
                # Leave djitellopy as we found it: a later plain Tello() initialises itself again.
                self._dj.threads_initialized = False
                self._dj.drones.pop(self.host, None)


@functools.cache
def _link_tello_class():
    dj = _dji()

    class _LinkTello(dj.Tello):
        """djitellopy's Tello with our addresses, and an ``end()`` that never blocks: djitellopy's ``end()``
        (also run by ``__del__``, so at interpreter exit) lands and stops the stream with 7 s time-outs and
        retries — a 7–21 s hang when the drone is gone. TelloLink.close() does that once, bounded."""

        def __init__(self, host: str, command_port: int, video_port: int, video_bind: str, retry_count: int,
                     video_socket: socket.socket | None = None):
            super().__init__(host=host, retry_count=retry_count, vs_udp=video_port)
            self.address = (host, command_port)
            self.VS_UDP_IP = video_bind
            self._link_closed = False
            self._video_socket = video_socket
            self.video_source: UdpVideoSource | None = None

        def get_udp_video_address(self):   # type: ignore[override]
            # With our own (already bound) video socket, PyAV reads its datagrams through a file-like
            # object instead of binding udp://@host:port itself.
            if self._video_socket is None:
                return super().get_udp_video_address()
            self.video_source = UdpVideoSource(self._video_socket)
            return self.video_source

        def end(self) -> None:
            if getattr(self, "_link_closed", True):
                return
            self._link_closed = True
            reader = self.background_frame_read
            if reader is not None:
                reader.stop()
            self.is_flying = False
            self.stream_on = False

    return _LinkTello


class UdpVideoSource:
    """A bound UDP socket as the non-seekable file PyAV reads raw H.264 from (djitellopy's ``av.open``
    accepts it in place of a URL). :meth:`stop` makes the next read return end-of-file, so the decoder, and
    djitellopy's reader thread with it, ends without a wake-up frame."""

    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock
        self._stopped = threading.Event()

    def read(self, size: int = -1) -> bytes:
        while not self._stopped.is_set():
            try:
                ready, _, _ = select.select([self.sock], [], [], 0.05)
                if ready:   # never more than PyAV's buffer holds (a Tello datagram is at most 1460 bytes)
                    return self.sock.recv(size if 0 < size < 65536 else 65536)
            except (OSError, ValueError):   # closed under us
                return b""
        return b""

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return False

    def stop(self) -> None:
        self._stopped.set()


def _wake_video_reader(video_port: int, shape: tuple[int, ...]) -> None:
    """Sends three tiny-bitrate H.264 frames (a key frame first, with its headers) of the stream's size to
    127.0.0.1:``video_port``, the socket the reader listens on. Loopback only, whatever the drone's address."""
    av = require("av", "the link's video wake-up", extra="tello")

    h, w = (int(shape[0]) // 2 * 2, int(shape[1]) // 2 * 2)
    enc = av.codec.CodecContext.create("libx264", "w")
    enc.width, enc.height, enc.pix_fmt = w, h, "yuv420p"
    enc.time_base = Fraction(1, 30)
    enc.options = {"preset": "ultrafast", "tune": "zerolatency", "x264-params": "repeat-headers=1"}
    enc.open()
    payload = bytearray()
    black = np.zeros((h, w, 3), np.uint8)
    for i in range(3):   # the raw H.264 parser knows a frame has ended when the next one starts
        frame = av.VideoFrame.from_ndarray(black, format="rgb24").reformat(format="yuv420p")
        frame.pts = i
        for packet in enc.encode(frame):
            payload += bytes(packet)
    for packet in enc.encode(None):
        payload += bytes(packet)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for i in range(0, len(payload), 1460):
            s.sendto(bytes(payload[i:i + 1460]), ("127.0.0.1", video_port))
