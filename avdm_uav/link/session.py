"""The companion's side of an offboard flight over MAVLink, as a sans-IO state machine.

It is given messages and the time and returns messages to send, so the same logic runs over
UDP in real time (``avdm-uav fly``) and over an in-memory link in the lockstep SITL.

    WAIT_HEARTBEAT -> STREAMING -> REQUESTING_MODE -> ARMING -> ACTIVE -> LEAVING -> DONE
                          ^     \\------------ LINK_LOST <--------------/    \\-> FAILED (with a reason)
                          \\----------- (heartbeats back) --/

- The vehicle: the autopilot (component 1, PX4 or ArduPilot) whose heartbeat came first, or
  the one of ``vehicle_system_id`` when configured. Heartbeats and messages from other system
  ids are ignored and counted (``counters``), and so are acks addressed to another system:
  a second vehicle or a stray GCS neither steers nor ends the session. (Without signing,
  anyone who can send to the companion's port can still pretend to be that system id.)

- WAIT_HEARTBEAT: listen for an autopilot (component 1); PX4 or ArduPilot from HEARTBEAT.
  None by ``connect_timeout_s`` (from time 0 of the session's clock) -> FAILED.
- STREAMING: send the initial (neutral) setpoint at the setpoint rate for ``stream_s``: PX4
  refuses OFFBOARD unless setpoints are already streaming. ArduPilot with the thrust law:
  set GUID_OPTIONS bit 3 so SET_ATTITUDE_TARGET thrust means thrust, not a climb rate.
- REQUESTING_MODE: DO_SET_MODE OFFBOARD (PX4) / GUIDED (ArduPilot), repeated every second
  until the heartbeat shows it; refused for ``mode_timeout_s`` -> FAILED.
- ARMING (only when asked to arm and the vehicle is not armed): ARM_DISARM until armed.
- ACTIVE: the controller's commands go out at the setpoint rate.
- From STREAMING to ACTIVE, PX4's vertical velocity limits ``MPC_Z_VEL_MAX_UP`` and
  ``MPC_Z_VEL_MAX_DN`` are read (PARAM_REQUEST_READ, up to three times a second apart, the
  flight not waiting for them): PX4's position controller clips every velocity setpoint to
  them, so a descent the controller commands beyond ``MPC_Z_VEL_MAX_DN`` is not flown.
  ``vertical_limits_m_s`` gives them once both have come (the pilot flies within them).
- LINK_LOST (from STREAMING to ACTIVE): no heartbeat from the vehicle for
  ``heartbeat_timeout_s``. No setpoint goes out at all (our own HEARTBEAT does), so the
  autopilot's own offboard-loss failsafe can fire; ``reason`` says why, ``active`` is False.
  When the vehicle's heartbeats return: back to STREAMING, the normal entry (the neutral
  setpoint, then the mode request, arming if asked), as after the first heartbeat.
- LEAVING: DO_SET_MODE Hold (PX4) / Loiter (ArduPilot) until the heartbeat shows the vehicle
  out of OFFBOARD / GUIDED; with ``leave(land=True)`` LAND (PX4 AUTO.LAND / ArduPilot LAND)
  until the heartbeat shows LAND.

``send_sensor`` queues a sensor message (the companion as an optical-flow sensor) for the
next tick, in any state once the vehicle is adopted.

``tick`` sends the heartbeat, the queued sensor messages and, from STREAMING to ACTIVE, the setpoint when due, then runs
the state's own step (``_tick_wait_heartbeat`` ... ``_tick_leaving``, each saying what it
sends and when it moves on). A command becomes a setpoint through ``setpoint_for``, which the
MAVSDK backend uses too, and goes on the wire through ``avdm_common.setpoints.to_msg``.
"""

from __future__ import annotations

import collections
import enum
import math
from collections.abc import Callable
from dataclasses import dataclass, field

from avdm_common import mavwire as mw
from avdm_common.mavwire import (
    APM_GUIDED,
    APM_LAND,
    APM_LOITER,
    GUID_OPTIONS_THRUST_BIT,
    PX4_MAIN_AUTO,
    PX4_MAIN_OFFBOARD,
    PX4_SUB_AUTO_LAND,
    PX4_SUB_AUTO_LOITER,
    MavMessage,
    apm_mode_name,
    px4_mode_name,
    px4_mode_parts,
)
from avdm_common.setpoints import AttitudeSetpoint, Setpoint, VelocityNedSetpoint, to_msg
from avdm_uav.control import Command, ControlLaw


def setpoint_for(command: Command) -> Setpoint:
    """The setpoint of a controller command alone, with no cruise: a hover that climbs or sinks.

    The climb-rate law: a velocity of 0 north and 0 east (a real autopilot brakes to a hover)
    and ``-climb_rate_m_s`` down, yaw and yaw rate not controlled. The thrust law: level (the
    identity quaternion) at ``thrust_norm``, body rates not controlled. A flight sends
    ``avdm_uav.guidance.Guidance``'s setpoints, which add the cruise.
    """
    if command.law is ControlLaw.CLIMB_RATE:
        return VelocityNedSetpoint(0.0, 0.0, -command.climb_rate_m_s)
    return AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), command.thrust_norm)


class Autopilot(enum.StrEnum):
    PX4 = "px4"
    ARDUPILOT = "ardupilot"


class State(enum.StrEnum):
    WAIT_HEARTBEAT = "wait-heartbeat"
    STREAMING = "streaming"
    REQUESTING_MODE = "requesting-mode"
    ARMING = "arming"
    ACTIVE = "active"
    LINK_LOST = "link-lost"
    LEAVING = "leaving"
    DONE = "done"
    FAILED = "failed"


@dataclass(frozen=True)
class SessionConfig:
    system_id: int = 255  # the companion's MAVLink ids
    component_id: int = 191  # MAV_COMP_ID_ONBOARD_COMPUTER
    setpoint_rate_hz: float = 20.0
    stream_s: float = 1.2  # setpoints streamed before asking for OFFBOARD / GUIDED
    mode_timeout_s: float = 5.0
    connect_timeout_s: float = 15.0  # for the autopilot's first heartbeat (MAVSDK's discovery too)
    heartbeat_timeout_s: float = 3.0  # no vehicle heartbeat for this long from STREAMING to ACTIVE: LINK_LOST
    vehicle_system_id: int | None = None  # the vehicle's MAVLink system id; None: the first autopilot heard
    # UDP: the vehicle's "host:port"; None: the address of its first heartbeat (``MavConnection``'s ``peer``)
    vehicle_address: str | None = None
    arm: bool = False
    heartbeat_hz: float = 1.0
    # Telemetry the companion flies by, asked for with SET_MESSAGE_INTERVAL when streaming starts:
    # the body rates for rotation compensation, the velocity for the cruise and steadiness, and
    # the position fix for the log's track (an ArduPilot port with its stream rates at 0 sends none).
    streams_hz: tuple[tuple[str, float], ...] = (("ATTITUDE", 100.0), ("LOCAL_POSITION_NED", 50.0), ("GLOBAL_POSITION_INT", 10.0))


def telemetry_bytes_per_s(config: SessionConfig) -> float:
    """The bytes per second the telemetry the companion asks for (``streams_hz``) takes on the
    wire, at most: what a serial line must carry besides everything else the autopilot sends."""
    return sum(mw.frame_bytes(name) * hz for name, hz in config.streams_hz)


MAX_ACKS = 256  # the latest COMMAND_ACKs kept (the session reads the last few)
MAX_TEXTS = 256  # the latest STATUSTEXTs kept
MAX_EVENTS = 1000  # the latest events kept (a flapping link must not grow them without bound)
MAX_PARAMS = 256  # distinct parameter names kept (the session reads GUID_OPTIONS and the vertical limits)
# PX4's vertical velocity limits (m/s, both positive): its position controller clips every
# velocity setpoint, offboard's too, to -MPC_Z_VEL_MAX_UP .. MPC_Z_VEL_MAX_DN (NED, down positive).
PX4_VERTICAL_LIMITS = ("MPC_Z_VEL_MAX_UP", "MPC_Z_VEL_MAX_DN")
LIMIT_ASKS = 3  # PARAM_REQUEST_READs of the vertical limits, a second apart, before going on without them
MAX_SENSOR_QUEUE = 64  # sensor messages waiting for the next tick (a flow message per frame: a few at most)


@dataclass
class VehicleView:
    """What the companion knows of the vehicle from its messages."""

    system_id: int = 0
    component_id: int = 1
    autopilot: Autopilot | None = None
    armed: bool = False
    custom_mode: int = 0
    last_heartbeat_s: float = -math.inf
    first_heartbeat_s: float = math.nan
    in_air: bool | None = None
    agl_m: float = math.nan  # DISTANCE_SENSOR (the simulator's truth; a rangefinder on a real drone)
    # (t, command, result), the latest ones: bounded, as a flood of acks or texts must not grow memory
    acks: collections.deque[tuple[float, int, int]] = field(default_factory=lambda: collections.deque(maxlen=MAX_ACKS))
    params: dict[str, float] = field(default_factory=dict)
    texts: collections.deque[tuple[float, str]] = field(default_factory=lambda: collections.deque(maxlen=MAX_TEXTS))

    @property
    def mode_name(self) -> str:
        """The mode's name from pymavlink's tables (``mavwire.px4_mode_name``, ``apm_mode_name``)."""
        if self.autopilot is Autopilot.PX4:
            return px4_mode_name(self.custom_mode)
        if self.autopilot is Autopilot.ARDUPILOT:
            return apm_mode_name(self.custom_mode)
        return "unknown"


def vertical_limits(autopilot: Autopilot | None, params: dict[str, float]) -> tuple[float, float] | None:
    """The autopilot's own (climb, descent) velocity limits in m/s from the parameters read,
    or None: not PX4, not read yet, or a value that is not a positive finite number.
    ArduPilot's GUIDED velocity is not clipped to a parameter (``AC_PosControl``'s
    ``input_vel_accel_z`` shapes only its acceleration), so none is read there."""
    if autopilot is not Autopilot.PX4:
        return None
    values = [params.get(name, math.nan) for name in PX4_VERTICAL_LIMITS]
    if not all(math.isfinite(x) and x > 0.0 for x in values):
        return None
    return values[0], values[1]


def _next_due(due_s: float, now_s: float, period_s: float) -> float:
    """The next slot on a fixed grid (so the average rate is exact whatever the jitter of the
    calls), restarting from now if more than a period behind."""
    nxt = due_s + period_s
    return nxt if now_s - nxt < period_s else now_s + period_s


_STREAMING = frozenset({State.STREAMING, State.REQUESTING_MODE, State.ARMING, State.ACTIVE})  # setpoints go out
# States whose first step is taken in the tick that enters them: the first mode request goes out
# in the tick that ends the stream, the arming request in the tick that sees the mode, and a
# vehicle gone from the mode by then is noticed at once. STREAMING starts on the next tick.
_STEP_ON_ENTRY = frozenset({State.REQUESTING_MODE, State.ARMING, State.ACTIVE})


class OffboardSession:
    def __init__(self, config: SessionConfig, law: ControlLaw, neutral: Setpoint, peer: str | None = None) -> None:
        self.config = config
        self.peer = peer  # where the autopilot is expected (a connection URL), for the reason of a failure
        self.law = law
        self.vehicle = VehicleView()
        self.state = State.WAIT_HEARTBEAT
        self.reason: str | None = None
        self.setpoint: Setpoint = neutral
        self._neutral = neutral
        self._t_state = 0.0
        self._next_setpoint_s = -math.inf
        self._last_request_s = -math.inf
        self._last_heartbeat_sent_s = -math.inf
        self._want_guid_options = False
        self._streams_asked = 0
        self._streams_asked_s = -math.inf
        self._limits_asked = 0
        self._limits_asked_s = -math.inf
        self.setpoints_sent = 0
        self.activated_at_s = math.nan
        self.events: collections.deque[tuple[float, str]] = collections.deque(maxlen=MAX_EVENTS)
        self._land = False
        self._sensor_out: collections.deque[MavMessage] = collections.deque()
        self.sensor_messages_sent = 0
        self.counters: dict[str, int] = {
            "sensor_messages_dropped": 0,  # sensor messages (optical flow) with no vehicle to send to, or over the queue
            "foreign_heartbeats": 0,  # HEARTBEATs from other system ids than the vehicle's
            "foreign_messages": 0,  # other messages from other system ids
            "acks_for_others": 0,  # the vehicle's COMMAND_ACKs addressed to another system
            "link_losses": 0,  # times the vehicle's heartbeats stopped for heartbeat_timeout_s
        }
        self._steps: dict[State, Callable[[float], list[MavMessage]]] = {
            State.WAIT_HEARTBEAT: self._tick_wait_heartbeat,
            State.STREAMING: self._tick_streaming,
            State.REQUESTING_MODE: self._tick_requesting_mode,
            State.ARMING: self._tick_arming,
            State.ACTIVE: self._tick_active,
            State.LINK_LOST: self._tick_link_lost,
            State.LEAVING: self._tick_leaving,
        }  # DONE and FAILED: nothing to do

    # -- inputs -----------------------------------------------------------------------
    def set_setpoint(self, setpoint: Setpoint) -> None:
        """The companion's latest setpoint (sent from ACTIVE on; the neutral one before)."""
        self.setpoint = setpoint

    def set_command(self, command: Command) -> None:
        """A controller command with no cruise around it (``setpoint_for``): for tests and tools."""
        self.setpoint = setpoint_for(command)

    def send_sensor(self, msg: MavMessage) -> None:
        """A sensor message for the autopilot (the companion's OPTICAL_FLOW_RAD / OPTICAL_FLOW):
        it goes out with the next ``tick`` once a vehicle is adopted, in every state but DONE and
        FAILED (a measurement commands nothing, so it also goes out while streaming has not begun
        or the link is lost); before that, or beyond ``MAX_SENSOR_QUEUE`` waiting, it is dropped
        and counted."""
        if (
            self.vehicle.autopilot is None
            or self.state in (State.DONE, State.FAILED)
            or len(self._sensor_out) >= MAX_SENSOR_QUEUE
        ):
            self.counters["sensor_messages_dropped"] += 1
            return
        self._sensor_out.append(msg)

    def leave(self, now_s: float, land: bool = False) -> None:
        """Hand control back: Hold (PX4) / Loiter (ArduPilot), or with ``land`` LAND (PX4
        AUTO.LAND, ArduPilot LAND). From LINK_LOST too: the request goes out in case the
        vehicle hears it, until ``mode_timeout_s``."""
        if self.state in (State.DONE, State.FAILED, State.LEAVING):
            return
        self._land = land
        if self.vehicle.autopilot is None:
            self._to(State.DONE, now_s)
            return
        self._to(State.LEAVING, now_s)

    def handle(self, msg: MavMessage, now_s: float) -> None:
        t = msg.get_type()
        v = self.vehicle
        src = msg.get_srcSystem()
        wanted = v.system_id or self.config.vehicle_system_id
        if t == "HEARTBEAT":
            if wanted is not None and wanted != 0 and src != wanted:
                self.counters["foreign_heartbeats"] += 1  # another vehicle, a GCS, a spoofer on another id
                return
            if msg.get_srcComponent() != 1 or msg.autopilot not in (mw.MAV_AUTOPILOT_PX4, mw.MAV_AUTOPILOT_ARDUPILOTMEGA):
                return  # not an autopilot: a camera, a gimbal, a GCS before a vehicle was adopted
            v.system_id = src
            v.autopilot = Autopilot.PX4 if msg.autopilot == mw.MAV_AUTOPILOT_PX4 else Autopilot.ARDUPILOT
            v.armed = bool(msg.base_mode & mw.MAV_MODE_FLAG_SAFETY_ARMED)
            v.custom_mode = msg.custom_mode
            v.last_heartbeat_s = now_s
            if math.isnan(v.first_heartbeat_s):
                v.first_heartbeat_s = now_s
            return
        if not v.system_id:
            return  # nothing adopted yet: nobody's acks or telemetry mean anything
        if src != v.system_id:
            self.counters["foreign_messages"] += 1
            return
        if t == "COMMAND_ACK":
            if msg.target_system not in (0, self.config.system_id):
                self.counters["acks_for_others"] += 1  # another GCS's command: not an answer to ours
                return
            v.acks.append((now_s, msg.command, msg.result))
        elif t == "EXTENDED_SYS_STATE":
            v.in_air = msg.landed_state in (
                mw.MAV_LANDED_STATE_IN_AIR,
                mw.MAV_LANDED_STATE_TAKEOFF,
                mw.MAV_LANDED_STATE_LANDING,
            )
        elif t == "DISTANCE_SENSOR":
            v.agl_m = msg.current_distance / 100.0
        elif t == "PARAM_VALUE":
            name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
            name = name.rstrip("\x00")
            if name in v.params or len(v.params) < MAX_PARAMS:
                v.params[name] = float(msg.param_value)
        elif t == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
            v.texts.append((now_s, text.rstrip("\x00")))

    # -- outputs ----------------------------------------------------------------------
    def tick(self, now_s: float) -> list[MavMessage]:
        """What to send at ``now_s``: our heartbeat when due (in every state), the setpoint when
        due (STREAMING to ACTIVE: the neutral one until ACTIVE, then the controller's), then what
        the state's step sends. A step that moves on hands over to the next state's step in the
        same tick for the states in ``_STEP_ON_ENTRY``."""
        out = self._heartbeat_due(now_s)
        if self._sensor_out:
            self.sensor_messages_sent += len(self._sensor_out)
            out.extend(self._sensor_out)
            self._sensor_out.clear()
        self._check_link(now_s)
        state = self.state
        if state in _STREAMING:
            out.extend(self._setpoint_due(now_s))
            out.extend(self._limit_requests(now_s))
        while (step := self._steps.get(state)) is not None:
            out.extend(step(now_s))
            if self.state is state or self.state not in _STEP_ON_ENTRY:
                break
            state = self.state
        return out

    def _check_link(self, now_s: float) -> None:
        """STREAMING to ACTIVE with no heartbeat from the vehicle for ``heartbeat_timeout_s``:
        LINK_LOST before any setpoint of this tick goes out."""
        silent_s = now_s - self.vehicle.last_heartbeat_s
        if self.state in _STREAMING and silent_s > self.config.heartbeat_timeout_s:
            self.reason = f"no autopilot heartbeat for {self.config.heartbeat_timeout_s:.1f} s"
            self.counters["link_losses"] += 1
            self.events.append((now_s, f"link lost: {self.reason} (in {self.state})"))
            self._to(State.LINK_LOST, now_s)

    def _heartbeat_due(self, now_s: float) -> list[MavMessage]:
        """HEARTBEAT at ``heartbeat_hz``, as an onboard controller, so the autopilot sees its companion."""
        if now_s - self._last_heartbeat_sent_s >= 1.0 / self.config.heartbeat_hz:
            self._last_heartbeat_sent_s = now_s
            return [mw.heartbeat(mw.MAV_TYPE_ONBOARD_CONTROLLER, mw.MAV_AUTOPILOT_INVALID, 0, 0, mw.MAV_STATE_ACTIVE)]
        return []

    def _setpoint_due(self, now_s: float) -> list[MavMessage]:
        """The setpoint at ``setpoint_rate_hz`` on a fixed grid: the controller's in ACTIVE, else the neutral one."""
        if now_s >= self._next_setpoint_s - 1e-9:
            v = self.vehicle
            setpoint = self.setpoint if self.state is State.ACTIVE else self._neutral
            self.setpoints_sent += 1
            self._next_setpoint_s = _next_due(self._next_setpoint_s, now_s, 1.0 / self.config.setpoint_rate_hz)
            return [to_msg(setpoint, v.system_id, v.component_id)]
        return []

    def _tick_wait_heartbeat(self, now_s: float) -> list[MavMessage]:
        """Sends nothing. Moves on to STREAMING at the autopilot's first heartbeat (PX4 or
        ArduPilot, which tells whether the thrust law needs ArduPilot's GUID_OPTIONS bit 3);
        fails when none has come ``connect_timeout_s`` after time 0 of the session's clock."""
        c, v = self.config, self.vehicle
        if v.autopilot is not None:
            self._want_guid_options = v.autopilot is Autopilot.ARDUPILOT and self.law is ControlLaw.THRUST
            self._to(State.STREAMING, now_s)
        elif now_s - self._t_state > c.connect_timeout_s:
            where = f" on {self.peer}" if self.peer else ""
            self._fail(now_s, f"no autopilot heartbeat{where} within {c.connect_timeout_s:g} s")
        return []

    def _tick_streaming(self, now_s: float) -> list[MavMessage]:
        """Sends, besides the neutral setpoints, SET_MESSAGE_INTERVAL for the telemetry the
        companion flies by (``streams_hz``; once, then once more after 1 s if not accepted),
        and ArduPilot's GUID_OPTIONS read and set (every 0.5 s) until bit 3 shows, when the
        thrust law needs it, so that SET_ATTITUDE_TARGET thrust means thrust and not a climb
        rate. Then, ``stream_s`` after streaming began, moves on to REQUESTING_MODE: PX4 refuses
        OFFBOARD unless setpoints already stream."""
        out = self._stream_requests(now_s)
        if self._want_guid_options:
            return out + self._guid_options(now_s)
        if now_s - self._t_state >= self.config.stream_s:
            self._to(State.REQUESTING_MODE, now_s)
        return out

    def _stream_requests(self, now_s: float) -> list[MavMessage]:
        if self._streams_asked >= 2 or now_s - self._streams_asked_s < 1.0:
            return []
        accepted = {a[1] for a in self.vehicle.acks if a[2] == mw.MAV_RESULT_ACCEPTED}
        if self._streams_asked and mw.MAV_CMD_SET_MESSAGE_INTERVAL in accepted:
            return []
        self._streams_asked += 1
        self._streams_asked_s = now_s
        return [self._command(mw.MAV_CMD_SET_MESSAGE_INTERVAL, float(mw.message_id(name)), 1e6 / hz)
                for name, hz in self.config.streams_hz]  # fmt: skip

    @property
    def vertical_limits_m_s(self) -> tuple[float, float] | None:
        """The autopilot's (climb, descent) velocity limits, m/s, once read (``vertical_limits``)."""
        return vertical_limits(self.vehicle.autopilot, self.vehicle.params)

    def _limit_requests(self, now_s: float) -> list[MavMessage]:
        """PARAM_REQUEST_READ of PX4's vertical limits not yet read: up to ``LIMIT_ASKS`` times,
        a second apart, from STREAMING on (an autopilot that does not answer is flown without)."""
        v = self.vehicle
        if v.autopilot is not Autopilot.PX4 or self._limits_asked >= LIMIT_ASKS or now_s - self._limits_asked_s < 1.0:
            return []
        missing = [name for name in PX4_VERTICAL_LIMITS if name not in v.params]
        if not missing:
            return []
        self._limits_asked += 1
        self._limits_asked_s = now_s
        if self._limits_asked == LIMIT_ASKS:
            self.events.append((now_s, f"asked for {', '.join(missing)} {LIMIT_ASKS} times: flying without them if no answer"))
        return [mw.param_request_read(v.system_id, v.component_id, name, -1) for name in missing]

    def _tick_requesting_mode(self, now_s: float) -> list[MavMessage]:
        """Sends DO_SET_MODE OFFBOARD (PX4) / GUIDED (ArduPilot) once a second, as an ack may be
        lost and a busy autopilot may refuse. Moves on when the heartbeat shows the mode: to
        ARMING when asked to arm a disarmed vehicle, else to ACTIVE. Fails after
        ``mode_timeout_s`` (with the last acks, which say why)."""
        c, v = self.config, self.vehicle
        if self._in_offboard():
            self._to(State.ARMING if c.arm and not v.armed else State.ACTIVE, now_s)
        elif now_s - self._t_state > c.mode_timeout_s:
            self._fail(now_s, f"the autopilot did not enter {self._offboard_name()} (last acks: {list(v.acks)[-3:]})")
        elif now_s - self._last_request_s >= 1.0:
            self._last_request_s = now_s
            return [self._set_mode(offboard=True)]
        return []

    def _tick_arming(self, now_s: float) -> list[MavMessage]:
        """Sends ARM_DISARM (arm) once a second. Moves on to ACTIVE when the heartbeat shows the
        vehicle armed; fails after ``mode_timeout_s``."""
        if self.vehicle.armed:
            self._to(State.ACTIVE, now_s)
        elif now_s - self._t_state > self.config.mode_timeout_s:
            self._fail(now_s, "the autopilot did not arm")
        elif now_s - self._last_request_s >= 1.0:
            self._last_request_s = now_s
            return [self._command(mw.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)]
        return []

    def _tick_active(self, now_s: float) -> list[MavMessage]:
        """Sends nothing besides the controller's setpoints. Fails as soon as the heartbeat shows
        the vehicle out of OFFBOARD / GUIDED (a failsafe, a pilot): it no longer flies them."""
        if not self._in_offboard():
            v = self.vehicle
            self.events.append((now_s, f"the vehicle left {self._offboard_name()} for {v.mode_name}"))
            self._fail(now_s, f"the vehicle left {self._offboard_name()} (now {v.mode_name})")
        return []

    def _tick_link_lost(self, now_s: float) -> list[MavMessage]:
        """Sends nothing (the heartbeat goes out in every state). When the vehicle's heartbeat is
        back (``handle`` took one within ``heartbeat_timeout_s``): back to STREAMING, the normal
        entry, asking for the telemetry again (the vehicle may have restarted)."""
        v = self.vehicle
        if now_s - v.last_heartbeat_s <= self.config.heartbeat_timeout_s:
            self.events.append((now_s, f"autopilot heartbeat back after {now_s - self._t_state:.1f} s of link lost"))
            self.reason = None
            self._streams_asked = 0
            self._streams_asked_s = -math.inf
            self._limits_asked = 0
            self._limits_asked_s = -math.inf
            self._want_guid_options = v.autopilot is Autopilot.ARDUPILOT and self.law is ControlLaw.THRUST
            self._to(State.STREAMING, now_s)
        return []

    def _tick_leaving(self, now_s: float) -> list[MavMessage]:
        """Sends no setpoints, and DO_SET_MODE Hold (PX4) / Loiter (ArduPilot) every 0.5 s, or
        LAND when asked to land. DONE when the heartbeat shows the vehicle out of OFFBOARD /
        GUIDED (landing: in LAND), or after ``mode_timeout_s`` (handed back as far as the
        companion can)."""
        handed_back = self._in_land() if self._land else not self._in_offboard()
        if handed_back or now_s - self._t_state > self.config.mode_timeout_s:
            self._to(State.DONE, now_s)
        elif now_s - self._last_request_s >= 0.5:
            self._last_request_s = now_s
            return [self._set_mode(offboard=False)]
        return []

    # -- helpers ----------------------------------------------------------------------
    @property
    def active(self) -> bool:
        return self.state is State.ACTIVE

    def _to(self, state: State, now_s: float) -> None:
        self.events.append((now_s, f"{self.state} -> {state}"))
        self.state = state
        self._t_state = now_s
        self._last_request_s = -math.inf
        if state is State.ACTIVE:
            self.activated_at_s = now_s

    def _fail(self, now_s: float, reason: str) -> None:
        self.reason = reason
        self._to(State.FAILED, now_s)

    def _offboard_name(self) -> str:
        return "OFFBOARD" if self.vehicle.autopilot is Autopilot.PX4 else "GUIDED"

    def _in_land(self) -> bool:
        v = self.vehicle
        if v.autopilot is Autopilot.PX4:
            return px4_mode_parts(v.custom_mode) == (PX4_MAIN_AUTO, PX4_SUB_AUTO_LAND)
        return v.custom_mode == APM_LAND

    def _in_offboard(self) -> bool:
        v = self.vehicle
        if v.autopilot is Autopilot.PX4:
            return px4_mode_parts(v.custom_mode)[0] == PX4_MAIN_OFFBOARD
        return v.custom_mode == APM_GUIDED

    def _command(self, command: int, *params: float) -> MavMessage:
        v = self.vehicle
        return mw.command_long(v.system_id, v.component_id, command, *params)

    def _set_mode(self, offboard: bool) -> MavMessage:
        """DO_SET_MODE: OFFBOARD / GUIDED, or to hand back Hold / Loiter (LAND when landing)."""
        base = float(mw.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
        if self.vehicle.autopilot is Autopilot.PX4:
            if offboard:
                return self._command(mw.MAV_CMD_DO_SET_MODE, base, float(PX4_MAIN_OFFBOARD), 0.0)
            sub = PX4_SUB_AUTO_LAND if self._land else PX4_SUB_AUTO_LOITER
            return self._command(mw.MAV_CMD_DO_SET_MODE, base, float(PX4_MAIN_AUTO), float(sub))
        if offboard:
            return self._command(mw.MAV_CMD_DO_SET_MODE, base, float(APM_GUIDED))
        return self._command(mw.MAV_CMD_DO_SET_MODE, base, float(APM_LAND if self._land else APM_LOITER))

    def _guid_options(self, now_s: float) -> list[MavMessage]:
        v = self.vehicle
        current = v.params.get("GUID_OPTIONS")
        if current is not None and int(current) & GUID_OPTIONS_THRUST_BIT:
            self._want_guid_options = False
            self.events.append((now_s, "GUID_OPTIONS bit 3 set: thrust is thrust"))
            return []
        if now_s - self._last_request_s < 0.5:
            return []
        self._last_request_s = now_s
        if current is None:
            return [mw.param_request_read(v.system_id, v.component_id, "GUID_OPTIONS", -1)]
        value = float(int(current) | GUID_OPTIONS_THRUST_BIT)
        return [mw.param_set(v.system_id, v.component_id, "GUID_OPTIONS", value, mw.MAV_PARAM_TYPE_INT32)]
