"""MAVLink 2 wire: encoding, signing, garbage, tlogs, with the real pymavlink."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest

from avdm_common.mavwire import (
    MemoryLink,
    TlogWriter,
    Wire,
    load_key,
    mav,
    px4_custom_mode,
    px4_mode_parts,
    read_tlog,
    split_packets,
)

KEY = bytes(range(32))


def hb() -> object:
    return mav.MAVLink_heartbeat_message(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, 0, 0, 0, 3)


def test_that_messages_cross_a_memory_link_as_mavlink_2() -> None:
    link = MemoryLink(Wire(255, 191), Wire(1, 1))
    link.a.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    (msg,) = link.b.poll()
    assert msg.get_type() == "COMMAND_LONG" and msg.command == 400 and msg.param1 == 1.0
    assert msg.get_srcSystem() == 255 and msg.get_srcComponent() == 191
    assert msg.get_msgbuf()[0] == 0xFD  # the MAVLink 2 marker


def test_that_signed_messages_with_the_right_key_are_accepted() -> None:
    link = MemoryLink(Wire(255, 191, KEY), Wire(1, 1, KEY))
    link.a.send(hb())
    assert [m.get_type() for m in link.b.poll()] == ["HEARTBEAT"]


def test_that_unsigned_and_wrongly_signed_messages_are_rejected_when_signing() -> None:
    receiver = Wire(1, 1, KEY)
    link = MemoryLink(Wire(255, 191, KEY), receiver)
    link.a.send_bytes(Wire(255, 191).pack(hb()))  # unsigned
    link.a.send_bytes(Wire(255, 191, bytes(32)).pack(hb()))  # another key
    assert link.b.poll() == []
    assert receiver.bad == 2


def test_that_a_forged_packet_from_the_future_does_not_lock_the_stream_out() -> None:
    sender = Wire(255, 191, KEY)
    forger = Wire(255, 191, b"\x01" * 32)
    forger.mav.signing.timestamp = sender.mav.signing.timestamp + 10**9  # far in the future
    receiver = Wire(1, 1, KEY)
    link = MemoryLink(sender, receiver)
    link.a.send_bytes(forger.pack(hb()))
    assert link.b.poll() == []
    link.a.send(hb())  # pymavlink 2.4.50 alone would now reject this as a replay
    assert [m.get_type() for m in link.b.poll()] == ["HEARTBEAT"]


def test_that_a_replayed_signed_packet_is_rejected() -> None:
    sender, receiver = Wire(255, 191, KEY), Wire(1, 1, KEY)
    data = sender.pack(hb())
    link = MemoryLink(sender, receiver)
    link.a.send_bytes(data)
    link.a.send_bytes(data)
    assert len(link.b.poll()) == 1


def test_that_garbage_is_counted_and_does_not_break_parsing() -> None:
    receiver = Wire(1, 1)
    link = MemoryLink(Wire(255, 191), receiver)
    for junk in (b"\x00" * 50, b"\xfd\xff\xff\xff" * 20, bytes(range(256)), b"\xfe\x09" + b"A" * 30):
        link.a.send_bytes(junk)
        link.b.poll()
    link.a.send(hb())
    assert [m.get_type() for m in link.b.poll()] == ["HEARTBEAT"]
    assert receiver.bad >= 1


def test_that_px4_modes_pack_main_and_sub() -> None:
    assert px4_custom_mode(6) == 6 << 16
    assert px4_mode_parts(px4_custom_mode(4, 3)) == (4, 3)


def test_that_a_tlog_of_both_directions_reads_back_with_pymavlink(tmp_path: Path) -> None:
    path = tmp_path / "flight.tlog"
    log = TlogWriter(path)
    a, b = Wire(255, 191), Wire(1, 1)
    link = MemoryLink(a, b)
    link.a.tlog = log
    link.b.tlog = log
    link.a.send(mav.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    link.b.poll()
    link.b.send(mav.MAVLink_command_ack_message(400, 0))
    link.a.poll()
    log.close()
    records = read_tlog(path)
    assert [m.get_type() for _, m in records] == ["COMMAND_LONG", "COMMAND_LONG", "COMMAND_ACK", "COMMAND_ACK"]
    raw = path.read_bytes()
    (t_us,) = struct.unpack(">Q", raw[:8])
    assert t_us > 1_600_000_000 * 1_000_000 and raw[8] == 0xFD


def test_that_a_datagram_is_cut_into_whole_packets_signed_or_not() -> None:
    plain = Wire(1, 1).pack(hb())
    signed = Wire(1, 1, KEY).pack(mav.MAVLink_command_ack_message(400, 0))
    v1 = bytes([0xFE, 2, 0, 1, 1, 0, 0xAA, 0xBB, 0x12, 0x34])  # a MAVLink 1 packet with a 2-byte payload
    assert len(signed) == len(Wire(1, 1).pack(mav.MAVLink_command_ack_message(400, 0))) + 13
    data = b"\x00junk" + plain + signed + v1 + plain[:7]  # noise before, a cut packet after
    assert split_packets(data) == [plain, signed, v1]
    assert split_packets(b"") == [] and split_packets(b"\xfd") == []


def test_that_write_stream_gives_each_packet_of_a_datagram_its_own_tlog_record(tmp_path: Path) -> None:
    path = tmp_path / "raw.tlog"
    log = TlogWriter(path, clock=lambda: 100.0)
    w = Wire(1, 1)
    log.write_stream(w.pack(hb()) + w.pack(mav.MAVLink_command_ack_message(400, 0)))
    log.close()
    log.write(w.pack(hb()))  # a late packet after close is dropped, not an error
    records = read_tlog(path)
    assert [m.get_type() for _, m in records] == ["HEARTBEAT", "COMMAND_ACK"]
    assert [t for t, _ in records] == [100.0, 100.0] and log.records == 2


def test_that_a_key_file_is_32_bytes_or_64_hex_digits(tmp_path: Path) -> None:
    (tmp_path / "raw.key").write_bytes(KEY)
    (tmp_path / "hex.key").write_text(KEY.hex() + "\n")
    (tmp_path / "bad.key").write_text("not a key")
    assert load_key(tmp_path / "raw.key") == KEY == load_key(tmp_path / "hex.key")
    with pytest.raises(ValueError, match="32 bytes"):
        load_key(tmp_path / "bad.key")
    with pytest.raises(ValueError, match="cannot read"):
        load_key(tmp_path / "missing.key")
