"""Flight links: how the launcher talks to the autopilot, whichever library carries it.

``MavlinkFlightLink`` runs the sans-IO ``OffboardSession`` over a pymavlink transport (UDP,
TCP, serial, or in memory for the lockstep SITL). ``MavsdkLink`` (``mavsdk_backend``) does the
same through MAVSDK. Both offer ``begin``, ``service``, ``set_setpoint``, ``leave``, ``close``,
``state`` / ``active`` / ``reason``, ``vehicle`` (armed, mode, in_air, agl) and ``counters``
(what was dropped: foreign heartbeats and messages, garbage, unsigned or wrongly signed packets).

Both stop every setpoint when the vehicle's heartbeat has been missing for
``SessionConfig.heartbeat_timeout_s`` (``State.LINK_LOST``, ``active`` False) and go through the
normal entry again when it returns, so a caller re-calibrates when ``active`` is true again.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol

from avdm_common.mavwire import MavConnection, Wire, is_autopilot_heartbeat
from avdm_common.serialport import probe, serial_for
from avdm_common.setpoints import Setpoint
from avdm_uav.control import ControlLaw
from avdm_uav.link.session import Autopilot, OffboardSession, SessionConfig, State, VehicleView


class Port(Protocol):
    def send(self, msg: Any) -> None: ...
    def poll(self, max_reads: int = ...) -> list[Any]: ...
    def close(self) -> None: ...


class VehicleStatus(Protocol):
    """What a flight link knows of the vehicle (``VehicleView``, ``MavsdkVehicle``)."""

    @property
    def autopilot(self) -> Autopilot | None: ...
    @property
    def armed(self) -> bool: ...
    @property
    def mode_name(self) -> str: ...
    @property
    def in_air(self) -> bool | None: ...
    @property
    def agl_m(self) -> float: ...


class FlightLink(Protocol):
    """Read-only to callers: ``MavlinkFlightLink`` answers from its session, ``MavsdkLink``
    from attributes its handshake thread sets."""

    @property
    def description(self) -> str: ...
    @property
    def state(self) -> State: ...
    @property
    def reason(self) -> str | None: ...
    @property
    def setpoints_sent(self) -> int: ...
    @property
    def activated_at_s(self) -> float: ...
    @property
    def vehicle(self) -> VehicleStatus: ...
    @property
    def events(self) -> Sequence[tuple[float, str]]:
        """(time, what happened) along the handshake and the flight (the latest ones, bounded)."""

    @property
    def counters(self) -> dict[str, int]:
        """What the link dropped and why, by name (``foreign_heartbeats``, ``foreign_messages``,
        ``bad_data``, ``foreign_datagrams``, ``unsigned_rejected``, ...): all zero on a clean link."""

    @property
    def discovered_after_s(self) -> float:
        """Seconds from the start of the link to the autopilot's first heartbeat; NaN before."""

    @property
    def vertical_limits_m_s(self) -> tuple[float, float] | None:
        """The autopilot's own (climb, descent) velocity limits in m/s, which it clips every
        setpoint to (PX4's ``MPC_Z_VEL_MAX_UP`` / ``_DN``), once read; None: not known."""

    @property
    def active(self) -> bool: ...
    def begin(self, now_s: float) -> None: ...
    def receive(self, now_s: float) -> None:
        """Handle what has arrived (telemetry, acks), sending nothing."""

    def service(self, now_s: float) -> None: ...
    def set_setpoint(self, setpoint: Setpoint) -> None: ...
    def send_sensor(self, msg: Any, now_s: float) -> None:
        """A sensor message for the autopilot (the companion's optical flow), sent at once or
        with the next ``service``; dropped and counted where the link cannot carry it."""

    def leave(self, now_s: float, land: bool = False) -> None:
        """Hand the vehicle back: Hold / Loiter, or with ``land`` LAND."""

    def close(self) -> None: ...


class MavlinkFlightLink:
    """The offboard session over a pymavlink port."""

    description = "pymavlink"

    def __init__(self, session: OffboardSession, port: Port, on_message: Callable[[Any, float], None] | None = None) -> None:
        self.session = session
        self.port = port
        self.on_message = on_message

    @property
    def state(self) -> State:
        return self.session.state

    @property
    def reason(self) -> str | None:
        return self.session.reason

    @property
    def active(self) -> bool:
        return self.session.active

    @property
    def vehicle(self) -> VehicleView:
        return self.session.vehicle

    @property
    def setpoints_sent(self) -> int:
        return self.session.setpoints_sent

    @property
    def activated_at_s(self) -> float:
        return self.session.activated_at_s

    @property
    def events(self) -> Sequence[tuple[float, str]]:
        return self.session.events

    @property
    def counters(self) -> dict[str, int]:
        port: dict[str, int] = getattr(self.port, "counters", {})
        return {**self.session.counters, **port}

    @property
    def discovered_after_s(self) -> float:
        """Seconds from the start of the link to the autopilot's first heartbeat; NaN before."""
        return self.session.vehicle.first_heartbeat_s

    @property
    def vertical_limits_m_s(self) -> tuple[float, float] | None:
        return self.session.vertical_limits_m_s

    def begin(self, now_s: float) -> None:
        self.service(now_s)

    def receive(self, now_s: float) -> None:
        for msg in self.port.poll():
            self.session.handle(msg, now_s)
            if self.on_message is not None:
                self.on_message(msg, now_s)

    def service(self, now_s: float) -> None:
        self.receive(now_s)
        for msg in self.session.tick(now_s):
            self.port.send(msg)

    def set_setpoint(self, setpoint: Setpoint) -> None:
        self.session.set_setpoint(setpoint)

    def send_sensor(self, msg: Any, now_s: float) -> None:
        self.session.send_sensor(msg)  # out with the next service (the session's tick)

    def leave(self, now_s: float, land: bool = False) -> None:
        self.session.leave(now_s, land=land)
        self.service(now_s)

    def close(self) -> None:
        self.port.close()


def open_link(
    backend: str,
    url: str,
    law: ControlLaw,
    neutral: Setpoint,
    session: SessionConfig,
    key: bytes | None = None,
    on_message: Callable[[Any, float], None] | None = None,
    tlog: Any = None,
    baud: int | None = None,
) -> FlightLink:
    """A flight link by backend name (``pymavlink`` or ``mavsdk``).

    Either fails (``state`` FAILED, ``reason`` "no autopilot heartbeat on URL within S s") when
    no autopilot is heard within ``session.connect_timeout_s``. Over UDP the pymavlink link
    talks to the address of the first autopilot heartbeat (of ``session.vehicle_system_id`` if
    set), or to ``session.vehicle_address``, and to nobody else.

    A serial device (``/dev/ttyUSB0``, ``/dev/ttyUSB0,57600``, ``serial:///dev/ttyUSB0:921600``:
    ``serialport.parse_serial``) runs at the URL's baud, else ``baud``, else 57600; MAVSDK is
    given it as ``serial://DEVICE:BAUD`` after the device is checked (missing, busy, no
    permission: a one-line ``SerialError`` here, not a failed handshake later). ``baud`` with
    a network URL is a ``ConfigError``.
    """
    if backend == "pymavlink":
        wire = Wire(session.system_id, session.component_id, key=key)
        sysid = session.vehicle_system_id
        conn = MavConnection(url, wire, tlog=tlog, peer=session.vehicle_address, baud=baud,
                             adopt=lambda m: is_autopilot_heartbeat(m, sysid), peer_timeout_s=session.heartbeat_timeout_s)  # fmt: skip
        return MavlinkFlightLink(OffboardSession(session, law, neutral, peer=url), conn, on_message)
    if backend == "mavsdk":
        if key is not None:
            raise ValueError("MAVSDK has no MAVLink signing API: use --backend pymavlink with a signing key")
        serial = serial_for(url, baud)
        if serial is not None:
            probe(serial)
            url = serial.url  # MAVSDK's serial://DEVICE:BAUD
        from avdm_uav.link.mavsdk_backend import MavsdkLink

        return MavsdkLink(url, neutral, session.setpoint_rate_hz, session.arm, session.stream_s,
                          connect_timeout_s=session.connect_timeout_s, tlog=tlog, on_message=on_message,
                          heartbeat_timeout_s=session.heartbeat_timeout_s, vehicle_system_id=session.vehicle_system_id,
                          vehicle_address=session.vehicle_address)  # fmt: skip
    raise ValueError(f"unknown backend {backend!r}; available: pymavlink, mavsdk")
