"""A lockstep flight with ``optical_flow: px4``: the OPTICAL_FLOW_RAD the vehicle receives against
the simulator's truth (real JSBSim, camera, model, and pymavlink's encoding on the in-memory link)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from avdm_common.flowmsgs import OpticalFlowRad, from_msg
from avdm_common.mavwire import MavMessage
from avdm_uav.commands.simflight import fly_lockstep, load_flight
from tests.conftest import CONFIGS

SPAN_S = 0.055  # the interval one estimate (and its gyro integral) spans: the model's window plus a frame


def _scenario(tmp_path: Path) -> Path:
    data = yaml.safe_load((CONFIGS / "scenarios" / "natural_flat.yaml").read_text())
    data["model"] = str(CONFIGS / "avdm.yaml")
    data["companion"]["optical_flow"] = "px4"
    path = tmp_path / "natural_flat_flow.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _span_mean(t: np.ndarray, x: np.ndarray, at_s: float) -> float:
    sel = (t > at_s - SPAN_S - 1e-9) & (t <= at_s + 1e-9)
    return float(np.mean(x[sel]))


@pytest.mark.slow
def test_that_the_flow_the_vehicle_receives_matches_v_over_h_plus_the_body_rotation(tmp_path: Path) -> None:
    got: list[OpticalFlowRad] = []

    def listen(msg: MavMessage) -> None:
        value = from_msg(msg)
        if isinstance(value, OpticalFlowRad):
            got.append(value)

    r = fly_lockstep(load_flight(_scenario(tmp_path), duration_s=8.0), on_vehicle_message=listen)
    assert not r.crashed and r.aborted is None
    tr = r.trace
    assert len(got) > 0.9 * len(tr["t_s"])  # one a frame (the first ones before the vehicle was heard are dropped)
    for m in got:  # nothing non-finite, ever; the lateral axis is not measured: quality 0, integrated_x 0
        assert all(math.isfinite(v) for v in (m.integrated_x, m.integrated_y, m.integrated_xgyro, m.integrated_ygyro))
        assert m.quality == 0 and m.integrated_x == 0.0 and m.integration_time_us > 0
    t = tr["t_s"]
    rad = math.pi / 180.0
    flow, gyro, trans_truth, raw_truth, q_truth = [], [], [], [], []
    for m in got:
        at = m.time_usec / 1e6  # the frame's exposure on the vehicle's clock (lockstep: the simulation's)
        if at < 4.0 or m.integrated_y == 0.0:  # the cruise, once steady; measured frames only
            continue
        dt = m.integration_time_us / 1e6
        flow.append(m.integrated_y / dt)
        gyro.append(m.integrated_ygyro / dt)
        v_over_h = _span_mean(t, tr["vx_m_s"] / tr["agl_m"], at)
        q = _span_mean(t, tr["pitch_rate_deg_s"] * rad, at)
        trans_truth.append(v_over_h)
        raw_truth.append(v_over_h + q)
        q_truth.append(q)
    flow_a, gyro_a = np.array(flow), np.array(gyro)
    raw_a, trans_a, q_a = np.array(raw_truth), np.array(trans_truth), np.array(q_truth)
    assert len(flow_a) > 400
    assert np.all(np.sign(flow_a) == np.sign(raw_a))  # forward flight: positive integrated_y, always
    # the raw flow against v/h plus the pitch rate: the model's accuracy over this ground (measured:
    # median 8 % off, docs/FLOW-SENSOR.md), within 12 % (median) and 20 % (p90)
    rel = np.abs(flow_a / raw_a - 1.0)
    print(f"flow/truth - 1: median {np.median(flow_a / raw_a - 1):+.3f}, |.| p90 {np.percentile(rel, 90):.3f}")
    assert np.median(rel) < 0.12 and np.percentile(rel, 90) < 0.2
    # and exactly the companion's own estimate with its rotation put back, times the interval
    est = (tr["omega_est_deg_s"] + np.nan_to_num(tr["rotation_deg_s"])) * rad
    for m in got[-200:]:
        k = int(np.argmin(np.abs(t - m.time_usec / 1e6)))
        if m.integrated_y != 0.0:
            assert m.integrated_y / (m.integration_time_us / 1e6) == pytest.approx(est[k], rel=1e-5)
    # the gyro integrals: the body rate the vehicle reported, over the same span (ATTITUDE at 100 Hz)
    assert np.percentile(np.abs(gyro_a - q_a), 90) < 0.02  # rad/s
    # what PX4 fuses, (flow - gyro) / time: the translation alone
    rel_t = np.abs((flow_a - gyro_a) / trans_a - 1.0)
    print(f"(flow - gyro)/(v/h) - 1: median {np.median((flow_a - gyro_a) / trans_a - 1):+.3f}")
    assert np.median(rel_t) < 0.12
    assert r.extra["optical_flow"]["messages"] >= len(got)
