"""The simulated world (``sim_bridge.world.SimWorld``) with the real JSBSim multirotor, its
own PX4-like flight controller and the camera, on the shipped flat scenario (no wind).

``state, frame = world.step(motors)``: ``motors.actuate(state, dt_s)`` is asked for the rotor
command every autopilot period and the command is held in between; frame k comes at
t = (k + 1) / frame_rate_hz.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_bridge.flight_control import FlightController
from sim_bridge.rigid_body import Actuators, VehicleState
from sim_bridge.scenario import Scenario, load_scenario
from sim_bridge.world import SimWorld
from tests.conftest import CONFIGS


@pytest.fixture(scope="module")
def flat() -> Scenario:
    scenario = load_scenario(CONFIGS / "scenarios" / "flat.yaml")
    wind = scenario.config.wind
    assert (wind.north_m_s, wind.east_m_s, wind.down_m_s, wind.gust_amplitude_m_s) == (0.0, 0.0, 0.0, 0.0)
    assert wind.turbulence == "none"
    return scenario


class RotorsOff:
    """Motors that command nothing."""

    def actuate(self, state: VehicleState, dt_s: float) -> Actuators:
        return Actuators(0.0, (0.0, 0.0, 0.0))


class ControllerMotors:
    """The world's flight controller as the motors, recording what the world asks it, with an
    optional kick (extra thrust, N, and moments, N m) added to its command before ``kick_until_s``."""

    def __init__(
        self,
        controller: FlightController,
        kick: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
        kick_until_s: float = 0.0,
    ) -> None:
        self.controller = controller
        self.kick = kick
        self.kick_until_s = kick_until_s
        self.calls: list[tuple[VehicleState, float]] = []

    def actuate(self, state: VehicleState, dt_s: float) -> Actuators:
        self.calls.append((state, dt_s))
        command = self.controller.control(state, dt_s)
        if state.t_s < self.kick_until_s - 1e-9:
            thrust_n, roll_n_m, pitch_n_m, yaw_n_m = self.kick
            moments = command.moments_n_m
            return Actuators(command.thrust_n + thrust_n, (moments[0] + roll_n_m, moments[1] + pitch_n_m, moments[2] + yaw_n_m))
        return command


def _distance_m(a: VehicleState, b: VehicleState) -> float:
    return math.dist((a.x_m, a.y_m, a.altitude_m), (b.x_m, b.y_m, b.altitude_m))


def _largest_angle_rad(s: VehicleState) -> float:
    """The largest of |roll|, |pitch|, |yaw|."""
    return max(abs(s.roll_rad), abs(s.pitch_rad), abs(s.yaw_rad))


@pytest.mark.parametrize("motors_kind", ["rotors off", "the world's disarmed controller"])
def test_that_a_world_started_on_the_ground_rests_on_its_skids_without_sliding_or_drifting(
    flat: Scenario, motors_kind: str
) -> None:
    """avdm-sim serve --ground-start: landed, disarmed; for 1 s nothing moves it."""
    world = SimWorld(flat, on_ground=True)
    assert not world.controller.armed
    motors = RotorsOff() if motors_kind == "rotors off" else ControllerMotors(world.controller)
    first = world.state
    rest_agl_m = world.vehicle.rest_agl_m
    assert first.t_s == 0.0 and first.ground_contact and first.thrust_n == 0.0
    assert first.agl_m == pytest.approx(rest_agl_m, abs=1e-8)
    assert first.x_m == pytest.approx(flat.start_x_m, abs=1e-9) and first.y_m == 0.0
    frame_rate_hz = flat.config.camera.frame_rate_hz
    states = [world.step(motors)[0] for _ in range(round(1.0 * frame_rate_hz))]
    assert states[-1].t_s == pytest.approx(1.0, abs=1e-12)
    assert all(s.ground_contact for s in states)
    assert max(abs(s.agl_m - rest_agl_m) for s in states) < 1e-6  # neither drops nor bounces
    assert max(abs(s.vz_up_m_s) for s in states) < 1e-5
    assert max(abs(s.x_m - first.x_m) for s in states) < 1e-8  # no slide ...
    assert max(abs(s.y_m - first.y_m) for s in states) < 1e-8  # ... and no drift sideways
    assert max(math.hypot(s.vx_m_s, s.vy_m_s) for s in states) < 1e-7
    assert max(_largest_angle_rad(s) for s in states) < 1e-7  # level on its four skids
    assert all(s.thrust_n == 0.0 for s in states)


def test_that_a_hover_start_held_by_the_worlds_controller_stays_put_asked_every_autopilot_period(flat: Scenario) -> None:
    """Armed, in Hold, level at the start height with the rotors at the hover thrust: an
    equilibrium, so nothing moves for 2 s. The controller is asked at every autopilot period
    (250 Hz against 1 kHz physics and 200 Hz frames) with that period and the state then."""
    world = SimWorld(flat)
    assert world.controller.armed
    motors = ControllerMotors(world.controller)
    first = world.state
    c = flat.config
    assert not first.ground_contact and first.agl_m == pytest.approx(c.start_agl_m, abs=1e-8)
    assert first.thrust_n == pytest.approx(c.vehicle.hover_thrust_n, rel=1e-12)
    states = [world.step(motors)[0] for _ in range(round(2.0 * c.camera.frame_rate_hz))]
    assert max(_distance_m(s, first) for s in states) < 1e-3
    assert max(_largest_angle_rad(s) for s in states) < 1e-6
    assert not any(s.ground_contact for s in states)
    period_s = 1.0 / c.autopilot.rate_hz
    assert len(motors.calls) == round(2.0 * c.autopilot.rate_hz)
    assert motors.calls[0][0] == first
    for k, (state, dt_s) in enumerate(motors.calls):
        assert dt_s == pytest.approx(period_s, rel=1e-12)
        assert state.t_s == pytest.approx(k * period_s, abs=1e-12)


def test_that_the_worlds_controller_brings_a_kicked_hover_back_within_centimetres_in_2_s(flat: Scenario) -> None:
    """0.1 s of an extra 1 N of thrust and (0.05, 0.05, 0.02) N m about every axis, added to the
    controller's command, move the vehicle (so the world flies what the motors command); Hold
    fights it off and returns to the position it latched at the start."""
    world = SimWorld(flat)
    motors = ControllerMotors(world.controller, kick=(1.0, 0.05, 0.05, 0.02), kick_until_s=0.1)
    first = world.state
    states = [world.step(motors)[0] for _ in range(round(2.0 * flat.config.camera.frame_rate_hz))]
    excursion_m = max(_distance_m(s, first) for s in states)
    assert 0.005 < excursion_m < 0.05
    assert max(_largest_angle_rad(s) for s in states) > math.radians(0.3)  # it really tipped
    assert _distance_m(states[-1], first) < 0.01
    assert _largest_angle_rad(states[-1]) < math.radians(0.5)
    assert not any(s.ground_contact for s in states)


def test_that_frame_k_comes_at_k_plus_1_over_the_frame_rate_seen_from_the_vehicle_then(flat: Scenario) -> None:
    """Each frame is a (rows, cols) uint8 image rendered from the state returned with it: the
    same as the camera renders alone from that position and attitude (its noise is counter
    based), tilted with the body while a kick rocks the vehicle."""
    world = SimWorld(flat)
    motors = ControllerMotors(world.controller, kick=(0.0, 0.1, 0.1, 0.0), kick_until_s=0.05)
    camera = flat.config.camera
    frame_dt_s = 1.0 / camera.frame_rate_hz
    assert world.t_s == 0.0 and world.frames == 0
    tilted = 0
    for k in range(40):
        state, frame = world.step(motors)
        assert state.t_s == pytest.approx((k + 1) * frame_dt_s, abs=1e-12)
        assert world.t_s == pytest.approx((k + 1) * frame_dt_s, abs=1e-12) and world.frames == k + 1
        assert world.state == state
        assert frame.shape == (camera.rows, camera.cols) and frame.dtype == np.uint8
        assert frame.std() > 10  # the grating, not a blank image
        alone = world.camera.render(state.x_m, state.y_m, state.altitude_m, k, state.pitch_rad, state.roll_rad)
        np.testing.assert_array_equal(frame, alone)
        tilted += abs(state.pitch_rad) > math.radians(0.1)
    assert tilted > 5
