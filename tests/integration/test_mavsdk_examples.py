"""MAVSDK-Python's example flows, written here, against a real ``avdm-sim serve`` (ground start).

The sequences of MAVSDK-Python's ``offboard_velocity_ned.py``, ``takeoff_and_land.py`` and
``telemetry.py`` with the pinned native binding (``mavsdk`` 4.x, ``mavsdk.asyncio``): connect,
wait for a global position and home, arm; ONE setpoint, then ``Offboard.start()`` at once (the
rule PX4's Commander has: a setpoint within COM_OF_LOSS_T), velocity legs with a yaw,
``Offboard.stop()``, land, disarmed; arm, take off, land; position, GPS, battery, in-air and
flight mode. What the vehicle did is checked against its own truth (``truth.npz``) and its
telemetry, not only that the calls returned.
"""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import AsyncGenerator, Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync, VelocityNedYaw
from mavsdk.asyncio.plugins.telemetry import FixType, FlightMode, TelemetryAsync

from sim_bridge.serve import load_truth
from tests.conftest import CONFIGS
from tests.integration.simproc import serve

pytestmark = pytest.mark.slow

GROUND_START = CONFIGS / "scenarios" / "ground_start.yaml"
HOME_LAT_DEG, HOME_LON_DEG = 47.397742, 8.545594  # EndpointConfig's default home
T = TypeVar("T")


async def first(stream: AsyncGenerator[T, None], ok: Callable[[T], bool], timeout_s: float, what: str) -> T:
    """The first value of a MAVSDK subscription that is ``ok`` (AssertionError after ``timeout_s``)."""

    async def scan() -> T:
        async for value in stream:
            if ok(value):
                return value
        raise AssertionError(f"{what}: the stream ended")

    try:
        return await asyncio.wait_for(scan(), timeout_s)
    except TimeoutError:
        raise AssertionError(f"{what}: not within {timeout_s:g} s") from None
    finally:
        await stream.aclose()


class Drone:
    """MAVSDK's plugins on the first autopilot of a connection."""

    def __init__(self, mavsdk: Mavsdk, system: Any) -> None:
        self.mavsdk = mavsdk
        self.telemetry, self.action, self.offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)

    async def ready(self) -> None:
        """What the examples wait for: a global position estimate and a home position."""
        await first(self.telemetry.subscribe_health(), lambda h: h.is_global_position_ok and h.is_home_position_ok,
                    15.0, "global position and home ok")  # fmt: skip

    async def ned(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """The local position (m) and velocity (m/s), north-east-down, as the vehicle reports them."""
        pv = await first(self.telemetry.subscribe_position_velocity_ned(), lambda _: True, 3.0, "local position")
        p, v = pv.position, pv.velocity
        return (p.north_m, p.east_m, p.down_m), (v.north_m_s, v.east_m_s, v.down_m_s)

    async def landed_and_disarmed(self, timeout_s: float) -> None:
        await first(self.telemetry.subscribe_in_air(), lambda in_air: not in_air, timeout_s, "landed")
        await first(self.telemetry.subscribe_armed(), lambda armed: not armed, 6.0, "disarmed after landing")


async def connect(port: int) -> tuple[Mavsdk, Drone]:
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
    system = await mavsdk.first_autopilot(timeout_s=20.0)
    assert system is not None, "no autopilot discovered"
    drone = Drone(mavsdk, system)
    await drone.ready()
    return mavsdk, drone


# (name, setpoint, seconds): up, north, east turning to face east, then a hover facing east
LEGS = (
    ("up", VelocityNedYaw(0.0, 0.0, -1.0, 0.0), 3.0),
    ("north", VelocityNedYaw(2.0, 0.0, 0.0, 0.0), 3.0),
    ("east", VelocityNedYaw(0.0, 2.0, 0.0, 90.0), 3.0),
    ("hover", VelocityNedYaw(0.0, 0.0, 0.0, 90.0), 1.5),
)


async def offboard_velocity_ned(port: int) -> dict[str, Any]:
    """arm; one VelocityNedYaw(0, 0, 0, 0), ``Offboard.start()`` at once; the legs; stop; land."""
    mavsdk, d = await connect(port)
    try:
        await d.action.arm()
        await d.offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        await d.offboard.start()  # no waiting: a real PX4 accepts OFFBOARD with one recent setpoint
        ends, vel = {}, {}
        ends["start"], vel["start"] = await d.ned()
        heading: dict[str, float] = {}
        for name, sp, seconds in LEGS:
            await d.offboard.set_velocity_ned(sp)
            await asyncio.sleep(seconds)
            ends[name], vel[name] = await d.ned()
            heading[name] = (await first(d.telemetry.subscribe_heading(), lambda _: True, 3.0, "heading")).heading_deg
        mode_before_stop = await first(d.telemetry.subscribe_flight_mode(), lambda _: True, 3.0, "flight mode")
        await d.offboard.stop()
        await d.action.land()
        await d.landed_and_disarmed(20.0)
        return {"ends": ends, "vel": vel, "heading": heading, "mode_before_stop": mode_before_stop}
    finally:
        mavsdk.destroy()


async def takeoff_and_land(port: int) -> dict[str, Any]:
    mavsdk, d = await connect(port)
    try:
        await d.action.arm()
        await d.action.takeoff()
        pos = await first(d.telemetry.subscribe_position(), lambda p: p.relative_altitude_m > 2.3, 10.0, "at the takeoff height")
        mode = await first(d.telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, 5.0, "Hold after the takeoff")
        await d.action.land()
        await d.landed_and_disarmed(20.0)
        return {"takeoff_alt_m": pos.relative_altitude_m, "mode_after_takeoff": mode}
    finally:
        mavsdk.destroy()


async def telemetry(port: int) -> dict[str, Any]:
    mavsdk, d = await connect(port)
    try:
        t = d.telemetry
        return {
            "position": await first(t.subscribe_position(), lambda _: True, 5.0, "position"),
            "gps": await first(t.subscribe_gps_info(), lambda _: True, 5.0, "gps_info"),
            "battery": await first(t.subscribe_battery(), lambda _: True, 5.0, "battery"),
            "in_air": await first(t.subscribe_in_air(), lambda _: True, 5.0, "in_air"),
            "mode": await first(t.subscribe_flight_mode(), lambda _: True, 5.0, "flight_mode"),
        }
    finally:
        mavsdk.destroy()


def run_flow(tmp_path: Path, flow: Callable[[int], Any], duration_s: float) -> tuple[Any, dict[str, np.ndarray], dict]:
    """``flow`` against a ground-start ``avdm-sim serve``; its result, the truth and the serve summary."""
    with serve(tmp_path, "--ground-start", scenario=GROUND_START, duration=duration_s) as sim:
        t0 = time.monotonic()
        result = asyncio.run(flow(sim.udp))
        wall_s = time.monotonic() - t0
        sim.process.terminate()
        sim.process.wait(timeout=20)
    summary = json.loads((sim.out / "serve_summary.json").read_text())
    assert not summary["crashed"], summary["events"]
    print(f"{flow.__name__}: {wall_s:.1f} s wall")
    return result, load_truth(sim.out / "truth.npz"), summary


def test_that_mavsdks_offboard_velocity_ned_flow_starts_offboard_at_once_flies_the_legs_and_lands(tmp_path: Path) -> None:
    r, truth, summary = run_flow(tmp_path, offboard_velocity_ned, 60.0)
    ends, heading = r["ends"], r["heading"]
    assert r["mode_before_stop"] == FlightMode.OFFBOARD
    d = {name: np.subtract(ends[name], ends[prev]) for prev, name in zip(("start", "up", "north", "east"), ("up", "north", "east", "hover"), strict=True)}  # fmt: skip
    for (name, sp, _s), v in zip(LEGS, (r["vel"][n] for n, _, _ in LEGS), strict=True):  # each leg's speed reached
        assert np.subtract(v, (sp.north_m_s, sp.east_m_s, sp.down_m_s)) == pytest.approx((0, 0, 0), abs=0.3), name
    assert -3.5 < d["up"][2] < -1.5 and np.hypot(*d["up"][:2]) < 0.5  # climbed ~1 m/s x 3 s (from the ground)
    assert 3.5 < d["north"][0] < 6.5 and abs(d["north"][1]) < 0.6 and abs(d["north"][2]) < 0.5  # 2 m/s x 3 s north
    assert (
        3.5 < d["east"][1] < 6.5 and 0 < d["east"][0] < 2.5 and abs(d["east"][2]) < 0.5
    )  # east, the north speed braked on the way
    assert np.hypot(*d["hover"][:2]) < 1.5  # braked to a hover
    assert abs(heading["north"]) < 5.0 and abs(heading["east"] - 90.0) < 5.0  # the yaw of each leg
    events = " | ".join(summary["events"])
    assert "mode HOLD -> OFFBOARD" in events and "offboard rejected" not in events and "LAND" in events
    airborne = truth["agl_m"] > 0.3
    assert truth["armed"][-1] == 0 and truth["agl_m"][-1] < 0.1 and airborne.any() and not airborne[-1]
    assert 2.0 < truth["altitude_m"].max() - truth["terrain_m"][0] < 4.0


def test_that_mavsdks_takeoff_and_land_flow_reaches_the_takeoff_height_and_lands_disarmed(tmp_path: Path) -> None:
    r, truth, summary = run_flow(tmp_path, takeoff_and_land, 40.0)
    assert r["mode_after_takeoff"] == FlightMode.HOLD and r["takeoff_alt_m"] > 2.3
    assert truth["agl_m"].max() == pytest.approx(2.5, abs=0.25)  # MIS_TAKEOFF_ALT
    assert truth["armed"][-1] == 0 and truth["agl_m"][-1] < 0.1
    events = " | ".join(summary["events"])
    assert "takeoff to 2.5 m" in events and "landed: disarmed (COM_DISARM_LAND 2 s)" in events


def test_that_mavsdks_telemetry_flow_reads_position_gps_battery_in_air_and_flight_mode(tmp_path: Path) -> None:
    r, _truth, _summary = run_flow(tmp_path, telemetry, 30.0)
    p, gps, bat = r["position"], r["gps"], r["battery"]
    assert abs(p.latitude_deg - HOME_LAT_DEG) < 1e-4 and abs(p.longitude_deg - HOME_LON_DEG) < 1e-4  # within ~10 m of home
    assert abs(p.relative_altitude_m) < 0.2 and p.absolute_altitude_m == pytest.approx(488.0, abs=0.2)
    assert gps.fix_type == FixType.FIX_3D and gps.num_satellites >= 6
    assert 16.5 < bat.voltage_v <= 16.8, bat.voltage_v  # a full 4S LiPo at rest (not 65.535 V, "unknown")
    assert bat.remaining_percent >= 99.0 and 0.0 < bat.current_battery_a < 1.0  # on the ground: the avionics only
    assert bat.time_remaining_s > 3600.0
    assert r["in_air"] is False and r["mode"] == FlightMode.HOLD
