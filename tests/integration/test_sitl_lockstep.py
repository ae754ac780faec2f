"""Closed-loop lockstep flights with the real JSBSim, camera, model and controller."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from avdm_uav.cli import main
from avdm_uav.commands.simflight import fly_lockstep, load_flight
from sim_bridge.summary import summarise
from tests.conftest import CONFIGS

HILLS = CONFIGS / "scenarios" / "grating_hills.yaml"


@pytest.mark.slow
def test_that_a_short_flight_over_hills_follows_the_terrain_without_crashing() -> None:
    s = summarise(fly_lockstep(load_flight(HILLS, duration_s=12.0)))
    assert not s["crashed"] and s["aborted"] is None
    assert s["frames"] == 2400
    assert s["following_ratio"] < 0.5  # clearly better than flying level
    assert s["agl_min_m"] > 0.4


@pytest.mark.slow
def test_that_the_same_seed_gives_the_same_flight_bit_for_bit() -> None:
    a = fly_lockstep(load_flight(HILLS, seed=3, duration_s=4.0))
    b = fly_lockstep(load_flight(HILLS, seed=3, duration_s=4.0))
    c = fly_lockstep(load_flight(HILLS, seed=4, duration_s=4.0))
    for k in a.trace:
        assert np.array_equal(a.trace[k], b.trace[k], equal_nan=True), k
    assert not np.array_equal(a.trace["omega_est_deg_s"], c.trace["omega_est_deg_s"], equal_nan=True)


@pytest.mark.slow
def test_that_flat_ground_is_flown_at_the_calibrated_height() -> None:
    r = fly_lockstep(load_flight(CONFIGS / "scenarios" / "flat.yaml", duration_s=10.0))
    s = summarise(r)
    assert not s["crashed"] and not s["flew_away"]
    # The height where omega_set was taken (after the climb the acceleration out of the hover gave it)
    at_calibration = float(np.interp(r.calibrated_at_s, r.trace["t_s"], r.trace["agl_m"]))
    assert 0.7 < at_calibration < 0.9
    assert abs(s["agl_mean_m"] - at_calibration) < 0.03
    assert s["agl_rel_rms"] < 0.02 and s["agl_dev_p95"] < 0.1


@pytest.mark.slow
def test_that_the_oracle_regulates_the_true_v_over_h(tmp_path: Path) -> None:
    r = fly_lockstep(load_flight(HILLS, duration_s=8.0, detector="oracle"))
    assert math.isfinite(r.calibrated_at_s)
    window = (r.trace["t_s"] > r.calibrated_at_s - 0.5) & (r.trace["t_s"] <= r.calibrated_at_s)  # calibration's window
    # the true v/h read at the 3 m/s cruise: the window is flown at 2.7-3 m/s, "steady" within 10 %
    at_cruise = r.trace["omega_true_deg_s"][window] * 3.0 / r.trace["vx_m_s"][window]
    assert r.omega_set_deg_s == pytest.approx(float(np.mean(at_cruise)), rel=1e-3)
    assert r.omega_set_deg_s > 1.03 * float(np.mean(r.trace["omega_true_deg_s"][window]))  # not as flown (4.5 % short)
    assert r.omega_set_deg_s == pytest.approx(3.0 / 0.75 * 180 / math.pi, rel=0.1)  # near the start's v/h


@pytest.mark.slow
def test_that_the_sitl_command_writes_summary_trace_and_figure(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["sitl", str(HILLS), "--out", str(tmp_path), "--duration", "5", "--seed", "2"])
    assert code == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    for key in (
        "crashed",
        "duration_s",
        "agl_min_m",
        "agl_mean_m",
        "agl_rel_rms",
        "level_agl_rel_rms",
        "following_ratio",
        "omega_set_deg_s",
        "camera_rate_hz",
        "frames",
        "setpoints",
        "wall_s",
        "realtime_factor",
    ):
        assert key in s, key
    assert s["seed"] == 2 and s["frames"] == 1000 and s["setpoints"] == 250
    rows = list(csv.DictReader((tmp_path / "trace.csv").open()))
    assert len(rows) == 1000 and {"t_s", "agl_m", "omega_est_deg_s", "omega_true_deg_s", "phase"} <= set(rows[0])
    assert (tmp_path / "flight.png").read_bytes()[:4] == b"\x89PNG"
    assert "completed without crashing" in capsys.readouterr().out


@pytest.mark.slow
def test_that_the_thrust_law_flies_too() -> None:
    r = summarise(fly_lockstep(load_flight(CONFIGS / "scenarios" / "flat.yaml", duration_s=6.0, law="thrust")))
    assert not r["crashed"] and math.isfinite(r["omega_set_deg_s"])


def test_that_a_scenario_error_is_reported_before_flying(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("vehicle:\n  mass_kg: -1\n")
    assert main(["sitl", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "mass_kg" in capsys.readouterr().err
    assert not (tmp_path / "o" / "summary.json").exists()


@pytest.mark.slow
def test_that_lockstep_setpoints_go_through_mavlink_to_the_autopilot() -> None:
    r = fly_lockstep(load_flight(HILLS, duration_s=7.0))
    assert 1.2 <= r.extra["offboard_at_s"] <= 2.0  # streamed, then OFFBOARD, as over UDP
    # Setpoints sent after the companion saw OFFBOARD (50 Hz); the vehicle switched up to one
    # heartbeat (0.5 s) before the companion saw it, and applied those too.
    after = (7.0 - r.extra["offboard_at_s"]) * 50.0
    assert after - 2 <= r.extra["setpoints_applied"] <= after + 0.5 * 50.0 + 2
    assert r.setpoints > r.extra["setpoints_applied"]  # the streamed ones before OFFBOARD were ignored
    assert r.calibrated_at_s > r.extra["offboard_at_s"] + 1.0  # it accelerated out of the hover first
    cruising = r.trace["t_s"] > r.calibrated_at_s
    assert np.all(r.trace["vx_m_s"][cruising] > 2.7)  # the setpoints carried the cruise, and it flew it
    assert np.all(r.trace["vx_m_s"][r.trace["t_s"] < r.extra["offboard_at_s"]] < 0.05)  # before: a hover


@pytest.mark.slow
def test_that_lockstep_flies_the_ardupilot_personality_too() -> None:
    from sim_bridge.mavlink_vehicle import Personality

    s = summarise(fly_lockstep(load_flight(HILLS, duration_s=8.0), personality=Personality.ARDUPILOT))
    assert not s["crashed"] and s["aborted"] is None and s["following_ratio"] < 0.6


@pytest.mark.slow
def test_that_the_controller_flies_within_the_autopilots_descent_limit() -> None:
    """An older PX4's MPC_Z_VEL_MAX_DN of 1.0 m/s against the controller's 1.5: the companion
    reads it and its commands keep to it (PX4 would clip them anyway; the log must say what flew)."""
    from dataclasses import replace

    base = load_flight(CONFIGS / "scenarios" / "gusty_hills.yaml", duration_s=12.0)  # it descends at the limit
    assert base.settings.settings.controller.max_descent_m_s == 1.5
    cfg = base.scenario.config
    older_px4 = replace(cfg, autopilot=replace(cfg.autopilot, mpc_z_vel_max_dn_m_s=1.0))
    slow_down = replace(base, scenario=replace(base.scenario, config=older_px4))
    r = fly_lockstep(slow_down)
    assert r.extra["vertical_limits_m_s"] == [3.0, 1.0]
    following = r.trace["phase"] == 1  # Phase.FOLLOWING's code
    climb = r.trace["climb_sp_m_s"][following]
    assert following.sum() > 1000
    assert np.nanmin(climb) >= -1.0 - 1e-9 and np.nanmin(climb) == pytest.approx(-1.0)  # at the limit, not beyond
    assert np.nanmax(climb) == pytest.approx(1.5)  # the climb keeps the controller's own (PX4's is 3)
    own = fly_lockstep(base)  # the simulated PX4's own 1.5: the same flight commands beyond 1.0
    assert own.extra["vertical_limits_m_s"] == [3.0, 1.5]
    assert np.nanmin(own.trace["climb_sp_m_s"][own.trace["phase"] == 1]) < -1.2  # well beyond the older PX4's 1.0


@pytest.mark.slow
def test_that_the_companion_flies_on_the_autopilots_estimate_not_the_truth() -> None:
    """A scenario's ``estimator:`` gives the autopilot a baro-like height drift and an EKF's
    velocity wander: its telemetry and its own loops carry them, the rangefinder stays true."""
    from dataclasses import replace

    from sim_bridge.estimator import EstimatorConfig

    base = load_flight(HILLS, seed=2, duration_s=8.0)
    drift = EstimatorConfig(altitude_drift_m=0.3, altitude_drift_tau_s=1e4, velocity_noise_m_s=0.05)  # a near-constant offset
    cfg = replace(base.scenario.config, estimator=drift)
    r = fly_lockstep(replace(base, scenario=replace(base.scenario, config=cfg)))
    truth = fly_lockstep(base)
    told = r.trace["altitude_telemetry_m"]  # what LOCAL_POSITION_NED said, the height above home
    seen = np.isfinite(told)
    assert seen.sum() > 1000
    offset = told[seen] - (r.trace["altitude_m"][seen] - r.trace["terrain_m"][0])  # home: the ground at the start
    assert abs(float(np.median(offset))) > 0.02 and float(np.std(offset)) < 0.02  # the drift, nearly constant here
    told_truth = truth.trace["altitude_telemetry_m"]
    ok = np.isfinite(told_truth)
    exact = told_truth[ok] - (truth.trace["altitude_m"][ok] - truth.trace["terrain_m"][0])
    assert np.max(np.abs(exact)) < 0.005  # without an estimator the telemetry is the truth (to the float32 and frame timing)
    assert not summarise(r)["crashed"] and math.isfinite(r.omega_set_deg_s)
    assert not np.array_equal(r.trace["vx_m_s"], truth.trace["vx_m_s"])  # the loops flew the estimate's velocity
