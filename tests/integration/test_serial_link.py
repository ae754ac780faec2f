"""MAVLink over a serial line: two pseudo-terminals bridged by a relay thread stand for the
cable (socat is not needed), pyserial opens each end by its device path, as it would a
/dev/ttyUSB0. The simulated vehicle (``avdm-sim serve``) sits on one end, the companion's
pymavlink link on the other; the baud applied is read back from the devices' termios."""

from __future__ import annotations

import contextlib
import json
import os
import select
import socket
import subprocess
import sys
import termios
import threading
import time
import tty
from collections.abc import Iterator
from pathlib import Path

import pytest

from avdm_common import mavwire as mw
from avdm_common.errors import ConfigError
from avdm_common.mavwire import MavConnection, Wire
from avdm_common.serialport import WRITE_TIMEOUT_S, SerialError, SerialPort, SerialSpec, probe
from avdm_common.setpoints import VelocityNedSetpoint
from avdm_uav.cli import main as uav_main
from avdm_uav.control import ControlLaw
from avdm_uav.link.flight import FlightLink, open_link
from avdm_uav.link.session import SessionConfig, State
from sim_bridge.cli import main as sim_main
from tests.integration.simproc import FLAT, free_port


class SerialCable:
    """Two pseudo-terminals whose master sides a thread bridges both ways: device ``a`` and
    device ``b`` are the two ends of one serial cable. The slave ends stay open here too
    (a master reads EIO once no slave is open) and start raw (no echo before an end opens)."""

    def __init__(self) -> None:
        (self._ma, self._sa), (self._mb, self._sb) = os.openpty(), os.openpty()
        for fd in (self._sa, self._sb):
            tty.setraw(fd)
        for fd in (self._ma, self._mb):
            os.set_blocking(fd, False)
        self.a, self.b = os.ttyname(self._sa), os.ttyname(self._sb)
        self.crossed = {"a->b": 0, "b->a": 0}  # bytes carried each way
        self._stop_r, self._stop_w = os.pipe()
        self._thread = threading.Thread(target=self._relay, name="serial-cable", daemon=True)
        self._thread.start()

    def _relay(self) -> None:
        peer = {self._ma: self._mb, self._mb: self._ma}
        name = {self._ma: "a->b", self._mb: "b->a"}
        pending = {self._ma: bytearray(), self._mb: bytearray()}  # to be written into that master
        while True:
            writable = [m for m in pending if pending[m]]
            readable, ready, _ = select.select([self._ma, self._mb, self._stop_r], writable, [], 1.0)
            if self._stop_r in readable:
                return
            for m in (self._ma, self._mb):
                if m in readable:
                    with contextlib.suppress(BlockingIOError, OSError):
                        data = os.read(m, 65536)
                        pending[peer[m]] += data
                        self.crossed[name[m]] += len(data)
            for m in ready:
                with contextlib.suppress(BlockingIOError):
                    del pending[m][: os.write(m, pending[m])]

    def speed(self, end: str) -> tuple[int, int]:
        """The (input, output) speed of end ``a`` or ``b`` as its termios says (``termios.B...``)."""
        attrs = termios.tcgetattr(self._sa if end == "a" else self._sb)
        return attrs[4], attrs[5]

    def close(self) -> None:
        os.write(self._stop_w, b"x")
        self._thread.join(timeout=5)
        for fd in (self._ma, self._mb, self._sa, self._sb, self._stop_r, self._stop_w):
            with contextlib.suppress(OSError):
                os.close(fd)


@pytest.fixture
def cable() -> Iterator[SerialCable]:
    c = SerialCable()
    try:
        yield c
    finally:
        c.close()


def _poll_until(conn: MavConnection, kind: str, timeout_s: float = 3.0, send: object = None) -> list:
    """Messages from ``conn`` until one of ``kind`` arrived (sending ``send`` meanwhile)."""
    got: list = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not any(m.get_type() == kind for m in got):
        if send is not None:
            send()
        got += conn.poll()
        time.sleep(0.01)
    return got


def test_that_a_serial_connection_runs_at_57600_baud_unless_told_otherwise_and_carries_messages_both_ways(
    cable: SerialCable,
) -> None:
    vehicle = MavConnection(cable.a, Wire(1, 1))  # a bare device path: 57600 (ArduPilot's telemetry ports)
    companion = MavConnection(f"{cable.b},115200", Wire(245, 191))  # pymavlink's DEVICE,BAUD
    try:
        assert vehicle.serial == SerialSpec(cable.a, 57600) and companion.serial == SerialSpec(cable.b, 115200)
        assert cable.speed("a") == (termios.B57600, termios.B57600)
        assert cable.speed("b") == (termios.B115200, termios.B115200)
        hb = mw.heartbeat(mw.MAV_TYPE_QUADROTOR, mw.MAV_AUTOPILOT_PX4, 0, 0, mw.MAV_STATE_STANDBY)
        got = _poll_until(companion, "HEARTBEAT", send=lambda: vehicle.send(hb))
        assert next(m.get_srcSystem() for m in got if m.get_type() == "HEARTBEAT") == 1
        cmd = mw.command_long(1, 1, mw.MAV_CMD_DO_SET_MODE, 1, 6)
        companion.send(cmd)
        asked = _poll_until(vehicle, "COMMAND_LONG")
        assert [m.command for m in asked if m.get_type() == "COMMAND_LONG"] == [mw.MAV_CMD_DO_SET_MODE]
        vehicle.send(mw.command_ack(mw.MAV_CMD_DO_SET_MODE, mw.MAV_RESULT_ACCEPTED, 245, 191))
        acks = [m for m in _poll_until(companion, "COMMAND_ACK") if m.get_type() == "COMMAND_ACK"]
        assert acks and acks[0].result == mw.MAV_RESULT_ACCEPTED
        assert companion.counters["bad_data"] == vehicle.counters["bad_data"] == 0
        assert companion.counters["serial_dropped"] == 0 and cable.crossed["a->b"] > 0 and cable.crossed["b->a"] > 0
    finally:
        vehicle.close()
        companion.close()


def test_that_a_line_nobody_reads_drops_packets_instead_of_stalling_the_sender() -> None:
    master, slave = os.openpty()  # nobody reads the master: the pseudo-terminal's buffer fills up
    tty.setraw(slave)
    conn = MavConnection(os.ttyname(slave), Wire(1, 1))
    hb = mw.heartbeat(mw.MAV_TYPE_QUADROTOR, mw.MAV_AUTOPILOT_PX4, 0, 0, mw.MAV_STATE_STANDBY)
    try:
        slowest_s = 0.0
        for _ in range(5000):
            t0 = time.monotonic()
            conn.send(hb)
            slowest_s = max(slowest_s, time.monotonic() - t0)
            if conn.counters["serial_dropped"] >= 3:
                break
        assert conn.counters["serial_dropped"] >= 3 and conn.sent > 100  # it took what fitted, then dropped
        assert slowest_s < WRITE_TIMEOUT_S + 0.2  # each send gave up after the write timeout, never hung
    finally:
        conn.close()
        os.close(master)
        os.close(slave)


def test_that_a_missing_a_busy_or_a_wrong_device_and_a_bad_baud_are_one_line_errors(cable: SerialCable, tmp_path: Path) -> None:
    for spec, needle in ((SerialSpec("/dev/ttyNOSUCH9", 57600), "no such device"),
                         (SerialSpec(str(tmp_path), 57600), "not a serial device"),  # a directory
                         (SerialSpec("/dev/null", 57600), "not a serial device")):  # fmt: skip
        for opener in (SerialPort, probe):
            with pytest.raises(SerialError) as err:
                opener(spec)
            assert needle in str(err.value) and spec.device in str(err.value) and "\n" not in str(err.value)
    first = MavConnection(cable.a, Wire(1, 1))
    try:
        for opener in (lambda: MavConnection(cable.a, Wire(2, 1)), lambda: probe(SerialSpec(cable.a, 57600))):
            with pytest.raises(SerialError, match=rf"serial device {cable.a}: busy"):
                opener()
    finally:
        first.close()
    probe(SerialSpec(cable.a, 57600))  # free again once closed
    for url, baud in ((cable.a, 0), (cable.a, -5), (f"{cable.a},fast", None), (f"{cable.a},9600", 57600),
                      ("udpin:127.0.0.1:14540", 57600)):  # fmt: skip
        with pytest.raises(ConfigError) as cerr:
            MavConnection(url, Wire(1, 1), baud=baud)
        assert "baud" in str(cerr.value) and "\n" not in str(cerr.value)


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--connect", "/dev/ttyNOSUCH9"], "serial device /dev/ttyNOSUCH9: no such device"),
        (["--connect", "udpin:127.0.0.1:14540", "--baud", "57600"], "a baud rate applies to a serial device"),
        (["--connect", "/dev/ttyNOSUCH9,9600", "--baud", "57600"], "give the baud once"),
    ],
)
def test_that_fly_refuses_a_bad_serial_link_in_one_line_before_it_starts(
    extra: list[str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert uav_main(["fly", *extra, "--camera", "tcp://127.0.0.1:1", "--out", "/nonexistent/never-written"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and needle in err and "Traceback" not in err


@pytest.mark.parametrize("baud", ["0", "-57600", "57600.5", "fast", "1e6", "99999999999"])
@pytest.mark.parametrize(
    "argv",
    [["fly", "--connect", "/dev/ttyUSB0", "--camera", "x"], ["serve", str(FLAT), "--mavlink", "/dev/ttyUSB0"]],
    ids=["avdm-uav-fly", "avdm-sim-serve"],
)
def test_that_a_baud_that_is_not_a_positive_whole_number_is_a_one_line_usage_error(
    argv: list[str], baud: str, capsys: pytest.CaptureFixture[str]
) -> None:
    main = uav_main if argv[0] == "fly" else sim_main
    with pytest.raises(SystemExit) as info:
        main([*argv, "--baud", baud])
    err = capsys.readouterr().err
    assert info.value.code == 2 and len(err.strip().splitlines()) == 1
    assert "--baud" in err and "whole number of bits/s" in err


def test_that_serve_on_a_missing_serial_device_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert sim_main(["serve", str(FLAT), "--mavlink", "/dev/ttyNOSUCH9", "--baud", "921600", "--duration", "1"]) == 2
    err = capsys.readouterr().err
    assert err.strip() == (
        "avdm-sim serve: error: serial device /dev/ttyNOSUCH9: no such device "
        "(is it plugged in? ls /dev/ttyUSB* /dev/ttyACM* /dev/serial/by-id/)"
    )


def test_that_fly_checks_a_busy_device_before_it_starts(cable: SerialCable, capsys: pytest.CaptureFixture[str]) -> None:
    holder = SerialPort(SerialSpec(cable.b, 57600))
    try:
        assert uav_main(["fly", "--connect", cable.b, "--camera", "tcp://127.0.0.1:1", "--out", "/nonexistent/x"]) == 2
    finally:
        holder.close()
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and f"serial device {cable.b}: busy" in err


def _fly_link(backend: str, url: str, timeout_s: float = 15.0) -> tuple[FlightLink, float | None, float]:
    """The companion's link over ``url`` until it is ACTIVE (offboard accepted) and has
    streamed a hover for a second more, or ``timeout_s``: (link, when ACTIVE, now)."""
    hover = VelocityNedSetpoint(north_m_s=0.0, east_m_s=0.0, down_m_s=0.0, yaw_deg=0.0)
    link = open_link(backend, url, ControlLaw.CLIMB_RATE, hover, SessionConfig(connect_timeout_s=10.0))
    t0 = time.monotonic()
    link.begin(0.0)
    active_at = None
    while (now := time.monotonic() - t0) < timeout_s:
        link.service(now)
        if link.active and active_at is None:
            active_at = now
        if (active_at is not None and now - active_at > 1.0) or link.state is State.FAILED:
            break
        time.sleep(0.01)
    return link, active_at, now


@pytest.mark.slow
@pytest.mark.parametrize(
    ("backend", "connect", "sim_baud", "speed"),
    [
        ("pymavlink", "serial://{dev}:921600", ["--baud", "921600"], termios.B921600),  # PX4 TELEM2's rate
        ("mavsdk", "{dev}", [], termios.B57600),  # a bare device: MAVSDK gets serial://DEV:57600
    ],
    ids=["pymavlink-921600", "mavsdk-57600"],
)
def test_that_the_companion_takes_the_served_vehicle_into_offboard_over_a_serial_line(
    cable: SerialCable, tmp_path: Path, backend: str, connect: str, sim_baud: list[str], speed: int
) -> None:
    """``avdm-sim serve --mavlink DEV [--baud N]`` on one end, the companion's link (pymavlink
    or MAVSDK) on the other: the vehicle's heartbeat is discovered, the mode command is acked
    (OFFBOARD), the setpoints reach the vehicle, and both devices run at the baud asked for."""
    frames = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    out, log = tmp_path / "sim", tmp_path / "sim.log"
    cmd = [sys.executable, "-m", "sim_bridge.cli", "serve", str(FLAT), "--mavlink", cable.a, *sim_baud,
           "--frames", frames, "--duration", "4", "--out", str(out), "--wait-for-companion", "20"]  # fmt: skip
    with log.open("w") as fh:
        sim = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 30
        while "avdm-sim:" not in log.read_text():
            assert sim.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.02)
        baud = {termios.B921600: 921600, termios.B57600: 57600}[speed]
        assert f"on serial://{cable.a}:{baud}" in log.read_text()
        assert cable.speed("a") == (speed, speed)  # the vehicle's end, set by avdm-sim
        link, active_at, now = _fly_link(backend, connect.format(dev=cable.b))
        assert cable.speed("b") == (speed, speed)  # the companion's end, set by pymavlink's link or MAVSDK
        link.leave(now)
        link.close()
        assert sim.wait(timeout=30) == 0, log.read_text()
    finally:
        if sim.poll() is None:
            sim.kill()
            sim.wait()
    served = json.loads((out / "serve_summary.json").read_text())
    assert active_at is not None, (link.state, link.reason, list(link.events))
    assert str(link.vehicle.autopilot) == "px4" and link.discovered_after_s < 5.0
    assert any("OFFBOARD" in e for e in served["events"]), served["events"]
    assert served["setpoints_applied"] > 10 and served["mavlink_bad_input"] == 0 and served["serial_dropped"] == 0
    assert link.counters.get("bad_data", 0) == 0 and link.counters.get("serial_dropped", 0) == 0
    assert cable.crossed["a->b"] > 5000 and cable.crossed["b->a"] > 1000  # telemetry one way, setpoints the other


def test_that_fly_warns_when_the_serial_line_is_too_slow_for_the_telemetry_it_asks_for(
    cable: SerialCable, capsys: pytest.CaptureFixture[str]
) -> None:
    from avdm_uav.cli import _serial_connect
    from avdm_uav.link.session import telemetry_bytes_per_s

    need_bytes_s = telemetry_bytes_per_s(SessionConfig())
    assert 6000 < need_bytes_s < 8000  # ATTITUDE 100 Hz, LOCAL_POSITION_NED 50 Hz, GLOBAL_POSITION_INT 10 Hz: 40 B each
    assert _serial_connect(cable.a, None) == f"serial://{cable.a}:57600"
    assert "warning: 57600 baud carries 5.8 kB/s" in capsys.readouterr().err  # ArduPilot's default telemetry port
    assert _serial_connect(cable.a, 921600) == f"serial://{cable.a}:921600"
    assert capsys.readouterr().err == ""  # PX4 TELEM2: room enough
