"""The companion as an optical-flow sensor: the message fields, their signs and their wire."""

from __future__ import annotations

import dataclasses
import math

import pytest

from avdm_common import mavwire as mw
from avdm_common.camera import BODY, GIMBAL, CameraGeometry
from avdm_common.errors import ConfigError
from avdm_common.flowmsgs import OpticalFlow, OpticalFlowRad, from_msg, to_msg
from avdm_common.setpoints import VelocityNedSetpoint
from avdm_uav.companion import CompanionConfig
from avdm_uav.control import ControlLaw
from avdm_uav.flowsensor import DEG, FlowIntegrator, FlowOutput, FlowSensor, flow_frame, optical_flow, optical_flow_rad
from avdm_uav.link.session import OffboardSession, SessionConfig
from avdm_uav.model import Estimate, Invalid
from avdm_uav.settings import CompanionSettings
from avdm_uav.telemetry import VehicleTelemetry

DT = 0.005  # one frame at 200 Hz
SPAN = 0.055  # the model's window plus a frame


def est(omega_deg_s: float, confidence: float = 0.8, rotation_deg_s: float = math.nan) -> Estimate:
    return Estimate(omega_deg_s, True, None, 0.8, 20.0, 1.0, 0.0, 0, rotation_deg_s=rotation_deg_s, confidence=confidence)


def telemetry(p: float, q: float, r: float, until_s: float = 1.0) -> VehicleTelemetry:
    tel = VehicleTelemetry()
    for k in range(int(until_s * 100) + 1):
        tel.on_message(mw.attitude(k * 10, 0.0, 0.0, 0.0, p, q, r), 0.0)
    return tel


def sensor(
    tel: VehicleTelemetry, mount: str = BODY, output: FlowOutput = FlowOutput.PX4, rate_hz: float | None = None
) -> FlowSensor:
    return FlowSensor(output, tel, mount, SPAN, DT, 2.0, rate_hz)


def one(s: FlowSensor, e: Estimate, t_s: float, cross_deg_s: float = 0.0, cross_conf: float = 1.0) -> OpticalFlowRad:
    out = s.on_frame(e, t_s, cross_deg_s, cross_conf)
    assert len(out) == 1 and isinstance(out[0], OpticalFlowRad)
    return out[0]


def test_that_forward_motion_gives_positive_integrated_y_equal_to_the_estimate_times_the_interval() -> None:
    s = sensor(telemetry(0.0, 0.0, 0.0))
    one(s, est(229.0), 0.5 - DT)
    m = one(s, est(229.0), 0.5)
    assert m.integration_time_us == 5000
    assert m.integrated_y == pytest.approx(229.0 * DEG * DT, rel=1e-9) and m.integrated_y > 0
    assert m.integrated_x == 0.0  # measured zero lateral motion
    assert (m.integrated_xgyro, m.integrated_ygyro, m.integrated_zgyro) == (0.0, 0.0, 0.0)
    assert m.quality == round(255 * 0.8) and m.distance < 0 and m.time_usec == 500_000


def test_that_motion_to_the_right_gives_negative_integrated_x() -> None:
    # flying along +Y moves the ground toward decreasing column index: cross image motion < 0
    m = one(sensor(telemetry(0.0, 0.0, 0.0)), est(10.0), 0.5, cross_deg_s=-120.0)
    assert m.integrated_x == pytest.approx(-120.0 * DEG * DT, rel=1e-9) and m.integrated_x < 0


def test_that_in_pure_pitch_the_flow_equals_the_gyro_integral() -> None:
    q = 0.6  # rad/s nose up: the image moves as in forward flight, at q
    s = sensor(telemetry(0.0, q, 0.0))
    derotated = est(0.0, rotation_deg_s=q / DEG)  # the companion removed q: no translation left
    m = one(s, derotated, 0.5)
    assert m.integrated_ygyro == pytest.approx(q * DT, rel=1e-9)
    assert m.integrated_y == pytest.approx(m.integrated_ygyro, rel=1e-9)  # raw flow, rotation included
    assert (m.integrated_y - m.integrated_ygyro) / DT == pytest.approx(0.0, abs=1e-9)  # what PX4 fuses: no motion


def test_that_in_pure_roll_the_flow_equals_the_gyro_integral() -> None:
    p = -0.4  # rad/s, left side down: the image moves toward decreasing column at |p|
    m = one(sensor(telemetry(p, 0.0, 0.1)), est(0.0, rotation_deg_s=0.0), 0.5, cross_deg_s=p / DEG)
    assert m.integrated_xgyro == pytest.approx(p * DT, rel=1e-9) and m.integrated_zgyro == pytest.approx(0.1 * DT)
    assert m.integrated_x == pytest.approx(m.integrated_xgyro, rel=1e-9)


def test_that_an_estimate_without_derotation_is_sent_as_it_is_and_a_gimbal_adds_the_rates() -> None:
    q = 0.3
    raw = one(sensor(telemetry(0.0, q, 0.0)), est(100.0), 0.5)  # no derotator: the raw estimate
    assert raw.integrated_y == pytest.approx(100.0 * DEG * DT)
    held = one(sensor(telemetry(0.0, q, 0.0), mount=GIMBAL), est(100.0, rotation_deg_s=0.0), 0.5)
    assert held.integrated_y == pytest.approx((100.0 * DEG + q) * DT)  # the autopilot subtracts q again
    assert (held.integrated_y - held.integrated_ygyro) / DT == pytest.approx(100.0 * DEG)


def test_that_the_gyro_integrals_are_the_rates_over_the_interval_and_at_a_rate_the_frames_sum() -> None:
    s = sensor(telemetry(0.1, -0.2, 0.3), rate_hz=50.0)
    outs = [s.on_frame(est(200.0, rotation_deg_s=-0.2 / DEG), 0.5 + k * DT, 0.0, 1.0) for k in range(9)]
    sent = [m for o in outs for m in o]
    assert [len(o) for o in outs] == [0, 0, 0, 1, 0, 0, 0, 1, 0]  # 200 Hz frames, 50 Hz messages
    m = sent[1]
    assert isinstance(m, OpticalFlowRad) and m.integration_time_us == 20_000
    T = 0.02
    assert (m.integrated_xgyro, m.integrated_ygyro, m.integrated_zgyro) == pytest.approx((0.1 * T, -0.2 * T, 0.3 * T))
    assert m.integrated_y == pytest.approx((200.0 * DEG - 0.2) * T)  # raw: translation + rotation


def test_that_the_lateral_axis_unmeasured_or_an_invalid_estimate_gives_quality_0_and_nothing_non_finite() -> None:
    tel = telemetry(0.0, 0.0, 0.0)
    unknown = one(sensor(tel), est(229.0), 0.5, cross_deg_s=math.nan)
    assert unknown.quality == 0 and unknown.integrated_x == 0.0  # not a measurement of 0: quality 0
    assert unknown.integrated_y == pytest.approx(229.0 * DEG * DT)  # the along-track flow, for the logs
    bad = Estimate.invalid(Invalid.NO_MOTION, 3, 0.5)
    for e, cross in ((bad, 0.0), (est(math.nan), math.nan), (bad, math.inf)):
        m = one(sensor(tel), e, 0.5, cross_deg_s=cross)
        assert m.quality == 0
        assert all(math.isfinite(v) for v in dataclasses.astuple(m))
    no_rates = one(sensor(VehicleTelemetry()), est(229.0), 0.5)  # PX4 needs the gyro integrals: none heard
    assert no_rates.quality == 0 and all(math.isfinite(v) for v in dataclasses.astuple(no_rates))


def test_that_quality_follows_the_lower_confidence_of_the_two_axes() -> None:
    tel = telemetry(0.0, 0.0, 0.0)
    assert one(sensor(tel), est(229.0, confidence=1.0), 0.5, 5.0, 0.5).quality == 128
    assert one(sensor(tel), est(229.0, confidence=0.3), 0.5, 5.0, 0.9).quality == 76
    f = flow_frame(est(229.0, confidence=0.5), 0.0, 1.0, (0.0, 0.0, 0.0), BODY, 0.5, DT)
    it = FlowIntegrator(None)
    assert it.add(f) is not None and optical_flow_rad(FlowIntegrator(None).add(f)).quality == 128  # type: ignore[arg-type]


def test_that_half_an_interval_invalid_halves_the_quality_and_integrates_the_valid_frames_only() -> None:
    it = FlowIntegrator(100.0)  # two frames a message
    good = flow_frame(est(100.0, confidence=1.0), 0.0, 1.0, (0.0, 0.0, 0.0), BODY, 0.5, DT)
    bad = flow_frame(Estimate.invalid(Invalid.NO_MOTION, 0, 0.5), 0.0, 1.0, (0.0, 0.0, 0.0), BODY, 0.505, DT)
    assert it.add(good) is None
    iv = it.add(bad)
    assert iv is not None and iv.integration_s == pytest.approx(DT) and iv.quality == 128
    assert iv.integrated_y_rad == pytest.approx(100.0 * DEG * DT)


def test_that_the_ardupilot_message_carries_rates_in_rad_s_with_the_same_signs() -> None:
    s = sensor(telemetry(0.0, 0.0, 0.0), output=FlowOutput.ARDUPILOT)
    (m,) = s.on_frame(est(229.0, confidence=1.0), 0.5, -50.0, 1.0)
    assert isinstance(m, OpticalFlow)
    assert m.flow_rate_y == pytest.approx(229.0 * DEG) and m.flow_rate_x == pytest.approx(-50.0 * DEG)
    assert m.flow_y == round(229.0 * DT / 2.0 * 10) and m.flow_x == round(-50.0 * DT / 2.0 * 10)  # dezi-pixels
    assert m.quality == 255 and m.ground_distance < 0


def test_that_the_messages_survive_the_wire() -> None:
    iv = FlowIntegrator(None).add(flow_frame(est(229.0), 12.0, 0.9, (0.01, 0.02, -0.03), BODY, 3.25, DT))
    assert iv is not None
    a, b = mw.Wire(255, 191), mw.Wire(1, 1)
    for value in (optical_flow_rad(iv), optical_flow(iv, 2.0)):
        (back,) = b.parse(a.pack(to_msg(value)))
        got = from_msg(back)
        assert got is not None and type(got) is type(value)
        for k, v in dataclasses.asdict(value).items():
            assert getattr(got, k) == pytest.approx(v, rel=1e-6, abs=1e-9), k
    assert from_msg(mw.attitude(0, 0, 0, 0, 0, 0, 0)) is None


def test_that_the_option_reads_a_bare_off_and_refuses_a_tilted_camera_and_unknown_values() -> None:
    assert CompanionConfig(optical_flow=False).optical_flow is FlowOutput.OFF  # YAML's bare `off`
    assert CompanionConfig(optical_flow="ardupilot").optical_flow is FlowOutput.ARDUPILOT
    with pytest.raises(ConfigError, match="optical_flow: must be px4, ardupilot or off"):
        CompanionConfig(optical_flow="px5")
    with pytest.raises(ConfigError, match="optical_flow_rate_hz"):
        CompanionConfig(optical_flow_rate_hz=-1.0)
    with pytest.raises(ConfigError, match="straight down"):
        CompanionSettings(camera=CameraGeometry(tilt_deg=10.0), companion=CompanionConfig(optical_flow="px4"))


def test_that_the_session_sends_flow_once_a_vehicle_is_adopted_and_drops_it_before() -> None:
    s = OffboardSession(SessionConfig(), ControlLaw.CLIMB_RATE, VelocityNedSetpoint(0.0, 0.0, 0.0))
    flow = to_msg(OpticalFlowRad(0, 5000, 0.01, 0.02, 0.0, 0.0, 0.0, 200))
    s.send_sensor(flow)
    assert s.counters["sensor_messages_dropped"] == 1 and not [m for m in s.tick(0.0) if m.get_type() == "OPTICAL_FLOW_RAD"]
    wire = mw.Wire(1, 1)
    (hb,) = wire.parse(wire.pack(mw.heartbeat(mw.MAV_TYPE_QUADROTOR, mw.MAV_AUTOPILOT_PX4, 0, 0, mw.MAV_STATE_STANDBY)))
    s.handle(hb, 0.1)
    s.send_sensor(flow)
    assert [m.get_type() for m in s.tick(0.2)].count("OPTICAL_FLOW_RAD") == 1 and s.sensor_messages_sent == 1
    assert not [m for m in s.tick(0.3) if m.get_type() == "OPTICAL_FLOW_RAD"]  # sent once


def test_that_a_measured_lateral_axis_sends_the_decoded_components_and_the_lower_quality() -> None:
    # the cross-track decode's along-track component replaces the estimate's (which reads the 2-D magnitude)
    f = flow_frame(est(240.0, confidence=0.9), -60.0, 0.6, (0.0, 0.0, 0.0), BODY, 0.5, DT, along_raw_deg_s=232.0)
    assert f.flow_y_rad_s == pytest.approx(232.0 * DEG) and f.flow_x_rad_s == pytest.approx(-60.0 * DEG)
    assert f.quality == pytest.approx(0.6) and f.valid
    unknown = flow_frame(est(240.0, confidence=0.9), math.nan, 0.0, (0.0, 0.0, 0.0), BODY, 0.5, DT, along_raw_deg_s=232.0)
    assert unknown.flow_y_rad_s == pytest.approx(240.0 * DEG) and unknown.quality == 0.0  # the estimate's, for the logs


def _companion_messages(angle_deg: float, rates_rad_s: tuple[float, float, float]) -> list[OpticalFlowRad]:
    """The companion (Companion.build with optical_flow px4) over a 1/f texture drifting at ``angle_deg``
    (from the track toward increasing column) at 230 deg/s, the vehicle reporting ``rates_rad_s``."""
    import numpy as np

    from avdm_uav.companion import Companion
    from avdm_uav.control import ControllerConfig
    from avdm_uav.model import AVDMConfig
    from avdm_uav.stimuli import Eye, Texture, TextureKind, texture_frames
    from tests.conftest import CONFIGS

    camera = CameraGeometry()
    tel = telemetry(*rates_rad_s, until_s=2.0)
    c = Companion.build(AVDMConfig.from_yaml(CONFIGS / "avdm.yaml"), CompanionConfig(optical_flow="px4"), ControllerConfig(),
                        camera, telemetry=tel)  # fmt: skip
    assert c.flow is not None and c.flow.crosstrack is not None and c.flow.crosstrack.along is c.detector  # shared
    eye = Eye(rows=camera.rows, cols=camera.cols)
    tex = Texture(TextureKind.PINK, 230.0, seed=7, angle_deg=angle_deg, tile_rows=512, tile_cols=512)
    frames = np.clip(texture_frames(tex, eye, 80) + np.random.default_rng(0).normal(0, 0.01, (80, *camera.shape)), 0, 1)
    out = []
    for k, frame in enumerate((frames * 255).astype(np.uint8)):
        c.on_frame(frame, 1.0 + k * DT)
        out += [m for m in c.flow_out if isinstance(m, OpticalFlowRad)]
    return out[40:]


def test_that_the_companion_flying_right_sends_a_measured_negative_integrated_x() -> None:
    # flying forward and to the right: the ground moves toward increasing row and decreasing column
    msgs = _companion_messages(-20.0, (0.0, 0.0, 0.0))
    assert all(m.quality > 0 for m in msgs)
    x = [m.integrated_x / (m.integration_time_us * 1e-6) / DEG for m in msgs]
    y = [m.integrated_y / (m.integration_time_us * 1e-6) / DEG for m in msgs]
    assert all(v < 0 for v in x) and all(v > 0 for v in y)
    assert sorted(x)[len(x) // 2] == pytest.approx(-230.0 * math.sin(math.radians(20.0)), abs=0.06 * 230.0)
    assert sorted(y)[len(y) // 2] == pytest.approx(230.0 * math.cos(math.radians(20.0)), abs=0.1 * 230.0)


def test_that_a_roll_right_side_down_gives_integrated_x_equal_to_its_gyro_integral() -> None:
    # a roll rate p > 0 moves the image toward increasing column at p (as flying left would); the
    # vehicle's rates say so, and what PX4 fuses, (flow - gyro), is the forward translation only
    p = 40.0 * DEG
    msgs = _companion_messages(math.degrees(math.atan2(40.0, 226.5)), (p, 0.0, 0.0))  # 226.5 forward, 40 across
    assert all(m.quality > 0 for m in msgs)
    fused_x = [(m.integrated_x - m.integrated_xgyro) / (m.integration_time_us * 1e-6) for m in msgs]
    assert all(m.integrated_x > 0 and m.integrated_xgyro == pytest.approx(p * m.integration_time_us * 1e-6) for m in msgs)
    assert abs(sorted(fused_x)[len(fused_x) // 2]) < 0.06 * 230.0 * DEG
