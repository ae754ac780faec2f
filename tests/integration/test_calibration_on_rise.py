"""Rising ground while calibrating, flown (docs/SAFETY.md, "Calibrating over rising ground"):
the mountain with a short lead-in and a calibration no window satisfies, so the first rise comes
while the controller still flies level. With the rule the controller is calibrated on the level
flight so far when the ground has risen a third of the height, and follows; without it the level
flight goes on into the slope. The recorded flight replays its commands exactly, from its event."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from avdm_uav.commands import sitl
from avdm_uav.companion import CALIBRATED_ON_RISE
from avdm_uav.flightlog import read_flight
from avdm_uav.replay import ReplayFrames, model_from_log, replay
from tests.conftest import CONFIGS

pytestmark = pytest.mark.slow

FLIGHT_S = 12.0


def _scenario(tmp_path: Path, rule: bool) -> Path:
    text = (CONFIGS / "scenarios" / "mountain.yaml").read_text()
    text = text.replace("model: ../avdm.yaml", f"model: {CONFIGS / 'avdm.yaml'}")
    text = text.replace("  lead_in_m: 12.0", "  lead_in_m: 9.0", 1)  # the first rise about 1.5 s into the calibration
    text = text.replace("    max_s: 5.0", "    max_s: 5.0\n    max_spread: 0.001\n    max_drift: 0.001", 1)  # no window is steady
    assert "lead_in_m: 9.0" in text and text.count("max_spread: 0.001") == 1
    if not rule:
        text += "\nsupervisor:\n  calibrate_on_rise: false\n"
    path = tmp_path / f"mountain_rise_{'on' if rule else 'off'}.yaml"
    path.write_text(text)
    return path


def test_that_a_rise_during_calibration_is_followed_not_flown_into_and_replays_exactly(tmp_path: Path) -> None:
    on = sitl.run(_scenario(tmp_path, True), tmp_path / "on", duration_s=FLIGHT_S, quiet=True)
    off = sitl.run(_scenario(tmp_path, False), tmp_path / "off", duration_s=FLIGHT_S, quiet=True)
    assert not on["crashed"] and on["calibrated_on_rise"] is True and on["faults"]["calibrations_on_rise"] == 1
    assert off["calibrated_on_rise"] is False and off["faults"]["calibrations_on_rise"] == 0
    # the level flight went down to about a quarter of the start height (0.75 m) over the rise; with the rule, above 0.4 m
    assert off["agl_min_m"] < 0.3 and on["agl_min_m"] > 0.4
    assert on["calibrated_at_s"] < off["calibrated_at_s"] - 1.0  # the rise came well before the calibration's max_s
    # omega_set from the level flight's median height: within the decoder's bias of the start's 229 deg/s
    assert on["omega_set_deg_s"] == pytest.approx(229.0, rel=0.15)
    log = read_flight(tmp_path / "on" / "flight.mcap")
    assert sum(e["text"].startswith(CALIBRATED_ON_RISE) for e in log.events) == 1
    frames = ReplayFrames("mcap", "flight", [(f.seq, f.t_s, f.frame) for f in log.frames], 200, log)
    model, companion, controller, shape = model_from_log(log)
    r = replay(frames, model, companion.detector, companion, shape, controller)
    assert r.controller["identical"] is True and r.controller["compared"] > 1000
    assert r.controller["omega_set_deg_s"] == on["omega_set_deg_s"]
    # the event left out: the replayed controller calibrates on a window later, and its commands differ
    events = [e for e in log.events if not e["text"].startswith(CALIBRATED_ON_RISE)]
    blind = dataclasses.replace(frames, log=dataclasses.replace(log, events=events))
    r = replay(blind, model, companion.detector, companion, shape, controller)
    assert r.controller["identical"] is False
