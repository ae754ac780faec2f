"""The PX4-like cascade (sim_bridge.flight_control) flying a simple rigid-body quadrotor.

The plant here is not JSBSim: a 6-DoF rigid body integrated with explicit Euler at 1 kHz,
with the default vehicle of the shared conventions (1 kg, inertia 0.01 / 0.01 / 0.02 kg m^2,
a 0.02 s first-order lag on thrust and moments, linear drag 0.3 N per m/s horizontally and
0.1 vertically, g = 9.81, no wind, no ground). The controller runs at 250 Hz and its command
is held over the four physics steps in between. The targets are the issue's, which the lead
re-measures on the JSBSim vehicle.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import pytest

from avdm_common.configio import build
from avdm_common.errors import ConfigError
from sim_bridge.flight_control import (
    SETPOINT_TIMEOUT_S,
    FlightController,
    Mode,
    MulticopterConfig,
    euler_from_quaternion,
    quaternion_from_euler,
)
from sim_bridge.rigid_body import Actuators, VehicleState

RATE_HZ = 250.0
PHYSICS_DT_S = 0.001


class QuadPlant:
    """A rigid-body quadrotor: NED position and velocity, body-to-NED quaternion, FRD body
    rates; thrust along body -z and body moments through a first-order rotor lag; linear
    drag on the NED velocity; explicit Euler at ``dt_s``."""

    def __init__(
        self,
        altitude_m: float = 10.0,
        velocity_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0),
        yaw_rad: float = 0.0,
        *,
        mass_kg: float = 1.0,
        inertia_kg_m2: tuple[float, float, float] = (0.01, 0.01, 0.02),
        rotor_tau_s: float = 0.02,
        drag_h_n_per_m_s: float = 0.3,
        drag_v_n_per_m_s: float = 0.1,
        gravity_m_s2: float = 9.81,
        max_thrust_n: float = 19.62,
        max_moments_n_m: tuple[float, float, float] = (0.5, 0.5, 0.1),
        dt_s: float = PHYSICS_DT_S,
    ) -> None:
        self.m, self.inertia, self.tau, self.g = mass_kg, inertia_kg_m2, rotor_tau_s, gravity_m_s2
        self.drag = (drag_h_n_per_m_s, drag_h_n_per_m_s, drag_v_n_per_m_s)
        self.max_thrust_n, self.max_moments_n_m, self.dt = max_thrust_n, max_moments_n_m, dt_s
        self.pos = [0.0, 0.0, -altitude_m]
        self.vel = list(velocity_ned_m_s)
        self.q = list(quaternion_from_euler(0.0, 0.0, yaw_rad))
        self.omega = [0.0, 0.0, 0.0]
        self.thrust_n = mass_kg * gravity_m_s2  # in a hover
        self.moments = [0.0, 0.0, 0.0]
        self.t_s = 0.0

    def state(self) -> VehicleState:
        roll, pitch, yaw = euler_from_quaternion(self.q)
        w, x, y, z = self.q
        # specific force in body axes: R^T (a - g), with a = thrust + drag over mass
        f = (-self.drag[0] * self.vel[0] / self.m, -self.drag[1] * self.vel[1] / self.m, -self.drag[2] * self.vel[2] / self.m)
        rows = (
            (1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)),
            (2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)),
            (2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)),
        )
        drag_body = tuple(sum(r[i] * f[i] for i in range(3)) for r in rows)
        accel = (drag_body[0], drag_body[1], drag_body[2] - self.thrust_n / self.m)
        return VehicleState(
            t_s=self.t_s, x_m=self.pos[0], altitude_m=-self.pos[2], vz_up_m_s=-self.vel[2], vx_m_s=self.vel[0],
            terrain_m=0.0, agl_m=-self.pos[2], ground_contact=False, y_m=self.pos[1], vy_m_s=self.vel[1],
            roll_rad=roll, pitch_rad=pitch, yaw_rad=yaw, p_rad_s=self.omega[0], q_rad_s=self.omega[1], r_rad_s=self.omega[2],
            accel_body_m_s2=accel, thrust_n=self.thrust_n,
        )  # fmt: skip

    def step(self, act: Actuators) -> None:
        dt, tau = self.dt, self.tau
        self.thrust_n += dt / tau * (min(max(act.thrust_n, 0.0), self.max_thrust_n) - self.thrust_n)
        for i in range(3):
            lim = self.max_moments_n_m[i]
            self.moments[i] += dt / tau * (min(max(act.moments_n_m[i], -lim), lim) - self.moments[i])
        w, x, y, z = self.q
        body_z = (2 * (w * y + x * z), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y))
        force = [-self.thrust_n * body_z[i] - self.drag[i] * self.vel[i] for i in range(3)]
        force[2] += self.m * self.g
        j, om = self.inertia, self.omega
        j_om = (j[0] * om[0], j[1] * om[1], j[2] * om[2])
        gyro = (om[1] * j_om[2] - om[2] * j_om[1], om[2] * j_om[0] - om[0] * j_om[2], om[0] * j_om[1] - om[1] * j_om[0])
        om_dot = [(self.moments[i] - gyro[i]) / j[i] for i in range(3)]
        p, q, r = om
        q_dot = (-x * p - y * q - z * r, w * p + y * r - z * q, w * q - x * r + z * p, w * r + x * q - y * p)
        for i in range(3):
            self.pos[i] += dt * self.vel[i]
            self.vel[i] += dt * force[i] / self.m
            self.omega[i] += dt * om_dot[i]
        self.q = [self.q[i] + 0.5 * dt * q_dot[i] for i in range(4)]
        n = math.sqrt(sum(c * c for c in self.q))
        self.q = [c / n for c in self.q]
        self.t_s += dt


def fly(
    ctl: FlightController,
    plant: QuadPlant,
    seconds: float,
    on_step: Callable[[VehicleState, Actuators], None] | None = None,
) -> list[VehicleState]:
    """Run the loop for ``seconds``: the state at each control step (before it), in order."""
    substeps = round(1.0 / (RATE_HZ * plant.dt))
    states = []
    for _ in range(round(seconds * RATE_HZ)):
        s = plant.state()
        states.append(s)
        act = ctl.control(s, 1.0 / RATE_HZ)
        if on_step is not None:
            on_step(s, act)
        for _ in range(substeps):
            plant.step(act)
    return states


def hovering(
    config: MulticopterConfig | None = None, seconds: float = 1.0, **plant_kw: float
) -> tuple[FlightController, QuadPlant]:
    ctl = FlightController(config, armed=True)
    plant = QuadPlant(**plant_kw)  # type: ignore[arg-type]
    fly(ctl, plant, seconds)
    return ctl, plant


def settled_from_s(values: list[float], target: float, tolerance: float) -> float:
    """The first time (s) after which every value is within ``tolerance`` of ``target``."""
    for k in range(len(values)):
        if all(abs(v - target) <= tolerance for v in values[k:]):
            return k / RATE_HZ
    return math.inf


def tilt_deg(s: VehicleState) -> float:
    return math.degrees(math.acos(min(1.0, math.cos(s.roll_rad) * math.cos(s.pitch_rad))))


def test_that_in_a_still_hover_it_commands_the_weight_and_no_moment() -> None:
    ctl = FlightController(armed=True)
    act = ctl.control(QuadPlant().state(), 0.004)
    assert act.thrust_n == pytest.approx(1.0 * 9.81)  # MPC_THR_HOVER of max_thrust_n
    assert act.moments_n_m == (0.0, 0.0, 0.0)
    assert ctl.status.attitude_setpoint_q_wxyz == pytest.approx((1.0, 0.0, 0.0, 0.0))
    assert ctl.mode is Mode.HOLD and ctl.status.position_setpoint_ned_m == (0.0, 0.0, -10.0)  # latched at once


# -- the targets --------------------------------------------------------------


def test_that_a_3_m_s_north_setpoint_from_a_hover_is_tracked_within_10_percent_in_3_s() -> None:
    ctl, plant = hovering()
    ctl.set_velocity(3.0, 0.0, 0.0)
    states = fly(ctl, plant, 8.0)
    assert settled_from_s([s.vx_m_s for s in states], 3.0, 0.3) <= 3.0
    assert states[-1].vx_m_s == pytest.approx(3.0, abs=0.06)  # the integrator takes the drag
    assert max(abs(s.vy_m_s) for s in states) < 0.01
    assert max(abs(s.altitude_m - 10.0) for s in states) < 0.05
    assert min(math.degrees(s.pitch_rad) for s in states) < -2.0  # nose down to accelerate
    # cruising against 0.3 N per m/s of drag takes atan(0.9 / 9.81) = 5.2 deg of pitch
    assert math.degrees(states[-1].pitch_rad) == pytest.approx(-5.24, abs=0.1)


def test_that_a_zero_setpoint_stops_a_3_m_s_cruise_within_4_s_and_it_pitches_up_to_brake() -> None:
    ctl, plant = hovering()
    ctl.set_velocity(3.0, 0.0, 0.0)
    fly(ctl, plant, 8.0)
    ctl.set_velocity(0.0, 0.0, 0.0)
    states = fly(ctl, plant, 8.0)
    speeds = [math.hypot(s.vx_m_s, s.vy_m_s) for s in states]
    assert settled_from_s(speeds, 0.0, 0.3) <= 4.0
    assert speeds[-1] < 0.02
    assert max(math.degrees(s.pitch_rad) for s in states) >= 2.0
    # MPC_ACC_HOR (3 m/s^2) bounds the braking: atan(3 / 9.81) = 17 deg at most, plus the drag's share
    assert max(tilt_deg(s) for s in states) < 18.0


@pytest.mark.parametrize(("down_m_s", "within_s"), [(-1.0, 1.0), (1.0, 1.0), (-3.0, 1.5), (1.5, 1.5)])
def test_that_vertical_velocity_steps_are_tracked(down_m_s: float, within_s: float) -> None:
    ctl, plant = hovering()
    ctl.set_velocity(0.0, 0.0, down_m_s)
    states = fly(ctl, plant, 4.0)
    vz_down = [-s.vz_up_m_s for s in states]
    assert settled_from_s(vz_down, down_m_s, 0.1 * abs(down_m_s)) <= within_s
    assert vz_down[-1] == pytest.approx(down_m_s, abs=0.02)
    assert max(math.hypot(s.vx_m_s, s.vy_m_s) for s in states) < 0.01


def test_that_velocity_setpoints_beyond_px4s_limits_are_flown_at_the_limits() -> None:
    config = MulticopterConfig(mpc_xy_vel_max_m_s=2.0, mpc_z_vel_max_up_m_s=1.0, mpc_z_vel_max_dn_m_s=0.5)
    ctl, plant = hovering(config)
    ctl.set_velocity(3.0, 4.0, -2.0)  # 5 m/s horizontally: scaled to 2 along the same direction
    states = fly(ctl, plant, 8.0)
    assert ctl.status.velocity_setpoint_ned_m_s == pytest.approx((1.2, 1.6, -1.0))
    assert (states[-1].vx_m_s, states[-1].vy_m_s, states[-1].vz_up_m_s) == pytest.approx((1.2, 1.6, 1.0), abs=0.05)
    ctl.set_velocity(0.0, 0.0, 3.0)
    states = fly(ctl, plant, 4.0)
    assert states[-1].vz_up_m_s == pytest.approx(-0.5, abs=0.02)


def test_that_hold_brakes_and_then_holds_the_position_and_altitude_where_it_stopped() -> None:
    ctl, plant = hovering()
    ctl.set_velocity(3.0, 1.0, 0.0)
    fly(ctl, plant, 6.0)
    ctl.hold()
    assert ctl.mode is Mode.HOLD
    states = fly(ctl, plant, 14.0)
    speeds = [math.hypot(s.vx_m_s, s.vy_m_s) for s in states]
    stop = next(k for k, v in enumerate(speeds) if v < ctl.config.hold_latch_xy_m_s)
    assert stop / RATE_HZ < 3.0  # the tail is the velocity integrator letting go of the drag it held
    stopped = states[stop]
    after = states[stop:]
    drift = max(math.hypot(s.x_m - stopped.x_m, s.y_m - stopped.y_m) for s in after)
    assert drift < 0.1
    assert max(abs(s.altitude_m - 10.0) for s in states) < 0.05
    assert math.hypot(states[-1].x_m - stopped.x_m, states[-1].y_m - stopped.y_m) < 0.03  # back where it stopped
    assert ctl.status.position_setpoint_ned_m == pytest.approx((stopped.x_m, stopped.y_m, -10.0), abs=0.01)
    ctl.hold()  # again: the latched position stays
    assert ctl.status.position_setpoint_ned_m == pytest.approx((stopped.x_m, stopped.y_m, -10.0), abs=0.01)
    fly(ctl, plant, 0.1)
    assert ctl.status.position_setpoint_ned_m == pytest.approx((stopped.x_m, stopped.y_m, -10.0), abs=0.01)


def test_that_a_climb_rate_keeps_the_horizontal_position_and_hold_then_keeps_the_altitude() -> None:
    ctl, plant = hovering()
    ctl.set_climb_rate(1.0)
    states = fly(ctl, plant, 5.0)
    assert settled_from_s([s.vz_up_m_s for s in states], 1.0, 0.1) <= 1.0
    assert max(math.hypot(s.x_m, s.y_m) for s in states) < 0.01
    ctl.set_climb_rate(-0.5)
    states = fly(ctl, plant, 4.0)
    assert states[-1].vz_up_m_s == pytest.approx(-0.5, abs=0.02)
    ctl.hold()
    states = fly(ctl, plant, 6.0)
    latched = -ctl.status.position_setpoint_ned_m[2]  # type: ignore[index]
    assert max(abs(s.altitude_m - latched) for s in states[-4 * 250 :]) < 0.02
    assert abs(states[-1].vz_up_m_s) < 0.01
    assert math.hypot(states[-1].x_m, states[-1].y_m) < 0.01


def test_that_an_attitude_setpoint_is_followed_a_5_deg_pitch_step_within_0_5_s() -> None:
    ctl, plant = hovering()
    ctl.set_attitude(quaternion_from_euler(0.0, math.radians(5.0), 0.0), 0.5)
    assert ctl.mode is Mode.ATTITUDE
    states = fly(ctl, plant, 1.0)
    pitch_deg = [math.degrees(s.pitch_rad) for s in states]
    assert settled_from_s(pitch_deg, 5.0, 0.25) <= 0.5
    assert max(abs(s.roll_rad) for s in states) < 1e-6
    assert max(abs(s.yaw_rad) for s in states) < 1e-6
    # the thrust is flown as commanded, not as a velocity loop would
    ctl.set_attitude((1.0, 0.0, 0.0, 0.0), 0.7)
    act = ctl.control(plant.state(), 1.0 / RATE_HZ)
    assert act.thrust_n == pytest.approx(0.7 * 19.62)
    states = fly(ctl, plant, 1.0)
    assert states[-1].vz_up_m_s > 3.0


def test_that_a_roll_and_yaw_attitude_is_followed_from_a_non_unit_quaternion() -> None:
    ctl, plant = hovering()
    q = quaternion_from_euler(math.radians(-8.0), 0.0, math.radians(30.0))
    ctl.set_attitude(tuple(2.0 * c for c in q), 0.5)  # normalised, as PX4 does
    states = fly(ctl, plant, 4.0)
    roll, pitch, yaw = (math.degrees(a) for a in (states[-1].roll_rad, states[-1].pitch_rad, states[-1].yaw_rad))
    assert (roll, pitch, yaw) == pytest.approx((-8.0, 0.0, 30.0), abs=0.3)
    assert states[-1].vy_m_s < -0.5  # rolled left, it accelerates west


def test_that_a_yaw_setpoint_is_flown_and_the_position_kept() -> None:
    ctl, plant = hovering()
    ctl.set_velocity(0.0, 0.0, 0.0, yaw_rad=math.radians(90.0))
    states = fly(ctl, plant, 8.0)
    yaw_deg = [math.degrees(s.yaw_rad) for s in states]
    assert settled_from_s(yaw_deg, 90.0, 5.0) <= 1.5
    assert settled_from_s(yaw_deg, 90.0, 1.0) <= 5.0
    assert max(math.hypot(s.vx_m_s, s.vy_m_s) for s in states) < 0.05
    assert max(tilt_deg(s) for s in states) < 1.0  # yaw de-prioritised: it turns level
    ctl.set_velocity(0.0, 0.0, 0.0, yaw_rad=math.radians(-170.0))  # the short way, through 180
    states = fly(ctl, plant, 8.0)
    assert math.degrees(states[-1].yaw_rad) == pytest.approx(-170.0, abs=1.0)
    assert all(math.degrees(s.yaw_rad) > 85.0 or math.degrees(s.yaw_rad) < -165.0 for s in states)  # never through 0


def test_that_a_yaw_rate_is_flown_and_without_either_the_heading_is_held() -> None:
    ctl, plant = hovering(yaw_rad=0.3)
    ctl.set_velocity(0.0, 0.0, 0.0, yaw_rate_rad_s=0.5)
    states = fly(ctl, plant, 4.0)
    assert settled_from_s([s.r_rad_s for s in states], 0.5, 0.05) <= 0.5
    # PX4 flies a yaw rate alone with the yaw setpoint at the current yaw: no heading
    # correction, so the rate loop's integrator leaves a few per cent that fade slowly
    turned_rad = states[-1].yaw_rad - states[250].yaw_rad
    assert turned_rad / 3.0 == pytest.approx(0.5, rel=0.05)
    ctl.set_velocity(2.0, 0.0, 0.0)  # no yaw, no yaw rate: hold the heading it has now
    heading = plant.state().yaw_rad
    states = fly(ctl, plant, 6.0)
    assert states[-1].r_rad_s == pytest.approx(0.0, abs=1e-3)
    assert states[-1].yaw_rad == pytest.approx(heading, abs=math.radians(3.0))  # the turn's overshoot comes back
    assert states[-1].vx_m_s == pytest.approx(2.0, abs=0.1)  # north, whatever the heading


def test_that_the_tilt_never_exceeds_mpc_tiltmax_air() -> None:
    config = MulticopterConfig(mpc_tiltmax_air_deg=20.0, mpc_acc_hor_m_s2=15.0)  # the tilt is the only limit
    ctl, plant = hovering(config)
    setpoint_tilts_deg = []

    def record(_s: VehicleState, _a: Actuators) -> None:
        _w, x, y, _z = ctl.status.attitude_setpoint_q_wxyz
        setpoint_tilts_deg.append(math.degrees(math.acos(1 - 2 * (x * x + y * y))))

    states = []
    for north, east in ((10.0, 0.0), (-10.0, 0.0), (0.0, 10.0), (7.0, -7.0)):
        ctl.set_velocity(north, east, -1.0)
        states += fly(ctl, plant, 4.0, record)
    assert max(setpoint_tilts_deg) == pytest.approx(20.0, abs=1e-6)  # it was reached...
    assert max(setpoint_tilts_deg) <= 20.0 + 1e-9  # ...and never exceeded
    assert max(tilt_deg(s) for s in states) <= 20.0


def test_that_a_setpoint_missing_an_axis_is_rejected_as_px4_does_last_valid_then_stop() -> None:
    ctl, plant = hovering()
    ctl.set_velocity(3.0, 0.0, 0.0)
    fly(ctl, plant, 6.0)
    ctl.set_velocity(3.0, 0.0, 0.0)  # streamed: the last one just now
    ctl.set_velocity(None, None, -1.0)  # PX4: no setpoint for north and east -> update() fails
    before_timeout = fly(ctl, plant, SETPOINT_TIMEOUT_S - 0.01)
    assert not ctl.status.setpoint_valid
    assert ctl.status.velocity_setpoint_ned_m_s == pytest.approx((3.0, 0.0, 0.0))  # the last valid one
    assert before_timeout[-1].vx_m_s == pytest.approx(3.0, abs=0.1)
    states = fly(ctl, plant, 6.0)
    assert ctl.status.velocity_setpoint_ned_m_s == (0.0, 0.0, 0.0)  # "Failsafe: stop and wait"
    assert not ctl.status.setpoint_valid
    assert abs(states[-1].vz_up_m_s) < 0.01 and math.hypot(states[-1].vx_m_s, states[-1].vy_m_s) < 0.02
    assert max(s.altitude_m for s in states) < 10.1  # it never climbed at the 1 m/s it was sent
    ctl.set_velocity(0.0, 1.0, 0.0)  # a valid one again
    states = fly(ctl, plant, 4.0)
    assert ctl.status.setpoint_valid
    assert states[-1].vy_m_s == pytest.approx(1.0, abs=0.05)
    ctl.set_velocity(1.0, None, 0.0)  # north without east: PX4 wants them in pairs
    fly(ctl, plant, 0.02)
    assert ctl.status.velocity_setpoint_ned_m_s == (0.0, 0.0, 0.0)  # the last valid is 4 s old: stop at once


def test_that_disarmed_it_commands_nothing_and_arming_starts_the_integrators_afresh() -> None:
    ctl, plant = hovering()
    ctl.set_velocity(2.0, 0.0, 0.0)
    fly(ctl, plant, 3.0)
    ctl.disarm()
    assert not ctl.armed
    act = ctl.control(plant.state(), 1.0 / RATE_HZ)
    assert act == Actuators(0.0, (0.0, 0.0, 0.0))
    assert FlightController().control(plant.state(), 0.004) == Actuators(0.0, (0.0, 0.0, 0.0))  # starts disarmed
    # re-armed, it flies exactly as a freshly armed controller from the same state
    state = plant.state()
    ctl.arm()
    fresh = FlightController(armed=True)
    fresh.set_velocity(2.0, 0.0, 0.0)
    for k in range(50):
        s = dataclasses.replace(state, t_s=state.t_s + k * 0.004, pitch_rad=state.pitch_rad + 0.001 * k)
        assert ctl.control(s, 0.004) == fresh.control(s, 0.004)


def test_that_the_same_flight_is_the_same_bit_for_bit() -> None:
    def flight() -> list[Actuators]:
        acts: list[Actuators] = []
        ctl, plant = hovering()
        for sp in ((3.0, 0.0, -0.5), (0.0, -2.0, 0.5), (0.0, 0.0, 0.0)):
            ctl.set_velocity(*sp, yaw_rad=0.4)
            fly(ctl, plant, 1.5, lambda _s, a: acts.append(a))
        ctl.hold()
        fly(ctl, plant, 1.5, lambda _s, a: acts.append(a))
        return acts

    assert flight() == flight()


def test_that_on_the_ground_the_integrators_do_not_wind_up() -> None:
    ctl = FlightController(armed=True)
    ctl.set_climb_rate(0.0)
    # tilted on its skids and sliding: errors in velocity (the hold brakes) and in attitude
    ground = dataclasses.replace(QuadPlant(altitude_m=0.1).state(), ground_contact=True, pitch_rad=0.02, vx_m_s=0.5)
    first = ctl.control(ground, 0.004)
    for _ in range(500):
        last = ctl.control(ground, 0.004)
    assert last == first  # constant errors on the ground integrate nothing
    airborne = dataclasses.replace(ground, ground_contact=False)
    in_air = [ctl.control(airborne, 0.004) for _ in range(3)]
    assert in_air[0] != in_air[1] != in_air[2]  # in the air the same errors integrate


# -- setpoints and config are checked -------------------------------------------------


NAN, INF = math.nan, math.inf


@pytest.mark.parametrize(
    "call",
    [
        lambda c: c.set_velocity(NAN, 0.0, 0.0),
        lambda c: c.set_velocity(0.0, INF, 0.0),
        lambda c: c.set_velocity(0.0, 0.0, -INF),
        lambda c: c.set_velocity(0.0, 0.0, 0.0, yaw_rad=NAN),
        lambda c: c.set_velocity(0.0, 0.0, 0.0, yaw_rate_rad_s=INF),
        lambda c: c.set_velocity(None, None, NAN),
        lambda c: c.set_velocity(True, 0.0, 0.0),
        lambda c: c.set_climb_rate(NAN),
        lambda c: c.set_attitude((NAN, 0.0, 0.0, 0.0), 0.5),
        lambda c: c.set_attitude((1.0, 0.0, 0.0), 0.5),
        lambda c: c.set_attitude((0.0, 0.0, 0.0, 0.0), 0.5),
        lambda c: c.set_attitude((1.0, 0.0, 0.0, 0.0), NAN),
        lambda c: c.set_attitude((1.0, 0.0, 0.0, 0.0), 1.01),
        lambda c: c.set_attitude((1.0, 0.0, 0.0, 0.0), -0.01),
        lambda c: c.set_attitude((1.0, 0.0, 0.0, 0.0), 0.5, (0.0, NAN, 0.0)),
        lambda c: c.set_attitude((1.0, 0.0, 0.0, 0.0), 0.5, (0.0, 0.0)),
    ],
)
def test_that_bad_setpoints_are_rejected_and_change_nothing(call: Callable[[FlightController], None]) -> None:
    ctl = FlightController(armed=True)
    ctl.set_velocity(1.0, 0.0, 0.0)
    with pytest.raises(ValueError):
        call(ctl)
    assert ctl.mode is Mode.VELOCITY
    ctl.control(QuadPlant().state(), 0.004)
    assert ctl.status.setpoint_valid
    assert ctl.status.velocity_setpoint_ned_m_s == pytest.approx((1.0, 0.0, 0.0))


@pytest.mark.parametrize("dt_s", [0.0, -0.004, NAN, INF])
def test_that_a_bad_time_step_is_rejected(dt_s: float) -> None:
    with pytest.raises(ValueError, match="dt_s"):
        FlightController(armed=True).control(QuadPlant().state(), dt_s)


@pytest.mark.parametrize("field", ["x_m", "vy_m_s", "vz_up_m_s", "pitch_rad", "r_rad_s"])
def test_that_a_non_finite_state_is_rejected(field: str) -> None:
    state = dataclasses.replace(QuadPlant().state(), **{field: NAN})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="state"):
        FlightController(armed=True).control(state, 0.004)


@pytest.mark.parametrize("field", [f.name for f in dataclasses.fields(MulticopterConfig)])
def test_that_every_config_key_is_checked(field: str) -> None:
    for bad in (NAN, INF, -1.0, "1.0", True):
        with pytest.raises(ConfigError, match=f"^{field}: "):
            MulticopterConfig(**{field: bad})  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("changes", "key"),
    [
        ({"mpc_tiltmax_air_deg": 90.0}, "mpc_tiltmax_air_deg"),
        ({"mpc_tiltmax_air_deg": 0.0}, "mpc_tiltmax_air_deg"),
        ({"mpc_thr_hover": 0.1}, "mpc_thr_hover"),
        ({"mpc_thr_hover": 1.0}, "mpc_thr_hover"),
        ({"mpc_thr_max": 1.2}, "mpc_thr_max"),
        ({"mc_yaw_weight": 1.5}, "mc_yaw_weight"),
        ({"mpc_xy_vel_p_acc": 0.0}, "mpc_xy_vel_p_acc"),
        ({"mc_rollrate_k": 0.0}, "mc_rollrate_k"),
        ({"rate_hz": 0.0}, "rate_hz"),
        ({"max_thrust_n": 9.0}, "max_thrust_n"),  # cannot lift 1 kg
        ({"mass_kg": 2.0}, "max_thrust_n"),
    ],
)
def test_that_out_of_range_config_values_name_their_key(changes: dict[str, float], key: str) -> None:
    with pytest.raises(ConfigError, match=f"^{key}: "):
        MulticopterConfig(**changes)


def test_that_the_config_loads_from_a_mapping_and_unknown_keys_are_named() -> None:
    assert build(MulticopterConfig, {"mpc_xy_p": 1.2}).mpc_xy_p == 1.2
    with pytest.raises(ConfigError, match="mpc_xy_pp: unknown key"):
        build(MulticopterConfig, {"mpc_xy_pp": 1.2})


PX4_NAMES = {
    "MPC_XY_P": 0.95, "MPC_Z_P": 1.0, "MPC_XY_VEL_P_ACC": 1.8, "MPC_XY_VEL_I_ACC": 0.4, "MPC_XY_VEL_D_ACC": 0.2,
    "MPC_Z_VEL_P_ACC": 4.0, "MPC_Z_VEL_I_ACC": 2.0, "MPC_Z_VEL_D_ACC": 0.0, "MPC_VELD_LP": 5.0,
    "MPC_XY_VEL_MAX": 12.0, "MPC_Z_VEL_MAX_UP": 3.0, "MPC_Z_VEL_MAX_DN": 1.5, "MPC_ACC_HOR": 3.0,
    "MPC_ACC_UP_MAX": 4.0, "MPC_ACC_DOWN_MAX": 3.0, "MPC_TILTMAX_AIR": 45.0, "MPC_THR_HOVER": 0.5,
    "MPC_THR_MIN": 0.12, "MPC_THR_MAX": 1.0, "MPC_THR_XY_MARG": 0.3,
    "MC_ROLL_P": 6.5, "MC_PITCH_P": 6.5, "MC_YAW_P": 2.8, "MC_YAW_WEIGHT": 0.4,
    "MC_ROLLRATE_MAX": 220.0, "MC_PITCHRATE_MAX": 220.0, "MC_YAWRATE_MAX": 200.0,
    "MC_ROLLRATE_P": 0.15, "MC_ROLLRATE_I": 0.2, "MC_ROLLRATE_D": 0.003, "MC_ROLLRATE_FF": 0.0, "MC_ROLLRATE_K": 4.0,
    "MC_RR_INT_LIM": 0.3,
    "MC_PITCHRATE_P": 0.15, "MC_PITCHRATE_I": 0.2, "MC_PITCHRATE_D": 0.003, "MC_PITCHRATE_FF": 0.0,
    "MC_PITCHRATE_K": 4.0, "MC_PR_INT_LIM": 0.3,
    "MC_YAWRATE_P": 0.2, "MC_YAWRATE_I": 0.1, "MC_YAWRATE_D": 0.0, "MC_YAWRATE_FF": 0.0, "MC_YAWRATE_K": 5.0,
    "MC_YR_INT_LIM": 0.3, "IMU_DGYRO_CUTOFF": 20.0,
}  # fmt: skip


def test_that_params_are_px4s_names_and_values_read_only() -> None:
    ctl = FlightController()
    assert dict(ctl.params) == PX4_NAMES
    with pytest.raises(TypeError):
        ctl.params["MPC_XY_P"] = 2.0  # type: ignore[index]


def test_that_a_param_set_gives_a_checked_config_the_controller_flies_from_then_on() -> None:
    ctl, plant = hovering()
    new = ctl.config.with_params({"MPC_XY_VEL_MAX": 1.0, "MPC_TILTMAX_AIR": 30.0})
    assert (new.mpc_xy_vel_max_m_s, new.mpc_tiltmax_air_deg) == (1.0, 30.0)
    assert new.params["MPC_XY_VEL_MAX"] == 1.0
    with pytest.raises(ConfigError, match="MPC_NOPE: not a parameter"):
        ctl.config.with_params({"MPC_NOPE": 1.0})
    with pytest.raises(ConfigError, match="mpc_tiltmax_air_deg: "):
        ctl.config.with_params({"MPC_TILTMAX_AIR": 95.0})
    ctl.set_config(new)
    ctl.set_velocity(3.0, 0.0, 0.0)
    states = fly(ctl, plant, 6.0)
    assert states[-1].vx_m_s == pytest.approx(1.0, abs=0.05)


def test_that_euler_angles_and_quaternions_convert_both_ways() -> None:
    for angles in ((0.1, -0.2, 0.3), (-1.0, 0.5, 3.0), (0.0, 0.0, -2.5)):
        q = quaternion_from_euler(*angles)
        assert sum(c * c for c in q) == pytest.approx(1.0)
        assert euler_from_quaternion(q) == pytest.approx(angles)
    assert quaternion_from_euler(0.0, 0.0, math.pi / 2) == pytest.approx((math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)))
