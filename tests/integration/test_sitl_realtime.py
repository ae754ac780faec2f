"""``avdm-uav sitl --realtime``: simulator and companion as two processes over loopback."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from avdm_uav.cli import main
from tests.integration.simproc import HILLS

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("backend", ["pymavlink", "mavsdk"])
def test_that_a_realtime_flight_gives_the_lockstep_outputs_without_losing_frames(tmp_path: Path, backend: str) -> None:
    assert main(["sitl", str(HILLS), "--out", str(tmp_path), "--realtime", "--duration", "6", "--backend", backend]) == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["mode"] == "realtime" and not s["crashed"] and s["aborted"] is None
    assert s["frames"] == 1200 and s["frames_dropped"] == 0 and s["frames_processed"] == 1200
    assert s["setpoints_applied"] > 100
    assert s["vertical_limits_m_s"] == [3.0, 1.5]  # PX4's MPC_Z_VEL_MAX_UP / _DN, read over the wire by either backend
    assert s["latency_p99_ms"] is not None and s["latency_median_ms"] < 5.0
    rows = list(csv.DictReader((tmp_path / "trace.csv").open()))
    assert len(rows) == 1200 and all(r["omega_true_deg_s"] for r in rows)
    assert (tmp_path / "flight.png").read_bytes()[:4] == b"\x89PNG"
