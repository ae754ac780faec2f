"""Estimate.confidence on the companion's side (issue 12): the texture's level, the Kalman
filter's measurement noise, the controller's and the supervisor's use of it, the log."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from avdm_common.setpoints import VelocityNedSetpoint
from avdm_uav.confidence import ConfidenceConfig, TextureConfidence, clearance
from avdm_uav.control import Command, ControlLaw, ControllerConfig, KalmanConfig, Phase, TerrainFollower
from avdm_uav.control.smoothing import OmegaFilter
from avdm_uav.flightlog import FlightRecorder, read_flight
from avdm_uav.model import Estimate, Invalid
from avdm_uav.supervisor import Supervisor, SupervisorConfig
from tests.unit.test_confidence import frames

DT = 0.005


def est(omega: float, i: int, confidence: float = math.nan) -> Estimate:
    return Estimate(omega, True, None, 0.5, 30.0, 1e-3, i * DT, i, confidence=confidence)


def test_that_clearance_is_zero_at_the_threshold_and_one_at_full_ratio() -> None:
    assert clearance(1.0, 1.0, 4.0) == 0.0 and clearance(0.5, 1.0, 4.0) == 0.0 and clearance(math.nan, 1.0, 4.0) == 0.0
    assert clearance(2.0, 1.0, 4.0) == pytest.approx(0.5) and clearance(4.0, 1.0, 4.0) == 1.0 and clearance(40.0, 1.0, 4.0) == 1.0
    assert clearance(0.0, 0.0, 4.0) == 1.0  # no threshold: anything clears it


def test_that_the_texture_level_falls_with_the_noise_and_is_zero_when_not_confident() -> None:
    levels = {}
    for noise in (0.0, 0.1, 0.15, 0.2):  # texture / noise about 19, 3.1, 1.5 and 0.9
        tc = TextureConfidence(ConfidenceConfig())
        levels[noise] = [tc.update(f, k * DT) for k, f in enumerate(frames("grating", noise))][20:]
    clean, noisy, worse, lost = (float(np.mean([t.level for t in levels[n]])) for n in (0.0, 0.1, 0.15, 0.2))
    assert clean == 1.0 and 0.6 < noisy < 1.0 and 0.1 < worse < noisy and lost == 0.0
    assert all(0.0 <= t.level <= 1.0 for v in levels.values() for t in v)
    tc = TextureConfidence(ConfidenceConfig())
    uniform = [tc.update(f, k * DT) for k, f in enumerate(frames("uniform", 0.01))][20:]
    assert all(not t.confident and t.level == 0.0 for t in uniform)


def test_that_an_unsure_measurement_moves_the_filter_less() -> None:
    moves = []
    for confidence in (1.0, 0.5, 0.2):
        f = OmegaFilter(KalmanConfig())
        for i in range(40):
            f.update(200.0, i * DT)
        omega, _ = f.update(300.0, 40 * DT, confidence)
        moves.append(omega - 200.0)
    assert moves[0] > moves[1] > moves[2] > 0.0
    f = OmegaFilter(KalmanConfig())  # NaN: the detector does not measure it, a full measurement
    g = OmegaFilter(KalmanConfig())
    for i in range(41):
        z = 200.0 if i < 40 else 300.0
        a, b = f.update(z, i * DT, math.nan), g.update(z, i * DT)
    assert a == b


def calibrated(config: ControllerConfig) -> tuple[TerrainFollower, int]:
    f = TerrainFollower(config)
    i = 0
    while f.phase is Phase.CALIBRATING:
        f.update(est(250.0, i, 0.9), i * DT)
        i += 1
        assert i < 2000
    return f, i


def test_that_a_valid_but_unsure_estimate_holds_the_altitude() -> None:
    config = ControllerConfig(kalman=KalmanConfig(enabled=False))
    f, i = calibrated(config)
    climb = f.update(est(300.0, i, 0.9), i * DT)
    assert climb.phase is Phase.FOLLOWING and climb.climb_rate_m_s > 0.0
    held = f.update(est(300.0, i + 1, 0.05), (i + 1) * DT)  # below min_confidence (0.1)
    assert held.phase is Phase.HOLDING and held.climb_rate_m_s == 0.0 and held.reason == str(Invalid.LOW_CONFIDENCE)
    assert f.invalid_reasons[str(Invalid.LOW_CONFIDENCE)] == 1
    again = f.update(est(300.0, i + 2, 0.1), (i + 2) * DT)  # at the threshold: flown on
    assert again.phase is Phase.FOLLOWING and again.climb_rate_m_s == climb.climb_rate_m_s


def test_that_the_supervisor_hands_back_after_vision_lost_s_of_unsure_estimates() -> None:
    s = Supervisor(SupervisorConfig(), ControllerConfig())
    s.start(0.0, 0.75)
    hold = VelocityNedSetpoint(3.0, 0.0, 0.0, yaw_deg=0.0)
    follow = Command(0.0, ControlLaw.CLIMB_RATE, 0.5, math.nan, Phase.FOLLOWING, 250.0, 200.0, 50.0, None)
    s.on_frame(0.0, est(250.0, 0, 0.9), follow, VelocityNedSetpoint(3.0, 0.0, -0.5, yaw_deg=0.0), 0.75, 3.0, hold)
    t, k = 0.0, 0
    while s.hand_back_reason is None and t < 5.0:
        k += 1
        t = k * DT  # the follower says FOLLOWING (its own threshold may differ); the supervisor looks itself
        s.on_frame(t, est(250.0, k, 0.02), follow, VelocityNedSetpoint(3.0, 0.0, -0.5, yaw_deg=0.0), 0.75, 3.0, hold)
    assert t == pytest.approx(2.0, abs=2 * DT) and s.hand_back_reason is not None
    assert "no usable estimate" in s.hand_back_reason and s.stats.low_confidence == k


def test_that_the_confidence_is_logged_and_read_back(tmp_path: Path) -> None:
    with FlightRecorder(tmp_path / "f.mcap", {}) as rec:
        rec.estimate(0, 0.0, est(200.0, 0, 0.625), log_time_ns=1)
        rec.estimate(1, DT, dataclasses.replace(est(200.0, 1), valid=False, omega_deg_s=math.nan, confidence=0.0), log_time_ns=2)
        rec.estimate(2, 2 * DT, est(200.0, 2), log_time_ns=3)  # NaN: not measured, left out
    got = read_flight(tmp_path / "f.mcap").estimates
    assert [e["confidence"] for e in got] == [0.625, 0.0, None]


def _follower_then_blind(trend_deg_s2: float) -> list[Command]:
    """Following with the Kalman filter while omega changes at ``trend_deg_s2``, then blind."""
    f = TerrainFollower(ControllerConfig())
    i = 0
    while f.phase is Phase.CALIBRATING:
        f.update(est(250.0, i, 0.9), i * DT)
        i += 1
    for _ in range(100):  # 0.5 s of a steady trend
        i += 1
        f.update(est(f.omega_set_deg_s + trend_deg_s2 * (i * DT - f.calibrated_at_s) * 0.2, i, 0.9), i * DT)
    blind = Estimate.invalid(Invalid.NO_MOTION, i + 1, (i + 1) * DT)
    return [f.update(dataclasses.replace(blind, frame_index=i + k, t_s=(i + k) * DT), (i + k) * DT) for k in range(1, 150)]


def test_that_holding_flies_level_whatever_the_prediction_and_the_blind_climb_is_the_supervisors() -> None:
    """The blind climb has one owner, the supervisor (tests/unit/test_blind_climb.py): the
    follower's holding is level flight, never a climb or a descent on its prediction."""
    for trend in (200.0, -200.0):
        cmds = _follower_then_blind(trend)
        holding = [c for c in cmds if c.phase is Phase.HOLDING]
        assert holding and all(c.reason == str(Invalid.NO_MOTION) for c in holding)
        assert all(c.climb_rate_m_s == 0.0 for c in cmds)
        assert cmds[-1].phase is Phase.LEVEL  # after hold_s
