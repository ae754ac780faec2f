"""The companion flying the simulated vehicle over real loopback MAVLink (pymavlink, MAVSDK)."""

from __future__ import annotations

import collections
import json
import os
import socket
import time
from pathlib import Path

import numpy as np
import pytest

from avdm_common.mavwire import read_tlog
from avdm_uav.commands import fly
from sim_bridge.serve import load_truth
from tests.integration.simproc import FLAT, HILLS, serve

pytestmark = pytest.mark.slow


def _fly(tmp: Path, connect: str, camera: str, duration: float, **kw: object) -> dict:
    opts = fly.FlyOptions(connect=connect, camera=camera, config=kw.pop("config", HILLS), duration_s=duration,
                          out=tmp / "companion", quiet=True, connect_timeout_s=kw.pop("connect_timeout_s", 10.0), **kw)  # fmt: skip
    return fly.run(opts).summary


def _assert_tlog_both_ways(path: Path, setpoints: int) -> None:
    """pymavlink's reader finds the vehicle's telemetry and every setpoint the companion sent."""
    by: dict[bool, collections.Counter[str]] = {True: collections.Counter(), False: collections.Counter()}
    for _t, m in read_tlog(path):
        by[(m.get_srcSystem(), m.get_srcComponent()) == (1, 1)][m.get_type()] += 1
    vehicle, companion = by[True], by[False]
    assert vehicle["HEARTBEAT"] >= 5 and vehicle["DISTANCE_SENSOR"] > 50
    sent = companion["SET_POSITION_TARGET_LOCAL_NED"] + companion["SET_ATTITUDE_TARGET"]
    assert sent >= setpoints > 0  # (MAVSDK's Offboard plugin also re-sends on its own)
    assert companion["HEARTBEAT"] >= 5


def _serve_summary(sim_out: Path) -> dict:
    return json.loads((sim_out / "serve_summary.json").read_text())


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_that_the_pymavlink_companion_takes_the_vehicle_into_offboard_and_flies_it(tmp_path: Path, autopilot: str) -> None:
    with serve(tmp_path, "--autopilot", autopilot, duration=7.0) as sim:
        s = _fly(tmp_path, f"udpin:127.0.0.1:{sim.udp}", sim.frames, 20.0)
        sim.process.wait(timeout=30)
    served = _serve_summary(sim.out)
    assert s["autopilot"] == autopilot
    assert s["offboard_at_s"] is not None and s["link_state"] in ("done", "leaving")
    assert s["frames"] == served["frames_sent"] == 1400 and s["frames_dropped"] == 0
    assert served["setpoints_applied"] > 150 and not served["crashed"]
    truth = load_truth(sim.out / "truth.npz")
    cruising = truth["vx_m_s"] > 0.9 * 3.0  # after accelerating out of the hover
    assert cruising.sum() > 400  # it cruised for seconds: the companion commands the cruise
    true_omega = float(np.median(truth["omega_true_deg_s"][cruising]))
    assert s["omega_set_deg_s"] == pytest.approx(true_omega, rel=0.1)  # calibrated in the cruise, on this texture
    mode = "OFFBOARD" if autopilot == "px4" else "GUIDED"
    assert any(mode in e for e in served["events"])
    assert s["telemetry_received"].get("DISTANCE_SENSOR", 0) > 50
    _assert_tlog_both_ways(tmp_path / "companion" / "flight.tlog", s["setpoints"])


def test_that_the_mavsdk_backend_flies_the_px4_vehicle(tmp_path: Path) -> None:
    with serve(tmp_path, duration=7.0) as sim:
        sim.wait_ready()  # discovery is timed from a vehicle already on the air
        s = _fly(tmp_path, f"udpin://127.0.0.1:{sim.udp}", sim.frames, 25.0, backend="mavsdk")
        sim.process.wait(timeout=30)
    served = _serve_summary(sim.out)
    assert s["offboard_at_s"] is not None and s["link_state"] == "done"
    assert s["discovered_after_s"] < 1.5  # within about one heartbeat period (1 Hz)
    assert served["setpoints_applied"] > 100 and not served["crashed"]
    assert s["frames_dropped"] == 0
    # MAVSDK's raw connection: every packet both ways in the tlog, the vehicle's in the MCAP
    _assert_tlog_both_ways(tmp_path / "companion" / "flight.tlog", s["setpoints"])
    assert s["recording"]["counts"].get("/mavlink/HEARTBEAT", 0) >= 5
    assert s["telemetry_received"].get("DISTANCE_SENSOR", 0) > 50


def test_that_real_mavsdk_discovers_arms_and_climbs_the_vehicle(tmp_path: Path) -> None:
    """The target: discovery within 2 s; position, armed, flight mode and in_air; arm; offboard; climb."""
    from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.offboard import Offboard, VelocityNedYaw
    from mavsdk.plugins.telemetry import FlightMode, Telemetry

    with serve(tmp_path, "--ground-start", scenario=FLAT, duration=30.0, wait=20.0) as sim:
        sim.wait_ready()  # discovery is timed from a vehicle already on the air
        m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            assert m.add_any_connection(f"udpin://127.0.0.1:{sim.udp}") == ConnectionResult.SUCCESS
            t0 = time.monotonic()
            system = m.first_autopilot(timeout_s=5.0)
            discovered = time.monotonic() - t0
            assert system is not None and discovered < 2.0
            tel, action, off = Telemetry(system), Action(system), Offboard(system)
            deadline = time.monotonic() + 5
            while not tel.health().is_armable and time.monotonic() < deadline:
                time.sleep(0.1)
            assert tel.armed() is False and tel.in_air() is False
            start_alt = tel.position().relative_altitude_m
            assert abs(start_alt) < 0.5
            action.arm()
            deadline = time.monotonic() + 3
            while not tel.armed() and time.monotonic() < deadline:
                time.sleep(0.05)
            assert tel.armed()
            for _ in range(30):  # PX4 wants a stream of setpoints before OFFBOARD
                off.set_velocity_ned(VelocityNedYaw(0.0, 0.0, -1.0, 0.0))
                time.sleep(0.05)
            off.start()
            deadline = time.monotonic() + 3
            while tel.flight_mode() != FlightMode.OFFBOARD and time.monotonic() < deadline:
                time.sleep(0.05)
            assert tel.flight_mode() == FlightMode.OFFBOARD
            time.sleep(3.0)
            assert tel.in_air() is True
            assert tel.position().relative_altitude_m > start_alt + 1.5  # climbing at 1 m/s
            off.stop()
        finally:
            m.destroy()


def test_that_losing_offboard_setpoints_puts_px4_in_hold(tmp_path: Path) -> None:
    with serve(tmp_path, duration=10.0) as sim:
        opts = fly.FlyOptions(connect=f"udpin:127.0.0.1:{sim.udp}", camera=sim.frames, config=HILLS, duration_s=4.0,
                              out=tmp_path / "companion", quiet=True)  # fmt: skip
        # The launcher stops after 4 s without handing back: simulate a crash of the companion.
        from avdm_uav.link.session import OffboardSession

        original = OffboardSession.leave
        OffboardSession.leave = lambda self, now_s, land=False: None  # type: ignore[method-assign]
        try:
            fly.run(opts)
        finally:
            OffboardSession.leave = original  # type: ignore[method-assign]
        sim.process.wait(timeout=30)
    events = " ".join(_serve_summary(sim.out)["events"])
    assert "offboard-loss" in events and "HOLD" in events


def test_that_a_signed_vehicle_obeys_the_right_key_only(tmp_path: Path) -> None:
    key = tmp_path / "link.key"
    key.write_bytes(os.urandom(32))
    key.chmod(0o600)  # a key others can read is refused
    wrong = tmp_path / "wrong.key"
    wrong.write_bytes(os.urandom(32))
    wrong.chmod(0o600)
    for name, k, expect in (("right", key, True), ("wrong", wrong, False), ("unsigned", None, False)):
        d = tmp_path / name
        d.mkdir()
        with serve(d, "--signing-key", str(key), duration=5.0, wait=10.0) as sim:
            s = _fly(d, f"udpin:127.0.0.1:{sim.udp}", sim.frames, 9.0, signing_key=k, connect_timeout_s=5.0)
            sim.process.terminate()
            sim.process.wait(timeout=20)
        got_offboard = s["offboard_at_s"] is not None
        assert got_offboard is expect, (name, s["end"], s["link_reason"])


def test_that_garbage_on_the_vehicles_port_leaves_the_flight_running(tmp_path: Path) -> None:
    """Random datagrams hit the vehicle's udpin port all flight long, from another process.

    The sprayer is its own process (as a real source of garbage is), so it is not starved of the
    interpreter by the flight running in this one (a thread here was, and sent 28 datagrams in a
    flight on a loaded machine). It counts the framed garbage it sent, from the vehicle's bind
    until the vehicle closes its socket.
    Until the vehicle adopts its peer (the companion's first heartbeat) it parses the garbage and
    counts it bad; after that a stranger's datagrams are dropped unparsed and counted foreign
    (in CI the companion came first and only 3 were bad). Together they are fewer than were
    sent: the kernel drops what overflows the socket's buffer between two reads.
    """
    import subprocess
    import sys

    code = (
        "import random, socket, sys, time\n"
        "port, rnd = int(sys.argv[1]), random.Random(0)\n"
        "t_give_up = time.monotonic() + 30.0\n"
        "while f':{port:04X} ' not in open('/proc/net/udp').read() and time.monotonic() < t_give_up:\n"
        "    time.sleep(0.01)  # wait for the vehicle's socket: nothing sent before it is there\n"
        "framed, open_ = 0, True\n"
        "with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:\n"
        "    while open_ and time.monotonic() < t_give_up + 60.0:  # until the vehicle's socket is gone\n"
        "        s.sendto(bytes(rnd.randrange(256) for _ in range(rnd.randrange(1, 300))), ('127.0.0.1', port))\n"
        "        s.sendto(b'\\xfd' + bytes(rnd.randrange(256) for _ in range(40)), ('127.0.0.1', port))\n"
        "        framed += 1\n"
        "        time.sleep(0.002)\n"
        "        if framed % 25 == 0:\n"
        "            open_ = f':{port:04X} ' in open('/proc/net/udp').read()\n"
        "print(framed)\n"
    )
    # The vehicle listens (udpin) and the companion sends to it: garbage goes to the vehicle.
    with serve(tmp_path, duration=6.0, vehicle_listens=True, wait=0.0) as sim:
        # from the vehicle's bind until it closes: its start-up (a cold numba cache compiles for
        # seconds after the bind) and its whole flight
        sprayer = subprocess.Popen([sys.executable, "-c", code, str(sim.udp)], stdout=subprocess.PIPE, text=True)
        s = _fly(tmp_path, f"udpout:127.0.0.1:{sim.udp}", sim.frames, 12.0)
        out, _ = sprayer.communicate(timeout=30)
        sim.process.wait(timeout=30)
    framed = int(out)
    served = _serve_summary(sim.out)
    assert s["offboard_at_s"] is not None and served["setpoints_applied"] > 100
    assert framed > 100  # the sprayer ran all along (about 1000 unloaded)
    assert served["mavlink_bad_input"] + served["mavlink_foreign_datagrams"] > 100 and not served["crashed"]


@pytest.mark.parametrize("backend", ["pymavlink", "mavsdk"])
def test_that_either_backend_gives_up_on_a_silent_port_after_the_connect_timeout(backend: str) -> None:
    """One timeout for both: ``open_link`` hands ``connect_timeout_s`` to MAVSDK's discovery too."""
    from avdm_uav.control import ControlLaw, level_command
    from avdm_uav.link.flight import open_link
    from avdm_uav.link.session import SessionConfig, State

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # free now; nobody will send on it
    url = f"udpin://127.0.0.1:{port}" if backend == "mavsdk" else f"udpin:127.0.0.1:{port}"
    law = ControlLaw.CLIMB_RATE
    link = open_link(backend, url, law, level_command(law, 0.5), SessionConfig(connect_timeout_s=1.0))
    t0 = time.monotonic()
    try:
        link.begin(0.0)
        while link.state is not State.FAILED and time.monotonic() - t0 < 8.0:
            link.service(time.monotonic() - t0)
            time.sleep(0.01)
        failed_after = time.monotonic() - t0
    finally:
        link.close()
    assert link.state is State.FAILED
    assert link.reason == f"no autopilot heartbeat on {url} within 1 s"
    assert 0.9 < failed_after < 3.0  # the 1 s asked for, not a default of the backend
