"""The MAVSDK backend (PyPI ``mavsdk`` 4.x, the native binding): the only module that
imports mavsdk.

MAVSDK does the offboard handshake itself: ``first_autopilot`` discovers the vehicle from
its heartbeat, ``Offboard.start`` needs a setpoint first and sends DO_SET_MODE, and the
Offboard plugin re-sends the last setpoint at 20 Hz. A command becomes a setpoint through the
session's ``setpoint_for`` and MAVSDK's object through ``to_mavsdk``: a velocity goes out as
``VelocityNedYaw`` (SET_POSITION_TARGET_LOCAL_NED), thrust as ``Attitude`` (SET_ATTITUDE_TARGET
with a normalised thrust). MAVSDK has no MAVLink signing API: with this backend the link is
unsigned. Connection URLs follow MAVSDK's conventions: ``udpin://0.0.0.0:14540``,
``udpout://``, ``tcpin://``, ``tcpout://``, ``serial://``.

A tlog: MAVSDK's own transports do not hand out the bytes, so with a tlog and a UDP URL the
link opens MAVSDK's ``raw://`` connection and moves the datagrams itself (``_RawUdp``),
writing every packet both ways to the tlog. TCP and serial URLs fly without a tlog (the
flight's MCAP still has the companion's side of it).
"""

from __future__ import annotations

import math
import socket
import threading
import time
from collections.abc import Callable
from urllib.parse import urlsplit

from mavsdk import Autopilot as MavsdkAutopilot
from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.offboard import Attitude, Offboard, OffboardError, VelocityBodyYawspeed, VelocityNedYaw
from mavsdk.plugins.telemetry import FlightMode, Telemetry

from avdm_common.errors import AVDMError
from avdm_common.mavwire import MavMessage, TlogWriter, Wire
from avdm_common.setpoints import AttitudeSetpoint, Setpoint, VelocityBodySetpoint, VelocityNedSetpoint
from avdm_uav.link.session import Autopilot, SessionConfig, State, _next_due


class MavsdkError(AVDMError, RuntimeError):
    """The MAVSDK handshake failed; the message says where."""


def to_mavsdk(setpoint: Setpoint) -> VelocityNedYaw | VelocityBodyYawspeed | Attitude:
    """MAVSDK's offboard object for a setpoint.

    - ``VelocityNedSetpoint`` -> ``VelocityNedYaw`` (SET_POSITION_TARGET_LOCAL_NED, type_mask
      2503): MAVSDK always sends a yaw with it, so no yaw goes out as 0 deg (north).
    - ``VelocityBodySetpoint`` -> ``VelocityBodyYawspeed`` (body frame, yaw rate in deg/s; no yaw
      rate: 0 deg/s).
    - ``AttitudeSetpoint`` -> ``Attitude`` (roll, pitch, yaw in deg from the quaternion, ZYX;
      MAVSDK turns them back into one; thrust 0..1).

    What MAVSDK cannot send raises ``ValueError``: a horizontal axis left uncontrolled, a NED
    velocity with a yaw rate, a body velocity with a yaw, an attitude not controlled or with
    body rates.
    """
    if isinstance(setpoint, VelocityNedSetpoint):
        sp = setpoint
        if sp.north_m_s is None or sp.east_m_s is None or sp.yaw_rate_deg_s is not None:
            raise ValueError(f"MAVSDK's VelocityNedYaw controls north, east, down and yaw only: {sp!r}")
        return VelocityNedYaw(sp.north_m_s, sp.east_m_s, sp.down_m_s, 0.0 if sp.yaw_deg is None else sp.yaw_deg)
    if isinstance(setpoint, VelocityBodySetpoint):
        b = setpoint
        if b.forward_m_s is None or b.right_m_s is None or b.yaw_deg is not None:
            raise ValueError(f"MAVSDK's VelocityBodyYawspeed controls forward, right, down and the yaw rate only: {b!r}")
        return VelocityBodyYawspeed(b.forward_m_s, b.right_m_s, b.down_m_s, b.yaw_rate_deg_s or 0.0)
    if isinstance(setpoint, AttitudeSetpoint):
        a = setpoint
        if a.q_wxyz is None or a.body_rates_rad_s is not None:
            raise ValueError(f"MAVSDK's Attitude is an attitude and a thrust, without body rates: {a!r}")
        return Attitude(*_euler_deg(a.q_wxyz), a.thrust_norm)
    raise TypeError(f"not a setpoint: {setpoint!r}")


def _euler_deg(q_wxyz: tuple[float, float, float, float]) -> tuple[float, float, float]:
    """Roll, pitch, yaw in degrees (aerospace ZYX) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q_wxyz
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return math.degrees(roll), math.degrees(pitch), math.degrees(yaw)


class _RawUdp:
    """MAVSDK's ``raw://`` connection fed from our own UDP socket, every packet into a tlog.

    ``udpin://host:port`` binds and answers whoever spoke last (like MAVSDK's udpin);
    ``udpout://host:port`` sends to that address and listens on an ephemeral port.
    """

    def __init__(self, url: str, tlog: TlogWriter, on_message: Callable[[MavMessage, float], None] | None = None) -> None:
        parts = urlsplit(url)
        if parts.scheme not in ("udpin", "udpout") or parts.hostname is None or parts.port is None:
            raise ValueError(f"a tlog through MAVSDK needs a udpin://host:port or udpout://host:port URL, got {url!r}")
        self.tlog = tlog
        self.on_message = on_message
        self._wire = Wire(255, 190)  # parse only (what the vehicle said, for the flight log)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.peer: tuple[str, int] | None = None
        try:
            if parts.scheme == "udpin":
                self.sock.bind((parts.hostname, parts.port))
            else:
                self.sock.bind(("0.0.0.0", 0))
                self.peer = (parts.hostname, parts.port)
        except OSError as exc:
            self.sock.close()
            raise MavsdkError(f"cannot open {url}: {exc.strerror}") from None
        self.sock.settimeout(0.1)
        self._udpin = parts.scheme == "udpin"
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._mavsdk: Mavsdk | None = None
        self._handle: object = None
        self.datagrams_in = 0
        self.datagrams_out = 0

    def attach(self, m: Mavsdk) -> None:
        result = m.add_any_connection("raw://")
        if result != ConnectionResult.SUCCESS:
            raise MavsdkError(f"MAVSDK could not open its raw connection: {result.name}")
        self._mavsdk = m
        self._handle = m.subscribe_raw_bytes_to_be_sent(self._send)
        self._thread = threading.Thread(target=self._receive, name="mavsdk-raw-udp", daemon=True)
        self._thread.start()

    def _send(self, data: bytes) -> None:
        peer = self.peer
        if peer is None:
            return  # udpin before the vehicle spoke: nobody to send to yet
        try:
            self.sock.sendto(bytes(data), peer)
        except OSError:
            return
        self.datagrams_out += 1
        self.tlog.write_stream(bytes(data))

    def _receive(self) -> None:
        while not self._stop.is_set():
            try:
                data, addr = self.sock.recvfrom(65535)
            except TimeoutError:
                continue
            except OSError:
                if self._stop.is_set():
                    return
                continue
            if self._udpin:
                self.peer = addr
            self.datagrams_in += 1
            self.tlog.write_stream(data)
            if self.on_message is not None:
                for msg in self._wire.parse(data, datagram=True):
                    self.on_message(msg, time.monotonic())
            m = self._mavsdk
            if m is not None and not self._stop.is_set():
                m.pass_received_raw_bytes(data)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        if self._mavsdk is not None and self._handle is not None:
            self._mavsdk.unsubscribe_raw_bytes_to_be_sent(self._handle)
            self._handle = None
        self.sock.close()


class MavsdkVehicle:
    """What MAVSDK's telemetry subscriptions last said (updated from MAVSDK's threads)."""

    def __init__(self) -> None:
        self.armed = False
        self.mode_name = "unknown"
        self.in_air: bool | None = None
        self.agl_m = math.nan
        self.autopilot: Autopilot | None = None


class MavsdkLink:
    """A flight link through MAVSDK with the same verbs as the pymavlink link."""

    description = "mavsdk"

    def __init__(self, url: str, neutral: Setpoint, setpoint_rate_hz: float = 20.0, arm: bool = False, stream_s: float = 1.2,
                 connect_timeout_s: float = SessionConfig.connect_timeout_s, tlog: TlogWriter | None = None,
                 on_message: Callable[[MavMessage, float], None] | None = None) -> None:  # fmt: skip
        if "://" not in url:
            raise ValueError(f"MAVSDK connection URLs look like udpin://0.0.0.0:14540, got {url!r}")
        self.url = url
        self.tlog = tlog if url.startswith(("udpin://", "udpout://")) else None
        self.on_message = on_message  # with a tlog only: the vehicle's messages, as parsed from the raw bytes
        self._raw: _RawUdp | None = None
        self.setpoint: Setpoint = neutral
        self.setpoint_rate_hz = setpoint_rate_hz
        self.arm = arm
        self.stream_s = stream_s
        self.connect_timeout_s = connect_timeout_s
        self.vehicle = MavsdkVehicle()
        self.state = State.WAIT_HEARTBEAT
        self.reason: str | None = None
        self.setpoints_sent = 0
        self.activated_at_s = math.nan
        self.discovered_after_s = math.nan
        self.events: list[tuple[float, str]] = []
        self._next_s = -math.inf
        self._mavsdk: Mavsdk | None = None
        self._offboard: Offboard | None = None
        self._seen_offboard = False
        self._thread: threading.Thread | None = None

    @property
    def active(self) -> bool:
        return self.state is State.ACTIVE

    def _send(self, setpoint: Setpoint) -> None:
        assert self._offboard is not None
        target = to_mavsdk(setpoint)
        if isinstance(target, Attitude):
            self._offboard.set_attitude(target)
        elif isinstance(target, VelocityBodyYawspeed):
            self._offboard.set_velocity_body(target)
        else:
            self._offboard.set_velocity_ned(target)
        self.setpoints_sent += 1

    def begin(self, now_s: float) -> None:
        """Start the handshake in a thread, so frames keep flowing through the model meanwhile."""

        def run() -> None:
            try:
                self._handshake(now_s)
            except Exception as exc:  # reported through state/reason, read by the flight loop
                self.reason = str(exc)
                self.state = State.FAILED

        self._thread = threading.Thread(target=run, name="mavsdk-handshake", daemon=True)
        self._thread.start()

    def _handshake(self, now_s: float) -> None:
        """Connect, discover, stream a neutral setpoint, (arm,) start offboard."""
        t0 = time.monotonic()
        m = Mavsdk(Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER))
        self._mavsdk = m
        if self.tlog is not None:
            self._raw = _RawUdp(self.url, self.tlog, self.on_message)
            self._raw.attach(m)
        else:
            result = m.add_any_connection(self.url)
            if result != ConnectionResult.SUCCESS:
                raise MavsdkError(f"MAVSDK could not open {self.url}: {result.name}")
        system = m.first_autopilot(timeout_s=self.connect_timeout_s)
        if system is None:
            raise MavsdkError(f"no autopilot heartbeat on {self.url} within {self.connect_timeout_s:g} s")
        self.discovered_after_s = time.monotonic() - t0
        v = self.vehicle
        v.autopilot = Autopilot.ARDUPILOT if system.autopilot_type() == MavsdkAutopilot.ARDUPILOT else Autopilot.PX4
        telemetry = Telemetry(system)
        self._telemetry = telemetry

        def on_armed(armed: bool, _ud: object) -> None:
            v.armed = bool(armed)

        def on_mode(mode: FlightMode, _ud: object) -> None:
            v.mode_name = FlightMode(mode).name

        def on_in_air(in_air: bool, _ud: object) -> None:
            v.in_air = bool(in_air)

        def on_distance(d: object, _ud: object) -> None:
            v.agl_m = float(getattr(d, "current_distance_m", math.nan))

        telemetry.subscribe_armed(on_armed)
        telemetry.subscribe_flight_mode(on_mode)
        telemetry.subscribe_in_air(on_in_air)
        telemetry.subscribe_distance_sensor(on_distance)
        for set_rate, hz in ((telemetry.set_rate_attitude_euler, 100.0), (telemetry.set_rate_position_velocity_ned, 50.0)):
            try:  # the body rates for rotation compensation, the velocity for the cruise (SET_MESSAGE_INTERVAL)
                set_rate(hz)
            except Exception as exc:  # a vehicle that cannot: fly with what it streams, and say so
                self.events.append((now_s + time.monotonic() - t0, f"{set_rate.__name__}({hz:g}) refused: {exc}"))
        self._offboard = Offboard(system)
        self._action = Action(system)
        self.state = State.STREAMING
        # PX4 wants setpoints streaming before OFFBOARD; MAVSDK only re-sends once offboard has
        # started, so stream them here at our rate.
        t_stream = time.monotonic()
        while time.monotonic() - t_stream < self.stream_s:
            self._send(self.setpoint)
            time.sleep(1.0 / self.setpoint_rate_hz)
        if self.arm and not v.armed:
            self.state = State.ARMING
            try:
                self._action.arm()
            except Exception as exc:  # MAVSDK raises ActionError with the result
                raise MavsdkError(f"arming failed: {exc}") from None
        self.state = State.REQUESTING_MODE
        for attempt in range(1, 4):  # a busy autopilot may not count our stream yet: stream on and ask again
            try:
                self._offboard.start()
                break
            except OffboardError as exc:
                self.events.append((now_s + time.monotonic() - t0, f"Offboard.start attempt {attempt}: {exc}"))
                if attempt == 3:
                    raise MavsdkError(f"Offboard.start failed three times: {exc}") from None
                t_retry = time.monotonic()
                while time.monotonic() - t_retry < 0.5:
                    self._send(self.setpoint)
                    time.sleep(1.0 / self.setpoint_rate_hz)
        self.activated_at_s = now_s + (time.monotonic() - t0)
        self.events.append((self.activated_at_s, "offboard started"))
        self.state = State.ACTIVE

    def set_setpoint(self, setpoint: Setpoint) -> None:
        self.setpoint = setpoint

    def receive(self, now_s: float) -> None:
        """Nothing to do: MAVSDK's threads (and the raw UDP reader's) take what arrives."""

    def service(self, now_s: float) -> None:
        if self.state is not State.ACTIVE:
            return
        if now_s >= self._next_s - 1e-9:
            self._send(self.setpoint)
            self._next_s = _next_due(self._next_s, now_s, 1.0 / self.setpoint_rate_hz)
        mode = self.vehicle.mode_name
        if mode == "OFFBOARD":
            self._seen_offboard = True
        elif self._seen_offboard or now_s - self.activated_at_s > 2.0:  # telemetry may lag the start
            self.reason = f"the vehicle left OFFBOARD (now {mode})"
            self.state = State.FAILED

    def leave(self, now_s: float) -> None:
        if self._offboard is not None and self.state is State.ACTIVE:
            try:
                self._offboard.stop()  # MAVSDK switches the vehicle to Hold
            except OffboardError as exc:
                self.events.append((now_s, f"Offboard.stop: {exc}"))
        self.state = State.DONE if self.state is not State.FAILED else self.state

    def close(self) -> None:
        if self._thread is not None:
            self._thread.join(timeout=self.connect_timeout_s + self.stream_s + 10.0)
        if self._raw is not None:
            self._raw.close()
            self._raw = None
        if self._mavsdk is not None:
            self._mavsdk.destroy()
            self._mavsdk = None
