"""The SITL summary's calibration-height and confidence metrics on a made-up trace (issue 12)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sim_bridge.scenario import load_scenario
from sim_bridge.summary import FlightResult, summarise

SCENARIO = Path(__file__).resolve().parents[2] / "configs" / "scenarios" / "flat.yaml"


def result(agl: np.ndarray, confidence: np.ndarray | None, omega_set: float, min_confidence: float = 0.1) -> FlightResult:
    n = agl.size
    t = np.arange(n) * 0.005
    tr = {
        "t_s": t, "agl_m": agl, "altitude_m": agl.copy(), "terrain_m": np.zeros(n), "vx_m_s": np.full(n, 3.0),
        "valid": np.ones(n), "omega_est_deg_s": np.full(n, omega_set), "omega_true_deg_s": np.full(n, omega_set),
        "guard": np.zeros(n),
    }  # fmt: skip
    if confidence is not None:
        tr["confidence"] = confidence
    return FlightResult(load_scenario(SCENARIO, seed=0), "avdm-cal", tr, [None] * n, False, n, 50.0, omega_set, 0.0, 1.0,
                        min_confidence=min_confidence)  # fmt: skip


def test_that_the_calibration_height_metric_does_not_forgive_a_wrong_omega_set() -> None:
    agl = np.full(400, 1.0)
    agl[300:] = 1.2  # a quarter of the flight 20 % higher than at calibration
    # omega_set read 20 % fast: h_ref = v / omega_set is 1/1.2 of the real height at calibration
    s = summarise(result(agl, None, math.degrees(3.0 / 1.0) * 1.2))
    assert s["agl_cal_dev_p95"] == pytest.approx(0.2)
    assert s["agl_dev_p95"] == pytest.approx(0.44)  # against h_ref the whole flight is off
    assert math.isnan(s["confidence_median"]) and math.isnan(s["unsure_fraction"])  # no such column


def test_that_the_confidence_metrics_count_unsure_and_invalid_frames() -> None:
    conf = np.concatenate([np.full(300, 0.8), np.full(50, 0.05), np.zeros(50)])
    s = summarise(result(np.full(400, 1.0), conf, math.degrees(3.0)))
    assert s["confidence_median"] == pytest.approx(0.8) and s["unsure_fraction"] == pytest.approx(0.25)
    # the threshold is the companion's min_confidence, as the flight reports it
    assert summarise(result(np.full(400, 1.0), conf, math.degrees(3.0), min_confidence=0.9))["unsure_fraction"] == 1.0
    assert summarise(result(np.full(400, 1.0), conf, math.degrees(3.0), min_confidence=0.01))["unsure_fraction"] == 0.125
    assert math.isnan(summarise(result(np.full(400, 1.0), conf, math.degrees(3.0), min_confidence=math.nan))["unsure_fraction"])
