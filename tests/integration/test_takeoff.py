"""Take-off and landing (issue 11 item 11): ``fly --arm`` on a landed vehicle takes off to the
configured height, waits until airborne and steady, then calibrates (never on the ground);
``--land`` lands at the end, and a landed, disarmed vehicle is no crash."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from avdm_uav.commands import fly
from avdm_uav.commands.simflight import fly_lockstep, load_flight
from sim_bridge.serve import load_truth
from sim_bridge.summary import summarise
from tests.conftest import CONFIGS
from tests.integration.simproc import serve

pytestmark = pytest.mark.slow
GROUND = CONFIGS / "scenarios" / "ground_start.yaml"


def test_that_a_landed_vehicle_takes_off_then_calibrates_in_the_cruise() -> None:
    r = fly_lockstep(load_flight(GROUND, seed=6, duration_s=22.0))
    s = summarise(r)
    assert not s["crashed"] and s["aborted"] is None and not s["flew_away"]
    tr = r.trace
    assert tr["agl_m"][0] < 0.05  # it started on the ground
    at_cal = float(np.interp(r.calibrated_at_s, tr["t_s"], tr["agl_m"]))
    assert 0.65 < at_cal < 0.9  # calibrated at the take-off height (0.75 m), not on the ground
    assert float(np.interp(r.calibrated_at_s, tr["t_s"], tr["vx_m_s"])) > 2.7  # ... and in the cruise
    assert s["omega_set_deg_s"] < 300  # v / h at 0.75 m and 3 m/s is 229 deg/s: not the decoder's ceiling
    assert s["agl_dev_p95"] < 0.2


def test_that_fly_arm_takes_off_and_land_lands_a_real_vehicle(tmp_path: Path) -> None:
    with serve(tmp_path, "--ground-start", duration=34.0, wait=20.0) as sim:
        opts = fly.FlyOptions(connect=f"udpin:127.0.0.1:{sim.udp}", camera=sim.frames, config=GROUND, duration_s=24.0,
                              out=tmp_path / "companion", quiet=True, arm=True, land=True)  # fmt: skip
        s = fly.run(opts).summary
        sim.process.wait(timeout=40)
    served = json.loads((sim.out / "serve_summary.json").read_text())
    assert not served["crashed"]
    assert s["omega_set_deg_s"] is not None and 150 < s["omega_set_deg_s"] < 300
    truth = load_truth(sim.out / "truth.npz")
    assert float(np.max(truth["agl_m"])) > 0.6  # it flew
    assert served["landed_at_end"] and not served["armed_at_end"]  # landed and auto-disarmed
    assert any("LAND" in e for e in served["events"])
