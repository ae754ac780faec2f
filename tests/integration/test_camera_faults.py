"""Flying through a faulty camera (issue 11): the simulator's ``faults:`` and the companion's answers.

The vehicle's side of every flight records what the companion told it and when (the truth's
``setpoints_rx``, ``setpoint_vz_max_abs_m_s``, ``setpoint_last_s``) and which frames the
camera spoilt (``camera_fault``), so each test judges the companion from the vehicle: a
stalled camera must lead to a hover within 0.5 s and a hand-back by 2 s, never to a climb
or a descent flown blind; a frame with a broken time costs that frame, and the flight goes on.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

import avdm_uav.commands.simflight as simflight
from avdm_uav.commands.simflight import SitlFlight, fly_lockstep, fly_realtime, load_flight
from avdm_uav.frameclock import FrameClock
from avdm_uav.supervisor import SupervisorConfig
from sim_bridge.scenario import CameraFault, FaultKind
from sim_bridge.serve import load_truth
from sim_bridge.simvehicle import FAULT_BITS, fault_names
from sim_bridge.summary import FlightResult, summarise
from tests.conftest import CONFIGS

pytestmark = pytest.mark.slow

SCENARIOS = CONFIGS / "scenarios"
STALL = SCENARIOS / "faults_stall.yaml"
STAMPS = SCENARIOS / "faults_stamps.yaml"
FREEZE = SCENARIOS / "faults_freeze.yaml"
BRAKE_BY_S = 1.5  # after the last frame, no setpoint may ask for a vertical speed later than this (issue 11)
HELD_M = 0.5  # ... and the altitude changes by at most this much from 2 s to 8 s after it


def _with_faults(flight: SitlFlight, duration_s: float, *faults: CameraFault) -> SitlFlight:
    c = dataclasses.replace(flight.scenario.config, faults=faults, duration_s=duration_s)
    return dataclasses.replace(flight, scenario=dataclasses.replace(flight.scenario, config=c))


def _fly_with_companion_trace(flight: SitlFlight, monkeypatch: pytest.MonkeyPatch) -> tuple[FlightResult, dict[str, np.ndarray]]:
    """A lockstep flight and the companion's own trace (one row per frame it processed): the
    joined trace loses rows when the camera's frame numbers start again (see
    ``test_that_the_joined_trace_keeps_the_companions_rows_after_a_camera_restart``)."""
    seen: dict[str, dict[str, np.ndarray]] = {}
    merge = simflight.merge_traces

    def spy(truth: dict[str, np.ndarray], companion: dict[str, np.ndarray]) -> Any:
        seen["companion"] = companion
        return merge(truth, companion)

    monkeypatch.setattr(simflight, "merge_traces", spy)
    result = fly_lockstep(flight)
    return result, seen["companion"]


def _last_frame_s(truth: dict[str, np.ndarray]) -> float:
    """When the camera handed over its last frame (the simulation's clock)."""
    delivered = truth["delivered_s"][np.isfinite(truth["delivered_s"])]
    return float(delivered.max())


def _assert_stall_handled(truth: dict[str, np.ndarray], stall_at_s: float) -> dict[str, float]:
    """A stall that lasts: a hover by ``BRAKE_BY_S`` after the last frame, no setpoint at all
    after the hand-back, the altitude held; returns what was measured."""
    t = truth["t_s"]
    last = _last_frame_s(truth)
    assert stall_at_s - 0.01 < last < stall_at_s  # the last frame is the one before the stall
    assert fault_names(truth["camera_fault"][int(np.searchsorted(t, stall_at_s))]) == ["stall"]
    rx = truth["setpoints_rx"] > 0
    vz = truth["setpoint_vz_max_abs_m_s"]
    asking = rx & (vz > 1e-6)
    last_vz_s = float(t[asking].max())  # the last setpoint with a vertical speed came before this frame
    assert last_vz_s <= last + BRAKE_BY_S
    late = rx & (t > last + BRAKE_BY_S)
    assert late.any() and np.all(vz[late] == 0.0)  # braking: zero vertical speed, streamed
    streamed_until_s = float(t[rx].max())
    assert streamed_until_s <= last + 2.0 + 0.05  # handed back after 2 s: streaming stopped
    window = (t >= last + 2.0) & (t <= last + 8.0)
    assert t[-1] >= last + 8.0 - 1e-6
    alt = truth["altitude_m"][window]
    assert float(np.ptp(alt)) <= HELD_M
    return {"last_frame_s": last, "last_vz_setpoint_after_s": last_vz_s - last, "streamed_after_s": streamed_until_s - last,
            "altitude_change_2_8_s_m": float(np.ptp(alt))}  # fmt: skip


_STALLS: dict[float, FlightResult] = {}


def _stall_flight(at_s: float) -> FlightResult:
    """The hills with the camera stalled for good at ``at_s`` (flown once per module)."""
    if at_s not in _STALLS:
        flight = load_flight(STALL)
        if at_s != flight.scenario.config.faults[0].at_s:
            flight = _with_faults(flight, at_s + 8.3, CameraFault(FaultKind.STALL, at_s))
        _STALLS[at_s] = fly_lockstep(flight)
    return _STALLS[at_s]


@pytest.mark.parametrize(
    ("at_s", "moving"),
    [(9.2, "climbing"), (10.8, "descending")],
)
def test_that_a_camera_stall_brakes_to_a_hover_then_hands_back_without_crashing(at_s: float, moving: str) -> None:
    r = _stall_flight(at_s)
    s = summarise(r)
    truth = r.trace
    vz_at_stall = float(truth["vz_up_m_s"][int(np.searchsorted(truth["t_s"], at_s))])
    assert vz_at_stall > 0.2 if moving == "climbing" else vz_at_stall < -0.2  # the stall hits mid-climb / mid-descent
    measured = _assert_stall_handled(truth, at_s)
    assert measured["last_vz_setpoint_after_s"] <= 0.5 + 0.05  # the supervisor brakes at frame_timeout_s
    assert not s["crashed"] and s["agl_min_m"] > 0.5 and s["agl_max_m"] < 1.0  # braked at ~0.95 m: no fly-away
    assert s["vision_lost"] and s["companion_end"].startswith("vision lost: no frame")
    assert s["handed_back_at_s"] == pytest.approx(measured["last_frame_s"] + 2.0, abs=0.02)
    assert s["faults"]["stale_periods"] == 1 and s["faults"]["brakes"] == 1
    assert s["faults"]["longest_frame_gap_s"] == pytest.approx(2.0, abs=0.01)
    assert s["frames"] == r.scenario.frames  # the vehicle flew on to the scenario's end (coasting)


def test_that_a_braked_stall_is_not_summarised_as_a_fly_away() -> None:
    s = summarise(_stall_flight(9.2))
    assert not s["flew_away"] and s["agl_max_ratio"] < 1.5


@pytest.mark.parametrize("backend", ["pymavlink", "mavsdk"])
def test_that_a_real_vehicle_process_with_a_stalled_camera_is_braked_and_handed_back(tmp_path: Path, backend: str) -> None:
    """``avdm-sim serve`` publishes nothing from the stall on (the stream open) while a real
    ``avdm-uav fly`` flies it over loopback: the same targets, on the wall clock, with either
    MAVLink library (MAVSDK's offboard plugin must stop re-sending too)."""
    r = fly_realtime(load_flight(STALL), tmp_path, backend=backend, quiet=True)
    truth = load_truth(tmp_path / "sim" / "truth.npz")
    measured = _assert_stall_handled(truth, 9.2)
    assert measured["last_vz_setpoint_after_s"] <= 0.5 + 0.1  # the companion's clock is the wall's: a frame or two of slack
    assert not r.crashed
    fly_summary = json.loads((tmp_path / "companion" / "fly_summary.json").read_text())
    assert fly_summary["end"].startswith("vision lost: no frame")
    assert fly_summary["faults"]["stale_periods"] == 1
    served = json.loads((tmp_path / "sim" / "serve_summary.json").read_text())
    assert served["frames_withheld"] == round((17.5 - 9.2) * 200) + 1  # every frame exposed at 9.2 ... 17.5 s
    assert not served["crashed"]


def _recovers(companion: dict[str, np.ndarray], at_s: float, within_s: float) -> float:
    """Seconds from ``at_s`` to the first valid estimate the companion followed on after it."""
    after = (companion["arrival_s"] > at_s + 0.02) & (companion["valid"] == 1.0)
    assert after.any(), f"no valid estimate after the fault at {at_s} s"
    dt = float(companion["arrival_s"][after].min()) - at_s
    assert dt <= within_s, f"valid again only {dt:.2f} s after the fault at {at_s} s"
    return dt


def test_that_broken_frame_times_and_a_wrong_size_frame_cost_only_those_frames(monkeypatch: pytest.MonkeyPatch) -> None:
    r, companion = _fly_with_companion_trace(load_flight(STAMPS), monkeypatch)
    s = summarise(r)
    truth = r.trace
    faults = r.scenario.config.faults
    marked = {float(truth["t_s"][i]): fault_names(truth["camera_fault"][i]) for i in np.nonzero(truth["camera_fault"])[0]}
    assert marked == {f.at_s: [str(f.kind)] for f in faults}  # the truth says which frame each fault hit
    assert not s["crashed"] and not s["flew_away"] and s["handed_back"] is None
    assert s["companion_end"] == "the simulation ended"
    confirm = FrameClock().confirm_frames  # a new clock is believed after this many frames agree on it
    assert s["faults"]["rejected_timestamps"] == {
        "timestamp-not-finite": 1,  # the NaN
        "timestamp-out-of-line": 1 + 2 * (confirm - 1),  # 1000 s ahead; the step back and the restart until confirmed
    }
    assert s["faults"]["malformed_frames"] == 1 and "(33, 30)" in s["faults"]["malformed_examples"][0]
    assert s["faults"]["stale_periods"] == 0 and s["faults"]["brakes"] == 0
    for f in faults:
        _recovers(companion, f.at_s, within_s=1.0)
    # never flying level after them: every second to the end the companion asks for vertical speeds
    t = truth["t_s"]
    for t0 in np.arange(faults[0].at_s + 1.0, t[-1] - 1.0, 1.0):
        sl = (t >= t0) & (t < t0 + 1.0) & (truth["setpoints_rx"] > 0)
        assert float(np.nanmax(truth["setpoint_vz_max_abs_m_s"][sl])) > 0.05, f"level from {t0:.0f} s"
    assert np.mean(companion["valid"][companion["arrival_s"] > faults[0].at_s]) > 0.9
    after_cal = t > r.calibrated_at_s
    agl = truth["agl_m"][after_cal]
    assert float(agl.min()) > 0.6 and float(agl.max()) < 1.0  # followed the hills at ~0.8 m throughout


def test_that_rotation_compensation_survives_a_camera_clock_step(monkeypatch: pytest.MonkeyPatch) -> None:
    flight = _with_faults(load_flight(STAMPS), 12.0, CameraFault(FaultKind.CLOCK_STEP, 8.0, by_s=-30.0))
    _r, companion = _fly_with_companion_trace(flight, monkeypatch)
    after = companion["arrival_s"] > 9.0
    assert np.isfinite(companion["rotation_deg_s"][after]).mean() > 0.9


def test_that_the_joined_trace_keeps_the_companions_rows_after_a_camera_restart(monkeypatch: pytest.MonkeyPatch) -> None:
    flight = _with_faults(load_flight(STAMPS), 9.0, CameraFault(FaultKind.RESTART, 7.0))
    r, companion = _fly_with_companion_trace(flight, monkeypatch)
    after = r.trace["t_s"] > 7.5
    assert np.mean(r.trace["valid"][after]) > 0.9  # the companion's own trace: valid throughout
    assert np.mean(companion["valid"][companion["arrival_s"] > 7.5]) > 0.9


_FROZEN: list[tuple[FlightResult, dict[str, np.ndarray]]] = []


def _frozen_flight(monkeypatch: pytest.MonkeyPatch) -> tuple[FlightResult, dict[str, np.ndarray]]:
    """``faults_freeze.yaml`` and the companion's trace (flown once per module)."""
    if not _FROZEN:
        _FROZEN.append(_fly_with_companion_trace(load_flight(FREEZE), monkeypatch))
    return _FROZEN[0]


def test_that_a_frozen_camera_is_no_vision_and_the_vehicle_is_handed_back(monkeypatch: pytest.MonkeyPatch) -> None:
    r, companion = _frozen_flight(monkeypatch)
    s = summarise(r)
    truth = r.trace
    frozen = truth["camera_fault"] == FAULT_BITS[FaultKind.FREEZE]
    assert frozen.sum() == 3 * 200  # 3 s of frames, every one of them handed over
    assert not s["crashed"] and s["vision_lost"]
    assert s["companion_end"].startswith("vision lost: no usable estimate")
    invalid = (companion["arrival_s"] >= 8.0) & (companion["valid"] == 0.0)
    first_invalid_s = float(companion["arrival_s"][invalid].min())
    assert s["handed_back_at_s"] == pytest.approx(first_invalid_s + 2.0, abs=0.05)  # 2 s without usable vision
    t = truth["t_s"]
    sent = truth["setpoints_rx"] > 0
    blind = sent & (t > first_invalid_s + 0.1)  # once the estimates are invalid: never a command, only the blind climb
    cap = SupervisorConfig().blind_climb_max_m_s
    assert np.all(truth["setpoint_vz_max_abs_m_s"][blind] <= cap + 1e-9)
    rows = (companion["arrival_s"] > first_invalid_s + 0.1) & (companion["arrival_s"] < s["handed_back_at_s"] - 0.01)
    assert rows.any() and np.all(companion["vz_sp_m_s"][rows] <= 0.0)  # NED down: a climb or the hold, never a descent
    assert not np.any(sent & (t > s["handed_back_at_s"] + 0.05))


def test_that_a_frozen_camera_never_drives_a_descent(monkeypatch: pytest.MonkeyPatch) -> None:
    r, _companion = _frozen_flight(monkeypatch)
    truth = r.trace
    t = truth["t_s"]
    during = (t >= 8.0) & (t < 11.0)
    first = int(np.argmax(during))
    # the altitude held or climbing (the blind climb over the hills, docs/SAFETY.md) while the
    # pixels are frozen: never below where it was, at most one calibration height above
    h_cal = load_flight(FREEZE).settings.settings.companion.cruise.speed_m_s / np.radians(summarise(r)["omega_set_deg_s"])
    alt = truth["altitude_m"][during]
    assert float(alt.min()) >= float(truth["altitude_m"][first]) - 0.05
    assert float(alt.max()) <= float(truth["altitude_m"][first]) + SupervisorConfig().blind_climb_max_heights * h_cal + 0.1
    # so the height above ground never falls by more than the hills under it rise
    rise = float(truth["terrain_m"][during].max() - truth["terrain_m"][first])
    assert float(truth["agl_m"][during].min()) >= float(truth["agl_m"][first]) - rise - 0.05


def _scenario_with(tmp: Path, base: Path, duration_s: float, faults: list[dict[str, Any]]) -> Path:
    """A copy of ``base`` with other faults, in ``tmp`` (its model path made absolute)."""
    data = yaml.safe_load(base.read_text())
    data["model"] = str((base.parent / data["model"]).resolve())
    data["duration_s"] = duration_s
    data["faults"] = faults
    p = tmp / f"{base.stem}_variant.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


def test_that_fly_counts_wrong_size_stream_frames_and_writes_its_summary(tmp_path: Path) -> None:
    """The first frame on the stream and one later are half the camera's size: ``fly`` counts
    them as malformed, flies on the camera's own frames, and writes its summary."""
    path = _scenario_with(tmp_path, STALL, 7.0, [{"kind": "wrong-shape", "at_s": 0.0}, {"kind": "wrong-shape", "at_s": 5.0}])
    (tmp_path / "run").mkdir()
    r = fly_realtime(load_flight(path), tmp_path / "run", quiet=True)
    fly_summary = json.loads((tmp_path / "run" / "companion" / "fly_summary.json").read_text())
    assert fly_summary["faults"]["malformed_frames"] == 2, fly_summary["faults"]
    assert fly_summary["frames"] == 7 * 200 - 2
    assert math.isfinite(r.calibrated_at_s) and not r.crashed
    assert fly_summary["end"] != "" and not fly_summary["end"].startswith("vision lost")
