"""The cruise around the vertical command, steady-flight detection, telemetry and rotation compensation."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import pytest

from avdm_common.errors import ConfigError
from avdm_common.setpoints import AttitudeSetpoint, VelocityNedSetpoint
from avdm_uav.control import ControlLaw, ControllerConfig, Phase, TerrainFollower, level_command
from avdm_uav.derotation import Derotator
from avdm_uav.guidance import CruiseConfig, Guidance, SteadyConfig, SteadyFlight, quaternion_from_euler
from avdm_uav.model import Estimate
from avdm_uav.telemetry import VehicleTelemetry


@dataclass
class Msg:
    name: str
    fields: dict[str, Any]

    def get_type(self) -> str:
        return self.name

    def __getattr__(self, key: str) -> Any:
        try:
            return self.fields[key]
        except KeyError:
            raise AttributeError(key) from None


def attitude(t_s: float, q_rad_s: float = 0.0, p_rad_s: float = 0.0, yaw_rad: float = 0.0) -> Msg:
    return Msg("ATTITUDE", {"time_boot_ms": round(t_s * 1000), "roll": 0.0, "pitch": 0.0, "yaw": yaw_rad,
                            "rollspeed": p_rad_s, "pitchspeed": q_rad_s, "yawspeed": 0.0})  # fmt: skip


def velocity(vn: float, ve: float, vd: float = 0.0) -> Msg:
    return Msg("LOCAL_POSITION_NED", {"vx": vn, "vy": ve, "vz": vd})


def climb(rate_m_s: float) -> Any:
    return replace(level_command(ControlLaw.CLIMB_RATE, 0.5), climb_rate_m_s=rate_m_s)


# -- guidance --------------------------------------------------------------------------------------
def test_that_the_climb_rate_law_flies_the_cruise_along_the_course_with_the_laws_climb() -> None:
    g = Guidance(CruiseConfig(3.0, 90.0), ControlLaw.CLIMB_RATE, 0.5)
    g.take_over(heading_deg=10.0)  # a configured course wins over the heading
    sp = g.setpoint(climb(0.4), VehicleTelemetry(), 1.0)
    assert isinstance(sp, VelocityNedSetpoint)
    assert sp.north_m_s == pytest.approx(0.0, abs=1e-12) and sp.east_m_s == pytest.approx(3.0)
    assert sp.down_m_s == -0.4 and sp.yaw_deg == 90.0


def test_that_a_crab_turns_the_heading_off_the_course_but_not_the_velocity() -> None:
    g = Guidance(CruiseConfig(3.0, 15.0, crab_deg=-15.0), ControlLaw.CLIMB_RATE, 0.5)
    g.take_over(heading_deg=0.0)
    sp = g.setpoint(climb(0.2), VehicleTelemetry(), 1.0)
    assert isinstance(sp, VelocityNedSetpoint)
    assert math.atan2(sp.east_m_s, sp.north_m_s) == pytest.approx(math.radians(15.0))  # the track: 15 deg
    assert math.hypot(sp.north_m_s, sp.east_m_s) == pytest.approx(3.0)
    assert sp.yaw_deg == pytest.approx(0.0)  # the nose (and the camera's image top) north
    held = g.hold(2.0)
    assert held.yaw_deg == pytest.approx(0.0) and held.down_m_s == 0.0
    with pytest.raises(ConfigError, match="crab_deg"):
        Guidance(CruiseConfig(3.0, 15.0, crab_deg=-15.0), ControlLaw.THRUST, 0.5)


def test_that_the_simulator_refuses_a_heading_its_camera_cannot_render(tmp_path: Path) -> None:
    import yaml

    from avdm_uav.commands.simflight import load_flight
    from tests.conftest import CONFIGS

    data = yaml.safe_load((CONFIGS / "scenarios" / "flat.yaml").read_text())
    data["model"] = str(CONFIGS / "avdm.yaml")
    data["companion"]["course_deg"] = 15.0  # yawed to the course: the rendered image would not turn with it
    path = tmp_path / "yawed.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match="renders a heading of 0 only"):
        load_flight(path)
    data["companion"]["crab_deg"] = -15.0  # the same track, crabwise, heading north: renderable
    path.write_text(yaml.safe_dump(data))
    assert load_flight(path).settings.settings.companion.crab_deg == -15.0


def test_that_an_auto_course_is_the_heading_at_take_over_and_north_when_unknown() -> None:
    g = Guidance(CruiseConfig(2.0, None), ControlLaw.CLIMB_RATE, 0.5)
    g.take_over(heading_deg=-30.0)
    assert g.course_deg == 330.0
    g.take_over(heading_deg=math.nan)
    assert g.course_deg == 0.0 and g.cruise_ne_m_s == (2.0, 0.0)


def test_that_the_neutral_setpoint_is_a_hover() -> None:
    assert Guidance(CruiseConfig(3.0, None), ControlLaw.CLIMB_RATE, 0.5).neutral() == VelocityNedSetpoint(0.0, 0.0, 0.0)
    assert Guidance(CruiseConfig(3.0, None), ControlLaw.THRUST, 0.4).neutral() == AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), 0.4)


def test_that_the_thrust_law_pitches_down_to_speed_up_and_keeps_its_lift_vertical() -> None:
    g = Guidance(CruiseConfig(3.0, 0.0), ControlLaw.THRUST, 0.5)
    g.take_over(0.0)
    tel = VehicleTelemetry()
    tel.on_message(velocity(1.0, 0.0), 0.0)  # slower than the cruise
    cmd = replace(level_command(ControlLaw.THRUST, 0.5), thrust_norm=0.5)
    sp = g.setpoint(cmd, tel, 0.0)
    assert isinstance(sp, AttitudeSetpoint)
    w, x, y, z = sp.q_wxyz
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    assert math.degrees(pitch) == pytest.approx(-8.0)  # 4 deg per m/s of the 2 m/s missing, nose down
    assert sp.thrust_norm == pytest.approx(0.5 / math.cos(pitch))
    tel.on_message(velocity(3.0, 1.0), 0.1)  # at speed, drifting right: roll left
    sp = g.setpoint(cmd, tel, 0.1)
    w, x, y, z = sp.q_wxyz
    assert math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)) < 0


def test_that_the_thrust_laws_tilt_is_bounded() -> None:
    g = Guidance(CruiseConfig(10.0, 0.0), ControlLaw.THRUST, 0.5)
    g.take_over(0.0)
    tel = VehicleTelemetry()
    tel.on_message(velocity(0.0, -20.0), 0.0)
    sp = g.setpoint(replace(level_command(ControlLaw.THRUST, 0.5), thrust_norm=0.9), tel, 0.0)
    assert isinstance(sp, AttitudeSetpoint) and sp.thrust_norm == 1.0
    w, x, y, z = sp.q_wxyz
    assert abs(math.degrees(math.asin(2 * (w * y - z * x)))) <= 20.0 + 1e-9


@pytest.mark.parametrize("roll, pitch, yaw", [(0.1, -0.2, 0.3), (0.0, 0.0, math.pi / 2), (-0.3, 0.25, -2.0)])
def test_that_the_quaternion_gives_back_its_euler_angles(roll: float, pitch: float, yaw: float) -> None:
    w, x, y, z = quaternion_from_euler(roll, pitch, yaw)
    assert w * w + x * x + y * y + z * z == pytest.approx(1.0)
    assert math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)) == pytest.approx(roll)
    assert math.asin(2 * (w * y - z * x)) == pytest.approx(pitch)
    assert math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)) == pytest.approx(yaw)


# -- steady flight ---------------------------------------------------------------------------------
def test_that_a_flight_is_steady_only_at_the_cruise_without_rotation_for_a_while() -> None:
    g = Guidance(CruiseConfig(3.0, 0.0), ControlLaw.CLIMB_RATE, 0.5)
    g.take_over(0.0)
    steady = SteadyFlight(SteadyConfig(speed_tolerance=0.1, max_rate_deg_s=15.0, hold_s=0.3), g)
    tel = VehicleTelemetry()
    tel.on_message(velocity(1.5, 0.0), 0.0)  # accelerating out of a hover
    assert not steady.update(tel, 0.0)
    tel.on_message(velocity(2.95, 0.0), 0.1)
    assert not steady.update(tel, 0.1) and not steady.update(tel, 0.3)
    assert steady.update(tel, 0.41)
    tel.on_message(attitude(0.5, q_rad_s=math.radians(30.0)), 0.5)  # a gust pitches it
    assert not steady.update(tel, 0.5)
    tel.on_message(attitude(0.6), 0.6)
    assert not steady.update(tel, 0.6) and steady.update(tel, 0.95)


def test_that_steady_is_entered_near_the_cruise_and_left_only_well_off_it() -> None:
    """A hysteresis on the speed: the acceleration out of a hover never counts (entered within
    10 %), a gust's excursion within 20 % does not end a steady stretch; rotation always does."""
    g = Guidance(CruiseConfig(3.0, 0.0), ControlLaw.CLIMB_RATE, 0.5)
    g.take_over(0.0)
    steady = SteadyFlight(SteadyConfig(), g)
    tel = VehicleTelemetry()
    tel.on_message(velocity(2.55, 0.0), 0.0)  # 15 % short, on the way up from a hover: not yet
    assert not steady.update(tel, 0.0) and not steady.update(tel, 0.5)
    tel.on_message(velocity(2.95, 0.0), 0.6)
    assert not steady.update(tel, 0.6) and steady.update(tel, 0.91)
    tel.on_message(velocity(2.55, 0.0), 1.0)  # a gust: 15 % short, steady still
    assert steady.update(tel, 1.0) and steady.speed_ratio == pytest.approx(0.85)
    tel.on_message(velocity(3.5, 0.0), 1.1)  # 17 % over: still
    assert steady.update(tel, 1.1)
    tel.on_message(velocity(2.3, 0.0), 1.2)  # 23 % short: left
    assert not steady.update(tel, 1.2)
    tel.on_message(velocity(2.55, 0.0), 1.3)  # and 15 % short is not enough to enter again
    assert not steady.update(tel, 1.3) and not steady.update(tel, 1.7)
    tel.on_message(velocity(3.0, 0.0), 1.8)
    assert not steady.update(tel, 1.8) and steady.update(tel, 2.1)
    tel.on_message(attitude(2.2, q_rad_s=math.radians(30.0)), 2.2)  # rotation ends it at once
    assert not steady.update(tel, 2.2)
    with pytest.raises(ConfigError, match="leave_tolerance"):
        SteadyConfig(speed_tolerance=0.2, leave_tolerance=0.1)


def test_that_the_steady_flight_gives_the_speed_along_the_course_over_the_cruise() -> None:
    """Steady within 10 % of the cruise is not at the cruise: the calibration reads its estimates
    at the cruise with this ratio. Unknown (no velocity telemetry, or after a reset) is NaN."""
    g = Guidance(CruiseConfig(3.0, 90.0), ControlLaw.CLIMB_RATE, 0.5)  # east
    g.take_over(0.0)
    steady = SteadyFlight(SteadyConfig(), g)
    tel = VehicleTelemetry()
    assert not steady.update(tel, 0.0) and math.isnan(steady.speed_ratio)
    tel.on_message(velocity(1.0, 2.85), 0.1)  # 2.85 m/s along the course, 1 m/s across it
    steady.update(tel, 0.1)
    assert steady.speed_ratio == pytest.approx(0.95)
    steady.reset()
    assert math.isnan(steady.speed_ratio)


def test_that_calibration_waits_for_a_steady_flight_and_gives_up_if_it_never_comes() -> None:
    f = TerrainFollower(ControllerConfig())
    est = Estimate(200.0, True, None, 0.5, 20.0, 1.0, None, 0)
    for k in range(400):  # 2 s unsteady: no omega_set from the transient
        assert f.update(replace(est, omega_deg_s=100.0 + k), k * 0.005, steady=False).phase is Phase.CALIBRATING
    assert math.isnan(f.omega_set_deg_s)
    k = 400
    while f.phase is Phase.CALIBRATING:
        f.update(est, k * 0.005, steady=True)
        k += 1
    assert f.omega_set_deg_s == pytest.approx(200.0) and f.calibrated_at_s >= 2.0 + 0.4 + 0.5 - 1e-9
    g = TerrainFollower(ControllerConfig())
    t = 0.0
    while g.phase is Phase.CALIBRATING and t < 20.0:
        cmd = g.update(est, t, steady=False)
        t += 0.005
    assert g.phase is Phase.ABORTED and cmd.reason == "never-steady" and t == pytest.approx(15.0, abs=0.01)


# -- telemetry and rotation compensation -----------------------------------------------------------
def test_that_the_mean_rate_over_an_interval_integrates_the_samples_up_to_its_end() -> None:
    tel = VehicleTelemetry()
    for k in range(11):  # q rises linearly 0 .. 1 rad/s over 0 .. 1 s
        tel.on_message(attitude(0.1 * k, q_rad_s=0.1 * k), 0.0)
    _, q, _ = tel.mean_rates_rad_s(0.2, 0.6)
    assert q == pytest.approx(0.4)
    _, q, _ = tel.mean_rates_rad_s(0.95, 1.05)  # after the last sample: held
    assert q == pytest.approx((0.05 * 0.975 + 0.05 * 1.0) / 0.1)
    assert tel.mean_rates_rad_s(-1.0, -0.5) is None  # before any sample
    assert tel.mean_rates_rad_s(1.5, 1.6) is None  # the telemetry stopped 0.5 s before


def test_that_broken_duplicate_and_rebooted_rate_samples_are_handled() -> None:
    tel = VehicleTelemetry()
    tel.on_message(attitude(5.0, q_rad_s=0.2), 0.0)
    tel.on_message(attitude(5.0, q_rad_s=9.0), 0.0)  # a duplicate: ignored
    tel.on_message(attitude(5.01, q_rad_s=math.nan), 0.0)  # never reaches an estimate
    assert [s.q_rad_s for s in tel.rates] == [0.2]
    tel.on_message(attitude(0.5, q_rad_s=0.1), 0.0)  # the vehicle rebooted: its clock started again
    assert [s.t_s for s in tel.rates] == [0.5]


def _est(omega: float, valid: bool = True) -> Estimate:
    return Estimate(omega if valid else math.nan, valid, None, 0.5, 20.0, 1.0, 1.0, 0)


def test_that_derotation_removes_the_pitch_rate_over_the_models_interval_up_to_the_exposure() -> None:
    tel = VehicleTelemetry()
    for k in range(200):  # 10 deg/s of pitch rate until 0.5 s, then 30 deg/s
        t = k * 0.005
        tel.on_message(attitude(t, q_rad_s=math.radians(10.0 if t < 0.5 else 30.0)), t)
    d = Derotator(tel, "body", window_s=0.05, frame_interval_s=0.005)
    out = d.apply(_est(250.0), 0.4)
    assert out.rotation_deg_s == pytest.approx(10.0) and out.omega_deg_s == pytest.approx(240.0)
    assert d.apply(_est(250.0), 0.9).omega_deg_s == pytest.approx(220.0)
    late = Derotator(tel, "body", window_s=0.05, frame_interval_s=0.005, latency_s=0.3)  # the frame was taken 0.3 s earlier
    assert late.apply(_est(250.0), 0.75).rotation_deg_s == pytest.approx(10.0)
    assert d.apply(_est(0.0, valid=False), 0.9).omega_deg_s != d.apply(_est(0.0, valid=False), 0.9).omega_deg_s  # NaN stays NaN


def test_that_a_gimbal_or_switched_off_derotation_removes_nothing_and_missing_rates_are_counted() -> None:
    tel = VehicleTelemetry()
    tel.on_message(attitude(1.0, q_rad_s=1.0), 0.0)
    assert Derotator(tel, "gimbal", 0.05, 0.005).apply(_est(200.0), 1.0).omega_deg_s == 200.0
    assert Derotator(tel, "body", 0.05, 0.005, enabled=False).apply(_est(200.0), 1.0).omega_deg_s == 200.0
    d = Derotator(VehicleTelemetry(), "body", 0.05, 0.005)
    out = d.apply(_est(200.0), 1.0)
    assert out.omega_deg_s == 200.0 and math.isnan(out.rotation_deg_s) and d.missing == 1
    with pytest.raises(ValueError, match="mount"):
        Derotator(tel, "tripod", 0.05, 0.005)


def test_that_fly_takes_the_cruise_and_the_course_from_the_command_line() -> None:
    from avdm_uav.cli import build_parser

    args = build_parser().parse_args(["fly", "--connect", "udpin:127.0.0.1:1", "--camera", "x", "--cruise-m-s", "2.5",
                                      "--course-deg", "auto", "--no-derotation"])  # fmt: skip
    assert (args.cruise_m_s, args.course_deg, args.no_derotation) == (2.5, "auto", True)
    assert build_parser().parse_args(["fly", "--connect", "u", "--camera", "x", "--course-deg", "270"]).course_deg == 270.0
    with pytest.raises(SystemExit):
        build_parser().parse_args(["fly", "--connect", "u", "--camera", "x", "--course-deg", "west"])


def test_that_the_region_of_interest_follows_the_nadir_of_a_pitched_body_fixed_camera() -> None:
    import numpy as np

    from avdm_common.camera import CameraGeometry
    from avdm_uav.companion import CentreCrop, NadirRows

    body, gimbal = CameraGeometry(), CameraGeometry(mount="gimbal", tilt_deg=4.0)
    assert NadirRows(body).offset_rows(math.radians(-5.2)) == -3  # nose down: it looks back, the nadir is ahead
    assert NadirRows(body).offset_rows(math.radians(3.0)) == 2 and NadirRows(body).offset_rows(math.nan) == 0
    assert NadirRows(gimbal).offset_rows(math.radians(-20.0)) == 2  # a gimbal holds it level: only the tilt
    crop = CentreCrop((66, 60), (30, 60), -3)
    frame = np.arange(66 * 60, dtype=np.uint8).reshape(66, 60)
    assert crop.rows == slice(15, 45) and np.array_equal(crop(frame), frame[15:45])
    assert CentreCrop((66, 60), (30, 60), 99).rows == slice(36, 66)  # kept inside the frame


def test_that_moving_the_region_of_interest_restarts_the_model() -> None:
    from avdm_common.camera import CameraGeometry
    from avdm_uav.companion import Companion, CompanionConfig
    from avdm_uav.settings import load_settings
    from tests.conftest import CONFIGS

    loaded = load_settings(CONFIGS / "scenarios" / "flat.yaml")
    s = loaded.settings
    comp = Companion.build(loaded.model, CompanionConfig(), s.controller, CameraGeometry())
    import numpy as np

    rng = np.random.default_rng(0)
    for k in range(40):
        est, _ = comp.on_frame((rng.random((66, 60)) * 255).astype(np.uint8), (k + 1) / 200)
    assert est.reason is None or str(est.reason) != "warming-up"
    assert comp.recentre(-2) and comp.roi_row_offset == -2 and not comp.recentre(-2)
    est, _ = comp.on_frame((rng.random((66, 60)) * 255).astype(np.uint8), 41 / 200)
    assert str(est.reason) == "warming-up" and est.roi_row_offset == -2  # new rows: the delay lines start again
