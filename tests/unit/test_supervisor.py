"""The supervisor (issue 11): what goes out when frames stop, the vision goes, the data breaks."""

from __future__ import annotations

import math

import pytest

from avdm_common.errors import ConfigError
from avdm_common.setpoints import AttitudeSetpoint, VelocityNedSetpoint
from avdm_uav.control import Command, ControlLaw, ControllerConfig, Phase
from avdm_uav.model import Estimate, Invalid
from avdm_uav.supervisor import Guard, Supervisor, SupervisorConfig, brake_setpoint, setpoint_finite, vision_height_m

CTRL = ControllerConfig()
DT = 0.005  # 200 Hz


def est(omega: float = 200.0, valid: bool = True) -> Estimate:
    return Estimate(omega if valid else math.nan, valid, None if valid else Invalid.NO_TEXTURE, 0.8, 20.0, 1.0, 0.0, 0)


def cmd(climb: float = 0.0, phase: Phase = Phase.FOLLOWING, omega: float = 200.0) -> Command:
    return Command(0.0, ControlLaw.CLIMB_RATE, climb, math.nan, phase, omega, 200.0, omega - 200.0, None)


def sp(climb: float) -> VelocityNedSetpoint:
    return VelocityNedSetpoint(3.0, 0.0, -climb, yaw_deg=0.0)


HOLD = VelocityNedSetpoint(3.0, 0.0, 0.0, yaw_deg=0.0)


def started(config: SupervisorConfig | None = None, ceiling: bool = False) -> Supervisor:
    s = Supervisor(config or SupervisorConfig(), CTRL)
    s.start(0.0, 0.75)
    if ceiling:
        s.calibrated(200.0, 3.0, 0.75)
    return s


def test_that_a_camera_that_stops_brakes_the_vehicle_then_hands_it_back() -> None:
    s = started()
    assert s.on_frame(0.0, est(), cmd(1.0), sp(1.0), 0.75, 3.0, HOLD) == sp(1.0)
    now, out = 0.0, None
    sent: list[tuple[float, VelocityNedSetpoint | None]] = []
    while now < 3.0:
        now += 0.01
        out = s.tick(now, True, sp(1.0))
        sent.append((now, out))
    braking = [t for t, o in sent if o is not None]
    assert braking and min(braking) == pytest.approx(0.5, abs=0.011)  # frame_timeout_s
    assert all(o == VelocityNedSetpoint(0.0, 0.0, 0.0, yaw_deg=0.0) for t, o in sent if t >= 0.5 and o is not None)
    assert all(o is None for t, o in sent if t < 0.49)  # before the timeout the setpoint is left as it was
    assert s.guard is Guard.HANDED_BACK and s.hand_back_reason is not None
    assert s.hand_back_reason.startswith("vision lost: no frame for 2.0")
    assert s.stats.stale_periods == 1 and s.stats.brakes == 1 and s.stats.longest_gap_s >= 2.0


def test_that_frames_coming_back_before_the_hand_back_resume_with_the_altitude_held_until_steady() -> None:
    s = started()
    s.on_frame(0.0, est(), cmd(0.5), sp(0.5), 0.75, 3.0, HOLD)
    assert s.tick(0.8, True, sp(0.5)) is not None and s.guard is Guard.BRAKING
    out = s.on_frame(0.9, est(), cmd(0.5), sp(0.5), 0.75, 1.0, HOLD, steady=False)
    assert out == HOLD and s.guard is Guard.HOLDING  # the cruise again, the altitude held
    out = s.on_frame(0.905, est(), cmd(0.5), sp(0.5), 0.75, 3.0, HOLD, steady=True)
    assert out == sp(0.5) and s.guard is Guard.NOMINAL and s.hand_back_reason is None


@pytest.mark.parametrize("last_climb", [1.0, -1.0])
def test_that_invalid_estimates_hold_the_altitude_and_hand_back_after_vision_lost_s(last_climb: float) -> None:
    s = started()
    s.on_frame(0.0, est(), cmd(last_climb), sp(last_climb), 0.75, 3.0, HOLD)
    t = 0.0
    while s.hand_back_reason is None and t < 5.0:
        t += DT
        out = s.on_frame(t, est(valid=False), cmd(0.0, Phase.HOLDING), sp(0.0), 0.75, 3.0, HOLD)
        if s.hand_back_reason is None:
            assert out == HOLD  # vz 0, the cruise on: never the last command
    assert t == pytest.approx(2.0, abs=2 * DT)
    assert s.hand_back_reason is not None and "no usable estimate" in s.hand_back_reason
    assert out == brake_setpoint(sp(0.0)) and s.stats.vision_gaps == 1


def test_that_calibration_is_not_vision_lost() -> None:
    """Before omega_set the follower flies level and aborts by itself after calibration.max_s."""
    s = started()
    for k in range(1000):
        s.on_frame(k * DT, est(valid=False), cmd(0.0, Phase.CALIBRATING), sp(0.0), 0.75, 3.0, HOLD)
    assert s.hand_back_reason is None


def test_that_the_ceiling_cuts_climbs_to_the_room_left() -> None:
    s = started(ceiling=True)
    h_cal = vision_height_m(3.0, 200.0)
    assert s.ceiling_m == pytest.approx(0.75 + 2 * h_cal)  # 3 calibration heights above the ground
    below = s.on_frame(0.0, est(), cmd(1.5), sp(1.5), 0.75, 3.0, HOLD)
    assert below == sp(1.5)
    # (a climb under the limit: one at the limit over 2 vision heights with omega unchanged would brake)
    near = s.on_frame(DT, est(), cmd(1.0), sp(1.0), s.ceiling_m - 0.3, 3.0, HOLD)
    assert isinstance(near, VelocityNedSetpoint) and -near.down_m_s == pytest.approx(0.6)  # 0.3 m left, in 0.5 s
    above = s.on_frame(2 * DT, est(), cmd(1.0), sp(1.0), s.ceiling_m + 0.2, 3.0, HOLD)
    assert isinstance(above, VelocityNedSetpoint) and above.down_m_s == 0.0
    down = s.on_frame(3 * DT, est(), cmd(-1.0), sp(-1.0), s.ceiling_m + 0.2, 3.0, HOLD)
    assert down == sp(-1.0)  # descending is always allowed
    assert s.stats.ceiling_cuts == 2


def test_that_a_configured_ceiling_is_above_the_start() -> None:
    s = started(SupervisorConfig(max_altitude_above_start_m=5.0), ceiling=True)
    assert s.ceiling_m == pytest.approx(5.75)


def test_that_the_thrust_law_climbing_at_the_ceiling_becomes_a_velocity_setpoint() -> None:
    ctrl = ControllerConfig(law=ControlLaw.THRUST)
    s = Supervisor(SupervisorConfig(), ctrl)
    s.start(0.0, 0.75)
    s.calibrated(200.0, 3.0, 0.75)
    thrust = Command(0.0, ControlLaw.THRUST, math.nan, 0.7, Phase.FOLLOWING, 200.0, 200.0, 0.0, None)
    out = s.on_frame(0.0, est(), thrust, AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), 0.7), s.ceiling_m - 0.1, 3.0, HOLD)
    assert isinstance(out, VelocityNedSetpoint) and -out.down_m_s == pytest.approx(0.2) and out.north_m_s == 3.0


def test_that_a_limit_climb_that_does_not_lower_omega_brakes_then_hands_back() -> None:
    """Noise that reads as a close ground: the vehicle climbs at its limit, omega stays."""
    s = started()
    h0 = vision_height_m(3.0, 260.0)
    alt, t = 0.75, 0.0
    while s.guard is not Guard.BRAKING and t < 10.0:
        t += DT
        alt += 1.5 * DT
        out = s.on_frame(t, est(260.0), cmd(1.5, omega=260.0), sp(1.5), alt, 3.0, HOLD)
    assert s.guard is Guard.BRAKING and out == brake_setpoint(sp(1.5))
    assert alt - 0.75 == pytest.approx(2 * h0, abs=0.02)
    assert s.stats.unanswered_climbs == 1
    while s.hand_back_reason is None and t < 20.0:
        t += DT
        assert s.on_frame(t, est(260.0), cmd(1.5, omega=260.0), sp(1.5), alt, 0.0, HOLD) == brake_setpoint(sp(1.5))
    assert s.hand_back_reason is not None and "not answering to height" in s.hand_back_reason


def test_that_a_limit_climb_whose_omega_falls_as_v_over_h_is_fine() -> None:
    s = started()
    alt, t, ground = 0.75, 0.0, 0.0
    omega0 = 229.0
    while t < 3.0:
        t += DT
        alt += 1.5 * DT
        omega = omega0 * 0.75 / (alt - ground)  # the vision answers to height
        s.on_frame(t, est(omega), cmd(1.5, omega=omega), sp(1.5), alt, 3.0, HOLD)
    assert s.guard is Guard.NOMINAL and s.stats.unanswered_climbs == 0


def test_that_a_non_finite_setpoint_never_goes_out() -> None:
    s = started()
    bad = VelocityNedSetpoint(3.0, 0.0, math.nan, yaw_deg=0.0)
    assert s.on_frame(0.0, est(), cmd(math.nan), bad, 0.75, 3.0, HOLD) == HOLD
    assert s.stats.non_finite == 1
    assert not setpoint_finite(AttitudeSetpoint((1.0, 0.0, math.inf, 0.0), 0.5))


def test_that_a_link_not_active_is_left_alone() -> None:
    s = started()
    s.on_frame(0.0, est(), cmd(), sp(0.0), 0.75, 3.0, HOLD)
    assert s.tick(5.0, False, sp(0.0)) is None and s.hand_back_reason is None


@pytest.mark.parametrize(
    ("key", "value"),
    [("frame_timeout_s", 0.0), ("frame_timeout_s", math.nan), ("vision_lost_s", 0.1), ("max_altitude_above_start_m", -1.0),
     ("max_altitude_above_start_m", math.inf), ("unanswered_fall", 1.5)],
)  # fmt: skip
def test_that_a_bad_supervisor_config_names_its_key(key: str, value: float) -> None:
    with pytest.raises(ConfigError, match=key):
        SupervisorConfig(**{key: value})


def test_that_the_sitl_summary_reads_the_guard_codes_the_trace_writes() -> None:
    from avdm_uav.supervisor import GUARD_CODES
    from sim_bridge.summary import BRAKING_CODE

    assert GUARD_CODES[Guard.BRAKING] == BRAKING_CODE


def test_that_a_fast_thrust_law_climb_is_caught_by_its_stopping_distance() -> None:
    """A full-thrust climb at 3 m/s, 2 m under the ceiling: it would overshoot a 0.5 m margin."""
    ctrl = ControllerConfig(law=ControlLaw.THRUST)
    s = Supervisor(SupervisorConfig(max_altitude_above_start_m=4.0), ctrl)
    s.start(0.0, 0.75)
    s.calibrated(200.0, 3.0, 0.75)
    thrust = Command(0.0, ControlLaw.THRUST, math.nan, 1.0, Phase.FOLLOWING, 200.0, 200.0, 0.0, None)
    att = AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), 1.0)
    assert s.on_frame(0.0, est(), thrust, att, s.ceiling_m - 2.0, 3.0, HOLD, climb_m_s=0.5) == att
    out = s.on_frame(DT, est(), thrust, att, s.ceiling_m - 2.0, 3.0, HOLD, climb_m_s=3.0)
    assert isinstance(out, VelocityNedSetpoint) and -out.down_m_s == pytest.approx(1.5)  # the law's max climb
