"""One frame in 10 lost on the way (issue 12), in a closed-loop flight: before, every gap
restarted the model's 20-frame warm-up, so no estimate was ever valid again and the companion
handed the vehicle back. Now the model bridges the gaps: the estimates stay valid and the
flight follows the hills as one without the drops does. A seed the gap filling was never
looked at with."""

from __future__ import annotations

import numpy as np
import pytest

from avdm_uav.commands.simflight import fly_lockstep, load_flight
from sim_bridge.scenario import FaultKind
from sim_bridge.simvehicle import FAULT_BITS
from sim_bridge.summary import summarise
from tests.conftest import CONFIGS


@pytest.mark.slow
def test_that_one_frame_in_ten_dropped_costs_nothing() -> None:
    r = fly_lockstep(load_flight(CONFIGS / "scenarios" / "faults_drops.yaml", seed=11, duration_s=20.0))
    s = summarise(r)
    lost = (r.trace["camera_fault"] == FAULT_BITS[FaultKind.DROP]).sum()
    assert lost == pytest.approx(0.1 * 18.0 * 200, abs=3)  # the camera really lost one in 10 from 2 s on
    # the companion saw each gap (a frame lost last, with none after it, is no gap to see)
    assert lost - 1 <= s["faults"]["frames_dropped"] == s["faults"]["frame_gaps"] <= lost
    assert not s["crashed"] and not s["flew_away"] and s["handed_back"] is None and s["aborted"] is None
    assert s["valid_fraction"] >= 0.9  # the target; it is 100 % here
    assert s["agl_dev_p95"] < 0.2 and s["following_ratio"] < 0.3  # the hills followed (no drops: ~0.09 / 0.14)
    tr = r.trace
    delivered = (tr["camera_fault"] != FAULT_BITS[FaultKind.DROP]) & (tr["t_s"] >= s["calibrated_at_s"])
    assert np.isfinite(tr["omega_est_deg_s"][delivered]).mean() > 0.98  # an estimate for every frame that came, gaps or not
