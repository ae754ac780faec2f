"""The simulated vehicle's MAVLink personality, through real pymavlink encoding.

Every message goes from a ground-station ``Wire`` over a ``MemoryLink`` to the endpoint and
back, so what is tested is what a companion (MAVSDK, pymavlink) would see on the wire. The
endpoint drives the real PX4-like cascade (``sim_bridge.flight_control.FlightController``);
what it was told is read from the controller's setpoints, what it does from one
``VehicleEndpoint.actuate`` step (the thrust, the moments, the controller's ``status``).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import struct
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mav  # the ground station's side: the real library

from avdm_common.errors import ConfigError
from avdm_common.mavwire import (
    APM_GUIDED,
    APM_LAND,
    APM_LOITER,
    PX4_MAIN_AUTO,
    PX4_MAIN_OFFBOARD,
    PX4_SUB_AUTO_LOITER,
    MemoryLink,
    Wire,
    px4_custom_mode,
    px4_mode_parts,
)
from avdm_common.setpoints import AttitudeSetpoint, VelocityBodySetpoint, VelocityNedSetpoint
from sim_bridge.flight_control import (
    SETPOINT_TIMEOUT_S,
    ControlStatus,
    FlightController,
    Mode,
    MulticopterConfig,
    euler_from_quaternion,
    quaternion_from_euler,
)
from sim_bridge.mavlink_vehicle import EndpointConfig, Personality, VehicleEndpoint
from sim_bridge.rigid_body import Actuators, VehicleState

PX4, APM = Personality.PX4, Personality.ARDUPILOT
GCS_SYS, GCS_COMP = 245, 190  # MAVSDK's own ids
VELOCITY_MASK_MAVSDK, VELOCITY_MASK_APM, ATTITUDE_THRUST_MASK = 2503, 3527, 7  # 2503: velocity and yaw; 3527: velocity
YAW_RATE_MASK = 1479  # velocity and yaw rate (yaw ignored)
MASS_KG, G, SKID_M = 1.0, 9.81, 0.05
HOVER_N = MulticopterConfig().mpc_thr_hover * MulticopterConfig().max_thrust_n  # the weight: 0.5 * 19.62 N
NO_THRUST = Actuators(0.0, (0.0, 0.0, 0.0))
LEVEL = (1.0, 0.0, 0.0, 0.0)
HOLD = px4_custom_mode(PX4_MAIN_AUTO, PX4_SUB_AUTO_LOITER)
OFFBOARD = px4_custom_mode(PX4_MAIN_OFFBOARD)
CUSTOM = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
CONTROL_DT_S = 1.0 / MulticopterConfig().rate_hz
TAKEOFF_ACCEPT_M = 0.1  # the personality's "takeoff complete" distance (mavlink_vehicle.TAKEOFF_ACCEPT_M)


def make_state(t_s: float = 0.0, altitude_m: float = 5.0, terrain_m: float = 0.0, **kw: Any) -> VehicleState:
    agl = altitude_m - terrain_m
    fields = {"x_m": 0.0, "vz_up_m_s": 0.0, "vx_m_s": 0.0, "ground_contact": agl <= SKID_M} | kw
    return VehicleState(t_s=t_s, altitude_m=altitude_m, terrain_m=terrain_m, agl_m=agl, **fields)


class Rig:
    """An endpoint, a real flight controller, a ground station on the other end of a MemoryLink."""

    def __init__(
        self,
        personality: Personality = PX4,
        state: VehicleState | None = None,
        autopilot: MulticopterConfig | None = None,
        **config: Any,
    ) -> None:
        self.fc = FlightController(autopilot or MulticopterConfig())
        self.state = state if state is not None else make_state()
        self.ep = VehicleEndpoint(EndpointConfig(personality=personality, **config), self.fc, self.state)
        self.link = MemoryLink(Wire(1, 1), Wire(GCS_SYS, GCS_COMP))
        self.t = 0.0

    def send(self, msg: Any) -> list[Any]:
        """One message from the ground station; the replies it receives."""
        self.link.b.send(msg)
        return self.deliver()

    def deliver(self) -> list[Any]:
        for m in self.link.a.poll():
            for r in self.ep.handle(m, self.t, self.state):
                self.link.a.send(r)
        return self.link.b.poll()

    def tick(self) -> list[Any]:
        for m in self.ep.tick(self.t, self.state):
            self.link.a.send(m)
        return self.link.b.poll()

    def run(self, seconds: float, dt: float = 0.01, fly: bool = False, each: Any = None) -> list[Any]:
        """Tick for ``seconds``; with ``fly``, move the vehicle vertically by the rotors' thrust (see ``step``)."""
        out: list[Any] = []
        for _ in range(round(seconds / dt)):
            self.t += dt
            if fly:
                self.state = step(self.state, self.ep.actuate(self.state, dt).thrust_n, dt)
            if each is not None:
                out += each(self)
            out += self.tick()
        return out

    def flown(self, state: VehicleState | None = None, dt_s: float = CONTROL_DT_S) -> tuple[Actuators, ControlStatus]:
        """One controller step from ``state`` (the rig's by default): the command and what it computed."""
        act = self.ep.actuate(state if state is not None else self.state, dt_s)
        return act, self.fc.status

    def command(self, command: int, *params: float, target: tuple[int, int] = (1, 1)) -> Any:
        p = [*params, *([0.0] * (7 - len(params)))]
        replies = self.send(mav.MAVLink_command_long_message(*target, command, 0, *p))
        acks = [r for r in replies if r.get_type() == "COMMAND_ACK"]
        assert len(acks) <= 1
        return acks[0] if acks else None

    def velocity(
        self,
        vz_down_m_s: float,
        mask: int = VELOCITY_MASK_MAVSDK,
        frame: int = mav.MAV_FRAME_LOCAL_NED,
        vx: float = 0.0,
        vy: float = 0.0,
        yaw_rad: float = 0.0,
        yaw_rate_rad_s: float = 0.0,
    ) -> list[Any]:
        return self.send(
            mav.MAVLink_set_position_target_local_ned_message(
                0, 1, 1, frame, mask, 0, 0, 0, vx, vy, vz_down_m_s, 0, 0, 0, yaw_rad, yaw_rate_rad_s
            )
        )

    def thrust(self, thrust: float, mask: int = ATTITUDE_THRUST_MASK, q: tuple[float, ...] = LEVEL) -> list[Any]:
        return self.send(mav.MAVLink_set_attitude_target_message(0, 1, 1, mask, list(q), 0, 0, 0, thrust))

    def set_mode(self, main: int, sub: int = 0) -> Any:
        return self.command(mav.MAV_CMD_DO_SET_MODE, CUSTOM, main, sub)

    def stream_setpoints(self, seconds: float, hz: float, vz_down_m_s: float = -0.5) -> None:
        """Setpoints from now for ``seconds`` at ``hz``, ending at the time of the last one."""
        n = round(seconds * hz)
        t0 = self.t
        for k in range(n + 1):
            self.t = t0 + k / hz
            self.velocity(vz_down_m_s)

    def offboard(self) -> None:
        """PX4 into OFFBOARD (after a setpoint, as it demands), ArduPilot into GUIDED."""
        if self.ep.config.personality is PX4:
            self.velocity(-0.5)
            assert self.set_mode(PX4_MAIN_OFFBOARD).result == mav.MAV_RESULT_ACCEPTED
        else:
            assert self.set_mode(APM_GUIDED).result == mav.MAV_RESULT_ACCEPTED

    def param_set(self, name: str, value: float, param_type: int = mav.MAV_PARAM_TYPE_REAL32) -> list[Any]:
        return self.send(mav.MAVLink_param_set_message(1, 1, name.encode(), value, param_type))


def step(s: VehicleState, lift_n: float, dt: float) -> VehicleState:
    """The rig's vehicle: a vertical point mass (m dv/dt = T - m g, explicit Euler) resting on
    skids, lifted by the rotors' collective thrust ``lift_n`` as if it were vertical. The tilt
    and the moments the controller commands are ignored (the state stays level, with no
    horizontal motion): this tests the personality's vertical behaviour (takeoff, land, hold),
    not the rigid body."""
    vz = s.vz_up_m_s + (lift_n - MASS_KG * G) / MASS_KG * dt
    alt = s.altitude_m + vz * dt
    floor = s.terrain_m + SKID_M
    if alt <= floor:  # resting on the skids
        alt, vz = floor, max(0.0, vz)
    return dataclasses.replace(
        s, t_s=s.t_s + dt, altitude_m=alt, vz_up_m_s=vz, agl_m=alt - s.terrain_m, ground_contact=alt <= floor + 1e-9
    )


def of_type(msgs: list[Any], name: str) -> list[Any]:
    return [m for m in msgs if m.get_type() == name]


def ground_rig(personality: Personality = PX4, **config: Any) -> Rig:
    return Rig(personality, state=make_state(altitude_m=SKID_M), start_armed=False, **config)


def fly_takeoff(rig: Rig, seconds: float) -> tuple[float, list[Any]]:
    """Fly ``seconds`` (stepping 10 ms): the altitude when the takeoff completed (NaN if it did
    not) and the messages sent."""
    done: list[float] = []

    def watch(r: Rig) -> list[Any]:
        if not done and "takeoff complete" in [e for _, e in r.ep.events]:
            done.append(r.state.altitude_m)
        return []

    msgs = rig.run(seconds, fly=True, each=watch)
    return (done[0] if done else math.nan), msgs


def f32(x: float) -> float:
    """``x`` as it travels in a MAVLink float field."""
    return float(struct.unpack("<f", struct.pack("<f", x))[0])


def yaw_of(q: tuple[float, float, float, float]) -> float:
    return euler_from_quaternion(q)[2]


def pitch_of(q: tuple[float, float, float, float]) -> float:
    return euler_from_quaternion(q)[1]


# -- heartbeat -------------------------------------------------------------------------


def test_that_the_px4_heartbeat_shows_an_armed_quadrotor_in_hold_at_2_hz() -> None:
    rig = Rig(PX4)
    beats = of_type(rig.run(10.0), "HEARTBEAT")
    assert len(beats) == 20
    hb = beats[-1]
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
    assert hb.type == mav.MAV_TYPE_QUADROTOR and hb.autopilot == mav.MAV_AUTOPILOT_PX4
    auto = mav.MAV_MODE_FLAG_AUTO_ENABLED | mav.MAV_MODE_FLAG_STABILIZE_ENABLED | mav.MAV_MODE_FLAG_GUIDED_ENABLED
    assert hb.base_mode == CUSTOM | auto | mav.MAV_MODE_FLAG_SAFETY_ARMED  # PX4's auto_mode_flags in Hold (AUTO_LOITER)
    assert hb.custom_mode == HOLD and px4_mode_parts(hb.custom_mode) == (4, 3)
    assert hb.system_status == mav.MAV_STATE_ACTIVE
    assert rig.ep.mode_name == "HOLD" and rig.ep.custom_mode == HOLD
    assert rig.fc.armed and rig.fc.mode is Mode.HOLD  # the controller is armed and holding too


def test_that_the_ardupilot_heartbeat_shows_loiter_with_its_base_mode_flags() -> None:
    rig = Rig(APM, heartbeat_hz=1.0)
    beats = of_type(rig.run(10.0), "HEARTBEAT")
    assert len(beats) == 10
    hb = beats[-1]
    assert hb.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.custom_mode == APM_LOITER
    flags = mav.MAV_MODE_FLAG_STABILIZE_ENABLED | mav.MAV_MODE_FLAG_GUIDED_ENABLED | mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    assert hb.base_mode == CUSTOM | flags | mav.MAV_MODE_FLAG_SAFETY_ARMED


def test_that_a_ground_start_is_disarmed_on_standby_with_the_motors_off() -> None:
    rig = ground_rig()
    hb = of_type(rig.run(1.0), "HEARTBEAT")[-1]
    assert not hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED and hb.system_status == mav.MAV_STATE_STANDBY
    assert rig.ep.actuate(rig.state, 0.01) == NO_THRUST and not rig.fc.armed
    assert rig.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mav.MAV_RESULT_ACCEPTED
    assert rig.fc.armed and rig.fc.mode is Mode.HOLD
    act, _ = rig.flown()
    assert act == NO_THRUST  # armed on the ground in Hold: PX4's takeoff state machine idles the rotors
    rig.run(1.0, fly=True)
    assert rig.state.ground_contact and rig.ep.landed and rig.ep.armed


# -- commands --------------------------------------------------------------------------

SUPPORTED = [
    (mav.MAV_CMD_COMPONENT_ARM_DISARM, (1,)),
    (mav.MAV_CMD_DO_SET_MODE, (CUSTOM, PX4_MAIN_AUTO, PX4_SUB_AUTO_LOITER)),
    (mav.MAV_CMD_SET_MESSAGE_INTERVAL, (mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 200_000)),
    (mav.MAV_CMD_REQUEST_MESSAGE, (mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION,)),
    (mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, (1,)),
    (mav.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan, math.nan, math.nan, math.nan)),
    (mav.MAV_CMD_NAV_LAND, (0, 0, 0, math.nan)),
]


@pytest.mark.parametrize(("command", "params"), SUPPORTED)
def test_that_every_supported_command_is_acked_with_its_id(command: int, params: tuple[float, ...]) -> None:
    rig = ground_rig()
    rig.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    ack = rig.command(command, *params)
    assert ack.command == command and ack.result == mav.MAV_RESULT_ACCEPTED
    assert (ack.target_system, ack.target_component) == (GCS_SYS, GCS_COMP)


def test_that_an_unknown_command_is_acked_unsupported_never_ignored() -> None:
    rig = Rig()
    ack = rig.command(mav.MAV_CMD_DO_SET_ROI_LOCATION, 1, 2, 3)
    assert ack.command == mav.MAV_CMD_DO_SET_ROI_LOCATION and ack.result == mav.MAV_RESULT_UNSUPPORTED
    replies = rig.send(mav.MAVLink_command_int_message(1, 1, 0, mav.MAV_CMD_DO_FLIGHTTERMINATION, 0, 0, 1, 0, 0, 0, 0, 0, 0))
    assert [(r.command, r.result) for r in of_type(replies, "COMMAND_ACK")] == [
        (mav.MAV_CMD_DO_FLIGHTTERMINATION, mav.MAV_RESULT_UNSUPPORTED)
    ]


def test_that_command_int_works_like_command_long() -> None:
    rig = ground_rig(APM)
    rig.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    frame = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT
    replies = rig.send(mav.MAVLink_command_int_message(1, 1, frame, mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 0, 4.0))
    assert of_type(replies, "COMMAND_ACK")[0].result == mav.MAV_RESULT_ACCEPTED
    assert "takeoff to 4 m" in [e for _, e in rig.ep.events]  # param7 is COMMAND_INT's z
    done_m, _ = fly_takeoff(rig, 6.0)
    assert 4.0 - TAKEOFF_ACCEPT_M <= done_m <= 4.0


def test_that_commands_for_another_system_or_component_get_no_ack() -> None:
    rig = Rig()
    assert rig.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, target=(2, 1)) is None
    assert rig.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, target=(1, 100)) is None
    assert (
        rig.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_HOME_POSITION, target=(0, 0)).result
        == mav.MAV_RESULT_ACCEPTED
    )


def test_that_disarm_in_the_air_is_denied_unless_forced() -> None:
    rig = Rig()
    ack = rig.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    assert ack.result == mav.MAV_RESULT_DENIED and rig.ep.armed and rig.fc.armed
    assert rig.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196).result == mav.MAV_RESULT_ACCEPTED
    assert not rig.ep.armed and not rig.fc.armed and rig.ep.actuate(rig.state, 0.01) == NO_THRUST
    rig.state = make_state(altitude_m=SKID_M)
    rig.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert rig.fc.armed
    assert rig.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == mav.MAV_RESULT_ACCEPTED  # on the ground: fine
    assert not rig.fc.armed
    assert rig.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, math.nan).result == mav.MAV_RESULT_DENIED


def test_that_the_old_set_mode_message_changes_the_mode_and_is_acked() -> None:
    rig = Rig(APM)
    [ack] = rig.send(mav.MAVLink_set_mode_message(1, CUSTOM, APM_GUIDED))
    assert (ack.command, ack.result) == (mav.MAVLINK_MSG_ID_SET_MODE, mav.MAV_RESULT_ACCEPTED)  # ArduPilot acks id 11
    assert rig.ep.mode_name == "GUIDED"
    px4 = Rig(PX4)
    [ack] = px4.send(mav.MAVLink_set_mode_message(1, CUSTOM, OFFBOARD))
    assert (ack.command, ack.result) == (mav.MAV_CMD_DO_SET_MODE, mav.MAV_RESULT_TEMPORARILY_REJECTED)  # no setpoints yet


# -- offboard and setpoints ------------------------------------------------------------


def test_that_px4_refuses_offboard_with_no_setpoint_or_only_one_older_than_com_of_loss_t() -> None:
    rig = Rig(PX4)
    assert rig.set_mode(PX4_MAIN_OFFBOARD).result == mav.MAV_RESULT_TEMPORARILY_REJECTED  # none yet
    rig.stream_setpoints(3.0, 5.0)  # a long stream, then silence
    rig.t += 1.05  # the last one is older than COM_OF_LOSS_T (1 s)
    assert rig.set_mode(PX4_MAIN_OFFBOARD).result == mav.MAV_RESULT_TEMPORARILY_REJECTED
    rig.t += 5.0
    rig.velocity(math.nan)  # not a usable setpoint: no signal
    assert rig.set_mode(PX4_MAIN_OFFBOARD).result == mav.MAV_RESULT_TEMPORARILY_REJECTED
    assert rig.ep.mode_name == "HOLD" and rig.fc.mode is Mode.HOLD
    assert any(e.startswith("offboard rejected: no setpoint within COM_OF_LOSS_T (1 s)") for _, e in rig.ep.events)


def test_that_px4_accepts_offboard_right_after_one_setpoint_as_mavsdks_example_starts_it() -> None:
    rig = Rig(PX4)
    rig.t = 3.0
    rig.velocity(-0.4)  # one setpoint, then Offboard.start() at once
    assert rig.set_mode(PX4_MAIN_OFFBOARD).result == mav.MAV_RESULT_ACCEPTED
    assert rig.ep.mode_name == "OFFBOARD"
    late = Rig(PX4)
    late.velocity(-0.4)
    late.t += 0.95  # still within COM_OF_LOSS_T
    assert late.set_mode(PX4_MAIN_OFFBOARD).result == mav.MAV_RESULT_ACCEPTED
    short = Rig(PX4, params={"COM_OF_LOSS_T": 0.2})
    short.velocity(-0.4)
    short.t += 0.3  # COM_OF_LOSS_T is the window
    assert short.set_mode(PX4_MAIN_OFFBOARD).result == mav.MAV_RESULT_TEMPORARILY_REJECTED


def test_that_px4_entering_offboard_flies_the_latest_of_a_stream_of_setpoints() -> None:
    rig = Rig(PX4)
    rig.stream_setpoints(1.0, 5.0, vz_down_m_s=-0.4)
    assert rig.ep.setpoints_applied == 0 and rig.ep.setpoints_ignored == 6
    assert rig.fc.mode is Mode.HOLD and rig.fc.velocity_setpoint is None
    assert rig.set_mode(PX4_MAIN_OFFBOARD).result == mav.MAV_RESULT_ACCEPTED
    assert rig.ep.mode_name == "OFFBOARD"
    # Entering OFFBOARD flies the latest setpoint on every axis: vx = vy = 0 is a stop, not "ignored".
    assert rig.fc.mode is Mode.VELOCITY and rig.fc.velocity_setpoint == pytest.approx((0.0, 0.0, -0.4))
    hb = of_type(rig.tick(), "HEARTBEAT")[0]
    assert hb.custom_mode == OFFBOARD and px4_mode_parts(hb.custom_mode) == (6, 0)


@pytest.mark.parametrize(("personality", "mask"), [(PX4, VELOCITY_MASK_MAVSDK), (APM, VELOCITY_MASK_APM)])
def test_that_velocity_setpoints_are_ignored_outside_offboard_or_guided_and_applied_inside(
    personality: Personality, mask: int
) -> None:
    rig = Rig(personality)
    rig.velocity(-1.0, mask, vx=1.0)
    assert rig.ep.setpoints_ignored == 1 and rig.fc.mode is Mode.HOLD and rig.fc.velocity_setpoint is None
    rig.offboard()
    applied = rig.ep.setpoints_applied
    rig.velocity(0.8, mask, vx=1.5, vy=-0.5)  # down positive: a descent, while flying north-west
    assert rig.ep.setpoints_applied == applied + 1 and rig.ep.last_setpoint_s == rig.t
    assert rig.fc.mode is Mode.VELOCITY and rig.fc.velocity_setpoint == pytest.approx((1.5, -0.5, 0.8))


def test_that_a_zero_horizontal_velocity_brakes_a_moving_vehicle_and_a_north_one_pitches_it_forward() -> None:
    """vx = vy = 0 is a stop (the old vertical-only autopilot ignored the horizontal axes)."""
    rig = Rig(APM, state=make_state(altitude_m=5.0, vx_m_s=3.0))  # cruising north at 3 m/s
    rig.offboard()
    rig.velocity(0.0, VELOCITY_MASK_APM)
    assert rig.fc.velocity_setpoint == (0.0, 0.0, 0.0)
    act, status = rig.flown()
    hor_acc = rig.fc.config.mpc_acc_hor_m_s2  # the braking acceleration is at its limit from 3 m/s
    assert status.acceleration_setpoint_ned_m_s2 is not None
    assert status.acceleration_setpoint_ned_m_s2[:2] == pytest.approx((-hor_acc, 0.0))
    assert pitch_of(status.attitude_setpoint_q_wxyz) == pytest.approx(math.atan2(hor_acc, G))  # nose up to brake
    assert act.moments_n_m[1] > 0.01 and act.moments_n_m[0] == pytest.approx(0.0, abs=1e-12)
    still = Rig(APM, state=make_state(altitude_m=5.0))
    still.offboard()
    still.velocity(0.0, VELOCITY_MASK_APM, vx=2.0)
    act, status = still.flown()
    assert pitch_of(status.attitude_setpoint_q_wxyz) < -math.radians(5.0)  # nose down to go north
    assert act.moments_n_m[1] < -0.01


def test_that_the_yaw_and_the_yaw_rate_of_a_velocity_setpoint_are_flown() -> None:
    rig = Rig(PX4)
    rig.offboard()
    rig.velocity(0.0, VELOCITY_MASK_MAVSDK, yaw_rad=math.pi / 2)  # face east
    act, status = rig.flown()
    assert yaw_of(status.attitude_setpoint_q_wxyz) == pytest.approx(math.pi / 2, abs=1e-6)
    assert act.moments_n_m[2] > 0.01  # turning right, towards east
    rig.velocity(0.0, YAW_RATE_MASK, yaw_rad=1.0, yaw_rate_rad_s=0.5)  # the yaw field is ignored by the mask
    latest = rig.ep.latest_setpoint
    assert isinstance(latest, VelocityNedSetpoint) and latest.yaw_deg is None
    assert latest.yaw_rate_deg_s == pytest.approx(math.degrees(0.5))
    _, status = rig.flown()
    assert yaw_of(status.attitude_setpoint_q_wxyz) == pytest.approx(0.0, abs=1e-9)  # PX4: the current yaw...
    assert status.rate_setpoint_rad_s[2] == pytest.approx(0.5)  # ... and the rate fed forward


def test_that_px4_attitude_thrust_is_normalised_collective_thrust() -> None:
    rig = Rig(PX4)
    for _ in range(6):
        rig.thrust(0.62)
        rig.t += 0.2
    assert rig.set_mode(PX4_MAIN_OFFBOARD).result == mav.MAV_RESULT_ACCEPTED
    rig.thrust(0.55)
    assert rig.fc.mode is Mode.ATTITUDE and rig.fc.attitude_setpoint == (LEVEL, pytest.approx(0.55))
    act, _ = rig.flown()
    assert act.thrust_n == pytest.approx(0.55 * rig.fc.config.max_thrust_n)  # 0..1 of the maximum, not a climb rate


def test_that_px4_flies_an_attitude_setpoint_as_the_attitude_and_the_thrust() -> None:
    rig = Rig(PX4)
    for _ in range(6):
        rig.thrust(0.5)
        rig.t += 0.2
    rig.set_mode(PX4_MAIN_OFFBOARD)
    q = quaternion_from_euler(0.0, math.radians(10.0), math.radians(20.0))  # 10 deg nose up, heading 20 deg
    rig.thrust(0.6, q=q)
    assert rig.fc.attitude_setpoint is not None
    flown_q, thrust = rig.fc.attitude_setpoint
    assert flown_q == pytest.approx(q, abs=1e-7) and thrust == pytest.approx(0.6)
    act, status = rig.flown()  # from level, heading north
    assert act.thrust_n == pytest.approx(0.6 * rig.fc.config.max_thrust_n)  # the thrust as commanded
    assert status.attitude_setpoint_q_wxyz == pytest.approx(q, abs=1e-7)
    assert status.rate_setpoint_rad_s[1] > 0.5 and status.rate_setpoint_rad_s[2] > 0.1  # pitch up, turn right
    assert act.moments_n_m[1] > 0.01 and act.moments_n_m[2] > 0.01


def test_that_unsupported_and_non_finite_setpoints_are_ignored_with_an_event() -> None:
    rig = Rig(APM)
    rig.set_mode(APM_GUIDED)
    rig.velocity(-0.5)
    before = rig.fc.velocity_setpoint
    assert before == pytest.approx((0.0, 0.0, -0.5))
    position_mask = 0b110111111000  # x, y, z used
    rig.velocity(-3.0, mask=position_mask)
    rig.velocity(-3.0, frame=mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
    rig.velocity(math.nan)
    rig.thrust(math.inf)
    rig.thrust(0.9, mask=mav.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE)
    assert rig.ep.setpoints_ignored == 5 and rig.ep.setpoints_applied == 1
    assert rig.fc.mode is Mode.VELOCITY and rig.fc.velocity_setpoint == before
    texts = [e for _, e in rig.ep.events if e.startswith("setpoint ignored")]
    assert any("type_mask" in e for e in texts) and any("frame" in e for e in texts) and any("finite" in e for e in texts)


HEADING_RAD = math.radians(30.0)
C30, S30 = math.cos(HEADING_RAD), math.sin(HEADING_RAD)


@pytest.mark.parametrize(
    ("frame", "expected", "flown_ned", "flown_yaw_deg"),
    [
        (mav.MAV_FRAME_LOCAL_NED, VelocityNedSetpoint(2.0, -1.0, -0.75, 90.0, None), (2.0, -1.0, -0.75), 90.0),
        # forward 2, right -1 at a heading of 30 deg; in the body frames the yaw is relative to the heading
        (
            mav.MAV_FRAME_BODY_OFFSET_NED,
            VelocityBodySetpoint(2.0, -1.0, -0.75, 90.0, None),
            (2.0 * C30 + S30, 2.0 * S30 - C30, -0.75),
            120.0,
        ),
    ],
)
def test_that_a_velocity_setpoint_keeps_every_axis_and_flies_them_all(
    frame: int, expected: object, flown_ned: tuple[float, float, float], flown_yaw_deg: float
) -> None:
    rig = Rig(APM, state=make_state(yaw_rad=HEADING_RAD))
    rig.set_mode(APM_GUIDED)
    yaw_used = VELOCITY_MASK_MAVSDK  # 2503: velocity and yaw
    rig.velocity(-0.75, yaw_used, frame, vx=2.0, vy=-1.0, yaw_rad=math.pi / 2)
    latest = rig.ep.latest_setpoint
    assert type(latest) is type(expected) and dataclasses.replace(latest, yaw_deg=90.0) == expected  # type: ignore[type-var]
    assert latest.yaw_deg == pytest.approx(90.0)  # type: ignore[union-attr]  # through float32 radians
    # Every axis is flown now (the old autopilot flew the vertical one only): NED as given, the
    # body frame turned by the heading.
    assert rig.fc.mode is Mode.VELOCITY and rig.fc.velocity_setpoint == pytest.approx(flown_ned)
    _, status = rig.flown()
    assert math.degrees(yaw_of(status.attitude_setpoint_q_wxyz)) == pytest.approx(flown_yaw_deg, abs=1e-4)


def test_that_a_non_finite_horizontal_velocity_makes_the_setpoint_invalid_last_valid_then_stop() -> None:
    """A non-finite vx, vy decodes as "not controlled" (None). The old vertical autopilot flew the
    climb anyway; the PX4 cascade rejects a setpoint missing an axis: it flies the last valid one
    for SETPOINT_TIMEOUT_S, then stops on every axis (PX4's "stop and wait" failsafe)."""
    rig = Rig(APM)
    rig.set_mode(APM_GUIDED)
    rig.velocity(-1.0, VELOCITY_MASK_APM)
    rig.flown()
    rig.send(
        mav.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 3527, 0, 0, 0, math.nan, math.inf, -0.4, 0, 0, 0, 0, 0)
    )
    assert rig.ep.setpoints_applied == 2 and rig.ep.latest_setpoint == VelocityNedSetpoint(None, None, -0.4000000059604645)
    assert rig.fc.mode is Mode.VELOCITY and rig.fc.velocity_setpoint is None  # invalid
    _, status = rig.flown()
    assert not status.setpoint_valid and status.velocity_setpoint_ned_m_s == pytest.approx((0.0, 0.0, -1.0))  # last valid
    for _ in range(round(SETPOINT_TIMEOUT_S / CONTROL_DT_S)):
        _, status = rig.flown()
    assert not status.setpoint_valid and status.velocity_setpoint_ned_m_s == (0.0, 0.0, 0.0)  # then stop, not climb


def test_that_the_latest_thrust_setpoint_is_kept_as_sent_and_clamped_when_flown() -> None:
    rig = Rig(PX4)
    for _ in range(6):
        rig.thrust(1.5)
        rig.t += 0.2
    assert rig.ep.latest_setpoint == AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), 1.5)
    assert rig.set_mode(PX4_MAIN_OFFBOARD).result == mav.MAV_RESULT_ACCEPTED  # entering OFFBOARD flies the latest
    assert rig.fc.mode is Mode.ATTITUDE and rig.fc.attitude_setpoint == (LEVEL, 1.0)
    act, _ = rig.flown()
    assert act.thrust_n == rig.fc.config.max_thrust_n


def test_that_px4_falls_back_to_hold_after_com_of_loss_t_without_setpoints() -> None:
    rig = Rig(PX4)
    rig.offboard()
    rig.state = make_state(altitude_m=7.3)
    t_last = rig.t
    rig.run(0.95)
    assert rig.ep.mode_name == "OFFBOARD" and rig.fc.mode is Mode.VELOCITY
    beats = rig.run(0.6)
    assert rig.ep.mode_name == "HOLD" and of_type(beats, "HEARTBEAT")[-1].custom_mode == HOLD
    [(t_loss, _)] = [(t, e) for t, e in rig.ep.events if e == "offboard-loss"]
    assert 1.0 < t_loss - t_last <= 1.02
    assert rig.fc.mode is Mode.HOLD
    act, status = rig.flown()  # holding where it was: the hover thrust, the altitude latched
    assert act.thrust_n == pytest.approx(HOVER_N) and status.position_setpoint_ned_m is not None
    assert status.position_setpoint_ned_m[2] == pytest.approx(-7.3)
    act, _ = rig.flown(make_state(altitude_m=7.0))
    assert act.thrust_n > HOVER_N + 0.5  # below it: climbs back


def test_that_com_of_loss_t_set_by_param_set_takes_effect() -> None:
    rig = Rig(PX4)
    [value] = rig.param_set("COM_OF_LOSS_T", 0.3)
    assert value.param_id == "COM_OF_LOSS_T" and value.param_value == pytest.approx(0.3)
    rig.offboard()
    rig.run(0.25)
    assert rig.ep.mode_name == "OFFBOARD"
    rig.run(0.1)
    assert rig.ep.mode_name == "HOLD" and "offboard-loss" in [e for _, e in rig.ep.events]
    assert rig.fc.mode is Mode.HOLD


def test_that_ardupilot_attitude_thrust_is_a_climb_rate() -> None:
    rig = Rig(APM)
    rig.set_mode(APM_GUIDED)
    c = rig.fc.config
    rig.thrust(0.75, q=quaternion_from_euler(0.0, math.radians(10.0), 0.0))
    assert rig.fc.mode is Mode.CLIMB_RATE and rig.fc.attitude_setpoint is None  # the attitude is not flown
    assert rig.fc.climb_rate_setpoint_m_s == pytest.approx(0.5 * c.mpc_z_vel_max_up_m_s)
    act, status = rig.flown()
    assert pitch_of(status.attitude_setpoint_q_wxyz) == pytest.approx(0.0, abs=1e-9) and act.moments_n_m[1] == 0.0
    rig.thrust(0.5)
    assert rig.fc.climb_rate_setpoint_m_s == pytest.approx(0.0)
    rig.thrust(0.25)
    assert rig.fc.climb_rate_setpoint_m_s == pytest.approx(-0.5 * c.mpc_z_vel_max_dn_m_s)


def test_that_guid_options_8_makes_ardupilot_thrust_a_thrust() -> None:
    rig = Rig(APM)
    [value] = rig.param_set("GUID_OPTIONS", 8.0, mav.MAV_PARAM_TYPE_INT32)
    assert value.param_value == 8.0 and value.param_type == mav.MAV_PARAM_TYPE_INT32
    rig.set_mode(APM_GUIDED)
    q = quaternion_from_euler(0.0, math.radians(10.0), 0.0)
    rig.thrust(0.75, q=q)
    assert rig.fc.mode is Mode.ATTITUDE and rig.fc.attitude_setpoint == (pytest.approx(q, abs=1e-7), pytest.approx(0.75))
    act, _ = rig.flown()
    assert act.thrust_n == pytest.approx(0.75 * rig.fc.config.max_thrust_n) and act.moments_n_m[1] > 0.01


def test_that_guid_timeout_stops_and_holds_and_stays_guided() -> None:
    rig = Rig(APM, params={"GUID_TIMEOUT": 2.0})
    rig.set_mode(APM_GUIDED)
    rig.velocity(-1.0)
    rig.run(1.9)
    assert rig.fc.velocity_setpoint == pytest.approx((0.0, 0.0, -1.0))
    rig.run(0.2)
    # The old autopilot set a zero climb rate; the cascade stops and holds where it stopped.
    assert rig.fc.mode is Mode.HOLD and rig.fc.velocity_setpoint is None and rig.ep.mode_name == "GUIDED"
    assert [e for _, e in rig.ep.events if e.startswith("guided-timeout")] == ["guided-timeout: stopped"]
    rig.velocity(-0.5)
    assert rig.fc.mode is Mode.VELOCITY and rig.fc.velocity_setpoint == pytest.approx((0.0, 0.0, -0.5))  # flies again


def test_that_leaving_guided_for_loiter_holds_the_altitude() -> None:
    rig = Rig(APM)
    rig.set_mode(APM_GUIDED)
    rig.velocity(-1.0)
    rig.state = make_state(altitude_m=9.0)
    assert rig.set_mode(APM_LOITER).result == mav.MAV_RESULT_ACCEPTED
    assert rig.fc.mode is Mode.HOLD
    act, status = rig.flown()
    assert act.thrust_n == pytest.approx(HOVER_N) and status.position_setpoint_ned_m == pytest.approx((0.0, 0.0, -9.0))
    assert rig.set_mode(6).result == mav.MAV_RESULT_FAILED  # RTL: not a mode this vehicle has
    assert rig.ep.mode_name == "LOITER"


def test_that_ardupilot_brake_from_mavsdk_offboard_stop_holds_the_altitude() -> None:
    rig = Rig(APM)
    rig.set_mode(APM_GUIDED)
    rig.velocity(-1.0)
    rig.state = make_state(altitude_m=6.0)
    assert rig.command(mav.MAV_CMD_DO_SET_MODE, CUSTOM | mav.MAV_MODE_FLAG_SAFETY_ARMED, 17, 0).result == mav.MAV_RESULT_ACCEPTED
    assert rig.ep.mode_name == "BRAKE" and of_type(rig.tick(), "HEARTBEAT")[0].custom_mode == 17
    assert rig.fc.mode is Mode.HOLD
    act, status = rig.flown()
    assert act.thrust_n == pytest.approx(HOVER_N) and status.position_setpoint_ned_m == pytest.approx((0.0, 0.0, -6.0))
    rig.velocity(-1.0)
    assert rig.ep.setpoints_applied == 1 and rig.fc.mode is Mode.HOLD  # not in GUIDED any more


# -- streams and requests --------------------------------------------------------------


def test_that_the_configured_telemetry_rates_are_kept() -> None:
    msgs = Rig().run(10.0)
    names = ("ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "SYS_STATUS", "EXTENDED_SYS_STATE", "HOME_POSITION")
    counts = {name: len(of_type(msgs, name)) for name in (*names, "HIGHRES_IMU")}
    assert counts == {
        "ATTITUDE": 200, "LOCAL_POSITION_NED": 200, "GLOBAL_POSITION_INT": 100, "SYS_STATUS": 10,
        "EXTENDED_SYS_STATE": 20, "HOME_POSITION": 2, "HIGHRES_IMU": 0,  # the IMU is off until asked for
    }  # fmt: skip


def test_that_set_message_interval_changes_a_stream_rate_and_minus_one_stops_it() -> None:
    rig = Rig()
    ext = mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
    assert rig.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, ext, 100_000).result == mav.MAV_RESULT_ACCEPTED  # 10 Hz
    assert len(of_type(rig.run(5.0), "EXTENDED_SYS_STATE")) == 50
    assert rig.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, ext, -1).result == mav.MAV_RESULT_ACCEPTED
    assert of_type(rig.run(5.0), "EXTENDED_SYS_STATE") == []
    assert rig.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, ext, 0).result == mav.MAV_RESULT_ACCEPTED  # the default, 2 Hz
    assert len(of_type(rig.run(5.0), "EXTENDED_SYS_STATE")) == 10
    # HIGHRES_IMU is a stream now (see the IMU test); RAW_IMU is not one this vehicle has.
    assert rig.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_RAW_IMU, 1000).result == mav.MAV_RESULT_FAILED


IMU_ACCEL_M_S2, IMU_RATES_RAD_S = (0.4, -0.3, -9.7), (0.12, -0.05, 0.3)  # specific force (body FRD), p, q, r
IMU_STATE: dict[str, Any] = {
    "accel_body_m_s2": IMU_ACCEL_M_S2,
    "p_rad_s": 0.12,
    "q_rad_s": -0.05,
    "r_rad_s": 0.3,
    "roll_rad": 0.02,
}


def test_that_highres_imu_streams_at_100_hz_when_asked_with_the_body_rates_and_the_specific_force() -> None:
    rig = Rig(PX4, state=make_state(altitude_m=5.0, **IMU_STATE), home_amsl_m=1000.0)
    imu = mav.MAVLINK_MSG_ID_HIGHRES_IMU
    assert of_type(rig.run(1.0, dt=0.005), "HIGHRES_IMU") == []  # off by default
    assert rig.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, imu, 10_000).result == mav.MAV_RESULT_ACCEPTED  # 100 Hz
    t0 = rig.t
    msgs = of_type(rig.run(1.0, dt=0.005), "HIGHRES_IMU")  # the world's 200 Hz frames
    assert len(msgs) >= 100
    stamps = [m.time_usec for m in msgs]
    assert all(b - a == 10_000 for a, b in itertools.pairwise(stamps))  # evenly, in us since boot
    assert stamps[0] == round((t0 + 0.01) * 1e6)
    last = msgs[-1]
    assert (last.xacc, last.yacc, last.zacc) == tuple(f32(a) for a in IMU_ACCEL_M_S2)  # the state's, as float32
    assert (last.xgyro, last.ygyro, last.zgyro) == tuple(f32(w) for w in IMU_RATES_RAD_S)
    assert last.pressure_alt == pytest.approx(1005.0) and last.abs_pressure == pytest.approx(898.2, abs=0.1)  # ISA at 1005 m
    bits = last.fields_updated
    for field in ("XACC", "YACC", "ZACC", "XGYRO", "YGYRO", "ZGYRO", "ABS_PRESSURE", "PRESSURE_ALT"):
        assert bits & getattr(mav, f"HIGHRES_IMU_UPDATED_{field}"), field
    assert rig.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, imu, -1).result == mav.MAV_RESULT_ACCEPTED
    assert of_type(rig.run(0.5, dt=0.005), "HIGHRES_IMU") == []


def test_that_highres_imu_claims_no_magnetometer_or_differential_pressure_it_does_not_send() -> None:
    rig = Rig(PX4, state=make_state(**IMU_STATE))
    [_, msg] = rig.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0, 105, 0, 0, 0, 0, 0, 0))
    assert math.isnan(msg.xmag) and math.isnan(msg.diff_pressure)
    unsent = ("XMAG", "YMAG", "ZMAG", "DIFF_PRESSURE")
    assert not any(msg.fields_updated & getattr(mav, f"HIGHRES_IMU_UPDATED_{f}") for f in unsent)


def test_that_request_message_sends_autopilot_version_and_home_position() -> None:
    rig = Rig(PX4, home_lat_deg=47.5, home_lon_deg=8.25, home_amsl_m=500.0)
    rig.link.b.send(
        mav.MAVLink_command_long_message(
            1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0
        )
    )
    ack, version = rig.deliver()
    assert (ack.command, ack.result) == (mav.MAV_CMD_REQUEST_MESSAGE, mav.MAV_RESULT_ACCEPTED)
    caps = version.capabilities
    for bit in (
        "MAVLINK2",
        "SET_ATTITUDE_TARGET",
        "SET_POSITION_TARGET_LOCAL_NED",
        "COMMAND_INT",
        "PARAM_FLOAT",
        "PARAM_ENCODE_BYTEWISE",
    ):
        assert caps & getattr(mav, f"MAV_PROTOCOL_CAPABILITY_{bit}"), bit
    rig.link.b.send(
        mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0, mav.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)
    )
    ack, home = rig.deliver()
    assert ack.result == mav.MAV_RESULT_ACCEPTED and home.get_type() == "HOME_POSITION"
    assert (home.latitude, home.longitude, home.altitude) == (475_000_000, 82_500_000, 500_000)
    rig.state = make_state(**IMU_STATE)
    ack, imu = rig.send(
        mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0, mav.MAVLINK_MSG_ID_HIGHRES_IMU, 0, 0, 0, 0, 0, 0)
    )
    assert ack.result == mav.MAV_RESULT_ACCEPTED and imu.get_type() == "HIGHRES_IMU" and imu.zgyro == f32(0.3)  # a stream: once
    assert rig.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_RAW_IMU).result == mav.MAV_RESULT_DENIED


def test_that_ardupilot_capabilities_announce_c_cast_params() -> None:
    replies = Rig(APM).send(
        mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 0, 1, 0, 0, 0, 0, 0, 0)
    )
    version = of_type(replies, "AUTOPILOT_VERSION")[0]
    assert version.capabilities & mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    assert not version.capabilities & mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE


# -- takeoff and landing ---------------------------------------------------------------


def test_that_px4_takes_off_from_the_ground_to_mis_takeoff_alt_and_holds() -> None:
    rig = ground_rig(PX4)
    assert (
        rig.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan).result == mav.MAV_RESULT_DENIED
    )  # disarmed
    rig.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    rig.run(1.0, fly=True)
    assert rig.state.ground_contact  # armed in Hold: it stays on the ground
    assert rig.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, math.nan).result == mav.MAV_RESULT_ACCEPTED
    assert rig.ep.mode_name == "TAKEOFF"
    assert rig.fc.mode is Mode.CLIMB_RATE and rig.fc.climb_rate_setpoint_m_s == 1.5  # MPC_TKO_SPEED
    landed = [m.landed_state for m in of_type(rig.run(1.0, fly=True), "EXTENDED_SYS_STATE")]
    assert landed and set(landed) == {mav.MAV_LANDED_STATE_TAKEOFF}
    done_m, msgs = fly_takeoff(rig, 8.0)
    assert rig.ep.mode_name == "HOLD" and rig.fc.mode is Mode.HOLD
    assert 2.5 - TAKEOFF_ACCEPT_M <= done_m <= 2.5  # MIS_TAKEOFF_ALT above home
    assert max(m.relative_alt for m in of_type(msgs, "GLOBAL_POSITION_INT")) < 2650  # no overshoot to speak of
    assert of_type(msgs, "EXTENDED_SYS_STATE")[-1].landed_state == mav.MAV_LANDED_STATE_IN_AIR


def test_that_ardupilot_takes_off_to_param7_and_stays_in_guided() -> None:
    rig = ground_rig(APM)
    rig.set_mode(APM_GUIDED)
    rig.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert rig.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, math.nan).result == mav.MAV_RESULT_DENIED  # no height
    assert rig.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0).result == mav.MAV_RESULT_ACCEPTED
    assert rig.fc.climb_rate_setpoint_m_s == 2.5  # PILOT_SPEED_UP
    rig.velocity(-2.0)  # ignored while taking off
    assert rig.fc.mode is Mode.CLIMB_RATE and rig.fc.velocity_setpoint is None
    done_m, msgs = fly_takeoff(rig, 8.0)
    assert rig.ep.mode_name == "GUIDED" and rig.fc.mode is Mode.HOLD
    assert 3.0 - TAKEOFF_ACCEPT_M <= done_m <= 3.0
    assert max(m.relative_alt for m in of_type(msgs, "GLOBAL_POSITION_INT")) < 3150
    assert rig.ep.setpoints_applied == 0


@pytest.mark.parametrize(("personality", "height_m"), [(PX4, 2.5), (APM, 3.0)])
def test_that_after_a_takeoff_the_vehicle_holds_the_takeoff_height(personality: Personality, height_m: float) -> None:
    rig = ground_rig(personality)
    if personality is APM:
        rig.set_mode(APM_GUIDED)
    rig.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert rig.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, height_m).result == mav.MAV_RESULT_ACCEPTED
    rig.run(6.0, fly=True)
    assert "takeoff complete" in [e for _, e in rig.ep.events]
    alts = []
    for _ in range(3):  # 8, 10 and 12 s after the takeoff command
        rig.run(2.0, fly=True)
        alts.append(rig.state.altitude_m)
    assert alts == pytest.approx([height_m] * 3, abs=0.03)


def test_that_takeoff_is_denied_in_the_air() -> None:
    rig = Rig(PX4)
    assert rig.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5.0).result == mav.MAV_RESULT_DENIED
    assert rig.ep.mode_name == "HOLD" and rig.fc.mode is Mode.HOLD


@pytest.mark.parametrize(("personality", "land_m_s"), [(PX4, 0.7), (APM, 0.5)])
def test_that_land_descends_and_disarms_on_touchdown(personality: Personality, land_m_s: float) -> None:
    rig = Rig(personality, state=make_state(altitude_m=2.0))
    assert rig.command(mav.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan).result == mav.MAV_RESULT_ACCEPTED
    hb = of_type(rig.tick(), "HEARTBEAT")[0]
    assert rig.ep.mode_name == "LAND" and hb.custom_mode == (APM_LAND if personality is APM else px4_custom_mode(4, 6))
    assert rig.fc.mode is Mode.CLIMB_RATE and rig.fc.climb_rate_setpoint_m_s == -land_m_s  # MPC_LAND_SPEED, LAND_SPEED
    msgs = rig.run(1.0, fly=True)
    assert of_type(msgs, "EXTENDED_SYS_STATE")[-1].landed_state == mav.MAV_LANDED_STATE_LANDING
    assert rig.state.vz_up_m_s == pytest.approx(-land_m_s, rel=0.1)  # at the land speed (the PI overshoots it by ~8 %)
    touched: list[float] = []
    msgs = rig.run(7.0, fly=True, each=lambda r: [] if touched or not r.state.ground_contact else touched.append(r.t) or [])
    assert not rig.ep.armed and not rig.fc.armed and rig.state.ground_contact
    assert rig.ep.actuate(rig.state, 0.01) == NO_THRUST
    assert of_type(msgs, "EXTENDED_SYS_STATE")[-1].landed_state == mav.MAV_LANDED_STATE_ON_GROUND
    assert of_type(msgs, "HEARTBEAT")[-1].system_status == mav.MAV_STATE_STANDBY
    events = dict((e, t) for t, e in rig.ep.events)
    assert events["landed"] - touched[0] == pytest.approx(1.0, abs=0.02)  # the land detector: 1 s of ground contact
    disarm = next(t for e, t in events.items() if e.startswith("landed: disarmed"))
    assert disarm - events["landed"] == pytest.approx(2.0 if personality is PX4 else 0.0, abs=0.02)  # COM_DISARM_LAND; LAND


# -- telemetry values ------------------------------------------------------------------


def test_that_telemetry_matches_the_vehicle_state() -> None:
    start = make_state(x_m=100.0, y_m=40.0, altitude_m=12.0, terrain_m=10.0)
    rig = Rig(PX4, state=start, home_lat_deg=47.0, home_lon_deg=8.0, home_amsl_m=400.0)
    attitude = {"roll_rad": 0.1, "pitch_rad": -0.2, "yaw_rad": -2.5, "p_rad_s": 0.3, "q_rad_s": -0.4, "r_rad_s": 0.05}
    rig.state = make_state(
        x_m=100.0 + 1000.0, y_m=40.0 - 500.0, altitude_m=15.5, terrain_m=11.25, vz_up_m_s=0.4, vx_m_s=3.0, vy_m_s=-1.5,
        **attitude,
    )  # fmt: skip
    msgs = rig.run(0.5)
    dist = of_type(msgs, "DISTANCE_SENSOR")[-1]
    assert dist.current_distance == 425 and dist.orientation == mav.MAV_SENSOR_ROTATION_PITCH_270  # AGL 4.25 m
    gpi = of_type(msgs, "GLOBAL_POSITION_INT")[-1]
    assert gpi.relative_alt == 5500 and gpi.alt == 405_500  # above home (the ground under the start)
    assert gpi.lat == round((47.0 + math.degrees(1000.0 / 6378137.0)) * 1e7)
    assert gpi.lon == round((8.0 + math.degrees(-500.0 / (6378137.0 * math.cos(math.radians(47.0))))) * 1e7)
    assert (gpi.vx, gpi.vy, gpi.vz) == (300, -150, -40)
    assert gpi.hdg == round((360.0 + math.degrees(-2.5)) * 100)  # 0..359.99 deg, from north
    local = of_type(msgs, "LOCAL_POSITION_NED")[-1]
    assert (local.x, local.y, local.z, local.vx, local.vy, local.vz) == pytest.approx((1000.0, -500.0, -5.5, 3.0, -1.5, -0.4))
    alt = of_type(msgs, "ALTITUDE")[-1]
    assert alt.bottom_clearance == pytest.approx(4.25) and alt.altitude_relative == pytest.approx(5.5)
    assert of_type(msgs, "EXTENDED_SYS_STATE")[-1].landed_state == mav.MAV_LANDED_STATE_IN_AIR
    att = of_type(msgs, "ATTITUDE")
    a = att[-1]
    assert (a.roll, a.pitch, a.yaw, a.rollspeed, a.pitchspeed, a.yawspeed) == tuple(f32(v) for v in attitude.values())
    assert att[-1].time_boot_ms - att[0].time_boot_ms == 450
    sys_status = of_type(msgs, "SYS_STATUS")[-1]
    for sensor in ("3D_GYRO", "3D_ACCEL", "3D_MAG", "ABSOLUTE_PRESSURE", "GPS"):
        bit = getattr(mav, f"MAV_SYS_STATUS_SENSOR_{sensor}")
        assert bit & sys_status.onboard_control_sensors_present & sys_status.onboard_control_sensors_enabled
        assert bit & sys_status.onboard_control_sensors_health
    rig.state = make_state(x_m=100.0, altitude_m=10.0 + SKID_M, terrain_m=10.0, ground_contact=True)
    assert of_type(rig.run(0.5), "EXTENDED_SYS_STATE")[-1].landed_state == mav.MAV_LANDED_STATE_IN_AIR  # not for 1 s yet
    assert of_type(rig.run(1.0), "EXTENDED_SYS_STATE")[-1].landed_state == mav.MAV_LANDED_STATE_ON_GROUND  # the land detector


def test_that_time_boot_ms_is_the_personalitys_clock_from_a_boot_at_zero() -> None:
    """The personality boots at t = 0 s of its clock (the old one counted from its first call)."""
    rig = Rig(PX4)
    rig.t = 100.0
    first = of_type(rig.run(0.05), "ATTITUDE")[0]
    assert first.time_boot_ms == 100_010  # the first tick is at 100.01 s
    rig.t = 2**32 / 1000 + 1.0  # 49.7 days on: time_boot_ms wraps at 2^32 ms
    assert of_type(rig.tick(), "ATTITUDE")[0].time_boot_ms == 1000


# -- params ----------------------------------------------------------------------------


def test_that_px4_params_are_listed_read_and_set_with_integers_bit_cast() -> None:
    rig = Rig(PX4, system_id=1)
    values = {m.param_id: m for m in rig.send(mav.MAVLink_param_request_list_message(1, 1))}
    assert set(values) == {
        "COM_OF_LOSS_T",
        "MPC_THR_HOVER",
        "MIS_TAKEOFF_ALT",
        "MAV_SYS_ID",
        "COM_DISARM_LAND",
        "COM_DISARM_PRFLT",
        "MPC_Z_VEL_MAX_UP",
        "MPC_Z_VEL_MAX_DN",
    }
    assert values["COM_OF_LOSS_T"].param_value == pytest.approx(1.0)
    assert (values["MPC_Z_VEL_MAX_UP"].param_value, values["MPC_Z_VEL_MAX_DN"].param_value) == (3.0, 1.5)  # the controller's
    assert values["MPC_THR_HOVER"].param_value == pytest.approx(0.5)
    sysid = values["MAV_SYS_ID"]
    assert sysid.param_type == mav.MAV_PARAM_TYPE_INT32 and struct.unpack("<i", struct.pack("<f", sysid.param_value)) == (1,)
    assert sysid.param_value != 1.0  # bit-cast, not converted
    assert {m.param_index for m in values.values()} == set(range(8)) and {m.param_count for m in values.values()} == {8}
    [by_id] = rig.send(mav.MAVLink_param_request_read_message(1, 1, b"COM_OF_LOSS_T", -1))
    [by_index] = rig.send(mav.MAVLink_param_request_read_message(1, 1, b"", by_id.param_index))
    assert by_index.param_id == "COM_OF_LOSS_T"
    seven = struct.unpack("<f", struct.pack("<i", 7))[0]
    [echo] = rig.param_set("MAV_SYS_ID", seven, mav.MAV_PARAM_TYPE_INT32)
    assert struct.unpack("<i", struct.pack("<f", echo.param_value)) == (7,)
    [echo] = rig.param_set("MAV_SYS_ID", 9.0, mav.MAV_PARAM_TYPE_REAL32)  # wrong type: no change
    assert struct.unpack("<i", struct.pack("<f", echo.param_value)) == (7,)
    [echo] = rig.param_set("COM_OF_LOSS_T", math.nan)
    assert echo.param_value == pytest.approx(1.0)
    assert rig.param_set("NO_SUCH_PARAM", 1.0) == []
    assert rig.send(mav.MAVLink_param_request_read_message(1, 1, b"NO_SUCH_PARAM", -1)) == []
    # the descent limit is the flight controller's: set here, flown there; out of PX4's range, refused
    [echo] = rig.param_set("MPC_Z_VEL_MAX_DN", 1.0)
    assert echo.param_value == pytest.approx(1.0) and rig.ep.controller.config.mpc_z_vel_max_dn_m_s == pytest.approx(1.0)
    [echo] = rig.param_set("MPC_Z_VEL_MAX_DN", 9.0)
    assert echo.param_value == pytest.approx(1.0) and rig.ep.controller.config.mpc_z_vel_max_dn_m_s == pytest.approx(1.0)
    [echo] = rig.param_set("MPC_THR_HOVER", 0.4)  # a property of the motors: echoed, not flown
    assert echo.param_value == pytest.approx(0.4) and rig.ep.controller.config.mpc_thr_hover == pytest.approx(0.5)
    assert Rig(PX4, params={"MPC_Z_VEL_MAX_DN": 1.2}).ep.controller.config.mpc_z_vel_max_dn_m_s == pytest.approx(1.2)


def test_that_ardupilot_params_travel_as_plain_floats() -> None:
    autopilot_hover = 0.4
    rig = Rig(APM, autopilot=MulticopterConfig(mpc_thr_hover=autopilot_hover))
    values = {m.param_id: m for m in rig.send(mav.MAVLink_param_request_list_message(1, 1))}
    assert set(values) == {"GUID_TIMEOUT", "GUID_OPTIONS", "MOT_THST_HOVER", "SYSID_THISMAV", "DISARM_DELAY"}
    assert values["GUID_TIMEOUT"].param_value == pytest.approx(3.0)
    assert values["MOT_THST_HOVER"].param_value == pytest.approx(autopilot_hover)  # the controller's MPC_THR_HOVER
    assert values["SYSID_THISMAV"].param_value == 1.0 and values["SYSID_THISMAV"].param_type == mav.MAV_PARAM_TYPE_INT16
    [echo] = rig.param_set("GUID_TIMEOUT", 1.5)
    assert echo.param_value == pytest.approx(1.5)
    [echo] = rig.param_set("GUID_OPTIONS", 8.0, mav.MAV_PARAM_TYPE_INT32)
    assert echo.param_value == 8.0
    assert Rig(APM, params={"GUID_OPTIONS": 8}).ep.events == []  # config params are start values, no events


# -- ping, timesync, robustness, config ------------------------------------------------


def test_that_ping_and_timesync_are_answered() -> None:
    rig = Rig()
    rig.t = 12.5
    [pong] = rig.send(mav.MAVLink_ping_message(123456, 7, 0, 0))
    assert (pong.time_usec, pong.seq, pong.target_system, pong.target_component) == (123456, 7, GCS_SYS, GCS_COMP)
    assert rig.send(mav.MAVLink_ping_message(123456, 8, 1, 1)) == []  # a reply, not a request
    [sync] = rig.send(mav.MAVLink_timesync_message(0, 987654321))
    assert (sync.tc1, sync.ts1) == (12_500_000_000, 987654321)
    assert rig.send(mav.MAVLink_timesync_message(5, 987654321)) == []  # someone's reply


def test_that_garbage_and_messages_for_another_system_are_ignored_without_raising() -> None:
    rig = Rig()
    rig.link.b.send_bytes(b"\xfd\x09\x00\x00garbage\xfe\x01\x02" * 10)
    assert rig.deliver() == []
    other = [
        mav.MAVLink_set_position_target_local_ned_message(0, 2, 1, 1, VELOCITY_MASK_MAVSDK, 0, 0, 0, 0, 0, -1, 0, 0, 0, 0, 0),
        mav.MAVLink_param_set_message(2, 1, b"COM_OF_LOSS_T", 5.0, mav.MAV_PARAM_TYPE_REAL32),
        mav.MAVLink_param_request_list_message(3, 0),
        mav.MAVLink_set_mode_message(9, CUSTOM, OFFBOARD),
        mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3),
        mav.MAVLink_command_ack_message(400, 0),
    ]
    for m in other:
        assert rig.send(m) == []
    assert rig.ep.setpoints_ignored == 0 and rig.ep.mode_name == "HOLD"
    [value] = rig.send(mav.MAVLink_param_request_read_message(1, 1, b"COM_OF_LOSS_T", -1))
    assert value.param_value == pytest.approx(1.0)
    assert rig.ep.handle(object(), 0.0, rig.state) == []  # type: ignore[arg-type]  # not a message at all
    assert rig.command(mav.MAV_CMD_DO_SET_MODE, math.nan, math.inf, math.nan).result == mav.MAV_RESULT_DENIED


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"heartbeat_hz": 0.5}, "heartbeat_hz"),
        ({"system_id": 0}, "system_id"),
        ({"telemetry_hz": {"RAW_IMU": 4.0}}, "telemetry_hz.RAW_IMU"),
        ({"telemetry_hz": {"ATTITUDE": -1.0}}, "telemetry_hz.ATTITUDE"),
        ({"home_lat_deg": 91.0}, "home_lat_deg"),
        ({"battery": {"cells": 4}}, "battery"),
        ({"personality": "inav"}, "personality"),
        ({"params": {"GUID_TIMEOUT": 2.0}}, "params.GUID_TIMEOUT"),  # an ArduPilot param on PX4
        ({"params": {"COM_OF_LOSS_T": math.nan}}, "params.COM_OF_LOSS_T"),
    ],
)
def test_that_a_bad_config_raises_an_error_naming_the_key(kwargs: dict[str, Any], key: str) -> None:
    with pytest.raises(ConfigError, match=rf"^{key}:"):
        EndpointConfig(**kwargs)


def test_that_a_partial_telemetry_config_keeps_the_other_default_rates() -> None:
    cfg = EndpointConfig(personality="ardupilot", telemetry_hz={"ATTITUDE": 50.0, "HOME_POSITION": 0.0})  # type: ignore[arg-type]
    assert cfg.personality is APM and cfg.telemetry_hz["ATTITUDE"] == 50.0 and cfg.telemetry_hz["SYS_STATUS"] == 1.0
    msgs = Rig(APM, telemetry_hz={"HOME_POSITION": 0.0}).run(10.0)
    assert of_type(msgs, "HOME_POSITION") == [] and len(of_type(msgs, "SYS_STATUS")) == 10


# -- GPS, HUD, battery -----------------------------------------------------------------


def test_that_gps_raw_int_is_a_3d_fix_where_global_position_int_says_with_the_ground_speed_and_course() -> None:
    rig = Rig(PX4, state=make_state(x_m=50.0, y_m=-20.0, altitude_m=8.0, terrain_m=2.0), home_amsl_m=400.0)
    rig.state = make_state(x_m=80.0, y_m=-10.0, altitude_m=9.5, terrain_m=2.5, vx_m_s=3.0, vy_m_s=-4.0, vz_up_m_s=0.5)
    msgs = rig.run(1.0)
    gps, gpi = of_type(msgs, "GPS_RAW_INT"), of_type(msgs, "GLOBAL_POSITION_INT")[-1]
    assert len(gps) == 5  # 5 Hz
    g = gps[-1]
    assert g.fix_type == mav.GPS_FIX_TYPE_3D_FIX and g.satellites_visible >= 6 and 0 < g.eph < 200 and 0 < g.epv < 300
    assert (g.lat, g.lon, g.alt) == (gpi.lat, gpi.lon, gpi.alt) and g.alt == 407_500  # 7.5 m above home at 400 m
    assert g.vel == 500  # |(3, -4)| m/s, in cm/s
    assert g.cog == round((360.0 + math.degrees(math.atan2(-4.0, 3.0))) * 100)  # towards north-west: 306.87 deg
    assert [m.time_usec for m in gps] == [10_000 + 200_000 * k for k in range(5)]  # us since boot, the personality's clock
    rig.state = make_state(x_m=80.0, altitude_m=9.5, terrain_m=2.5)
    assert of_type(rig.run(0.2), "GPS_RAW_INT")[-1].cog == 65535  # standing still: no course


def test_that_vfr_hud_has_the_speeds_heading_throttle_altitude_and_climb() -> None:
    fc_max_n = MulticopterConfig().max_thrust_n
    rig = Rig(PX4, home_amsl_m=100.0)
    rig.state = make_state(altitude_m=6.0, vx_m_s=3.0, vy_m_s=0.0, vz_up_m_s=-0.8, yaw_rad=math.radians(-90.0),
                           wind_ned_m_s=(-2.0, 0.0, 0.0), thrust_n=0.6 * fc_max_n)  # fmt: skip
    hud = of_type(rig.run(1.0), "VFR_HUD")
    assert len(hud) == 4  # 4 Hz
    h = hud[-1]
    assert h.groundspeed == pytest.approx(3.0) and h.airspeed == pytest.approx(
        math.hypot(5.0, 0.8), rel=1e-6
    )  # into a 2 m/s headwind
    assert h.heading == 270 and h.throttle == 60 and h.alt == pytest.approx(106.0) and h.climb == pytest.approx(-0.8)


def test_that_the_battery_reads_a_full_4s_pack_sagging_under_thrust_and_draining_over_time() -> None:
    rig = Rig(PX4)
    hover = make_state(thrust_n=HOVER_N)
    rig.state = hover
    for _ in range(100):
        rig.ep.actuate(hover, 0.01)
    sys_status = of_type(rig.run(1.0), "SYS_STATUS")[-1]
    assert 16_000 < sys_status.voltage_battery < 16_800  # a full 4S pack (16.8 V at rest) in a hover: ~16.5 V
    assert 500 < sys_status.current_battery < 1200  # 5-12 A: ~120 W at ~16.5 V
    assert sys_status.battery_remaining == 100
    assert sys_status.onboard_control_sensors_health & mav.MAV_SYS_STATUS_SENSOR_BATTERY
    hover_mv = sys_status.voltage_battery
    climb = make_state(thrust_n=2 * HOVER_N)  # twice the weight: 2.8x the power
    rig.ep.actuate(climb, 0.01)
    [_, climbing] = rig.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0, 1, 0, 0, 0, 0, 0, 0))
    assert climbing.get_type() == "SYS_STATUS"
    assert climbing.voltage_battery < hover_mv - 300 and climbing.current_battery > 2.5 * sys_status.current_battery
    for _ in range(600):  # 10 minutes of hover
        rig.ep.actuate(hover, 1.0)
    rig.t += 600.0
    [_, drained] = rig.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0, 147, 0, 0, 0, 0, 0, 0))
    assert drained.get_type() == "BATTERY_STATUS" and drained.type == mav.MAV_BATTERY_TYPE_LIPO
    cells = [v for v in drained.voltages if v != 65535]
    assert len(cells) == 4 and 3700 < cells[0] < 3950 and cells == [cells[0]] * 4  # 40 % gone: ~3.85 V a cell, sagging
    assert 1150 < drained.current_consumed < 1450  # mAh: 600 s x ~123 W / 15.5-16.5 V
    assert drained.battery_remaining == pytest.approx(100 * (1 - drained.current_consumed / 3000), abs=1)
    assert drained.energy_consumed > 600  # hJ: 10 min at ~120 W is 72 kJ
    assert 300 < drained.time_remaining < 900 and drained.charge_state == mav.MAV_BATTERY_CHARGE_STATE_OK
    assert drained.current_battery == pytest.approx(100 * rig.ep.battery.current_a, abs=1)


def test_that_the_new_streams_follow_set_message_interval_and_answer_request_message() -> None:
    rig = Rig(APM)
    for msg_id, name in ((24, "GPS_RAW_INT"), (74, "VFR_HUD"), (147, "BATTERY_STATUS")):
        assert rig.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 100_000).result == mav.MAV_RESULT_ACCEPTED
        assert len(of_type(rig.run(2.0), name)) == 20, name
        assert rig.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, -1).result == mav.MAV_RESULT_ACCEPTED
        assert of_type(rig.run(2.0), name) == [], name
        replies = rig.send(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0, msg_id, 0, 0, 0, 0, 0, 0))
        assert [r.get_type() for r in replies] == ["COMMAND_ACK", name]


def test_that_ardupilot_accepts_stabilize_with_no_rc_and_idles_the_motors_so_a_flying_copter_falls() -> None:
    rig = Rig(APM)
    assert rig.set_mode(0).result == mav.MAV_RESULT_ACCEPTED  # STABILIZE
    hb = of_type(rig.run(1.0), "HEARTBEAT")[-1]
    assert hb.custom_mode == 0 and rig.ep.mode_name == "STABILIZE"
    assert hb.base_mode & mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED and not hb.base_mode & mav.MAV_MODE_FLAG_GUIDED_ENABLED
    assert rig.ep.actuate(rig.state, 0.01) == NO_THRUST  # no sticks: throttle 0
    assert any("STABILIZE with no RC: throttle 0" in e for _, e in rig.ep.events)
    rig.velocity(-1.0, VELOCITY_MASK_APM)
    assert rig.ep.setpoints_ignored == 1  # not GUIDED
    assert rig.set_mode(APM_GUIDED).result == mav.MAV_RESULT_ACCEPTED  # and back: the controller flies again
    act, _ = rig.flown()
    assert act.thrust_n > 0.5 * HOVER_N
    ground = ground_rig(APM)
    assert ground.set_mode(0).result == mav.MAV_RESULT_ACCEPTED  # disarmed on the ground
    assert ground.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mav.MAV_RESULT_ACCEPTED
    assert ground.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.0).result == mav.MAV_RESULT_DENIED  # no takeoff
    ground.run(11.0, fly=True)
    assert ground.state.ground_contact and not ground.ep.armed  # idle on the ground, then DISARM_DELAY disarms it
    assert Rig(PX4).set_mode(7).result == mav.MAV_RESULT_TEMPORARILY_REJECTED  # PX4 STABILIZED: no manual control here
