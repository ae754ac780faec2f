"""A lockstep flight with ``optical_flow: px4``: the OPTICAL_FLOW_RAD the vehicle receives against
the simulator's truth on both axes (real JSBSim, camera, model and cross-track decode, and
pymavlink's encoding on the in-memory link), flying 15 deg off the track crabwise (heading north,
as the simulator's camera renders it) so that the camera sees lateral motion."""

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


COURSE_DEG = 15.0  # the cruise's course off the track, flown crabwise: the body-fixed camera sees lateral motion


def _scenario(tmp_path: Path) -> Path:
    data = yaml.safe_load((CONFIGS / "scenarios" / "natural_flat.yaml").read_text())
    data["model"] = str(CONFIGS / "avdm.yaml")
    data["companion"]["optical_flow"] = "px4"
    data["companion"]["course_deg"] = COURSE_DEG  # 3 m/s at 15 deg: vy = 0.78 m/s, -vy/h = -1.0 rad/s at 0.75 m
    data["companion"]["crab_deg"] = -COURSE_DEG  # heading north: body and world axes agree
    path = tmp_path / "natural_flat_flow.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _span_mean(t: np.ndarray, x: np.ndarray, at_s: float) -> float:
    sel = (t > at_s - SPAN_S - 1e-9) & (t <= at_s + 1e-9)
    return float(np.mean(x[sel]))


@pytest.mark.slow
def test_that_the_flow_the_vehicle_receives_matches_the_truth_on_both_axes(tmp_path: Path) -> None:
    got: list[OpticalFlowRad] = []

    def listen(msg: MavMessage) -> None:
        value = from_msg(msg)
        if isinstance(value, OpticalFlowRad):
            got.append(value)

    r = fly_lockstep(load_flight(_scenario(tmp_path), duration_s=8.0), on_vehicle_message=listen)
    assert not r.crashed and r.aborted is None
    tr = r.trace
    assert len(got) > 0.9 * len(tr["t_s"])  # one a frame (the first ones before the vehicle was heard are dropped)
    for m in got:  # nothing non-finite, ever
        assert all(math.isfinite(v) for v in (m.integrated_x, m.integrated_y, m.integrated_xgyro, m.integrated_ygyro))
        assert m.integration_time_us > 0 and 0 <= m.quality <= 255
    t = tr["t_s"]
    rad = math.pi / 180.0
    rows = []
    for m in got:
        at = m.time_usec / 1e6  # the frame's exposure on the vehicle's clock (lockstep: the simulation's)
        if at < 4.0:  # the cruise, once steady
            continue
        dt = m.integration_time_us / 1e6
        p, q = _span_mean(t, tr["roll_rate_deg_s"] * rad, at), _span_mean(t, tr["pitch_rate_deg_s"] * rad, at)
        vx_h, vy_h = _span_mean(t, tr["vx_m_s"] / tr["agl_m"], at), _span_mean(t, tr["vy_m_s"] / tr["agl_m"], at)
        rows.append((m.quality, m.integrated_x / dt, m.integrated_y / dt, m.integrated_xgyro / dt, m.integrated_ygyro / dt,
                     -vy_h, vx_h, p, q))  # fmt: skip
    a = np.array(rows)
    assert len(a) > 400
    measured = a[:, 0] > 0
    assert measured.mean() > 0.9  # both axes measured over the 1/f ground (measured: every message)
    a = a[measured]
    fx, fy, gx, gy, tx, ty, p, q = (a[:, k] for k in range(1, 9))
    assert np.median(tx) < -0.8  # the flight really is sideways: -vy/h about -1 rad/s
    # the lateral flow against -vy/h + p (docs/FLOW-SENSOR.md: measured median -11 %, p90 of |error| 0.2 rad/s)
    assert np.all(np.sign(fx) == np.sign(tx + p))  # flying right: negative integrated_x, always
    rel_x = fx / (tx + p) - 1.0
    print(
        f"lateral flow/truth - 1: median {np.median(rel_x):+.3f}; |error| p90 {np.percentile(np.abs(fx - tx - p), 90):.3f} rad/s"
    )
    assert abs(np.median(rel_x)) < 0.2 and np.percentile(np.abs(fx - tx - p), 90) < 0.35
    # the along-track flow against v/h + q (measured: median -10 %, the model's own reading over this ground)
    rel_y = np.abs(fy / (ty + q) - 1.0)
    print(f"along flow/truth - 1: median {np.median(fy / (ty + q) - 1):+.3f}, |.| p90 {np.percentile(rel_y, 90):.3f}")
    assert np.all(fy > 0) and np.median(rel_y) < 0.15 and np.percentile(rel_y, 90) < 0.2
    # the gyro integrals: the body rates the vehicle reported, over the same span (ATTITUDE at 100 Hz)
    assert np.percentile(np.abs(gy - q), 90) < 0.02 and np.percentile(np.abs(gx - p), 90) < 0.02  # rad/s
    # what PX4 fuses, (flow - gyro) / time: the translation alone, on both axes
    assert abs(np.median((fx - gx) / tx - 1.0)) < 0.2 and abs(np.median((fy - gy) / ty - 1.0)) < 0.15
    assert r.extra["optical_flow"]["messages"] >= len(got)
