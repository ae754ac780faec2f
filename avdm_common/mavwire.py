"""MAVLink 2 on the wire: encoding, parsing, signing, transports and tlogs.

The only module in the project that imports pymavlink. Everything else speaks MAVLink
through it: ``mav`` is the MAVLink 2 ``common`` dialect (message classes and enums),
``Wire`` encodes and parses with its own parser state, ``MavConnection`` moves bytes over a
pymavlink connection URL (``udpin:``, ``udpout:``, ``tcp:``, ``tcpin:``, serial ports), and
``MemoryLink`` moves them between two in-process endpoints (the lockstep SITL).

Deliberately not used: ``mavutil``'s own parser (``recv_msg``), which switches the wire
protocol by setting ``os.environ['MAVLINK20']`` and a module-global dialect on the first
MAVLink 2 byte it sees. Here the dialect is fixed and nothing global changes.

Signing: with a 32-byte key, outgoing messages are signed and incoming ones must carry a
valid signature (unsigned and wrongly signed ones become BAD_DATA and are dropped).
pymavlink 2.4.50 records a stream's timestamp *before* checking the signature, so one forged
packet with a future timestamp locks that stream out; ``_SigningMAVLink`` checks the
signature first and only then advances the stream's timestamp.
"""

from __future__ import annotations

import collections
import contextlib
import hashlib
import math
import struct
import threading
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

__all__ = [
    "MavConnection", "MemoryEndpoint", "MemoryLink", "TlogWriter", "Wire", "load_key", "mav", "px4_custom_mode", "split_packets",
]  # fmt: skip

_SIGNING_EPOCH_S = 1420070400  # 2015-01-01, the MAVLink signing epoch (timestamps in 10 us)
KEY_BYTES = 32

# PX4 custom_mode: main mode << 16 | sub mode << 24 (PX4's px4_custom_mode.h).
PX4_MAIN_MANUAL = 1
PX4_MAIN_ALTCTL = 2
PX4_MAIN_POSCTL = 3
PX4_MAIN_AUTO = 4
PX4_MAIN_OFFBOARD = 6
PX4_SUB_AUTO_TAKEOFF = 2
PX4_SUB_AUTO_LOITER = 3  # "Hold"
PX4_SUB_AUTO_LAND = 6
# ArduPilot Copter mode numbers.
APM_STABILIZE = 0
APM_ALT_HOLD = 2
APM_GUIDED = 4
APM_LOITER = 5
APM_LAND = 9
APM_BRAKE = 17  # stop and hold (what MAVSDK's Offboard.stop asks an ArduPilot copter for)
GUID_OPTIONS_THRUST_BIT = 8  # ArduPilot GUID_OPTIONS bit 3: SET_ATTITUDE_TARGET thrust is thrust, not a climb rate


def px4_custom_mode(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


def px4_mode_parts(custom_mode: int) -> tuple[int, int]:
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def load_key(path: str | Path) -> bytes:
    """A signing key file: exactly 32 raw bytes, or 64 hex digits."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise ValueError(f"{p}: cannot read the signing key ({exc.strerror})") from None
    if len(data) == KEY_BYTES:
        return data
    text = data.strip()
    try:
        key = bytes.fromhex(text.decode("ascii"))
    except (UnicodeDecodeError, ValueError):
        key = b""
    if len(key) != KEY_BYTES:
        raise ValueError(f"{p}: a signing key is 32 bytes (raw) or 64 hex digits, got {len(data)} bytes")
    return key


class _Sink:
    """A file-like object that keeps what the MAVLink encoder writes."""

    def __init__(self) -> None:
        self.data = b""

    def write(self, buf: bytes) -> None:
        self.data = bytes(buf)


class _SigningMAVLink(mav.MAVLink):
    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        s = self.signing
        assert s.secret_key is not None
        tlow, thigh = self.mav_sign_unpacker.unpack(msgbuf[-12:-6])
        timestamp = tlow + (thigh << 32)
        digest = hashlib.sha256(s.secret_key + bytes(msgbuf[:-6])).digest()[:6]
        if digest != bytes(msgbuf[-6:]):
            return False  # a forged packet changes nothing, not even the stream's timestamp
        stream = (msgbuf[-13], srcSystem, srcComponent)
        last = s.stream_timestamps.get(stream)
        if last is not None and timestamp <= last:
            return False  # a replay
        if last is None and timestamp + 6_000_000 < s.timestamp:
            return False  # a new stream more than a minute in the past
        s.stream_timestamps[stream] = timestamp
        s.timestamp = max(s.timestamp, timestamp)
        return True


class Wire:
    """One MAVLink 2 endpoint's encoder and parser (system and component ids, signing)."""

    def __init__(self, system_id: int, component_id: int, key: bytes | None = None, link_id: int = 0) -> None:
        self._sink = _Sink()
        self.mav = _SigningMAVLink(self._sink, srcSystem=system_id, srcComponent=component_id)
        self.mav.robust_parsing = True
        self.bad = 0  # undecodable or rejected input seen
        self.rejected_signatures = 0
        if key is not None:
            if len(key) != KEY_BYTES:
                raise ValueError(f"a signing key is {KEY_BYTES} bytes, got {len(key)}")
            s = self.mav.signing
            s.secret_key = key
            s.sign_outgoing = True
            s.link_id = link_id
            s.allow_unsigned_callback = None
            s.timestamp = int((max(time.time(), _SIGNING_EPOCH_S) - _SIGNING_EPOCH_S) * 1e5)

    @property
    def signed(self) -> bool:
        return self.mav.signing.secret_key is not None

    def pack(self, msg: Any) -> bytes:
        self.mav.send(msg)
        return self._sink.data

    def _reset_parser(self) -> None:
        m = self.mav
        m.buf = bytearray()
        m.buf_index = 0
        m.expected_length = mav.HEADER_LEN_V1 + 2
        m.have_prefix_error = False

    def parse(self, data: bytes, datagram: bool = False) -> list[Any]:
        """Messages in ``data``; garbage is counted and dropped.

        ``datagram``: ``data`` is one whole UDP datagram, so whatever is left over after
        its last message is garbage too (a bogus length must not swallow the next datagram).
        A stream (TCP, serial) keeps partial messages for the next chunk.
        """
        out = []
        before = self.mav.signing.reject_count + self.mav.signing.badsig_count
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception:  # robust parsing should not raise; a broken parser state must not kill a link
            self.bad += 1
            self._reset_parser()
            return out
        if datagram and self.mav.buf_len() > 0:
            self.bad += 1
            self._reset_parser()
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                self.bad += 1
            else:
                out.append(m)
        self.rejected_signatures += self.mav.signing.reject_count + self.mav.signing.badsig_count - before
        return out


class _Transport:
    """What both transports share: counting, and the tlog of every packet each way."""

    tlog: TlogWriter | None
    sent: int
    received: int

    def _sent_packet(self, data: bytes) -> None:
        self.sent += 1
        if self.tlog is not None:
            self.tlog.write(data)

    def _parsed(self, msgs: list[Any]) -> list[Any]:
        self.received += len(msgs)
        if self.tlog is not None:
            for m in msgs:
                self.tlog.write(m.get_msgbuf())
        return msgs


class MavConnection(_Transport):
    """MAVLink over a pymavlink connection URL (UDP, TCP or serial), non-blocking."""

    def __init__(self, url: str, wire: Wire, tlog: TlogWriter | None = None) -> None:
        self.url = url
        self.wire = wire
        self.tlog = tlog
        try:
            self._port = mavutil.mavlink_connection(url, source_system=wire.mav.srcSystem, source_component=wire.mav.srcComponent)
        except Exception as exc:  # pymavlink raises bare exceptions for bad URLs and busy ports
            raise ValueError(f"cannot open MAVLink connection {url!r}: {exc}") from None
        self._datagram = url.startswith("udp")  # udpin:, udpout:, udpbcast:
        self.sent = 0
        self.received = 0

    def send(self, msg: Any) -> None:
        data = self.wire.pack(msg)
        try:
            self._port.write(data)
        except OSError:
            return  # udpin: no peer yet; a closed peer: the next send may find it again
        self._sent_packet(data)

    def poll(self, max_reads: int = 64) -> list[Any]:
        """All messages that have arrived (never blocks)."""
        out: list[Any] = []
        for _ in range(max_reads):
            try:
                data = self._port.recv(65535)
            except OSError:  # nothing waiting (BlockingIOError), a refused or closed peer
                break
            if not data:
                break
            out.extend(self._parsed(self.wire.parse(bytes(data), datagram=self._datagram)))
        return out

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._port.close()


class MemoryEndpoint(_Transport):
    """One side of an in-process link: the same send/poll as ``MavConnection``."""

    def __init__(
        self, wire: Wire, outbox: collections.deque[bytes], inbox: collections.deque[bytes], tlog: TlogWriter | None = None
    ) -> None:
        self.wire = wire
        self._out = outbox
        self._in = inbox
        self.tlog = tlog
        self.sent = 0
        self.received = 0

    def send(self, msg: Any) -> None:
        data = self.wire.pack(msg)
        self._out.append(data)
        self._sent_packet(data)

    def send_bytes(self, data: bytes) -> None:
        """Raw bytes (for tests: garbage, forged packets)."""
        self._out.append(data)

    def poll(self, max_reads: int = 1 << 30) -> list[Any]:
        out: list[Any] = []
        while self._in and max_reads > 0:
            out.extend(self._parsed(self.wire.parse(self._in.popleft(), datagram=True)))
            max_reads -= 1
        return out

    def close(self) -> None:
        pass


class MemoryLink:
    """Two endpoints joined in memory: what one sends, the other polls."""

    def __init__(self, a: Wire, b: Wire) -> None:
        ab: collections.deque[bytes] = collections.deque()
        ba: collections.deque[bytes] = collections.deque()
        self.a = MemoryEndpoint(a, ab, ba)
        self.b = MemoryEndpoint(b, ba, ab)


class TlogWriter:
    """A MAVLink telemetry log: each record an 8-byte big-endian time (us) and a packet.

    The layout ``mavlogdump.py`` and ground stations read. Records are written as they
    come (both directions) with the wall clock, or a clock you give it (simulated time).
    """

    def __init__(self, path: str | Path, clock: Any = None) -> None:
        self.path = Path(path)
        self._fh = self.path.open("wb")
        self._clock = clock if clock is not None else time.time
        self._lock = threading.Lock()  # MAVSDK's sender callback and our receiver thread both write
        self.records = 0

    def write(self, packet: bytes, t_s: float | None = None) -> None:
        t = self._clock() if t_s is None else t_s
        with self._lock:
            if self._fh.closed:
                return  # a late packet from a thread still winding down
            self._fh.write(struct.pack(">Q", int(t * 1e6)) + bytes(packet))
            self.records += 1

    def write_stream(self, data: bytes, t_s: float | None = None) -> None:
        """Bytes that may hold several packets (a datagram): one record per packet."""
        for packet in split_packets(data):
            self.write(packet, t_s)

    def flush(self) -> None:
        with self._lock:
            if not self._fh.closed:
                self._fh.flush()

    def close(self) -> None:
        with self._lock:
            if not self._fh.closed:
                self._fh.close()


def split_packets(data: bytes) -> list[bytes]:
    """Cut bytes into whole MAVLink 1/2 packets by their headers; bytes between packets and a
    truncated tail are dropped (the tlog is a record of what could be parsed, not of noise)."""
    out: list[bytes] = []
    i, n = 0, len(data)
    while i < n:
        stx = data[i]
        if stx == 0xFD and i + 3 <= n:
            size = 10 + data[i + 1] + 2 + (13 if data[i + 2] & 0x01 else 0)
        elif stx == 0xFE and i + 2 <= n:
            size = 6 + data[i + 1] + 2
        else:
            i += 1
            continue
        if i + size > n:
            break
        out.append(bytes(data[i : i + size]))
        i += size
    return out


def read_tlog(path: str | Path) -> list[tuple[float, Any]]:
    """(time_s, message) of every record in a tlog, parsed with pymavlink's own reader."""
    conn = mavutil.mavlink_connection(str(path), dialect="common", notimestamps=False)
    out = []
    try:
        while True:
            m = conn.recv_match(blocking=False)
            if m is None:
                break
            if m.get_type() != "BAD_DATA":
                out.append((float(getattr(m, "_timestamp", math.nan)), m))
    finally:
        conn.close()
    return out


def message_names(msgs: Iterable[Any]) -> list[str]:
    return [m.get_type() for m in msgs]
