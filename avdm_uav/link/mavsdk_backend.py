"""The MAVSDK backend (PyPI ``mavsdk`` 4.x, the native binding): the only module that
imports mavsdk.

MAVSDK does the offboard handshake itself: ``first_autopilot`` discovers the vehicle from
its heartbeat, ``Offboard.start`` needs a setpoint first and sends DO_SET_MODE, and the
Offboard plugin re-sends the last setpoint at 20 Hz. A command becomes a setpoint through the
session's ``setpoint_for`` and MAVSDK's object through ``to_mavsdk``: a velocity goes out as
``VelocityNedYaw`` (SET_POSITION_TARGET_LOCAL_NED), thrust as ``Attitude`` (SET_ATTITUDE_TARGET
with a normalised thrust). MAVSDK has no MAVLink signing API: with this backend the link is
unsigned. Connection URLs follow MAVSDK's conventions: ``udpin://127.0.0.1:14540``,
``udpout://``, ``tcpin://``, ``tcpout://``, ``serial://``.

UDP: MAVSDK's own transports do not hand out the bytes, so with a UDP URL the link opens
MAVSDK's ``raw://`` connection and moves the datagrams itself (``_RawUdp``): it talks to one
vehicle (the address of the first autopilot heartbeat, of ``vehicle_system_id`` if given, or
``vehicle_address``), drops and counts everyone else's datagrams before MAVSDK sees them,
writes every packet both ways to the tlog, and notices the vehicle's heartbeats stopping. TCP
and serial URLs go through MAVSDK's own transport, fly without a tlog (the flight's MCAP still
has the companion's side of it) and learn of a lost link from MAVSDK's ``is_connected``.

Link lost (no vehicle heartbeat for ``heartbeat_timeout_s``): ``State.LINK_LOST``, as the
pymavlink session. MAVSDK's Offboard plugin re-sends the last setpoint at 20 Hz by itself, so
the raw transport drops every setpoint packet from the moment the heartbeats are overdue (on
MAVSDK's thread, whatever the flight loop does), and ``Offboard.stop`` is called (in a thread:
it waits for an ack that cannot come) to stop the re-sending. When the heartbeats return the
link streams, starts offboard and is ACTIVE again, as at the start.
"""

from __future__ import annotations

import collections
import contextlib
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
from mavsdk.plugins.param import Param
from mavsdk.plugins.telemetry import FlightMode, Telemetry

from avdm_common.errors import AVDMError
from avdm_common.mavwire import MavMessage, TlogWriter, Wire, is_autopilot_heartbeat, split_packets
from avdm_common.setpoints import AttitudeSetpoint, Setpoint, VelocityBodySetpoint, VelocityNedSetpoint
from avdm_uav.link.session import MAX_EVENTS, PX4_VERTICAL_LIMITS, Autopilot, SessionConfig, State, _next_due, vertical_limits


def _quietly(call: Callable[[], object]) -> None:
    with contextlib.suppress(Exception):
        call()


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


_SETPOINT_MSG_IDS = frozenset({82, 84, 86})  # SET_ATTITUDE_TARGET, SET_POSITION_TARGET_LOCAL_NED, ..._GLOBAL_INT


def _msg_id(packet: bytes) -> int:
    if packet[0] == 0xFD and len(packet) >= 10:
        return packet[7] | packet[8] << 8 | packet[9] << 16
    return packet[5] if len(packet) >= 6 else -1


class _RawUdp:
    """MAVSDK's ``raw://`` connection fed from our own UDP socket: one vehicle, every packet
    into a tlog (if one is given), setpoints held back while the vehicle is silent.

    ``udpin://host:port`` binds and talks to the address of the first autopilot heartbeat
    (``vehicle_system_id``'s if given) or to ``vehicle_address``; ``udpout://host:port`` sends
    to that address, listens on an ephemeral port and hears the adopted address only. Before
    a vehicle is adopted MAVSDK is given nothing else; once adopted, other addresses'
    datagrams are dropped and counted. A vehicle silent for ``heartbeat_timeout_s`` may be
    replaced by the next one heard (a restart on another port), unless ``vehicle_address``.
    """

    def __init__(self, url: str, tlog: TlogWriter | None, on_message: Callable[[MavMessage, float], None] | None = None,
                 heartbeat_timeout_s: float = 3.0, vehicle_system_id: int | None = None,
                 vehicle_address: str | None = None) -> None:  # fmt: skip
        parts = urlsplit(url)
        if parts.scheme not in ("udpin", "udpout") or parts.hostname is None or parts.port is None:
            raise ValueError(f"MAVSDK's raw UDP needs a udpin://host:port or udpout://host:port URL, got {url!r}")
        self.tlog = tlog
        self.on_message = on_message
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.vehicle_system_id = vehicle_system_id
        self._wire = Wire(255, 190)  # parse only (the vehicle's heartbeats; what it said, for the flight log)
        self._out = Wire(255, 191)  # our own messages (the optical flow): MAV_COMP_ID_ONBOARD_COMPUTER, its own sequence
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.peer: tuple[str, int] | None = None  # where we send (udpout: the URL's address)
        self.vehicle: tuple[str, int] | None = None  # whom we hear
        self._fixed = vehicle_address is not None
        try:
            if vehicle_address is not None:
                host, _, port = vehicle_address.rpartition(":")
                self.vehicle = (socket.gethostbyname(host), int(port))
            if parts.scheme == "udpin":
                self.sock.bind((parts.hostname, parts.port))
                self.peer = self.vehicle
            else:
                self.sock.bind(("0.0.0.0", 0))
                self.peer = (socket.gethostbyname(parts.hostname), parts.port)
        except (OSError, ValueError) as exc:
            self.sock.close()
            raise MavsdkError(f"cannot open {url} (vehicle address {vehicle_address}): {exc}") from None
        self.system_id: int | None = vehicle_system_id
        self.last_heartbeat_s = -math.inf  # time.monotonic() of the vehicle's last heartbeat
        self.counts = {"foreign_datagrams": 0, "foreign_heartbeats": 0, "setpoints_held_back": 0, "unsent_no_peer": 0,
                       "peer_changes": 0}  # fmt: skip
        self.hold_setpoints = False  # set by the link (link lost, handed back): no setpoint goes out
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

    def silent(self) -> bool:
        """An adopted vehicle whose heartbeats are overdue."""
        return self.system_id is not None and time.monotonic() - self.last_heartbeat_s > self.heartbeat_timeout_s

    @property
    def counters(self) -> dict[str, int]:
        return {**self._wire.counters, **self.counts}

    def _send(self, data: bytes) -> None:
        peer = self.peer
        if peer is None:
            self.counts["unsent_no_peer"] += 1
            return  # udpin before the vehicle spoke: nobody to send to yet
        data = bytes(data)
        if self.hold_setpoints or self.silent():  # MAVSDK's own re-sending too: nothing moves a vehicle we cannot hear
            packets = split_packets(data)
            kept = [pk for pk in packets if _msg_id(pk) not in _SETPOINT_MSG_IDS]
            if len(kept) < len(packets):
                self.counts["setpoints_held_back"] += len(packets) - len(kept)
                data = b"".join(kept)
                if not data:
                    return
        try:
            self.sock.sendto(data, peer)
        except OSError:
            return
        self.datagrams_out += 1
        if self.tlog is not None:
            self.tlog.write_stream(data)

    def send_message(self, msg: MavMessage) -> bool:
        """One message of our own (the optical flow) to the vehicle, beside MAVSDK's packets, in
        the tlog too; False when there is nobody to send to yet."""
        if self.peer is None:
            return False
        data = self._out.pack(msg)
        try:
            self.sock.sendto(data, self.peer)
        except OSError:
            return False
        if self.tlog is not None:
            self.tlog.write_stream(data)
        return True

    def _accept(self, data: bytes, addr: tuple[str, int]) -> list[MavMessage] | None:
        """The datagram's messages if it is the vehicle's (adopting it by its first heartbeat), else None."""
        if addr != self.vehicle and self.vehicle is not None and (self._fixed or not self.silent()):
            self.counts["foreign_datagrams"] += 1
            return None
        msgs = self._wire.parse(data, datagram=True)
        if addr != self.vehicle:
            beats = [m for m in msgs if is_autopilot_heartbeat(m, self.system_id)]
            if not beats:
                self.counts["foreign_datagrams"] += 1
                return None
            self.counts["peer_changes"] += self.vehicle is not None
            self.vehicle = addr
            self.system_id = beats[0].get_srcSystem()
            if self._udpin:
                self.peer = addr
        for m in msgs:
            if m.get_type() != "HEARTBEAT":
                continue
            if self.system_id is None and is_autopilot_heartbeat(m):
                self.system_id = m.get_srcSystem()  # a given address: its first autopilot heartbeat names the vehicle
            if m.get_srcSystem() != self.system_id:
                self.counts["foreign_heartbeats"] += 1
            elif is_autopilot_heartbeat(m, self.system_id):
                self.last_heartbeat_s = time.monotonic()
        return msgs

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
            msgs = self._accept(data, (addr[0], addr[1]))
            if msgs is None:
                continue  # a stranger's: MAVSDK never sees it
            self.datagrams_in += 1
            if self.tlog is not None:
                self.tlog.write_stream(data)
            if self.on_message is not None:
                for msg in msgs:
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


class _LinkLost(Exception):
    """The offboard entry stops: the vehicle fell silent (LINK_LOST), or the link was left."""


_LINKED = frozenset({State.STREAMING, State.REQUESTING_MODE, State.ARMING, State.ACTIVE})
_STOPPED = frozenset({State.LINK_LOST, State.DONE, State.FAILED})  # the entry thread stops at these


class MavsdkLink:
    """A flight link through MAVSDK with the same verbs as the pymavlink link."""

    description = "mavsdk"

    def __init__(self, url: str, neutral: Setpoint, setpoint_rate_hz: float = 20.0, arm: bool = False, stream_s: float = 1.2,
                 connect_timeout_s: float = SessionConfig.connect_timeout_s, tlog: TlogWriter | None = None,
                 on_message: Callable[[MavMessage, float], None] | None = None,
                 heartbeat_timeout_s: float = SessionConfig.heartbeat_timeout_s, vehicle_system_id: int | None = None,
                 vehicle_address: str | None = None) -> None:  # fmt: skip
        if "://" not in url:
            raise ValueError(f"MAVSDK connection URLs look like udpin://127.0.0.1:14540, got {url!r}")
        self.url = url
        self._udp = url.startswith(("udpin://", "udpout://"))
        if not self._udp and (vehicle_system_id is not None or vehicle_address is not None):
            raise ValueError("a vehicle system id or address with MAVSDK needs a udpin:// or udpout:// URL")
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self.vehicle_system_id = vehicle_system_id
        self.vehicle_address = vehicle_address
        self.tlog = tlog if self._udp else None
        self.on_message = on_message  # with a tlog only: the vehicle's messages, as parsed from the raw bytes
        # ... parsed on the receiver's thread and handed to ``on_message`` on the caller's, in
        # ``service``: the telemetry they update is read there (a deque a thread appends to while
        # the flight iterates over it raised "deque mutated during iteration" mid-flight)
        self._inbox: collections.deque[tuple[MavMessage, float]] = collections.deque(maxlen=10_000)  # bounded: oldest dropped
        self._raw: _RawUdp | None = None
        self.setpoint: Setpoint = neutral
        self._neutral = neutral
        self.setpoint_rate_hz = setpoint_rate_hz
        self.arm = arm
        self.stream_s = stream_s
        self.connect_timeout_s = connect_timeout_s
        self.vehicle = MavsdkVehicle()
        self.vertical_limits_m_s: tuple[float, float] | None = None  # PX4's, read by the handshake (session.vertical_limits)
        self.state = State.WAIT_HEARTBEAT
        self.reason: str | None = None
        self.setpoints_sent = 0
        self.activated_at_s = math.nan
        self.discovered_after_s = math.nan
        self.events: collections.deque[tuple[float, str]] = collections.deque(maxlen=MAX_EVENTS)
        self._next_s = -math.inf
        self._mavsdk: Mavsdk | None = None
        self._offboard: Offboard | None = None
        self._seen_offboard = False
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()  # state changes: the handshake thread's and the flight loop's
        self._t0 = time.monotonic()
        self._now0 = 0.0
        self._connected = True  # MAVSDK's is_connected (TCP, serial)
        self._link_losses = 0
        self._raw_counts: dict[str, int] = {}  # the raw transport's, kept when it closes
        self.sensor_messages_sent = 0
        self._sensor_dropped = 0

    @property
    def counters(self) -> dict[str, int]:
        """The raw UDP transport's (foreign datagrams and heartbeats, garbage, setpoints held
        back) and ``other_systems``: systems MAVSDK discovered besides the vehicle."""
        out = {"link_losses": self._link_losses, "sensor_messages_dropped": self._sensor_dropped, **self._raw_counts}
        if self._raw is not None:
            out.update(self._raw.counters)
        m = self._mavsdk
        if m is not None:
            with contextlib.suppress(Exception):
                out["other_systems"] = max(0, int(m.system_count()) - 1)
        return out

    def _now(self) -> float:
        return self._now0 + time.monotonic() - self._t0

    def _event(self, text: str) -> None:
        self.events.append((self._now(), text))

    def _set_state(self, state: State) -> None:
        """A step of the offboard entry (handshake thread): not once the link is lost."""
        with self._lock:
            if self.state in _STOPPED:
                raise _LinkLost
            self.state = state

    @property
    def active(self) -> bool:
        return self.state is State.ACTIVE

    def _send(self, setpoint: Setpoint) -> None:
        assert self._offboard is not None
        if self.state in _STOPPED:
            raise _LinkLost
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

        self._t0, self._now0 = time.monotonic(), now_s
        self._run(lambda: self._handshake(now_s))

    def _run(self, step: Callable[[], None]) -> None:
        def run() -> None:
            try:
                step()
            except _LinkLost:
                pass  # LINK_LOST already says why; service() takes it from there
            except Exception as exc:  # reported through state/reason, read by the flight loop
                with self._lock:
                    if self.state not in _STOPPED:
                        self.reason = str(exc)
                        self.state = State.FAILED

        self._thread = threading.Thread(target=run, name="mavsdk-handshake", daemon=True)
        self._thread.start()

    def _handshake(self, now_s: float) -> None:
        """Connect, discover, stream a neutral setpoint, (arm,) start offboard."""
        t0 = time.monotonic()
        m = Mavsdk(Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER))
        self._mavsdk = m
        if self._udp:
            deliver = None if self.on_message is None else lambda msg, t: self._inbox.append((msg, t))
            self._raw = _RawUdp(self.url, self.tlog, deliver, self.heartbeat_timeout_s, self.vehicle_system_id,
                                self.vehicle_address)  # fmt: skip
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

        def on_connected(connected: bool, _ud: object) -> None:
            self._connected = bool(connected)

        system.subscribe_is_connected(on_connected)
        self._system = system
        telemetry.subscribe_armed(on_armed)
        telemetry.subscribe_flight_mode(on_mode)
        telemetry.subscribe_in_air(on_in_air)
        telemetry.subscribe_distance_sensor(on_distance)
        for set_rate, hz in ((telemetry.set_rate_attitude_euler, 100.0), (telemetry.set_rate_position_velocity_ned, 50.0)):
            try:  # the body rates for rotation compensation, the velocity for the cruise (SET_MESSAGE_INTERVAL)
                set_rate(hz)
            except Exception as exc:  # a vehicle that cannot: fly with what it streams, and say so
                self.events.append((now_s + time.monotonic() - t0, f"{set_rate.__name__}({hz:g}) refused: {exc}"))
        self._read_limits(system, now_s + time.monotonic() - t0)
        self._offboard = Offboard(system)
        self._action = Action(system)
        self._enter_offboard()

    def _read_limits(self, system: object, now_s: float) -> None:
        """PX4's vertical velocity limits through MAVSDK's Param plugin (``session.vertical_limits``);
        an autopilot that does not answer is flown without them, and the events say so."""
        if self.vehicle.autopilot is not Autopilot.PX4:
            return
        param = Param(system)
        values: dict[str, float] = {}
        for name in PX4_VERTICAL_LIMITS:
            try:
                values[name] = float(param.get_param_float(name))
            except Exception as exc:  # MAVSDK raises ParamError with the result (timeout, no such param)
                self.events.append((now_s, f"{name} not read: {exc}"))
        self.vertical_limits_m_s = vertical_limits(self.vehicle.autopilot, values)

    def _enter_offboard(self) -> None:
        """STREAMING (the neutral setpoint for ``stream_s``), ARMING if asked, REQUESTING_MODE
        (Offboard.start), ACTIVE: at the start, and again when a lost vehicle is heard again.
        Raises ``_LinkLost`` as soon as the link is lost meanwhile."""
        assert self._offboard is not None
        self._set_state(State.STREAMING)
        # PX4 wants setpoints streaming before OFFBOARD; MAVSDK only re-sends once offboard has
        # started, so stream them here at our rate.
        self._stream(self.stream_s, self._neutral)
        if self.arm and not self.vehicle.armed:
            self._set_state(State.ARMING)
            try:
                self._action.arm()
            except Exception as exc:  # MAVSDK raises ActionError with the result
                raise MavsdkError(f"arming failed: {exc}") from None
        self._set_state(State.REQUESTING_MODE)
        for attempt in range(1, 4):  # a busy autopilot may not count our stream yet: stream on and ask again
            try:
                self._offboard.start()
                break
            except OffboardError as exc:
                self._event(f"Offboard.start attempt {attempt}: {exc}")
                if attempt == 3:
                    raise MavsdkError(f"Offboard.start failed three times: {exc}") from None
                self._stream(0.5, self._neutral)
        with self._lock:
            if self.state in _STOPPED:
                raise _LinkLost
            self.activated_at_s = self._now()
            self._seen_offboard = False
            self.events.append((self.activated_at_s, "offboard started"))
            self.state = State.ACTIVE

    def _stream(self, seconds: float, setpoint: Setpoint) -> None:
        t_stream = time.monotonic()
        while time.monotonic() - t_stream < seconds:
            self._send(setpoint)
            time.sleep(1.0 / self.setpoint_rate_hz)

    def set_setpoint(self, setpoint: Setpoint) -> None:
        self.setpoint = setpoint

    def receive(self, now_s: float) -> None:
        """Nothing to do: MAVSDK's threads (and the raw UDP reader's) take what arrives."""

    def _vehicle_silent(self) -> bool:
        if self._raw is not None:
            return self._raw.silent()
        return not self._connected  # MAVSDK's own heartbeat timeout (3 s)

    def _check_link(self, now_s: float) -> None:
        """LINK_LOST from STREAMING to ACTIVE when the vehicle's heartbeats are overdue; back
        through the offboard entry (in a thread) when they return."""
        if self.state in _LINKED and self._vehicle_silent():
            with self._lock:
                if self.state not in _LINKED:
                    return
                self.reason = f"no autopilot heartbeat for {self.heartbeat_timeout_s:.1f} s"
                self.events.append((now_s, f"link lost: {self.reason} (in {self.state})"))
                self.state = State.LINK_LOST
                self._link_losses += 1
            if self._raw is not None:
                self._raw.hold_setpoints = True
            offboard = self._offboard
            if offboard is not None:  # stops MAVSDK's own re-sending; waits for an ack that cannot come
                threading.Thread(target=lambda: _quietly(offboard.stop), name="mavsdk-offboard-stop", daemon=True).start()
        elif self.state is State.LINK_LOST and not self._vehicle_silent():
            if self._thread is not None and self._thread.is_alive():
                return  # the last entry is still winding down
            self.events.append((now_s, "autopilot heartbeat back"))
            self.reason = None
            if self._raw is not None:
                self._raw.hold_setpoints = False
            with self._lock:
                self.state = State.STREAMING
            self._run(self._enter_offboard)

    def service(self, now_s: float) -> None:
        self._service(now_s)
        inbox, deliver = self._inbox, self.on_message  # after the setpoint went out: it waits for no telemetry
        while inbox and deliver is not None:  # the receiver's messages, on this thread (deque pops are atomic)
            deliver(*inbox.popleft())

    def _service(self, now_s: float) -> None:
        self._check_link(now_s)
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

    def send_sensor(self, msg: MavMessage, now_s: float) -> None:
        """A sensor message (the optical flow) through the raw UDP transport, beside MAVSDK's own
        packets. MAVSDK's own transports (TCP, serial) hand us no way to put a packet on the
        wire, so there the message is dropped and counted (``sensor_messages_dropped``)."""
        raw = self._raw
        if raw is None or raw.system_id is None or not raw.send_message(msg):
            self._sensor_dropped += 1
            return
        self.sensor_messages_sent += 1

    def leave(self, now_s: float, land: bool = False) -> None:
        """Hold (``Offboard.stop``: MAVSDK asks PX4 for Hold, ArduPilot for BRAKE) or with
        ``land`` ``Action.land`` (MAV_CMD_NAV_LAND); no setpoint goes out after it. From
        LINK_LOST the request is tried too, in case the vehicle hears it."""
        if self._raw is not None:
            self._raw.hold_setpoints = True
        if self.state in (State.ACTIVE, State.LINK_LOST) and self._offboard is not None:
            try:
                if land:
                    self._action.land()  # the vehicle leaves offboard, and MAVSDK stops re-sending
                else:
                    self._offboard.stop()  # MAVSDK switches the vehicle to Hold
            except Exception as exc:  # OffboardError / ActionError with the result
                self.events.append((now_s, f"{'Action.land' if land else 'Offboard.stop'}: {exc}"))
        with self._lock:
            self.state = State.DONE if self.state is not State.FAILED else self.state

    def close(self) -> None:
        if self._thread is not None:
            self._thread.join(timeout=self.connect_timeout_s + self.stream_s + 10.0)
        if self._raw is not None:
            self._raw.close()
            self._raw_counts = self._raw.counters
            self._raw = None
        if self._mavsdk is not None:
            self._mavsdk.destroy()
            self._mavsdk = None
