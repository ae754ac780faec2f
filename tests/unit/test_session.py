"""The companion's offboard session against the simulated autopilot, in memory."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mav  # the autopilot's side, made with the real library

from avdm_common.mavwire import MemoryLink, Wire, px4_custom_mode
from avdm_common.setpoints import AttitudeSetpoint, VelocityNedSetpoint
from avdm_uav.control import ControlLaw, level_command
from avdm_uav.link.flight import MavlinkFlightLink
from avdm_uav.link.session import Autopilot, OffboardSession, SessionConfig, State, VehicleView, setpoint_for
from sim_bridge.flight_control import FlightController, Mode
from sim_bridge.mavlink_vehicle import EndpointConfig, Personality, VehicleEndpoint
from sim_bridge.rigid_body import VehicleState


def state(alt: float = 1.0) -> VehicleState:
    return VehicleState(
        t_s=0.0, x_m=0.0, altitude_m=alt, vz_up_m_s=0.0, vx_m_s=3.0, terrain_m=0.0, agl_m=alt, ground_contact=False
    )


class Rig:
    """The simulated autopilot (its personality and the real flight controller) and the
    companion's session joined in memory, on one clock."""

    def __init__(self, personality: Personality, law: ControlLaw, arm: bool = False, start_armed: bool = True) -> None:
        self.ap = FlightController()
        self.ep = VehicleEndpoint(EndpointConfig(personality=personality, start_armed=start_armed), self.ap, state())
        self.mem = MemoryLink(Wire(1, 1), Wire(255, 191))
        self.session = OffboardSession(SessionConfig(setpoint_rate_hz=20.0, arm=arm), law, setpoint_for(level_command(law, 0.5)))
        self.link = MavlinkFlightLink(self.session, self.mem.b)
        self.t = 0.0

    def run(self, until_s: float) -> Rig:
        while self.t < until_s:
            for m in self.ep.tick(self.t, state()):
                self.mem.a.send(m)
            self.link.service(self.t)
            for m in self.mem.a.poll():
                for r in self.ep.handle(m, self.t, state()):
                    self.mem.a.send(r)
            self.t = round(self.t + 0.01, 6)
        return self


def fly(personality: Personality, law: ControlLaw, seconds: float, arm: bool = False, start_armed: bool = True):
    rig = Rig(personality, law, arm, start_armed).run(seconds)
    return rig.session, rig.ep, rig.ap, rig.link


@pytest.mark.parametrize(("personality", "mode"), [(Personality.PX4, "OFFBOARD"), (Personality.ARDUPILOT, "GUIDED")])
def test_that_the_session_streams_then_switches_the_vehicle_into_offboard(personality: Personality, mode: str) -> None:
    session, ep, ap, _ = fly(personality, ControlLaw.CLIMB_RATE, 3.0)
    assert session.state is State.ACTIVE and ep.mode_name == mode and ap.mode is Mode.VELOCITY
    assert session.vehicle.autopilot is (Autopilot.PX4 if personality is Personality.PX4 else Autopilot.ARDUPILOT)
    assert 1.2 <= session.activated_at_s <= 2.0  # streamed first, as PX4 demands
    assert ep.setpoints_applied > 0


def test_that_the_controllers_commands_reach_the_autopilot() -> None:
    rig = Rig(Personality.PX4, ControlLaw.CLIMB_RATE).run(3.0)
    # The neutral setpoint so far, flown on every axis: no climb, and vx = vy = 0, a stop.
    assert rig.ap.mode is Mode.VELOCITY and rig.ap.velocity_setpoint == (0.0, 0.0, 0.0)
    rig.link.set_setpoint(setpoint_for(replace(level_command(ControlLaw.CLIMB_RATE, 0.5), climb_rate_m_s=0.6)))
    rig.run(3.2)
    assert rig.ap.velocity_setpoint == pytest.approx((0.0, 0.0, -0.6))  # down -0.6: a climb


def test_that_arming_is_requested_when_asked() -> None:
    session, ep, ap, _ = fly(Personality.PX4, ControlLaw.CLIMB_RATE, 5.0, arm=True, start_armed=False)
    assert ep.armed and ap.armed and session.state is State.ACTIVE


def test_that_ardupilot_with_the_thrust_law_gets_guid_options_bit_3() -> None:
    session, _ep, ap, _ = fly(Personality.ARDUPILOT, ControlLaw.THRUST, 4.0)
    assert session.state is State.ACTIVE
    assert int(session.vehicle.params["GUID_OPTIONS"]) & 8
    assert ap.mode is Mode.ATTITUDE  # the hover thrust went in as thrust, not as a climb rate
    assert ap.attitude_setpoint == ((1.0, 0.0, 0.0, 0.0), pytest.approx(0.5))  # level, half the maximum thrust


def test_that_leaving_hands_the_vehicle_back_to_hold() -> None:
    rig = Rig(Personality.PX4, ControlLaw.CLIMB_RATE).run(3.0)
    rig.link.leave(rig.t)
    rig.run(4.5)
    assert rig.session.state is State.DONE and rig.ep.mode_name == "HOLD" and rig.ap.mode is Mode.HOLD


def test_that_a_vehicle_refusing_offboard_fails_the_session_with_a_reason() -> None:
    rig = Rig(Personality.PX4, ControlLaw.CLIMB_RATE)
    rig.ep.handle = lambda msg, now_s, state: []  # type: ignore[method-assign]  # an autopilot that answers nothing
    rig.run(9.0)
    assert rig.session.state is State.FAILED and "OFFBOARD" in (rig.session.reason or "")


def test_that_setpoints_keep_their_rate_whatever_the_jitter_of_the_calls() -> None:
    import random

    from avdm_uav.link.session import _next_due

    rnd = random.Random(1)
    due, t, sent = -1e9, 0.0, 0
    while t < 60.0:
        if t >= due:
            sent += 1
            due = _next_due(due if sent > 1 else t, t, 1 / 50)
        t += 0.005 + rnd.uniform(-0.002, 0.002)  # frames at 200 Hz with jitter
    assert 2990 <= sent <= 3010


def test_that_no_heartbeat_within_the_connect_timeout_fails_the_link_with_a_reason() -> None:
    mem = MemoryLink(Wire(1, 1), Wire(255, 191))  # nobody on the other end
    law = ControlLaw.CLIMB_RATE
    session = OffboardSession(
        SessionConfig(connect_timeout_s=2.0), law, setpoint_for(level_command(law, 0.5)), peer="udpin:0.0.0.0:14550"
    )
    link = MavlinkFlightLink(session, mem.b)
    link.begin(0.0)
    for i in range(1, 201):  # up to the timeout: still waiting
        link.service(i / 100)
        assert link.state is State.WAIT_HEARTBEAT
    link.service(2.01)
    assert link.state is State.FAILED
    assert link.reason == "no autopilot heartbeat on udpin:0.0.0.0:14550 within 2 s"


def test_that_a_heartbeat_within_the_connect_timeout_starts_the_handshake() -> None:
    rig = Rig(Personality.PX4, ControlLaw.CLIMB_RATE)
    rig.session = OffboardSession(SessionConfig(connect_timeout_s=0.5), ControlLaw.CLIMB_RATE, rig.session.setpoint)
    rig.link = MavlinkFlightLink(rig.session, rig.mem.b)
    rig.run(3.0)
    assert rig.session.state is State.ACTIVE and rig.session.reason is None


def test_that_a_command_becomes_the_setpoint_of_its_law() -> None:
    climb = replace(level_command(ControlLaw.CLIMB_RATE, 0.5), climb_rate_m_s=0.6)
    thrust = replace(level_command(ControlLaw.THRUST, 0.5), thrust_norm=0.58)
    assert setpoint_for(climb) == VelocityNedSetpoint(0.0, 0.0, -0.6, None, None)
    assert setpoint_for(thrust) == AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), 0.58, None)


def test_that_mode_names_come_from_pymavlinks_tables() -> None:
    px4 = [
        VehicleView(autopilot=Autopilot.PX4, custom_mode=px4_custom_mode(*mode)).mode_name
        for mode in ((6, 0), (4, 3), (4, 6), (4, 1))
    ]
    assert px4 == ["OFFBOARD", "HOLD", "LAND", "PX4(4,1)"]
    apm = [VehicleView(autopilot=Autopilot.ARDUPILOT, custom_mode=n).mode_name for n in (4, 5, 9, 17, 12)]
    assert apm == ["GUIDED", "LOITER", "LAND", "BRAKE", "APM(12)"]
    assert VehicleView().mode_name == "unknown"


def px4_heartbeat(custom_mode: int, armed: bool) -> Any:
    base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mav.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    msg = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, base, custom_mode, 4, 3)
    (parsed,) = Wire(255, 191).parse(Wire(1, 1).pack(msg))
    return parsed


def test_that_each_tick_sends_its_messages_in_order_and_a_state_entered_takes_its_step_at_once() -> None:
    law = ControlLaw.CLIMB_RATE
    session = OffboardSession(
        SessionConfig(setpoint_rate_hz=20.0, stream_s=1.2, arm=True), law, setpoint_for(level_command(law, 0.5))
    )

    def tick(t: float) -> list[tuple[str, Any]]:
        return [(m.get_type(), getattr(m, "command", getattr(m, "vz", None))) for m in session.tick(t)]

    hold, offboard = px4_custom_mode(4, 3), px4_custom_mode(6)
    session.handle(px4_heartbeat(hold, armed=False), 0.0)
    assert tick(0.0) == [("HEARTBEAT", None)] and session.state is State.STREAMING  # streaming starts next tick
    # ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT at the companion's rates:
    # and PX4's vertical limits (PARAM_REQUEST_READ, a second apart until answered):
    interval = ("COMMAND_LONG", mav.MAV_CMD_SET_MESSAGE_INTERVAL)
    limits = [("PARAM_REQUEST_READ", None)] * 2
    streamed = [("SET_POSITION_TARGET_LOCAL_NED", 0.0), *limits, interval, interval, interval]
    assert tick(0.05) == streamed
    assert tick(1.25) == [("HEARTBEAT", None), *streamed, ("COMMAND_LONG", 176)]
    assert session.state is State.REQUESTING_MODE  # the stream ended and the mode request went out in one tick
    session.handle(px4_heartbeat(offboard, armed=False), 1.28)
    assert tick(1.3) == [("SET_POSITION_TARGET_LOCAL_NED", 0.0), ("COMMAND_LONG", 400)] and session.state is State.ARMING
    session.handle(px4_heartbeat(offboard, armed=True), 1.31)
    assert tick(1.31) == [] and session.state is State.ACTIVE and session.activated_at_s == 1.31
    session.set_command(replace(level_command(law, 0.5), climb_rate_m_s=0.5))
    assert tick(1.35) == [("SET_POSITION_TARGET_LOCAL_NED", -0.5)]
    session.handle(px4_heartbeat(hold, armed=True), 1.36)
    assert tick(1.37) == [] and session.state is State.FAILED
    assert session.reason == "the vehicle left OFFBOARD (now HOLD)"
    assert [e for _, e in session.events] == [
        "wait-heartbeat -> streaming", "streaming -> requesting-mode", "requesting-mode -> arming", "arming -> active",
        "the vehicle left OFFBOARD for HOLD", "active -> failed",
    ]  # fmt: skip
    assert tick(2.5) == [("HEARTBEAT", None)]  # failed: only the heartbeat


def test_that_leaving_asks_for_hold_every_half_second_without_setpoints() -> None:
    law = ControlLaw.CLIMB_RATE
    session = OffboardSession(SessionConfig(), law, setpoint_for(level_command(law, 0.5)))
    session.handle(px4_heartbeat(px4_custom_mode(6), armed=True), 0.0)
    session.tick(0.0)
    session.leave(0.1)
    sent = [(round(t, 2), [m.get_type() for m in session.tick(t)]) for t in (0.1, 0.3, 0.6, 0.7)]
    assert sent == [(0.1, ["COMMAND_LONG"]), (0.3, []), (0.6, ["COMMAND_LONG"]), (0.7, [])]
    session.handle(px4_heartbeat(px4_custom_mode(4, 3), armed=True), 0.8)
    assert session.tick(0.8) == [] and session.state is State.DONE


def test_that_mavsdk_is_given_the_setpoints_it_was_given_before_from_the_same_function() -> None:
    pytest.importorskip("mavsdk")
    from avdm_common.setpoints import VelocityBodySetpoint
    from avdm_uav.link.mavsdk_backend import to_mavsdk

    climb = to_mavsdk(setpoint_for(replace(level_command(ControlLaw.CLIMB_RATE, 0.5), climb_rate_m_s=0.6)))
    assert type(climb).__name__ == "VelocityNedYaw"
    assert (climb.north_m_s, climb.east_m_s, climb.down_m_s, climb.yaw_deg) == (0.0, 0.0, -0.6, 0.0)  # type: ignore[union-attr]
    thrust = to_mavsdk(setpoint_for(replace(level_command(ControlLaw.THRUST, 0.5), thrust_norm=0.58)))
    assert type(thrust).__name__ == "Attitude"
    assert (thrust.roll_deg, thrust.pitch_deg, thrust.yaw_deg, thrust.thrust_value) == (0.0, 0.0, 0.0, 0.58)  # type: ignore[union-attr]
    h = 0.5**0.5
    turned = to_mavsdk(AttitudeSetpoint((h, 0.0, 0.0, h), 0.5))  # 90 deg about down
    assert (turned.roll_deg, turned.pitch_deg, turned.yaw_deg) == pytest.approx((0.0, 0.0, 90.0))  # type: ignore[union-attr]
    body = to_mavsdk(VelocityBodySetpoint(2.0, 0.0, -0.5, yaw_rate_deg_s=10.0))
    assert (body.forward_m_s, body.right_m_s, body.down_m_s, body.yawspeed_deg_s) == (2.0, 0.0, -0.5, 10.0)  # type: ignore[union-attr]
    for unsendable in (
        VelocityNedSetpoint(None, 0.0, 0.5),
        VelocityNedSetpoint(0.0, 0.0, 0.5, yaw_rate_deg_s=5.0),
        VelocityBodySetpoint(1.0, 0.0, 0.0, yaw_deg=10.0),
        AttitudeSetpoint(None, 0.5),
        AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), 0.5, (0.1, 0.0, 0.0)),
    ):
        with pytest.raises(ValueError, match="MAVSDK"):
            to_mavsdk(unsendable)


def test_that_the_session_asks_for_the_telemetry_it_flies_by_and_stops_asking_once_accepted() -> None:
    law = ControlLaw.CLIMB_RATE
    session = OffboardSession(SessionConfig(stream_s=5.0), law, setpoint_for(level_command(law, 0.5)))
    session.handle(px4_heartbeat(px4_custom_mode(4, 3), armed=True), 0.0)
    session.tick(0.0)
    asked = [m for m in session.tick(0.05) if m.get_type() == "COMMAND_LONG"]
    assert [(m.command, m.param1, m.param2) for m in asked] == [
        (mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ATTITUDE, 10_000.0),  # 100 Hz: the body rates for derotation
        (mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20_000.0),  # 50 Hz: the velocity
        (mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 100_000.0),  # 10 Hz: the log's track
    ]
    ack = mav.MAVLink_command_ack_message(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAV_RESULT_ACCEPTED, 0, 0, 255, 191)
    (parsed,) = Wire(255, 191).parse(Wire(1, 1).pack(ack))
    session.handle(parsed, 0.5)
    later = [m for t in (1.1, 2.2, 3.3) for m in session.tick(t) if m.get_type() == "COMMAND_LONG"]
    assert later == []  # accepted: not asked again
    refused = OffboardSession(SessionConfig(stream_s=5.0), law, setpoint_for(level_command(law, 0.5)))
    refused.handle(px4_heartbeat(px4_custom_mode(4, 3), armed=True), 0.0)
    n = sum(m.get_type() == "COMMAND_LONG" for t in (0.0, 0.05, 1.1, 2.2, 3.3) for m in refused.tick(t))
    assert n == 6  # no answer: asked twice, then left alone (a vehicle that cannot is not pestered)


# -- link lost, adoption, landing, bounded memory ------------------------------------------
def _msg(built: Any, system_id: int = 1, component_id: int = 1) -> Any:
    (parsed,) = Wire(255, 191).parse(Wire(system_id, component_id).pack(built))
    return parsed


def _active_session(**config: Any) -> OffboardSession:
    """A session that has reached ACTIVE with a PX4 heartbeat every 0.5 s up to t = 2.0."""
    law = ControlLaw.CLIMB_RATE
    session = OffboardSession(SessionConfig(stream_s=1.0, **config), law, setpoint_for(level_command(law, 0.5)))
    offboard = px4_heartbeat(px4_custom_mode(6), armed=True)
    for i in range(201):
        t = i / 100
        if i % 50 == 0:
            session.handle(px4_heartbeat(px4_custom_mode(4, 3), armed=True) if t < 1.0 else offboard, t)
        session.tick(t)
    assert session.state is State.ACTIVE
    return session


def test_that_no_vehicle_heartbeat_for_the_timeout_stops_every_setpoint_but_not_our_heartbeat() -> None:
    session = _active_session()  # the vehicle's last heartbeat at t = 2.0
    sent = {round(2.0 + i / 100, 2): [m.get_type() for m in session.tick(2.0 + i / 100)] for i in range(1, 700)}
    setpoint_times = [t for t, types in sent.items() if "SET_POSITION_TARGET_LOCAL_NED" in types]
    assert max(setpoint_times) <= 5.0  # the last one 3 s after the last heartbeat, none after
    assert setpoint_times[-1] >= 4.95  # ... and they went out until then
    assert session.state is State.LINK_LOST and not session.active
    assert session.reason == "no autopilot heartbeat for 3.0 s"
    assert any(e.startswith("link lost: no autopilot heartbeat for 3.0 s") for _, e in session.events)
    heartbeats = [t for t, types in sent.items() if "HEARTBEAT" in types]
    assert heartbeats == [3.0, 4.0, 5.0, 6.0, 7.0, 8.0]  # the companion's own heartbeat goes on, at 1 Hz
    assert all(types in ([], ["HEARTBEAT"]) for t, types in sent.items() if t > 5.0)
    assert session.counters["link_losses"] == 1


def test_that_a_vehicle_heard_again_goes_through_the_normal_entry_and_flies_again() -> None:
    rig = Rig(Personality.PX4, ControlLaw.CLIMB_RATE).run(3.0)
    assert rig.session.state is State.ACTIVE
    ep = rig.ep

    class Dead:  # the vehicle process is gone: it neither sends nor answers
        def tick(self, now_s: float, s: VehicleState) -> list[Any]:
            return []

        def handle(self, msg: Any, now_s: float, s: VehicleState) -> list[Any]:
            return []

    rig.ep = Dead()  # type: ignore[assignment]
    before = rig.session.setpoints_sent
    rig.run(6.5)
    assert rig.session.state is State.LINK_LOST
    lost_at = next(t for t, e in rig.session.events if e.startswith("link lost"))
    assert 5.5 <= lost_at <= 6.1 and rig.session.setpoints_sent - before <= round((lost_at - 3.0) * 20) + 1
    frozen = rig.session.setpoints_sent
    rig.run(8.0)
    assert rig.session.setpoints_sent == frozen  # nothing streamed into nothing
    rig.ep = ep  # the vehicle is back (PX4's own offboard-loss failsafe would have put it in Hold)
    rig.run(12.0)
    events = [e for _, e in rig.session.events]
    assert any(e.startswith("autopilot heartbeat back") for e in events)
    assert events[-3:] == ["link-lost -> streaming", "streaming -> requesting-mode", "requesting-mode -> active"]
    assert rig.session.state is State.ACTIVE and rig.session.active and rig.session.reason is None
    assert ep.mode_name == "OFFBOARD"


def test_that_another_system_neither_is_adopted_nor_ends_the_session_and_is_counted() -> None:
    session = _active_session()
    hold = px4_custom_mode(4, 3)
    spoof = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, 0, hold, 4, 3)
    session.handle(_msg(spoof, system_id=2), 2.1)  # a HOLD heartbeat from another system id
    gcs = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3)
    session.handle(_msg(gcs, system_id=254, component_id=190), 2.1)
    session.handle(_msg(mav.MAVLink_command_ack_message(176, 0, 0, 0, 254, 190), system_id=2), 2.1)
    session.handle(_msg(mav.MAVLink_command_ack_message(176, 4, 0, 0, 254, 190)), 2.1)  # for another GCS
    session.tick(2.15)
    assert session.state is State.ACTIVE and session.vehicle.system_id == 1 and session.vehicle.custom_mode != hold
    assert session.counters["foreign_heartbeats"] == 2 and session.counters["foreign_messages"] == 1
    assert session.counters["acks_for_others"] == 1 and list(session.vehicle.acks) == []
    # and another system's heartbeats do not keep the link alive
    for i in range(1, 400):
        session.handle(_msg(spoof, system_id=2), 2.0 + i / 100)
        session.tick(2.0 + i / 100)
    assert session.state is State.LINK_LOST


def test_that_a_configured_system_id_is_the_one_adopted() -> None:
    law = ControlLaw.CLIMB_RATE
    session = OffboardSession(SessionConfig(vehicle_system_id=7), law, setpoint_for(level_command(law, 0.5)))
    session.handle(px4_heartbeat(px4_custom_mode(4, 3), armed=True), 0.0)  # system 1
    session.tick(0.0)
    assert session.state is State.WAIT_HEARTBEAT and session.counters["foreign_heartbeats"] == 1
    seven = mav.MAVLink_heartbeat_message(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 5, 4, 3)
    session.handle(_msg(seven, system_id=7), 0.1)
    session.tick(0.1)
    assert session.state is State.STREAMING and session.vehicle.system_id == 7
    assert session.vehicle.autopilot is Autopilot.ARDUPILOT
    (sp,) = [m for m in session.tick(0.2) if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    assert sp.target_system == 7


@pytest.mark.parametrize(("personality", "mode"), [(Personality.PX4, "LAND"), (Personality.ARDUPILOT, "LAND")])
def test_that_leaving_with_land_asks_for_land(personality: Personality, mode: str) -> None:
    rig = Rig(personality, ControlLaw.CLIMB_RATE).run(3.0)
    assert rig.session.state is State.ACTIVE
    rig.session.leave(rig.t, land=True)
    (request,) = [m for m in rig.session.tick(rig.t) if m.get_type() == "COMMAND_LONG"]
    if personality is Personality.PX4:
        assert (request.command, request.param2, request.param3) == (mav.MAV_CMD_DO_SET_MODE, 4.0, 6.0)  # AUTO / LAND
    else:
        assert (request.command, request.param2) == (mav.MAV_CMD_DO_SET_MODE, 9.0)  # Copter LAND
    rig.mem.b.send(request)
    rig.run(4.5)
    assert rig.session.state is State.DONE and rig.ep.mode_name == mode


def test_that_a_flood_of_acks_and_texts_keeps_memory_bounded() -> None:
    session = _active_session()
    ack = _msg(mav.MAVLink_command_ack_message(511, 0, 0, 0, 255, 191))
    text = _msg(mav.MAVLink_statustext_message(6, b"flood"))
    for i in range(20_000):
        session.handle(ack, 2.0)
        session.handle(text, 2.0)
        session.handle(_msg(mav.MAVLink_param_value_message(f"P{i}".encode(), 1.0, 9, 20_000, i)), 2.0)
    v = session.vehicle
    assert len(v.acks) <= 256 and len(v.texts) <= 256 and len(v.params) <= 256
    for i in range(5_000):  # a link that flaps: each loss and return is an event
        session.vehicle.last_heartbeat_s = -10.0 if i % 2 else 2.0 + i
        session.tick(2.0 + i)
    assert len(session.events) <= 1000


# -- the autopilot's vertical velocity limits ------------------------------------------


def test_that_px4s_vertical_limits_are_read_from_the_autopilot_it_talks_to() -> None:
    rig = Rig(Personality.PX4, ControlLaw.CLIMB_RATE)
    rig.ap.set_config(rig.ap.config.with_params({"MPC_Z_VEL_MAX_DN": 1.0}))  # an older PX4's default
    rig.run(3.0)
    assert rig.session.state is State.ACTIVE
    assert rig.session.vertical_limits_m_s == pytest.approx((3.0, 1.0))
    assert rig.link.vertical_limits_m_s == rig.session.vertical_limits_m_s


def test_that_the_simulated_px4_flies_the_limit_it_reports_and_takes_a_new_one() -> None:
    rig = Rig(Personality.PX4, ControlLaw.CLIMB_RATE).run(3.0)
    assert rig.session.vertical_limits_m_s == pytest.approx((3.0, 1.5))  # the simulated PX4's defaults
    rig.mem.b.send(mav.MAVLink_param_set_message(1, 1, b"MPC_Z_VEL_MAX_DN", 0.8, mav.MAV_PARAM_TYPE_REAL32))
    rig.run(3.5)
    assert rig.ap.config.mpc_z_vel_max_dn_m_s == pytest.approx(0.8)  # the flight controller's own limit changed
    assert rig.session.vertical_limits_m_s == pytest.approx((3.0, 0.8))  # PARAM_VALUE answered the set
    # (that the flight controller clips a velocity setpoint to its config's limit: test_flight_control)


def test_that_an_autopilot_that_does_not_answer_is_asked_three_times_and_flown_without() -> None:
    rig = Rig(Personality.PX4, ControlLaw.CLIMB_RATE)
    answer = rig.ep.handle
    asked: list[str] = []

    def no_params(msg: Any, now_s: float, st: VehicleState) -> list[Any]:
        if msg.get_type() == "PARAM_REQUEST_READ":
            asked.append(msg.param_id)
            return []
        return answer(msg, now_s, st)

    rig.ep.handle = no_params  # type: ignore[method-assign]
    rig.run(8.0)
    assert rig.session.state is State.ACTIVE  # the flight did not wait for them
    assert rig.session.vertical_limits_m_s is None
    assert sorted(asked) == sorted(["MPC_Z_VEL_MAX_UP", "MPC_Z_VEL_MAX_DN"] * 3)


def test_that_ardupilot_is_not_asked_for_vertical_limits() -> None:
    session, *_ = fly(Personality.ARDUPILOT, ControlLaw.CLIMB_RATE, 3.0)
    assert session.state is State.ACTIVE and session.vertical_limits_m_s is None
    assert not any(name.startswith("MPC_") for name in session.vehicle.params)


@pytest.mark.parametrize("bad", [float("nan"), 0.0, -1.0, float("inf")])
def test_that_a_vertical_limit_that_is_not_a_positive_number_is_not_believed(bad: float) -> None:
    from avdm_uav.link.session import vertical_limits

    assert vertical_limits(Autopilot.PX4, {"MPC_Z_VEL_MAX_UP": 3.0, "MPC_Z_VEL_MAX_DN": bad}) is None
    assert vertical_limits(Autopilot.PX4, {"MPC_Z_VEL_MAX_UP": 3.0}) is None
    assert vertical_limits(Autopilot.PX4, {"MPC_Z_VEL_MAX_UP": 3.0, "MPC_Z_VEL_MAX_DN": 1.0}) == (3.0, 1.0)
