"""Flight recording: every flight's frames, estimates, commands, events and MAVLink traffic in
one MCAP file (https://mcap.dev/spec), and reading it back, also from a recorder that was killed.

The only module in the project that imports mcap.

File layout: chunked MCAP, zstd, ``CHUNK_SIZE`` chunks, every message JSON (``message
encoding "json"``, ``schema encoding "jsonschema"``), so Foxglove and ``mcap cat --json`` read
it without our code. Before the first chunk: the header, one metadata record ``"avdm-uav"``
(the flight's config, one JSON text per top-level key, plus ``format_version`` and
``recorder``) and one attachment per config file; at the end, before the summary, the
metadata record ``"avdm-uav.recording"`` (``close(notes)``: what the recording capped, read
back as ``FlightLog.recording``). Topics:

    /camera/image      foxglove.RawImage, mono8, data base64; plus our "seq" and "t_s" (the
                       frame's own time); "timestamp" is the message's log time
    /avdm/estimate     avdm_uav.Estimate  seq, t_s, omega_deg_s, valid, reason, contrast,
                       period_deg, response, frame_index
    /avdm/command      avdm_uav.Command   seq, t_s, law, climb_rate_m_s, thrust_norm, phase,
                       omega_deg_s, omega_set_deg_s, error_deg_s, reason, sent
    /avdm/event        avdm_uav.Event     t_s, text
    /mavlink/<NAME>    mavlink.<NAME>     the message's fields, one topic per message type
    /vehicle/fix       foxglove.LocationFix   from each GLOBAL_POSITION_INT (``flighttrack``)
    /vehicle/pose      foxglove.PoseInFrame   from each LOCAL_POSITION_NED with the latest ATTITUDE,
                                          ENU / FLU in the frame "local_enu"

The track's two channels are made here, in the recorder, from the MAVLink messages it is given
(so nothing in the flight changes) and registered with their first message: a flight without
those messages has none. Foxglove's own schemas (RawImage, LocationFix, PoseInFrame) are derived
from Foxglove's protobuf definitions (``foxglove_schemas.foxglove_schema``).

Every schema is one Foxglove's JSON Schema parser accepts (see ``foxglove_schemas``): objects
with properties of one type each, never null; ``required`` lists what every message has. So a field whose value is NaN, inf or None is
left out of its message (format 2; format 1 wrote null), and ``read_flight`` gives every
property of the channel's schema that a message lacks as None, for logs of either format.
Other floats round-trip exactly (``json`` writes ``repr``). The estimate and command fields
are tables here (``ESTIMATE_FIELDS``, ``COMMAND_FIELDS``): schema and values both come from
them. A MAVLink channel's schema comes from its first message: from the message's own
description when the caller passes it (``properties``), else from the types of its values.

Durability: the recorder's flusher thread finalises the chunk in progress and flushes the
stream to the OS every ``flush_interval_s`` when anything new was written, so a process
killed with SIGKILL loses at most about one interval: the OS keeps what was flushed and
``read_flight`` recovers every complete chunk. ``os.fsync`` runs only at ``close()`` (it
costs milliseconds and only matters if the machine itself loses power mid-flight).
The flights themselves record through ``flightlog_process.RecorderProcess``, which runs this
recorder in a child process so the flight loop does none of the encoding.

Errors: the constructor checks the directory, the free space and really creates the file
(exclusively: a flight log is never overwritten) and raises ``FlightLogError`` before the
flight. After that, recording never raises into the flight: a failing write (disk full,
the file closed or deleted) disables the recorder, ``error`` says why (the file and the
errno), it is logged, and the flight goes on. The file has no user-space buffer (mcap builds
each chunk in memory and writes it whole), so ``durable`` counts exactly the messages a full
disk or a kill can no longer take away. Bad arguments (a frame that is not 2-D uint8, a negative log time) are
programming errors and raise as everywhere in the project.
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import logging
import math
import os
import shutil
import struct
import threading
import time
import zlib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, BinaryIO, Self

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import breakup_chunk, make_reader
from mcap.records import Attachment, Channel, Chunk, Message, Metadata, Schema
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from avdm_common.errors import AVDMError, ConfigError, check_mono8
from avdm_common.logguard import write_error
from avdm_uav import __version__
from avdm_uav.flighttrack import location_fix, pose_in_frame, stamp
from avdm_uav.foxglove_schemas import (
    LOCATION_FIX,
    POSE_IN_FRAME,
    RAW_IMAGE,
    Field,
    JsonSchema,
    Kind,
    fields_schema,
    infer_properties,
    json_object,
    object_schema,
    values_reader,
    with_properties,
    without_nulls,
)
from avdm_uav.jsonsafe import finite_or_none, json_safe

if TYPE_CHECKING:  # only for the annotations: the recorder needs neither the model nor the controller
    from avdm_uav.control.follower import Command
    from avdm_uav.model.estimate import Estimate

__all__ = [
    "COMMAND_TOPIC",
    "ESTIMATE_TOPIC",
    "EVENT_TOPIC",
    "FIX_TOPIC",
    "FRAME_TOPIC",
    "MAVLINK_TOPIC_PREFIX",
    "POSE_TOPIC",
    "TRACK_TOPICS",
    "FlightLog",
    "FlightLogError",
    "FlightRecorder",
    "LoggedFrame",
    "read_flight",
]

FRAME_TOPIC = "/camera/image"
ESTIMATE_TOPIC = "/avdm/estimate"
COMMAND_TOPIC = "/avdm/command"
EVENT_TOPIC = "/avdm/event"
MAVLINK_TOPIC_PREFIX = "/mavlink/"
FIX_TOPIC = "/vehicle/fix"  # foxglove.LocationFix from GLOBAL_POSITION_INT (Foxglove's Map panel)
POSE_TOPIC = "/vehicle/pose"  # foxglove.PoseInFrame from LOCAL_POSITION_NED and ATTITUDE (the 3D panel)
TRACK_TOPICS = (FIX_TOPIC, POSE_TOPIC)  # made by the recorder from the telemetry, not offered by the flight

METADATA_NAME = "avdm-uav"
RECORDING_METADATA_NAME = "avdm-uav.recording"  # written at close: what the recording capped or lost
RECORDER = "avdm-uav"
FORMAT_VERSION = 3  # 1 wrote null where 2 leaves the field out; 3 adds the track (TRACK_TOPICS); read_flight reads all
CHUNK_SIZE = 256 * 1024  # bytes of uncompressed records per chunk
FRAME_ID = "camera"
_RESERVED_KEYS = ("format_version", "recorder")
_MAGIC = b"\x89MCAP0\r\n"
_FOOTER_RECORD = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, crc
_log = logging.getLogger(__name__)


class FlightLogError(AVDMError, OSError):
    """A flight log cannot be written or read; the message names the file."""


# -- schemas -----------------------------------------------------------------------------
# One table per channel: its schema and the values written both come from it. Estimate and
# command fields are read from the model's Estimate and the controller's Command by name, so
# logging a new attribute is one line here.
_SEQ = Field("seq", Kind.INTEGER, "the frame's sequence number", required=True)
_T_S = Field("t_s", Kind.NUMBER, "the frame's own time, s")
ESTIMATE_FIELDS = (  # attributes of avdm_uav.model.Estimate
    Field("omega_deg_s", Kind.NUMBER, "angular velocity of the image motion, deg/s (absent when not valid)"),
    Field("valid", Kind.BOOLEAN, "the estimate is valid", required=True),
    Field("reason", Kind.STRING, "why it is not valid (absent when valid)"),
    Field("contrast", Kind.NUMBER, "texture contrast over the model's window (absent where undefined)"),
    Field("period_deg", Kind.NUMBER, "texture period over the model's window, deg (absent where undefined)"),
    Field("response", Kind.NUMBER, "motion response over the model's window (absent where undefined)"),
    Field("frame_index", Kind.INTEGER, "the model's frame count", required=True),
    Field("rotation_deg_s", Kind.NUMBER, "the vehicle's rotation removed from omega, deg/s (absent: none was)"),
    Field("roi_row_offset", Kind.INTEGER, "rows the region of interest was moved from the image centre to the nadir"),
    Field("confidence", Kind.NUMBER, "how sure the estimate is, [0, 1]: 0 when invalid (absent: not measured)"),
)
COMMAND_FIELDS = (  # attributes of avdm_uav.control.Command
    Field("law", Kind.STRING, "control law: climb-rate or thrust", required=True),
    Field("climb_rate_m_s", Kind.NUMBER, "climb-rate setpoint, up positive, m/s (absent under the thrust law)"),
    Field("thrust_norm", Kind.NUMBER, "normalised collective thrust (absent under the climb-rate law)"),
    Field("phase", Kind.STRING, "the controller's phase", required=True),
    Field("omega_deg_s", Kind.NUMBER, "the (smoothed) estimate the command came from, deg/s (absent if none)"),
    Field("omega_set_deg_s", Kind.NUMBER, "the angular velocity held, deg/s (absent until calibrated)"),
    Field("error_deg_s", Kind.NUMBER, "omega - omega_set, deg/s (absent when not following)"),
    Field("reason", Kind.STRING, "why the estimate was invalid, when holding or level"),
)
_SENT = Field("sent", Kind.BOOLEAN, "it went out to the autopilot as a setpoint", required=True)
_ACTIVE = Field("active", Kind.BOOLEAN, "the vehicle was the companion's (OFFBOARD / GUIDED): the controller's command; "
                "false: the neutral setpoint streamed before", required=True)  # fmt: skip
_STEADY = Field("steady", Kind.BOOLEAN, "the flight was steady enough to calibrate on (at the cruise, not rotating)",
                required=True)  # fmt: skip
_SPEED_RATIO = Field("speed_ratio", Kind.NUMBER, "the speed along the course over the cruise, as the controller was told "
                     "(its calibration reads the estimates at the cruise; absent: not known)")  # fmt: skip
_ESTIMATE_MESSAGE = (_SEQ, _T_S, *ESTIMATE_FIELDS)
_COMMAND_MESSAGE = (_SEQ, _T_S, *COMMAND_FIELDS, _SENT, _ACTIVE, _STEADY, _SPEED_RATIO)
_EVENT_MESSAGE = (Field("t_s", Kind.NUMBER, "the flight's time, s"), Field("text", Kind.STRING, "what happened", required=True))
_FRAME_EXTRA = {  # ours, beside Foxglove's RawImage ("timestamp" is the message's log time)
    "seq": _SEQ.property() | {"description": "avdm-uav: the frame's sequence number"},
    "t_s": _T_S.property() | {"description": "avdm-uav: the frame's own time, s (absent if not finite)"},
}
_SCHEMAS: dict[str, tuple[str, JsonSchema]] = {  # topic -> (schema name, JSON schema)
    FRAME_TOPIC: ("foxglove.RawImage", with_properties(RAW_IMAGE, _FRAME_EXTRA, "A raw image: the frame as the model saw it")),
    ESTIMATE_TOPIC: ("avdm_uav.Estimate", fields_schema("avdm_uav.Estimate", "One frame's AVDM estimate", _ESTIMATE_MESSAGE)),
    COMMAND_TOPIC: ("avdm_uav.Command", fields_schema("avdm_uav.Command", "A vertical command", _COMMAND_MESSAGE)),
    EVENT_TOPIC: ("avdm_uav.Event", fields_schema("avdm_uav.Event", "Something that happened", _EVENT_MESSAGE)),
}
_TRACK_SCHEMAS: dict[str, tuple[str, JsonSchema]] = {  # registered with their first message (a flight without GPS has none)
    FIX_TOPIC: ("foxglove.LocationFix", LOCATION_FIX | {"description": "The vehicle's position from GLOBAL_POSITION_INT"}),
    POSE_TOPIC: ("foxglove.PoseInFrame", POSE_IN_FRAME | {"description": "The vehicle's pose (body FLU) in local_enu"}),
}


estimate_values: Callable[[Estimate], tuple] = values_reader(ESTIMATE_FIELDS)  # an Estimate's logged fields, plain
command_values: Callable[[Command], tuple] = values_reader(COMMAND_FIELDS)  # a Command's logged fields, plain


def mavlink_schema(name: str, properties: Mapping[str, JsonSchema]) -> JsonSchema:
    return object_schema(f"mavlink.{name}", "A MAVLink message as received: its fields (absent where NaN)", properties)


_MEDIA_TYPES = {".yaml": "application/yaml", ".yml": "application/yaml", ".json": "application/json", ".txt": "text/plain"}


# -- JSON --------------------------------------------------------------------------------
def _dumps(obj: Any) -> bytes:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()


def _config_metadata(config: Mapping[str, Any]) -> dict[str, str]:
    if not isinstance(config, Mapping):
        raise TypeError(f"config is a dict of top-level keys, got {type(config).__name__}")
    out: dict[str, str] = {}
    for key, value in config.items():
        if not isinstance(key, str):
            raise ConfigError(f"config key {key!r}: flight-log config keys are strings")
        if key in _RESERVED_KEYS:
            raise ConfigError(f"config key {key!r}: reserved by the flight log ({', '.join(_RESERVED_KEYS)})")
        out[key] = json.dumps(json_safe(value), allow_nan=False)
    out["format_version"] = str(FORMAT_VERSION)
    out["recorder"] = RECORDER
    return out


# -- the recorder --------------------------------------------------------------------------
class _FileSink:
    """The log file without a user-space buffer: every ``write`` is whole in the operating
    system when it returns (or raises), so ``tell()`` says what a crash or a full disk can no
    longer take away. mcap buffers the records itself (a chunk is one write)."""

    def __init__(self, fd: int) -> None:
        self._fd: int | None = fd
        self._pos = 0

    def write(self, data: bytes | bytearray | memoryview) -> int:
        if self._fd is None:
            raise ValueError("write to a closed flight log")
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            self._pos += n
            view = view[n:]
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        pass

    def fileno(self) -> int:
        if self._fd is None:
            raise ValueError("a closed flight log")
        return self._fd

    @property
    def closed(self) -> bool:
        return self._fd is None

    def close(self) -> None:
        fd, self._fd = self._fd, None
        if fd is not None:
            os.close(fd)


def _create(path: Path, min_free_bytes: int) -> _FileSink:
    """The new, empty log file, after checking its directory and the free space there."""
    parent = path.parent
    existing = next(p for p in (parent, *parent.parents) if p.exists())  # the root always exists
    if not existing.is_dir():
        raise FlightLogError(f"cannot record the flight to {path}: {existing} is not a directory")
    free = shutil.disk_usage(existing).free
    if free < min_free_bytes:
        raise FlightLogError(
            f"cannot record the flight to {path}: only {free / 2**20:.1f} MiB free in {existing}, "
            f"at least {min_free_bytes / 2**20:.1f} MiB needed (min_free_bytes)"
        )
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FlightLogError(f"cannot record the flight to {path}: cannot create the directory {parent} ({exc})") from exc
    try:
        return _FileSink(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), 0o644))
    except FileExistsError as exc:
        raise FlightLogError(f"cannot record the flight to {path}: the file exists (a flight log is never overwritten)") from exc
    except OSError as exc:
        raise FlightLogError(f"cannot record the flight to {path}: cannot create the file ({exc})") from exc


# Checks of the records' arguments, shared with ``RecorderProcess``, which raises them in
# the flight's process (its recorder process could only note them).
def check_flush_interval_s(flush_interval_s: float) -> float:
    if not (flush_interval_s > 0 and math.isfinite(flush_interval_s)):
        raise ValueError(f"flush_interval_s must be > 0, got {flush_interval_s!r}")
    return float(flush_interval_s)


def check_mavlink_name(name: str) -> None:
    if not isinstance(name, str) or not name:
        raise ValueError(f"a MAVLink message name is a non-empty string, got {name!r}")


def check_log_time_ns(log_time_ns: int) -> int:
    """``log_time_ns`` as an int; anything but an integer in 0..2**64-1 is a programming error."""
    if not (isinstance(log_time_ns, int | np.integer) and 0 <= log_time_ns < 2**64):
        raise ValueError(f"log_time_ns is an integer in 0..2**64-1 (ns), got {log_time_ns!r}")
    return int(log_time_ns)


class FlightRecorder:
    """Writes one flight to ``path``; use as a context manager or call ``close()``.

    Every write method is cheap (JSON encoding and an append to the chunk in memory); a
    background thread flushes every ``flush_interval_s``. ``counts`` holds the messages
    accepted per topic (after an error these include the chunk that could not be written);
    ``offered`` every message offered (also those after an error); ``durable`` the counts as
    of the last flush to the OS that succeeded (what the file holds for sure). ``error`` says
    why recording stopped, if it did (the file and the errno), ``stopped_at_ns`` the log time
    of the last record before. ``clock()`` gives the log time in ns of records written
    without an explicit ``log_time_ns``. Writes after ``close()`` or after an error are
    ignored (and counted in ``offered``).
    """

    def __init__(self, path: str | Path, config: dict, attachments: dict[str, bytes] | None = None,
                 flush_interval_s: float = 0.5, min_free_bytes: int = 50 * 2**20,
                 clock: Callable[[], int] | None = None) -> None:  # fmt: skip
        self.flush_interval_s = check_flush_interval_s(flush_interval_s)
        self.path = Path(path)
        self.counts: dict[str, int] = dict.fromkeys(_SCHEMAS, 0)
        self.offered: dict[str, int] = dict.fromkeys(_SCHEMAS, 0)
        self.durable: dict[str, int] = dict.fromkeys(_SCHEMAS, 0)
        self.error: str | None = None
        self.stopped_at_ns: int | None = None
        self._last_log_time_ns = 0
        self._clock = clock if clock is not None else time.time_ns
        metadata = _config_metadata(config)  # bad config raises before anything is created
        self._file = _create(self.path, min_free_bytes)
        self._lock = threading.Lock()
        self._channels: dict[str, int] = {}
        self._mavlink_properties: dict[str, dict[str, JsonSchema]] = {}  # by message name, until registered
        self._attitude: dict[str, Any] | None = None  # the latest ATTITUDE's fields, for the pose
        self._dirty = False
        self._closed = False
        self._durable_pos = 0  # the file's size when ``durable`` was taken
        writer = Writer(self._file, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)  # type: ignore[arg-type]
        try:
            writer.start(profile="", library=f"avdm-uav {__version__} flightlog v{FORMAT_VERSION}; {LIBRARY_IDENTIFIER}")
            self._writer: Writer | None = writer
            for topic, (name, schema) in _SCHEMAS.items():
                schema_id = writer.register_schema(name, "jsonschema", json.dumps(schema).encode())
                self._channels[topic] = writer.register_channel(topic, "json", schema_id)
            writer.add_metadata(METADATA_NAME, metadata)
            now = self._clock()
            for name, data in (attachments or {}).items():
                media_type = _MEDIA_TYPES.get(Path(name).suffix.lower(), "application/octet-stream")
                writer.add_attachment(create_time=0, log_time=now, name=name, media_type=media_type, data=bytes(data))
            self._file.flush()
        except OSError as exc:
            with contextlib.suppress(OSError):
                self._file.close()
                self.path.unlink()  # a header-less file is no flight log and would block a retry
            raise FlightLogError(f"cannot record the flight to {self.path}: writing the file header failed ({exc})") from exc
        self._stop = threading.Event()
        self._flusher = threading.Thread(target=self._flush_loop, name=f"flightlog-flush {self.path.name}", daemon=True)
        self._flusher.start()

    # -- records ---------------------------------------------------------------------
    def frame(self, seq: int, t_s: float, frame: np.ndarray, log_time_ns: int | None = None) -> None:
        """One camera frame, (H, W) uint8."""
        check_mono8(frame, "a recorded frame")
        log_time = self._log_time(log_time_ns)
        if self._writer is None:
            return  # not recording: skip the encoding
        rows, cols = frame.shape
        head = {"timestamp": stamp(log_time), "frame_id": FRAME_ID,
                "width": cols, "height": rows, "encoding": "mono8", "step": cols, "seq": int(seq)}  # fmt: skip
        if (t := finite_or_none(t_s)) is not None:
            head["t_s"] = t
        # base64 never needs JSON escaping: splicing it in saves json's scan of ~5 kB per frame
        data = b"".join((_dumps(head)[:-1], b',"data":"', base64.b64encode(np.ascontiguousarray(frame).tobytes()), b'"}'))
        self._write(FRAME_TOPIC, log_time, data, int(seq))

    def estimate(self, seq: int, t_s: float, est: Estimate | tuple, log_time_ns: int | None = None) -> None:
        """One frame's estimate: an Estimate, or its ``estimate_values`` (from a recorder process)."""
        values = est if isinstance(est, tuple) else estimate_values(est)
        message = json_object(_ESTIMATE_MESSAGE, (seq, t_s, *values))
        self._write(ESTIMATE_TOPIC, self._log_time(log_time_ns), message, int(seq))

    def command(self, seq: int, t_s: float, cmd: Command | tuple, sent: bool, log_time_ns: int | None = None,
                active: bool = True, steady: bool = True, speed_ratio: float = math.nan) -> None:  # fmt: skip
        """One controller command, or its ``command_values``; ``sent``: it went out to the
        autopilot as a setpoint; ``active``: the vehicle was the companion's (the command is
        the controller's, not the neutral setpoint streamed before); ``steady``: the controller
        was told the flight was steady enough to calibrate on; ``speed_ratio``: and its speed
        over the cruise (NaN: not known, absent from the message)."""
        values = cmd if isinstance(cmd, tuple) else command_values(cmd)
        message = json_object(_COMMAND_MESSAGE, (seq, t_s, *values, sent, active, steady, speed_ratio))
        self._write(COMMAND_TOPIC, self._log_time(log_time_ns), message, int(seq))

    def event(self, t_s: float, text: str, log_time_ns: int | None = None) -> None:
        self._write(EVENT_TOPIC, self._log_time(log_time_ns), json_object(_EVENT_MESSAGE, (t_s, text)))

    def mavlink(self, name: str, fields: Mapping[str, Any], log_time_ns: int | None = None,
                properties: Mapping[str, JsonSchema] | None = None) -> None:  # fmt: skip
        """A received MAVLink message ``name`` (e.g. ``"HEARTBEAT"``) as a dict of its fields.
        The first message of a type makes its channel's schema: from ``properties`` (the
        message's own description, ``foxglove_schemas.mavlink_properties``) or else from the
        types of ``fields``; later ones ignore ``properties``."""
        check_mavlink_name(name)
        topic = MAVLINK_TOPIC_PREFIX + name
        if self._writer is not None and topic not in self._channels:
            with self._lock:
                self._mavlink_properties.setdefault(name, dict(properties or infer_properties(fields)))
        log_time = self._log_time(log_time_ns)
        self._write(topic, log_time, without_nulls(json_safe(fields)))
        self._track(name, fields, log_time)

    def _track(self, name: str, fields: Mapping[str, Any], log_time: int) -> None:
        """The vehicle's track (``flighttrack``) from the telemetry: a fix for each
        GLOBAL_POSITION_INT, a pose for each LOCAL_POSITION_NED once an ATTITUDE is known."""
        if name == "ATTITUDE":
            self._attitude = dict(fields)
        elif name == "GLOBAL_POSITION_INT" and (fix := location_fix(fields, log_time)) is not None:
            self._write(FIX_TOPIC, log_time, fix)
        elif name == "LOCAL_POSITION_NED" and (pose := pose_in_frame(fields, self._attitude, log_time)) is not None:
            self._write(POSE_TOPIC, log_time, pose)

    # -- writing -----------------------------------------------------------------------
    def _log_time(self, log_time_ns: int | None) -> int:
        return int(self._clock()) if log_time_ns is None else check_log_time_ns(log_time_ns)

    def _write(self, topic: str, log_time: int, message: dict | bytes, seq: int | None = None) -> None:
        self.offered[topic] = self.offered.get(topic, 0) + 1
        if self._writer is None:
            return
        data = message if isinstance(message, bytes) else _dumps(message)
        with self._lock:
            if self._writer is None:
                return
            # Only the file and mcap can fail here: whatever they raise (OSError for a full
            # disk, ValueError for a closed file, ...) means the recording is broken, never
            # that the flight must stop.
            try:
                channel = self._channels.get(topic)
                if channel is None:
                    channel = self._register(topic)
                    self._note_durable()  # the channel record may close a chunk: without this message
                sequence = (self.counts.get(topic, 0) if seq is None else seq) & 0xFFFF_FFFF
                self._writer.add_message(channel, log_time, data, log_time, sequence)
            except Exception as exc:
                self._fail(exc)
                return
            self.counts[topic] = self.counts.get(topic, 0) + 1
            self._last_log_time_ns = log_time
            self._dirty = True
            self._note_durable()  # a chunk that went out now holds this message

    def _note_durable(self) -> None:
        """``durable`` = ``counts`` whenever the file grew: every message counted is in the OS."""
        if self._file.tell() != self._durable_pos:
            self._durable_pos = self._file.tell()
            self.durable = dict(self.counts)

    def _register(self, topic: str) -> int:
        assert self._writer is not None
        if topic in _TRACK_SCHEMAS:
            title, schema = _TRACK_SCHEMAS[topic]
        else:
            assert topic.startswith(MAVLINK_TOPIC_PREFIX)
            name = topic.removeprefix(MAVLINK_TOPIC_PREFIX)
            schema = mavlink_schema(name, self._mavlink_properties.pop(name, {}))
            title = schema["title"]
        self._channels[topic] = self._writer.register_channel(
            topic, "json", self._writer.register_schema(title, "jsonschema", json.dumps(schema).encode())
        )
        return self._channels[topic]

    def _flush_loop(self) -> None:
        while not self._stop.wait(self.flush_interval_s):
            with self._lock:
                if self._writer is None:
                    return
                try:
                    if self._dirty:
                        self._writer.flush()  # finishes the chunk in progress and flushes the stream
                        self._dirty = False
                        self._note_durable()
                    if os.fstat(self._file.fileno()).st_nlink == 0:
                        raise FlightLogError(f"{self.path} was deleted while recording")
                except Exception as exc:
                    self._fail(exc)
                    return

    def _fail(self, exc: Exception) -> None:
        """Stops recording after an error (the lock is held)."""
        self.error = f"{write_error(self.path, exc)}: the recording stopped"
        self.stopped_at_ns = self._last_log_time_ns
        _log.error("%s; the flight goes on unrecorded", self.error)
        self._writer = None
        with contextlib.suppress(Exception):  # the buffered tail cannot be written either: that is the error above
            self._file.close()

    def close(self, notes: Mapping[str, Any] | None = None) -> dict[str, int]:
        """Finishes the file (summary, indexes, fsync) and returns the counts per topic.
        ``notes``: what the recording capped or lost, as the metadata record
        ``RECORDING_METADATA_NAME`` (one JSON text per key), written before the summary."""
        with self._lock:
            if self._closed:
                return dict(self.counts)
            self._closed = True
        self._stop.set()
        self._flusher.join()
        with self._lock:
            if self._writer is not None:
                try:
                    if notes:
                        meta = {str(k): json.dumps(json_safe(v), allow_nan=False) for k, v in notes.items()}
                        self._writer.add_metadata(RECORDING_METADATA_NAME, meta)
                    self._writer.finish()
                    self._file.flush()
                    os.fsync(self._file.fileno())
                    self._file.close()
                except Exception as exc:
                    self._fail(exc)
                else:
                    self.durable = dict(self.counts)
                    with contextlib.suppress(OSError):  # the file's directory entry: not possible everywhere
                        _fsync_directory(self.path.parent)
                self._writer = None
        if self.error is not None:
            _log.error("flight log %s is incomplete: %s", self.path, self.error)
        return dict(self.counts)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self.close()


def _fsync_directory(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


# -- the reader ----------------------------------------------------------------------------
@dataclass(frozen=True)
class LoggedFrame:
    seq: int
    t_s: float  # the frame's own time, s (NaN if it was not finite)
    frame: np.ndarray  # (H, W) uint8, read-only
    log_time_ns: int


@dataclass(frozen=True)
class FlightLog:
    """A flight read back. Each message list is in log-time order (ties as written); every
    dict is the message's JSON plus ``"log_time_ns"``."""

    path: Path
    config: dict  # the "avdm-uav" metadata, parsed ({} if absent)
    attachments: dict[str, bytes]
    frames: list[LoggedFrame]
    estimates: list[dict]
    commands: list[dict]
    events: list[dict]
    mavlink: dict[str, list[dict]]  # by message name
    counts: dict[str, int]  # messages per topic
    schemas: dict[str, str]  # topic -> schema name
    recovered: bool  # the file had no valid summary/footer and was read record by record
    problem: str | None  # what was wrong, when recovered
    recording: dict = field(default_factory=dict)  # the recorder's notes at close (what it capped), parsed
    fixes: list[dict] = field(default_factory=list)  # FIX_TOPIC: foxglove.LocationFix (format 3; [] before, or without GPS)
    poses: list[dict] = field(default_factory=list)  # POSE_TOPIC: foxglove.PoseInFrame (format 3)


@dataclass
class _Collector:
    path: Path
    metadata: dict[str, str] | None = None
    notes: dict[str, str] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    schemas: dict[str, str] = field(default_factory=dict)
    templates: dict[str, _Template] = field(default_factory=dict)  # topic -> its schema's properties
    lists: dict[str, list[tuple[int, Any]]] = field(default_factory=dict)  # topic -> (log time, item)

    def add_metadata(self, record: Metadata) -> None:
        if record.name == METADATA_NAME:
            self.metadata = {**(self.metadata or {}), **record.metadata}
        elif record.name == RECORDING_METADATA_NAME:
            self.notes.update(record.metadata)

    def add_channel(self, channel: Channel, schema: Schema | None) -> None:
        self.counts.setdefault(channel.topic, 0)
        self.schemas[channel.topic] = schema.name if schema is not None else ""
        self.templates[channel.topic] = _template(schema)

    def is_avdm(self) -> bool:
        return self.metadata is not None or self.schemas.get(FRAME_TOPIC) == _SCHEMAS[FRAME_TOPIC][0]

    def add_message(self, channel: Channel, message: Message) -> None:
        topic = channel.topic
        self.counts[topic] = self.counts.get(topic, 0) + 1
        ours = topic in _SCHEMAS or topic in _TRACK_SCHEMAS or topic.startswith(MAVLINK_TOPIC_PREFIX)
        if not ours or channel.message_encoding != "json":
            return
        try:
            obj = json.loads(message.data)
            if not isinstance(obj, dict):
                raise TypeError(f"a JSON {type(obj).__name__}, not an object")
            item: LoggedFrame | dict
            if topic == FRAME_TOPIC:
                item = _decode_frame(obj, message.log_time)
            else:
                item = _filled(obj, self.templates.get(topic, {}))
                item["log_time_ns"] = message.log_time
        except (ValueError, KeyError, TypeError) as exc:
            raise FlightLogError(f"{self.path}: a {topic} message (log time {message.log_time} ns) is malformed: {exc}") from exc
        self.lists.setdefault(topic, []).append((message.log_time, item))

    def result(self, recovered: bool, problem: str | None) -> FlightLog:
        if not self.is_avdm():
            why = f"no {METADATA_NAME!r} metadata and no {FRAME_TOPIC} topic"
            raise FlightLogError(f"{self.path}: an MCAP file, but not a flight recorded by avdm-uav ({why})"
                                 + (f"; {problem}" if problem else ""))  # fmt: skip
        config = _parsed({k: v for k, v in (self.metadata or {}).items() if k not in _RESERVED_KEYS})
        by_topic = {t: [item for _, item in sorted(items, key=lambda p: p[0])] for t, items in self.lists.items()}
        mavlink = {t.removeprefix(MAVLINK_TOPIC_PREFIX): v for t, v in by_topic.items() if t.startswith(MAVLINK_TOPIC_PREFIX)}
        return FlightLog(self.path, config, self.attachments, by_topic.get(FRAME_TOPIC, []), by_topic.get(ESTIMATE_TOPIC, []),
                         by_topic.get(COMMAND_TOPIC, []), by_topic.get(EVENT_TOPIC, []), mavlink, self.counts,
                         self.schemas, recovered, problem, _parsed(self.notes), by_topic.get(FIX_TOPIC, []),
                         by_topic.get(POSE_TOPIC, []))  # fmt: skip


def _parsed(texts: Mapping[str, str]) -> dict[str, Any]:
    """A metadata record's JSON texts parsed (a text that is not JSON stays a string)."""
    out: dict[str, Any] = {}
    for key, text in texts.items():
        try:
            out[key] = json.loads(text)
        except ValueError:
            out[key] = text
    return out


_Template = dict[str, "_Template | None"]  # a schema's property names; nested objects' properties


def _template(schema: Schema | None) -> _Template:
    """The properties of a channel's JSON schema ({} for none, or one that is not JSON)."""
    try:
        return _properties(json.loads(schema.data)) if schema is not None and schema.encoding == "jsonschema" else {}
    except ValueError:
        return {}


def _properties(schema: Any) -> _Template:
    props = schema.get("properties") if isinstance(schema, dict) else None
    if not isinstance(props, dict):
        return {}
    return {str(k): _properties(v) if isinstance(v, dict) and v.get("type") == "object" else None for k, v in props.items()}


def _filled(obj: dict, template: _Template) -> dict:
    """``obj`` with every property of ``template`` it lacks as None (written as null by format
    1, left out by format 2), in the schema's order, then any it has beyond the schema."""
    if not template:
        return dict(obj)
    out: dict[str, Any] = dict.fromkeys(template)
    out.update(obj)
    for key, nested in template.items():
        if nested and isinstance(out[key], dict):
            out[key] = _filled(out[key], nested)
    return out


def _decode_frame(obj: dict, log_time: int) -> LoggedFrame:
    rows, cols, step = int(obj["height"]), int(obj["width"]), int(obj["step"])
    if obj["encoding"] != "mono8":
        raise ValueError(f"encoding {obj['encoding']!r}, not mono8")
    raw = base64.b64decode(obj["data"], validate=True)
    if step < cols or len(raw) != rows * step:
        raise ValueError(f"{len(raw)} bytes of data for {rows} rows of step {step} and width {cols}")
    frame = np.frombuffer(raw, dtype=np.uint8).reshape(rows, step)[:, :cols]
    t_s = obj.get("t_s")
    return LoggedFrame(int(obj["seq"]), math.nan if t_s is None else float(t_s), frame, log_time)


def read_flight(path: str | Path) -> FlightLog:
    """A flight log read back; a file the recorder did not finish (killed, disk full) or a
    truncated copy is read record by record up to its last complete record (``recovered``)."""
    path = Path(path)
    try:
        fh = path.open("rb")
    except OSError as exc:
        raise FlightLogError(f"cannot read the flight log {path}: {exc}") from exc
    with fh:
        size = os.fstat(fh.fileno()).st_size
        head = fh.read(len(_MAGIC))
        if size == 0:
            raise FlightLogError(f"{path}: an empty file (0 bytes), not a flight log")
        if head != _MAGIC:
            if _MAGIC.startswith(head):
                raise FlightLogError(f"{path}: truncated to {size} bytes, inside the MCAP magic: no flight data")
            raise FlightLogError(f"{path}: not an MCAP file (bad magic {head!r})")
        why = "no summary or footer: the recorder did not finish (killed, stopped by a write error, or the file was cut)"
        if _has_footer(fh, size):
            try:
                return _read_indexed(path, fh)
            except FlightLogError:
                raise
            except Exception as exc:  # mcap, zstd, struct...: a damaged summary or chunk
                why = f"the summary or index is unreadable ({type(exc).__name__}: {exc})"
        collector, problem = _read_records(path, fh, size)
        return collector.result(recovered=True, problem=f"{why}; {problem}")


def _has_footer(fh: BinaryIO, size: int) -> bool:
    if size < 2 * len(_MAGIC) + _FOOTER_RECORD:
        return False
    fh.seek(size - len(_MAGIC) - _FOOTER_RECORD)
    tail = fh.read(_FOOTER_RECORD + len(_MAGIC))
    return tail[0] == Opcode.FOOTER and tail[-len(_MAGIC) :] == _MAGIC


class _NoSummary(McapError):
    pass


def _read_indexed(path: Path, fh: BinaryIO) -> FlightLog:
    fh.seek(0)
    reader = make_reader(fh, validate_crcs=True)
    summary = reader.get_summary()
    if summary is None:
        raise _NoSummary("the footer points to no summary")
    collector = _Collector(path)
    for record in reader.iter_metadata():
        collector.add_metadata(record)
    for channel in summary.channels.values():
        collector.add_channel(channel, summary.schemas.get(channel.schema_id))
    if not collector.is_avdm():
        return collector.result(recovered=False, problem=None)  # raises: not ours
    for attachment in reader.iter_attachments():
        collector.attachments[attachment.name] = attachment.data
    for _, channel, message in reader.iter_messages():
        collector.add_message(channel, message)
    return collector.result(recovered=False, problem=None)


def _read_records(path: Path, fh: BinaryIO, size: int) -> tuple[_Collector, str]:
    """Reads record by record up to the end of the data section or the first record that is
    incomplete; a chunk or attachment whose CRC fails is skipped. Returns what went wrong."""
    collector = _Collector(path)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    skipped: list[str] = []
    known = {int(op) for op in Opcode}
    pos = len(_MAGIC)
    fh.seek(pos)
    while True:
        if pos == size:
            end = f"truncated at byte {size}, at the end of a complete record"
            break
        if size - pos < 9:
            end = f"truncated at byte {size}, inside the header of a record starting at byte {pos}"
            break
        opcode, length = struct.unpack("<BQ", fh.read(9))
        if opcode not in known:
            end = f"an invalid record (opcode 0x{opcode:02x}) at byte {pos}; nothing after it was read"
            break
        kind = Opcode(opcode).name.lower()
        if pos + 9 + length > size:
            end = f"truncated at byte {size}, inside a {kind} record of {length} bytes starting at byte {pos}"
            break
        body = fh.read(length)
        if opcode in (Opcode.DATA_END, Opcode.FOOTER):
            end = f"the data section is complete (it ends at byte {pos})"
            break
        try:
            records = _parse(opcode, body)
        except Exception as exc:  # a corrupt record: skip it, its framing (length) is intact
            skipped.append(f"the {kind} record at byte {pos} is corrupt ({type(exc).__name__}: {exc}) and was skipped")
            records = []
        for record in records:
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
                collector.add_channel(record, schemas.get(record.schema_id))
            elif isinstance(record, Message):
                if record.channel_id in channels:
                    collector.add_message(channels[record.channel_id], record)
            elif isinstance(record, Metadata):
                collector.add_metadata(record)
            elif isinstance(record, Attachment):
                collector.attachments[record.name] = record.data
        pos += 9 + length
    return collector, "; ".join([end, *skipped])


def _parse(opcode: int, body: bytes) -> Iterable[Schema | Channel | Message | Metadata | Attachment]:
    stream = ReadDataStream(io.BytesIO(body))
    if opcode == Opcode.CHUNK:
        return breakup_chunk(Chunk.read(stream), validate_crc=True)  # type: ignore[return-value]
    if opcode == Opcode.SCHEMA:
        return [Schema.read(stream)]
    if opcode == Opcode.CHANNEL:
        return [Channel.read(stream)]
    if opcode == Opcode.MESSAGE:
        return [Message.read(stream, len(body))]
    if opcode == Opcode.METADATA:
        return [Metadata.read(stream)]
    if opcode == Opcode.ATTACHMENT:
        (crc,) = struct.unpack("<I", body[-4:])
        if crc != 0 and crc != zlib.crc32(body[:-4]):
            raise ValueError("attachment CRC mismatch")
        return [Attachment.read(stream)]
    return []  # header, message indexes, ...: nothing to collect
