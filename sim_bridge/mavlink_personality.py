"""What differs between the simulated PX4 and ArduPilot Copter: modes, params, speeds, answers.

Data, not behaviour: ``PROFILES`` maps each ``Personality`` to its flight modes (custom_mode
numbers, what each does, the HEARTBEAT base_mode flags each shows), its parameters (names,
types, ranges), its takeoff and landing speeds and the MAV_RESULT it gives for a refused mode
change. ``EndpointConfig`` is the configuration of ``sim_bridge.mavlink_vehicle.VehicleEndpoint``
(with its battery, ``sim_bridge.battery.BatteryConfig``).
"""

from __future__ import annotations

import enum
import math
import struct
from dataclasses import dataclass, field
from typing import Any

from avdm_common import mavwire as mw
from avdm_common.configio import require
from avdm_common.errors import ConfigError
from avdm_common.mavwire import apm_mode, apm_mode_name, px4_mode, px4_mode_name
from sim_bridge.battery import BatteryConfig

__all__ = ["DEFAULT_RATES_HZ", "PROFILES", "STREAMS", "Act", "EndpointConfig", "Mode", "Param", "Personality", "Profile"]

DEFAULT_RATES_HZ = {
    "ATTITUDE": 20.0,
    "LOCAL_POSITION_NED": 20.0,
    "GLOBAL_POSITION_INT": 10.0,
    "ALTITUDE": 10.0,
    "SYS_STATUS": 1.0,
    "EXTENDED_SYS_STATE": 2.0,
    "DISTANCE_SENSOR": 20.0,
    "HOME_POSITION": 0.2,
    "GPS_RAW_INT": 5.0,
    "VFR_HUD": 4.0,
    "BATTERY_STATUS": 1.0,
    "HIGHRES_IMU": 0.0,  # off until asked for (SET_MESSAGE_INTERVAL); up to the frame rate
}
STREAMS = tuple(DEFAULT_RATES_HZ)  # the telemetry messages the vehicle can stream
APM_GUIDED_FLAGS = mw.MAV_MODE_FLAG_STABILIZE_ENABLED | mw.MAV_MODE_FLAG_GUIDED_ENABLED | mw.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
APM_MANUAL_FLAGS = mw.MAV_MODE_FLAG_STABILIZE_ENABLED | mw.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED  # ArduCopter's non-navigating modes
# PX4's auto_mode_flags (mavlink get_mavlink_navigation_mode): every AUTO mode and OFFBOARD
PX4_AUTO_FLAGS = mw.MAV_MODE_FLAG_AUTO_ENABLED | mw.MAV_MODE_FLAG_STABILIZE_ENABLED | mw.MAV_MODE_FLAG_GUIDED_ENABLED


class Personality(enum.StrEnum):
    PX4 = "px4"
    ARDUPILOT = "ardupilot"


class Act(enum.Enum):
    """What a flight mode makes the vehicle do."""

    HOLD = "hold"  # hold the altitude (PX4 Hold, ArduPilot Loiter)
    EXTERNAL = "external"  # follow the companion's setpoints (PX4 OFFBOARD, ArduPilot GUIDED)
    TAKEOFF = "takeoff"
    LAND = "land"
    MANUAL = "manual"  # the pilot's sticks (ArduPilot STABILIZE); no RC here: throttle 0, the motors idle


@dataclass(frozen=True)
class Mode:
    name: str
    custom_mode: int  # HEARTBEAT custom_mode: PX4 main << 16 | sub << 24, ArduPilot the mode number
    act: Act
    user_takeoff: bool  # NAV_TAKEOFF is accepted in this mode
    base_flags: int = 0  # HEARTBEAT base_mode bits besides CUSTOM_MODE_ENABLED and SAFETY_ARMED

    @classmethod
    def px4(cls, name: str, act: Act, user_takeoff: bool, base_flags: int = PX4_AUTO_FLAGS) -> Mode:
        """A PX4 mode by its name in pymavlink's table (``mavwire.px4_mode``: HOLD, OFFBOARD, ...)."""
        custom_mode = px4_mode(name)
        return cls(px4_mode_name(custom_mode), custom_mode, act, user_takeoff, base_flags)

    @classmethod
    def ardupilot(cls, name: str, act: Act, user_takeoff: bool, base_flags: int) -> Mode:
        """An ArduPilot Copter mode by its name in pymavlink's table (``mode_mapping_acm``)."""
        number = apm_mode(name)
        return cls(apm_mode_name(number), number, act, user_takeoff, base_flags)


@dataclass(frozen=True)
class Param:
    name: str
    default: float
    param_type: int  # MAV_PARAM_TYPE_*
    low: float
    high: float

    @property
    def integer(self) -> bool:
        return self.param_type != mw.MAV_PARAM_TYPE_REAL32

    def accepts(self, value: Any) -> bool:
        return finite(value) and self.low <= value <= self.high and (not self.integer or float(value).is_integer())


@dataclass(frozen=True)
class Profile:
    autopilot: int  # MAV_AUTOPILOT_*
    modes: tuple[Mode, ...]
    hold: str  # the mode of the start, of the failsafe and after a takeoff
    params: tuple[Param, ...]
    hover_param: str  # reports the autopilot's hover thrust
    sysid_param: str  # reports the system id
    takeoff_m_s: float
    land_m_s: float
    bytewise_params: bool  # PX4 bit-casts integers into PARAM_VALUE's float; ArduPilot converts them
    mode_rejected: int  # the MAV_RESULT of a refused mode change
    set_mode_ack: int  # the command id in the COMMAND_ACK of a SET_MODE message
    version: int  # AUTOPILOT_VERSION flight_sw_version: major << 24 | minor << 16 | patch << 8 | 255 (official)
    param_capability: int  # MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_*

    @property
    def px4(self) -> bool:
        return self.autopilot == mw.MAV_AUTOPILOT_PX4

    def mode(self, name: str) -> Mode:
        return next(m for m in self.modes if m.name == name)

    def mode_by_number(self, custom_mode: int) -> Mode | None:
        return next((m for m in self.modes if m.custom_mode == custom_mode), None)

    @property
    def external(self) -> Mode:
        return next(m for m in self.modes if m.act is Act.EXTERNAL)


_REAL, _INT32, _INT16 = mw.MAV_PARAM_TYPE_REAL32, mw.MAV_PARAM_TYPE_INT32, mw.MAV_PARAM_TYPE_INT16
PROFILES = {
    Personality.PX4: Profile(
        autopilot=mw.MAV_AUTOPILOT_PX4,
        modes=(
            Mode.px4("HOLD", Act.HOLD, True),  # AUTO/LOITER
            Mode.px4("OFFBOARD", Act.EXTERNAL, True),
            Mode.px4("TAKEOFF", Act.TAKEOFF, True),
            Mode.px4("LAND", Act.LAND, True),
        ),
        hold="HOLD",
        params=(
            Param("COM_OF_LOSS_T", 1.0, _REAL, 0.0, 3600.0),  # s without setpoints before the offboard failsafe
            Param("MPC_THR_HOVER", 0.5, _REAL, 0.0, 1.0),
            Param("MIS_TAKEOFF_ALT", 2.5, _REAL, 0.0, 10000.0),  # m above home, for a takeoff without param7
            Param("MAV_SYS_ID", 1, _INT32, 1, 255),
            Param("COM_DISARM_LAND", 2.0, _REAL, -1.0, 20.0),  # s landed before the auto-disarm (< 0: never)
            Param("COM_DISARM_PRFLT", 10.0, _REAL, -1.0, 20.0),  # ... when it has not taken off since arming
            # the flight controller's own (MulticopterConfig), served and set through it: the
            # position controller clips every velocity setpoint to them (PX4's ranges)
            Param("MPC_Z_VEL_MAX_UP", 3.0, _REAL, 0.5, 8.0),
            Param("MPC_Z_VEL_MAX_DN", 1.5, _REAL, 0.5, 4.0),
        ),
        hover_param="MPC_THR_HOVER",
        sysid_param="MAV_SYS_ID",
        takeoff_m_s=1.5,  # MPC_TKO_SPEED
        land_m_s=0.7,  # MPC_LAND_SPEED
        bytewise_params=True,
        mode_rejected=mw.MAV_RESULT_TEMPORARILY_REJECTED,  # PX4 Commander, for any denied transition
        set_mode_ack=mw.MAV_CMD_DO_SET_MODE,  # PX4 turns SET_MODE into DO_SET_MODE
        version=(1 << 24) | (14 << 16) | 255,
        param_capability=mw.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
    ),
    Personality.ARDUPILOT: Profile(
        autopilot=mw.MAV_AUTOPILOT_ARDUPILOTMEGA,
        modes=(  # ArduCopter's base_mode: STABILIZE and MANUAL_INPUT always, GUIDED in the navigating modes
            Mode.ardupilot("LOITER", Act.HOLD, True, APM_GUIDED_FLAGS),
            Mode.ardupilot("GUIDED", Act.EXTERNAL, True, APM_GUIDED_FLAGS),
            Mode.ardupilot("LAND", Act.LAND, False, APM_MANUAL_FLAGS),
            Mode.ardupilot("BRAKE", Act.HOLD, False, APM_GUIDED_FLAGS),
            Mode.ardupilot("STABILIZE", Act.MANUAL, False, APM_MANUAL_FLAGS),
        ),
        hold="LOITER",
        params=(
            Param("GUID_TIMEOUT", 3.0, _REAL, 0.0, 3600.0),  # s without setpoints before GUIDED stops
            Param("GUID_OPTIONS", 0, _INT32, 0, 2**31 - 1),  # bit 3 (8): SET_ATTITUDE_TARGET thrust is thrust
            Param("MOT_THST_HOVER", 0.5, _REAL, 0.0, 1.0),
            Param("SYSID_THISMAV", 1, _INT16, 1, 255),
            Param("DISARM_DELAY", 10, _INT16, 0, 127),  # s landed outside LAND before the auto-disarm (0: never)
        ),
        hover_param="MOT_THST_HOVER",
        sysid_param="SYSID_THISMAV",
        takeoff_m_s=2.5,  # PILOT_SPEED_UP
        land_m_s=0.5,  # LAND_SPEED
        bytewise_params=False,
        mode_rejected=mw.MAV_RESULT_FAILED,  # ArduPilot's answer when set_mode fails
        set_mode_ack=mw.MAVLINK_MSG_ID_SET_MODE,  # ArduPilot acks SET_MODE with its message id (11)
        version=(4 << 24) | (5 << 16) | 255,
        param_capability=mw.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST,
    ),
}


def finite(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def as_int(value: Any) -> int | None:
    """A MAVLink float parameter that encodes an integer, or None (NaN, inf, not a number)."""
    return round(value) if finite(value) else None


def float_bits(value: int) -> float:
    """An int32 bit-cast into a float32 (PX4's integer params in PARAM_VALUE)."""
    return struct.unpack("<f", struct.pack("<i", value))[0]


def int_bits(value: float) -> int | None:
    try:
        return struct.unpack("<i", struct.pack("<f", value))[0]
    except (OverflowError, struct.error, TypeError):
        return None


@dataclass(frozen=True)
class EndpointConfig:
    personality: Personality = Personality.PX4
    system_id: int = 1
    component_id: int = 1  # MAV_COMP_ID_AUTOPILOT1: MAVSDK discovers autopilots only from component 1
    heartbeat_hz: float = 2.0  # >= 1 Hz (MAVSDK's link timeout is 3 s)
    telemetry_hz: dict[str, float] = field(
        default_factory=lambda: dict(DEFAULT_RATES_HZ)
    )  # Hz per message; 0 off; missing: default
    home_lat_deg: float = 47.397742
    home_lon_deg: float = 8.545594
    home_amsl_m: float = 488.0
    start_armed: bool = True  # airborne, armed, in Hold/Loiter; False: on the ground, disarmed
    params: dict[str, float] = field(default_factory=dict)  # start values of the personality's params, by name
    battery: BatteryConfig = field(default_factory=BatteryConfig)  # the pack SYS_STATUS and BATTERY_STATUS report

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "personality", Personality(self.personality))
        except ValueError:
            raise ConfigError(f"personality: must be one of {[str(p) for p in Personality]}, got {self.personality!r}") from None
        for key in ("system_id", "component_id"):
            v = getattr(self, key)
            require(
                isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 255, key, f"must be an integer in 1..255, got {v!r}"
            )
        numbers = (
            ("heartbeat_hz", lambda v: v >= 1.0, ">= 1 (MAVSDK's link timeout is 3 s)"),
            ("home_lat_deg", lambda v: -90 <= v <= 90, "in [-90, 90]"),
            ("home_lon_deg", lambda v: -180 <= v <= 180, "in [-180, 180]"),
            ("home_amsl_m", lambda v: True, "finite"),
        )
        for key, ok, what in numbers:
            v = getattr(self, key)
            require(finite(v) and ok(v), key, f"must be {what}, got {v!r}")
        require(isinstance(self.start_armed, bool), "start_armed", f"must be true or false, got {self.start_armed!r}")
        require(isinstance(self.battery, BatteryConfig), "battery", f"must be a BatteryConfig, got {self.battery!r}")
        require(isinstance(self.telemetry_hz, dict), "telemetry_hz", "must be a mapping of message name to Hz")
        for name, hz in self.telemetry_hz.items():
            require(name in STREAMS, f"telemetry_hz.{name}", f"not a stream; the streams are {list(STREAMS)}")
            require(finite(hz) and hz >= 0, f"telemetry_hz.{name}", f"must be a finite rate >= 0 Hz, got {hz!r}")
        object.__setattr__(self, "telemetry_hz", {**DEFAULT_RATES_HZ, **self.telemetry_hz})
        require(isinstance(self.params, dict), "params", "must be a mapping of param name to value")
        specs = {p.name: p for p in PROFILES[self.personality].params}
        for name, value in self.params.items():
            require(name in specs, f"params.{name}", f"not a {self.personality} param; the params are {list(specs)}")
            spec = specs[name]
            kind = "an integer" if spec.integer else "a number"
            require(spec.accepts(value), f"params.{name}", f"must be {kind} in [{spec.low:g}, {spec.high:g}], got {value!r}")
