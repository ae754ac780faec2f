"""Ground with nothing to see (issue 11 item 5): the hills' grating for 30 m, then a uniform
grey, pure sensor noise or stripes along the track. Before, the estimate stayed "valid", the
companion climbed at its limit (22 m in 20 s) and the summary said "completed, following
ratio 0.135". Now: no crash, never above the ceiling, the vehicle handed back and the
summary saying the vision was lost. Seeds the confidence was never looked at with."""

from __future__ import annotations

import math

import pytest

from avdm_uav.commands.simflight import fly_lockstep, load_flight
from sim_bridge.summary import one_paragraph, summarise
from tests.conftest import CONFIGS


@pytest.mark.slow
@pytest.mark.parametrize(("name", "seed"), [("bare_uniform", 7), ("bare_noise", 8), ("bare_stripes_along", 9)])
def test_that_bare_ground_is_vision_lost_not_a_fly_away(name: str, seed: int) -> None:
    flight = load_flight(CONFIGS / "scenarios" / f"{name}.yaml", seed=seed, duration_s=24.0)
    r = fly_lockstep(flight)
    s = summarise(r)
    assert not s["crashed"] and not s["flew_away"]
    assert s["vision_lost"] and s["handed_back"].startswith("vision lost")
    assert s["aborted"] is None  # it calibrated over the grating first
    # handed back within a few seconds of the bare ground (30 m from the start, ~10 s at 3 m/s)
    assert 8.0 < s["handed_back_at_s"] < 16.0
    # never above the ceiling (3 calibration heights above the ground), and not even near it
    climb = float(max(r.trace["altitude_m"]) - r.trace["altitude_m"][0])
    assert climb < s["ceiling_above_start_m"]
    # no climb beyond following the hills (0.4 m peak to peak) and one blind climb on the way onto
    # the bare ground (issue 12: blind, the supervisor climbs as fast as the hills may rise, at
    # most blind_climb_max_heights calibration heights, so a slope under a bare patch is not flown into)
    sup = flight.settings.settings.supervisor
    h_cal = flight.settings.settings.companion.cruise.speed_m_s / math.radians(s["omega_set_deg_s"])
    assert float(max(r.trace["altitude_m"])) - s["calibration_altitude_m"] < 0.5 + sup.blind_climb_max_heights * h_cal
    assert s["duration_s"] > 23.0  # judged to the end: the autopilot held it after the hand-back
    text = one_paragraph(s)
    assert text.split(": ", 1)[1].startswith("VISION LOST") and "completed" not in text
