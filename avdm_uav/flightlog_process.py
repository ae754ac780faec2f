"""A ``FlightRecorder`` in a process of its own, so that recording costs the flight loop one
pickle and one pipe write per record instead of the JSON, base64, zstd and MCAP work (about
170 us per 66 x 60 frame in a lockstep flight, as much as the whole simulation step).

The parent (``RecorderProcess``) checks nothing itself: the child builds the ``FlightRecorder``
(directory, free space, exclusive creation, header) and reports success or the error before
``RecorderProcess()`` returns, so a bad output directory still stops a flight before it
starts. Records then travel through a pipe (1 MiB where Linux allows it: about 250 frames of
66 x 60, over a second at 200 Hz). ``close()`` sends the end, the child finishes the file
and reports its counts and error.

When the pipe is full the parent either waits (``drop_when_behind=False``: lockstep flights,
where nothing may be lost and waiting costs only wall time) or, in a real-time flight that
must never stall on a slow disk, queues the records in memory (``backlog_bytes``, 64 MiB:
about 16,000 records of a 66 x 60 frame, 4.1 kB each, some 80 s at 200 Hz) and beyond that
drops them, counted in ``dropped``.

Faults never reach the flight: a write error in the child (a full disk: ENOSPC, EIO, a file
limit: EFBIG) stops the file there; the child tells the parent at once ("failed", with what
the file holds), the parent stops sending and ``status()`` says what was lost. A dead child
(EPIPE) is the same, seen from the parent. A flood of MAVLink is capped here, before any
encoding (``logguard.RateCap``: ``PER_TYPE_PER_S`` messages of one type and
``MAVLINK_BYTES_PER_S`` bytes of packets per second of log time); frames, estimates,
commands and events are never capped. The counts of what was capped go into the file's
``avdm-uav.recording`` metadata at close and into ``status()``.

The child ignores SIGINT and SIGTERM (Ctrl-C reaches the whole process group; the flight
decides when the log ends) and ends the file when its pipe closes. So a companion killed with
SIGKILL still leaves a complete MCAP, minus the records still in its own memory (the last
batch, 20 ms, and whatever its backlog held if the recorder was behind); if the
recorder is killed too, the file is as ``FlightRecorder`` leaves it (flushed every
``flush_interval_s``, recovered by ``read_flight``).
"""

from __future__ import annotations

import atexit
import collections
import contextlib
import fcntl
import logging
import math
import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO

import numpy as np

from avdm_common.errors import check_mono8
from avdm_common.logguard import RateCap
from avdm_uav.flightlog import (
    FRAME_TOPIC,
    TRACK_TOPICS,
    FlightLogError,
    FlightRecorder,
    check_flush_interval_s,
    check_log_time_ns,
    check_mavlink_name,
    command_values,
    estimate_values,
)
from avdm_uav.foxglove_schemas import JsonSchema, mavlink_properties

if TYPE_CHECKING:
    from avdm_uav.control.follower import Command
    from avdm_uav.model.estimate import Estimate

__all__ = ["RecorderProcess"]

PIPE_BYTES = 1 << 20  # the pipe's capacity where F_SETPIPE_SZ allows it (Linux: pipe-max-size, 1 MiB by default)
_F_SETPIPE_SZ = getattr(fcntl, "F_SETPIPE_SZ", 1031)
BACKLOG_BYTES = 64 * 2**20  # real time: records queued here while the recorder is behind (~80 s of 66 x 60 frames at 200 Hz)
RECORDER_NICE = 10  # the recorder's scheduling niceness: a frame's setpoint never waits behind a zstd chunk
BATCH_BYTES = 32 * 1024  # records are written to the pipe in batches of about this size ...
BATCH_S = 0.02  # ... or this age, whichever comes first (one write per ~8 frames instead of 3 per frame)
MAVLINK_BYTES_PER_S = 128 * 1024  # the flood cap over all MAVLink types, in packet bytes (~6x a PX4's full UDP stream)
_LEN = struct.Struct("<I")
_log = logging.getLogger(__name__)


class RecorderProcess:
    """Writes one flight's MCAP from a child process; the write methods never raise into the
    flight once it is running (bad arguments, which are programming errors, still do).

    The child is ``python -m avdm_uav.flightlog_process``: its stdin carries the records
    (each a 4-byte little-endian length and a pickle), its stdout the replies. ``counts``
    (messages written per topic) and ``error`` are the child's, known after ``close()``;
    ``dropped`` counts the records dropped here because the recorder was behind.
    """

    def __init__(self, path: str | Path, config: dict, attachments: dict[str, bytes] | None = None, *,
                 flush_interval_s: float = 0.5, min_free_bytes: int = 50 * 2**20, start_log_time_ns: int = 0,
                 drop_when_behind: bool = False, backlog_bytes: int = BACKLOG_BYTES,
                 start_timeout_s: float = 60.0) -> None:  # fmt: skip
        flush_interval_s = check_flush_interval_s(flush_interval_s)
        self.path = Path(path)
        self.drop_when_behind = bool(drop_when_behind)
        if not backlog_bytes >= 0:
            raise ValueError(f"backlog_bytes must be >= 0, got {backlog_bytes!r}")
        self.backlog_bytes = int(backlog_bytes)
        self.counts: dict[str, int] = {}
        self.error: str | None = None
        self.dropped = 0
        self.cap = RateCap(bytes_per_s=MAVLINK_BYTES_PER_S)
        self.start_log_time_ns = int(start_log_time_ns)
        self._offered = {"f": 0, "m": 0, "e": 0}  # records the flight handed over, by kind
        self._durable: dict[str, int] | None = None  # what the file holds for sure, once the child said
        self._stopped_at_ns: int | None = None
        self._failed = False  # the child's file stopped: nothing more is sent
        self._last_ns = int(start_log_time_ns)  # the log time of the last record handed to the pipe
        self._described: set[str] = set()  # MAVLink message types whose properties went to the child
        self._lock = threading.Lock()
        self._closed = False
        self._batch: list[bytes] = []  # framed records not yet written
        self._batch_bytes = 0
        self._batch_t_s = time.monotonic()
        self._batch_last_ns: int | None = None
        self._backlog: collections.deque[memoryview] = collections.deque()  # real time: what the full pipe did not take yet
        self._backlog_bytes = 0
        package_root = str(Path(__file__).resolve().parent.parent)  # the child imports this very package
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (package_root, os.environ.get("PYTHONPATH")) if p)}
        self._proc = subprocess.Popen([sys.executable, "-m", __name__], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      bufsize=0, env=env)  # fmt: skip
        assert self._proc.stdin is not None and self._proc.stdout is not None
        self._tx: int | None = self._proc.stdin.fileno()
        self._rx = self._proc.stdout.fileno()
        _grow_pipe(self._tx)
        self._write(
            pickle.dumps((str(self.path), config, attachments or {}, flush_interval_s, min_free_bytes, start_log_time_ns))
        )
        reply = self._reply(start_timeout_s)
        if self.drop_when_behind:
            os.set_blocking(self._tx, False)
        if reply is None or reply[0] != "ready":
            self._abandon()
            if reply is not None and reply[0] == "error":
                raise FlightLogError(reply[1])
            raise FlightLogError(f"cannot record the flight to {self.path}: the recorder process did not start "
                                 f"(exit code {self._proc.returncode})")  # fmt: skip
        atexit.register(self.close)  # an unclosed recorder still ends its file when the interpreter exits

    @property
    def pid(self) -> int:
        return self._proc.pid

    # -- records ---------------------------------------------------------------------
    def frame(self, seq: int, t_s: float, frame: np.ndarray, est: Estimate, cmd: Command, sent: bool, log_time_ns: int,
              active: bool = True, steady: bool = True, speed_ratio: float = math.nan) -> None:  # fmt: skip
        """One frame as it entered the model, (H, W) uint8, with its estimate and command."""
        check_mono8(frame, "a recorded frame")
        ns = check_log_time_ns(log_time_ns)  # raised here: the child could only note it
        e, c = estimate_values(est), command_values(cmd)  # plain values: the child needs no model or controller
        self._send(("f", int(seq), t_s, frame.tobytes(), frame.shape, e, c, bool(sent), ns, bool(active), bool(steady),
                    float(speed_ratio)))  # fmt: skip

    def mavlink(self, name: str, fields: dict, log_time_ns: int, properties: dict[str, JsonSchema] | None = None,
                nbytes: int | None = None) -> None:  # fmt: skip
        """A received MAVLink message as a dict of its fields; see ``FlightRecorder.mavlink``.
        Capped (``cap``): ``nbytes`` is the message's size for the byte budget (default: its
        record's size here)."""
        check_mavlink_name(name)
        ns = check_log_time_ns(log_time_ns)
        record = ("m", name, fields, ns, properties)
        size = nbytes if nbytes is not None else len(pickle.dumps(record, protocol=pickle.HIGHEST_PROTOCOL))
        with self._lock:
            if not self.cap.allow(name, size, ns / 1e9):
                return
        self._send(record)

    def mavlink_message(self, msg: Any, log_time_ns: int) -> None:
        """A received pymavlink message: its fields, and with the first of each type the
        schema properties its own description gives (C types, array lengths, units)."""
        name = msg.get_type()
        try:
            nbytes = len(msg.get_msgbuf())
        except Exception:  # a message built here, never packed
            nbytes = 64
        with self._lock:  # a flood is dropped before any encoding
            if not self.cap.allow(name, nbytes, log_time_ns / 1e9 if isinstance(log_time_ns, int) else math.nan):
                return
        fields = msg.to_dict()
        fields.pop("mavpackettype", None)
        properties = None
        if name not in self._described:
            self._described.add(name)
            properties = mavlink_properties(msg)
        check_mavlink_name(name)
        self._send(("m", name, fields, check_log_time_ns(log_time_ns), properties))

    def event(self, t_s: float, text: str, log_time_ns: int) -> None:
        self._send(("e", t_s, str(text), check_log_time_ns(log_time_ns)))

    def _send(self, record: tuple) -> None:
        kind = record[0]
        data = pickle.dumps(record, protocol=pickle.HIGHEST_PROTOCOL) if self._tx is not None and not self._failed else b""
        with self._lock:  # MAVSDK's threads record telemetry too
            self._offered[kind] += 1
            if self._tx is None or self._failed:
                return
            self._batch.append(_LEN.pack(len(data)))
            self._batch.append(data)
            self._batch_last_ns = record[8] if kind == "f" else record[3]
            self._batch_bytes += len(data) + 4
            if self._batch_bytes >= BATCH_BYTES or time.monotonic() - self._batch_t_s >= BATCH_S:
                self._flush_batch()

    def _flush_batch(self) -> None:
        """Hands the batch to the child (the lock is held). On a blocking pipe (lockstep, and
        ``close()``) this waits until the pipe took everything. In real time the pipe is
        non-blocking: what it cannot take waits in a backlog, written as the pipe drains; a
        batch that finds more than ``backlog_bytes`` (seconds of a stalled disk) still queued
        is dropped whole (no record is ever cut). A batch that finds the backlog empty always
        goes in, however big: a recorder that keeps up loses nothing."""
        if self._tx is None:
            return
        data, records = b"".join(self._batch), len(self._batch) // 2
        self._batch.clear()
        self._batch_bytes = 0
        self._batch_t_s = time.monotonic()
        self._poll_replies()
        if self._failed:
            return  # the file stopped: what the flight sends now is not recorded (status() counts it)
        try:
            if self.drop_when_behind:
                self._drain()
                if self._backlog and self._backlog_bytes + len(data) > self.backlog_bytes:
                    self.dropped += records
                    return
            self._backlog.append(memoryview(data))
            self._backlog_bytes += len(data)
            self._drain()
        except OSError as exc:  # the child died (EPIPE): fly on unrecorded
            self._tx = None
            self._stopped_at_ns = self._stopped_at_ns or self._last_ns
            gone = f"{self.path}: the recorder process is gone ({type(exc).__name__}: {exc}): the recording stopped"
            self.error = self.error or gone
            _log.error("%s; the flight goes on unrecorded", self.error)
        else:
            if self._batch_last_ns is not None:
                self._last_ns = self._batch_last_ns

    def _drain(self) -> None:
        """Writes the backlog: all of it on a blocking pipe, what the pipe takes on a
        non-blocking one."""
        assert self._tx is not None
        while self._backlog:
            view = self._backlog[0]
            try:
                n = os.write(self._tx, view)
            except BlockingIOError:
                return
            self._backlog_bytes -= n
            if n == len(view):
                self._backlog.popleft()
            else:
                self._backlog[0] = view[n:]

    def _write(self, data: bytes) -> None:
        """Writes one record to the (still blocking) pipe: the set-up record."""
        assert self._tx is not None
        view = memoryview(_LEN.pack(len(data)) + data)
        while view:
            view = view[os.write(self._tx, view) :]

    # -- the end ---------------------------------------------------------------------
    def close(self, timeout_s: float = 120.0) -> dict[str, int]:
        """Ends the file (the child writes what is still queued, what was capped, the summary
        and indexes) and returns the counts per topic."""
        with self._lock:
            if self._closed:
                return dict(self.counts)
            self._closed = True
            if self._tx is not None:
                os.set_blocking(self._tx, True)  # the end: the child catches up, nothing more is dropped
            self._flush_batch()
            if self._tx is not None and not self._failed:
                notes = {"mavlink_capped": dict(self.cap.dropped), "mavlink_capped_bytes": self.cap.dropped_bytes,
                         "mavlink_cap": {"per_type_per_s": self.cap.per_type_per_s, "bytes_per_s": self.cap.bytes_per_s},
                         "dropped_behind": self.dropped}  # fmt: skip
                with contextlib.suppress(OSError):
                    self._write(pickle.dumps(("c", notes), protocol=pickle.HIGHEST_PROTOCOL))
            self._end_records()
        atexit.unregister(self.close)
        reply = self._reply(timeout_s)
        while reply is not None and reply[0] == "failed":
            self._note_failure(reply)
            reply = self._reply(timeout_s)
        if reply is not None and reply[0] == "closed":
            self.counts, child_error, self._durable = reply[1], reply[2], reply[3]
            self._stopped_at_ns = self._stopped_at_ns or reply[4]
            self.error = self.error or child_error
        elif self.error is None:
            self.error = f"{self.path}: the recorder process ended without finishing the file"
        self._reap()
        if self.dropped:
            note = f"{self.dropped} records dropped: the recorder fell behind the flight"
            self.error = f"{self.error}; {note}" if self.error else note
        return dict(self.counts)

    def _poll_replies(self) -> None:
        """Takes a failure the child reported (never waits: one select)."""
        if self._failed or self._proc.stdout is None or self._proc.stdout.closed:
            return
        with contextlib.suppress(OSError, ValueError):
            while select.select([self._rx], [], [], 0.0)[0]:
                reply = self._reply(1.0)  # written whole by one write: all there once readable
                if reply is None or reply[0] != "failed":
                    return
                self._note_failure(reply)

    def _note_failure(self, reply: tuple) -> None:
        _, error, stopped_at_ns, durable = reply
        self._failed = True
        self.error = self.error or error
        self._stopped_at_ns = self._stopped_at_ns or stopped_at_ns
        self._durable = durable  # the child has logged the error itself (to the flight's stderr)

    def status(self) -> dict[str, Any]:
        """What the recording lost, also mid-flight: ``ok`` (every frame, estimate, command and
        event offered is in the file, or will be at close), ``error`` (one line: the file and
        the errno), ``stopped_at_s`` (log seconds after the start when the file stopped),
        ``frames_not_recorded`` and ``messages_not_recorded`` (None: not known, the recorder
        died before it could say), ``dropped_behind`` (records dropped while the recorder was
        behind) and ``mavlink_capped`` (by type: the flood cap's)."""
        with self._lock:
            self._poll_replies()
            failed = self.error is not None or self.dropped > 0
            durable = self._durable
            if durable is not None:
                msgs = sum(n for t, n in durable.items() if t != FRAME_TOPIC and t not in TRACK_TOPICS)  # the track: made there
                offered = 2 * self._offered["f"] + self._offered["m"] + self._offered["e"]
                frames_lost: int | None = max(0, self._offered["f"] - durable.get(FRAME_TOPIC, 0))
                msgs_lost: int | None = max(0, offered - msgs)
            elif failed:
                frames_lost = msgs_lost = None
            else:
                frames_lost = msgs_lost = 0
            stopped = self._stopped_at_ns
            return {
                "ok": not failed and not frames_lost and not msgs_lost,
                "error": self.error,
                "stopped_at_s": None if stopped is None else round((stopped - self.start_log_time_ns) / 1e9, 3),
                "frames_not_recorded": frames_lost,
                "messages_not_recorded": msgs_lost,
                "dropped_behind": self.dropped,
                "mavlink_capped": dict(self.cap.dropped),
            }

    def _reply(self, timeout_s: float) -> tuple | None:
        """The child's next reply, or None if it died or did not answer within ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        buf = b""
        need = 4
        while len(buf) < need:
            ready, _, _ = select.select([self._rx], [], [], max(0.0, deadline - time.monotonic()))
            if not ready:
                return None
            chunk = os.read(self._rx, need - len(buf))
            if not chunk:
                return None
            buf += chunk
            if need == 4 and len(buf) == 4:
                need += _LEN.unpack(buf)[0]
        return pickle.loads(buf[4:])

    def _abandon(self) -> None:
        self._closed = True
        self._end_records()
        self._reap()

    def _end_records(self) -> None:
        """Closes the child's stdin, also after the child died: the end of the records, on
        which the child finishes the file."""
        self._tx = None
        with contextlib.suppress(OSError):
            self._proc.stdin.close()  # type: ignore[union-attr]

    def _reap(self) -> None:
        try:
            self._proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        self._proc.stdout.close()  # type: ignore[union-attr]

    def __enter__(self) -> RecorderProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _grow_pipe(fd: int) -> None:
    with contextlib.suppress(OSError):  # elsewhere the pipe simply holds less (Linux's default: 64 KiB)
        fcntl.fcntl(fd, _F_SETPIPE_SZ, PIPE_BYTES)


# -- the child -----------------------------------------------------------------------------
def _read_exactly(stream: BinaryIO, n: int) -> bytes | None:
    data = stream.read(n)
    return data if data is not None and len(data) == n else None


def _read_record(stream: BinaryIO) -> Any:
    """The next record, or None at the end of the stream (a cut record is the end too)."""
    head = _read_exactly(stream, 4)
    if head is None:
        return None
    body = _read_exactly(stream, _LEN.unpack(head)[0])
    return None if body is None else pickle.loads(body)


def _reply_to_parent(out: BinaryIO, message: tuple) -> None:
    data = pickle.dumps(message)
    with contextlib.suppress(OSError):  # nobody is listening if the parent was killed
        out.write(_LEN.pack(len(data)) + data)
        out.flush()


def serve(records: BinaryIO, replies: BinaryIO) -> int:
    """The recorder process: the set-up record, then records until the end of ``records``."""
    setup = _read_record(records)
    if setup is None:
        return 1
    path, config, attachments, flush_interval_s, min_free_bytes, start_log_time_ns = setup
    try:
        rec = FlightRecorder(path, config, attachments, flush_interval_s=flush_interval_s, min_free_bytes=min_free_bytes,
                             clock=lambda: start_log_time_ns)  # fmt: skip
    except Exception as exc:  # every problem goes to the parent, which raises it before the flight
        _reply_to_parent(
            replies, ("error", str(exc) if isinstance(exc, FlightLogError) else f"cannot record the flight to {path}: {exc}")
        )
        return 1
    _reply_to_parent(replies, ("ready",))
    bad: str | None = None
    notes: dict | None = None
    told = False
    while (record := _read_record(records)) is not None:  # None: the flight closed the pipe or is gone
        kind = record[0]
        if rec.error is not None and not told:  # the file stopped: the flight hears it now, not at the end
            _reply_to_parent(replies, ("failed", rec.error, rec.stopped_at_ns, dict(rec.durable)))
            told = True
        try:
            if kind == "f":
                _, seq, t_s, pixels, shape, est, cmd, sent, ns, active, steady, speed_ratio = record
                rec.frame(seq, t_s, np.frombuffer(pixels, np.uint8).reshape(shape), ns)
                rec.estimate(seq, t_s, est, ns)
                rec.command(seq, t_s, cmd, sent, ns, active, steady, speed_ratio)
            elif kind == "m":
                rec.mavlink(record[1], record[2], record[3], record[4])
            elif kind == "e":
                rec.event(record[1], record[2], record[3])
            elif kind == "c":
                notes = record[1]
        except Exception as exc:  # one bad record must not lose the rest of the flight
            bad = bad or f"a {kind!r} record could not be written: {type(exc).__name__}: {exc}"
    counts = rec.close(notes)
    _reply_to_parent(replies, ("closed", counts, rec.error or bad, dict(rec.durable), rec.stopped_at_ns))
    return 0


def main() -> int:
    for sig in (signal.SIGINT, signal.SIGTERM):  # the flight, not the terminal, ends the log
        signal.signal(sig, signal.SIG_IGN)
    with contextlib.suppress(OSError):  # the log yields the CPU to the flight (pipe and backlog absorb the wait)
        os.nice(RECORDER_NICE)
    replies = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # a stray print must not corrupt the replies
    return serve(sys.stdin.buffer, replies)


if __name__ == "__main__":
    sys.exit(main())
