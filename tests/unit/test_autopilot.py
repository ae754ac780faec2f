"""The simulated autopilot's vertical loops, on the paper's vertical ODE."""

from __future__ import annotations

import pytest

from avdm_common.errors import ConfigError
from sim_bridge.autopilot import AutopilotConfig, AutopilotMode, InnerController

M, G, K = 1.0, 9.81, 0.1


def fly(ap: InnerController, seconds: float, z: float = 1.0, vz: float = 0.0, dt: float = 0.001) -> tuple[float, float]:
    for _ in range(round(seconds / dt)):
        lift = ap.lift_n(z, vz, dt)
        vz += (lift - K * vz - M * G) / M * dt  # m dvz/dt = T - k vz - m g
        z += vz * dt
    return z, vz


def test_that_a_climb_rate_setpoint_is_tracked() -> None:
    ap = InnerController(AutopilotConfig(), M, G)
    ap.set_climb_rate(0.7)
    z, vz = fly(ap, 1.0)
    assert vz == pytest.approx(0.7, rel=0.02)  # the proportional loop gets there fast
    z, vz = fly(ap, 20.0, z, vz)
    assert vz == pytest.approx(0.7, rel=1e-3)  # the integral removes the drag's offset
    ap.set_climb_rate(-0.4)
    _, vz = fly(ap, 20.0, z, vz)
    assert vz == pytest.approx(-0.4, rel=1e-3)


def test_that_setpoints_beyond_the_limits_are_clamped() -> None:
    ap = InnerController(AutopilotConfig(max_climb_m_s=1.0, max_descent_m_s=0.5), M, G)
    ap.set_climb_rate(9.0)
    assert ap.climb_rate_setpoint_m_s == 1.0
    ap.set_climb_rate(-9.0)
    assert ap.climb_rate_setpoint_m_s == -0.5


def test_that_hover_thrust_holds_the_weight_and_full_thrust_is_weight_over_hover() -> None:
    ap = InnerController(AutopilotConfig(hover_thrust=0.4), M, G)
    ap.set_thrust(0.4)
    assert ap.lift_n(1.0, 0.0, 0.001) == pytest.approx(M * G)
    ap.set_thrust(1.0)
    assert ap.lift_n(1.0, 0.0, 0.001) == pytest.approx(M * G / 0.4)
    ap.set_thrust(2.0)
    assert ap.thrust_setpoint == 1.0


def test_that_hold_returns_to_the_altitude_where_it_was_entered() -> None:
    ap = InnerController(AutopilotConfig(), M, G)
    ap.hold(1.0)
    z, vz = fly(ap, 8.0, z=1.0, vz=0.8)  # entered while climbing
    assert ap.mode is AutopilotMode.HOLD
    assert z == pytest.approx(1.0, abs=0.01) and abs(vz) < 0.01


def test_that_non_finite_setpoints_are_refused() -> None:
    ap = InnerController(AutopilotConfig(), M, G)
    with pytest.raises(ValueError):
        ap.set_climb_rate(float("nan"))
    with pytest.raises(ValueError):
        ap.set_thrust(float("inf"))


def test_that_bad_autopilot_values_name_the_key() -> None:
    with pytest.raises(ConfigError, match="hover_thrust"):
        AutopilotConfig(hover_thrust=0.0)
