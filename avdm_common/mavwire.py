"""MAVLink 2 on the wire: encoding, parsing, signing, transports and tlogs.

The only module in the project that imports pymavlink (``avdm_common.setpoints`` beside it
encodes the setpoints with its dialect). Everything else speaks MAVLink through it:

- the MAVLink enum values the two sides use, under their MAVLink names (``MAV_RESULT_ACCEPTED``,
  ``MAV_CMD_DO_SET_MODE``, ...), and the flight modes from pymavlink's own tables
  (``PX4_MAIN_OFFBOARD``, ``APM_GUIDED``, ``px4_mode_name``, ...);
- one builder per message a side sends (``heartbeat``, ``command_long``, ``command_ack``, ...),
  taking the MAVLink field names and units of the common message set (``time_boot_ms``,
  ``lat`` in degE7, ``relative_alt`` in mm, angles in rad);
- ``MavMessage``, the type of a received (or built) message: ``get_type()``, the sender's ids,
  the packet bytes and its fields as attributes;
- ``Wire`` encodes and parses with its own parser state, ``MavConnection`` moves bytes over a
  pymavlink connection URL (``udpin:``, ``udpout:``, ``tcp:``, ``tcpin:``) or a serial device
  (``/dev/ttyUSB0``, ``serial:///dev/ttyUSB0:57600``: ``avdm_common.serialport``), and
  ``MemoryLink`` moves them between two in-process endpoints (the lockstep SITL).

``mav`` (the pymavlink ``common`` dialect) is still importable from here, but is not part of
the interface: use the names above.

Deliberately not used: ``mavutil``'s own parser (``recv_msg``), which switches the wire
protocol by setting ``os.environ['MAVLINK20']`` and a module-global dialect on the first
MAVLink 2 byte it sees. Here the dialect is fixed and nothing global changes.

Signing: with a 32-byte key, outgoing messages are signed and incoming ones must carry a
valid signature (unsigned and wrongly signed ones become BAD_DATA and are dropped, and
counted). pymavlink 2.4.50 records a stream's timestamp *before* checking the signature, so
one forged packet with a future timestamp locks that stream out, and it keeps the largest
timestamp it has seen as the one all new streams are judged by (and as its own outgoing
one), so one right-key peer whose clock is a day ahead locks every new stream out for a day.
``_SigningMAVLink`` checks the signature first, keeps the replay check per (link id, system,
component) stream, and judges timestamps against this machine's clock: more than
``SIGNING_MAX_SKEW_S`` ahead of it is rejected (never adopted), and a new stream more than
that behind it is rejected (a replay of old packets). Outgoing timestamps follow the clock,
so a peer that restarts (a new stream to it) accepts us again. Both clocks must therefore be
within a minute of true time (NTP, GPS).

UDP: pymavlink's ``udpin`` sends every packet to every address it has ever heard from,
forever (strangers get the setpoints, and a flood of them costs a ``sendto`` each per
packet). ``MavConnection`` sends to one peer: the address of the first heartbeat it adopts
(for the companion: the first autopilot heartbeat), or one given; datagrams from other
addresses are dropped unparsed and counted.
"""

from __future__ import annotations

import collections
import contextlib
import hashlib
import logging
import math
import os
import socket
import stat
import struct
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any, Final, Protocol, cast

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from avdm_common.errors import ConfigError
from avdm_common.logguard import RateCap, write_error
from avdm_common.serialport import SerialPort, SerialSpec, serial_for

__all__ = [
    "MavConnection", "MavMessage", "MemoryEndpoint", "MemoryLink", "TlogWriter", "Wire",
    "altitude", "apm_mode", "apm_mode_name", "attitude", "autopilot_version", "battery_status", "command_ack", "command_long",
    "distance_sensor", "extended_sys_state", "global_position_int", "gps_raw_int", "heartbeat", "home_position",
    "is_autopilot_heartbeat", "load_key", "local_position_ned", "message_id", "param_request_read", "param_set", "param_value", "ping", "px4_custom_mode",
    "px4_mode", "px4_mode_name", "px4_mode_parts", "read_tlog", "split_packets", "sys_status", "timesync", "vfr_hud",
]  # fmt: skip

_log = logging.getLogger(__name__)
_SIGNING_EPOCH_S = 1420070400  # 2015-01-01, the MAVLink signing epoch (timestamps in 10 us)
KEY_BYTES = 32
SIGNING_MAX_SKEW_S = 60.0  # a signed timestamp this far ahead of our clock is rejected; a new stream this far behind
_KEY_FILE_MAX_BYTES = 256  # raw 32 bytes, or 64 hex digits with whitespace: anything longer is not a key


def _signing_now() -> int:
    """This machine's clock as a MAVLink signing timestamp (10 us since 2015-01-01)."""
    return int((max(time.time(), _SIGNING_EPOCH_S) - _SIGNING_EPOCH_S) * 1e5)


class MavMessage(Protocol):
    """A MAVLink message as the wire gives it (or a builder makes it): its fields are attributes
    under their MAVLink names (``msg.custom_mode``, ``msg.vz``), typed ``Any`` because they
    depend on the message type; char arrays arrive as ``str``."""

    def get_type(self) -> str: ...
    def get_srcSystem(self) -> int: ...
    def get_srcComponent(self) -> int: ...
    def get_msgbuf(self) -> bytearray: ...
    def to_dict(self) -> dict[str, Any]: ...
    def __getattr__(self, name: str) -> Any: ...


# -- flight modes, from pymavlink's own tables -----------------------------------------
# PX4: custom_mode = main << 16 | sub << 24 (PX4's px4_custom_mode.h); ``mavutil.px4_map`` gives
# (base_mode, main, sub) by name, ``mavutil.interpret_px4_mode`` the name of a custom_mode.
# PX4's AUTO/LOITER is "Hold" in PX4, QGroundControl and MAVSDK, so it is named HOLD here.
# ArduPilot Copter: custom_mode is the mode number; ``mavutil.mode_mapping_acm`` its name.
_PX4_RENAMED = {"LOITER": "HOLD"}
_PX4_MODES: dict[str, tuple[int, int]] = {
    _PX4_RENAMED.get(name, name): (int(main), int(sub)) for name, (_base, main, sub) in mavutil.px4_map.items()
}
_APM_MODES: dict[str, int] = {str(name): int(number) for number, name in mavutil.mode_mapping_acm.items()}

PX4_MAIN_MANUAL = _PX4_MODES["MANUAL"][0]
PX4_MAIN_ALTCTL = _PX4_MODES["ALTCTL"][0]
PX4_MAIN_POSCTL = _PX4_MODES["POSCTL"][0]
PX4_MAIN_AUTO, PX4_SUB_AUTO_LOITER = _PX4_MODES["HOLD"]  # AUTO/LOITER: "Hold"
PX4_MAIN_OFFBOARD = _PX4_MODES["OFFBOARD"][0]
PX4_SUB_AUTO_TAKEOFF = _PX4_MODES["TAKEOFF"][1]
PX4_SUB_AUTO_LAND = _PX4_MODES["LAND"][1]
APM_STABILIZE = _APM_MODES["STABILIZE"]
APM_ALT_HOLD = _APM_MODES["ALT_HOLD"]
APM_GUIDED = _APM_MODES["GUIDED"]
APM_LOITER = _APM_MODES["LOITER"]
APM_LAND = _APM_MODES["LAND"]
APM_BRAKE = _APM_MODES["BRAKE"]  # stop and hold (what MAVSDK's Offboard.stop asks an ArduPilot copter for)
GUID_OPTIONS_THRUST_BIT = 8  # ArduPilot GUID_OPTIONS bit 3: SET_ATTITUDE_TARGET thrust is thrust, not a climb rate


def px4_custom_mode(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


def px4_mode_parts(custom_mode: int) -> tuple[int, int]:
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def px4_mode(name: str) -> int:
    """The custom_mode of a PX4 mode by its name (``OFFBOARD``, ``HOLD``, ``TAKEOFF``, ``LAND``, ...)."""
    if name not in _PX4_MODES:
        raise ValueError(f"no PX4 mode {name!r}; the modes are {sorted(_PX4_MODES)}")
    return px4_custom_mode(*_PX4_MODES[name])


def px4_mode_name(custom_mode: int) -> str:
    """The name of a PX4 custom_mode (pymavlink's, with HOLD for AUTO/LOITER); ``PX4(main,sub)``
    for one pymavlink does not know."""
    name = str(mavutil.interpret_px4_mode(0, custom_mode))
    if name == "UNKNOWN":
        return "PX4({},{})".format(*px4_mode_parts(custom_mode))
    return _PX4_RENAMED.get(name, name)


def apm_mode(name: str) -> int:
    """The custom_mode (mode number) of an ArduPilot Copter mode by its name (``GUIDED``, ``LOITER``, ...)."""
    if name not in _APM_MODES:
        raise ValueError(f"no ArduPilot Copter mode {name!r}; the modes are {sorted(_APM_MODES)}")
    return _APM_MODES[name]


def apm_mode_name(custom_mode: int) -> str:
    """The name of an ArduPilot Copter mode number; ``APM(n)`` for one pymavlink does not know."""
    return str(mavutil.mode_mapping_acm.get(custom_mode, f"APM({custom_mode})"))


# -- MAVLink enum values the two sides use, under their MAVLink names --------------------
MAV_AUTOPILOT_INVALID: Final[int] = mav.MAV_AUTOPILOT_INVALID
MAV_AUTOPILOT_PX4: Final[int] = mav.MAV_AUTOPILOT_PX4
MAV_AUTOPILOT_ARDUPILOTMEGA: Final[int] = mav.MAV_AUTOPILOT_ARDUPILOTMEGA
MAV_TYPE_QUADROTOR: Final[int] = mav.MAV_TYPE_QUADROTOR
MAV_TYPE_ONBOARD_CONTROLLER: Final[int] = mav.MAV_TYPE_ONBOARD_CONTROLLER
MAV_STATE_STANDBY: Final[int] = mav.MAV_STATE_STANDBY
MAV_STATE_ACTIVE: Final[int] = mav.MAV_STATE_ACTIVE
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED: Final[int] = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
MAV_MODE_FLAG_GUIDED_ENABLED: Final[int] = mav.MAV_MODE_FLAG_GUIDED_ENABLED
MAV_MODE_FLAG_STABILIZE_ENABLED: Final[int] = mav.MAV_MODE_FLAG_STABILIZE_ENABLED
MAV_MODE_FLAG_MANUAL_INPUT_ENABLED: Final[int] = mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
MAV_MODE_FLAG_SAFETY_ARMED: Final[int] = mav.MAV_MODE_FLAG_SAFETY_ARMED
MAV_MODE_FLAG_AUTO_ENABLED: Final[int] = mav.MAV_MODE_FLAG_AUTO_ENABLED
MAV_CMD_COMPONENT_ARM_DISARM: Final[int] = mav.MAV_CMD_COMPONENT_ARM_DISARM
MAV_CMD_DO_SET_MODE: Final[int] = mav.MAV_CMD_DO_SET_MODE
MAV_CMD_NAV_TAKEOFF: Final[int] = mav.MAV_CMD_NAV_TAKEOFF
MAV_CMD_NAV_LAND: Final[int] = mav.MAV_CMD_NAV_LAND
MAV_CMD_SET_MESSAGE_INTERVAL: Final[int] = mav.MAV_CMD_SET_MESSAGE_INTERVAL
MAV_CMD_REQUEST_MESSAGE: Final[int] = mav.MAV_CMD_REQUEST_MESSAGE
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: Final[int] = mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
MAV_RESULT_ACCEPTED: Final[int] = mav.MAV_RESULT_ACCEPTED
MAV_RESULT_TEMPORARILY_REJECTED: Final[int] = mav.MAV_RESULT_TEMPORARILY_REJECTED
MAV_RESULT_DENIED: Final[int] = mav.MAV_RESULT_DENIED
MAV_RESULT_UNSUPPORTED: Final[int] = mav.MAV_RESULT_UNSUPPORTED
MAV_RESULT_FAILED: Final[int] = mav.MAV_RESULT_FAILED
MAV_PARAM_TYPE_REAL32: Final[int] = mav.MAV_PARAM_TYPE_REAL32
MAV_PARAM_TYPE_INT32: Final[int] = mav.MAV_PARAM_TYPE_INT32
MAV_PARAM_TYPE_INT16: Final[int] = mav.MAV_PARAM_TYPE_INT16
MAV_LANDED_STATE_ON_GROUND: Final[int] = mav.MAV_LANDED_STATE_ON_GROUND
MAV_LANDED_STATE_IN_AIR: Final[int] = mav.MAV_LANDED_STATE_IN_AIR
MAV_LANDED_STATE_TAKEOFF: Final[int] = mav.MAV_LANDED_STATE_TAKEOFF
MAV_LANDED_STATE_LANDING: Final[int] = mav.MAV_LANDED_STATE_LANDING
MAV_VTOL_STATE_UNDEFINED: Final[int] = mav.MAV_VTOL_STATE_UNDEFINED
MAV_SYS_STATUS_SENSOR_3D_GYRO: Final[int] = mav.MAV_SYS_STATUS_SENSOR_3D_GYRO
MAV_SYS_STATUS_SENSOR_3D_ACCEL: Final[int] = mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
MAV_SYS_STATUS_SENSOR_3D_MAG: Final[int] = mav.MAV_SYS_STATUS_SENSOR_3D_MAG
MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE: Final[int] = mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
MAV_SYS_STATUS_SENSOR_GPS: Final[int] = mav.MAV_SYS_STATUS_SENSOR_GPS
MAV_SYS_STATUS_PREARM_CHECK: Final[int] = mav.MAV_SYS_STATUS_PREARM_CHECK
MAV_SYS_STATUS_SENSOR_BATTERY: Final[int] = mav.MAV_SYS_STATUS_SENSOR_BATTERY
GPS_FIX_TYPE_3D_FIX: Final[int] = mav.GPS_FIX_TYPE_3D_FIX
MAV_BATTERY_FUNCTION_ALL: Final[int] = mav.MAV_BATTERY_FUNCTION_ALL
MAV_BATTERY_TYPE_LIPO: Final[int] = mav.MAV_BATTERY_TYPE_LIPO
MAV_BATTERY_CHARGE_STATE_OK: Final[int] = mav.MAV_BATTERY_CHARGE_STATE_OK
MAV_BATTERY_CHARGE_STATE_LOW: Final[int] = mav.MAV_BATTERY_CHARGE_STATE_LOW
MAV_BATTERY_CHARGE_STATE_CRITICAL: Final[int] = mav.MAV_BATTERY_CHARGE_STATE_CRITICAL
MAV_PROTOCOL_CAPABILITY_MAVLINK2: Final[int] = mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET: Final[int] = mav.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED: Final[int] = mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
MAV_PROTOCOL_CAPABILITY_COMMAND_INT: Final[int] = mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT: Final[int] = mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE: Final[int] = mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST: Final[int] = mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
MAV_DISTANCE_SENSOR_LASER: Final[int] = mav.MAV_DISTANCE_SENSOR_LASER
MAV_SENSOR_ROTATION_PITCH_270: Final[int] = mav.MAV_SENSOR_ROTATION_PITCH_270  # facing down
MAVLINK_MSG_ID_HEARTBEAT: Final[int] = mav.MAVLINK_MSG_ID_HEARTBEAT
MAVLINK_MSG_ID_SET_MODE: Final[int] = mav.MAVLINK_MSG_ID_SET_MODE
MAVLINK_MSG_ID_AUTOPILOT_VERSION: Final[int] = mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION


def frame_bytes(name: str) -> int:
    """The bytes a message takes on the wire as unsigned MAVLink 2 with its whole payload (10 of
    header, the payload, 2 of checksum): an upper bound, as MAVLink 2 trims trailing zeros."""
    return 12 + int(mav.mavlink_map[message_id(name)].unpacker.size)


def message_id(name: str) -> int:
    """The MAVLink message id of a message name (``"EXTENDED_SYS_STATE"`` -> 245)."""
    msg_id = getattr(mav, f"MAVLINK_MSG_ID_{name}", None)
    if not isinstance(msg_id, int):
        raise ValueError(f"no MAVLink message {name!r} in the common dialect")
    return msg_id


# -- the messages the two sides send (fields: MAVLink names and units, in MAVLink's order) --
def heartbeat(
    mav_type: int, autopilot: int, base_mode: int, custom_mode: int, system_status: int, mavlink_version: int = 3
) -> MavMessage:
    """HEARTBEAT (#0); ``mav_type`` is its ``type`` field (MAV_TYPE)."""
    return mav.MAVLink_heartbeat_message(mav_type, autopilot, base_mode, custom_mode, system_status, mavlink_version)


def command_long(target_system: int, target_component: int, command: int, *params: float, confirmation: int = 0) -> MavMessage:
    """COMMAND_LONG (#76): ``params`` are param1.. (up to 7; the rest are 0)."""
    if len(params) > 7:
        raise ValueError(f"COMMAND_LONG has 7 params, got {len(params)}")
    p = (*params, *(0.0,) * (7 - len(params)))
    return mav.MAVLink_command_long_message(target_system, target_component, command, confirmation, *p)


def command_ack(
    command: int, result: int, target_system: int, target_component: int, progress: int = 0, result_param2: int = 0
) -> MavMessage:
    """COMMAND_ACK (#77) to the sender of ``command``."""
    return mav.MAVLink_command_ack_message(command, result, progress, result_param2, target_system, target_component)


def param_request_read(target_system: int, target_component: int, param_id: str, param_index: int = -1) -> MavMessage:
    """PARAM_REQUEST_READ (#20): by ``param_id`` when ``param_index`` is -1."""
    return mav.MAVLink_param_request_read_message(target_system, target_component, param_id.encode(), param_index)


def param_set(target_system: int, target_component: int, param_id: str, param_value: float, param_type: int) -> MavMessage:
    """PARAM_SET (#23); ``param_type`` a MAV_PARAM_TYPE (PX4 integers travel bit-cast in the float)."""
    return mav.MAVLink_param_set_message(target_system, target_component, param_id.encode(), param_value, param_type)


def param_value(param_id: str, param_value: float, param_type: int, param_count: int, param_index: int) -> MavMessage:
    """PARAM_VALUE (#22)."""
    return mav.MAVLink_param_value_message(param_id.encode(), param_value, param_type, param_count, param_index)


def ping(time_usec: int, seq: int, target_system: int, target_component: int) -> MavMessage:
    """PING (#4): a request has target 0/0; the reply goes to the requester."""
    return mav.MAVLink_ping_message(time_usec, seq, target_system, target_component)


def timesync(tc1: int, ts1: int) -> MavMessage:
    """TIMESYNC (#111), times in ns: a request has ``tc1`` 0."""
    return mav.MAVLink_timesync_message(tc1, ts1)


def autopilot_version(capabilities: int, flight_sw_version: int, uid: int) -> MavMessage:
    """AUTOPILOT_VERSION (#148): MAV_PROTOCOL_CAPABILITY bits, the version and a unique id; no other
    versions, no custom version hashes, no vendor or product id."""
    none = [0] * 8
    return mav.MAVLink_autopilot_version_message(capabilities, flight_sw_version, 0, 0, 0, none, none, none, 0, 0, uid)


def attitude(
    time_boot_ms: int, roll: float, pitch: float, yaw: float, rollspeed: float, pitchspeed: float, yawspeed: float
) -> MavMessage:
    """ATTITUDE (#30): rad and rad/s."""
    return mav.MAVLink_attitude_message(time_boot_ms, roll, pitch, yaw, rollspeed, pitchspeed, yawspeed)


def highres_imu(time_usec: int, acc: tuple[float, float, float], gyro: tuple[float, float, float],
                abs_pressure: float, pressure_alt: float, temperature: float, fields_updated: int) -> MavMessage:  # fmt: skip
    """HIGHRES_IMU (#105): specific force m/s^2 and rates rad/s in body FRD, hPa, m, degC; no
    magnetometer (NaN), ``fields_updated`` the HIGHRES_IMU_UPDATED_* bits of what is new."""
    nan = math.nan
    return mav.MAVLink_highres_imu_message(time_usec, *acc, *gyro, nan, nan, nan, abs_pressure, nan, pressure_alt,
                                           temperature, fields_updated, 0)  # fmt: skip


def local_position_ned(time_boot_ms: int, x: float, y: float, z: float, vx: float, vy: float, vz: float) -> MavMessage:
    """LOCAL_POSITION_NED (#32): m and m/s, north-east-down."""
    return mav.MAVLink_local_position_ned_message(time_boot_ms, x, y, z, vx, vy, vz)


def global_position_int(
    time_boot_ms: int, lat: int, lon: int, alt: int, relative_alt: int, vx: int, vy: int, vz: int, hdg: int
) -> MavMessage:
    """GLOBAL_POSITION_INT (#33): degE7, mm (AMSL and above home), cm/s north-east-down, cdeg."""
    return mav.MAVLink_global_position_int_message(time_boot_ms, lat, lon, alt, relative_alt, vx, vy, vz, hdg)


def altitude(
    time_usec: int,
    altitude_monotonic: float,
    altitude_amsl: float,
    altitude_local: float,
    altitude_relative: float,
    altitude_terrain: float,
    bottom_clearance: float,
) -> MavMessage:
    """ALTITUDE (#141): m."""
    return mav.MAVLink_altitude_message(
        time_usec, altitude_monotonic, altitude_amsl, altitude_local, altitude_relative, altitude_terrain, bottom_clearance
    )


def sys_status(
    onboard_control_sensors_present: int,
    onboard_control_sensors_enabled: int,
    onboard_control_sensors_health: int,
    load: int,
    voltage_battery: int,
    current_battery: int,
    battery_remaining: int,
) -> MavMessage:
    """SYS_STATUS (#1): sensor bits (MAV_SYS_STATUS_SENSOR), load in d%, mV, cA, %; no comm errors."""
    return mav.MAVLink_sys_status_message(
        onboard_control_sensors_present, onboard_control_sensors_enabled, onboard_control_sensors_health, load,
        voltage_battery, current_battery, battery_remaining, *(0,) * 6,
    )  # fmt: skip


def gps_raw_int(
    time_usec: int, fix_type: int, lat: int, lon: int, alt: int, eph: int, epv: int, vel: int, cog: int,
    satellites_visible: int,
) -> MavMessage:  # fmt: skip
    """GPS_RAW_INT (#24): us since boot, GPS_FIX_TYPE, degE7, mm AMSL, eph/epv in cm (HDOP/VDOP x 100),
    ground speed cm/s, course over ground cdeg (0..35999; 65535 unknown)."""
    return mav.MAVLink_gps_raw_int_message(time_usec, fix_type, lat, lon, alt, eph, epv, vel, cog, satellites_visible)


def vfr_hud(airspeed: float, groundspeed: float, heading: int, throttle: int, alt: float, climb: float) -> MavMessage:
    """VFR_HUD (#74): m/s, heading in whole deg (0..359), throttle in %, alt m AMSL, climb m/s up."""
    return mav.MAVLink_vfr_hud_message(airspeed, groundspeed, heading, throttle, alt, climb)


def battery_status(
    battery_id: int, battery_function: int, battery_type: int, temperature: int, voltages: Sequence[int],
    current_battery: int, current_consumed: int, energy_consumed: int, battery_remaining: int, time_remaining: int,
    charge_state: int,
) -> MavMessage:  # fmt: skip
    """BATTERY_STATUS (#147): cdegC (INT16_MAX unknown), cell voltages mV (10; UINT16_MAX unused),
    cA, mAh, hJ, %, s (0 unknown), MAV_BATTERY_CHARGE_STATE."""
    return mav.MAVLink_battery_status_message(battery_id, battery_function, battery_type, temperature, list(voltages),
                                              current_battery, current_consumed, energy_consumed, battery_remaining,
                                              time_remaining, charge_state)  # fmt: skip


def extended_sys_state(vtol_state: int, landed_state: int) -> MavMessage:
    """EXTENDED_SYS_STATE (#245): MAV_VTOL_STATE, MAV_LANDED_STATE."""
    return mav.MAVLink_extended_sys_state_message(vtol_state, landed_state)


def distance_sensor(
    time_boot_ms: int,
    min_distance: int,
    max_distance: int,
    current_distance: int,
    sensor_type: int,
    sensor_id: int,
    orientation: int,
    covariance: int,
    signal_quality: int = 0,
) -> MavMessage:
    """DISTANCE_SENSOR (#132): cm; ``sensor_type`` and ``sensor_id`` are its ``type`` and ``id``."""
    return mav.MAVLink_distance_sensor_message(
        time_boot_ms,
        min_distance,
        max_distance,
        current_distance,
        sensor_type,
        sensor_id,
        orientation,
        covariance,
        signal_quality=signal_quality,
    )


def home_position(
    latitude: int,
    longitude: int,
    altitude: int,
    x: float,
    y: float,
    z: float,
    q: Sequence[float],
    approach_x: float,
    approach_y: float,
    approach_z: float,
    time_usec: int = 0,
) -> MavMessage:
    """HOME_POSITION (#242): degE7 and mm AMSL; local x, y, z in m; q (w, x, y, z)."""
    return mav.MAVLink_home_position_message(
        latitude, longitude, altitude, x, y, z, list(q), approach_x, approach_y, approach_z, time_usec
    )


def load_key(path: str | Path) -> bytes:
    """A signing key file: exactly 32 raw bytes, or 64 hex digits (whitespace around them allowed).

    The file must be a regular file readable by its owner only (``chmod 600``): a key others
    can read lets them sign commands to the vehicle, so a group- or world-accessible one is
    refused, as ssh refuses such a private key. It is opened non-blocking and checked before
    it is read (a FIFO would block, a device never end), and at most a few hundred bytes are
    read. Every problem is a one-line ``ConfigError`` naming the file.
    """
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read the signing key ({exc.strerror})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise ConfigError(f"{p}: a signing key must be a regular file, not a {_file_kind(st.st_mode)}")
        if st.st_mode & 0o077:
            mode = stat.S_IMODE(st.st_mode)
            raise ConfigError(f"{p}: the signing key is accessible to group or others (mode {mode:04o}): chmod 600 {p}")
        chunks: list[bytes] = []
        size = 0
        while size <= _KEY_FILE_MAX_BYTES:
            chunk = os.read(fd, _KEY_FILE_MAX_BYTES + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read the signing key ({exc.strerror})") from None
    finally:
        os.close(fd)
    data = b"".join(chunks)
    if len(data) > _KEY_FILE_MAX_BYTES:
        raise ConfigError(f"{p}: a signing key is 32 bytes (raw) or 64 hex digits, the file is longer")
    if len(data) == KEY_BYTES:
        return data
    try:
        key = bytes.fromhex(data.strip().decode("ascii"))
    except (UnicodeDecodeError, ValueError):
        key = b""
    if len(key) != KEY_BYTES:
        raise ConfigError(f"{p}: a signing key is 32 bytes (raw) or 64 hex digits, got {len(data)} bytes")
    return key


def _file_kind(mode: int) -> str:
    kinds = ((stat.S_ISFIFO, "FIFO"), (stat.S_ISCHR, "character device"), (stat.S_ISBLK, "block device"),
             (stat.S_ISDIR, "directory"), (stat.S_ISSOCK, "socket"))  # fmt: skip
    return next((kind for test, kind in kinds if test(mode)), "special file")


def is_autopilot_heartbeat(msg: MavMessage, system_id: int | None = None) -> bool:
    """A HEARTBEAT from an autopilot (component 1, PX4 or ArduPilot), of ``system_id`` if given."""
    return (
        msg.get_type() == "HEARTBEAT"
        and msg.get_srcComponent() == 1
        and msg.autopilot in (mav.MAV_AUTOPILOT_PX4, mav.MAV_AUTOPILOT_ARDUPILOTMEGA)
        and (system_id is None or msg.get_srcSystem() == system_id)
    )


class _Sink:
    """A file-like object that keeps what the MAVLink encoder writes."""

    def __init__(self) -> None:
        self.data = b""

    def write(self, buf: bytes) -> None:
        self.data = bytes(buf)


class _SigningMAVLink(mav.MAVLink):
    """pymavlink's parser with a signature check that a forged packet or a peer's clock cannot
    turn against the streams of others (see the module's docstring)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.sig_rejected: collections.Counter[str] = collections.Counter()

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        s = self.signing
        assert s.secret_key is not None
        tlow, thigh = self.mav_sign_unpacker.unpack(msgbuf[-12:-6])
        timestamp = tlow + (thigh << 32)
        digest = hashlib.sha256(s.secret_key + bytes(msgbuf[:-6])).digest()[:6]
        if digest != bytes(msgbuf[-6:]):
            self.sig_rejected["bad_signature"] += 1
            return False  # a forged packet (or another key) changes nothing, not even the stream's timestamp
        now = _signing_now()
        skew = int(SIGNING_MAX_SKEW_S * 1e5)
        if timestamp > now + skew:
            self.sig_rejected["future_timestamp"] += 1
            return False  # a clock far ahead: adopting it would lock this stream out until our clock gets there
        stream = (msgbuf[-13], srcSystem, srcComponent)
        last = s.stream_timestamps.get(stream)
        if last is not None and timestamp <= last:
            self.sig_rejected["replayed"] += 1
            return False  # a replay (or a duplicate)
        if last is None and timestamp + skew < now:
            self.sig_rejected["stale_new_stream"] += 1
            return False  # a new stream more than a minute in the past: recorded packets played back
        s.stream_timestamps[stream] = timestamp
        return True


class Wire:
    """One MAVLink 2 endpoint's encoder and parser (system and component ids, signing)."""

    def __init__(self, system_id: int, component_id: int, key: bytes | None = None, link_id: int = 0) -> None:
        self._sink = _Sink()
        self.mav = _SigningMAVLink(self._sink, srcSystem=system_id, srcComponent=component_id)
        self.mav.robust_parsing = True
        self.bad = 0  # undecodable or rejected input seen
        self.rejected_signatures = 0
        self._refused = 0  # packets the signing refused, signed or not (the callback below)
        if key is not None:
            if len(key) != KEY_BYTES:
                raise ValueError(f"a signing key is {KEY_BYTES} bytes, got {len(key)}")
            s = self.mav.signing
            s.secret_key = key
            s.sign_outgoing = True
            s.link_id = link_id
            s.allow_unsigned_callback = self._refuse  # refuses all; called for every packet refused, so they are counted
            s.timestamp = _signing_now()

    def _refuse(self, _mav: object, _msg_id: int) -> bool:
        self._refused += 1
        return False

    @property
    def counters(self) -> dict[str, int]:
        """What the parser dropped: ``bad_data`` (garbage bytes, bad CRC, unparseable packets,
        and every packet the signing refused), and with signing ``unsigned_rejected``,
        ``bad_signature`` (another key, a forgery), ``replayed``, ``future_timestamp`` (a peer's
        clock more than ``SIGNING_MAX_SKEW_S`` ahead), ``stale_new_stream``."""
        out = {"bad_data": self.bad}
        if self.signed:
            rejected = self.mav.sig_rejected
            out["unsigned_rejected"] = self._refused - sum(rejected.values())
            for name in ("bad_signature", "replayed", "future_timestamp", "stale_new_stream"):
                out[name] = rejected[name]
        return out

    @property
    def signed(self) -> bool:
        return self.mav.signing.secret_key is not None

    def pack(self, msg: MavMessage) -> bytes:
        s = self.mav.signing
        if s.sign_outgoing:  # follow the clock: a peer that restarts judges a new stream by its own
            s.timestamp = max(s.timestamp, _signing_now())
        self.mav.send(msg)
        return self._sink.data

    def _reset_parser(self) -> None:
        m = self.mav
        m.buf = bytearray()
        m.buf_index = 0
        m.expected_length = mav.HEADER_LEN_V1 + 2
        m.have_prefix_error = False

    def parse(self, data: bytes, datagram: bool = False) -> list[MavMessage]:
        """Messages in ``data``; garbage is counted and dropped.

        ``datagram``: ``data`` is one whole UDP datagram, so whatever is left over after
        its last message is garbage too (a bogus length must not swallow the next datagram).
        A stream (TCP, serial) keeps partial messages for the next chunk.
        """
        out: list[MavMessage] = []
        before = self.mav.signing.reject_count + self.mav.signing.badsig_count
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception:  # robust parsing should not raise; a broken parser state must not kill a link
            self.bad += 1
            self._reset_parser()
            return out
        if datagram and self.mav.buf_len() > 0:
            self.bad += 1
            self._reset_parser()
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                self.bad += 1
            else:
                out.append(m)
        self.rejected_signatures += self.mav.signing.reject_count + self.mav.signing.badsig_count - before
        return out


class _Transport:
    """What both transports share: counting, and the tlog of every packet each way."""

    tlog: TlogWriter | None
    sent: int
    received: int

    def _sent_packet(self, data: bytes) -> None:
        self.sent += 1
        if self.tlog is not None:
            self.tlog.write(data)

    def _parsed(self, msgs: list[MavMessage]) -> list[MavMessage]:
        self.received += len(msgs)
        if self.tlog is not None:
            for m in msgs:
                self.tlog.write(m.get_msgbuf())
        return msgs


def _udp_address(text: str) -> tuple[str, int]:
    """``host:port`` as the (IPv4 address, port) ``recvfrom`` reports."""
    host, sep, port = text.rpartition(":")
    try:
        if not sep or not host:
            raise ValueError
        address = (socket.gethostbyname(host), int(port))
    except (ValueError, OSError):
        raise ConfigError(f"a UDP peer address is host:port (an IPv4 address or a name), got {text!r}") from None
    if not 0 < address[1] < 65536:
        raise ConfigError(f"a UDP peer address is host:port with a port 1-65535, got {text!r}")
    return address


class MavConnection(_Transport):
    """MAVLink over a pymavlink connection URL (UDP, TCP) or a serial device, non-blocking.

    A serial device (any form ``serialport.parse_serial`` knows: ``/dev/ttyUSB0``,
    ``/dev/ttyUSB0,57600``, ``serial:///dev/ttyUSB0:921600``) runs at the URL's baud, else
    ``baud``, else 57600 (``serialport.DEFAULT_BAUD``), opened by ``serialport.SerialPort``:
    locked against a second user, its errors one line naming the device, a packet the
    saturated line cannot take dropped whole and counted (``serial_dropped``). ``baud`` with a
    URL that names no serial device is a ``ConfigError``.

    UDP talks to one peer, never to everyone pymavlink's ``udpin`` has heard: the ``peer``
    given (``host:port``), else the source address of the first datagram holding a heartbeat
    that ``adopt`` accepts (by default any heartbeat not from our own system id; the companion
    adopts an autopilot's). ``udpin`` sends to that peer only (nothing before one is adopted);
    ``udpout`` sends to the URL's address and listens to the peer only. Datagrams from other
    addresses are dropped before they are parsed and counted (``foreign_datagrams``), at most
    ``FOREIGN_READS_PER_POLL`` per poll, so a flood costs one ``recvfrom`` each and never
    delays the peer's messages for long. If the adopted peer falls silent for
    ``peer_timeout_s`` (a vehicle restarted on another port), the next adoptable heartbeat from
    another address is adopted (``peer_changes``); a given ``peer`` is never replaced.
    TCP and serial carry one peer anyway.
    """

    FOREIGN_READS_PER_POLL = 4096

    def __init__(self, url: str, wire: Wire, tlog: TlogWriter | None = None, peer: str | None = None,
                 adopt: Callable[[MavMessage], bool] | None = None, peer_timeout_s: float = 3.0,
                 baud: int | None = None) -> None:  # fmt: skip
        self.url = url
        self.wire = wire
        self.tlog = tlog
        fixed = _udp_address(peer) if peer is not None else None
        self.serial: SerialSpec | None = serial_for(url, baud)
        self._serial = SerialPort(self.serial) if self.serial is not None else None  # its errors: one line, the device named
        try:
            port = None if self._serial is not None else mavutil.mavlink_connection(
                url, source_system=wire.mav.srcSystem, source_component=wire.mav.srcComponent)  # fmt: skip
        except Exception as exc:  # pymavlink raises bare exceptions for bad URLs and busy ports
            raise ValueError(f"cannot open MAVLink connection {url!r}: {exc}") from None
        self._port: Any = cast(Any, port)  # a pymavlink mavfile; None for a serial device (``self._serial``)
        self._datagram = url.startswith("udp")  # udpin:, udpout:, udpbcast:
        self.sent = 0
        self.received = 0
        udp = isinstance(self._port, mavutil.mavudp)
        self._sock: socket.socket | None = self._port.port if udp else None
        self._dest: tuple[str, int] | None = None  # udpout / udpbcast: the URL's address
        self._broadcast = bool(udp and self._port.broadcast)
        if udp and not self._port.udp_server:
            host, port = self._port.destination_addr
            try:
                self._dest = (socket.gethostbyname(host), int(port))
            except OSError as exc:
                self.close()
                raise ValueError(f"cannot open MAVLink connection {url!r}: {exc}") from None
        self.peer: tuple[str, int] | None = fixed
        self._peer_fixed = fixed is not None
        self._peer_heard_s = -math.inf
        own = wire.mav.srcSystem
        self._adopt = adopt if adopt is not None else (lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() != own)
        self.peer_timeout_s = peer_timeout_s
        self._counts = {"foreign_datagrams": 0, "unsent_no_peer": 0, "peer_changes": 0}

    @property
    def counters(self) -> dict[str, int]:
        """The parser's (``Wire.counters``) and, over UDP, ``foreign_datagrams`` (from other
        addresses than the peer's, dropped), ``unsent_no_peer`` (udpin before a peer was
        adopted) and ``peer_changes``; over serial ``serial_dropped`` (packets the saturated
        line could not take)."""
        serial = {"serial_dropped": self._serial.dropped} if self._serial is not None else {}
        return {**self.wire.counters, **self._counts, **serial}

    def send(self, msg: MavMessage) -> None:
        data = self.wire.pack(msg)
        if self._sock is not None:
            target = self.peer if self._dest is None or (self._broadcast and self.peer is not None) else self._dest
            if target is None:
                self._counts["unsent_no_peer"] += 1
                return
            try:
                self._sock.sendto(data, target)
            except OSError:
                return  # a closed peer, a full buffer: the next send may get through
            self._sent_packet(data)
            return
        try:
            if self._serial is not None:
                if not self._serial.write(data):
                    return  # the line is saturated: dropped whole, counted
            else:
                self._port.write(data)
        except OSError:
            return  # a closed peer, a device gone: the next send may find it again
        self._sent_packet(data)

    def poll(self, max_reads: int = 64) -> list[MavMessage]:
        """All messages that have arrived (never blocks): at most ``max_reads`` datagrams or reads."""
        if self._sock is not None:
            return self._poll_udp(self._sock, max_reads)
        out: list[MavMessage] = []
        for _ in range(max_reads):
            try:
                data = self._serial.read() if self._serial is not None else self._port.recv(65535)
            except OSError:  # nothing waiting (BlockingIOError), a refused or closed peer, a device gone
                break
            if not data:
                break
            out.extend(self._parsed(self.wire.parse(bytes(data), datagram=self._datagram)))
        return out

    def _poll_udp(self, sock: socket.socket, max_reads: int) -> list[MavMessage]:
        out: list[MavMessage] = []
        reads = foreign = 0
        while reads < max_reads and foreign < self.FOREIGN_READS_PER_POLL:
            try:
                data, addr = sock.recvfrom(65535)
            except OSError:  # nothing waiting (BlockingIOError), an ICMP error from a closed peer
                break
            addr = (addr[0], addr[1])
            if addr != self.peer and self.peer is not None and not self._may_replace_peer():
                foreign += 1
                self._counts["foreign_datagrams"] += 1
                continue  # dropped unparsed: a stranger's datagram costs a recvfrom, no more
            reads += 1
            msgs = self.wire.parse(data, datagram=True)
            if addr != self.peer:
                if not any(self._adopt(m) for m in msgs):
                    if self.peer is not None:  # the peer is silent, but this is not one to adopt either
                        self._counts["foreign_datagrams"] += 1
                        continue
                else:
                    self._counts["peer_changes"] += self.peer is not None
                    self.peer = addr
            if addr == self.peer and msgs:
                self._peer_heard_s = time.monotonic()
            out.extend(self._parsed(msgs))
        return out

    def _may_replace_peer(self) -> bool:
        return not self._peer_fixed and time.monotonic() - self._peer_heard_s > self.peer_timeout_s

    def close(self) -> None:
        if self._serial is not None:
            self._serial.close()
        with contextlib.suppress(Exception):
            self._port.close()


class MemoryEndpoint(_Transport):
    """One side of an in-process link: the same send/poll as ``MavConnection``."""

    def __init__(
        self, wire: Wire, outbox: collections.deque[bytes], inbox: collections.deque[bytes], tlog: TlogWriter | None = None
    ) -> None:
        self.wire = wire
        self._out = outbox
        self._in = inbox
        self.tlog = tlog
        self.sent = 0
        self.received = 0

    def send(self, msg: MavMessage) -> None:
        data = self.wire.pack(msg)
        self._out.append(data)
        self._sent_packet(data)

    @property
    def counters(self) -> dict[str, int]:
        """The parser's (``Wire.counters``)."""
        return self.wire.counters

    def send_bytes(self, data: bytes) -> None:
        """Raw bytes (for tests: garbage, forged packets)."""
        self._out.append(data)

    def poll(self, max_reads: int = 1 << 30) -> list[MavMessage]:
        out: list[MavMessage] = []
        while self._in and max_reads > 0:
            out.extend(self._parsed(self.wire.parse(self._in.popleft(), datagram=True)))
            max_reads -= 1
        return out

    def close(self) -> None:
        pass


class MemoryLink:
    """Two endpoints joined in memory: what one sends, the other polls."""

    def __init__(self, a: Wire, b: Wire) -> None:
        ab: collections.deque[bytes] = collections.deque()
        ba: collections.deque[bytes] = collections.deque()
        self.a = MemoryEndpoint(a, ab, ba)
        self.b = MemoryEndpoint(b, ba, ab)


class TlogWriter:
    """A MAVLink telemetry log: each record an 8-byte big-endian time (us) and a packet.

    The layout ``mavlogdump.py`` and ground stations read. Records are written as they
    come (both directions) with the wall clock, or a clock you give it (simulated time).

    Nothing here raises into the flight once the file is open: a write that fails (a full
    disk, an I/O error) stops the tlog; ``error`` says which file and errno, ``stopped_at_s``
    when (the clock's time), ``lost`` counts the records lost (those in the buffer then, and
    every one offered after). ``records`` counts those handed to the operating system.

    A flood cannot grow the file without bound: ``cap`` (``logguard.RateCap``) keeps per
    second of the clock at most ``PER_TYPE_PER_S`` packets of one message id from one sender
    and ``bytes_per_s`` bytes in all; what is over is counted by message name in
    ``cap.dropped`` (not written, not lost: the budget's choice). Both directions share it.
    """

    BUFFER_BYTES = 8192  # written to the OS in pieces of about this size (and at flush/close)
    BYTES_PER_S = 128 * 1024  # the cap over all packets: ~6x a PX4's full UDP stream; a flood measured 1.4 MB/s

    def __init__(self, path: str | Path, clock: Any = None, cap: RateCap | None = None) -> None:
        self.path = Path(path)
        self._fh = self.path.open("wb", buffering=0)  # the one OSError that raises: before the flight
        self._clock = clock if clock is not None else time.time
        self._lock = threading.Lock()  # MAVSDK's sender callback and our receiver thread both write
        self._buf = bytearray()
        self._buf_records = 0
        self.cap = cap if cap is not None else RateCap(bytes_per_s=self.BYTES_PER_S)
        self.records = 0
        self.lost = 0
        self.error: str | None = None
        self.stopped_at_s: float | None = None
        self._closed = False

    def write(self, packet: bytes | bytearray, t_s: float | None = None) -> None:
        t = self._clock() if t_s is None else t_s
        key, name = _packet_type(packet)
        with self._lock:
            if self._closed:
                return  # a late packet from a thread still winding down
            if not self.cap.allow(key, len(packet) + 8, t, name):
                return
            if self.error is not None:
                self.lost += 1
                return
            us = int(t * 1e6) if math.isfinite(t) and 0.0 <= t < 1.8e13 else 0  # a record, never an exception
            self._buf += struct.pack(">Q", us)
            self._buf += packet
            self._buf_records += 1
            if len(self._buf) >= self.BUFFER_BYTES:
                self._write_buffer(t)

    def write_stream(self, data: bytes, t_s: float | None = None) -> None:
        """Bytes that may hold several packets (a datagram): one record per packet."""
        for packet in split_packets(data):
            self.write(packet, t_s)

    def _write_buffer(self, t_s: float) -> None:
        """The buffer to the OS (the lock is held); a failure stops the tlog."""
        view = memoryview(self._buf)
        try:
            while view:
                n = self._fh.write(view)
                view = view[n or 0 :]
        except OSError as exc:
            view.release()
            self.error = f"{write_error(self.path, exc)}: the tlog stopped"
            self.stopped_at_s = t_s
            self.lost += self._buf_records
            with contextlib.suppress(OSError):
                self._fh.close()
            _log.error("%s; the flight goes on", self.error)
        else:
            view.release()
            self.records += self._buf_records
        self._buf.clear()
        self._buf_records = 0

    def flush(self) -> None:
        with self._lock:
            if not self._fh.closed and self._buf:
                self._write_buffer(self._clock())

    def close(self) -> None:
        with self._lock:
            self._closed = True
            if not self._fh.closed:
                if self._buf:
                    self._write_buffer(self._clock())
                with contextlib.suppress(OSError):
                    self._fh.close()

    def status(self) -> dict[str, Any]:
        """What the tlog holds and lost: ``ok``, ``error``, ``stopped_at_s``, ``records``,
        ``lost`` and the flood cap's ``capped`` (by message name)."""
        with self._lock:
            return {"ok": self.error is None, "error": self.error, "stopped_at_s": self.stopped_at_s,
                    "records": self.records, "lost": self.lost, "capped": dict(self.cap.dropped)}  # fmt: skip


def _packet_type(packet: bytes | bytearray) -> tuple[tuple[int, int, int], str]:
    """((message id, system, component), message name) from a MAVLink 1 or 2 header."""
    if len(packet) >= 10 and packet[0] == 0xFD:
        msgid, sysid, compid = packet[7] | packet[8] << 8 | packet[9] << 16, packet[5], packet[6]
    elif len(packet) >= 6 and packet[0] == 0xFE:
        msgid, sysid, compid = packet[5], packet[3], packet[4]
    else:
        return (-1, 0, 0), "not MAVLink"
    cls = mav.mavlink_map.get(msgid)
    return (msgid, sysid, compid), cls.msgname if cls is not None else f"msgid {msgid}"


def split_packets(data: bytes) -> list[bytes]:
    """Cut bytes into whole MAVLink 1/2 packets by their headers; bytes between packets and a
    truncated tail are dropped (the tlog is a record of what could be parsed, not of noise)."""
    out: list[bytes] = []
    i, n = 0, len(data)
    while i < n:
        stx = data[i]
        if stx == 0xFD and i + 3 <= n:
            size = 10 + data[i + 1] + 2 + (13 if data[i + 2] & 0x01 else 0)
        elif stx == 0xFE and i + 2 <= n:
            size = 6 + data[i + 1] + 2
        else:
            i += 1
            continue
        if i + size > n:
            break
        out.append(bytes(data[i : i + size]))
        i += size
    return out


def read_tlog(path: str | Path) -> list[tuple[float, MavMessage]]:
    """(time_s, message) of every record in a tlog, parsed with pymavlink's own reader."""
    conn = mavutil.mavlink_connection(str(path), dialect="common", notimestamps=False)
    out = []
    try:
        while True:
            m = conn.recv_match(blocking=False)
            if m is None:
                break
            if m.get_type() != "BAD_DATA":
                out.append((float(getattr(m, "_timestamp", math.nan)), m))
    finally:
        conn.close()
    return out


def message_names(msgs: Iterable[MavMessage]) -> list[str]:
    return [m.get_type() for m in msgs]
