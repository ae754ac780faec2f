"""The flight log of a real ``avdm-uav fly`` against ``avdm-sim serve`` over loopback MAVLink:
every channel as Foxglove reads it, and the vehicle's track (/vehicle/fix, /vehicle/pose) made
from the telemetry the companion received."""

from __future__ import annotations

from pathlib import Path

import pytest

from avdm_uav.commands import fly
from avdm_uav.flightlog import FIX_TOPIC, POSE_TOPIC, read_flight
from tests.foxglove_rules import check_flight_log
from tests.integration.simproc import FLAT, serve

pytestmark = pytest.mark.slow


def test_that_fly_records_the_track_foxglove_shows(tmp_path: Path) -> None:
    with serve(tmp_path, scenario=FLAT, duration=4.0) as sim:
        opts = fly.FlyOptions(connect=f"udpin:127.0.0.1:{sim.udp}", camera=sim.frames, config=FLAT, duration_s=20.0,
                              out=tmp_path / "companion", quiet=True, connect_timeout_s=10.0)  # fmt: skip
        summary = fly.run(opts).summary
        sim.process.wait(timeout=30)
    assert summary["recording"]["ok"] and summary["recording"]["messages_not_recorded"] == 0
    path = tmp_path / "companion" / "flight.mcap"
    check_flight_log(path, duration_s=3.0)
    log = read_flight(path)
    assert log.schemas[FIX_TOPIC] == "foxglove.LocationFix" and log.schemas[POSE_TOPIC] == "foxglove.PoseInFrame"
    assert log.fixes[0]["latitude"] == pytest.approx(47.397742, abs=1e-4)  # the simulator's home
    assert summary["recording"]["counts"][FIX_TOPIC] == len(log.fixes) == len(log.mavlink["GLOBAL_POSITION_INT"])
