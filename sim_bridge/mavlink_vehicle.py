"""The simulated vehicle's MAVLink personality (PX4 or ArduPilot Copter), sans-IO.

``VehicleEndpoint`` owns no socket and no clock: ``handle(msg, now_s, state)`` takes one
received message and returns the replies, ``tick(now_s, state)`` returns what is due
(heartbeat, telemetry) and runs the failsafes and the takeoff/landing progress. The same
object serves the real-time UDP server and the in-memory lockstep run. It drives the
vehicle through its ``FlightController`` (PX4's multicopter cascade: hold, climb rate,
velocity, attitude) and gates the rotors: ``actuate`` gives nothing while disarmed.

Semantics chosen where PX4 and ArduPilot differ or the spec is silent:

* Home is the ground under the start point (``initial.x_m``, ``initial.terrain_m``), at
  ``home_amsl_m``; it does not move when arming. Local NED and relative altitudes are from it.
* Refused mode changes answer as the autopilots do: PX4 ``TEMPORARILY_REJECTED`` (its
  Commander for any denied transition, OFFBOARD without a recent setpoint included),
  ArduPilot ``FAILED``. Refused disarm (in the air, not forced) and takeoff answer
  ``DENIED`` for both, as specified (real PX4 says TEMPORARILY_REJECTED, ArduPilot FAILED).
  The SET_MODE message is acked with command 176 (PX4) or 11 (ArduPilot, its own quirk).
* PX4 OFFBOARD is accepted once a usable setpoint (supported mask, finite values) arrived
  within ``COM_OF_LOSS_T`` (1 s by default), as PX4's Commander checks it
  (``HealthAndArmingChecks/checks/offboardCheck.cpp``: the last offboard_control_mode is
  recent): one setpoint and then ``Offboard.start()`` at once, as MAVSDK's examples do, is
  enough; none, or only an older one, is refused. The same signal, lost for longer than
  COM_OF_LOSS_T, is the offboard failsafe (back to Hold). Entering OFFBOARD applies the latest
  setpoint (as PX4 does); entering GUIDED holds the altitude until the first setpoint (as
  ArduPilot does).
* ArduPilot STABILIZE is accepted, as ArduCopter accepts it from a GCS with no RC receiver and
  the RC failsafe off (FS_THR_ENABLE 0, which a companion-only copter needs to arm at all;
  with the failsafe on, the copter would be in RC failsafe and refuse it, "in RC failsafe").
  With no sticks the pilot's throttle is zero: the motors idle (no thrust), level, so an
  armed copter on the ground stays there (and auto-disarms after DISARM_DELAY) and one in the
  air falls. No takeoff in STABILIZE; setpoints are ignored. PX4 refuses its manual modes
  without manual control (TEMPORARILY_REJECTED), as any mode it does not have here.
* Takeoff: ``param7`` is the height above home (PX4 proper reads AMSL). PX4 with NaN (what
  MAVSDK sends) uses ``MIS_TAKEOFF_ALT``; ArduPilot needs a finite height and a mode with a
  user takeoff (GUIDED, LOITER). Climb at MPC_TKO_SPEED 1.5 / 2.5 m/s, then, within
  ``speed / MPC_Z_P`` of the height, a hold of the takeoff height (the position loop brings
  it in); done within 0.1 m (PX4 then switches to Hold). Land descends at
  0.7 / 0.5 m/s.
* Landed (``landed``, EXTENDED_SYS_STATE ``ON_GROUND``) is a land detector, as PX4's and
  ArduPilot's: a disarmed vehicle touching the ground is landed at once, an armed one after
  ``LAND_DETECT_S`` (PX4 LNDMC_TRIG_TIME, ArduPilot LAND_DETECTOR_TRIGGER_SEC: 1 s) of ground
  contact below ``LAND_VZ_M_S``; it is in the air again once it has left the ground.
* On the ground an armed vehicle idles (zero thrust: PX4's takeoff state machine keeps the
  rotors at idle, and integrators reset) until it is told to climb: a takeoff, a velocity
  setpoint with vz < 0 (PX4's offboard ``want_takeoff``: any upward velocity), a climb rate
  > 0, or an attitude setpoint (PX4 skips the takeoff handling without climb-rate control).
  So arming in OFFBOARD (PX4 allows it with setpoints streaming) and sending vz < 0 takes
  off. No spool-up delay (COM_SPOOLUP_TIME) or takeoff ramp (MPC_TKO_RAMP_T) is modelled.
* Auto-disarm when landed, armed: PX4 after COM_DISARM_LAND (2 s) if it has taken off since
  arming, else COM_DISARM_PRFLT (10 s), in any mode (negative: never); ArduPilot at once in
  LAND, else after DISARM_DELAY (10 s; 0: never). The clock starts at the later of landing
  and arming. A landed, disarmed vehicle can be armed again and take off again.
* Setpoints are decoded by ``avdm_common.setpoints.from_msg`` (its docstring lists the frames
  and masks accepted) into typed setpoints with every axis they carry, and every axis is
  flown, as a real PX4 or ArduPilot flies it: a velocity on all three axes (vx = vy = 0 is a
  stop; an axis the type_mask ignores makes PX4 reject the setpoint, see
  ``FlightController.set_velocity``) with its yaw or yaw rate, a body-frame velocity turned by
  the heading; an attitude quaternion with its thrust clamped to 0..1 (PX4, or ArduPilot with
  GUID_OPTIONS bit 3), or, on ArduPilot without the bit, the thrust as a climb rate (0.5 =
  hold) with the position held.
* Telemetry is the state's truth (no sensor noise modelled): ATTITUDE with its angles and
  body rates, HIGHRES_IMU (off until SET_MESSAGE_INTERVAL asks for it; up to one a tick) with
  the specific force and rates, LOCAL_POSITION_NED and GLOBAL_POSITION_INT with east and
  heading; GPS_RAW_INT a 3D fix (12 satellites, HDOP 0.8, VDOP 1.2) at the same latitude,
  longitude and AMSL altitude, the horizontal ground speed and the course over ground
  (UINT16_MAX below 0.1 m/s); VFR_HUD the air speed (against the true wind), ground speed,
  heading, throttle (the rotors' thrust in % of the maximum), AMSL altitude and climb rate;
  ``time_boot_ms`` is the personality's clock, booted at 0.
* The battery (``sim_bridge.battery``: a 4S LiPo by default, drained by the rotors' thrust,
  its voltage sagging with the current) is reported in SYS_STATUS (``voltage_battery`` mV,
  ``current_battery`` cA, ``battery_remaining`` %) and BATTERY_STATUS (the cells' voltages,
  current, mAh and energy drawn, remaining %, time remaining, charge state LOW at 15 %,
  CRITICAL at 7 %: PX4's BAT_LOW_THR and BAT_CRIT_THR). It drains, but nothing acts on it (no
  low-battery failsafe).
* Unsupported and non-finite setpoints, and setpoints outside OFFBOARD/GUIDED, are counted
  in ``setpoints_ignored``; an event is logged when the reason changes, not for every one.
  ``events`` is bounded under a flood (of PARAM_SETs, mode changes ...): the first
  ``MAX_EVENTS / 2`` and the latest ``MAX_EVENTS / 2`` are kept, ``events_dropped`` counts the rest.
* ``MPC_THR_HOVER`` / ``MOT_THST_HOVER`` report the autopilot's hover thrust (a property
  of the simulated motors): setting them is stored and echoed but changes no physics.
  ``MAV_SYS_ID`` / ``SYSID_THISMAV`` likewise take effect only "after a reboot" (never).
* PX4's ``MPC_Z_VEL_MAX_UP`` / ``MPC_Z_VEL_MAX_DN`` are the flight controller's own
  (``MulticopterConfig``): read from it and set through it, so a new descent limit is flown
  from the next step on (the companion reads them to fly within them).
  PARAM_SET of a known id with a bad value (non-finite, out of range, a PX4 type mismatch)
  changes nothing and echoes the current value.
* DO_SET_MODE's SAFETY_ARMED bit does not arm or disarm: use ARM_DISARM. Modes other than
  these are refused: PX4 HOLD, OFFBOARD, TAKEOFF, LAND; ArduPilot LOITER, GUIDED, LAND and
  BRAKE (what MAVSDK's Offboard.stop asks a copter for; it holds, like LOITER).
* Simplified: GUIDED flies velocity setpoints from the ground (real ArduPilot wants a
  takeoff first); no RC input (RC_CHANNELS_OVERRIDE is not obeyed); no battery failsafe.
"""

from __future__ import annotations

import collections
import math
from collections.abc import Callable
from dataclasses import dataclass

from avdm_common import mavwire as mw
from avdm_common.mavwire import GUID_OPTIONS_THRUST_BIT, MavMessage, px4_custom_mode, px4_mode_parts
from avdm_common.setpoints import Setpoint, SetpointRejected, VelocityBodySetpoint, VelocityNedSetpoint, from_msg
from sim_bridge.battery import Battery
from sim_bridge.estimator import Estimator, EstimatorConfig
from sim_bridge.flight_control import FlightController
from sim_bridge.flight_control import Mode as FcMode
from sim_bridge.mavlink_personality import (
    PROFILES,
    STREAMS,
    Act,
    EndpointConfig,
    Mode,
    Personality,
    as_int,
    finite,
    float_bits,
    int_bits,
)
from sim_bridge.rigid_body import Actuators, VehicleState

__all__ = ["STREAMS", "EndpointConfig", "Personality", "VehicleEndpoint"]

EARTH_RADIUS_M = 6378137.0  # the sphere of the JSBSim model: x_m = R * latitude
FORCE_MAGIC = 21196  # ARM_DISARM param2 that forces a disarm in the air
TAKEOFF_ACCEPT_M = 0.1  # a takeoff is done this close to its height
MAX_EVENTS = 1000  # events kept: the first half and the latest half
LAND_DETECT_S = 1.0  # ground contact this long (armed) before the land detector says landed
LAND_VZ_M_S = 0.5  # ... moving vertically slower than this
EPS_S = 1e-9
RANGE_MAX_CM = 65000  # DISTANCE_SENSOR: the truth, clamped to what uint16 centimetres hold
STREAM_IDS = {mw.message_id(name): name for name in STREAMS}
SENSORS = (mw.MAV_SYS_STATUS_SENSOR_3D_GYRO | mw.MAV_SYS_STATUS_SENSOR_3D_ACCEL | mw.MAV_SYS_STATUS_SENSOR_3D_MAG
           | mw.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | mw.MAV_SYS_STATUS_SENSOR_GPS | mw.MAV_SYS_STATUS_PREARM_CHECK
           | mw.MAV_SYS_STATUS_SENSOR_BATTERY)  # fmt: skip
GPS_SATELLITES, GPS_EPH_CM, GPS_EPV_CM = 12, 80, 120  # GPS_RAW_INT: a good 3D fix (HDOP 0.8, VDOP 1.2)
COG_MIN_M_S = 0.1  # below this ground speed the course over ground is unknown (UINT16_MAX)
UINT16_MAX, INT16_MAX = 0xFFFF, 0x7FFF
BATTERY_LOW, BATTERY_CRITICAL = 0.15, 0.07  # PX4 BAT_LOW_THR, BAT_CRIT_THR: BATTERY_STATUS charge_state
CAPABILITIES = (mw.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mw.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | mw.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | mw.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | mw.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT)  # fmt: skip
Replies = list[MavMessage]
DISARMED = Actuators(0.0, (0.0, 0.0, 0.0))
IMU_UPDATED = 0b1101000111111  # HIGHRES_IMU fields_updated: acc, gyro, abs pressure, pressure alt, temperature (no mag)


def _rad(deg: float | None) -> float | None:
    return None if deg is None else math.radians(deg)


def _level(yaw_rad: float) -> tuple[float, float, float, float]:
    """The quaternion of a level attitude at heading ``yaw_rad``."""
    return (math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2))


@dataclass(frozen=True)
class _Cmd:
    command: int
    p: tuple[float, float, float, float, float, float, float]  # param1..param7 (COMMAND_INT: x, y, z as 5..7)
    src: tuple[int, int]


class VehicleEndpoint:
    """The autopilot's MAVLink side: give it messages and the time, send what it returns."""

    def __init__(self, config: EndpointConfig, controller: FlightController, initial: VehicleState,
                 estimator: Estimator | None = None) -> None:  # fmt: skip
        self.config = config
        self.controller = controller
        # what the autopilot believes its state is (its loops fly it, its telemetry reports it); None: the truth
        self.estimator = estimator if estimator is not None else Estimator(EstimatorConfig(), 0)
        self._profile = PROFILES[config.personality]
        prof = self._profile
        self._param_index = {p.name: i for i, p in enumerate(prof.params)}
        self._params: dict[str, float] = {p.name: p.default for p in prof.params}
        self._params[prof.hover_param] = controller.config.mpc_thr_hover
        self._params[prof.sysid_param] = config.system_id
        self._params.update(config.params)
        # the flight controller's parameters in the profile: its values, unless the endpoint's config sets them
        self._controller_params = frozenset(self._params) & frozenset(controller.params) - {prof.hover_param}
        for name in self._controller_params - frozenset(config.params):
            self._params[name] = controller.params[name]
        self._set_controller_params({name: config.params[name] for name in self._controller_params & frozenset(config.params)})
        self._home_x_m = initial.x_m
        self._home_y_m = initial.y_m
        self._home_alt_m = initial.terrain_m
        self.armed = config.start_armed
        if self.armed:
            controller.arm()
        else:
            controller.disarm()
        self._mode = prof.mode(prof.hold)
        self._task = Act.HOLD  # HOLD: no takeoff or landing in progress
        self._takeoff_target_m = math.nan
        self._hold_at()
        self._rates = dict(config.telemetry_hz)
        self._due: dict[str, float] = {}
        self._events_first: list[tuple[float, str]] = []
        self._events_latest: collections.deque[tuple[float, str]] = collections.deque(maxlen=MAX_EVENTS // 2)
        self.events_dropped = 0  # events not kept (see MAX_EVENTS)
        self.setpoints_applied = 0
        self.setpoints_ignored = 0
        self.last_setpoint_s = math.nan  # time of the last usable setpoint (applied or not)
        self.battery = Battery(config.battery, controller.config.mass_kg * controller.config.gravity_m_s2)
        self._latest: Setpoint | None = None  # the last usable setpoint, as decoded
        self._last_applied_s = math.nan
        self._stopped = True  # ArduPilot: GUIDED has no live setpoint (timed out or none yet)
        self._ignore_reason: str | None = None
        self._landed = initial.ground_contact  # the land detector's verdict (see the module docstring)
        self._lifting = not self._landed  # the takeoff gate is open: the rotors fly the controller's output
        self._taken_off = not self._landed  # left the ground since arming (PX4: COM_DISARM_LAND rather than COM_DISARM_PRFLT)
        self._contact_since_s = math.nan  # ground contact, armed, since (for the land detector)
        self._landed_since_s = 0.0 if self._landed else math.nan  # landed (or armed while landed) since
        self._handlers: dict[str, Callable[[MavMessage, float, VehicleState], Replies]] = {
            "COMMAND_LONG": self._on_command, "COMMAND_INT": self._on_command, "SET_MODE": self._on_set_mode,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_setpoint, "SET_ATTITUDE_TARGET": self._on_setpoint,
            "PARAM_REQUEST_LIST": self._on_param_list, "PARAM_REQUEST_READ": self._on_param_read, "PARAM_SET": self._on_param_set,
            "PING": self._on_ping, "TIMESYNC": self._on_timesync,
        }  # fmt: skip
        self._commands: dict[int, Callable[[_Cmd, float, VehicleState], tuple[int, Replies]]] = {
            mw.MAV_CMD_COMPONENT_ARM_DISARM: self._cmd_arm, mw.MAV_CMD_DO_SET_MODE: self._cmd_set_mode,
            mw.MAV_CMD_SET_MESSAGE_INTERVAL: self._cmd_interval, mw.MAV_CMD_REQUEST_MESSAGE: self._cmd_request,
            mw.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: lambda c, t, s: (mw.MAV_RESULT_ACCEPTED, [self._autopilot_version()]),
            mw.MAV_CMD_NAV_TAKEOFF: lambda c, t, s: (self._takeoff(c.p[6], t, s), []),
            mw.MAV_CMD_NAV_LAND: lambda c, t, s: (self._enter(self._profile.mode("LAND"), t, s), []),
        }  # fmt: skip
        self._builders: dict[str, Callable[[int, VehicleState], MavMessage]] = {
            "ATTITUDE": self._attitude, "LOCAL_POSITION_NED": self._local_position, "GLOBAL_POSITION_INT": self._global_position,
            "ALTITUDE": self._altitude, "SYS_STATUS": self._sys_status, "EXTENDED_SYS_STATE": self._extended_sys_state,
            "DISTANCE_SENSOR": self._distance_sensor, "HOME_POSITION": self._home_position,
            "GPS_RAW_INT": self._gps_raw_int, "VFR_HUD": self._vfr_hud, "BATTERY_STATUS": self._battery_status,
        }  # fmt: skip

    # -- public API ---------------------------------------------------------------------

    @property
    def mode_name(self) -> str:
        return self._mode.name

    @property
    def custom_mode(self) -> int:
        return self._mode.custom_mode

    @property
    def events(self) -> list[tuple[float, str]]:
        """(time, text) of what happened, in order: the first and the latest ``MAX_EVENTS / 2``."""
        return [*self._events_first, *self._events_latest]

    @property
    def landed(self) -> bool:
        """The land detector's verdict: on the ground (EXTENDED_SYS_STATE ``ON_GROUND``)."""
        return self._landed

    @property
    def latest_setpoint(self) -> Setpoint | None:
        """The last usable setpoint as decoded, with every axis it carries (applied or not)."""
        return self._latest

    def handle(self, msg: MavMessage, now_s: float, state: VehicleState) -> Replies:
        """Replies to one received message (nothing for messages not for us or not understood)."""
        try:
            handler = self._handlers.get(msg.get_type())
            src = (msg.get_srcSystem(), msg.get_srcComponent())
        except (AttributeError, TypeError):
            return []
        if handler is None or src == (self.config.system_id, self.config.component_id):
            return []
        return handler(msg, now_s, state)

    def tick(self, now_s: float, state: VehicleState) -> Replies:
        """What is due at ``now_s``: the land detector, takeoff/landing progress, auto-disarm,
        failsafes, heartbeat, telemetry."""
        self._land_detector(now_s, state)
        believed = self.estimator.observe(state)  # the estimate: the takeoff's progress and the telemetry
        self._progress(now_s, believed)
        self._auto_disarm(now_s, state)
        self._failsafes(now_s, state)
        out: Replies = []
        if self._is_due("HEARTBEAT", self.config.heartbeat_hz, now_s):
            out.append(self._heartbeat())
        for name in STREAMS:
            if self._is_due(name, self._rates[name], now_s):
                out.append(self._telemetry(name, now_s, believed))
        return out

    def actuate(self, state: VehicleState, dt_s: float) -> Actuators:
        """What the rotors are told over the next ``dt_s``: nothing while disarmed (or in
        ArduPilot's STABILIZE: no RC, throttle 0), else the flight controller's output
        (``SimWorld.step`` calls this at the controller's rate). The battery delivers the
        rotors' thrust now over ``dt_s``."""
        self.battery.draw(state.thrust_n, dt_s)
        state = self.estimator.update(state)  # the loops fly the estimate
        if not self.armed or self._mode.act is Act.MANUAL:
            return DISARMED
        if not self._lifting:
            if not self._wants_takeoff():
                return DISARMED  # landed, armed, not told to climb: the rotors idle
            self._lifting = True
        return self.controller.control(state, dt_s)

    def _wants_takeoff(self) -> bool:
        """PX4's ``want_takeoff``: what the autopilot is flying now asks to leave the ground."""
        fc = self.controller
        if self._task is Act.TAKEOFF or fc.mode is FcMode.ATTITUDE:
            return True
        vel = fc.velocity_setpoint
        if vel is not None:
            return vel[2] < 0.0
        climb = fc.climb_rate_setpoint_m_s
        return climb is not None and climb > 0.0

    # -- modes, takeoff, landing, failsafes ----------------------------------------------

    def _event(self, now_s: float, text: str) -> None:
        if len(self._events_first) < MAX_EVENTS // 2:
            self._events_first.append((now_s, text))
            return
        if len(self._events_latest) == self._events_latest.maxlen:
            self.events_dropped += 1
        self._events_latest.append((now_s, text))

    def _hold_at(self, altitude_m: float | None = None) -> None:
        """Hold (PX4) / Loiter (ArduPilot): brake, then hold the position and the altitude where
        it stopped (``altitude_m``: that altitude instead, the end of a takeoff)."""
        self.controller.set_climb_rate(0.0)  # a hold entered anew latches again
        self.controller.hold(altitude_m)

    def _find_mode(self, custom_mode: int) -> Mode | None:
        if self._profile.px4:
            custom_mode = px4_custom_mode(*px4_mode_parts(custom_mode))  # ignore the reserved low 16 bits
        return self._profile.mode_by_number(custom_mode)

    def _request_mode(self, mode: Mode | None, now_s: float, state: VehicleState) -> int:
        if mode is None:
            return self._profile.mode_rejected
        if mode.act is Act.TAKEOFF:
            return self._takeoff(math.nan, now_s, state)
        if mode is self._mode:
            return mw.MAV_RESULT_ACCEPTED
        if mode.act is Act.EXTERNAL and self._profile.px4 and not self._offboard_signal(now_s):
            self._event(now_s, f"offboard rejected: no setpoint within COM_OF_LOSS_T ({self._params['COM_OF_LOSS_T']:g} s)")
            return self._profile.mode_rejected
        return self._enter(mode, now_s, state)

    def _offboard_signal(self, now_s: float) -> bool:
        """PX4's offboard signal: a usable setpoint arrived within COM_OF_LOSS_T (never: NaN, False)."""
        return now_s - self.last_setpoint_s <= self._params["COM_OF_LOSS_T"]

    def _enter(self, mode: Mode, now_s: float, state: VehicleState, behave: bool = True) -> int:
        if mode is not self._mode:
            self._event(now_s, f"mode {self._mode.name} -> {mode.name}")
        self._mode = mode
        self._task = mode.act if mode.act in (Act.TAKEOFF, Act.LAND) else Act.HOLD
        if behave:
            self._behave(state)
        if mode.act is Act.MANUAL and self.armed and not self._landed:
            self._event(now_s, f"{mode.name} with no RC: throttle 0, the motors idle")
        return mw.MAV_RESULT_ACCEPTED

    def _behave(self, state: VehicleState) -> None:
        """Set the autopilot to what the mode does now (on entering it, or on arming)."""
        act = self._mode.act
        if act is Act.MANUAL:
            self._stopped = True
            self._hold_at()  # what the controller would fly on leaving it; the rotors idle meanwhile (actuate)
        elif act is Act.LAND:
            self.controller.set_climb_rate(-self._profile.land_m_s)
        elif act is Act.EXTERNAL and self._profile.px4 and self._latest is not None:
            self._apply(self._latest, state)
        elif act is not Act.TAKEOFF:
            self._stopped = True
            self._hold_at()

    def _takeoff(self, height_m: float, now_s: float, state: VehicleState) -> int:
        if self._profile.px4 and math.isnan(height_m):
            height_m = self._params["MIS_TAKEOFF_ALT"]
        why = next((text for bad, text in (
            (not self.armed, "disarmed"),
            (not state.ground_contact, "not on the ground"),
            (not self._mode.user_takeoff, f"no takeoff in {self._mode.name}"),
            (not (finite(height_m) and height_m > 0), f"height {height_m!r} m"),
        ) if bad), None)  # fmt: skip
        if why is not None:
            self._event(now_s, f"takeoff denied: {why}")
            return mw.MAV_RESULT_DENIED
        if self._profile.px4:
            self._enter(self._profile.mode("TAKEOFF"), now_s, state)  # ArduPilot takes off within GUIDED/LOITER
        self._task = Act.TAKEOFF
        self._takeoff_target_m = self._home_alt_m + height_m
        self.controller.set_climb_rate(self._profile.takeoff_m_s)
        self._event(now_s, f"takeoff to {height_m:g} m")
        return mw.MAV_RESULT_ACCEPTED

    def _progress(self, now_s: float, state: VehicleState) -> None:
        if self._task is Act.TAKEOFF:
            remaining_m = self._takeoff_target_m - state.altitude_m
            capture_m = self._profile.takeoff_m_s / self.controller.config.mpc_z_p
            if remaining_m <= TAKEOFF_ACCEPT_M:
                self._task = Act.HOLD
                self._stopped = True
                self._event(now_s, "takeoff complete")
                if self._mode.act is Act.TAKEOFF:
                    self._enter(self._profile.mode(self._profile.hold), now_s, state, behave=False)
            if remaining_m <= capture_m and self.controller.mode is not FcMode.HOLD:
                self._hold_at(self._takeoff_target_m)  # the position loop brings it in, at <= the takeoff speed

    def _land_detector(self, now_s: float, state: VehicleState) -> None:
        if self._landed:
            if not state.ground_contact and self.armed and self._lifting:
                self._landed = False
                self._taken_off = True
                self._contact_since_s = math.nan
                self._event(now_s, "airborne")
            return
        if not state.ground_contact or abs(state.vz_up_m_s) > LAND_VZ_M_S:
            self._contact_since_s = math.nan
            return
        if math.isnan(self._contact_since_s):
            self._contact_since_s = now_s
        if not self.armed or now_s - self._contact_since_s + EPS_S >= LAND_DETECT_S:
            self._landed = True
            self._lifting = False
            self._landed_since_s = now_s
            self._event(now_s, "landed")

    def _auto_disarm(self, now_s: float, state: VehicleState) -> None:
        if not (self.armed and self._landed) or self._task is Act.TAKEOFF:
            return
        if self._profile.px4:
            name = "COM_DISARM_LAND" if self._taken_off else "COM_DISARM_PRFLT"
            after_s = self._params[name]
            if after_s < 0:
                return
        elif self._mode.act is Act.LAND:
            name, after_s = "LAND", 0.0
        else:
            name, after_s = "DISARM_DELAY", self._params["DISARM_DELAY"]
            if after_s <= 0:
                return
        if now_s - self._landed_since_s + EPS_S >= after_s:
            self.armed = False
            self.controller.disarm()
            self._event(now_s, f"landed: disarmed ({name} {after_s:g} s)")

    def _failsafes(self, now_s: float, state: VehicleState) -> None:
        if self._mode.act is not Act.EXTERNAL or self._task is not Act.HOLD:
            return
        if self._profile.px4:
            if not self._offboard_signal(now_s):
                self._event(now_s, "offboard-loss")
                self._enter(self._profile.mode(self._profile.hold), now_s, state)
        elif not self._stopped and now_s - self._last_applied_s > self._params["GUID_TIMEOUT"]:
            self._stopped = True
            self._hold_at()  # ArduPilot's GUIDED stops and holds where it is
            self._event(now_s, "guided-timeout: stopped")

    # -- commands ------------------------------------------------------------------------

    def _for_us(self, target_system: int, target_component: int | None = None) -> bool:
        c = self.config
        return target_system in (0, c.system_id) and (target_component is None or target_component in (0, c.component_id))

    def _on_command(self, msg: MavMessage, now_s: float, state: VehicleState) -> Replies:
        if not self._for_us(msg.target_system, msg.target_component):
            return []
        if msg.get_type() == "COMMAND_INT":
            p = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        else:
            p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        cmd = _Cmd(msg.command, p, (msg.get_srcSystem(), msg.get_srcComponent()))
        run = self._commands.get(cmd.command)
        result, extra = run(cmd, now_s, state) if run is not None else (mw.MAV_RESULT_UNSUPPORTED, [])
        return [mw.command_ack(cmd.command, result, *cmd.src), *extra]

    def _cmd_arm(self, cmd: _Cmd, now_s: float, state: VehicleState) -> tuple[int, Replies]:
        action = as_int(cmd.p[0])
        if action == 1:
            if not self.armed:
                self.armed = True
                self.controller.arm()
                self._taken_off = not self._landed
                self._lifting = not self._landed
                self._landed_since_s = now_s  # the auto-disarm's clock starts again
                self._event(now_s, "armed")
                self._behave(state)
            return mw.MAV_RESULT_ACCEPTED, []
        if action != 0:
            return mw.MAV_RESULT_DENIED, []
        if self.armed:
            if not state.ground_contact and as_int(cmd.p[1]) != FORCE_MAGIC:
                self._event(now_s, "disarm denied: in the air")
                return mw.MAV_RESULT_DENIED, []
            self.armed = False
            self.controller.disarm()
            self._event(now_s, "disarmed")
            if self._task is Act.TAKEOFF:
                self._task = Act.HOLD
                if self._mode.act is Act.TAKEOFF:
                    self._enter(self._profile.mode(self._profile.hold), now_s, state)
        return mw.MAV_RESULT_ACCEPTED, []

    def _cmd_set_mode(self, cmd: _Cmd, now_s: float, state: VehicleState) -> tuple[int, Replies]:
        base, main, sub = as_int(cmd.p[0]), as_int(cmd.p[1]), as_int(cmd.p[2])
        if base is None or not base & mw.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED or main is None or not 0 <= main <= 255:
            return mw.MAV_RESULT_DENIED, []
        if self._profile.px4:
            custom = px4_custom_mode(main, sub if sub is not None and 0 <= sub <= 255 else 0)
        else:
            custom = main
        return self._request_mode(self._find_mode(custom), now_s, state), []

    def _on_set_mode(self, msg: MavMessage, now_s: float, state: VehicleState) -> Replies:
        if not self._for_us(msg.target_system):
            return []
        if not msg.base_mode & mw.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            result = mw.MAV_RESULT_DENIED
        else:
            result = self._request_mode(self._find_mode(msg.custom_mode), now_s, state)
        return [mw.command_ack(self._profile.set_mode_ack, result, msg.get_srcSystem(), msg.get_srcComponent())]

    def _cmd_interval(self, cmd: _Cmd, now_s: float, state: VehicleState) -> tuple[int, Replies]:
        msg_id, interval_us = as_int(cmd.p[0]), cmd.p[1]
        name = STREAM_IDS.get(msg_id) if msg_id is not None else None
        if name is None:
            return mw.MAV_RESULT_FAILED, []  # PX4 and ArduPilot: not a stream they have
        if not finite(interval_us):
            return mw.MAV_RESULT_DENIED, []
        if interval_us < 0:
            rate_hz = 0.0
        elif interval_us == 0:
            rate_hz = self.config.telemetry_hz[name]
        else:
            rate_hz = 1e6 / interval_us
        self._rates[name] = rate_hz
        if rate_hz > 0:
            self._due[name] = now_s + 1.0 / rate_hz
        self._event(now_s, f"{name} at {rate_hz:g} Hz")
        return mw.MAV_RESULT_ACCEPTED, []

    def _cmd_request(self, cmd: _Cmd, now_s: float, state: VehicleState) -> tuple[int, Replies]:
        msg_id = as_int(cmd.p[0])
        if msg_id == mw.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return mw.MAV_RESULT_ACCEPTED, [self._autopilot_version()]
        if msg_id == mw.MAVLINK_MSG_ID_HEARTBEAT:
            return mw.MAV_RESULT_ACCEPTED, [self._heartbeat()]
        if msg_id in STREAM_IDS:
            return mw.MAV_RESULT_ACCEPTED, [self._telemetry(STREAM_IDS[msg_id], now_s, state)]
        return mw.MAV_RESULT_DENIED, []

    # -- setpoints -----------------------------------------------------------------------

    def _on_setpoint(self, msg: MavMessage, now_s: float, state: VehicleState) -> Replies:
        """SET_POSITION_TARGET_LOCAL_NED or SET_ATTITUDE_TARGET, decoded by ``avdm_common.setpoints``:
        what it does not accept (frame, type_mask, non-finite vz or thrust) is ignored with its reason."""
        if not self._for_us(msg.target_system, msg.target_component):
            return []
        sp = from_msg(msg)
        if isinstance(sp, SetpointRejected):
            return self._reject(now_s, sp.text)
        return self._setpoint(sp, now_s, state)

    def _reject(self, now_s: float, reason: str) -> Replies:
        self.setpoints_ignored += 1
        if reason != self._ignore_reason:
            self._event(now_s, f"setpoint ignored: {reason}")
            self._ignore_reason = reason
        return []

    def _setpoint(self, sp: Setpoint, now_s: float, state: VehicleState) -> Replies:
        self.last_setpoint_s = now_s
        self._latest = sp
        if self._task is Act.TAKEOFF:
            return self._reject(now_s, "taking off")
        if self._mode.act is not Act.EXTERNAL:
            return self._reject(now_s, f"mode {self._mode.name}, not {self._profile.external.name}")
        self._apply(sp, state)
        self.setpoints_applied += 1
        self._last_applied_s = now_s
        self._stopped = False
        self._ignore_reason = None
        return []

    def _apply(self, sp: Setpoint, state: VehicleState) -> None:
        """Fly a setpoint as the autopilot would: every axis of a velocity the type_mask does not
        ignore (an ignored one is None: PX4 rejects the setpoint, see ``FlightController``),
        with its yaw or yaw rate; a body-frame velocity turned into NED by the heading now; an
        attitude with its thrust clamped to 0..1, which ArduPilot without GUID_OPTIONS bit 3
        takes as a climb rate (0.5 hold, 1 the maximum climb, 0 the maximum descent; the
        attitude is then not flown: the position is held)."""
        fc = self.controller
        if isinstance(sp, VelocityNedSetpoint):
            fc.set_velocity(sp.north_m_s, sp.east_m_s, sp.down_m_s, _rad(sp.yaw_deg), _rad(sp.yaw_rate_deg_s))
            return
        if isinstance(sp, VelocityBodySetpoint):
            c, s = math.cos(state.yaw_rad), math.sin(state.yaw_rad)
            f, r = sp.forward_m_s, sp.right_m_s
            n = None if f is None or r is None else c * f - s * r
            e = None if f is None or r is None else s * f + c * r
            yaw = None if sp.yaw_deg is None else state.yaw_rad + math.radians(sp.yaw_deg)  # BODY_NED: relative to the heading
            fc.set_velocity(n, e, sp.down_m_s, yaw, _rad(sp.yaw_rate_deg_s))
            return
        thrust = min(1.0, max(0.0, sp.thrust_norm))
        if self._profile.px4 or int(self._params["GUID_OPTIONS"]) & GUID_OPTIONS_THRUST_BIT:
            q = sp.q_wxyz if sp.q_wxyz is not None else _level(state.yaw_rad)  # no attitude given: level, heading kept
            rates = None if sp.body_rates_rad_s is None else tuple(0.0 if r is None else r for r in sp.body_rates_rad_s)
            fc.set_attitude(q, thrust, rates)
            return
        cfg = fc.config
        fc.set_climb_rate((thrust - 0.5) * 2.0 * (cfg.mpc_z_vel_max_up_m_s if thrust >= 0.5 else cfg.mpc_z_vel_max_dn_m_s))

    # -- params, ping, timesync ----------------------------------------------------------

    def _param_msg(self, index: int) -> MavMessage:
        spec = self._profile.params[index]
        value = self.controller.params[spec.name] if spec.name in self._controller_params else self._params[spec.name]
        wire = float_bits(int(value)) if spec.integer and self._profile.bytewise_params else float(value)
        return mw.param_value(spec.name, wire, spec.param_type, len(self._profile.params), index)

    def _on_param_list(self, msg: MavMessage, now_s: float, state: VehicleState) -> Replies:
        if not self._for_us(msg.target_system, msg.target_component):
            return []
        return [self._param_msg(i) for i in range(len(self._profile.params))]

    def _on_param_read(self, msg: MavMessage, now_s: float, state: VehicleState) -> Replies:
        if not self._for_us(msg.target_system, msg.target_component):
            return []
        index = msg.param_index if 0 <= msg.param_index < len(self._profile.params) else self._param_index.get(msg.param_id)
        return [] if index is None else [self._param_msg(index)]

    def _on_param_set(self, msg: MavMessage, now_s: float, state: VehicleState) -> Replies:
        index = self._param_index.get(msg.param_id)
        if not self._for_us(msg.target_system, msg.target_component) or index is None:
            return []
        spec = self._profile.params[index]
        value: float | int | None = msg.param_value
        if spec.integer and self._profile.bytewise_params:
            value = int_bits(msg.param_value) if msg.param_type == spec.param_type else None
        elif spec.integer:
            value = as_int(msg.param_value)
        if value is not None and spec.accepts(value):
            self._params[spec.name] = value
            if spec.name in self._controller_params:
                self._set_controller_params({spec.name: float(value)})
            self._event(now_s, f"param {spec.name} = {value:g}")
        else:
            self._event(now_s, f"param {spec.name} rejected: {msg.param_value!r} (type {msg.param_type})")
        return [self._param_msg(index)]

    def _set_controller_params(self, values: dict[str, float]) -> None:
        """Parameters that are the flight controller's (``MulticopterConfig``) take effect there."""
        if values:
            fc = self.controller
            fc.set_config(fc.config.with_params(values))

    def _on_ping(self, msg: MavMessage, now_s: float, state: VehicleState) -> Replies:
        if msg.target_system != 0 or msg.target_component != 0:
            return []  # a reply to someone's ping, not a request
        return [mw.ping(msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent())]

    def _on_timesync(self, msg: MavMessage, now_s: float, state: VehicleState) -> Replies:
        if msg.tc1 != 0:
            return []
        return [mw.timesync(max(1, round(now_s * 1e9)), msg.ts1)]

    # -- outgoing messages ---------------------------------------------------------------

    def _boot_ms(self, now_s: float) -> int:
        """The personality's clock is its time since boot: ``time_boot_ms`` (wrapping at 2^32 ms)."""
        return max(0, round(now_s * 1000)) & 0xFFFFFFFF

    def _is_due(self, name: str, rate_hz: float, now_s: float) -> bool:
        if rate_hz <= 0:
            return False
        due = self._due.get(name, now_s)
        if now_s + EPS_S < due:
            return False
        due += 1.0 / rate_hz
        self._due[name] = due if due > now_s else now_s + 1.0 / rate_hz  # a late caller gets no burst
        return True

    def _heartbeat(self) -> MavMessage:
        armed = mw.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0
        base = mw.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | self._mode.base_flags | armed
        status = mw.MAV_STATE_ACTIVE if self.armed else mw.MAV_STATE_STANDBY
        return mw.heartbeat(mw.MAV_TYPE_QUADROTOR, self._profile.autopilot, base, self._mode.custom_mode, status)

    def _autopilot_version(self) -> MavMessage:
        p = self._profile
        uid = (0x41564D44 << 32) | (p.autopilot << 8) | self.config.system_id  # "AVMD", autopilot, system id
        return mw.autopilot_version(CAPABILITIES | p.param_capability, p.version, uid)

    def _landed_state(self, state: VehicleState) -> int:
        if self._task is Act.TAKEOFF:
            return mw.MAV_LANDED_STATE_TAKEOFF
        if self._landed:
            return mw.MAV_LANDED_STATE_ON_GROUND
        return mw.MAV_LANDED_STATE_LANDING if self._task is Act.LAND else mw.MAV_LANDED_STATE_IN_AIR

    def _telemetry(self, name: str, now_s: float, state: VehicleState) -> MavMessage:
        if name == "HIGHRES_IMU":
            return self._highres_imu(now_s, state)
        return self._builders[name](self._boot_ms(now_s), state)

    def _heights(self, s: VehicleState) -> tuple[float, float, float]:
        """(north of home, height above home, AMSL) in metres."""
        rel_m = s.altitude_m - self._home_alt_m
        return s.x_m - self._home_x_m, rel_m, self.config.home_amsl_m + rel_m

    def _attitude(self, ms: int, s: VehicleState) -> MavMessage:
        return mw.attitude(ms, s.roll_rad, s.pitch_rad, s.yaw_rad, s.p_rad_s, s.q_rad_s, s.r_rad_s)

    def _highres_imu(self, now_s: float, s: VehicleState) -> MavMessage:
        """The IMU (the truth: no noise or bias modelled), stamped in microseconds since boot."""
        _, _, amsl_m = self._heights(s)
        pressure_hpa = 1013.25 * (1.0 - 2.25577e-5 * amsl_m) ** 5.25588  # the standard atmosphere at that height
        return mw.highres_imu(max(0, round(now_s * 1e6)), s.accel_body_m_s2, (s.p_rad_s, s.q_rad_s, s.r_rad_s),
                              pressure_hpa, amsl_m, 20.0, IMU_UPDATED)  # fmt: skip

    def _local_position(self, ms: int, s: VehicleState) -> MavMessage:
        north_m, rel_m, _ = self._heights(s)
        east_m = s.y_m - self._home_y_m
        return mw.local_position_ned(ms, north_m, east_m, -rel_m, s.vx_m_s, s.vy_m_s, -s.vz_up_m_s)

    def _lat_lon_e7(self, s: VehicleState) -> tuple[int, int]:
        """Latitude and longitude (degE7) of the state, on the sphere around home."""
        c = self.config
        north_m, east_m = s.x_m - self._home_x_m, s.y_m - self._home_y_m
        lat_e7 = round((c.home_lat_deg + math.degrees(north_m / EARTH_RADIUS_M)) * 1e7)
        lon_e7 = round((c.home_lon_deg + math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(c.home_lat_deg))))) * 1e7)
        return lat_e7, lon_e7

    def _global_position(self, ms: int, s: VehicleState) -> MavMessage:
        _, rel_m, amsl_m = self._heights(s)
        lat_e7, lon_e7 = self._lat_lon_e7(s)
        vx_cm_s, vy_cm_s, vz_cm_s = (max(-32768, min(32767, round(v * 100.0))) for v in (s.vx_m_s, s.vy_m_s, -s.vz_up_m_s))
        hdg_cdeg = round(math.degrees(s.yaw_rad) % 360.0 * 100.0) % 36000
        return mw.global_position_int(
            ms, lat_e7, lon_e7, round(amsl_m * 1000.0), round(rel_m * 1000.0), vx_cm_s, vy_cm_s, vz_cm_s, hdg_cdeg
        )

    def _altitude(self, ms: int, s: VehicleState) -> MavMessage:
        _, rel_m, amsl_m = self._heights(s)
        terrain_amsl_m = self.config.home_amsl_m + s.terrain_m - self._home_alt_m
        return mw.altitude(ms * 1000, amsl_m, amsl_m, rel_m, rel_m, terrain_amsl_m, s.agl_m)

    def _gps_raw_int(self, ms: int, s: VehicleState) -> MavMessage:
        """A 3D fix at the GLOBAL_POSITION_INT position; ground speed and course from the velocity."""
        _, _, amsl_m = self._heights(s)
        lat_e7, lon_e7 = self._lat_lon_e7(s)
        speed_m_s = math.hypot(s.vx_m_s, s.vy_m_s)
        cog_cdeg = (
            round(math.degrees(math.atan2(s.vy_m_s, s.vx_m_s)) % 360.0 * 100.0) % 36000
            if speed_m_s >= COG_MIN_M_S
            else UINT16_MAX
        )
        vel_cm_s = min(UINT16_MAX - 1, round(speed_m_s * 100.0))
        return mw.gps_raw_int(ms * 1000, mw.GPS_FIX_TYPE_3D_FIX, lat_e7, lon_e7, round(amsl_m * 1000.0), GPS_EPH_CM, GPS_EPV_CM,
                              vel_cm_s, cog_cdeg, GPS_SATELLITES)  # fmt: skip

    def _vfr_hud(self, ms: int, s: VehicleState) -> MavMessage:
        _, _, amsl_m = self._heights(s)
        wn, we, wd = s.wind_ned_m_s
        airspeed_m_s = math.sqrt((s.vx_m_s - wn) ** 2 + (s.vy_m_s - we) ** 2 + (-s.vz_up_m_s - wd) ** 2)
        heading_deg = round(math.degrees(s.yaw_rad) % 360.0) % 360
        throttle_pct = max(0, min(100, round(100.0 * s.thrust_n / self.controller.config.max_thrust_n)))
        return mw.vfr_hud(airspeed_m_s, math.hypot(s.vx_m_s, s.vy_m_s), heading_deg, throttle_pct, amsl_m, s.vz_up_m_s)

    def _battery_fields(self) -> tuple[int, int, int]:
        """(voltage mV, current cA, remaining %) as SYS_STATUS and BATTERY_STATUS carry them."""
        b = self.battery
        return (
            min(UINT16_MAX - 1, round(b.voltage_v * 1000.0)),
            min(INT16_MAX, round(b.current_a * 100.0)),
            round(b.remaining * 100.0),
        )

    def _sys_status(self, ms: int, s: VehicleState) -> MavMessage:
        mv, ca, pct = self._battery_fields()
        return mw.sys_status(SENSORS, SENSORS, SENSORS, 100, mv, ca, pct)

    def _battery_status(self, ms: int, s: VehicleState) -> MavMessage:
        b = self.battery
        _, ca, pct = self._battery_fields()
        cell_mv = min(UINT16_MAX - 1, round(b.cell_voltage_v * 1000.0))
        cells = [cell_mv] * b.config.cells + [UINT16_MAX] * (10 - b.config.cells)  # 10 slots; more cells: the rest in none
        cells = cells[:10]
        left_s = b.time_remaining_s
        time_remaining_s = min(2**31 - 1, round(left_s)) if math.isfinite(left_s) else 0  # 0: unknown
        remaining = b.remaining
        charge = (mw.MAV_BATTERY_CHARGE_STATE_CRITICAL if remaining <= BATTERY_CRITICAL
                  else mw.MAV_BATTERY_CHARGE_STATE_LOW if remaining <= BATTERY_LOW else mw.MAV_BATTERY_CHARGE_STATE_OK)  # fmt: skip
        return mw.battery_status(0, mw.MAV_BATTERY_FUNCTION_ALL, mw.MAV_BATTERY_TYPE_LIPO, INT16_MAX, cells, ca,
                                 round(b.drawn_mah), round(b.energy_j / 100.0), pct, time_remaining_s, charge)  # fmt: skip

    def _extended_sys_state(self, ms: int, s: VehicleState) -> MavMessage:
        return mw.extended_sys_state(mw.MAV_VTOL_STATE_UNDEFINED, self._landed_state(s))

    def _distance_sensor(self, ms: int, s: VehicleState) -> MavMessage:
        agl_cm = max(0, min(RANGE_MAX_CM, round(s.agl_m * 100.0)))  # the truth: for logs and baselines
        laser, down = mw.MAV_DISTANCE_SENSOR_LASER, mw.MAV_SENSOR_ROTATION_PITCH_270
        return mw.distance_sensor(ms, 0, RANGE_MAX_CM, agl_cm, laser, 0, down, 0, signal_quality=100)

    def _home_position(self, ms: int, s: VehicleState) -> MavMessage:
        c = self.config
        lat_e7, lon_e7, alt_mm = round(c.home_lat_deg * 1e7), round(c.home_lon_deg * 1e7), round(c.home_amsl_m * 1000.0)
        return mw.home_position(lat_e7, lon_e7, alt_mm, 0.0, 0.0, 0.0, (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, ms * 1000)
