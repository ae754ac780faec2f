"""Ground start, takeoff from the ground, landing and re-arming (issue #11, item 11).

The endpoint through the vertical rig of ``test_mavlink_vehicle`` (PX4's land detector,
takeoff gate and auto-disarm), then the whole simulated vehicle (JSBSim on the grating
hills, ``configs/scenarios/ground_start.yaml``) driven by real pymavlink messages in memory:
arm in OFFBOARD, climb, LAND, landed and disarmed, a mode change (no crash), re-arm, climb.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mav

from avdm_common.mavwire import PX4_MAIN_AUTO, PX4_MAIN_OFFBOARD, PX4_SUB_AUTO_LOITER, MemoryLink, Wire
from sim_bridge.mavlink_vehicle import EndpointConfig
from sim_bridge.scenario import load_scenario
from sim_bridge.simvehicle import SimulatedVehicle
from tests.conftest import CONFIGS
from tests.unit.test_mavlink_vehicle import NO_THRUST, PX4, ground_rig, of_type

GROUND_START = CONFIGS / "scenarios" / "ground_start.yaml"
HILLS = CONFIGS / "scenarios" / "grating_hills.yaml"
ON_GROUND, IN_AIR = mav.MAV_LANDED_STATE_ON_GROUND, mav.MAV_LANDED_STATE_IN_AIR


def landed_states(msgs: list[Any]) -> list[int]:
    return [m.landed_state for m in of_type(msgs, "EXTENDED_SYS_STATE")]


def test_that_an_armed_vehicle_on_the_ground_idles_until_an_upward_velocity_and_then_takes_off() -> None:
    rig = ground_rig(PX4)
    rig.offboard()  # the setpoint stream (vz = -0.5) and OFFBOARD, disarmed: PX4 accepts both
    rig.stream_setpoints(0.2, 10.0, vz_down_m_s=0.0)
    assert rig.ep.mode_name == "OFFBOARD" and not rig.ep.armed
    assert rig.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mav.MAV_RESULT_ACCEPTED
    hover = rig.run(1.0, fly=True, each=lambda r: r.velocity(0.0))  # vz = 0: no want_takeoff
    assert rig.state.ground_contact and rig.ep.landed and rig.ep.actuate(rig.state, 0.01) == NO_THRUST
    assert set(landed_states(hover)) == {ON_GROUND}
    climb = rig.run(2.0, fly=True, each=lambda r: r.velocity(-1.0))  # vz < 0: take off
    assert not rig.state.ground_contact and rig.state.altitude_m > 1.0 and not rig.ep.landed
    assert landed_states(climb)[-1] == IN_AIR
    assert "airborne" in [e for _, e in rig.ep.events]


def test_that_px4_disarms_a_vehicle_armed_on_the_ground_that_does_not_take_off_after_com_disarm_prflt() -> None:
    rig = ground_rig(PX4)
    rig.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    rig.run(9.9, fly=True)
    assert rig.ep.armed
    rig.run(0.2, fly=True)
    assert not rig.ep.armed and "landed: disarmed (COM_DISARM_PRFLT 10 s)" in [e for _, e in rig.ep.events]
    never = ground_rig(PX4, params={"COM_DISARM_PRFLT": -1.0})  # negative: never
    never.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    never.run(15.0, fly=True)
    assert never.ep.armed and never.ep.landed


class Gcs:
    """A ground station's pymavlink on a memory link to a whole simulated vehicle, stepped a frame at a time."""

    def __init__(self, vehicle_of: Any) -> None:
        self.link = MemoryLink(Wire(1, 1), Wire(245, 190))
        self.v: SimulatedVehicle = vehicle_of(self.link.a)
        self.acks: list[tuple[int, int]] = []
        self.landed: list[int] = []

    def velocity(self, vz_down_m_s: float) -> None:
        self.link.b.send(mav.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, mav.MAV_FRAME_LOCAL_NED, 2503, 0, 0, 0, 0, 0, vz_down_m_s, 0, 0, 0, 0, 0))  # fmt: skip

    def command(self, command: int, *params: float) -> int:
        p = [*params, *([0.0] * (7 - len(params)))]
        self.link.b.send(mav.MAVLink_command_long_message(1, 1, command, 0, *p))
        self.run(0.02)
        return next(r for c, r in reversed(self.acks) if c == command)

    def run(self, seconds: float, vz_down_m_s: float | None = None) -> None:
        """Step the world ``seconds``, streaming a velocity setpoint at 50 Hz if given."""
        for k in range(round(seconds * self.v.scenario.config.camera.frame_rate_hz)):
            if vz_down_m_s is not None and k % 4 == 0:
                self.velocity(vz_down_m_s)
            self.v.receive()
            self.v.step()
            for m in self.link.b.poll():
                if m.get_type() == "COMMAND_ACK":
                    self.acks.append((m.command, m.result))
                elif m.get_type() == "EXTENDED_SYS_STATE":
                    self.landed.append(m.landed_state)
            assert not self.v.crashed, f"crashed at {self.v.world.t_s:.2f} s: {self.v.endpoint.events}"

    def take_off(self) -> None:
        """PX4 offboard takeoff: setpoints streaming, OFFBOARD, arm, vz < 0 (a second at -1 m/s)."""
        self.run(1.2, vz_down_m_s=0.0)
        assert self.command(mav.MAV_CMD_DO_SET_MODE, 1, PX4_MAIN_OFFBOARD, 0) == mav.MAV_RESULT_ACCEPTED
        assert self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
        self.landed.clear()
        self.run(1.0, vz_down_m_s=0.0)  # armed, vz = 0: it idles on the ground
        s = self.v.world.state
        assert s.ground_contact and s.agl_m < 0.06 and set(self.landed) == {ON_GROUND}
        self.run(2.5, vz_down_m_s=-1.0)
        self.run(1.5, vz_down_m_s=0.0)
        assert self.v.world.state.agl_m > 1.5 and self.landed[-1] == IN_AIR and not self.v.endpoint.landed


def test_that_a_ground_start_takes_off_lands_disarms_changes_mode_rearms_and_takes_off_again_without_a_crash() -> None:
    scenario = load_scenario(GROUND_START, duration_s=40.0)
    assert scenario.config.start_landed
    gcs = Gcs(lambda port: SimulatedVehicle(scenario, port, EndpointConfig()))  # start_armed by default: the scenario wins
    ep, s0 = gcs.v.endpoint, gcs.v.world.state
    assert not ep.armed and ep.landed and s0.ground_contact and s0.agl_m < 0.06 and ep.mode_name == "HOLD"
    gcs.run(2.0)  # a disarmed vehicle on the ground: no crash
    assert gcs.landed and set(gcs.landed) == {ON_GROUND}
    gcs.take_off()
    assert gcs.command(mav.MAV_CMD_NAV_LAND) == mav.MAV_RESULT_ACCEPTED
    gcs.run(10.0)
    assert not ep.armed and ep.landed and gcs.landed[-1] == ON_GROUND and ep.mode_name == "LAND"
    assert gcs.command(mav.MAV_CMD_DO_SET_MODE, 1, PX4_MAIN_AUTO, PX4_SUB_AUTO_LOITER) == mav.MAV_RESULT_ACCEPTED
    gcs.run(1.0)  # landed, disarmed, now in Hold: still no crash (it was a false CRASHED)
    assert ep.mode_name == "HOLD" and not gcs.v.crashed
    gcs.take_off()  # re-armed after the landing, and up again
    events = [e for _, e in ep.events]
    assert events.count("armed") == 2 and events.count("airborne") == 2 and events.count("landed") == 1


def test_that_flying_into_the_ground_after_a_ground_start_is_still_a_crash() -> None:
    scenario = load_scenario(GROUND_START, duration_s=20.0)
    gcs = Gcs(lambda port: SimulatedVehicle(scenario, port))
    gcs.take_off()
    with pytest.raises(AssertionError, match="crashed"):
        gcs.run(5.0, vz_down_m_s=1.0)  # OFFBOARD straight down at 1 m/s
    assert gcs.v.crashed


def test_that_an_airborne_start_still_starts_armed_in_the_air() -> None:
    v = SimulatedVehicle(load_scenario(HILLS, duration_s=1.0), MemoryLink(Wire(1, 1), Wire(2, 1)).a)
    assert v.endpoint.armed and not v.endpoint.landed and math.isclose(v.world.state.agl_m, 0.75, abs_tol=0.01)
