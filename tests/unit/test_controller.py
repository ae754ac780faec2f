"""The terrain-following controller: sign, clamping, calibration, invalid estimates."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from avdm_common.errors import ConfigError
from avdm_uav.control import CalibrationConfig, ControlLaw, ControllerConfig, KalmanConfig, Phase, TerrainFollower
from avdm_uav.model import Estimate, Invalid

DT = 0.005


def est(omega: float, i: int, valid: bool = True, reason: Invalid | None = None) -> Estimate:
    if not valid:
        return Estimate(math.nan, False, reason or Invalid.LOW_CONTRAST, 0.01, math.nan, math.nan, i * DT, i)
    return Estimate(omega, True, None, 0.5, 30.0, 1e-3, i * DT, i)


def calibrated(config: ControllerConfig, omega_set: float = 250.0) -> tuple[TerrainFollower, int]:
    f = TerrainFollower(config)
    i = 0
    while f.phase is Phase.CALIBRATING:
        cmd = f.update(est(omega_set, i), i * DT)
        i += 1
        assert i < 2000
    assert cmd.phase is Phase.FOLLOWING
    return f, i


NO_KF = ControllerConfig(kalman=KalmanConfig(enabled=False))


def test_that_calibration_flies_level_then_sets_omega_set_to_the_mean_estimate() -> None:
    cfg = dataclasses.replace(NO_KF, calibration=CalibrationConfig(settle_s=0.2, window_s=0.1))
    f = TerrainFollower(cfg)
    rng = np.random.default_rng(0)
    window = []
    i = 0
    while f.phase is Phase.CALIBRATING:
        w = 250.0 + rng.normal(0, 5) if i * DT < 0.2 else 260.0 + (i % 3)
        cmd = f.update(est(w, i), i * DT)
        if f.phase is Phase.CALIBRATING:
            assert cmd.climb_rate_m_s == 0.0  # level flight while calibrating
        if i * DT >= 0.2:
            window.append(w)
        i += 1
    assert f.omega_set_deg_s == pytest.approx(np.mean(window))
    assert 0.3 - DT <= f.calibrated_at_s <= 0.3 + DT


def test_that_calibration_reads_its_estimates_at_the_cruise_speed() -> None:
    """snow_mountain: "steady" is within 10 % of the cruise, and the window was flown at 2.86-2.90
    m/s for a 3 m/s cruise: omega_set came out 4 % short of what the cruise sees at that height,
    and the vehicle flew 4 % high. Each estimate is read at the cruise (omega = v / h over level
    ground); without a speed (NaN) it is taken as it is."""
    cfg = dataclasses.replace(NO_KF, calibration=CalibrationConfig(settle_s=0.0, window_s=0.2))

    def omega_set(speed_ratio: float) -> float:
        f = TerrainFollower(cfg)
        k = 0
        while f.phase is Phase.CALIBRATING:
            ratio = speed_ratio if math.isnan(speed_ratio) else speed_ratio + 0.0005 * k  # still speeding up
            omega = 229.0 * (1.0 if math.isnan(speed_ratio) else ratio)  # what the camera sees at this speed
            f.update(est(omega, k), k * DT, True, ratio)
            k += 1
        return f.omega_set_deg_s

    assert omega_set(0.95) == pytest.approx(229.0, rel=1e-9)
    assert omega_set(math.nan) == pytest.approx(229.0, rel=1e-9)


def test_that_the_ground_coming_closer_climbs_and_receding_descends() -> None:
    f, i = calibrated(NO_KF)
    up = f.update(est(300.0, i), i * DT)
    down = f.update(est(200.0, i + 1), (i + 1) * DT)
    assert up.climb_rate_m_s == pytest.approx(0.01 * 50.0)
    assert down.climb_rate_m_s == pytest.approx(-0.01 * 50.0)
    assert up.error_deg_s == pytest.approx(50.0)


def test_that_the_climb_rate_is_clamped_both_ways() -> None:
    cfg = dataclasses.replace(NO_KF, max_climb_m_s=0.8, max_descent_m_s=0.4)
    f, i = calibrated(cfg)
    assert f.update(est(1000.0, i), i * DT).climb_rate_m_s == 0.8
    assert f.update(est(10.0, i + 1), (i + 1) * DT).climb_rate_m_s == -0.4


def test_that_the_autopilots_vertical_limits_lower_the_clamps_and_survive_a_reset() -> None:
    cfg = dataclasses.replace(NO_KF, max_climb_m_s=1.5, max_descent_m_s=1.5)
    f, i = calibrated(cfg)
    in_force = f.limit_vertical(3.0, 1.0)  # PX4: MPC_Z_VEL_MAX_UP 3, MPC_Z_VEL_MAX_DN 1 (an older default)
    assert (in_force.max_climb_m_s, in_force.max_descent_m_s) == (1.5, 1.0) and f.config is in_force
    assert f.update(est(10.0, i), i * DT).climb_rate_m_s == -1.0  # the autopilot's, not the config's 1.5
    assert f.update(est(1000.0, i + 1), (i + 1) * DT).climb_rate_m_s == 1.5  # the config's: below PX4's 3
    f.reset()
    assert f.config.max_descent_m_s == 1.0  # the vehicle's limit, not the flight's state
    f.limit_vertical(3.0, 2.0)  # a vehicle with a looser limit: back to the configured clamp, no higher
    assert (f.config.max_climb_m_s, f.config.max_descent_m_s) == (1.5, 1.5) and f.configured is cfg
    for bad in (math.nan, 0.0, -1.0, math.inf):
        with pytest.raises(ValueError, match="vertical limits"):
            f.limit_vertical(3.0, bad)


def test_that_the_thrust_law_is_weight_plus_rho_times_the_error() -> None:
    cfg = dataclasses.replace(NO_KF, law=ControlLaw.THRUST, rho_n_per_deg_s=0.04, mass_kg=1.0, hover_thrust=0.5)
    f, i = calibrated(cfg)
    cmd = f.update(est(275.0, i), i * DT)  # eps = 25 deg/s -> 1 N extra lift
    assert cmd.thrust_norm == pytest.approx((9.81 + 0.04 * 25.0) / (9.81 / 0.5))
    assert math.isnan(cmd.climb_rate_m_s)
    assert f.update(est(250.0, i + 1), (i + 1) * DT).thrust_norm == pytest.approx(0.5)  # lift = weight
    assert f.update(est(1e5, i + 2), (i + 2) * DT).thrust_norm == cfg.max_thrust
    assert f.update(est(0.1, i + 3), (i + 3) * DT).thrust_norm == cfg.min_thrust


def test_that_calibration_in_the_thrust_law_holds_lift_equal_to_weight() -> None:
    cfg = dataclasses.replace(NO_KF, law=ControlLaw.THRUST, hover_thrust=0.42)
    f = TerrainFollower(cfg)
    assert f.update(est(250.0, 0), 0.0).thrust_norm == 0.42


def test_that_an_invalid_estimate_holds_the_altitude_not_the_last_command() -> None:
    """Issue 11: the last command may be a descent; an estimate that is not there never drives one."""
    for omega in (290.0, 200.0):  # a climb, then a descent, before the estimate goes
        f, i = calibrated(dataclasses.replace(NO_KF, hold_s=0.1))
        good = f.update(est(omega, i), i * DT)
        assert good.climb_rate_m_s != 0.0
        held = f.update(est(math.nan, i + 1, valid=False, reason=Invalid.LOW_CONTRAST), (i + 1) * DT)
        assert held.phase is Phase.HOLDING and held.climb_rate_m_s == 0.0
        assert held.reason == "low-contrast"


def test_that_the_thrust_law_holds_lift_equal_to_weight_on_an_invalid_estimate() -> None:
    cfg = dataclasses.replace(NO_KF, law=ControlLaw.THRUST, hover_thrust=0.42, hold_s=0.1)
    f, i = calibrated(cfg)
    assert f.update(est(200.0, i), i * DT).thrust_norm < 0.42
    held = f.update(est(math.nan, i + 1, valid=False, reason=Invalid.LOW_CONTRAST), (i + 1) * DT)
    assert held.thrust_norm == 0.42


def test_that_a_nan_timestamp_never_reaches_the_filter_or_the_command() -> None:
    """Issue 11 item 2: dt = NaN passed ``dt <= 0``, the filter went NaN and the clamp gave full descent."""
    f, i = calibrated(dataclasses.replace(NO_KF, kalman=dataclasses.replace(NO_KF.kalman, enabled=True)))
    f.update(est(250.0, i), i * DT)
    bad = f.update(est(250.0, i + 1), math.nan)
    assert bad.climb_rate_m_s == 0.0 and bad.reason == "timestamp-not-finite"
    for k in range(2, 30):
        cmd = f.update(est(250.0, i + k), (i + k) * DT)
        assert math.isfinite(cmd.climb_rate_m_s) and abs(cmd.climb_rate_m_s) < 0.05
    assert cmd.phase is Phase.FOLLOWING and math.isfinite(cmd.omega_deg_s)


def test_that_the_filter_ignores_non_finite_measurements_and_times() -> None:
    from avdm_uav.control.smoothing import OmegaFilter

    kf = OmegaFilter(dataclasses.replace(NO_KF.kalman, enabled=True))
    kf.update(250.0, 0.0)
    kf.update(250.0, 0.005)
    kf.update(math.nan, 0.01)
    kf.update(250.0, math.nan)
    assert kf.predict_to(math.nan) == kf.output()
    omega, rate = kf.update(251.0, 0.015)
    assert math.isfinite(omega) and math.isfinite(rate) and abs(omega - 250.5) < 2.0


def test_that_a_long_run_of_invalid_estimates_levels_off_then_recovers() -> None:
    f, i = calibrated(dataclasses.replace(NO_KF, hold_s=0.1))
    f.update(est(290.0, i), i * DT)
    for k in range(1, 40):
        cmd = f.update(est(math.nan, i + k, valid=False, reason=Invalid.NO_BOUNDARIES), (i + k) * DT)
    assert cmd.phase is Phase.LEVEL and cmd.climb_rate_m_s == 0.0 and cmd.reason == "no-texture-boundaries"
    back = f.update(est(240.0, i + 40), (i + 40) * DT)
    assert back.phase is Phase.FOLLOWING and back.climb_rate_m_s < 0
    assert f.invalid_reasons["no-texture-boundaries"] == 39


def test_that_calibration_without_valid_estimates_aborts() -> None:
    cfg = dataclasses.replace(NO_KF, calibration=CalibrationConfig(settle_s=0.1, window_s=0.1, max_s=0.5))
    f = TerrainFollower(cfg)
    for i in range(200):
        cmd = f.update(est(math.nan, i, valid=False), i * DT)
    assert f.phase is Phase.ABORTED and cmd.climb_rate_m_s == 0.0 and cmd.reason == "calibration-failed"


def test_that_the_kalman_filter_smooths_noise_and_tracks_a_ramp() -> None:
    cfg = ControllerConfig(kalman=KalmanConfig(process_noise_deg_s2=3000.0, measurement_std_deg_s=10.0))
    f, i = calibrated(cfg)
    rng = np.random.default_rng(1)
    raw, out = [], []
    for k in range(400):
        truth = 250.0 + 100.0 * k * DT  # a ramp of 100 deg/s per second
        z = truth + rng.normal(0, 10.0)
        cmd = f.update(est(z, i + k), (i + k) * DT)
        raw.append(z - truth)
        out.append(cmd.omega_deg_s - truth)
    assert np.std(out[100:]) < 0.5 * np.std(raw[100:])
    assert abs(np.mean(out[100:])) < 3.0  # no lag bias on a ramp (constant-rate model)


def test_that_derivative_time_adds_lead() -> None:
    cfg = dataclasses.replace(ControllerConfig(), derivative_time_s=0.2)
    f, i = calibrated(cfg)
    for k in range(100):
        cmd = f.update(est(250.0 + 200.0 * k * DT, i + k), (i + k) * DT)
    assert cmd.climb_rate_m_s > 0.01 * (cmd.omega_deg_s - 250.0)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("climb_gain_m_s_per_deg_s", 0.0),
        ("hover_thrust", 1.5),
        ("max_climb_m_s", -1.0),
        ("mass_kg", 0.0),
        ("rho_n_per_deg_s", math.inf),
    ],
)
def test_that_bad_controller_values_name_the_key(field: str, value: float) -> None:
    with pytest.raises(ConfigError, match=field):
        dataclasses.replace(ControllerConfig(), **{field: value})


def test_that_a_reset_filter_still_models_the_rate() -> None:
    from avdm_uav.control.smoothing import OmegaFilter

    f = OmegaFilter(KalmanConfig(measurement_std_deg_s=1.0))
    for k in range(50):
        f.update(100.0 + k, k * DT)
    f.reset()
    for k in range(200):
        _omega, rate = f.update(100.0 + 200.0 * k * DT, k * DT)  # a ramp of 200 deg/s per second
    assert rate == pytest.approx(200.0, rel=0.05)  # F and Q were rebuilt for the new filter


def test_that_a_nan_timestamp_never_gives_the_thrust_law_minimum_thrust() -> None:
    cfg = dataclasses.replace(
        NO_KF, law=ControlLaw.THRUST, hover_thrust=0.42, kalman=dataclasses.replace(NO_KF.kalman, enabled=True)
    )
    f, i = calibrated(cfg)
    f.update(est(250.0, i), i * DT)
    assert f.update(est(250.0, i + 1), math.nan).thrust_norm == 0.42
    for k in range(2, 20):
        cmd = f.update(est(250.0, i + k), (i + k) * DT)
        assert math.isfinite(cmd.thrust_norm) and abs(cmd.thrust_norm - 0.42) < 0.02


def test_that_calibration_never_takes_omega_set_from_a_transient() -> None:
    """Issue 12: a transient set omega_set 285 against 229 deg/s and the vehicle later descended
    into a slope. A window whose halves disagree slides on; the steady one after it is taken."""
    cfg = dataclasses.replace(NO_KF, calibration=CalibrationConfig(settle_s=0.0, window_s=0.5, max_s=5.0))
    f = TerrainFollower(cfg)
    k = 0
    while f.phase is Phase.CALIBRATING:
        t = k * DT
        omega = 229.0 + (80.0 * (1.0 - t / 0.5) if t < 0.5 else 0.0)  # a decaying transient, then steady
        f.update(est(omega, k), t)
        k += 1
    assert f.phase is Phase.FOLLOWING and f.omega_set_deg_s == pytest.approx(229.0, rel=0.01)
    assert f.calibrated_at_s > 0.9  # the first window (the transient) was refused


def test_that_calibration_takes_the_steadiest_window_rather_than_abort() -> None:
    cal = CalibrationConfig(settle_s=0.0, window_s=0.2, max_s=1.0, max_drift=0.01)
    f = TerrainFollower(dataclasses.replace(NO_KF, calibration=cal))
    rng = np.random.default_rng(0)
    for k in range(400):  # noisy enough that no window meets a 1 % drift
        f.update(est(229.0 + rng.normal(0.0, 20.0), k), k * DT)
        if f.phase is not Phase.CALIBRATING:
            break
    assert f.phase is Phase.FOLLOWING and f.omega_set_deg_s == pytest.approx(229.0, rel=0.05)
