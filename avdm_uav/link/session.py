"""The companion's side of an offboard flight over MAVLink, as a sans-IO state machine.

It is given messages and the time and returns messages to send, so the same logic runs over
UDP in real time (``avdm-uav fly``) and over an in-memory link in the lockstep SITL.

    WAIT_HEARTBEAT -> STREAMING -> REQUESTING_MODE -> ARMING -> ACTIVE -> LEAVING -> DONE
                                                                   \\-> FAILED (with a reason)

- WAIT_HEARTBEAT: listen for an autopilot (component 1); PX4 or ArduPilot from HEARTBEAT.
  None by ``connect_timeout_s`` (from time 0 of the session's clock) -> FAILED.
- STREAMING: send the initial (neutral) setpoint at the setpoint rate for ``stream_s``: PX4
  refuses OFFBOARD unless setpoints are already streaming. ArduPilot with the thrust law:
  set GUID_OPTIONS bit 3 so SET_ATTITUDE_TARGET thrust means thrust, not a climb rate.
- REQUESTING_MODE: DO_SET_MODE OFFBOARD (PX4) / GUIDED (ArduPilot), repeated every second
  until the heartbeat shows it; refused for ``mode_timeout_s`` -> FAILED.
- ARMING (only when asked to arm and the vehicle is not armed): ARM_DISARM until armed.
- ACTIVE: the controller's commands go out at the setpoint rate.
- LEAVING: DO_SET_MODE Hold (PX4) / Loiter (ArduPilot) until the heartbeat shows it.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Any

from avdm_common.mavwire import (
    APM_GUIDED,
    APM_LOITER,
    GUID_OPTIONS_THRUST_BIT,
    PX4_MAIN_AUTO,
    PX4_MAIN_OFFBOARD,
    PX4_SUB_AUTO_LOITER,
    mav,
    px4_mode_parts,
)
from avdm_uav.control import Command, ControlLaw

# SET_POSITION_TARGET_LOCAL_NED: use vx, vy, vz only (ignore position, acceleration, yaw, yaw rate).
VELOCITY_TYPE_MASK = 0b110111000111  # 3527, as ArduPilot documents; PX4 accepts it too
ATTITUDE_TYPE_MASK = 0b00000111  # SET_ATTITUDE_TARGET: ignore body rates, use attitude + thrust


class Autopilot(enum.StrEnum):
    PX4 = "px4"
    ARDUPILOT = "ardupilot"


class State(enum.StrEnum):
    WAIT_HEARTBEAT = "wait-heartbeat"
    STREAMING = "streaming"
    REQUESTING_MODE = "requesting-mode"
    ARMING = "arming"
    ACTIVE = "active"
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
    arm: bool = False
    heartbeat_hz: float = 1.0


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
    acks: list[tuple[float, int, int]] = field(default_factory=list)  # (t, command, result)
    params: dict[str, float] = field(default_factory=dict)
    texts: list[tuple[float, str]] = field(default_factory=list)

    @property
    def mode_name(self) -> str:
        if self.autopilot is Autopilot.PX4:
            main, sub = px4_mode_parts(self.custom_mode)
            if main == PX4_MAIN_OFFBOARD:
                return "OFFBOARD"
            if main == PX4_MAIN_AUTO and sub == PX4_SUB_AUTO_LOITER:
                return "HOLD"
            return f"PX4({main},{sub})"
        if self.autopilot is Autopilot.ARDUPILOT:
            return {APM_GUIDED: "GUIDED", APM_LOITER: "LOITER"}.get(self.custom_mode, f"APM({self.custom_mode})")
        return "unknown"


def _next_due(due_s: float, now_s: float, period_s: float) -> float:
    """The next slot on a fixed grid (so the average rate is exact whatever the jitter of the
    calls), restarting from now if more than a period behind."""
    nxt = due_s + period_s
    return nxt if now_s - nxt < period_s else now_s + period_s


class OffboardSession:
    def __init__(self, config: SessionConfig, law: ControlLaw, neutral: Command, peer: str | None = None) -> None:
        self.config = config
        self.peer = peer  # where the autopilot is expected (a connection URL), for the reason of a failure
        self.law = law
        self.vehicle = VehicleView()
        self.state = State.WAIT_HEARTBEAT
        self.reason: str | None = None
        self.command = neutral
        self._neutral = neutral
        self._t_state = 0.0
        self._next_setpoint_s = -math.inf
        self._last_request_s = -math.inf
        self._last_heartbeat_sent_s = -math.inf
        self._want_guid_options = False
        self.setpoints_sent = 0
        self.activated_at_s = math.nan
        self.events: list[tuple[float, str]] = []

    # -- inputs -----------------------------------------------------------------------
    def set_command(self, command: Command) -> None:
        """The controller's latest command (sent from ACTIVE on)."""
        self.command = command

    def leave(self, now_s: float) -> None:
        """Hand control back (Hold / Loiter)."""
        if self.state in (State.DONE, State.FAILED, State.LEAVING):
            return
        if self.vehicle.autopilot is None:
            self._to(State.DONE, now_s)
            return
        self._to(State.LEAVING, now_s)

    def handle(self, msg: Any, now_s: float) -> None:
        t = msg.get_type()
        v = self.vehicle
        if t == "HEARTBEAT":
            if msg.get_srcComponent() != 1 or msg.autopilot not in (mav.MAV_AUTOPILOT_PX4, mav.MAV_AUTOPILOT_ARDUPILOTMEGA):
                return
            if v.system_id and msg.get_srcSystem() != v.system_id:
                return  # another vehicle
            v.system_id = msg.get_srcSystem()
            v.autopilot = Autopilot.PX4 if msg.autopilot == mav.MAV_AUTOPILOT_PX4 else Autopilot.ARDUPILOT
            v.armed = bool(msg.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
            v.custom_mode = msg.custom_mode
            v.last_heartbeat_s = now_s
            if math.isnan(v.first_heartbeat_s):
                v.first_heartbeat_s = now_s
            return
        if v.system_id and msg.get_srcSystem() != v.system_id:
            return
        if t == "COMMAND_ACK":
            v.acks.append((now_s, msg.command, msg.result))
        elif t == "EXTENDED_SYS_STATE":
            v.in_air = msg.landed_state in (
                mav.MAV_LANDED_STATE_IN_AIR,
                mav.MAV_LANDED_STATE_TAKEOFF,
                mav.MAV_LANDED_STATE_LANDING,
            )
        elif t == "DISTANCE_SENSOR":
            v.agl_m = msg.current_distance / 100.0
        elif t == "PARAM_VALUE":
            name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
            v.params[name.rstrip("\x00")] = float(msg.param_value)
        elif t == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
            v.texts.append((now_s, text.rstrip("\x00")))

    # -- outputs ----------------------------------------------------------------------
    def tick(self, now_s: float) -> list[Any]:
        out: list[Any] = []
        c = self.config
        if now_s - self._last_heartbeat_sent_s >= 1.0 / c.heartbeat_hz:
            out.append(
                mav.MAVLink_heartbeat_message(
                    mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE, 3
                )
            )
            self._last_heartbeat_sent_s = now_s
        v = self.vehicle
        if self.state is State.WAIT_HEARTBEAT:
            if v.autopilot is not None:
                self._want_guid_options = v.autopilot is Autopilot.ARDUPILOT and self.law is ControlLaw.THRUST
                self._to(State.STREAMING, now_s)
            elif now_s - self._t_state > c.connect_timeout_s:
                where = f" on {self.peer}" if self.peer else ""
                self._fail(now_s, f"no autopilot heartbeat{where} within {c.connect_timeout_s:g} s")
            return out
        if self.state in (State.DONE, State.FAILED):
            return out
        streaming = self.state in (State.STREAMING, State.REQUESTING_MODE, State.ARMING, State.ACTIVE)
        if streaming and now_s >= self._next_setpoint_s - 1e-9:
            out.append(self._setpoint(self.command if self.state is State.ACTIVE else self._neutral))
            self.setpoints_sent += 1
            self._next_setpoint_s = _next_due(self._next_setpoint_s, now_s, 1.0 / c.setpoint_rate_hz)
        if self.state is State.STREAMING:
            if self._want_guid_options:
                out.extend(self._guid_options(now_s))
            elif now_s - self._t_state >= c.stream_s:
                self._to(State.REQUESTING_MODE, now_s)
        if self.state is State.REQUESTING_MODE:
            if self._in_offboard():
                self._to(State.ARMING if c.arm and not v.armed else State.ACTIVE, now_s)
            elif now_s - self._t_state > c.mode_timeout_s:
                self._fail(now_s, f"the autopilot did not enter {self._offboard_name()} (last acks: {v.acks[-3:]})")
            elif now_s - self._last_request_s >= 1.0:
                out.append(self._set_mode(offboard=True))
                self._last_request_s = now_s
        if self.state is State.ARMING:
            if v.armed:
                self._to(State.ACTIVE, now_s)
            elif now_s - self._t_state > c.mode_timeout_s:
                self._fail(now_s, "the autopilot did not arm")
            elif now_s - self._last_request_s >= 1.0:
                out.append(self._command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0))
                self._last_request_s = now_s
        if self.state is State.ACTIVE and not self._in_offboard():
            self.events.append((now_s, f"the vehicle left {self._offboard_name()} for {v.mode_name}"))
            self._fail(now_s, f"the vehicle left {self._offboard_name()} (now {v.mode_name})")
        if self.state is State.LEAVING:
            if not self._in_offboard() or now_s - self._t_state > c.mode_timeout_s:
                self._to(State.DONE, now_s)
            elif now_s - self._last_request_s >= 0.5:
                out.append(self._set_mode(offboard=False))
                self._last_request_s = now_s
        return out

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

    def _in_offboard(self) -> bool:
        v = self.vehicle
        if v.autopilot is Autopilot.PX4:
            return px4_mode_parts(v.custom_mode)[0] == PX4_MAIN_OFFBOARD
        return v.custom_mode == APM_GUIDED

    def _command(self, command: int, p1: float = 0.0, p2: float = 0.0, p3: float = 0.0) -> Any:
        v = self.vehicle
        return mav.MAVLink_command_long_message(v.system_id, v.component_id, command, 0, p1, p2, p3, 0.0, 0.0, 0.0, 0.0)

    def _set_mode(self, offboard: bool) -> Any:
        base = float(mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
        if self.vehicle.autopilot is Autopilot.PX4:
            if offboard:
                return self._command(mav.MAV_CMD_DO_SET_MODE, base, float(PX4_MAIN_OFFBOARD), 0.0)
            return self._command(mav.MAV_CMD_DO_SET_MODE, base, float(PX4_MAIN_AUTO), float(PX4_SUB_AUTO_LOITER))
        return self._command(mav.MAV_CMD_DO_SET_MODE, base, float(APM_GUIDED if offboard else APM_LOITER))

    def _guid_options(self, now_s: float) -> list[Any]:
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
            return [mav.MAVLink_param_request_read_message(v.system_id, v.component_id, b"GUID_OPTIONS", -1)]
        value = float(int(current) | GUID_OPTIONS_THRUST_BIT)
        return [mav.MAVLink_param_set_message(v.system_id, v.component_id, b"GUID_OPTIONS", value, mav.MAV_PARAM_TYPE_INT32)]

    def _setpoint(self, cmd: Command) -> Any:
        v = self.vehicle
        if cmd.law is ControlLaw.CLIMB_RATE:
            vz_down = -cmd.climb_rate_m_s
            return mav.MAVLink_set_position_target_local_ned_message(
                0, v.system_id, v.component_id, mav.MAV_FRAME_LOCAL_NED, VELOCITY_TYPE_MASK,
                0.0, 0.0, 0.0, 0.0, 0.0, vz_down, 0.0, 0.0, 0.0, 0.0, 0.0,
            )  # fmt: skip
        return mav.MAVLink_set_attitude_target_message(
            0, v.system_id, v.component_id, ATTITUDE_TYPE_MASK, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, cmd.thrust_norm
        )
