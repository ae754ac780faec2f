"""Offboard setpoints as typed values, with their MAVLink codecs beside them.

One frozen dataclass per setpoint, units and frames in the names, and ``to_msg`` /
``from_msg`` next to them (as MAVSDK-Python's ``offboard.py`` keeps ``VelocityNedYaw(north_m_s,
east_m_s, down_m_s, yaw_deg)`` next to its ``translate_to_rpc`` / ``translate_from_rpc``). Both
sides of the link encode and decode here: the companion's session sends ``to_msg(...)``, the
simulated autopilot flies ``from_msg(msg)``. The target ids are not part of a setpoint:
``to_msg`` takes them and a receiver checks them itself.

Wire format
-----------
``VelocityNedSetpoint`` -- SET_POSITION_TARGET_LOCAL_NED (#84), ``coordinate_frame``
MAV_FRAME_LOCAL_NED (1): ``vx, vy, vz`` = north, east, down in m/s; ``yaw`` in rad (0 north,
clockwise positive), ``yaw_rate`` in rad/s. ``type_mask`` (POSITION_TARGET_TYPEMASK bits):
position (X, Y, Z: 1, 2, 4) and acceleration (AX, AY, AZ: 64, 128, 256) always ignored, FORCE_SET
(512) clear; VX (8) / VY (16) ignored when north / east is None; YAW (1024) / YAW_RATE (2048)
ignored when None. Ignored fields go out as 0. The vertical-only setpoint with neither yaw nor
yaw rate has mask 0b1101_1100_0111 = 3527 (what ArduPilot documents; PX4 takes it too); with
a yaw it is 2503 (what MAVSDK's VelocityNedYaw sends).

``VelocityBodySetpoint`` -- the same message in MAV_FRAME_BODY_NED (8), whose velocities MAVLink
defines in the body frame (forward, right, down: FRD).

``AttitudeSetpoint`` -- SET_ATTITUDE_TARGET (#82): ``q`` (w, x, y, z) body to NED, body
roll/pitch/yaw rates in rad/s, ``thrust`` normalised collective thrust 0..1. ``type_mask``
(ATTITUDE_TARGET_TYPEMASK bits): the rate's ignore bit (1, 2, 4) for each rate that is None
(all three when ``body_rates_rad_s`` is None), ATTITUDE_IGNORE (128) when ``q_wxyz`` is None;
ignored fields go out as the identity quaternion and 0 rad/s. Attitude and thrust: mask 7.

Decoding (``from_msg``): what the simulated autopilot accepts
----------------------------------------------------------
- SET_POSITION_TARGET_LOCAL_NED in LOCAL_NED or LOCAL_OFFSET_NED (velocity axes north-east-down)
  gives a ``VelocityNedSetpoint``; in BODY_NED or BODY_OFFSET_NED (velocity in FRD, as MAVLink
  defines those frames for velocities) a ``VelocityBodySetpoint``; any other frame: FRAME.
- The mask must ask for velocity only: position and acceleration ignored, FORCE_SET clear, vz
  used (else TYPE_MASK); vx, vy, yaw and yaw rate may be ignored.
- vz must be finite (else NOT_FINITE). A non-finite vx, vy, yaw or yaw rate decodes as None, not
  controlled, as PX4 treats a NaN in a setpoint.
- SET_ATTITUDE_TARGET must use the thrust (THROTTLE_IGNORE 64 and THRUST_BODY_SET 32 clear, else
  TYPE_MASK), and the thrust must be finite (else NOT_FINITE). It decodes as sent: receivers
  clamp it to 0..1. ``q_wxyz`` is None when ignored or not finite; each rate likewise.
- Anything else (another message, a malformed one) is NOT_A_SETPOINT. ``from_msg`` never raises.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any

from avdm_common.mavwire import MavMessage, mav

__all__ = [
    "ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET", "AttitudeSetpoint", "BodyRates", "Rejection", "Setpoint", "SetpointRejected",
    "VelocityBodySetpoint", "VelocityNedSetpoint", "from_msg", "to_msg",
]  # fmt: skip

ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET = 32  # newer MAVLink; not in pymavlink 2.4.50's common dialect
_POSITION_IGNORED = (
    mav.POSITION_TARGET_TYPEMASK_X_IGNORE | mav.POSITION_TARGET_TYPEMASK_Y_IGNORE | mav.POSITION_TARGET_TYPEMASK_Z_IGNORE
)
_ACCELERATION_IGNORED = (
    mav.POSITION_TARGET_TYPEMASK_AX_IGNORE | mav.POSITION_TARGET_TYPEMASK_AY_IGNORE | mav.POSITION_TARGET_TYPEMASK_AZ_IGNORE
)
_VX, _VY, _VZ = (
    mav.POSITION_TARGET_TYPEMASK_VX_IGNORE, mav.POSITION_TARGET_TYPEMASK_VY_IGNORE, mav.POSITION_TARGET_TYPEMASK_VZ_IGNORE,
)  # fmt: skip
_FORCE = mav.POSITION_TARGET_TYPEMASK_FORCE_SET
_YAW, _YAW_RATE = mav.POSITION_TARGET_TYPEMASK_YAW_IGNORE, mav.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
_RATE_BITS = (
    mav.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE,
    mav.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE,
    mav.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE,
)
_NO_THRUST = mav.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE | ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET
_ATTITUDE = mav.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
_NED_FRAMES = (mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_LOCAL_OFFSET_NED)
_BODY_FRAMES = (mav.MAV_FRAME_BODY_NED, mav.MAV_FRAME_BODY_OFFSET_NED)
_IDENTITY_Q = (1.0, 0.0, 0.0, 0.0)

BodyRates = tuple[float | None, float | None, float | None]  # roll, pitch, yaw in rad/s; None: not controlled


@dataclass(frozen=True, slots=True)
class VelocityNedSetpoint:
    """A velocity in the local north-east-down frame (m/s, down positive), with a heading (deg,
    clockwise from north) or a yaw rate (deg/s) if given. None: that axis is not controlled
    (the vertical axis always is)."""

    north_m_s: float | None
    east_m_s: float | None
    down_m_s: float
    yaw_deg: float | None = None
    yaw_rate_deg_s: float | None = None


@dataclass(frozen=True, slots=True)
class VelocityBodySetpoint:
    """A velocity in the body frame (forward, right, down: FRD; m/s), with a yaw (deg) or a yaw
    rate (deg/s) if given. None: that axis is not controlled (the vertical axis always is)."""

    forward_m_s: float | None
    right_m_s: float | None
    down_m_s: float
    yaw_deg: float | None = None
    yaw_rate_deg_s: float | None = None


@dataclass(frozen=True, slots=True)
class AttitudeSetpoint:
    """An attitude (quaternion w, x, y, z, body to NED) and a normalised collective thrust
    (0..1 by MAVLink; kept as given, receivers clamp), with body rates (rad/s) if given.
    ``q_wxyz`` None: the attitude is not controlled. Rates that are all None become None."""

    q_wxyz: tuple[float, float, float, float] | None
    thrust_norm: float
    body_rates_rad_s: BodyRates | None = None

    def __post_init__(self) -> None:
        if self.q_wxyz is not None:
            if len(self.q_wxyz) != 4:
                raise ValueError(f"q_wxyz: a quaternion has 4 components (w, x, y, z), got {self.q_wxyz!r}")
            object.__setattr__(self, "q_wxyz", tuple(self.q_wxyz))
        rates = self.body_rates_rad_s
        if rates is not None:
            if len(rates) != 3:
                raise ValueError(f"body_rates_rad_s: (roll, pitch, yaw) in rad/s, got {rates!r}")
            object.__setattr__(self, "body_rates_rad_s", None if all(r is None for r in rates) else tuple(rates))


Setpoint = VelocityNedSetpoint | VelocityBodySetpoint | AttitudeSetpoint


class Rejection(enum.StrEnum):
    """Why a message is not a setpoint the autopilot flies."""

    NOT_A_SETPOINT = "not-a-setpoint"  # another message, or a malformed one
    FRAME = "frame"  # a coordinate frame other than the velocity frames above
    TYPE_MASK = "type-mask"  # position, acceleration or force; no vertical velocity; no thrust
    NOT_FINITE = "not-finite"  # vz or thrust NaN or infinite


@dataclass(frozen=True, slots=True)
class SetpointRejected:
    reason: Rejection
    text: str  # names the message and what is wrong: "SET_ATTITUDE_TARGET thrust not finite"

    def __str__(self) -> str:
        return self.text


# -- encoding ----------------------------------------------------------------------------


def to_msg(setpoint: Setpoint, target_system: int, target_component: int, time_boot_ms: int = 0) -> MavMessage:
    """The MAVLink message of a setpoint (see the module docstring for fields and masks)."""
    if isinstance(setpoint, AttitudeSetpoint):
        return _attitude_msg(setpoint, target_system, target_component, time_boot_ms)
    if isinstance(setpoint, VelocityNedSetpoint):
        frame, x_m_s, y_m_s = mav.MAV_FRAME_LOCAL_NED, setpoint.north_m_s, setpoint.east_m_s
    elif isinstance(setpoint, VelocityBodySetpoint):
        frame, x_m_s, y_m_s = mav.MAV_FRAME_BODY_NED, setpoint.forward_m_s, setpoint.right_m_s
    else:
        raise TypeError(f"not a setpoint: {setpoint!r}")
    yaw_deg, yaw_rate_deg_s = setpoint.yaw_deg, setpoint.yaw_rate_deg_s
    mask = _POSITION_IGNORED | _ACCELERATION_IGNORED
    mask |= (_VX if x_m_s is None else 0) | (_VY if y_m_s is None else 0)
    mask |= (_YAW if yaw_deg is None else 0) | (_YAW_RATE if yaw_rate_deg_s is None else 0)
    return mav.MAVLink_set_position_target_local_ned_message(
        time_boot_ms, target_system, target_component, frame, mask,
        0.0, 0.0, 0.0, _or_0(x_m_s), _or_0(y_m_s), setpoint.down_m_s, 0.0, 0.0, 0.0,
        0.0 if yaw_deg is None else math.radians(yaw_deg), 0.0 if yaw_rate_deg_s is None else math.radians(yaw_rate_deg_s),
    )  # fmt: skip


def _attitude_msg(sp: AttitudeSetpoint, target_system: int, target_component: int, time_boot_ms: int) -> MavMessage:
    rates = sp.body_rates_rad_s or (None, None, None)
    mask = (_ATTITUDE if sp.q_wxyz is None else 0) | sum(bit for bit, r in zip(_RATE_BITS, rates, strict=True) if r is None)
    q = list(_IDENTITY_Q if sp.q_wxyz is None else sp.q_wxyz)
    return mav.MAVLink_set_attitude_target_message(
        time_boot_ms, target_system, target_component, mask, q, *(_or_0(r) for r in rates), sp.thrust_norm
    )


def _or_0(value: float | None) -> float:
    return 0.0 if value is None else value


# -- decoding ----------------------------------------------------------------------------


def from_msg(msg: MavMessage) -> Setpoint | SetpointRejected:
    """The setpoint a message asks for, or why it is not one the autopilot flies. Never raises."""
    try:
        kind = msg.get_type()
        if kind == "SET_POSITION_TARGET_LOCAL_NED":
            return _velocity_from(msg)
        if kind == "SET_ATTITUDE_TARGET":
            return _attitude_from(msg)
        return SetpointRejected(Rejection.NOT_A_SETPOINT, f"{kind} is not a setpoint")
    except Exception as exc:  # garbage (missing fields, wrong types) is a rejection, never an error
        return SetpointRejected(Rejection.NOT_A_SETPOINT, f"not a setpoint message ({type(exc).__name__})")


def _velocity_from(msg: MavMessage) -> Setpoint | SetpointRejected:
    name, mask, frame = "SET_POSITION_TARGET_LOCAL_NED", msg.type_mask, msg.coordinate_frame
    if frame not in _NED_FRAMES and frame not in _BODY_FRAMES:
        return SetpointRejected(Rejection.FRAME, f"{name} frame {frame} not supported")
    velocity_only = (mask & _POSITION_IGNORED == _POSITION_IGNORED and mask & _ACCELERATION_IGNORED == _ACCELERATION_IGNORED
                     and not mask & _VZ and not mask & _FORCE)  # fmt: skip
    if not velocity_only:
        return SetpointRejected(Rejection.TYPE_MASK, f"{name} type_mask {mask} not supported (velocity only)")
    if not _finite(msg.vz):
        return SetpointRejected(Rejection.NOT_FINITE, f"{name} vz not finite")
    x_m_s, y_m_s, down_m_s = _used(msg.vx, mask & _VX), _used(msg.vy, mask & _VY), float(msg.vz)
    yaw_rad, yaw_rate_rad_s = _used(msg.yaw, mask & _YAW), _used(msg.yaw_rate, mask & _YAW_RATE)
    yaw_deg = None if yaw_rad is None else math.degrees(yaw_rad)
    yaw_rate_deg_s = None if yaw_rate_rad_s is None else math.degrees(yaw_rate_rad_s)
    if frame in _BODY_FRAMES:
        return VelocityBodySetpoint(x_m_s, y_m_s, down_m_s, yaw_deg, yaw_rate_deg_s)
    return VelocityNedSetpoint(x_m_s, y_m_s, down_m_s, yaw_deg, yaw_rate_deg_s)


def _attitude_from(msg: MavMessage) -> Setpoint | SetpointRejected:
    name, mask = "SET_ATTITUDE_TARGET", msg.type_mask
    if mask & _NO_THRUST:
        return SetpointRejected(Rejection.TYPE_MASK, f"{name} type_mask {mask} not supported (needs thrust)")
    if not _finite(msg.thrust):
        return SetpointRejected(Rejection.NOT_FINITE, f"{name} thrust not finite")
    w, x, y, z = msg.q
    q_wxyz = None if mask & _ATTITUDE or not all(_finite(c) for c in (w, x, y, z)) else (float(w), float(x), float(y), float(z))
    roll, pitch, yaw = _RATE_BITS
    rates = (
        _used(msg.body_roll_rate, mask & roll),
        _used(msg.body_pitch_rate, mask & pitch),
        _used(msg.body_yaw_rate, mask & yaw),
    )
    return AttitudeSetpoint(q_wxyz, float(msg.thrust), rates)


def _finite(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _used(value: Any, ignored: int) -> float | None:
    """A field the mask does not ignore and that is finite; else None (not controlled)."""
    return None if ignored or not _finite(value) else float(value)
