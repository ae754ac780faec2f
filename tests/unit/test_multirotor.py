"""The JSBSim rigid-body multirotor against the rigid-body equations, with the real JSBSim.

JSBSim integrates with explicit Euler (translation, body rates) and Buss' quaternion exponential
(attitude) at dt = 1 ms; every force is the one at the start of its step. So, for a constant
force F, v[n] = v0 + n dt F / m and x[n] = x0 + dt (v0 n + dt F / m n (n - 1) / 2); for a constant
moment, q[n] = n dt M / I and theta[n] = dt^2 M / I n (n - 1) / 2; a first-order lag
r[n+1] = a r[n] + (1 - a) u with a = exp(-dt / tau).
"""

from __future__ import annotations

import dataclasses
import math
import statistics
import time

import pytest

from avdm_common.configio import build
from avdm_common.errors import ConfigError
from sim_bridge.jsbsim_vehicle import (
    Actuators,
    JSBSimMultirotor,
    MultirotorConfig,
    Turbulence,
    VehicleState,
    WindConfig,
)

G = 9.81
DT = 0.001
NO_DRAG = MultirotorConfig(drag_horizontal_n_per_m_s=0.0, drag_vertical_n_per_m_s=0.0)
EARTH_RADIUS_M = 6378137.0  # the datum sphere of quad.xml


def flat(x_m: float) -> float:
    return 0.0


def hover(vehicle: JSBSimMultirotor) -> Actuators:
    return Actuators(vehicle.hover_thrust_n)


# -- hover, gravity, the specific force ------------------------------------------------------


def test_that_hover_thrust_holds_the_vehicle_within_a_millimetre_for_2_s() -> None:
    vehicle = JSBSimMultirotor(MultirotorConfig(), flat, x0_m=3.0, altitude0_m=1.5)
    start = vehicle.state
    assert start.thrust_n == pytest.approx(G, rel=1e-15)  # the rotors start at the hover thrust
    states = [vehicle.step(hover(vehicle)) for _ in range(2000)]
    assert states[-1].t_s == pytest.approx(2.0)
    for s in states:
        drift_m = math.dist((s.x_m, s.y_m, s.altitude_m), (start.x_m, start.y_m, start.altitude_m))
        assert drift_m < 1e-3
        assert max(abs(s.roll_rad), abs(s.pitch_rad), abs(s.yaw_rad)) < 1e-12
        assert max(abs(s.p_rad_s), abs(s.q_rad_s), abs(s.r_rad_s)) < 1e-12
        assert not s.ground_contact
    end = states[-1]
    assert abs(end.altitude_m - start.altitude_m) < 1e-9  # in fact far better than a millimetre
    # An accelerometer in a level hover reads -g along body z.
    assert end.accel_body_m_s2 == pytest.approx((0.0, 0.0, -G), abs=1e-9)
    assert end.wind_ned_m_s == (0.0, 0.0, 0.0)


def test_that_without_thrust_it_falls_at_g_and_its_accelerometer_reads_zero() -> None:
    vehicle = JSBSimMultirotor(NO_DRAG, flat, altitude0_m=50.0)
    vehicle.reset(0.0, 50.0, thrust0_n=0.0)
    z0 = vehicle.state.altitude_m
    for n in (250, 500, 1000):
        state = vehicle.advance(Actuators(0.0), n - round(vehicle.state.t_s / DT))
        assert -state.vz_up_m_s / state.t_s == pytest.approx(G, rel=1e-9)
        assert (z0 - state.altitude_m) / (DT * DT * n * (n - 1) / 2) == pytest.approx(G, rel=1e-9)  # Euler
        assert state.accel_body_m_s2 == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
        assert state.thrust_n == 0.0


def test_that_the_vertical_drag_acts_on_the_climb_rate() -> None:
    cfg = MultirotorConfig()
    vehicle = JSBSimMultirotor(cfg, flat, altitude0_m=50.0)
    vehicle.reset(0.0, 50.0, velocity0_ned_m_s=(0.0, 0.0, -1.0))  # climbing at 1 m/s, hover thrust
    k_dt_over_m = cfg.drag_vertical_n_per_m_s * DT / cfg.mass_kg
    state = vehicle.advance(hover(vehicle), 1000)
    assert state.vz_up_m_s == pytest.approx((1.0 - k_dt_over_m) ** 1000, rel=1e-9)
    # The accelerometer feels the drag too: -k vz / m along body z, on top of the thrust.
    assert state.accel_body_m_s2[2] == pytest.approx(-G + cfg.drag_vertical_n_per_m_s * state.vz_up_m_s, rel=1e-9)


# -- moments and attitude ---------------------------------------------------------------------


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_that_a_body_moment_accelerates_that_axis_at_moment_over_inertia(axis: int) -> None:
    cfg = MultirotorConfig(ixx_kg_m2=0.012, iyy_kg_m2=0.017, izz_kg_m2=0.025)  # not the default
    inertia = (cfg.ixx_kg_m2, cfg.iyy_kg_m2, cfg.izz_kg_m2)[axis]
    moment_n_m = (0.05, -0.08, 0.03)[axis]
    moments = tuple(moment_n_m if i == axis else 0.0 for i in range(3))
    vehicle = JSBSimMultirotor(cfg, flat, altitude0_m=20.0)
    command = Actuators(vehicle.hover_thrust_n, moments)  # type: ignore[arg-type]
    keep = math.exp(-DT / cfg.rotor_time_constant_s)
    rate_rad_s, applied_n_m, states = 0.0, 0.0, []
    for _ in range(300):
        states.append(vehicle.step(command))
        rate_rad_s += DT * applied_n_m / inertia  # the step integrates the lag's value at its start
        applied_n_m = keep * applied_n_m + (1.0 - keep) * moment_n_m
        rates = (states[-1].p_rad_s, states[-1].q_rad_s, states[-1].r_rad_s)
        assert rates[axis] == pytest.approx(rate_rad_s, rel=1e-6, abs=1e-12)
        assert all(abs(rates[i]) < 1e-12 for i in range(3) if i != axis)
    # Once the rotors have caught up (15 time constants), d(rate)/dt = M / I to within 1 %.
    rates_late = [(s.p_rad_s, s.q_rad_s, s.r_rad_s)[axis] for s in states[-2:]]
    assert (rates_late[1] - rates_late[0]) / DT == pytest.approx(moment_n_m / inertia, rel=0.01)
    assert abs(rates_late[1]) > 0.3


def test_that_jsbsims_inertia_is_the_configs() -> None:
    cfg = MultirotorConfig(mass_kg=1.7, ixx_kg_m2=0.02, iyy_kg_m2=0.03, izz_kg_m2=0.045)
    vehicle = JSBSimMultirotor(cfg, flat, altitude0_m=5.0)
    # The constructor checks it (to 1e-9) and raises otherwise; read back once more here.
    slug_ft2 = 14.593902937206364 * 0.3048**2
    for axes, want in (("xx", 0.02), ("yy", 0.03), ("zz", 0.045)):
        assert vehicle._node(f"inertia/i{axes}-slugs_ft2").get_double_value() * slug_ft2 == pytest.approx(want, rel=1e-9)
    assert vehicle.hover_thrust_n == pytest.approx(1.7 * G)
    assert vehicle.state.thrust_n == pytest.approx(1.7 * G)


def test_that_a_positive_pitch_moment_raises_the_nose_and_the_pitch_is_the_integral_of_q() -> None:
    """Buss' exponential turns the attitude by exactly q dt at the rate of the step's start, so
    for pure pitch theta[n+1] = theta[n] + dt q[n]. The pitch is relative to the local level,
    which on the datum sphere turns by (x - x0) / R under the vehicle as it moves north."""
    vehicle = JSBSimMultirotor(MultirotorConfig(), flat, altitude0_m=30.0)
    theta_rad, previous_q, x0_m = 0.0, 0.0, vehicle.state.x_m
    for n in range(1500):  # nose up, then down again, then hold
        pitch_n_m = 0.02 if n < 400 else (-0.02 if n < 800 else 0.0)
        state = vehicle.step(Actuators(vehicle.hover_thrust_n, (0.0, pitch_n_m, 0.0)))
        theta_rad += DT * previous_q
        previous_q = state.q_rad_s
        assert state.pitch_rad == pytest.approx(theta_rad + (state.x_m - x0_m) / EARTH_RADIUS_M, abs=1e-12)
        assert abs(state.roll_rad) < 1e-12 and abs(state.yaw_rad) < 1e-12
    assert math.degrees(theta_rad) > 5.0  # it really pitched up
    assert state.x_m - x0_m < -0.001  # and the thrust, tilted back, moved it south


def test_that_euler_angles_follow_the_body_rates_in_a_three_axis_manoeuvre() -> None:
    """ZYX kinematics: phi' = p + (q sin phi + r cos phi) tan theta, theta' = q cos phi - r sin phi,
    psi' = (q sin phi + r cos phi) / cos theta, integrated here from the reported rates."""
    vehicle = JSBSimMultirotor(MultirotorConfig(), flat, altitude0_m=50.0)
    state = vehicle.state
    phi, theta, psi = state.roll_rad, state.pitch_rad, state.yaw_rad
    for n in range(2000):
        t_s = n * DT
        moments = (0.01 * math.sin(3.0 * t_s), 0.012 * math.cos(2.0 * t_s), 0.004 * math.sin(5.0 * t_s))
        new = vehicle.step(Actuators(vehicle.hover_thrust_n, moments))
        # trapezoid over the step from the rates of both ends
        rates = [(s.p_rad_s, s.q_rad_s, s.r_rad_s) for s in (state, new)]
        derivs = []
        for p, q, r in rates:
            derivs.append(
                (
                    p + (q * math.sin(phi) + r * math.cos(phi)) * math.tan(theta),
                    q * math.cos(phi) - r * math.sin(phi),
                    (q * math.sin(phi) + r * math.cos(phi)) / math.cos(theta),
                )
            )
        phi += DT * (derivs[0][0] + derivs[1][0]) / 2
        theta += DT * (derivs[0][1] + derivs[1][1]) / 2
        psi += DT * (derivs[0][2] + derivs[1][2]) / 2
        state = new
    assert max(abs(state.roll_rad), abs(state.pitch_rad), abs(state.yaw_rad)) > math.radians(10)
    # Explicit Euler uses the rate at the step's start, the trapezoid both ends: dt/2 * rate apart.
    for reported, integrated in ((state.roll_rad, phi), (state.pitch_rad, theta), (state.yaw_rad, psi)):
        assert reported == pytest.approx(integrated, abs=2e-3)


def test_that_the_yaw_is_reported_between_minus_pi_and_pi() -> None:
    vehicle = JSBSimMultirotor(MultirotorConfig(), flat, altitude0_m=20.0)
    state = vehicle.reset(0.0, 20.0, yaw0_rad=-0.5)
    assert state.yaw_rad == pytest.approx(-0.5, abs=1e-12)
    state = vehicle.reset(0.0, 20.0, yaw0_rad=3.0)
    assert state.yaw_rad == pytest.approx(3.0, abs=1e-12)
    yaw_rad = 3.0  # unwrapped: the integral of r (pure yaw)
    for _ in range(1500):
        rate_rad_s = state.r_rad_s
        state = vehicle.step(Actuators(vehicle.hover_thrust_n, (0.0, 0.0, 0.02)))  # r > 0: nose right
        yaw_rad += DT * rate_rad_s
        assert -math.pi < state.yaw_rad <= math.pi
        assert math.remainder(state.yaw_rad - yaw_rad, 2.0 * math.pi) == pytest.approx(0.0, abs=1e-9)
    assert yaw_rad > math.pi + 0.5  # it turned through south
    assert state.yaw_rad < 0.0


# -- thrust, tilt, rotor lag -----------------------------------------------------------------


@pytest.mark.parametrize(("roll_deg", "pitch_deg"), [(0.0, -5.0), (0.0, 8.0), (6.0, 0.0), (-4.0, 3.0)])
def test_that_tilted_hover_compensated_thrust_accelerates_at_g_tan_tilt(roll_deg: float, pitch_deg: float) -> None:
    roll_rad, pitch_rad = math.radians(roll_deg), math.radians(pitch_deg)
    vehicle = JSBSimMultirotor(NO_DRAG, flat, altitude0_m=30.0)
    thrust_n = G / (math.cos(roll_rad) * math.cos(pitch_rad))
    vehicle.reset(0.0, 30.0, roll0_rad=roll_rad, pitch0_rad=pitch_rad, thrust0_n=thrust_n)
    state = vehicle.advance(Actuators(thrust_n), 1000)
    # Thrust along body -z: north -T sin(theta), east T sin(phi) cos(theta), up T cos(phi) cos(theta).
    # To 1e-6: on the datum sphere the local level turns by 1.6e-7 rad per metre flown under a
    # vehicle that holds its attitude (here 0.4-0.7 m in the second).
    assert state.vx_m_s / state.t_s == pytest.approx(-G * math.tan(pitch_rad), rel=1e-6, abs=1e-12)
    assert state.vy_m_s / state.t_s == pytest.approx(G * math.tan(roll_rad) / math.cos(pitch_rad), rel=1e-6, abs=1e-12)
    assert abs(state.vz_up_m_s) < 1e-6
    # No moment: the attitude stays, but for the turn of the local level under it.
    assert state.pitch_rad == pytest.approx(pitch_rad + state.x_m / EARTH_RADIUS_M, abs=1e-12)
    assert state.roll_rad == pytest.approx(roll_rad - state.y_m / EARTH_RADIUS_M, abs=1e-9)
    assert state.accel_body_m_s2 == pytest.approx((0.0, 0.0, -thrust_n), abs=1e-9)


def test_that_the_rotors_lag_thrust_commands_with_their_time_constant() -> None:
    cfg = MultirotorConfig(rotor_time_constant_s=0.02)
    vehicle = JSBSimMultirotor(cfg, flat, altitude0_m=20.0)
    t0_n, t1_n = vehicle.hover_thrust_n, 1.3 * vehicle.hover_thrust_n
    states = [vehicle.step(Actuators(t1_n)) for _ in range(200)]
    fraction = [(s.thrust_n - t0_n) / (t1_n - t0_n) for s in states]
    # The command moves the lag in the same step: after one step the thrust is already (1 - a) of the way.
    assert fraction[0] == pytest.approx(1.0 - math.exp(-DT / 0.02), rel=1e-12)
    # Measured time constant: where the response crosses 1 - 1/e, interpolated between steps.
    k = next(i for i, f in enumerate(fraction) if f >= 1.0 - math.exp(-1.0))
    f0, f1 = fraction[k - 1], fraction[k]
    tau_s = states[k - 1].t_s + DT * (1.0 - math.exp(-1.0) - f0) / (f1 - f0)
    assert tau_s == pytest.approx(0.02, rel=0.01)
    print(f"rotor time constant measured from a thrust step: {tau_s * 1000:.3f} ms (config 20 ms)")
    # The vertical velocity integrates the lagged thrust, one step behind it (explicit Euler).
    vz_m_s = 0.0
    for previous, state in zip([vehicle.hover_thrust_n] + [s.thrust_n for s in states], states, strict=False):
        vz_m_s = vz_m_s * (1.0 - cfg.drag_vertical_n_per_m_s * DT / cfg.mass_kg) + DT * (previous - t0_n) / cfg.mass_kg
        assert state.vz_up_m_s == pytest.approx(vz_m_s, rel=1e-9, abs=1e-15)
    # The accelerometer reads the lagged thrust (and the drag), not the command.
    last = states[-1]
    assert last.accel_body_m_s2[2] == pytest.approx(-(last.thrust_n - cfg.drag_vertical_n_per_m_s * last.vz_up_m_s), rel=1e-9)


def test_that_commands_are_clamped_to_the_rotors_limits_and_non_finite_ones_raise() -> None:
    cfg = MultirotorConfig(rotor_time_constant_s=0.001)  # one step: a = e^-1
    vehicle = JSBSimMultirotor(cfg, flat, altitude0_m=20.0)
    assert cfg.max_thrust_n == pytest.approx(2.0 * G)
    for _ in range(60):
        state = vehicle.step(Actuators(100.0, (9.0, -9.0, 9.0)))
    assert state.thrust_n == pytest.approx(cfg.max_thrust_n, rel=1e-12)
    assert vehicle._rotors[1:] == pytest.approx((0.5, -0.5, 0.1), rel=1e-12)
    for _ in range(60):
        state = vehicle.step(Actuators(-5.0))
    assert state.thrust_n == pytest.approx(0.0, abs=1e-12)
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(ValueError, match="actuators"):
            vehicle.step(Actuators(bad))
        with pytest.raises(ValueError, match="actuators"):
            vehicle.step(Actuators(G, (0.0, bad, 0.0)))


# -- drag and wind ----------------------------------------------------------------------------


def test_that_a_pitched_vehicle_reaches_the_terminal_airspeed_of_its_drag() -> None:
    """Pitched by alpha nose down with constant thrust T, in equilibrium
    T sin(alpha) = V (c_h cos^2 + c_v sin^2) and T cos(alpha) + V sin cos (c_h - c_v) = m g,
    so V = m g tan(alpha) / c_h: 3 m/s needs 5.24 deg with the default drag."""
    cfg = MultirotorConfig()
    c_h, c_v, m = cfg.drag_horizontal_n_per_m_s, cfg.drag_vertical_n_per_m_s, cfg.mass_kg
    airspeed_m_s = 3.0
    alpha_rad = math.atan(c_h * airspeed_m_s / (m * G))
    assert math.degrees(alpha_rad) == pytest.approx(5.24, abs=0.01)
    thrust_n = m * G / math.cos(alpha_rad) - airspeed_m_s * math.sin(alpha_rad) * (c_h - c_v)
    vehicle = JSBSimMultirotor(cfg, flat, altitude0_m=200.0)
    vehicle.reset(0.0, 200.0, pitch0_rad=-alpha_rad, thrust0_n=thrust_n)
    state = vehicle.advance(Actuators(thrust_n), 60_000)  # 18 horizontal, 6 vertical time constants
    assert state.vx_m_s == pytest.approx(airspeed_m_s, rel=0.005)
    assert abs(state.vz_up_m_s) < 0.01
    assert state.pitch_rad == pytest.approx(-alpha_rad + state.x_m / EARTH_RADIUS_M, abs=1e-9)
    # Started at that speed, it stays there.
    vehicle.reset(0.0, 200.0, pitch0_rad=-alpha_rad, thrust0_n=thrust_n, velocity0_ned_m_s=(airspeed_m_s, 0.0, 0.0))
    state = vehicle.advance(Actuators(thrust_n), 2000)
    # To 1e-5, the datum sphere: the thrust tilts back by x / R (9 um/s^2 at 6 m) and the
    # ground curves away (v^2 / R = 1.4 um/s^2 up at 3 m/s).
    assert state.vx_m_s == pytest.approx(airspeed_m_s, rel=1e-5)
    assert abs(state.vz_up_m_s) < 1e-5


@pytest.mark.parametrize(("north_m_s", "east_m_s"), [(3.0, 0.0), (0.0, -2.0)])
def test_that_a_steady_wind_pushes_a_hovering_vehicle_until_it_drifts_with_the_air(north_m_s: float, east_m_s: float) -> None:
    cfg = MultirotorConfig()
    vehicle = JSBSimMultirotor(cfg, flat, altitude0_m=30.0, wind=WindConfig(north_m_s=north_m_s, east_m_s=east_m_s))
    assert vehicle.state.wind_ned_m_s == pytest.approx((north_m_s, east_m_s, 0.0), abs=1e-12)
    # Explicit Euler of m dv/dt = c_h (v_wind - v), the drag on the air-relative velocity. Plus
    # the datum sphere: as the vehicle drifts d metres, the local level turns by d / R under
    # it and tilts its (level-held) thrust back, -g d / R (30 um/s^2 after 20 m).
    k_dt_over_m = DT * cfg.drag_horizontal_n_per_m_s / cfg.mass_kg
    velocity, position = [0.0, 0.0], [0.0, 0.0]
    for t_s in (1.0, 3.0, 10.0, 20.0):
        while round(vehicle.state.t_s / DT) < round(t_s / DT):
            state = vehicle.step(hover(vehicle))
            for i, wind_m_s in enumerate((north_m_s, east_m_s)):
                step_m_s = k_dt_over_m * (wind_m_s - velocity[i]) - DT * G * position[i] / EARTH_RADIUS_M
                position[i] += DT * velocity[i]
                velocity[i] += step_m_s
        assert state.vx_m_s == pytest.approx(velocity[0], rel=1e-7, abs=1e-12)
        assert state.vy_m_s == pytest.approx(velocity[1], rel=1e-7, abs=1e-12)
        assert state.wind_ned_m_s == pytest.approx((north_m_s, east_m_s, 0.0), abs=1e-12)
    speed_m_s = math.hypot(state.vx_m_s, state.vy_m_s)
    assert speed_m_s > 0.99 * math.hypot(north_m_s, east_m_s)  # groundspeed approaches the wind's
    assert abs(state.altitude_m - 30.0) < 1e-3
    # The accelerometer reads the drag: m dv/dt along the wind.
    assert state.accel_body_m_s2[0] == pytest.approx(cfg.drag_horizontal_n_per_m_s * (north_m_s - state.vx_m_s), rel=1e-5)


def test_that_rotor_flapping_pitches_the_nose_up_in_a_headwind() -> None:
    cfg = MultirotorConfig(flapping_n_m_per_m_s=0.01)
    vehicle = JSBSimMultirotor(cfg, flat, altitude0_m=30.0, wind=WindConfig(north_m_s=-2.0, east_m_s=1.0))
    state = vehicle.step(hover(vehicle))
    # Air from ahead at 2 m/s: +0.02 N m of pitch; air from the left (v_air = -1 m/s): +0.01 N m of roll.
    assert state.q_rad_s == pytest.approx(DT * 0.02 / cfg.iyy_kg_m2, rel=1e-9)
    assert state.p_rad_s == pytest.approx(DT * 0.01 / cfg.ixx_kg_m2, rel=1e-9)


def test_that_angular_drag_damps_the_body_rates() -> None:
    cfg = MultirotorConfig(angular_drag_n_m_per_rad_s=0.002)
    vehicle = JSBSimMultirotor(cfg, flat, altitude0_m=30.0)
    vehicle.advance(Actuators(G, (0.0, 0.05, 0.0)), 100)
    q0 = vehicle.state.q_rad_s
    moment_n_m = vehicle._rotors[2]
    state = vehicle.step(Actuators(G, (0.0, 0.05, 0.0)))
    assert (state.q_rad_s - q0) / DT == pytest.approx((moment_n_m - 0.002 * q0) / cfg.iyy_kg_m2, rel=1e-6)


# -- turbulence and gusts ---------------------------------------------------------------------

DRYDEN = WindConfig(north_m_s=3.0, turbulence=Turbulence.DRYDEN, windspeed_at_20ft_m_s=5.0)
GUSTS = WindConfig(gust_amplitude_m_s=2.0, gust_duration_s=0.8, gust_interval_s=2.0)


def _fly(wind: WindConfig, seed: int, steps: int = 3000) -> list[VehicleState]:
    vehicle = JSBSimMultirotor(MultirotorConfig(), flat, altitude0_m=0.75, wind=wind, seed=seed)
    return [vehicle.step(hover(vehicle)) for _ in range(steps)]


@pytest.mark.parametrize("wind", [DRYDEN, GUSTS], ids=["dryden", "gusts"])
def test_that_turbulence_and_gusts_repeat_for_a_seed_and_differ_for_another(wind: WindConfig) -> None:
    first, again, other = _fly(wind, 7), _fly(wind, 7), _fly(wind, 8)
    assert first == again
    gusts = [s.wind_ned_m_s[0] - wind.north_m_s for s in first]
    assert statistics.pstdev(gusts) > 0.1  # there is weather
    assert max(abs(a.wind_ned_m_s[0] - b.wind_ned_m_s[0]) for a, b in zip(first, other, strict=True)) > 0.1
    assert max(abs(a.vx_m_s - b.vx_m_s) for a, b in zip(first, other, strict=True)) > 0.01  # and it moves the vehicle


def test_that_reset_repeats_the_turbulence() -> None:
    vehicle = JSBSimMultirotor(MultirotorConfig(), flat, altitude0_m=0.75, wind=DRYDEN, seed=3)
    first = [vehicle.step(hover(vehicle)) for _ in range(2000)]
    vehicle.reset(0.0, 0.75)
    assert [vehicle.step(hover(vehicle)) for _ in range(2000)] == first


def test_that_gusts_are_one_minus_cosine_pulses_of_the_configured_size() -> None:
    wind = WindConfig(gust_amplitude_m_s=2.0, gust_duration_s=1.0, gust_interval_s=4.0)
    states = _fly(wind, 11, steps=40_000)
    speeds = [math.hypot(*s.wind_ned_m_s[:2]) for s in states]
    assert all(s.wind_ned_m_s[2] == 0.0 for s in states)  # horizontal
    # 2 to 6 s apart, 1 s long: they never overlap, so each peaks between 1 and 2 m/s.
    starts = [n for n in range(1, len(speeds)) if speeds[n - 1] == 0.0 and speeds[n] > 0.0]
    assert 7 <= len(starts) <= 20  # one every 4 s on average over 40 s
    for n in starts[:-1]:
        pulse = speeds[n - 1 : n + 1000]  # the step before the start to the end of the gust
        peak_m_s = max(pulse)
        assert 1.0 <= peak_m_s <= 2.0
        assert pulse[500] == pytest.approx(peak_m_s, rel=1e-4)  # the middle (the start falls between steps)
        assert pulse[250] == pytest.approx(peak_m_s * 0.5, rel=0.01)  # (1 - cos(pi / 2)) / 2
        assert speeds[n + 1000] == 0.0  # and gone after 1 s
    directions = {
        round(math.degrees(math.atan2(states[n + 499].wind_ned_m_s[1], states[n + 499].wind_ned_m_s[0]))) for n in starts
    }
    assert len(directions) == len(starts)  # each from its own direction


# -- ground contact ---------------------------------------------------------------------------


def test_that_a_landed_vehicle_rests_on_its_skids_and_friction_holds_it_in_a_wind() -> None:
    cfg = MultirotorConfig()
    ground_m = 4.2

    def raised(x_m: float) -> float:
        return ground_m

    vehicle = JSBSimMultirotor(cfg, raised, x0_m=2.0, landed=True, wind=WindConfig(north_m_s=4.0, east_m_s=-2.0))
    assert vehicle.rest_agl_m == pytest.approx(vehicle.skid_depth_m - G / (4 * 1000.0), rel=1e-12)
    first = vehicle.state
    assert first.t_s == 0.0 and first.ground_contact and first.thrust_n == 0.0
    assert first.agl_m == pytest.approx(vehicle.rest_agl_m, abs=1e-8)
    assert first.accel_body_m_s2[2] == pytest.approx(-G, rel=1e-5)  # the ground carries the weight
    states = [vehicle.step(Actuators(0.0)) for _ in range(5000)]  # 5 s in a 4.5 m/s wind (1.3 N of drag)
    assert all(s.ground_contact for s in states)
    # The drag leans it on its springs by a few hundredths of a degree; it does not slide.
    assert max(math.dist((s.x_m, s.y_m), (first.x_m, first.y_m)) for s in states) < 1e-4
    assert max(math.hypot(s.vx_m_s, s.vy_m_s) for s in states[1000:]) < 1e-6
    assert max(abs(s.agl_m - vehicle.rest_agl_m) for s in states) < 1e-5
    assert max(abs(s.pitch_rad) + abs(s.roll_rad) for s in states) < math.radians(0.2)
    # Without wind it does not move at all.
    still = JSBSimMultirotor(cfg, raised, x0_m=2.0, landed=True)
    calm = [still.step(Actuators(0.0)) for _ in range(2000)]
    assert max(abs(s.x_m - 2.0) + abs(s.y_m) for s in calm) < 1e-9
    assert max(abs(s.agl_m - still.rest_agl_m) for s in calm) < 1e-6


def test_that_a_landed_vehicle_can_tip_over_a_skid_but_the_largest_moment_alone_cannot_lift_it() -> None:
    """Rotating about the right skids needs m g x 0.15 m = 1.5 N m less what the thrust carries."""
    vehicle = JSBSimMultirotor(MultirotorConfig(), flat, landed=True)
    leaning = vehicle.advance(Actuators(2.0, (0.5, 0.0, 0.0)), 1000)  # 0.5 N m < (9.81 - 2) x 0.15
    assert leaning.ground_contact and 0.0 < math.degrees(leaning.roll_rad) < 1.0  # it leans on its springs
    vehicle.reset_landed()
    states = [vehicle.step(Actuators(9.0, (0.3, 0.0, 0.0))) for _ in range(500)]  # 0.3 N m > 0.81 x 0.15
    tipped = next(s for s in states if math.degrees(s.roll_rad) > 30.0)
    assert tipped.ground_contact  # still on its right skids, rolling over them
    assert abs(tipped.y_m) < 0.1


def test_that_a_vehicle_landing_tilted_settles_level_on_its_skids() -> None:
    vehicle = JSBSimMultirotor(MultirotorConfig(), flat, altitude0_m=1.0)
    vehicle.reset(0.0, 0.3, roll0_rad=math.radians(15.0), pitch0_rad=math.radians(-10.0), thrust0_n=0.0)
    states = [vehicle.step(Actuators(0.0)) for _ in range(3000)]
    touched = [s.ground_contact for s in states].index(True)
    assert not any(s.ground_contact for s in states[:touched])
    first = states[touched]
    assert first.agl_m > vehicle.skid_depth_m  # a tilted vehicle touches with one skid, its CG higher
    assert abs(first.roll_rad) > math.radians(10)
    end = states[-1]
    assert end.ground_contact
    assert abs(end.roll_rad) < 1e-4 and abs(end.pitch_rad) < 1e-4
    assert end.agl_m == pytest.approx(vehicle.rest_agl_m, abs=1e-5)
    assert math.hypot(end.vx_m_s, end.vy_m_s, end.vz_up_m_s) < 1e-5
    assert math.dist((end.x_m, end.y_m), (0.0, 0.0)) < 0.05  # it did not skate away


def test_that_ground_contact_starts_when_the_lowest_skid_reaches_the_terrain() -> None:
    vehicle = JSBSimMultirotor(MultirotorConfig(), flat, altitude0_m=1.0)
    depth_m = vehicle.skid_depth_m
    for above_m, contact in ((1e-4, False), (-1e-4, True)):
        assert vehicle.reset(0.0, depth_m + above_m, thrust0_n=0.0).ground_contact is contact
    # Pitched 10 deg, the lowest skid is 0.15 sin(10) + 0.05 cos(10) below the CG.
    pitch_rad = math.radians(10.0)
    lowest_m = 0.15 * math.sin(pitch_rad) + depth_m * math.cos(pitch_rad)
    for above_m, contact in ((1e-4, False), (-1e-4, True)):
        state = vehicle.reset(0.0, lowest_m + above_m, pitch0_rad=pitch_rad, thrust0_n=0.0)
        assert state.ground_contact is contact


def test_that_terrain_and_agl_follow_the_terrain_under_the_vehicle() -> None:
    def slope(x_m: float) -> float:
        return 0.2 * x_m

    vehicle = JSBSimMultirotor(MultirotorConfig(), slope, x0_m=5.0, altitude0_m=5.0)
    vehicle.reset(5.0, 5.0, velocity0_ned_m_s=(2.0, 1.0, 0.0))
    states = [vehicle.step(hover(vehicle)) for _ in range(2000)]
    for state in states:
        assert state.terrain_m == slope(state.x_m)
        assert state.agl_m == state.altitude_m - state.terrain_m
    assert states[-1].x_m > 7.0 and states[-1].y_m > 1.0  # north and east, arc lengths along the datum
    assert states[-1].agl_m < states[0].agl_m - 0.5


# -- determinism, configuration, speed --------------------------------------------------------


def test_that_reset_reproduces_a_run_exactly() -> None:
    vehicle = JSBSimMultirotor(MultirotorConfig(), lambda x: 0.1 * x, altitude0_m=2.0, wind=GUSTS, seed=5)

    def run() -> list[VehicleState]:
        return [
            vehicle.step(Actuators(G + 0.3 * math.sin(0.01 * n), (0.001 * math.sin(0.02 * n), 0.0, 0.0))) for n in range(1500)
        ]

    first = run()
    vehicle.reset(altitude0_m=2.0)
    assert run() == first


def test_that_states_are_frozen_vehicle_states() -> None:
    state = JSBSimMultirotor(MultirotorConfig(), flat).state
    assert type(state) is VehicleState
    with pytest.raises(dataclasses.FrozenInstanceError):
        state.x_m = 1.0  # type: ignore[misc]
    assert dataclasses.replace(state, x_m=1.0).x_m == 1.0


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("mass_kg", 0.0),
        ("mass_kg", math.nan),
        ("ixx_kg_m2", -0.01),
        ("izz_kg_m2", 0.05),  # > ixx + iyy: no rigid body has it
        ("hover_thrust", 0.0),
        ("hover_thrust", 1.5),
        ("rotor_time_constant_s", 0.0),
        ("rotor_time_constant_s", 0.0005),  # shorter than a step
        ("max_roll_moment_n_m", 0.0),
        ("max_yaw_moment_n_m", -1.0),
        ("drag_horizontal_n_per_m_s", -0.3),
        ("drag_vertical_n_per_m_s", math.inf),
        ("angular_drag_n_m_per_rad_s", -1.0),
        ("flapping_n_m_per_m_s", -0.01),
        ("gravity_m_s2", 0.0),
        ("dt_s", 0.0),
        ("dt_s", 0.1),
        ("dt_s", "0.001"),
    ],
)
def test_that_bad_multirotor_config_values_raise_errors_naming_the_key(key: str, value: object) -> None:
    with pytest.raises(ConfigError, match=f"^{key}: "):
        MultirotorConfig(**{key: value})  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("north_m_s", math.nan),
        ("turbulence", "karman"),
        ("windspeed_at_20ft_m_s", -1.0),
        ("severity", 0),
        ("severity", 8),
        ("severity", 2.5),
        ("gust_amplitude_m_s", -1.0),
        ("gust_duration_s", 0.0),
        ("gust_interval_s", 0.0),
    ],
)
def test_that_bad_wind_config_values_raise_errors_naming_the_key(key: str, value: object) -> None:
    with pytest.raises(ConfigError, match=f"^{key}: "):
        build(WindConfig, {key: value})


def test_that_configs_load_from_mappings_and_name_unknown_keys() -> None:
    wind = build(WindConfig, {"north_m_s": 1.0, "turbulence": "dryden", "windspeed_at_20ft_m_s": 4.0})
    assert wind.turbulence is Turbulence.DRYDEN
    assert build(MultirotorConfig, {"mass_kg": 1.2}).max_thrust_n == pytest.approx(1.2 * G / 0.5)
    with pytest.raises(ConfigError, match=r"^gust_period_s: unknown key"):
        build(WindConfig, {"gust_period_s": 2.0})


def test_that_a_gravity_other_than_the_models_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match=r"^gravity_m_s2: "):
        JSBSimMultirotor(MultirotorConfig(gravity_m_s2=9.80665), flat)


def test_that_bad_starts_raise() -> None:
    with pytest.raises(ValueError, match="altitude0_m"):
        JSBSimMultirotor(MultirotorConfig(), lambda x: 2.0, altitude0_m=1.0)
    with pytest.raises(ValueError, match="seed"):
        JSBSimMultirotor(MultirotorConfig(), flat, seed=-1)
    vehicle = JSBSimMultirotor(MultirotorConfig(), flat)
    with pytest.raises(ValueError, match="thrust0_n"):
        vehicle.reset(thrust0_n=100.0)
    with pytest.raises(ValueError, match="pitch0_rad"):
        vehicle.reset(pitch0_rad=2.0)


def test_stepping_speed_is_reported() -> None:
    """Steps per second of CPU time (no assertion: a shared machine's speed varies), a
    closed attitude loop as a controller would run it."""
    vehicle = JSBSimMultirotor(MultirotorConfig(), flat, altitude0_m=5.0)
    state, steps = vehicle.state, 20_000
    start_s = time.process_time()
    for _ in range(steps):
        state = vehicle.step(
            Actuators(
                G / (math.cos(state.roll_rad) * math.cos(state.pitch_rad)),
                (-state.roll_rad - 0.1 * state.p_rad_s, -state.pitch_rad - 0.1 * state.q_rad_s, -0.1 * state.r_rad_s),
            )
        )
    rate = steps / (time.process_time() - start_s)
    print(f"JSBSimMultirotor: {rate:,.0f} closed-loop steps per CPU second")
    assert state.t_s == pytest.approx(20.0)


# -- the gusty_hills weather, flown by a simple attitude hold ----------------------------------

# Proposed for gusty_hills: the vehicle's rotor blowback (the horizontal rotor drag acting 5 cm
# above the CG: 0.3 N/(m/s) x 0.05 m), Dryden turbulence for a 5 m/s wind at 20 ft, and a
# 1-cosine gust from ahead (+-30 deg) of 1.5-3 m/s lasting 1 s every 3 s on average.
GUSTY_HILLS_VEHICLE = MultirotorConfig(flapping_n_m_per_m_s=0.015)
GUSTY_HILLS_WIND = WindConfig(
    turbulence=Turbulence.DRYDEN,
    windspeed_at_20ft_m_s=5.0,
    gust_amplitude_m_s=3.0,
    gust_duration_s=1.0,
    gust_interval_s=3.0,
    gust_azimuth_deg=180.0,
    gust_spread_deg=30.0,
)


def _fly_level_with_attitude_hold(seed: int, duration_s: float) -> list[VehicleState]:
    """Level flight at 0.75 m and 3 m/s airspeed: the attitude held at the cruise pitch by a PD
    with PX4-like gains for this vehicle (MC_PITCH_P 6.5 x MC_PITCHRATE_P 0.15 x 0.5 N m: K =
    0.49 N m/rad, D = 0.075 N m s/rad; omega 7 rad/s, zeta 0.54) plus the trim of the steady
    blowback, and the height by thrust = m (g + 4 (h0 - h) - 3 vz) / cos(tilt)."""
    cfg, height_m, cruise_m_s = GUSTY_HILLS_VEHICLE, 0.75, 3.0
    pitch0_rad = -math.atan(cfg.drag_horizontal_n_per_m_s * cruise_m_s / (cfg.mass_kg * G))
    trim_n_m = -cfg.flapping_n_m_per_m_s * cruise_m_s * math.cos(pitch0_rad)
    k_n_m, d_n_m_s = 0.49, 0.075
    vehicle = JSBSimMultirotor(cfg, flat, wind=GUSTY_HILLS_WIND, seed=seed, altitude0_m=height_m)
    state = vehicle.reset(0.0, height_m, velocity0_ned_m_s=(cruise_m_s, 0.0, 0.0), pitch0_rad=pitch0_rad)
    states = []
    for _ in range(round(duration_s / DT)):
        tilt = math.cos(state.roll_rad) * math.cos(state.pitch_rad)
        thrust_n = cfg.mass_kg * (G + 4.0 * (height_m - state.altitude_m) - 3.0 * state.vz_up_m_s) / tilt
        moments = (
            -k_n_m * state.roll_rad - d_n_m_s * state.p_rad_s,
            trim_n_m - k_n_m * (state.pitch_rad - pitch0_rad) - d_n_m_s * state.q_rad_s,
            -0.1 * state.yaw_rad - 0.02 * state.r_rad_s,
        )
        state = vehicle.step(Actuators(thrust_n, moments))
        states.append(state)
    return states


def test_that_gusty_hills_weather_pitches_an_attitude_held_vehicle_by_degrees_without_downing_it() -> None:
    states = _fly_level_with_attitude_hold(seed=0, duration_s=30.0)
    settled = states[2000:]  # after 2 s
    pitch_rate_std_deg_s = math.degrees(statistics.pstdev(s.q_rad_s for s in settled))
    mean_pitch_rad = statistics.fmean(s.pitch_rad for s in settled)
    excursion_deg = math.degrees(max(abs(s.pitch_rad - mean_pitch_rad) for s in settled))
    lowest_agl_m = min(s.agl_m for s in states)
    gust_std_m_s = statistics.pstdev(s.wind_ned_m_s[0] for s in settled)
    print(
        f"gusty_hills weather, attitude-hold PD, seed 0, 30 s: pitch-rate std {pitch_rate_std_deg_s:.2f} deg/s, "
        f"pitch excursion {excursion_deg:.2f} deg, lowest {lowest_agl_m:.3f} m, north wind std {gust_std_m_s:.2f} m/s"
    )
    assert pitch_rate_std_deg_s >= 5.0
    assert excursion_deg >= 3.0
    assert not any(s.ground_contact for s in states)
    assert lowest_agl_m > 0.7  # the wind alone does not bring a level 0.75 m flight down
