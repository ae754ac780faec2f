"""MAVSDK-Python's example flows with the classic gRPC API (``from mavsdk import System``).

The classic API is PyPI ``mavsdk`` 3.x (its bundled ``mavsdk_server`` behind gRPC), or
``mavsdk-grpc`` (the same code, imported as ``mavsdk_grpc``); the project's venv holds the
native ``mavsdk`` 4.x, so this script runs with a second venv's Python (``.ci/run`` makes
``.venv-mavsdk-classic``) and imports nothing of the project:

    .venv-mavsdk-classic/bin/python tools/mavsdk_classic_flows.py --connect udpin://127.0.0.1:14540

against a vehicle landed and disarmed (``avdm-sim serve SCENARIO --ground-start``). The flows,
in order (``--flows``, default all three): ``telemetry`` (position, GPS, battery, in-air,
flight mode), ``takeoff_and_land`` (arm, take off, Hold at the takeoff height, land,
disarmed) and ``offboard_velocity_ned`` (arm, ONE setpoint and ``offboard.start()`` at once,
velocity legs with a yaw, ``offboard.stop()``, land, disarmed). It prints one JSON object
(what each flow measured: positions, velocities, headings, modes) and exits 0; a flow that
fails prints ``mavsdk_classic_flows: error: ...`` (one line) to stderr and exits 1.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import warnings
from collections.abc import AsyncIterator, Callable, Sequence
from typing import Any, TypeVar

warnings.simplefilter("ignore", FutureWarning)  # mavsdk 3.17's notice that the name moved to mavsdk-grpc
try:  # the classic API under its new name, else under the old one (mavsdk < 4)
    from mavsdk_grpc import System  # type: ignore[import-not-found]
    from mavsdk_grpc.offboard import VelocityNedYaw  # type: ignore[import-not-found]
    from mavsdk_grpc.telemetry import FlightMode  # type: ignore[import-not-found]

    API = "mavsdk_grpc"
except ImportError:
    try:
        from mavsdk import System  # type: ignore[attr-defined,no-redef]
        from mavsdk.offboard import VelocityNedYaw  # type: ignore[import-not-found,no-redef]
        from mavsdk.telemetry import FlightMode  # type: ignore[import-not-found,no-redef]

        API = "mavsdk"
    except Exception as exc:  # mavsdk 4.x (the native binding) raises its migration error here
        print(f"mavsdk_classic_flows: error: no classic MAVSDK API in {sys.executable} (mavsdk<4 or mavsdk-grpc): "
              f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}", file=sys.stderr)  # fmt: skip
        raise SystemExit(2) from None

T = TypeVar("T")
FLOWS = ("telemetry", "takeoff_and_land", "offboard_velocity_ned")
# (name, (north, east, down) m/s, yaw deg, seconds)
LEGS = (("up", (0.0, 0.0, -1.0), 0.0, 3.0), ("north", (2.0, 0.0, 0.0), 0.0, 3.0),
        ("east", (0.0, 2.0, 0.0), 90.0, 3.0), ("hover", (0.0, 0.0, 0.0), 90.0, 1.5))  # fmt: skip


class FlowError(Exception):
    """A flow did not get what it waited for."""


async def first(stream: AsyncIterator[T], ok: Callable[[T], bool], timeout_s: float, what: str) -> T:
    """The first value of a subscription that is ``ok``; FlowError after ``timeout_s``."""

    async def scan() -> T:
        async for value in stream:
            if ok(value):
                return value
        raise FlowError(f"{what}: the stream ended")

    try:
        return await asyncio.wait_for(scan(), timeout_s)
    except TimeoutError:
        raise FlowError(f"{what}: not within {timeout_s:g} s") from None


async def ned(drone: Any) -> dict[str, list[float]]:
    pv = await first(drone.telemetry.position_velocity_ned(), lambda _: True, 3.0, "local position")
    p, v = pv.position, pv.velocity
    return {"position_m": [p.north_m, p.east_m, p.down_m], "velocity_m_s": [v.north_m_s, v.east_m_s, v.down_m_s]}


async def landed_and_disarmed(drone: Any, timeout_s: float) -> None:
    await first(drone.telemetry.in_air(), lambda in_air: not in_air, timeout_s, "landed")
    await first(drone.telemetry.armed(), lambda armed: not armed, 6.0, "disarmed after landing")


async def telemetry(drone: Any) -> dict[str, Any]:
    t = drone.telemetry
    pos = await first(t.position(), lambda _: True, 5.0, "position")
    gps = await first(t.gps_info(), lambda _: True, 5.0, "gps_info")
    bat = await first(t.battery(), lambda _: True, 5.0, "battery")
    return {
        "latitude_deg": pos.latitude_deg, "longitude_deg": pos.longitude_deg,
        "absolute_altitude_m": pos.absolute_altitude_m, "relative_altitude_m": pos.relative_altitude_m,
        "num_satellites": gps.num_satellites, "fix_type": str(gps.fix_type),
        "voltage_v": bat.voltage_v, "remaining_percent": bat.remaining_percent,
        "in_air": await first(t.in_air(), lambda _: True, 5.0, "in_air"),
        "flight_mode": str(await first(t.flight_mode(), lambda _: True, 5.0, "flight_mode")),
    }  # fmt: skip


async def takeoff_and_land(drone: Any) -> dict[str, Any]:
    await drone.action.arm()
    await drone.action.takeoff()
    pos = await first(drone.telemetry.position(), lambda p: p.relative_altitude_m > 2.3, 10.0, "at the takeoff height")
    mode = await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.HOLD, 5.0, "Hold after the takeoff")
    await drone.action.land()
    await landed_and_disarmed(drone, 20.0)
    return {"takeoff_alt_m": pos.relative_altitude_m, "mode_after_takeoff": str(mode)}


async def offboard_velocity_ned(drone: Any) -> dict[str, Any]:
    velocity = VelocityNedYaw
    await drone.action.arm()
    await drone.offboard.set_velocity_ned(velocity(0.0, 0.0, 0.0, 0.0))
    await drone.offboard.start()  # at once: PX4 wants one setpoint within COM_OF_LOSS_T, no more
    legs: dict[str, Any] = {"start": await ned(drone)}
    for name, (vn, ve, vd), yaw_deg, seconds in LEGS:
        await drone.offboard.set_velocity_ned(velocity(vn, ve, vd, yaw_deg))
        await asyncio.sleep(seconds)
        legs[name] = await ned(drone)
        legs[name]["heading_deg"] = (await first(drone.telemetry.heading(), lambda _: True, 3.0, "heading")).heading_deg
    mode = await first(drone.telemetry.flight_mode(), lambda _: True, 3.0, "flight mode")
    await drone.offboard.stop()
    await drone.action.land()
    await landed_and_disarmed(drone, 20.0)
    return {"legs": legs, "mode_before_stop": str(mode)}


async def run(url: str, grpc_port: int, flows: Sequence[str]) -> dict[str, Any]:
    drone = System(port=grpc_port)
    await drone.connect(system_address=url)
    await first(drone.core.connection_state(), lambda s: s.is_connected, 20.0, "a vehicle connected")
    await first(drone.telemetry.health(), lambda h: h.is_global_position_ok and h.is_home_position_ok, 15.0,
                "global position and home ok")  # fmt: skip
    steps = {"telemetry": telemetry, "takeoff_and_land": takeoff_and_land, "offboard_velocity_ned": offboard_velocity_ned}
    out: dict[str, Any] = {"api": API}
    try:
        for name in flows:
            try:
                out[name] = await steps[name](drone)
            except FlowError as exc:
                raise FlowError(f"{name}: {exc}") from None
            except Exception as exc:  # MAVSDK's ActionError, OffboardError ...: the flow's failure, one line
                raise FlowError(f"{name}: {type(exc).__name__}: {exc}") from None
    finally:
        drone._stop_mavsdk_server()  # the bundled mavsdk_server process, ours
    return out


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="mavsdk_classic_flows", description=__doc__.splitlines()[0])
    p.add_argument("--connect", default="udpin://0.0.0.0:14540", help="MAVSDK connection URL (default udpin://0.0.0.0:14540)")
    p.add_argument("--grpc-port", type=int, default=50051, help="the port of the bundled mavsdk_server (default 50051)")
    p.add_argument("--flows", default=",".join(FLOWS), help=f"comma-separated, in order, of {', '.join(FLOWS)}")
    args = p.parse_args(argv)
    flows = [f for f in args.flows.split(",") if f]
    bad = [f for f in flows if f not in FLOWS]
    if bad or not flows:
        print(f"mavsdk_classic_flows: error: unknown flows {bad}; the flows are {list(FLOWS)}", file=sys.stderr)
        return 2
    if not 1 <= args.grpc_port <= 65535:
        print(f"mavsdk_classic_flows: error: --grpc-port must be in 1..65535, got {args.grpc_port}", file=sys.stderr)
        return 2
    try:
        result = asyncio.run(run(args.connect, args.grpc_port, flows))
    except FlowError as exc:
        print(f"mavsdk_classic_flows: error: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
