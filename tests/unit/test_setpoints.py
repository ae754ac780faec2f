"""Setpoint codecs: typed setpoints to MAVLink and back, through real pymavlink encoding."""

from __future__ import annotations

import dataclasses
import math
import random
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mav  # the spec's constants, straight from the library

from avdm_common.mavwire import Wire
from avdm_common.setpoints import (
    AttitudeSetpoint,
    Rejection,
    Setpoint,
    SetpointRejected,
    VelocityBodySetpoint,
    VelocityNedSetpoint,
    from_msg,
    to_msg,
)

POSITION_IGNORED = (
    mav.POSITION_TARGET_TYPEMASK_X_IGNORE | mav.POSITION_TARGET_TYPEMASK_Y_IGNORE | mav.POSITION_TARGET_TYPEMASK_Z_IGNORE
)
ACCELERATION_IGNORED = (
    mav.POSITION_TARGET_TYPEMASK_AX_IGNORE | mav.POSITION_TARGET_TYPEMASK_AY_IGNORE | mav.POSITION_TARGET_TYPEMASK_AZ_IGNORE
)
YAW_IGNORE, YAW_RATE_IGNORE = mav.POSITION_TARGET_TYPEMASK_YAW_IGNORE, mav.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
RATES_IGNORED = (
    mav.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
    | mav.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
    | mav.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
)
H = 0.5**0.5


def over_the_wire(msg: Any) -> Any:
    """Encoded by the companion's wire, parsed by the vehicle's: what arrives."""
    (parsed,) = Wire(1, 1).parse(Wire(255, 191).pack(msg), datagram=True)
    return parsed


def same(a: Setpoint, b: object) -> bool:
    """Equal field by field, up to float32 on the wire (and deg -> rad -> deg)."""
    if type(a) is not type(b):
        return False

    def close(x: Any, y: Any) -> bool:
        if isinstance(x, tuple) and isinstance(y, tuple):
            return len(x) == len(y) and all(close(u, v) for u, v in zip(x, y, strict=True))
        if x is None or y is None:
            return x is y
        return bool(x == pytest.approx(y, rel=1e-6, abs=1e-6))

    return all(close(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))


ROUND_TRIPS = [
    VelocityNedSetpoint(0.0, 0.0, -0.5),  # the companion's climb-rate law today
    VelocityNedSetpoint(0.0, 0.0, 0.0),
    VelocityNedSetpoint(1.5, -2.25, 0.75),  # all three axes
    VelocityNedSetpoint(3.0, 0.0, -0.1, yaw_deg=90.0),
    VelocityNedSetpoint(3.0, 0.0, -0.1, yaw_deg=-135.0),
    VelocityNedSetpoint(0.0, 0.0, 0.2, yaw_rate_deg_s=30.0),
    VelocityNedSetpoint(0.5, 0.5, 0.0, yaw_deg=10.0, yaw_rate_deg_s=-5.0),
    VelocityNedSetpoint(None, None, 1.0),  # horizontal axes not controlled
    VelocityNedSetpoint(None, 0.25, -1.0, yaw_deg=0.0),
    VelocityBodySetpoint(2.0, -0.5, -0.3),
    VelocityBodySetpoint(2.0, None, 0.0, yaw_rate_deg_s=12.5),
    AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), 0.5),  # the companion's thrust law today
    AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), 0.0),  # thrust edges
    AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), 1.0),
    AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), 1.5),  # outside 0..1: carried as sent, the receiver clamps
    AttitudeSetpoint((0.5, 0.5, 0.5, 0.5), 0.62),
    AttitudeSetpoint((H, 0.0, 0.0, H), 0.4),  # 90 deg yaw
    AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), 0.7, (0.1, -0.2, 0.3)),
    AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), 0.7, (None, 0.25, None)),
    AttitudeSetpoint(None, 0.55, (0.0, 0.0, 1.0)),  # rates and thrust only
]


@pytest.mark.parametrize("setpoint", ROUND_TRIPS, ids=repr)
def test_that_a_setpoint_survives_the_round_trip_through_the_wire(setpoint: Setpoint) -> None:
    msg = to_msg(setpoint, 1, 1, time_boot_ms=1234)
    arrived = over_the_wire(msg)
    assert (arrived.target_system, arrived.target_component, arrived.time_boot_ms) == (1, 1, 1234)
    decoded = from_msg(arrived)
    assert same(setpoint, decoded), decoded


def test_that_the_vertical_only_velocity_mask_is_3527_as_mavlink_defines_it() -> None:
    msg = to_msg(VelocityNedSetpoint(0.0, 0.0, -0.5), 1, 1)
    assert msg.type_mask == POSITION_IGNORED | ACCELERATION_IGNORED | YAW_IGNORE | YAW_RATE_IGNORE == 3527 == 0b110111000111
    assert msg.coordinate_frame == mav.MAV_FRAME_LOCAL_NED
    assert to_msg(VelocityNedSetpoint(0.0, 0.0, 0.0, yaw_deg=0.0), 1, 1).type_mask == 2503  # what MAVSDK's VelocityNedYaw sends
    assert to_msg(VelocityNedSetpoint(0.0, 0.0, 0.0, yaw_rate_deg_s=1.0), 1, 1).type_mask == 3527 & ~YAW_RATE_IGNORE
    assert to_msg(VelocityNedSetpoint(None, 0.0, 0.0), 1, 1).type_mask == 3527 | mav.POSITION_TARGET_TYPEMASK_VX_IGNORE
    assert to_msg(VelocityNedSetpoint(0.0, None, 0.0), 1, 1).type_mask == 3527 | mav.POSITION_TARGET_TYPEMASK_VY_IGNORE
    assert to_msg(VelocityBodySetpoint(1.0, 0.0, 0.0), 1, 1).coordinate_frame == mav.MAV_FRAME_BODY_NED


def test_that_the_attitude_mask_ignores_exactly_what_is_not_given() -> None:
    assert to_msg(AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), 0.5), 1, 1).type_mask == RATES_IGNORED == 7
    with_rates = to_msg(AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), 0.5, (0.1, None, 0.2)), 1, 1)
    assert with_rates.type_mask == mav.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
    assert to_msg(AttitudeSetpoint(None, 0.5), 1, 1).type_mask == RATES_IGNORED | mav.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE


def test_that_the_companions_setpoints_keep_their_bytes() -> None:
    """What the session sent before the codec existed, byte for byte."""
    climb_m_s, thrust = 0.37, 0.55
    old_velocity = mav.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mav.MAV_FRAME_LOCAL_NED, 0b110111000111, 0.0, 0.0, 0.0, 0.0, 0.0, -climb_m_s, 0.0, 0.0, 0.0, 0.0, 0.0
    )
    old_attitude = mav.MAVLink_set_attitude_target_message(0, 1, 1, 0b111, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, thrust)
    new_velocity = to_msg(VelocityNedSetpoint(0.0, 0.0, -climb_m_s), 1, 1)
    new_attitude = to_msg(AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), thrust), 1, 1)
    assert Wire(255, 191).pack(new_velocity) == Wire(255, 191).pack(old_velocity)
    assert Wire(255, 191).pack(new_attitude) == Wire(255, 191).pack(old_attitude)


@pytest.mark.parametrize(
    ("frame", "kind"),
    [
        (mav.MAV_FRAME_LOCAL_NED, VelocityNedSetpoint),
        (mav.MAV_FRAME_LOCAL_OFFSET_NED, VelocityNedSetpoint),  # velocities along north-east-down
        (mav.MAV_FRAME_BODY_NED, VelocityBodySetpoint),  # velocities in the body frame (FRD)
        (mav.MAV_FRAME_BODY_OFFSET_NED, VelocityBodySetpoint),
    ],
)
def test_that_the_four_velocity_frames_decode_with_their_axes(frame: int, kind: type) -> None:
    msg = mav.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, 3527, 9, 9, 9, 1.0, 2.0, 3.0, 9, 9, 9, 0, 0)
    sp = from_msg(over_the_wire(msg))
    assert type(sp) is kind and dataclasses.astuple(sp) == (1.0, 2.0, 3.0, None, None)


def position_target(frame: int = mav.MAV_FRAME_LOCAL_NED, mask: int = 3527, vz: float = 0.5) -> Any:
    return mav.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, 0, 0, 0, 0, 0, vz, 0, 0, 0, 0, 0)


def attitude_target(mask: int = 7, thrust: float = 0.5) -> Any:
    return mav.MAVLink_set_attitude_target_message(0, 1, 1, mask, [1, 0, 0, 0], 0, 0, 0, thrust)


REJECTED = [
    (position_target(frame=mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT), Rejection.FRAME,
     "SET_POSITION_TARGET_LOCAL_NED frame 6 not supported"),
    (position_target(frame=mav.MAV_FRAME_BODY_FRD), Rejection.FRAME, "SET_POSITION_TARGET_LOCAL_NED frame 12 not supported"),
    (position_target(mask=0b110111111000), Rejection.TYPE_MASK,  # a position
     "SET_POSITION_TARGET_LOCAL_NED type_mask 3576 not supported (velocity only)"),
    (position_target(mask=3527 & ~mav.POSITION_TARGET_TYPEMASK_AZ_IGNORE), Rejection.TYPE_MASK,  # an acceleration
     "SET_POSITION_TARGET_LOCAL_NED type_mask 3271 not supported (velocity only)"),
    (position_target(mask=3527 | mav.POSITION_TARGET_TYPEMASK_FORCE_SET), Rejection.TYPE_MASK,  # a force
     "SET_POSITION_TARGET_LOCAL_NED type_mask 4039 not supported (velocity only)"),
    (position_target(mask=3527 | mav.POSITION_TARGET_TYPEMASK_VZ_IGNORE), Rejection.TYPE_MASK,  # no vertical velocity
     "SET_POSITION_TARGET_LOCAL_NED type_mask 3559 not supported (velocity only)"),
    (position_target(vz=math.nan), Rejection.NOT_FINITE, "SET_POSITION_TARGET_LOCAL_NED vz not finite"),
    (position_target(vz=-math.inf), Rejection.NOT_FINITE, "SET_POSITION_TARGET_LOCAL_NED vz not finite"),
    (attitude_target(mask=7 | mav.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE), Rejection.TYPE_MASK,
     "SET_ATTITUDE_TARGET type_mask 71 not supported (needs thrust)"),
    (attitude_target(mask=7 | 32), Rejection.TYPE_MASK, "SET_ATTITUDE_TARGET type_mask 39 not supported (needs thrust)"),
    (attitude_target(thrust=math.nan), Rejection.NOT_FINITE, "SET_ATTITUDE_TARGET thrust not finite"),
    (attitude_target(thrust=math.inf), Rejection.NOT_FINITE, "SET_ATTITUDE_TARGET thrust not finite"),
    (mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3), Rejection.NOT_A_SETPOINT, "HEARTBEAT is not a setpoint"),
]  # fmt: skip


@pytest.mark.parametrize(("msg", "reason", "text"), REJECTED, ids=[t for _, _, t in REJECTED])
def test_that_what_the_autopilot_does_not_fly_is_rejected_with_its_reason(msg: Any, reason: Rejection, text: str) -> None:
    rejected = from_msg(over_the_wire(msg))
    assert rejected == SetpointRejected(reason, text) and str(rejected) == text


def test_that_non_finite_optional_fields_decode_as_not_controlled() -> None:
    msg = mav.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mav.MAV_FRAME_LOCAL_NED, 3527 & ~YAW_IGNORE & ~YAW_RATE_IGNORE, 0, 0, 0, math.nan, 1.0, 0.5, 0, 0, 0,
        math.inf, math.nan,
    )  # fmt: skip
    assert from_msg(over_the_wire(msg)) == VelocityNedSetpoint(None, 1.0, 0.5, None, None)
    att = mav.MAVLink_set_attitude_target_message(0, 1, 1, 0, [math.nan, 0, 0, 0], 0.5, math.nan, 0.25, 0.3)
    sp = from_msg(over_the_wire(att))
    assert isinstance(sp, AttitudeSetpoint) and sp.q_wxyz is None and sp.body_rates_rad_s == (0.5, None, 0.25)


def test_that_ignored_fields_are_not_decoded_whatever_they_hold() -> None:
    msg = mav.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 3527, 5, 6, 7, 1.0, 2.0, 0.5, 8, 9, 10, 1.5, 0.5)
    assert from_msg(over_the_wire(msg)) == VelocityNedSetpoint(1.0, 2.0, 0.5)  # yaw and yaw rate ignored by the mask
    att = mav.MAVLink_set_attitude_target_message(0, 1, 1, 7 | 128, [0.5, 0.5, 0.5, 0.5], 1, 2, 3, 0.3)
    assert same(AttitudeSetpoint(None, 0.3), from_msg(over_the_wire(att)))


class Fake:
    """A message-like object with what a test gives it."""

    def __init__(self, kind: Any, **fields: Any) -> None:
        self.kind = kind
        self.__dict__.update(fields)

    def get_type(self) -> Any:
        return self.kind


GARBAGE = [
    object(),
    None,
    42,
    Fake("SET_ATTITUDE_TARGET"),  # no fields at all
    Fake("SET_POSITION_TARGET_LOCAL_NED", type_mask="3527", coordinate_frame=1, vz=0.5),
    Fake("SET_POSITION_TARGET_LOCAL_NED", type_mask=3527, coordinate_frame=1, vz="0.5"),
    Fake("SET_ATTITUDE_TARGET", type_mask=7, thrust=0.5, q=[1, 0, 0]),  # a three-component quaternion
    Fake("SET_ATTITUDE_TARGET", type_mask=7, thrust=0.5, q=None),
    Fake(["not", "a", "name"]),
]


@pytest.mark.parametrize("garbage", GARBAGE, ids=repr)
def test_that_garbage_is_rejected_and_never_raises(garbage: Any) -> None:
    rejected = from_msg(garbage)
    assert isinstance(rejected, SetpointRejected) and rejected.reason in set(Rejection)


def test_that_random_field_values_never_make_from_msg_raise_and_what_decodes_re_encodes() -> None:
    rnd = random.Random(7)

    def value() -> float:
        return rnd.choice([math.nan, math.inf, -math.inf, 0.0, -0.0, 3e38, rnd.uniform(-50.0, 50.0)])

    accepted = 0
    for _ in range(2000):
        if rnd.random() < 0.5:
            frame = rnd.choice([1, 7, 8, 9, rnd.randrange(256)])
            mask = rnd.choice([3527, 2503, rnd.randrange(1 << 16)])
            msg = mav.MAVLink_set_position_target_local_ned_message(
                rnd.randrange(1 << 32), 1, 1, frame, mask, *(value() for _ in range(11))
            )
        else:
            msg = mav.MAVLink_set_attitude_target_message(
                0, 1, 1, rnd.choice([7, 0, rnd.randrange(256)]), [value() for _ in range(4)], value(), value(), value(), value()
            )
        sp = from_msg(over_the_wire(msg))
        assert isinstance(sp, VelocityNedSetpoint | VelocityBodySetpoint | AttitudeSetpoint | SetpointRejected)
        if not isinstance(sp, SetpointRejected):
            accepted += 1
            assert same(sp, from_msg(over_the_wire(to_msg(sp, 1, 1))))
    assert accepted > 300


def test_that_a_malformed_setpoint_cannot_be_built_and_unrecognised_values_cannot_be_sent() -> None:
    with pytest.raises(ValueError, match="q_wxyz"):
        AttitudeSetpoint((1.0, 0.0, 0.0), 0.5)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="body_rates_rad_s"):
        AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), 0.5, (0.1, 0.2))  # type: ignore[arg-type]
    assert AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), 0.5, (None, None, None)).body_rates_rad_s is None
    with pytest.raises(TypeError, match="not a setpoint"):
        to_msg((0.0, 0.0, 0.5), 1, 1)  # type: ignore[arg-type]
