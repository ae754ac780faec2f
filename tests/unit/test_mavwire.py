"""MAVLink 2 wire: encoding, signing, garbage, tlogs, with the real pymavlink."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav  # the real library, as a foreign peer would use it

from avdm_common import mavwire
from avdm_common.errors import ConfigError
from avdm_common.mavwire import (
    MemoryLink,
    TlogWriter,
    Wire,
    load_key,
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


def test_that_the_mode_numbers_are_pymavlinks_table_entries() -> None:
    px4 = {name: (main, sub) for name, (_base, main, sub) in mavutil.px4_map.items()}
    assert mavwire.PX4_MAIN_OFFBOARD == px4["OFFBOARD"][0] == 6
    assert (mavwire.PX4_MAIN_AUTO, mavwire.PX4_SUB_AUTO_LOITER) == px4["LOITER"] == (4, 3)  # Hold
    assert (mavwire.PX4_MAIN_AUTO, mavwire.PX4_SUB_AUTO_TAKEOFF) == px4["TAKEOFF"] == (4, 2)
    assert (mavwire.PX4_MAIN_AUTO, mavwire.PX4_SUB_AUTO_LAND) == px4["LAND"] == (4, 6)
    assert (mavwire.PX4_MAIN_MANUAL, mavwire.PX4_MAIN_ALTCTL, mavwire.PX4_MAIN_POSCTL) == (1, 2, 3)
    acm = {name: number for number, name in mavutil.mode_mapping_acm.items()}
    apm = (
        mavwire.APM_STABILIZE,
        mavwire.APM_ALT_HOLD,
        mavwire.APM_GUIDED,
        mavwire.APM_LOITER,
        mavwire.APM_LAND,
        mavwire.APM_BRAKE,
    )
    assert (
        apm == (acm["STABILIZE"], acm["ALT_HOLD"], acm["GUIDED"], acm["LOITER"], acm["LAND"], acm["BRAKE"]) == (0, 2, 4, 5, 9, 17)
    )


def test_that_mode_names_come_from_pymavlinks_tables_with_px4s_hold() -> None:
    assert mavwire.px4_mode_name(px4_custom_mode(6)) == "OFFBOARD"
    assert mavwire.px4_mode_name(px4_custom_mode(4, 3)) == "HOLD"  # pymavlink's LOITER: PX4, QGC and MAVSDK say Hold
    assert mavwire.px4_mode_name(px4_custom_mode(4, 6)) == "LAND" == mavutil.interpret_px4_mode(0, px4_custom_mode(4, 6))
    assert mavwire.px4_mode_name(px4_custom_mode(4, 1)) == "PX4(4,1)"  # not in pymavlink's table
    assert mavwire.px4_mode("HOLD") == px4_custom_mode(4, 3) and mavwire.px4_mode("OFFBOARD") == px4_custom_mode(6)
    assert [mavwire.apm_mode_name(n) for n in (4, 5, 17, 12)] == ["GUIDED", "LOITER", "BRAKE", "APM(12)"]
    assert mavwire.apm_mode("GUIDED") == 4
    with pytest.raises(ValueError, match="OFFBOARD"):
        mavwire.px4_mode("LOITER")  # named HOLD here; the error lists the names
    with pytest.raises(ValueError, match="GUIDED"):
        mavwire.apm_mode("OFFBOARD")


def test_that_every_exported_mavlink_constant_is_pymavlinks() -> None:
    names = [n for n in vars(mavwire) if n.startswith(("MAV_", "MAVLINK_MSG_ID_"))]
    assert len(names) > 40
    for name in names:
        assert getattr(mavwire, name) == getattr(mav, name), name
    assert mavwire.message_id("EXTENDED_SYS_STATE") == mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE == 245
    with pytest.raises(ValueError, match="NO_SUCH"):
        mavwire.message_id("NO_SUCH")
    assert "mav" not in mavwire.__all__


BUILT = [  # (builder call, the same message made with pymavlink's class)
    (mavwire.heartbeat(2, 12, 29, 6 << 16, 4), mav.MAVLink_heartbeat_message(2, 12, 29, 6 << 16, 4, 3)),
    (mavwire.command_long(1, 1, 176, 1.0, 6.0), mav.MAVLink_command_long_message(1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0)),
    (mavwire.command_ack(400, 4, 245, 190), mav.MAVLink_command_ack_message(400, 4, 0, 0, 245, 190)),
    (mavwire.param_request_read(1, 1, "GUID_OPTIONS"), mav.MAVLink_param_request_read_message(1, 1, b"GUID_OPTIONS", -1)),
    (mavwire.param_set(1, 1, "GUID_OPTIONS", 8.0, 6), mav.MAVLink_param_set_message(1, 1, b"GUID_OPTIONS", 8.0, 6)),
    (mavwire.param_value("COM_OF_LOSS_T", 1.0, 9, 4, 0), mav.MAVLink_param_value_message(b"COM_OF_LOSS_T", 1.0, 9, 4, 0)),
    (mavwire.ping(123, 7, 245, 190), mav.MAVLink_ping_message(123, 7, 245, 190)),
    (mavwire.timesync(5, 6), mav.MAVLink_timesync_message(5, 6)),
    (mavwire.autopilot_version(1 << 2, 99, 42), mav.MAVLink_autopilot_version_message(4, 99, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 42)),
    (mavwire.attitude(10, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6), mav.MAVLink_attitude_message(10, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6)),
    (mavwire.local_position_ned(10, 1, 2, -3, 4, 5, 6), mav.MAVLink_local_position_ned_message(10, 1, 2, -3, 4, 5, 6)),
    (mavwire.global_position_int(10, 1, 2, 3, 4, 5, 6, 7, 8), mav.MAVLink_global_position_int_message(10, 1, 2, 3, 4, 5, 6, 7, 8)),
    (mavwire.altitude(10, 1, 2, 3, 4, 5, 6), mav.MAVLink_altitude_message(10, 1, 2, 3, 4, 5, 6)),
    (mavwire.sys_status(1, 2, 3, 100, 0xFFFF, -1, -1), mav.MAVLink_sys_status_message(1, 2, 3, 100, 0xFFFF, -1, -1, 0, 0, 0, 0, 0, 0)),
    (mavwire.extended_sys_state(0, 2), mav.MAVLink_extended_sys_state_message(0, 2)),
    (mavwire.distance_sensor(10, 0, 650, 425, 0, 0, 25, 0, signal_quality=100),
     mav.MAVLink_distance_sensor_message(10, 0, 650, 425, 0, 0, 25, 0, signal_quality=100)),
    (mavwire.home_position(1, 2, 3, 0, 0, 0, (1, 0, 0, 0), 0, 0, 0, 5000),
     mav.MAVLink_home_position_message(1, 2, 3, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0, 5000)),
]  # fmt: skip


@pytest.mark.parametrize(("built", "direct"), BUILT, ids=[d.get_type() for _, d in BUILT])
def test_that_each_builder_gives_the_bytes_of_pymavlinks_own_message(built: mavwire.MavMessage, direct: object) -> None:
    assert Wire(1, 1).pack(built) == Wire(1, 1).pack(direct)  # type: ignore[arg-type]
    (parsed,) = Wire(2, 2).parse(Wire(1, 1).pack(built))
    assert parsed.get_type() == built.get_type() and parsed.get_srcSystem() == 1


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


def _key_file(path: Path, data: bytes, mode: int = 0o600) -> Path:
    path.write_bytes(data)
    path.chmod(mode)
    return path


def test_that_a_key_file_is_32_bytes_or_64_hex_digits(tmp_path: Path) -> None:
    _key_file(tmp_path / "raw.key", KEY)
    _key_file(tmp_path / "hex.key", KEY.hex().encode() + b"\n")
    _key_file(tmp_path / "bad.key", b"not a key")
    assert load_key(tmp_path / "raw.key") == KEY == load_key(tmp_path / "hex.key")
    with pytest.raises(ValueError, match="32 bytes"):
        load_key(tmp_path / "bad.key")
    with pytest.raises(ValueError, match="cannot read"):
        load_key(tmp_path / "missing.key")


def test_that_only_the_wire_module_imports_pymavlink_and_only_the_typed_codecs_use_its_dialect() -> None:
    import ast

    codecs = {"avdm_common/setpoints.py", "avdm_common/flowmsgs.py"}  # typed values with their MAVLink codecs beside them

    root = Path(mavwire.__file__).resolve().parents[1]
    offenders = []
    for path in sorted(p for pkg in ("avdm_common", "avdm_uav", "sim_bridge") for p in (root / pkg).rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        for node in ast.walk(ast.parse(path.read_text(), rel)):
            if isinstance(node, ast.Import):
                modules = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                modules = [node.module or ""]
                if node.module == "avdm_common.mavwire" and "mav" in [a.name for a in node.names]:
                    modules.append("mavwire.mav")
            else:
                continue
            for m in modules:
                if m.split(".")[0] == "pymavlink" and rel != "avdm_common/mavwire.py":
                    offenders.append(f"{rel}: {m}")
                if m == "mavwire.mav" and rel not in codecs:
                    offenders.append(f"{rel}: mav from avdm_common.mavwire")
    assert offenders == []


def test_that_a_key_file_readable_by_others_is_refused_with_a_one_line_error(tmp_path: Path) -> None:
    for mode in (0o644, 0o640, 0o604, 0o660):
        key = _key_file(tmp_path / f"k{mode:o}.key", KEY, mode)
        with pytest.raises(ConfigError, match=r"accessible to group or others \(mode 0\d{3}\): chmod 600") as err:
            load_key(key)
        assert "\n" not in str(err.value) and str(key) in str(err.value)
    assert load_key(_key_file(tmp_path / "own.key", KEY, 0o400)) == KEY


def test_that_a_fifo_or_a_device_as_key_file_fails_at_once_without_reading_it(tmp_path: Path) -> None:
    import os
    import threading

    fifo = tmp_path / "fifo.key"
    os.mkfifo(fifo, 0o600)
    result: list[BaseException] = []

    def load() -> None:
        try:
            load_key(fifo)
        except ConfigError as exc:
            result.append(exc)

    t = threading.Thread(target=load, daemon=True)
    t.start()
    t.join(timeout=5.0)
    assert not t.is_alive(), "load_key hung on a FIFO"
    assert "not a FIFO" in str(result[0])
    with pytest.raises(ConfigError, match="not a character device"):
        load_key("/dev/zero")  # no MemoryError: it is not even read
    with pytest.raises(ConfigError, match="not a directory"):
        load_key(tmp_path)
    with pytest.raises(ConfigError, match="longer"):
        load_key(_key_file(tmp_path / "big.key", b"0" * 10_000_000))


def test_that_a_right_key_peer_a_day_ahead_is_rejected_and_locks_no_stream_out(monkeypatch: pytest.MonkeyPatch) -> None:
    day = 86400 * 100_000  # signing timestamps are in 10 us
    receiver = Wire(1, 1, KEY)
    ahead = Wire(255, 191, KEY)
    with monkeypatch.context() as m:
        m.setattr(mavwire, "_signing_now", _shifted(day))  # its clock, a day ahead
        future = ahead.pack(hb())
    assert receiver.parse(future) == []
    assert receiver.counters["future_timestamp"] == 1
    # a new stream (another component, today's clock) and our own outgoing timestamp are untouched
    assert [m.get_type() for m in receiver.parse(Wire(255, 190, KEY).pack(hb()))] == ["HEARTBEAT"]
    assert receiver.mav.signing.timestamp < mavwire._signing_now() + 100_000
    # the sender that is a day ahead, back on today's clock (a restart with NTP): accepted
    assert [m.get_type() for m in receiver.parse(Wire(255, 191, KEY).pack(hb()))] == ["HEARTBEAT"]


def _shifted(offset: int) -> object:
    real = mavwire._signing_now
    return lambda: real() + offset


def test_that_a_restarted_peer_is_accepted_again_on_both_sides() -> None:
    import time

    companion, vehicle = Wire(255, 191, KEY), Wire(1, 1, KEY)
    for _ in range(3):
        assert vehicle.parse(companion.pack(hb())) and companion.parse(vehicle.pack(hb()))
    time.sleep(0.05)
    restarted = Wire(1, 1, KEY)  # the vehicle restarts: a new Wire, the same stream ids, a later clock
    assert [m.get_type() for m in companion.parse(restarted.pack(hb()))] == ["HEARTBEAT"]
    # and it accepts the companion, which has been running (a new stream to it, judged by its clock)
    companion.mav.signing.timestamp -= 10 * 60 * 100_000  # even if the companion's counter fell 10 min behind
    assert [m.get_type() for m in restarted.parse(companion.pack(hb()))] == ["HEARTBEAT"]


def test_that_signing_counts_what_it_drops_by_kind(monkeypatch: pytest.MonkeyPatch) -> None:
    receiver = Wire(1, 1, KEY)
    sender = Wire(255, 191, KEY)
    good = sender.pack(hb())
    assert receiver.parse(good)
    assert receiver.parse(good) == []  # replayed
    assert receiver.parse(Wire(255, 191).pack(hb())) == []  # unsigned
    assert receiver.parse(Wire(255, 191, bytes(32)).pack(hb())) == []  # another key
    old = Wire(255, 7, KEY)
    old.mav.signing.timestamp -= 2 * 60 * 100_000
    with monkeypatch.context() as m:
        m.setattr(mavwire, "_signing_now", _shifted(-2 * 60 * 100_000))
        stale = old.pack(hb())  # a recording two minutes old, played back as a new stream
    assert receiver.parse(stale) == []
    c = receiver.counters
    assert (c["replayed"], c["unsigned_rejected"], c["bad_signature"], c["stale_new_stream"]) == (1, 1, 1, 1)
    assert c["bad_data"] == 4 and c["future_timestamp"] == 0
    assert Wire(1, 1).counters == {"bad_data": 0}


def test_that_udpin_talks_to_the_adopted_vehicle_only_and_drops_strangers_unparsed() -> None:
    import socket
    import time

    from avdm_common.mavwire import MavConnection, is_autopilot_heartbeat

    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for s in (vehicle, stranger):
        s.bind(("127.0.0.1", 0))
        s.settimeout(0.2)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    conn = MavConnection(f"udpin:127.0.0.1:{port}", Wire(255, 191), adopt=is_autopilot_heartbeat)
    try:
        conn.send(hb())  # nobody adopted yet: nobody gets it
        stranger.sendto(Wire(9, 9).pack(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)), ("127.0.0.1", port))  # a GCS
        vehicle.sendto(Wire(1, 1).pack(hb()), ("127.0.0.1", port))
        time.sleep(0.05)
        assert [m.get_srcSystem() for m in conn.poll()] == [9, 1]  # the GCS is not adopted, the autopilot is
        assert conn.peer == vehicle.getsockname()
        for _ in range(100):
            stranger.sendto(b"\x00", ("127.0.0.1", port))
        stranger.sendto(Wire(1, 1).pack(hb()), ("127.0.0.1", port))  # the vehicle's ids, another address
        time.sleep(0.05)
        assert conn.poll() == []
        conn.send(hb())
        assert vehicle.recv(100)  # the vehicle gets it
        with pytest.raises(TimeoutError):
            stranger.recv(100)  # the stranger never does
        c = conn.counters
        assert c["foreign_datagrams"] == 101 and c["unsent_no_peer"] == 1 and c["bad_data"] == 0
    finally:
        conn.close()
        vehicle.close()
        stranger.close()
