"""The MAVLink link under faults, with real processes and sockets: the vehicle process killed,
strangers blasting datagrams at the companion's port."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

import pytest

from avdm_common.mavwire import Wire
from avdm_uav.commands import fly
from avdm_uav.control import ControlLaw, level_command
from avdm_uav.link.flight import FlightLink, open_link
from avdm_uav.link.session import SessionConfig, State, setpoint_for
from tests.integration.simproc import HILLS, serve

pytestmark = pytest.mark.slow

SETPOINTS = ("SET_POSITION_TARGET_LOCAL_NED", "SET_ATTITUDE_TARGET")
_T0 = [time.monotonic()]


def now_s() -> float:
    """The link's clock: 0 when it opens, as the flight's (the session times its connect timeout from 0)."""
    return time.monotonic() - _T0[0]


def _service_until(link: FlightLink, done: object, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while not done():  # type: ignore[operator]
        assert time.monotonic() < deadline, f"link {link.state}: {link.reason}"
        link.service(now_s())
        time.sleep(0.005)


def _capture_after_kill(backend: str, tmp: Path) -> tuple[list[tuple[float, str]], FlightLink]:
    """Fly the link until ACTIVE against a real ``avdm-sim serve``, SIGKILL it, take over the port
    the vehicle sent from and record (seconds after the kill, message type) of what the
    companion sends there for 6 s, parsed by pymavlink."""
    law = ControlLaw.CLIMB_RATE
    neutral = setpoint_for(level_command(law, 0.5))
    with serve(tmp, duration=60.0, wait=20.0) as sim:
        url = f"udpin:127.0.0.1:{sim.udp}" if backend == "pymavlink" else f"udpin://127.0.0.1:{sim.udp}"
        _T0[0] = time.monotonic()
        link = open_link(backend, url, law, neutral, SessionConfig(connect_timeout_s=15.0, stream_s=1.2))
        try:
            link.begin(now_s())
            _service_until(link, lambda: link.active, 25.0)
            t_end = time.monotonic() + 1.0
            while time.monotonic() < t_end:  # active for a second
                link.service(now_s())
                time.sleep(0.005)
            port = getattr(link, "port", None)
            peer = port.peer if port is not None else link._raw.peer  # type: ignore[attr-defined]
            assert peer is not None and peer[0] == "127.0.0.1"
            sim.process.kill()  # SIGKILL: no goodbye, no end marker
            sim.process.wait(timeout=5)
            t_kill = time.monotonic()
            cap = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            cap.bind(peer)  # the dead vehicle's port: whatever the companion still sends arrives here
            cap.setblocking(False)
            wire = Wire(1, 1)  # the vehicle's side, pymavlink's parser
            got: list[tuple[float, str]] = []
            while time.monotonic() - t_kill < 6.0:
                link.service(now_s())
                while True:
                    try:
                        data = cap.recv(65535)
                    except BlockingIOError:
                        break
                    got += [(time.monotonic() - t_kill, m.get_type()) for m in wire.parse(data, datagram=True)]
                time.sleep(0.005)
            cap.close()
            return got, link
        finally:
            link.close()


@pytest.mark.parametrize("backend", ["pymavlink", "mavsdk"])
def test_that_no_setpoint_goes_out_3_s_after_the_vehicle_process_is_killed(tmp_path: Path, backend: str) -> None:
    if backend == "mavsdk":
        pytest.importorskip("mavsdk")
    got, link = _capture_after_kill(backend, tmp_path)
    setpoints = [t for t, kind in got if kind in SETPOINTS]
    heartbeats = [t for t, kind in got if kind == "HEARTBEAT"]
    assert setpoints and min(setpoints) < 0.5  # it was streaming, and the capture hears it
    # the vehicle's last heartbeat came at most 0.5 s (2 Hz) before the kill: 3 s after it, and
    # one setpoint period (50 ms), nothing more; 0.1 s for scheduling on two shared cores
    assert max(setpoints) <= 3.0 + 0.05 + 0.1, max(setpoints)
    assert max(heartbeats) > 4.5  # the companion's own heartbeat goes on
    assert link.state is State.LINK_LOST and not link.active
    assert link.reason == "no autopilot heartbeat for 3.0 s"
    assert link.counters["link_losses"] == 1


def test_that_a_stranger_blasting_datagrams_gets_no_setpoint_and_the_flight_keeps_its_frames(tmp_path: Path) -> None:
    stop = threading.Event()
    heard: list[bytes] = []
    sent = [0]

    def blast(port: int) -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            s.setblocking(False)
            while not stop.is_set():
                for _ in range(50):  # one-byte datagrams, ~10,000 a second
                    s.sendto(b"\x00", ("127.0.0.1", port))
                    sent[0] += 1
                while True:
                    try:
                        heard.append(s.recv(65535))
                    except BlockingIOError:
                        break
                time.sleep(0.005)

    with serve(tmp_path, duration=7.0) as sim:
        t = threading.Thread(target=blast, args=(sim.udp,), daemon=True)
        t.start()
        try:
            opts = fly.FlyOptions(connect=f"udpin:127.0.0.1:{sim.udp}", camera=sim.frames, config=HILLS, duration_s=20.0,
                                  out=tmp_path / "companion", quiet=True, connect_timeout_s=10.0)  # fmt: skip
            s = fly.run(opts).summary
        finally:
            stop.set()
            t.join(timeout=5)
        sim.process.wait(timeout=30)
    assert sent[0] > 20_000
    assert heard == []  # not one setpoint, not one heartbeat leaked to the stranger
    assert s["offboard_at_s"] is not None and s["setpoints"] > 150
    assert s["frames"] == 1400 and s["frames_dropped"] == 0
