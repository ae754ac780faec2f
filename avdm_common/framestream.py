"""The frame stream: simulator camera frames to the companion over ZeroMQ PUB/SUB.

The only module in the project that imports zmq and the only one that speaks this protocol.
The simulator's ``FramePublisher`` binds (by default ``tcp://127.0.0.1:5600``) and publishes
every rendered frame with its simulation time; the companion's ``FrameSubscriber`` connects.

Wire format (every message is two ZeroMQ frames, ``[header, pixels]``)::

    header = struct "<4sBBHHQd", 26 bytes, little-endian:
        magic    4s  b"AVDF"
        version  B   1
        dtype    B   1 = uint8 grey; 0 = end-of-stream marker (see below)
        rows     H   frame height in pixels
        cols     H   frame width in pixels
        seq      Q   the publisher's frame sequence number
        t_s      d   the frame's simulation time in seconds
    pixels = rows * cols bytes, row-major (C order)

End of stream: ``FramePublisher.close()`` first sends ``dtype = 0, rows = cols = 0`` with an
empty pixels frame; its ``seq`` and ``t_s`` are those of the last frame published (0 and 0.0
if none). A subscriber raises ``EndOfStream`` on it, and counts frames missing at the tail.

Anything else (a wrong number of parts, wrong magic or version, an unknown dtype, a pixel
count other than ``rows * cols``) is malformed: the subscriber counts it in ``malformed`` and
skips it; it never raises, unless made with ``report_malformed=True``: then ``receive``
raises ``MalformedMessage`` (saying what is wrong) once per malformed message, and the next
``receive`` goes on with the stream, so a caller can count and report each one. Bytes that are not ZeroMQ at all (a raw TCP client writing to the
publisher's port) are rejected by ZeroMQ's handshake and never reach this code.

Delivery: PUB/SUB drops a message only when a high-water mark is reached; both sides set it
to ``HWM_MESSAGES`` so a consumer that falls behind by seconds at 200 frames/s loses nothing.
The publisher is an XPUB socket (a PUB that also reports subscriptions), so
``wait_for_subscribers`` can close ZeroMQ's "slow joiner" window before the first frame.
Binding to anything but loopback needs ``allow_remote=True``: the stream is not authenticated.
"""

from __future__ import annotations

import ipaddress
import math
import struct
import time
from dataclasses import dataclass
from types import TracebackType
from typing import Self

import numpy as np
import zmq

from avdm_common.errors import AVDMError, FrameError, check_mono8

__all__ = [
    "DEFAULT_ADDRESS",
    "HEADER",
    "MAGIC",
    "VERSION",
    "EndOfStream",
    "FramePublisher",
    "FrameSubscriber",
    "MalformedMessage",
    "StreamFrame",
    "from_msg",
    "to_msg",
]

DEFAULT_ADDRESS = "tcp://127.0.0.1:5600"
HEADER = struct.Struct("<4sBBHHQd")
MAGIC = b"AVDF"
VERSION = 1
DTYPE_END = 0  # the end-of-stream marker
DTYPE_U8 = 1
HWM_MESSAGES = 10_000  # SNDHWM / RCVHWM: 50 s of frames at 200 frames/s
LINGER_MS = 500  # how long close() may wait to flush queued frames and the end marker
_MAX_SUBSCRIPTION_BYTES = 1024  # the publisher only ever receives subscriptions: a few bytes
_HANDSHAKE_MS = 5000  # a peer that connects and does not finish the ZeroMQ handshake is dropped
_MAX_DIM = 0xFFFF
_MAX_SEQ = 0xFFFF_FFFF_FFFF_FFFF


class MalformedMessage(AVDMError, ValueError):
    """One malformed message was received (and counted, and skipped); the stream goes on.
    Raised only by a subscriber made with ``report_malformed=True``."""


class EndOfStream(Exception):  # an end, not an error: no "Error" suffix
    """The publisher closed the stream; ``last_seq`` and ``t_s`` are its last frame's."""

    def __init__(self, last_seq: int, t_s: float) -> None:
        super().__init__(f"the frame publisher closed the stream after seq {last_seq} (t = {t_s:.3f} s)")
        self.last_seq = last_seq
        self.t_s = t_s


@dataclass(frozen=True, slots=True)
class StreamFrame:
    seq: int
    t_s: float  # simulation time, s
    frame: np.ndarray  # uint8 (rows, cols); a copy the caller owns


@dataclass(frozen=True, slots=True)
class _EndMarker:
    last_seq: int
    t_s: float


def to_msg(seq: int, t_s: float, frame: np.ndarray) -> list[bytes]:
    """The two message parts for one frame; raises ``FrameError``/``ValueError`` on bad input."""
    check_mono8(frame, "a stream frame")
    rows, cols = frame.shape
    if not (0 < rows <= _MAX_DIM and 0 < cols <= _MAX_DIM):
        raise FrameError(f"a stream frame has 1..{_MAX_DIM} rows and columns, got {rows} x {cols}")
    if not (isinstance(seq, int | np.integer) and 0 <= seq <= _MAX_SEQ):
        raise ValueError(f"seq is an integer in 0..2**64-1, got {seq!r}")
    if not math.isfinite(t_s):
        raise ValueError(f"t_s must be finite, got {t_s!r}")
    header = HEADER.pack(MAGIC, VERSION, DTYPE_U8, rows, cols, int(seq), float(t_s))
    return [header, np.ascontiguousarray(frame).tobytes()]


def _end_msg(last_seq: int, t_s: float) -> list[bytes]:
    return [HEADER.pack(MAGIC, VERSION, DTYPE_END, 0, 0, last_seq, t_s), b""]


def from_msg(parts: list[bytes]) -> StreamFrame | _EndMarker | None:
    """A frame, the end marker, or ``None`` for a malformed message (never raises)."""
    msg = _decode(parts)
    return None if isinstance(msg, str) else msg


def _decode(parts: list[bytes]) -> StreamFrame | _EndMarker | str:
    """A frame, the end marker, or what is wrong with a malformed message (never raises)."""
    if len(parts) != 2:
        return f"{len(parts)} message parts, not 2 (header, pixels)"
    if len(parts[0]) != HEADER.size:
        return f"a header of {len(parts[0])} bytes, not {HEADER.size}"
    header, pixels = parts
    magic, version, dtype, rows, cols, seq, t_s = HEADER.unpack(header)
    if magic != MAGIC or version != VERSION:
        return f"magic {magic!r} version {version}, not {MAGIC!r} version {VERSION}"
    if dtype == DTYPE_END:
        if rows == 0 and cols == 0 and len(pixels) == 0:
            return _EndMarker(seq, t_s)
        return f"an end marker with {rows} x {cols} pixels and {len(pixels)} bytes (it has none)"
    if dtype != DTYPE_U8:
        return f"seq {seq}: pixel type {dtype}, not {DTYPE_U8} (uint8 grey)"
    if rows == 0 or cols == 0 or len(pixels) != rows * cols:
        return f"seq {seq}: {len(pixels)} pixel bytes for {rows} x {cols} pixels"
    frame = np.frombuffer(pixels, dtype=np.uint8).reshape(rows, cols).copy()
    return StreamFrame(seq, t_s, frame)


def _check_bind_address(address: str, allow_remote: bool) -> str:
    """The address for zmq's bind (port 0 becomes ``*``); refuses a non-loopback host."""
    scheme, sep, rest = address.partition("://")
    if not sep or scheme not in ("tcp", "ipc") or not rest:
        raise ValueError(f"{address!r}: a frame stream address is tcp://HOST:PORT or ipc://PATH")
    if scheme != "tcp":
        return address  # ipc: local to this machine by construction
    host, colon, port = rest.rpartition(":")
    if not colon or not host or not (port == "*" or port.isdigit()):
        raise ValueError(f"{address!r}: a tcp frame stream address is tcp://HOST:PORT (PORT a number, 0 or *)")
    if not allow_remote and not _is_loopback(host):
        raise ValueError(
            f"{address!r}: refusing to bind the frame stream to {host}, which is not a loopback address "
            "(the stream is unauthenticated); use 127.0.0.1, or pass allow_remote=True to expose it"
        )
    return f"tcp://{host}:*" if port in ("0", "*") else address


def _is_loopback(host: str) -> bool:
    host = host.strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # an interface name or '*'


class FramePublisher:
    """Publishes frames; ``address`` is the real bound endpoint (a random port resolved)."""

    def __init__(self, address: str = DEFAULT_ADDRESS, allow_remote: bool = False) -> None:
        bind_address = _check_bind_address(address, allow_remote)
        self._ctx = zmq.Context(io_threads=1)
        self._sock = self._ctx.socket(zmq.XPUB)
        self._sock.setsockopt(zmq.SNDHWM, HWM_MESSAGES)
        self._sock.setsockopt(zmq.LINGER, LINGER_MS)
        self._sock.setsockopt(zmq.XPUB_VERBOSE, 1)  # report every subscriber's subscription
        self._sock.setsockopt(zmq.MAXMSGSIZE, _MAX_SUBSCRIPTION_BYTES)
        self._sock.setsockopt(zmq.HANDSHAKE_IVL, _HANDSHAKE_MS)
        if "[" in bind_address:
            self._sock.setsockopt(zmq.IPV6, 1)
        try:
            self._sock.bind(bind_address)
        except zmq.ZMQError as exc:
            self._sock.close(linger=0)
            self._ctx.term()
            raise OSError(f"{address}: cannot bind the frame publisher ({exc})") from None
        self.address: str = self._sock.getsockopt_string(zmq.LAST_ENDPOINT)
        self.published = 0
        self.subscriptions = 0  # subscription messages seen (one per subscriber that joined, see wait_for_subscribers)
        self._last_seq = 0
        self._last_t_s = 0.0
        self._closed = False

    def publish(self, seq: int, t_s: float, frame: np.ndarray) -> None:
        """Sends one 2-D uint8 frame (copied); never blocks. ``FrameError`` on a bad frame."""
        if self._closed:
            raise RuntimeError(f"{self.address}: the frame publisher is closed")
        parts = to_msg(seq, t_s, frame)
        self._drain_subscriptions()
        self._sock.send_multipart(parts)
        self.published += 1
        self._last_seq, self._last_t_s = int(seq), float(t_s)

    def wait_for_subscribers(self, count: int = 1, timeout_s: float = 5.0) -> bool:
        """True once ``count`` subscriptions have arrived (frames sent earlier reach no one).

        A convenience for start-up on a trusted loopback: a peer that writes raw bytes to the
        port can pass for a legacy (ZMTP 1.0) subscriber and be counted too.
        """
        deadline = time.monotonic() + timeout_s
        while True:
            self._drain_subscriptions()
            if self.subscriptions >= count:
                return True
            remaining_ms = (deadline - time.monotonic()) * 1000.0
            if remaining_ms <= 0 or not self._sock.poll(max(1, int(remaining_ms)), zmq.POLLIN):
                self._drain_subscriptions()
                return self.subscriptions >= count

    def _drain_subscriptions(self) -> None:
        while self._sock.poll(0, zmq.POLLIN):
            msg = self._sock.recv(zmq.NOBLOCK)
            if msg[:1] == b"\x01":
                self.subscriptions += 1

    def close(self) -> None:
        """Sends the end-of-stream marker, then closes (waiting at most ``LINGER_MS``)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._sock.send_multipart(_end_msg(self._last_seq, self._last_t_s))
        finally:
            self._sock.close()
            self._ctx.term()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self.close()


class FrameSubscriber:
    """Receives frames from a publisher at ``address``.

    ``connect_timeout_s`` > 0 waits that long for the ZeroMQ handshake with a running
    publisher and raises ``TimeoutError`` without one; 0 (the default) returns at once and
    lets ZeroMQ connect (and reconnect) whenever the publisher comes up.
    Counters: ``received`` frames delivered, ``malformed`` messages skipped, ``missing`` seq
    numbers skipped over after the first frame (including the tail, from the end marker),
    ``out_of_order`` frames whose seq was not above ``last_seq`` (a restarted publisher).
    After the end marker every ``receive`` raises ``EndOfStream``. ``report_malformed``: see
    the module docstring.
    """

    def __init__(self, address: str, connect_timeout_s: float = 0.0, report_malformed: bool = False) -> None:
        self.address = address
        self.report_malformed = report_malformed
        self._ctx = zmq.Context(io_threads=1)
        self._sock = self._ctx.socket(zmq.SUB)
        self._sock.setsockopt(zmq.RCVHWM, HWM_MESSAGES)
        self._sock.setsockopt(zmq.LINGER, 0)
        self._sock.setsockopt(zmq.SUBSCRIBE, b"")  # everything: wrong magic is counted, not filtered
        if "[" in address:
            self._sock.setsockopt(zmq.IPV6, 1)
        monitor = self._sock.get_monitor_socket(zmq.EVENT_HANDSHAKE_SUCCEEDED) if connect_timeout_s > 0 else None
        try:
            self._sock.connect(address)
            if monitor is not None and not monitor.poll(int(connect_timeout_s * 1000), zmq.POLLIN):
                raise TimeoutError(f"{address}: no frame publisher answered within {connect_timeout_s:g} s")
        except zmq.ZMQError as exc:
            self._shutdown(monitor)
            raise ValueError(f"{address!r}: cannot connect a frame subscriber ({exc})") from None
        except TimeoutError:
            self._shutdown(monitor)
            raise
        if monitor is not None:
            self._sock.disable_monitor()
            monitor.close()
        self._poller = zmq.Poller()  # one poller for every receive (zmq's Socket.poll makes one a call)
        self._poller.register(self._sock, zmq.POLLIN)
        self.received = 0
        self.malformed = 0
        self.missing = 0
        self.out_of_order = 0
        self.last_seq: int | None = None
        self._end: _EndMarker | None = None
        self._closed = False

    def receive(self, timeout_s: float) -> StreamFrame | None:
        """The next valid frame, ``None`` after ``timeout_s`` without one; ``EndOfStream`` at the end."""
        if self._closed:
            raise RuntimeError(f"{self.address}: the frame subscriber is closed")
        deadline = time.monotonic() + max(0.0, timeout_s)
        while self._end is None:
            try:  # a frame already waiting needs no poll
                parts = self._sock.recv_multipart(zmq.NOBLOCK)
            except zmq.Again:
                remaining_ms = (deadline - time.monotonic()) * 1000.0
                if not self._poller.poll(max(0, math.ceil(remaining_ms))):
                    return None
                parts = self._sock.recv_multipart(zmq.NOBLOCK)
            msg = _decode(parts)
            if isinstance(msg, str):
                self.malformed += 1
                if self.report_malformed:
                    raise MalformedMessage(f"{self.address}: a malformed frame message, skipped: {msg}")
            elif isinstance(msg, _EndMarker):
                if self.last_seq is not None and msg.last_seq > self.last_seq:
                    self.missing += msg.last_seq - self.last_seq
                self._end = msg
            else:
                self._count(msg.seq)
                return msg
        raise EndOfStream(self._end.last_seq, self._end.t_s)

    def _count(self, seq: int) -> None:
        if self.last_seq is not None:
            if seq > self.last_seq:
                self.missing += seq - self.last_seq - 1
            else:
                self.out_of_order += 1
        self.last_seq = seq
        self.received += 1

    def _shutdown(self, monitor: zmq.Socket[bytes] | None) -> None:
        if monitor is not None:
            self._sock.disable_monitor()
            monitor.close(linger=0)
        self._sock.close(linger=0)
        self._ctx.term()

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._shutdown(None)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self.close()
