"""Blind over rising ground (issue 12, snow_mountain seed 32): the ground's rise from the
vision and the altitude (``GroundRise``), and the supervisor's climb while the vision is blind."""

from __future__ import annotations

import math

import numpy as np
import pytest

from avdm_common.errors import ConfigError
from avdm_common.setpoints import VelocityNedSetpoint
from avdm_uav.control import Command, ControlLaw, ControllerConfig, Phase
from avdm_uav.control.ground import GroundRise
from avdm_uav.model import Estimate, Invalid
from avdm_uav.supervisor import Guard, Supervisor, SupervisorConfig

DT = 0.005  # 200 Hz
V = 3.0  # m/s
HOLD = VelocityNedSetpoint(V, 0.0, 0.0, yaw_deg=0.0)


def test_that_the_ground_rise_is_the_slope_of_altitude_minus_vision_height() -> None:
    rng = np.random.default_rng(3)
    g = GroundRise(0.25, 3.0)
    assert math.isnan(g.rate_m_s) and math.isnan(g.roughness_m_s)
    for k in range(400):  # 2 s: the vehicle level at 1.5 m, the ground rising at 0.4 m/s, the height read with 5 % noise
        t = k * DT
        g.update(t, 1.5, (1.0 - 0.4 * t) * (1.0 + 0.05 * rng.standard_normal()))
    assert g.rate_m_s == pytest.approx(0.4, abs=0.08)
    assert g.roughness_m_s == pytest.approx(0.4, abs=0.1)
    # a vision bias by a factor b (a texture read 15 % slow: heights 15 % high) gives b g + (1 - b) vz
    b = GroundRise(0.25, 3.0)
    for k in range(400):
        t = k * DT
        b.update(t, 1.5 + 0.2 * t, 1.15 * (1.0 + 0.2 * t - 0.4 * t))  # climbing at 0.2 m/s, the ground rising at 0.4
    assert b.rate_m_s == pytest.approx(1.15 * 0.4 + (1 - 1.15) * 0.2, abs=1e-6)
    # rubbish is ignored: NaN, a height <= 0, a time not after the last
    before = b.rate_m_s
    for bad in ((math.nan, 1.0, 1.0), (3.0, math.nan, 1.0), (3.0, 1.0, 0.0), (1.0, 1.0, 1.0)):
        b.update(*bad)
    assert b.rate_m_s == before
    with pytest.raises(ValueError, match="time constants"):
        GroundRise(0.0, 3.0)


def _cmd(omega: float, phase: Phase = Phase.FOLLOWING) -> Command:
    return Command(0.0, ControlLaw.CLIMB_RATE, 0.0, math.nan, phase, omega, 229.0, omega - 229.0, None)


def _fly(ground: list[float], blind_from: int, config: SupervisorConfig | None = None, altitude_m: float = 1.75,
         calibrated: bool = True) -> tuple[Supervisor, list[VelocityNedSetpoint], list[float]]:  # fmt: skip
    """A supervisor given the frames of a level flight at ``altitude_m`` over ``ground`` (its
    altitude at each frame), the vision usable until frame ``blind_from``, blind after it; the
    vehicle climbs as it is told while blind. Returns what went out while blind and the true
    height above the ground at each blind frame."""
    s = Supervisor(config or SupervisorConfig(), ControllerConfig())
    s.start(0.0, 0.75)
    if calibrated:
        s.calibrated(229.0, V, 0.75)  # h_cal = 0.75 m
    out: list[VelocityNedSetpoint] = []
    agl: list[float] = []
    alt = altitude_m
    for k, z in enumerate(ground):
        t = k * DT
        if k < blind_from:
            omega = math.degrees(V / (alt - z))
            s.on_frame(t, Estimate(omega, True, None, 0.8, 20.0, 1.0, t, k, confidence=0.9), _cmd(omega), HOLD, alt, V, HOLD)
        else:
            blind = Estimate.invalid(Invalid.NO_MOTION, k, t)
            sp = s.on_frame(t, blind, _cmd(math.nan, Phase.HOLDING), HOLD, alt, V, HOLD)
            assert isinstance(sp, VelocityNedSetpoint)
            out.append(sp)
            agl.append(alt - z)
            alt -= sp.down_m_s * DT
    return s, out, agl


H_CAL = 0.75  # the calibration height the helper sets (3 m/s at 229 deg/s)


def test_that_blind_over_a_rising_slope_it_keeps_its_clearance_and_never_descends() -> None:
    n = 760  # 3.8 s: blind for 1.8 s (the hand-back comes at vision_lost_s, 2 s)
    rising = [0.3 * max(0.0, k * DT - 1.0) for k in range(n)]  # flat for 1 s, then rising at 0.3 m/s
    # at its height (h_cal above the ground) when the vision goes: it spends the margin down to
    # blind_clearance_heights first, then climbs with the worst-case ground (its rise, 0.3 m/s,
    # plus 2 x its RMS over the last 3 s, ~0.2 m/s), within the cap
    config = SupervisorConfig()
    s, out, agl = _fly(rising, 400, altitude_m=0.3 + H_CAL)
    climbs = [-o.down_m_s for o in out]
    assert s.guard is Guard.HOLDING and s.stats.blind_climbs == 1
    assert all(c >= 0.0 for c in climbs) and max(climbs) <= config.blind_climb_max_m_s
    assert climbs[0] < 0.3 < max(climbs)  # less than the rise at first (the margin), more than it later
    floor_m = config.blind_clearance_heights * H_CAL
    assert min(agl) > floor_m  # the true ground rises slower than the worst case: never nearer than the floor
    assert sum(climbs) * DT > 0.3 * 1.8 - (H_CAL - floor_m)  # it climbed what the ground rose, less the margin spent
    # the same without the clearance (blind_clearance_heights 0): it lets the margin go to 0 first
    _, _, agl0 = _fly(rising, 400, SupervisorConfig(blind_clearance_heights=0.0), altitude_m=0.3 + H_CAL)
    assert min(agl0) < min(agl) and min(agl0) > 0.0
    # high above the ground (2 h_cal) over a short bare patch (0.5 s): no climb at all, the margin is enough
    s, short, _ = _fly(rising[:500], 400, altitude_m=0.3 + 2 * H_CAL)
    assert all(o.down_m_s == 0.0 for o in short) and s.stats.blind_climbs == 0
    # without a calibration height there is no floor: the climb is the worst-case rise from the start
    s, uncal, _ = _fly(rising, 400, calibrated=False)
    assert 0.3 < -uncal[0].down_m_s <= config.blind_climb_max_m_s
    # at most blind_climb_max_heights calibration heights (here 0.4 x 0.75 m) climbed blind
    s, capped, _ = _fly(rising, 400, SupervisorConfig(blind_climb_max_heights=0.4), altitude_m=0.3 + 0.5 * H_CAL)
    climbed = sum(-o.down_m_s for o in capped) * DT  # nearing the cap over CEILING_TIME_S (0.5 s), never past it
    assert 0.25 < climbed <= 0.3 and -capped[-1].down_m_s < 0.1 and s.stats.blind_climb_max_m <= 0.3
    # falling ground: never a descent, and near the floor a climb of the roughness term alone (the ground may turn)
    falling = [-0.3 * max(0.0, k * DT - 1.0) for k in range(n)]
    _, down, _ = _fly(falling, 400, altitude_m=-0.3 + 0.5 * H_CAL)
    assert all(o.down_m_s <= 0.0 for o in down)
    assert 0.2 < -down[0].down_m_s < 0.6
    # flat ground, seen flat, at the height: nothing to climb for
    _, flat, _ = _fly([0.0] * n, 400, altitude_m=H_CAL)
    assert all(o.down_m_s == pytest.approx(0.0, abs=0.02) for o in flat)
    # switched off: the altitude held
    _, off, _ = _fly(rising, 400, SupervisorConfig(blind_climb=False))
    assert all(o == HOLD for o in off)


def test_that_the_blind_climb_keys_are_checked() -> None:
    for bad in ({"blind_rise_sigmas": -1.0}, {"blind_climb_max_m_s": math.nan}, {"ground_rise_tau_s": 0.0},
                {"blind_climb": "yes"}, {"blind_climb_max_heights": 11.0}, {"blind_clearance_heights": -0.5}):  # fmt: skip
        with pytest.raises(ConfigError):
            SupervisorConfig(**bad)  # type: ignore[arg-type]
