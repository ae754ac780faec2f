"""The autopilot's state estimate: the truth plus seeded Gauss-Markov errors."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from avdm_common.errors import ConfigError
from sim_bridge.estimator import Estimator, EstimatorConfig
from sim_bridge.flight_control import FlightController
from sim_bridge.mavlink_vehicle import EndpointConfig, VehicleEndpoint
from sim_bridge.rigid_body import VehicleState

BARO = EstimatorConfig(altitude_drift_m=0.3, altitude_drift_tau_s=20.0, altitude_noise_m=0.03, altitude_noise_tau_s=0.5,
                       velocity_noise_m_s=0.05, velocity_noise_tau_s=1.0)  # fmt: skip


def state(t_s: float, alt: float = 5.0) -> VehicleState:
    return VehicleState(
        t_s=t_s, x_m=1.0, altitude_m=alt, vz_up_m_s=0.2, vx_m_s=3.0, terrain_m=0.0, agl_m=alt, ground_contact=False
    )


def test_that_no_errors_is_the_truth_itself() -> None:
    est = Estimator(EstimatorConfig(), seed=1)
    s = state(0.0)
    assert est.update(s) is s and est.observe(s) is s


def test_that_each_error_has_its_rms_and_correlation_time() -> None:
    quick = dataclasses.replace(BARO, altitude_drift_tau_s=2.0)  # 100 correlation times in 200 s
    est = Estimator(quick, seed=7)
    dt, n = 0.004, 50_000
    errs = np.empty((n, 5))
    for i in range(n):
        est.update(state(i * dt))
        errs[i] = est.errors
    rms = errs.std(axis=0)
    assert rms[0] == pytest.approx(0.3, rel=0.2) and rms[1] == pytest.approx(0.03, rel=0.1)
    assert rms[2:] == pytest.approx([0.05] * 3, rel=0.15)
    # the correlation time from one step's correlation, e^(-dt / tau); its relative standard
    # error over T seconds is about sqrt(2 tau / T): 0.07-0.1 for these, 0.14 for the drift
    for i, tau, rel in ((0, 2.0, 0.3), (1, 0.5, 0.15), (2, 1.0, 0.2), (4, 1.0, 0.2)):
        rho = float(np.corrcoef(errs[:-1, i], errs[1:, i])[0, 1])
        assert -dt / math.log(rho) == pytest.approx(tau, rel=rel), i
    fast = errs[:, 1]
    assert abs(float(np.corrcoef(fast[:-2000], fast[2000:])[0, 1])) < 0.1  # 16 correlation times later: independent
    # a step's change is the process's own, sigma sqrt(1 - e^(-2 dt / tau)): centimetres per second
    # wander by millimetres at the control rate, no white noise on each read
    step = np.diff(errs[:, 2]).std()
    assert step == pytest.approx(0.05 * math.sqrt(1.0 - math.exp(-2 * dt / 1.0)), rel=0.05)


def test_that_the_estimate_carries_the_errors_and_the_seed_decides_them() -> None:
    a, b, c = Estimator(BARO, 3), Estimator(BARO, 3), Estimator(BARO, 4)
    for t in np.arange(0.0, 2.0, 0.004):
        sa, sb, sc = a.update(state(t)), b.update(state(t)), c.update(state(t))
    assert sa == sb and sa != sc
    drift, fast, vn, ve, vu = a.errors
    assert sa.altitude_m == pytest.approx(5.0 + drift + fast) and sa.vz_up_m_s == pytest.approx(0.2 + vu)
    assert (sa.vx_m_s, sa.vy_m_s) == pytest.approx((3.0 + vn, ve))
    assert sa.agl_m == 5.0 and sa.x_m == 1.0  # the rangefinder and the position along the track stay the truth
    before = a.errors.copy()
    a.update(state(1.0))  # time never runs back: the errors stay
    assert np.array_equal(a.errors, before)


@pytest.mark.parametrize(("key", "value"), [("altitude_drift_m", -0.1), ("altitude_noise_m", math.nan),
                                             ("velocity_noise_tau_s", 0.0), ("altitude_drift_m", True)])  # fmt: skip
def test_that_a_bad_estimator_config_is_refused_naming_the_key(key: str, value: float) -> None:
    with pytest.raises(ConfigError, match=key):
        dataclasses.replace(EstimatorConfig(), **{key: value})


def test_that_the_autopilot_reports_and_flies_its_estimate() -> None:
    est = Estimator(EstimatorConfig(altitude_drift_m=0.5, altitude_drift_tau_s=1e6), seed=5)  # a constant offset
    offset = float(est.errors[0])
    assert abs(offset) > 0.05
    ep = VehicleEndpoint(EndpointConfig(), FlightController(), state(0.0), est)
    ep.actuate(state(0.0), 0.004)
    out = ep.tick(0.1, state(0.1))
    [local] = [m for m in out if m.get_type() == "LOCAL_POSITION_NED"]
    assert -local.z == pytest.approx(5.0 + offset, abs=1e-6)  # the height above home (0 m) as the estimate has it
    [rng] = [m for m in out if m.get_type() == "DISTANCE_SENSOR"]
    assert rng.current_distance == 500  # the rangefinder: the truth
