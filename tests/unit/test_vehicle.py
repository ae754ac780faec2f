"""The JSBSim hover vehicle against the paper's vertical ODE, with the real JSBSim (no mocks).

m dvz/dt = T - k vz - m g   =>   vz(t) = v_inf (1 - e^(-t/tau)) + vz0 e^(-t/tau),
                                  v_inf = (T - m g) / k,  tau = m / k.
"""

from __future__ import annotations

import math

import pytest

from avdm_common.errors import ConfigError
from sim_bridge.jsbsim_vehicle import JSBSimVehicle, VehicleConfig, VehicleState

G = 9.81
DT = 0.001


def flat(x_m: float) -> float:
    return 0.0


def analytic(t_s: float, lift_n: float, cfg: VehicleConfig, vz0: float, z0: float) -> tuple[float, float]:
    """(vz, altitude) of the continuous ODE from (vz0, z0) at t = 0."""
    tau_s = cfg.mass_kg / cfg.drag_k_n_per_m_s
    v_inf = (lift_n - cfg.mass_kg * cfg.gravity_m_s2) / cfg.drag_k_n_per_m_s
    decay = math.exp(-t_s / tau_s)
    vz = v_inf * (1.0 - decay) + vz0 * decay
    z = z0 + v_inf * t_s + (vz0 - v_inf) * tau_s * (1.0 - decay)
    return vz, z


@pytest.mark.parametrize(
    ("mass_kg", "drag_k", "lift_minus_weight_n", "vz0_m_s"),
    [
        (1.0, 0.1, 0.01, 0.0),  # paper values, slow climb
        (1.0, 0.1, -0.01, 0.0),  # slow descent
        (0.5, 0.3, 0.02, -0.05),  # other mass and k, starting in a descent
        (2.0, 0.05, -0.004, 0.08),
    ],
)
def test_that_vertical_motion_matches_the_analytic_solution(
    mass_kg: float, drag_k: float, lift_minus_weight_n: float, vz0_m_s: float
) -> None:
    # Explicit Euler at 1 ms stays within 1e-4 m of the continuous solution while |vz|
    # stays below ~0.1 m/s (its altitude error is about dt/2 * |vz - vz0|; measured: at
    # most 1.3e-5 m/s and 2.4e-5 m here). Larger speeds are checked against the
    # discretised ODE below.
    cfg = VehicleConfig(mass_kg=mass_kg, drag_k_n_per_m_s=drag_k, forward_speed_m_s=0.0)
    vehicle = JSBSimVehicle(cfg, flat, altitude0_m=10.0, vx0_m_s=0.0, vz0_m_s=vz0_m_s)
    z0 = vehicle.state.altitude_m
    lift_n = mass_kg * G + lift_minus_weight_n
    for t_s in (0.5, 1.0, 2.0, 5.0, 10.0, 15.0, 20.0):
        state = vehicle.advance(lift_n, round(t_s / DT) - round(vehicle.state.t_s / DT))
        vz, z = analytic(state.t_s, lift_n, cfg, vz0_m_s, z0)
        assert state.t_s == pytest.approx(t_s, abs=1e-12)
        assert state.vz_up_m_s == pytest.approx(vz, abs=5e-5), t_s
        assert state.altitude_m == pytest.approx(z, abs=1e-4), t_s
    assert abs(state.altitude_m - z0) > 0.5  # it really moved


@pytest.mark.parametrize(("lift_n", "vz0_m_s"), [(2.0 * G, 0.0), (0.3 * G, 0.0), (G, 4.0), (0.0, -2.0)])
def test_that_jsbsim_integrates_the_ode_exactly_as_explicit_euler(lift_n: float, vz0_m_s: float) -> None:
    cfg = VehicleConfig(forward_speed_m_s=0.0)
    vehicle = JSBSimVehicle(cfg, flat, altitude0_m=1500.0, vx0_m_s=0.0, vz0_m_s=vz0_m_s)
    m, k = cfg.mass_kg, cfg.drag_k_n_per_m_s
    vz, z = vz0_m_s, vehicle.state.altitude_m
    for n in range(1, 10001):
        state = vehicle.step(lift_n)
        z += DT * vz
        vz += DT * (lift_n - k * vz - m * G) / m
        if n % 1000 == 0:
            assert state.vz_up_m_s == pytest.approx(vz, abs=1e-6), n
            assert state.altitude_m == pytest.approx(z, abs=1e-5), n
    assert abs(state.vz_up_m_s - vz0_m_s) > 1.0


def test_that_hover_lift_holds_height_within_a_micrometre_for_10_s() -> None:
    vehicle = JSBSimVehicle(VehicleConfig(forward_speed_m_s=0.0), flat, altitude0_m=1.0, vx0_m_s=0.0)
    z0 = vehicle.state.altitude_m
    assert vehicle.hover_lift_n == pytest.approx(1.0 * G, rel=1e-15)
    for _ in range(10):
        state = vehicle.advance(vehicle.hover_lift_n, 1000)
        assert abs(state.altitude_m - z0) < 1e-6
        assert abs(state.vz_up_m_s) < 1e-7
    assert state.t_s == pytest.approx(10.0)


def test_that_a_lift_change_acts_within_the_same_step() -> None:
    cfg = VehicleConfig(forward_speed_m_s=0.0)
    vehicle = JSBSimVehicle(cfg, flat, altitude0_m=2.0, vx0_m_s=0.0)
    vehicle.advance(vehicle.hover_lift_n, 10)
    first = vehicle.step(vehicle.hover_lift_n + 0.5)
    assert first.vz_up_m_s == pytest.approx(DT * 0.5 / cfg.mass_kg, rel=1e-9)
    second = vehicle.step(vehicle.hover_lift_n)  # back to hover: only drag acts on vz
    k_dt_over_m = cfg.drag_k_n_per_m_s * DT / cfg.mass_kg
    assert second.vz_up_m_s == pytest.approx(first.vz_up_m_s * (1.0 - k_dt_over_m), rel=1e-9)


def test_that_negative_lift_is_clamped_to_zero_and_non_finite_lift_raises() -> None:
    a = JSBSimVehicle(VehicleConfig(), flat, altitude0_m=2.0)
    b = JSBSimVehicle(VehicleConfig(), flat, altitude0_m=2.0)
    assert a.advance(-5.0, 100) == b.advance(0.0, 100)
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(ValueError, match="lift_n"):
            a.step(bad)


def test_that_the_speed_hold_brings_vx_to_the_setpoint_and_x_grows_at_that_speed() -> None:
    cfg = VehicleConfig()
    vehicle = JSBSimVehicle(cfg, flat, altitude0_m=1.0, vx0_m_s=0.0)
    decay = 1.0 - DT / cfg.speed_hold_time_constant_s  # Euler first-order lag
    for n in (1, 300, 1000):
        state = vehicle.advance(vehicle.hover_lift_n, n - round(vehicle.state.t_s / DT))
        assert state.vx_m_s == pytest.approx(cfg.forward_speed_m_s * (1.0 - decay**n), rel=1e-9)
    vehicle.advance(vehicle.hover_lift_n, 4000)  # t = 5 s, 17 time constants
    start = vehicle.state
    end = vehicle.advance(vehicle.hover_lift_n, 2000)
    for state in (start, end):
        assert state.vx_m_s == pytest.approx(cfg.forward_speed_m_s, abs=1e-6)
    # x is the arc along the datum: 1.6e-7 per metre of height short of vx * t.
    assert end.x_m - start.x_m == pytest.approx(cfg.forward_speed_m_s * 2.0, rel=1e-6)
    assert end.x_m > 14.0


def test_that_a_landed_vehicle_rests_on_its_compressed_skids_from_its_first_state() -> None:
    """Placed landed, the four 1000 N/m springs already carry the weight: on the ground from
    the first state (no physics step yet) and, without lift, it neither drops nor bounces."""
    cfg = VehicleConfig(forward_speed_m_s=0.0)
    ground_m = 12.3

    def raised(x_m: float) -> float:
        return ground_m

    vehicle = JSBSimVehicle(cfg, raised, x0_m=2.0, landed=True)
    assert vehicle.rest_agl_m == pytest.approx(vehicle.skid_depth_m - cfg.mass_kg * G / (4 * 1000.0), rel=1e-12)
    first = vehicle.state
    assert first.t_s == 0.0 and first.ground_contact
    assert first.agl_m == pytest.approx(vehicle.rest_agl_m, abs=1e-8)
    assert first.vz_up_m_s == 0.0 and first.vx_m_s == 0.0
    states = [vehicle.step(0.0) for _ in range(1000)]  # 1 s
    assert all(s.ground_contact for s in states)
    assert max(abs(s.agl_m - vehicle.rest_agl_m) for s in states) < 1e-6
    assert max(abs(s.vz_up_m_s) for s in states) < 1e-5
    assert states[-1].x_m == pytest.approx(first.x_m, abs=1e-9)  # no forward speed set: it stays put
    # reset_landed places it the same way again, after a flight.
    vehicle.reset(0.0, ground_m + 1.0)
    assert not vehicle.state.ground_contact
    again = vehicle.reset_landed(2.0)
    assert again.ground_contact and again.agl_m == pytest.approx(vehicle.rest_agl_m, abs=1e-8)


def test_that_ground_contact_starts_at_touchdown_not_before() -> None:
    """At zero spring compression JSBSim's own WOW is off: a vehicle just above its skid
    height is in the air, one at rest compression is on the ground."""
    vehicle = JSBSimVehicle(VehicleConfig(), flat, altitude0_m=1.0)
    for above_m in (0.001, 1e-5):
        state = vehicle.reset(0.0, flat(0.0) + vehicle.skid_depth_m + above_m, 0.0, 0.0)
        assert not state.ground_contact, above_m
    assert vehicle.reset(0.0, flat(0.0) + vehicle.skid_depth_m - 1e-5, 0.0, 0.0).ground_contact


class _Lift:
    """Motors that give a constant lift."""

    def __init__(self, lift_n: float) -> None:
        self.lift = lift_n

    def lift_n(self, state: VehicleState, dt_s: float) -> float:
        return self.lift


def test_that_a_world_started_on_the_ground_is_on_the_ground_from_its_first_state() -> None:
    """avdm-sim serve --ground-start: SimWorld(on_ground=True), motors off (zero lift)."""
    from sim_bridge.scenario import load_scenario
    from sim_bridge.world import SimWorld
    from tests.conftest import CONFIGS

    world = SimWorld(load_scenario(CONFIGS / "scenarios" / "flat.yaml"), on_ground=True)
    rest_agl_m = world.vehicle.rest_agl_m
    assert world.state.t_s == 0.0 and world.state.ground_contact
    assert world.state.agl_m == pytest.approx(rest_agl_m, abs=1e-8)
    states = [world.step(_Lift(0.0))[0] for _ in range(round(1.0 * world.scenario.config.camera.frame_rate_hz))]
    assert states[-1].t_s == pytest.approx(1.0, abs=0.05)
    assert all(s.ground_contact for s in states)
    assert max(abs(s.agl_m - rest_agl_m) for s in states) < 1e-6
    assert max(abs(s.vz_up_m_s) for s in states) < 1e-5
    assert max(abs(s.x_m - world.scenario.start_x_m) for s in states) < 1e-9  # disarmed, it does not slide
    assert max(abs(s.vx_m_s) for s in states) < 1e-9


def test_that_a_world_taking_off_from_the_ground_cruises_once_airborne() -> None:
    from sim_bridge.scenario import load_scenario
    from sim_bridge.world import SimWorld
    from tests.conftest import CONFIGS

    scenario = load_scenario(CONFIGS / "scenarios" / "flat.yaml")
    world = SimWorld(scenario, on_ground=True)
    motors = _Lift(1.2 * world.vehicle.hover_lift_n)
    states = [world.step(motors)[0] for _ in range(round(2.0 * scenario.config.camera.frame_rate_hz))]
    lifted = next(i for i, s in enumerate(states) if not s.ground_contact)
    assert all(abs(s.vx_m_s) < 1e-9 for s in states[:lifted])  # on the skids until it lifts off
    assert states[-1].vx_m_s == pytest.approx(scenario.config.vehicle.forward_speed_m_s, rel=0.01)


def test_that_without_lift_it_falls_lands_on_its_skids_and_reports_ground_contact() -> None:
    cfg = VehicleConfig()
    vehicle = JSBSimVehicle(cfg, flat, altitude0_m=1.0)
    assert not vehicle.state.ground_contact
    states = [vehicle.step(0.0) for _ in range(3000)]
    touched = [s.ground_contact for s in states]
    first = touched.index(True)
    assert 0.3 < states[first].t_s < 0.6  # about sqrt(2 * 0.95 m / g) = 0.44 s
    assert not any(touched[:first])
    assert all(touched[first:])  # the contacts hold it: no bounce off the ground
    assert min(s.agl_m for s in states) > 0.0  # the CG never reaches the terrain
    # At rest the four 1000 N/m springs carry the weight.
    rest_agl_m = vehicle.skid_depth_m - cfg.mass_kg * G / (4 * 1000.0)
    assert states[-1].agl_m == pytest.approx(rest_agl_m, abs=1e-4)
    assert abs(states[-1].vz_up_m_s) < 1e-4


def test_that_terrain_and_agl_follow_a_sloping_terrain() -> None:
    def slope(x_m: float) -> float:
        return 0.2 * x_m + 0.1 * math.sin(x_m)

    vehicle = JSBSimVehicle(VehicleConfig(), slope, x0_m=5.0, altitude0_m=5.0)
    assert vehicle.state.x_m == pytest.approx(5.0, abs=1e-9)
    flying = [vehicle.step(vehicle.hover_lift_n) for _ in range(2000)]
    for state in flying:
        assert state.terrain_m == slope(state.x_m)
        assert state.agl_m == state.altitude_m - state.terrain_m
        assert not state.ground_contact
    assert flying[-1].terrain_m - flying[0].terrain_m > 1.0
    # Cut the lift: it lands on the slope, and JSBSim's contacts carry it up the hill at
    # the terrain height we write under it (the skids hold the CG above the terrain).
    landed = [vehicle.step(0.0) for _ in range(3000)][1500:]
    assert all(s.ground_contact for s in landed)
    assert all(0.0 < s.agl_m <= vehicle.skid_depth_m for s in landed)
    assert landed[-1].altitude_m - landed[0].altitude_m > 0.5


def test_that_gravity_applied_is_the_papers_9_81() -> None:
    vehicle = JSBSimVehicle(VehicleConfig(drag_k_n_per_m_s=0.0, forward_speed_m_s=0.0), flat, altitude0_m=3.0, vx0_m_s=0.0)
    z0 = vehicle.state.altitude_m
    for n in (250, 500, 700):
        state = vehicle.advance(0.0, n - round(vehicle.state.t_s / DT))
        assert -state.vz_up_m_s / state.t_s == pytest.approx(G, rel=1e-6)
        # Euler: z_n = z0 - g dt^2 n (n - 1) / 2
        assert (z0 - state.altitude_m) / (DT * DT * n * (n - 1) / 2) == pytest.approx(G, rel=1e-6)


def test_that_reset_reproduces_a_run_exactly() -> None:
    vehicle = JSBSimVehicle(VehicleConfig(), lambda x: 0.1 * x, altitude0_m=2.0)

    def run() -> list:
        return [vehicle.step(vehicle.hover_lift_n + 0.3 * math.sin(0.01 * n)) for n in range(1500)]

    first = run()
    vehicle.reset(altitude0_m=2.0)
    assert run() == first


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("mass_kg", 0.0),
        ("mass_kg", -1.0),
        ("mass_kg", math.nan),
        ("drag_k_n_per_m_s", -0.1),
        ("gravity_m_s2", 0.0),
        ("forward_speed_m_s", -3.0),
        ("speed_hold_time_constant_s", 0.0),
        ("dt_s", 0.0),
        ("dt_s", 0.1),
        ("dt_s", math.inf),
        ("dt_s", "0.001"),
    ],
)
def test_that_bad_config_values_raise_errors_naming_the_key(key: str, value: object) -> None:
    with pytest.raises(ConfigError, match=f"^{key}: "):
        VehicleConfig(**{key: value})


def test_that_a_gravity_other_than_the_models_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match=r"^gravity_m_s2: "):
        JSBSimVehicle(VehicleConfig(gravity_m_s2=9.80665), flat)


def test_that_starting_below_the_terrain_raises() -> None:
    with pytest.raises(ValueError, match="altitude0_m"):
        JSBSimVehicle(VehicleConfig(), lambda x: 2.0, altitude0_m=1.0)
