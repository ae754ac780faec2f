"""Rising ground while calibrating (docs/SAFETY.md, "Calibrating over rising ground"): the
controller flies level until a steady window gives omega_set; once the ground has risen a third
of the reference height under that level flight, the supervisor says so and the controller is
calibrated on the reference height at once, and never otherwise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from avdm_common.errors import ConfigError
from avdm_common.setpoints import VelocityNedSetpoint
from avdm_uav.companion import CALIBRATED_ON_RISE, calibrated_on_rise_of
from avdm_uav.control import Command, ControlLaw, ControllerConfig, Phase, TerrainFollower
from avdm_uav.control.config import CalibrationConfig
from avdm_uav.model import Estimate, Invalid
from avdm_uav.supervisor import Supervisor, SupervisorConfig

DT = 0.005  # 200 Hz
V = 3.0  # m/s
LEVEL = VelocityNedSetpoint(V, 0.0, 0.0, yaw_deg=0.0)  # what the guidance sends while calibrating (climb 0)
H0 = 0.75  # m: the height the calibration starts at (229 deg/s at 3 m/s)


def _calibrating(omega: float) -> Command:
    return Command(0.0, ControlLaw.CLIMB_RATE, 0.0, math.nan, Phase.CALIBRATING, omega, math.nan, math.nan, None)


def _watch(ground, config: SupervisorConfig | None = None, noise: float = 0.0, steady: bool = True, seed: int = 0,
           read=None, usable=lambda k: True):  # fmt: skip
    """A level calibrating flight at H0 above ground 0 over ``ground`` (its altitude at each
    frame): the vision reads the height with ``noise`` (relative, seeded) or as ``read(k, agl)``
    says. Returns the supervisor, the frame at which it asked to calibrate on the rise (None:
    never) and the true height above the ground there."""
    rng = np.random.default_rng(seed)
    s = Supervisor(config or SupervisorConfig(), ControllerConfig())
    s.start(0.0, H0)
    for k, z in enumerate(ground):
        t = k * DT
        h = H0 - z
        if h <= 0.0:
            return s, None, h
        seen = h * (1.0 + noise * rng.standard_normal()) if read is None else read(k, h)
        if usable(k):
            omega = math.degrees(V / seen)
            est = Estimate(omega, True, None, 0.8, 20.0, 1.0, t, k, confidence=0.9)
        else:
            omega, est = math.nan, Estimate.invalid(Invalid.NO_MOTION, k, t)
        sp = s.on_frame(t, est, _calibrating(omega), LEVEL, H0, V, LEVEL, steady)
        assert sp == LEVEL  # it never changes the level flight itself: the controller, calibrated, climbs
        if math.isfinite(s.rise_reference_m):
            return s, k, h
    return s, None, math.nan


def _ramp(rate_m_s: float, flat_s: float = 1.5, total_s: float = 4.0) -> list[float]:
    return [rate_m_s * max(0.0, k * DT - flat_s) for k in range(int(total_s / DT))]


def test_that_ground_rising_a_third_of_the_height_under_the_level_flight_is_told() -> None:
    for rate in (0.3, 0.6, 1.2):  # snow_mountain's slopes at 3 m/s reach about 1 m/s
        s, k, agl = _watch(_ramp(rate), noise=0.05)
        # not before a third of the height is gone; after it by at most the fit's lag (0.25 s line: ~0.1 s of the rise)
        assert k is not None and (1 - 0.33) * H0 - 0.1 * rate - 0.03 < agl < (1 - 0.33) * H0 + 0.01
        # the median holds the rise's first frames too (up to a third of the flat stretch's count at 0.3 m/s): a bit low
        assert H0 * 0.95 < s.rise_reference_m <= H0 * 1.01 and s.stats.calibrations_on_rise == 1
        assert any("calibrating: the ground rose" in text for _, text in s.stats.events)
    # without the rule nothing is told, and the level flight meets the slope
    s, k, agl = _watch(_ramp(0.6), SupervisorConfig(calibrate_on_rise=False), noise=0.05)
    assert k is None and agl <= 0.0 and s.stats.calibrations_on_rise == 0
    # and after the first it is told no more in that calibration (the pilot has calibrated)
    s, k, _ = _watch(_ramp(0.6), noise=0.05)
    assert not s.rising.update(k * DT + DT, H0, 0.1, 0.33)


def test_that_flat_ground_read_noisily_or_a_texture_read_fast_is_no_rise() -> None:
    flat = [0.0] * int(6.0 / DT)
    for seed in range(3):  # 15 % noise on every frame's height
        s, k, _ = _watch(flat, noise=0.15, seed=seed)
        assert k is None and s.stats.calibrations_on_rise == 0
    # a texture boundary that reads 20 % fast (heights 17 % low) is not ground that rose a third
    s, k, _ = _watch(flat, read=lambda k, h: h / 1.2 if k * DT > 2.0 else h)
    assert k is None


def test_that_no_reference_no_steady_flight_or_no_vision_means_nothing_told() -> None:
    s, k, _ = _watch(_ramp(1.0, flat_s=0.1)[:100])  # rising before the estimates span half a second: no reference yet
    assert k is None
    s, k, _ = _watch(_ramp(0.6), steady=False)  # accelerating or turning: what it reads is no reference
    assert k is None and math.isnan(s.rising.reference_m)
    # the vision gone before the rise: the ground is not seen rising (the level flight goes on, as before)
    s, k, _ = _watch(_ramp(0.6), usable=lambda k: k * DT < 1.4)
    assert k is None
    # a low-confidence estimate is no height either
    s = Supervisor(SupervisorConfig(), ControllerConfig())
    s.start(0.0, H0)
    for k in range(400):
        t = k * DT
        omega = math.degrees(V / (H0 if t < 1.0 else 0.3))
        s.on_frame(t, Estimate(omega, True, None, 0.8, 20.0, 1.0, t, k, confidence=0.05), _calibrating(omega),
                   LEVEL, H0, V, LEVEL)  # fmt: skip
    assert math.isnan(s.rise_reference_m)


def test_that_the_follower_calibrates_on_the_given_omega_set_and_then_follows() -> None:
    f = TerrainFollower(ControllerConfig(calibration=CalibrationConfig(max_spread=0.01)))  # no window is ever steady
    rng = np.random.default_rng(0)
    for k in range(200):
        cmd = f.update(Estimate(229.0 * (1 + 0.2 * rng.standard_normal()), True, None, 0.8, 20.0, 1.0, k * DT, k,
                                confidence=0.9), k * DT)  # fmt: skip
        assert cmd.phase is Phase.CALIBRATING and cmd.climb_rate_m_s == 0.0
    assert not f.calibrate_on(1.0, math.nan) and not f.calibrate_on(1.0, -3.0) and f.phase is Phase.CALIBRATING
    assert f.calibrate_on(1.0, 230.0) and f.omega_set_deg_s == 230.0 and f.calibrated_at_s == 1.0
    cmd = f.update(Estimate(345.0, True, None, 0.8, 20.0, 1.0, 1.005, 201, confidence=0.9), 1.005)
    assert cmd.phase is Phase.FOLLOWING and cmd.climb_rate_m_s > 0  # closer ground: it climbs
    assert not f.calibrate_on(1.01, 100.0) and f.omega_set_deg_s == 230.0  # only while calibrating


def test_that_the_event_carries_omega_set_exactly() -> None:
    w = math.degrees(3.0 / 0.7412345678901)
    assert calibrated_on_rise_of(f"{CALIBRATED_ON_RISE} {w!r} deg/s (reference height 0.741 m)") == w
    assert calibrated_on_rise_of("cruise 3 m/s on course 0.0 deg") is None
    assert calibrated_on_rise_of(f"{CALIBRATED_ON_RISE} nonsense deg/s") is None


def test_that_the_keys_are_checked() -> None:
    for bad in ({"calibrate_on_rise": 1}, {"calibration_rise_heights": 0.0}, {"calibration_rise_heights": 1.0},
                {"calibration_rise_heights": math.nan}):  # fmt: skip
        with pytest.raises(ConfigError):
            SupervisorConfig(**bad)


def _blind_calibration(config: SupervisorConfig, seen_until_s: float = 1.6, rate_m_s: float = 0.2,
                       total_s: float = 4.0) -> tuple[Supervisor, list[float], np.ndarray]:  # fmt: skip
    """Calibrating over flat ground for 1 s, then ground rising at ``rate_m_s``, seen until
    ``seen_until_s`` (less than a third of the height risen), blind after; the vehicle climbs as
    told. Returns the supervisor, the climbs while blind and the true heights."""
    rng = np.random.default_rng(4)
    s = Supervisor(config, ControllerConfig())
    s.start(0.0, H0)
    alt, climbs, agl = H0, [], []
    for k in range(int(total_s / DT)):
        t = k * DT
        z = rate_m_s * max(0.0, t - 1.0)
        h = alt - z
        if t < seen_until_s:
            omega = math.degrees(V / (h * (1.0 + 0.05 * rng.standard_normal())))
            est = Estimate(omega, True, None, 0.8, 20.0, 1.0, t, k, confidence=0.9)
        else:
            omega, est = math.nan, Estimate.invalid(Invalid.NO_TEXTURE, k, t)
        sp = s.on_frame(t, est, _calibrating(omega), LEVEL, alt, V, LEVEL)
        assert isinstance(sp, VelocityNedSetpoint)
        if t >= seen_until_s:
            climbs.append(-sp.down_m_s)
        agl.append(h)
        alt -= sp.down_m_s * DT
    return s, climbs, np.asarray(agl)


def test_that_blind_while_calibrating_it_keeps_clear_of_ground_that_was_rising() -> None:
    """Bare ground while the controller still calibrates: the blind climb of following, with the
    calibration's ground line and its reference height (docs/SAFETY.md)."""
    s, climbs, agl = _blind_calibration(SupervisorConfig())
    assert math.isnan(s.rise_reference_m)  # never a third of the height risen while seen: no calibration on it
    assert min(climbs) >= 0.0 and max(climbs) <= SupervisorConfig().blind_climb_max_m_s  # never a descent
    assert max(climbs) > 0.15 and s.stats.blind_climbs == 1
    # it spends its margin down to half the reference height, then keeps there as the ground rises
    assert agl.min() > 0.5 * H0 - 0.05 and agl[-1] > 0.5 * H0 - 0.05
    # without the blind climb (or before a reference) the level flight goes on down the slope
    _, off, agl_off = _blind_calibration(SupervisorConfig(blind_climb=False))
    assert max(off) == 0.0 and agl_off[-1] < 0.25
    _, early, _ = _blind_calibration(SupervisorConfig(), seen_until_s=0.3)  # blind before the estimates span 0.5 s
    assert max(early) == 0.0


def test_that_unseen_ground_raises_no_alarm_however_the_line_was_rising() -> None:
    """Seen for 1 s with the height read falling (the estimate catching up with the acceleration
    to the cruise reads as ground rising at 0.15 m/s), then blind for 1.5 s over flat ground:
    no calibration on a rise (the line extrapolated did raise one, snow_mountain seed 68)."""
    s = Supervisor(SupervisorConfig(), ControllerConfig())
    s.start(0.0, H0)
    for k in range(int(2.5 / DT)):
        t = k * DT
        if t < 1.0:
            omega = math.degrees(V / (1.2 * H0 - 0.15 * t))
            est = Estimate(omega, True, None, 0.8, 20.0, 1.0, t, k, confidence=0.9)
        else:
            omega, est = math.nan, Estimate.invalid(Invalid.NO_TEXTURE, k, t)
        s.on_frame(t, est, _calibrating(omega), LEVEL, H0, V, LEVEL)
    assert math.isnan(s.rise_reference_m) and s.stats.calibrations_on_rise == 0
