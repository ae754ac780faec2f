"""The companion's offboard session against the simulated autopilot, in memory."""

from __future__ import annotations

import pytest

from avdm_common.mavwire import MemoryLink, Wire
from avdm_uav.control import ControlLaw, level_command
from avdm_uav.link.flight import MavlinkFlightLink
from avdm_uav.link.session import Autopilot, OffboardSession, SessionConfig, State
from sim_bridge.autopilot import AutopilotConfig, InnerController
from sim_bridge.jsbsim_vehicle import VehicleState
from sim_bridge.mavlink_vehicle import EndpointConfig, Personality, VehicleEndpoint


def state(alt: float = 1.0) -> VehicleState:
    return VehicleState(
        t_s=0.0, x_m=0.0, altitude_m=alt, vz_up_m_s=0.0, vx_m_s=3.0, terrain_m=0.0, agl_m=alt, ground_contact=False
    )


class Rig:
    """The simulated autopilot and the companion's session joined in memory, on one clock."""

    def __init__(self, personality: Personality, law: ControlLaw, arm: bool = False, start_armed: bool = True) -> None:
        self.ap = InnerController(AutopilotConfig(), 1.0, 9.81)
        self.ep = VehicleEndpoint(EndpointConfig(personality=personality, start_armed=start_armed), self.ap, state())
        self.mem = MemoryLink(Wire(1, 1), Wire(255, 191))
        self.session = OffboardSession(SessionConfig(setpoint_rate_hz=20.0, arm=arm), law, level_command(law, 0.5))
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
    session, ep, _, _ = fly(personality, ControlLaw.CLIMB_RATE, 3.0)
    assert session.state is State.ACTIVE and ep.mode_name == mode
    assert session.vehicle.autopilot is (Autopilot.PX4 if personality is Personality.PX4 else Autopilot.ARDUPILOT)
    assert 1.2 <= session.activated_at_s <= 2.0  # streamed first, as PX4 demands
    assert ep.setpoints_applied > 0


def test_that_the_controllers_commands_reach_the_autopilot() -> None:
    from dataclasses import replace

    rig = Rig(Personality.PX4, ControlLaw.CLIMB_RATE).run(3.0)
    assert rig.ap.climb_rate_setpoint_m_s == 0.0  # the neutral setpoint so far
    rig.link.set_command(replace(level_command(ControlLaw.CLIMB_RATE, 0.5), climb_rate_m_s=0.6))
    rig.run(3.2)
    assert rig.ap.climb_rate_setpoint_m_s == pytest.approx(0.6)


def test_that_arming_is_requested_when_asked() -> None:
    session, ep, _, _ = fly(Personality.PX4, ControlLaw.CLIMB_RATE, 5.0, arm=True, start_armed=False)
    assert ep.armed and session.state is State.ACTIVE


def test_that_ardupilot_with_the_thrust_law_gets_guid_options_bit_3() -> None:
    session, _ep, ap, _ = fly(Personality.ARDUPILOT, ControlLaw.THRUST, 4.0)
    assert session.state is State.ACTIVE
    assert int(session.vehicle.params["GUID_OPTIONS"]) & 8
    assert ap.mode.value == "thrust"  # the hover thrust went in as thrust, not as a climb rate
    assert ap.thrust_setpoint == pytest.approx(0.5)


def test_that_leaving_hands_the_vehicle_back_to_hold() -> None:
    rig = Rig(Personality.PX4, ControlLaw.CLIMB_RATE).run(3.0)
    rig.link.leave(rig.t)
    rig.run(4.5)
    assert rig.session.state is State.DONE and rig.ep.mode_name == "HOLD"


def test_that_a_vehicle_refusing_offboard_fails_the_session_with_a_reason() -> None:
    rig = Rig(Personality.PX4, ControlLaw.CLIMB_RATE)
    rig.ep.handle = lambda msg, now, st: []  # an autopilot that answers nothing and never switches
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
    session = OffboardSession(SessionConfig(connect_timeout_s=2.0), law, level_command(law, 0.5), peer="udpin:0.0.0.0:14550")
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
    rig.session = OffboardSession(SessionConfig(connect_timeout_s=0.5), ControlLaw.CLIMB_RATE, rig.session.command)
    rig.link = MavlinkFlightLink(rig.session, rig.mem.b)
    rig.run(3.0)
    assert rig.session.state is State.ACTIVE and rig.session.reason is None
