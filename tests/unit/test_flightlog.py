"""The flight recorder and reader: round trips, the MCAP as other tools see it, truncated and
foreign files, and recording errors that must not stop a flight."""

from __future__ import annotations

import base64
import itertools
import json
import logging
import math
import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from avdm_common.errors import ConfigError, FrameError
from avdm_uav.control.config import ControlLaw
from avdm_uav.control.follower import Command, Phase
from avdm_uav.flightlog import (
    COMMAND_TOPIC,
    ESTIMATE_FIELDS,
    ESTIMATE_TOPIC,
    EVENT_TOPIC,
    FIX_TOPIC,
    FRAME_TOPIC,
    POSE_TOPIC,
    FlightLogError,
    FlightRecorder,
    read_flight,
)
from avdm_uav.model.estimate import Estimate, Invalid

CONFIG = {"model": {"tau_s": 0.1, "gain": 1 / 3, "kind": "hr-balanced"}, "seed": 7, "scenario": "grating_hills.yaml"}
ATTACHMENTS = {"avdm.yaml": b"tau_s: 0.1  # s\n", "controller.yaml": b"law: climb-rate\n"}
# floats that a lossy encoder would change: repr round-trips them exactly
AWKWARD = [0.1, 1 / 3, 5e-324, 1.7976931348623157e308, -0.0, 2.220446049250313e-16, 123456.789e-7]


def frame_for(seq: int, shape: tuple[int, int] = (60, 66)) -> np.ndarray:
    return np.random.default_rng(seq).integers(0, 256, shape, dtype=np.uint8)


def counting_clock(start: int = 1_700_000_000_000_000_000, step: int = 1_000_000) -> object:
    counter = itertools.count(start, step)
    return lambda: next(counter)


def same_float(a: float | None, b: float) -> bool:
    if not math.isfinite(b):
        return a is None
    return a is not None and a == b and math.copysign(1.0, a) == math.copysign(1.0, b)


def record_flight(path: Path, n_frames: int = 300) -> dict:
    """A flight with every kind of record; returns what was written."""
    with FlightRecorder(path, CONFIG, ATTACHMENTS, clock=counting_clock()) as rec:
        rec.event(0.0, "offboard active")
        for seq in range(n_frames):
            rec.frame(seq, seq * 0.005, frame_for(seq))
            rec.estimate(seq, seq * 0.005, Estimate(AWKWARD[seq % len(AWKWARD)], True, None, 0.25, 12.5, 1e-3, seq * 0.005, seq))
        rec.event(1.5, "follower reset")
    return {"counts": rec.counts}


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("flight") / "flight.mcap"
    record_flight(path)
    return path


# -- round trips ---------------------------------------------------------------------------
def test_that_frames_estimates_commands_events_and_mavlink_round_trip_exactly(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    frames = [frame_for(0), frame_for(1, (1, 1)), frame_for(2, (66, 120))[:, ::2], np.zeros((3, 4), np.uint8) + 255]
    estimates = [
        Estimate(AWKWARD[0], True, None, AWKWARD[1], AWKWARD[2], AWKWARD[3], 0.0, 0),
        Estimate.invalid(Invalid.LOW_CONTRAST, 1, 0.005, contrast=AWKWARD[4]),
        Estimate(math.inf, False, Invalid.OUT_OF_RANGE, -math.inf, math.nan, AWKWARD[5], None, 2),
    ]
    commands = [
        Command(0.1, ControlLaw.CLIMB_RATE, AWKWARD[6], math.nan, Phase.FOLLOWING, 1 / 7, 2 / 7, -1 / 7, None),
        Command(0.2, ControlLaw.THRUST, math.nan, 0.55, Phase.HOLDING, math.nan, 0.3, math.nan, "low-contrast"),
    ]
    mav_in = {"type": np.uint8(2), "custom_mode": np.int64(393216), "alt": np.float32(0.5), "vx": math.nan,
              "text": b"PreArm: ok\0\0\0", "raw": b"\xff\x00\x01", "q": np.array([1.0, 0.0, np.inf]), "ok": np.bool_(True),
              "nested": {"a": [1, 2.5, math.nan]}}  # fmt: skip
    # NaN and inf are left out of the file, an array holding one as a whole; read back as None
    mav_out = {"type": 2, "custom_mode": 393216, "alt": 0.5, "vx": None, "text": "PreArm: ok", "raw": [255, 0, 1],
               "q": None, "ok": True, "nested": {"a": None}}  # fmt: skip
    with FlightRecorder(path, CONFIG, ATTACHMENTS) as rec:
        for seq, frame in enumerate(frames):
            rec.frame(seq, AWKWARD[seq], frame, log_time_ns=1000 + seq)
        rec.frame(9, math.nan, frames[0], log_time_ns=2000)
        for seq, est in enumerate(estimates):
            rec.estimate(seq, AWKWARD[seq], est)
        for seq, cmd in enumerate(commands):
            rec.command(seq, cmd.t_s, cmd, sent=seq == 0)
        rec.event(3.25, "link lost")
        rec.mavlink("HEARTBEAT", mav_in)
        rec.mavlink("HEARTBEAT", {"type": 6})
        rec.mavlink("ATTITUDE", {"roll": AWKWARD[1]})
    log = read_flight(path)

    assert not log.recovered and log.problem is None
    assert [f.seq for f in log.frames] == [0, 1, 2, 3, 9]
    for got, want in zip(log.frames, [*frames, frames[0]], strict=True):
        assert got.frame.dtype == np.uint8 and got.frame.shape == want.shape
        assert got.frame.tobytes() == want.tobytes()
    assert [f.t_s for f in log.frames[:4]] == AWKWARD[:4] and math.isnan(log.frames[4].t_s)
    assert [f.log_time_ns for f in log.frames] == [1000, 1001, 1002, 1003, 2000]

    for seq, (got, want) in enumerate(zip(log.estimates, estimates, strict=True)):
        assert got["seq"] == seq and got["frame_index"] == want.frame_index and got["valid"] is want.valid
        assert got["reason"] == (None if want.reason is None else want.reason.value)
        for key in ("omega_deg_s", "contrast", "period_deg", "response"):
            assert same_float(got[key], getattr(want, key)), key
        assert same_float(got["t_s"], AWKWARD[seq])
    assert len(log.estimates) == 3 and len(log.commands) == 2
    assert log.estimates[1]["reason"] == "low-contrast" and log.estimates[1]["omega_deg_s"] is None

    for seq, (got, want) in enumerate(zip(log.commands, commands, strict=True)):
        assert got["law"] == want.law.value and got["phase"] == want.phase.value and got["reason"] == want.reason
        assert got["sent"] is (seq == 0)
        for key in ("t_s", "climb_rate_m_s", "thrust_norm", "omega_deg_s", "omega_set_deg_s", "error_deg_s"):
            assert same_float(got[key], getattr(want, key)), key

    assert [(e["t_s"], e["text"]) for e in log.events] == [(3.25, "link lost")]
    later = {k: None for k in mav_out} | {"type": 6}  # the schema is the first message's
    assert [{k: v for k, v in m.items() if k != "log_time_ns"} for m in log.mavlink["HEARTBEAT"]] == [mav_out, later]
    assert log.mavlink["ATTITUDE"][0]["roll"] == AWKWARD[1]
    assert log.config == CONFIG
    assert log.attachments == ATTACHMENTS
    assert log.counts == {FRAME_TOPIC: 5, ESTIMATE_TOPIC: 3, COMMAND_TOPIC: 2, EVENT_TOPIC: 1,
                          "/mavlink/HEARTBEAT": 2, "/mavlink/ATTITUDE": 1}  # fmt: skip
    assert log.counts == rec.counts
    assert log.schemas["/mavlink/HEARTBEAT"] == "mavlink.HEARTBEAT" and log.schemas[COMMAND_TOPIC] == "avdm_uav.Command"


def test_that_a_format_1_log_with_nulls_reads_as_before(tmp_path: Path) -> None:
    """Format 1 wrote null for NaN under union-typed schemas (and MAVLink schemas without
    properties); format 2 leaves such fields out. Both read the same."""
    num = {"type": ["number", "null"]}
    schemas = {FRAME_TOPIC: ("foxglove.RawImage", {"type": "object", "properties": {"seq": {"type": "integer"}, "t_s": num}}),
               ESTIMATE_TOPIC: ("avdm_uav.Estimate", {"type": "object", "properties": {"omega_deg_s": num}}),
               "/mavlink/HEARTBEAT": ("mavlink.HEARTBEAT", {"type": "object"})}  # fmt: skip
    frame = frame_for(0, (2, 3))
    image = {"width": 3, "height": 2, "encoding": "mono8", "step": 3, "data": base64.b64encode(frame.tobytes()).decode(),
             "seq": 0, "t_s": None}  # fmt: skip
    messages = [(FRAME_TOPIC, image), (ESTIMATE_TOPIC, {"seq": 0, "t_s": None, "omega_deg_s": None, "reason": "warming-up"}),
                ("/mavlink/HEARTBEAT", {"type": 2, "vx": None})]  # fmt: skip
    path = tmp_path / "v1.mcap"
    with path.open("wb") as fh:
        w = Writer(fh)
        w.start(library="avdm-uav 0.1 flightlog v1")
        w.add_metadata("avdm-uav", {"format_version": "1", "recorder": "avdm-uav", "seed": "7"})
        channels = {t: w.register_channel(t, "json", w.register_schema(n, "jsonschema", json.dumps(s).encode()))
                    for t, (n, s) in schemas.items()}  # fmt: skip
        for t, obj in messages:
            w.add_message(channels[t], 10, json.dumps(obj).encode(), 10)
        w.finish()
    log = read_flight(path)
    assert log.config == {"seed": 7} and math.isnan(log.frames[0].t_s) and log.frames[0].frame.tobytes() == frame.tobytes()
    assert log.estimates == [{"seq": 0, "t_s": None, "omega_deg_s": None, "reason": "warming-up", "log_time_ns": 10}]
    assert log.mavlink["HEARTBEAT"] == [{"type": 2, "vx": None, "log_time_ns": 10}]


def test_that_a_format_2_log_without_the_track_reads_with_no_fixes_or_poses(tmp_path: Path) -> None:
    """Format 2 had no /vehicle/fix, /vehicle/pose and no required lists; it reads as before."""
    raw_image = {
        "type": "object",
        "properties": {"width": {"type": "integer"}, "seq": {"type": "integer"}, "t_s": {"type": "number"}},
    }
    path = tmp_path / "v2.mcap"
    frame = frame_for(1, (2, 3))
    image = {"timestamp": {"sec": 0, "nsec": 7}, "frame_id": "camera", "width": 3, "height": 2, "encoding": "mono8", "step": 3,
             "data": base64.b64encode(frame.tobytes()).decode(), "seq": 0}  # fmt: skip
    with path.open("wb") as fh:
        w = Writer(fh)
        w.start(library="avdm-uav 0.1 flightlog v2")
        w.add_metadata("avdm-uav", {"format_version": "2", "recorder": "avdm-uav", "seed": "7"})
        frames = w.register_channel(
            FRAME_TOPIC, "json", w.register_schema("foxglove.RawImage", "jsonschema", json.dumps(raw_image).encode())
        )
        gpi = w.register_channel("/mavlink/GLOBAL_POSITION_INT", "json",
                                 w.register_schema("mavlink.GLOBAL_POSITION_INT", "jsonschema", b'{"type": "object", "properties": {}}'))  # fmt: skip
        w.add_message(frames, 7, json.dumps(image).encode(), 7)
        w.add_message(gpi, 8, json.dumps({"lat": 473977420, "lon": 85455940, "alt": 488000}).encode(), 8)
        w.finish()
    log = read_flight(path)
    assert (
        log.fixes == log.poses == [] and log.mavlink["GLOBAL_POSITION_INT"][0]["lat"] == 473977420
    )  # nothing is made on reading
    assert math.isnan(log.frames[0].t_s) and log.frames[0].frame.tobytes() == frame.tobytes() and log.config == {"seed": 7}


def test_that_the_recorder_makes_the_track_from_the_telemetry_and_only_when_it_can(tmp_path: Path) -> None:
    gpi = {"time_boot_ms": 1, "lat": 473977420, "lon": 85455940, "alt": 488500, "relative_alt": 500, "vx": 0, "vy": 0, "vz": 0,
           "hdg": 65535}  # fmt: skip
    with FlightRecorder(tmp_path / "f.mcap", {}) as rec:
        rec.mavlink("LOCAL_POSITION_NED", {"x": 1.0, "y": 0.0, "z": -0.5}, log_time_ns=1)  # no attitude yet
        rec.mavlink("GLOBAL_POSITION_INT", gpi | {"alt": math.nan}, log_time_ns=2)  # no altitude: no fix
        rec.mavlink("GLOBAL_POSITION_INT", gpi | {"lat": "n/a"}, log_time_ns=3)  # nonsense: no fix, no error
        rec.mavlink("ATTITUDE", {"roll": 0.0, "pitch": 0.0, "yaw": math.pi}, log_time_ns=4)  # heading south
        rec.mavlink("LOCAL_POSITION_NED", {"x": 1.0, "y": 0.0, "z": -0.5}, log_time_ns=5)
        rec.mavlink("GLOBAL_POSITION_INT", gpi, log_time_ns=6)
    assert rec.error is None and rec.counts[FIX_TOPIC] == rec.counts[POSE_TOPIC] == 1
    log = read_flight(tmp_path / "f.mcap")
    (fix,), (pose,) = log.fixes, log.poses
    assert (fix["latitude"], fix["altitude"], fix["heading"], fix["log_time_ns"]) == (47.397742, 488.5, None, 6)
    assert pose["pose"]["position"] == {"x": 0.0, "y": 1.0, "z": 0.5} and pose["log_time_ns"] == 5
    q = pose["pose"]["orientation"]
    assert (q["w"], q["z"]) == pytest.approx((math.sqrt(0.5), -math.sqrt(0.5)))  # south: -90 deg about ENU's z
    with FlightRecorder(tmp_path / "g.mcap", {}) as rec:  # no telemetry: no track channels at all
        rec.mavlink("HEARTBEAT", {"type": 2}, log_time_ns=1)
    assert set(read_flight(tmp_path / "g.mcap").schemas) == {FRAME_TOPIC, ESTIMATE_TOPIC, COMMAND_TOPIC, EVENT_TOPIC,
                                                            "/mavlink/HEARTBEAT"}  # fmt: skip


def test_that_fields_left_out_for_nan_read_back_as_none_in_schema_order(tmp_path: Path) -> None:
    est = Estimate.invalid(Invalid.WARMING_UP, 4)
    with FlightRecorder(tmp_path / "f.mcap", {}) as rec:
        rec.estimate(4, math.inf, est, log_time_ns=1)
    with (tmp_path / "f.mcap").open("rb") as fh:
        ((_, _, message),) = make_reader(fh).iter_messages(topics=[ESTIMATE_TOPIC])
    assert b"null" not in message.data
    assert json.loads(message.data) == {"seq": 4, "valid": False, "reason": "warming-up", "frame_index": 4, "roi_row_offset": 0,
                                        "confidence": 0.0}  # fmt: skip
    (got,) = read_flight(tmp_path / "f.mcap").estimates
    assert got == {"seq": 4, "t_s": None, "omega_deg_s": None, "valid": False, "reason": "warming-up", "contrast": None,
                   "period_deg": None, "response": None, "frame_index": 4, "rotation_deg_s": None, "roi_row_offset": 0,
                   "confidence": 0.0, "log_time_ns": 1}  # fmt: skip
    assert list(got) == ["seq", "t_s", *(f.name for f in ESTIMATE_FIELDS), "log_time_ns"]


def test_that_records_without_a_time_take_the_clock(tmp_path: Path) -> None:
    with FlightRecorder(tmp_path / "f.mcap", {}, clock=counting_clock(5_000, 10)) as rec:  # the attachments' time: 5000
        rec.frame(0, 0.0, frame_for(0))
        rec.event(0.0, "x")
        rec.event(0.0, "y", log_time_ns=42)
    log = read_flight(tmp_path / "f.mcap")
    assert log.frames[0].log_time_ns == 5_010
    assert [e["log_time_ns"] for e in log.events] == [42, 5_020]  # log-time order
    assert log.config == {}


def test_that_bad_frames_raise_frame_error_and_recording_goes_on(tmp_path: Path) -> None:
    with FlightRecorder(tmp_path / "f.mcap", {}) as rec:
        for bad in (np.zeros((4, 4), np.float32), np.zeros((4, 4, 3), np.uint8), [[0, 1]]):
            with pytest.raises(FrameError, match="2-D uint8"):
                rec.frame(0, 0.0, bad)  # type: ignore[arg-type]
        rec.frame(1, 0.0, frame_for(1))
    assert rec.error is None and read_flight(tmp_path / "f.mcap").counts[FRAME_TOPIC] == 1


def test_that_reserved_config_keys_raise_config_error_before_a_file_exists(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="recorder"):
        FlightRecorder(tmp_path / "f.mcap", {"recorder": "me"})
    assert not (tmp_path / "f.mcap").exists()


def test_that_close_is_idempotent_and_later_writes_are_ignored(tmp_path: Path) -> None:
    rec = FlightRecorder(tmp_path / "f.mcap", {})
    rec.frame(0, 0.0, frame_for(0))
    first = rec.close()
    rec.frame(1, 0.0, frame_for(1))
    rec.event(0.0, "after close")
    assert rec.close() == first == rec.counts
    assert first[FRAME_TOPIC] == 1 and read_flight(tmp_path / "f.mcap").counts[EVENT_TOPIC] == 0


# -- the file as other MCAP tools see it ---------------------------------------------------
def test_that_the_mcap_reader_alone_sees_our_schemas_counts_and_a_foxglove_raw_image(flight: Path) -> None:
    with flight.open("rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        channels = {c.topic: c for c in summary.channels.values()}
        schemas = {topic: summary.schemas[c.schema_id] for topic, c in channels.items()}
        assert {t: s.name for t, s in schemas.items()} == {FRAME_TOPIC: "foxglove.RawImage", ESTIMATE_TOPIC: "avdm_uav.Estimate",
                                                           COMMAND_TOPIC: "avdm_uav.Command", EVENT_TOPIC: "avdm_uav.Event"}  # fmt: skip
        assert all(s.encoding == "jsonschema" for s in schemas.values())
        assert all(c.message_encoding == "json" for c in channels.values())
        raw_image = json.loads(schemas[FRAME_TOPIC].data)
        assert {"timestamp", "frame_id", "width", "height", "encoding", "step", "data", "seq", "t_s"} <= set(
            raw_image["properties"]
        )
        counts = {summary.channels[i].topic: n for i, n in summary.statistics.channel_message_counts.items()}
        assert counts == {FRAME_TOPIC: 300, ESTIMATE_TOPIC: 300, EVENT_TOPIC: 2}
        assert summary.statistics.chunk_count >= 3  # what the truncation test relies on

        seen = 0
        for schema, channel, message in reader.iter_messages(topics=[FRAME_TOPIC]):
            assert schema is not None and schema.name == "foxglove.RawImage" and channel.message_encoding == "json"
            obj = json.loads(message.data)
            expected = frame_for(obj["seq"])
            assert (obj["width"], obj["height"], obj["encoding"], obj["step"]) == (66, 60, "mono8", 66)
            assert base64.b64decode(obj["data"]) == expected.tobytes()
            assert obj["timestamp"] == {"sec": message.log_time // 10**9, "nsec": message.log_time % 10**9}
            assert obj["t_s"] == obj["seq"] * 0.005 and message.sequence == obj["seq"]
            seen += 1
        assert seen == 300

        (metadata,) = list(reader.iter_metadata())
        assert metadata.name == "avdm-uav" and all(isinstance(v, str) for v in metadata.metadata.values())
        assert metadata.metadata["recorder"] == "avdm-uav" and metadata.metadata["format_version"] == "3"
        assert json.loads(metadata.metadata["model"]) == CONFIG["model"]
        assert {a.name: (a.media_type, a.data) for a in reader.iter_attachments()} == {
            name: ("application/yaml", data) for name, data in ATTACHMENTS.items()
        }


# -- truncated, corrupt and foreign files ------------------------------------------------
def test_that_a_cut_file_is_recovered_up_to_its_last_whole_chunk(flight: Path, tmp_path: Path) -> None:
    data = flight.read_bytes()
    with flight.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    data_end = max(c.chunk_start_offset + c.chunk_length + c.message_index_length for c in chunks)
    cuts = {chunks[0].chunk_start_offset, chunks[0].chunk_start_offset + 100, chunks[1].chunk_start_offset + 9,
            chunks[-1].chunk_start_offset + chunks[-1].chunk_length // 2, data_end, data_end + 5, len(data) - 1}  # fmt: skip
    for c in chunks:
        end = c.chunk_start_offset + c.chunk_length
        cuts |= {end - 1, end, end + 1, end + c.message_index_length}
    full = read_flight(flight)
    for cut in sorted(cuts):
        path = tmp_path / f"cut{cut}.mcap"
        path.write_bytes(data[:cut])
        log = read_flight(path)
        whole = [c for c in chunks if c.chunk_start_offset + c.chunk_length <= cut]
        last_time = max((c.message_end_time for c in whole), default=-1)
        expected = [f for f in full.frames if f.log_time_ns <= last_time]
        assert log.recovered and log.problem, cut
        assert len(log.frames) == len(expected), cut
        assert all(a.seq == b.seq and a.frame.tobytes() == b.frame.tobytes() for a, b in zip(log.frames, expected, strict=True))
        assert log.estimates == [e for e in full.estimates if e["log_time_ns"] <= last_time]
        assert log.config == CONFIG and log.attachments == ATTACHMENTS
        if cut < data_end + 13:  # the data-end record: opcode, length, crc
            assert f"truncated at byte {cut}" in log.problem
        else:
            assert "the data section is complete" in log.problem and len(log.frames) == 300
    assert 0 < len(read_flight(tmp_path / f"cut{chunks[1].chunk_start_offset + 9}.mcap").frames) < 300


def test_that_a_chunk_with_a_bad_crc_is_skipped_and_the_rest_kept(flight: Path, tmp_path: Path) -> None:
    data = bytearray(flight.read_bytes())
    with flight.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    bad = chunks[1]
    data[bad.chunk_start_offset + bad.chunk_length - 10] ^= 0xFF  # inside the compressed records
    path = tmp_path / "crc.mcap"
    path.write_bytes(bytes(data))
    log = read_flight(path)
    full = read_flight(flight)
    lost = [f for f in full.frames if bad.message_start_time <= f.log_time_ns <= bad.message_end_time]
    assert log.recovered and "corrupt" in (log.problem or "")
    assert lost and [f.seq for f in log.frames] == [f.seq for f in full.frames if f not in lost]


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", "empty file"),
        (b"hello, this is not a flight log at all", r"not an MCAP file \(bad magic"),
        (b"\x89MCA", "inside the MCAP magic"),
    ],
)
def test_that_files_that_are_not_mcap_raise_a_clear_error(tmp_path: Path, content: bytes, message: str) -> None:
    path = tmp_path / "x.mcap"
    path.write_bytes(content)
    with pytest.raises(FlightLogError, match=message) as info:
        read_flight(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize("finished", [True, False])
def test_that_an_mcap_from_another_program_raises(tmp_path: Path, finished: bool) -> None:
    path = tmp_path / "other.mcap"
    with path.open("wb") as fh:
        writer = Writer(fh)
        writer.start(library="someone-else")
        schema = writer.register_schema("geometry.Pose", "jsonschema", b'{"type": "object"}')
        channel = writer.register_channel("/pose", "json", schema)
        writer.add_metadata("other-tool", {"k": "v"})
        for i in range(10):
            writer.add_message(channel, i, b'{"x": 1}', i)
        if finished:
            writer.finish()
        else:
            writer.flush()
    with pytest.raises(FlightLogError, match="an MCAP file, but not a flight recorded by avdm-uav") as info:
        read_flight(path)
    assert str(path) in str(info.value)


def test_that_a_missing_file_raises_flight_log_error(tmp_path: Path) -> None:
    with pytest.raises(FlightLogError, match="cannot read"):
        read_flight(tmp_path / "nope.mcap")


# -- checks at construction -------------------------------------------------------------
def test_that_a_path_under_a_regular_file_raises_at_construction(tmp_path: Path) -> None:
    (tmp_path / "afile").write_text("x")
    for path in (tmp_path / "afile" / "f.mcap", tmp_path / "afile" / "sub" / "f.mcap"):
        with pytest.raises(FlightLogError, match="afile is not a directory") as info:
            FlightRecorder(path, {})
        assert str(path) in str(info.value)


def test_that_a_read_only_directory_raises_at_construction(tmp_path: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        probe = ro / "probe"
        try:
            probe.touch()
        except PermissionError:
            pass
        else:
            probe.unlink()
            pytest.skip("running as root (or with CAP_DAC_OVERRIDE): chmod 0o500 does not stop writes")
        with pytest.raises(FlightLogError, match="cannot create the file"):
            FlightRecorder(ro / "f.mcap", {})
    finally:
        ro.chmod(0o700)


def test_that_too_little_free_space_raises_at_construction_and_creates_nothing(tmp_path: Path) -> None:
    total = shutil.disk_usage(tmp_path).total
    with pytest.raises(FlightLogError, match="MiB free") as info:
        FlightRecorder(tmp_path / "new" / "f.mcap", {}, min_free_bytes=total + 1)
    assert str(tmp_path / "new" / "f.mcap") in str(info.value)
    assert not (tmp_path / "new").exists()


def test_that_an_existing_flight_log_is_never_overwritten(flight: Path) -> None:
    before = flight.read_bytes()
    with pytest.raises(FlightLogError, match="exists"):
        FlightRecorder(flight, {})
    assert flight.read_bytes() == before


def test_that_the_parent_directory_is_created(tmp_path: Path) -> None:
    with FlightRecorder(tmp_path / "runs" / "2024" / "f.mcap", {}) as rec:
        rec.event(0.0, "x")
    assert read_flight(tmp_path / "runs" / "2024" / "f.mcap").counts[EVENT_TOPIC] == 1


# -- durability and errors while recording -------------------------------------------------
def wait_for(condition: object, timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():  # type: ignore[operator]
            return True
        time.sleep(0.01)
    return False


def test_that_records_reach_the_file_within_a_flush_interval_without_further_writes(tmp_path: Path) -> None:
    slow, fast = tmp_path / "slow.mcap", tmp_path / "fast.mcap"
    with (
        FlightRecorder(slow, CONFIG, flush_interval_s=60.0) as rec_slow,
        FlightRecorder(fast, CONFIG, flush_interval_s=0.1) as rec,
    ):
        for seq in range(10):
            rec_slow.frame(seq, 0.0, frame_for(seq))
            rec.frame(seq, 0.0, frame_for(seq))
        time.sleep(0.4)
        unflushed, flushed = read_flight(slow), read_flight(fast)  # while both are still recording
        assert unflushed.recovered and unflushed.frames == []  # the chunk is still in memory
        assert flushed.recovered and [f.frame.tobytes() for f in flushed.frames] == [frame_for(s).tobytes() for s in range(10)]
    assert not read_flight(fast).recovered


def fd_of(path: Path) -> int:
    for name in os.listdir("/proc/self/fd"):
        try:
            if os.readlink(f"/proc/self/fd/{name}") == str(path):
                return int(name)
        except OSError:
            continue
    raise AssertionError(f"{path} is not open")


@pytest.mark.skipif(not (os.path.exists("/dev/full") and os.path.isdir("/proc/self/fd")), reason="needs Linux /dev/full")
@pytest.mark.parametrize("flush_interval_s", [0.05, 60.0], ids=["in-the-flusher", "in-the-flight-thread"])
def test_that_a_full_disk_mid_flight_disables_the_recorder_without_raising(
    tmp_path: Path, flush_interval_s: float, caplog: pytest.LogCaptureFixture
) -> None:
    path = tmp_path / "f.mcap"
    rec = FlightRecorder(path, CONFIG, flush_interval_s=flush_interval_s)
    for seq in range(100):  # > one chunk: on disk before the disk "fills"
        rec.frame(seq, 0.0, frame_for(seq))
    time.sleep(0.2)
    full = os.open("/dev/full", os.O_WRONLY)
    os.dup2(full, fd_of(path))  # every later write fails with ENOSPC
    os.close(full)
    with caplog.at_level(logging.ERROR, logger="avdm_uav.flightlog"):
        for seq in range(100, 400):
            rec.frame(seq, 0.0, frame_for(seq))  # must not raise
            rec.event(0.0, "still flying")
            if seq == 150:
                time.sleep(0.3)
        assert rec.error is not None and "No space left" in rec.error and str(path) in rec.error
        counts = rec.close()
    assert counts == rec.counts and 100 <= counts[FRAME_TOPIC] < 400
    assert any("No space left" in r.getMessage() for r in caplog.records)
    log = read_flight(path)
    assert log.recovered and len(log.frames) >= 40  # the complete chunks written before the disk filled
    assert all(f.frame.tobytes() == frame_for(f.seq).tobytes() for f in log.frames)


def test_that_a_log_deleted_mid_flight_disables_the_recorder_without_raising(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    rec = FlightRecorder(path, {}, flush_interval_s=0.05)
    rec.frame(0, 0.0, frame_for(0))
    path.unlink()
    assert wait_for(lambda: rec.error is not None)
    assert "deleted" in (rec.error or "")
    rec.frame(1, 0.0, frame_for(1))
    assert rec.close()[FRAME_TOPIC] == 1
