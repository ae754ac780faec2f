"""The tlog writer on a full disk (``/dev/full``) and under a flood, and the rate cap both logs use."""

from __future__ import annotations

import os
import random
from pathlib import Path

import pytest

from avdm_common.logguard import MAX_DROPPED_TYPES, PER_TYPE_PER_S, RateCap, write_error
from avdm_common.mavwire import TlogWriter, Wire, heartbeat, read_tlog
from avdm_common.setpoints import VelocityNedSetpoint, to_msg

needs_dev_full = pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs Linux /dev/full")
VEHICLE, COMPANION = Wire(system_id=1, component_id=1), Wire(system_id=255, component_id=190)
HEARTBEAT = VEHICLE.pack(heartbeat(2, 12, 0, 0, 4))


def setpoint_packet(k: int) -> bytes:
    return COMPANION.pack(to_msg(VelocityNedSetpoint(3.0, 0.0, -0.01 * k), 1, 1, k))


class Clock:
    def __init__(self) -> None:
        self.t_s = 1_700_000_000.0

    def __call__(self) -> float:
        return self.t_s


def test_that_the_cap_keeps_a_budget_per_type_and_in_bytes_per_second() -> None:
    cap = RateCap(per_type_per_s=3, bytes_per_s=100)
    assert [cap.allow("A", 10, 5.1) for _ in range(5)] == [True, True, True, False, False]
    assert [cap.allow("B", 30, 5.5) for _ in range(3)] == [True, True, False]  # 30 + 60 + 30 > 100
    assert cap.dropped == {"A": 2, "B": 1} and cap.dropped_bytes == 50
    assert cap.allow("A", 10, 6.0)  # a new second: a new budget
    assert cap.allow("A", 10, float("nan")) and cap.allow("A", 10, float("nan"))  # NaN: still second 6
    assert not cap.allow("A", 10, float("nan"))


def test_that_a_flood_of_random_types_is_counted_under_a_bounded_number_of_names() -> None:
    cap = RateCap(per_type_per_s=1, bytes_per_s=10)
    for k in range(10_000):
        cap.allow(k, 20, 0.0, name=f"msgid {k}")
    assert len(cap.dropped) == MAX_DROPPED_TYPES + 1 and cap.dropped_total == 10_000
    assert cap.dropped["other"] == 10_000 - MAX_DROPPED_TYPES


@pytest.mark.parametrize("per_type, budget", [(0, 1), (1, 0), (1.5, 1)])
def test_that_a_cap_without_budget_is_an_error(per_type: float, budget: int) -> None:
    with pytest.raises(ValueError, match=r"per_type_per_s|bytes_per_s"):
        RateCap(per_type_per_s=per_type, bytes_per_s=budget)  # type: ignore[arg-type]


def test_that_a_write_error_is_one_line_with_the_file_and_the_errno() -> None:
    assert write_error("f.tlog", OSError(28, "No space left on device")) == "f.tlog: ENOSPC (No space left on device)"
    assert write_error("f.tlog", ValueError("closed")) == "f.tlog: ValueError: closed"


@needs_dev_full
def test_that_a_tlog_on_a_full_disk_never_raises_and_says_what_it_lost(tmp_path: Path) -> None:
    path = tmp_path / "flight.tlog"
    path.symlink_to("/dev/full")
    clock = Clock()
    tlog = TlogWriter(path, clock=clock)
    for k in range(2000):  # 40 s of a 50 Hz stream: the first 8 KiB fail, then everything is lost
        clock.t_s += 0.02
        tlog.write(setpoint_packet(k))
        tlog.write_stream(HEARTBEAT)
    tlog.flush()
    tlog.close()
    s = tlog.status()
    assert s["ok"] is False and s["error"] == f"{path}: ENOSPC (No space left on device): the tlog stopped"
    assert s["records"] == 0 and s["lost"] == 4000 and s["capped"] == {}
    assert 1_700_000_000.0 < s["stopped_at_s"] < 1_700_000_010.0  # when the first buffer went out
    tlog.write(HEARTBEAT)  # after close: ignored
    assert tlog.status()["lost"] == 4000


@needs_dev_full
def test_that_a_tlog_whose_disk_fills_mid_flight_keeps_what_was_written_before(tmp_path: Path) -> None:
    path = tmp_path / "flight.tlog"
    tlog = TlogWriter(path, clock=Clock())
    for k in range(500):
        tlog.write(setpoint_packet(k), t_s=1000.0 + k * 0.02)
    tlog.flush()
    full = os.open("/dev/full", os.O_WRONLY)
    os.dup2(full, tlog._fh.fileno())  # every later write fails with ENOSPC
    os.close(full)
    for k in range(500, 1500):
        tlog.write(setpoint_packet(k), t_s=1000.0 + k * 0.02)  # must not raise
    tlog.close()
    s = tlog.status()
    assert "ENOSPC" in s["error"] and s["records"] == 500 and s["lost"] == 1000
    first_buffer_s = TlogWriter.BUFFER_BYTES / (len(setpoint_packet(0)) + 8) * 0.02
    assert s["stopped_at_s"] == pytest.approx(1010.0 + first_buffer_s, abs=0.03)  # when the first 8 KiB went out
    records = read_tlog(path)
    assert len(records) == 500 and [m.time_boot_ms for _, m in records] == list(range(500))


def test_that_a_heartbeat_flood_grows_the_tlog_by_a_bounded_amount_and_keeps_the_setpoints(tmp_path: Path) -> None:
    """20,000 HEARTBEAT packets a second for 5 s, with the companion's 50 Hz setpoints among them."""
    path = tmp_path / "flight.tlog"
    tlog = TlogWriter(path)
    flood_s, rate_hz = 5, 20_000
    for k in range(flood_s * rate_hz):
        t_s = 100.0 + k / rate_hz
        tlog.write(HEARTBEAT, t_s=t_s)
        if k % (rate_hz // 50) == 0:
            tlog.write(setpoint_packet(k // 400), t_s=t_s)
    tlog.close()
    size = path.stat().st_size
    uncapped = flood_s * rate_hz * (len(HEARTBEAT) + 8)
    assert size <= flood_s * (PER_TYPE_PER_S * (len(HEARTBEAT) + 8) + 50 * (len(setpoint_packet(0)) + 8))
    assert size < uncapped / 30  # 2.9 MB without the cap
    s = tlog.status()
    assert s["ok"] is True and s["capped"] == {"HEARTBEAT": flood_s * (rate_hz - PER_TYPE_PER_S)}
    kinds = [m.get_type() for _, m in read_tlog(path)]
    assert kinds.count("SET_POSITION_TARGET_LOCAL_NED") == flood_s * 50
    assert kinds.count("HEARTBEAT") == flood_s * PER_TYPE_PER_S


def test_that_a_flood_of_many_message_types_is_held_to_the_byte_budget(tmp_path: Path) -> None:
    path = tmp_path / "flight.tlog"
    tlog = TlogWriter(path)
    rnd = random.Random(1)
    for k in range(50_000):  # 2 s of packets of random ids, up to 255 bytes of payload each
        payload = rnd.randbytes(rnd.randrange(1, 256))
        msgid = rnd.randrange(1 << 24)
        packet = (
            bytes([0xFD, len(payload), 0, 0, k & 0xFF, 1, 1, msgid & 0xFF, msgid >> 8 & 0xFF, msgid >> 16]) + payload + b"\0\0"
        )
        tlog.write(packet, t_s=10.0 + k / 25_000)
    tlog.close()
    assert path.stat().st_size <= 2 * TlogWriter.BYTES_PER_S
    assert tlog.cap.dropped_total > 40_000 and len(tlog.cap.dropped) <= MAX_DROPPED_TYPES + 1
