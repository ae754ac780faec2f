"""Every shipped scenario loads; bad scenarios stop before flying, naming the key."""

from __future__ import annotations

from pathlib import Path

import pytest

from avdm_common.camera import CameraGeometry
from avdm_common.errors import ConfigError
from avdm_uav.commands.simflight import load_flight
from avdm_uav.control import ControllerConfig
from avdm_uav.settings import load_settings
from sim_bridge.camera import CameraConfig
from sim_bridge.flight_control import MulticopterConfig
from sim_bridge.jsbsim_vehicle import MultirotorConfig
from sim_bridge.scenario import Seeds, load_scenario
from sim_bridge.world import SimWorld
from tests.conftest import CONFIGS

SCENARIOS = sorted((CONFIGS / "scenarios").glob("*.yaml"))


def test_that_the_four_paper_scenarios_are_shipped() -> None:
    assert {p.stem for p in SCENARIOS} >= {"grating_hills", "mountain", "snow_mountain", "flat"}


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_that_every_shipped_scenario_loads_on_both_sides(path: Path) -> None:
    s = load_scenario(path)
    assert s.config.name == path.stem
    c = load_settings(path)  # the companion's side of the same file, read without the simulator
    # One source of truth: the model's pitch and rate come from the camera (and its ROI).
    assert c.settings.camera == s.config.camera.geometry
    assert c.model.pixel_pitch_deg == s.config.camera.effective_pixel_pitch_deg
    assert c.model.frame_rate_hz == s.config.camera.frame_rate_hz
    assert c.model.rows == (c.settings.companion.roi_rows or s.config.camera.rows)
    ctrl = c.settings.controller  # the controller knows the vehicle it flies
    assert (ctrl.mass_kg, ctrl.gravity_m_s2) == (s.config.vehicle.mass_kg, s.config.vehicle.gravity_m_s2)
    assert ctrl.hover_thrust == s.config.autopilot.mpc_thr_hover == s.config.vehicle.hover_thrust


def test_that_the_controllers_defaults_are_the_simulated_vehicles() -> None:
    """A scenario that sets neither the vehicle's mass nor the controller's gives both the same."""
    ctrl, vehicle, autopilot = ControllerConfig(), MultirotorConfig(), MulticopterConfig()
    assert (ctrl.mass_kg, ctrl.gravity_m_s2, ctrl.hover_thrust) == (vehicle.mass_kg, vehicle.gravity_m_s2, vehicle.hover_thrust)
    assert (autopilot.mass_kg, autopilot.max_thrust_n, autopilot.mpc_thr_hover) == (vehicle.mass_kg, vehicle.max_thrust_n, 0.5)
    assert CameraGeometry() == CameraConfig().geometry


def test_that_a_pinhole_cameras_pitch_reaches_the_companion(tmp_path: Path) -> None:
    p = _bad(tmp_path, "camera:\n  projection: pinhole\n  fov_deg: 132\n")
    assert load_settings(p).settings.camera.pixel_pitch_deg == load_scenario(p).config.camera.effective_pixel_pitch_deg == 2.0


def test_that_the_companion_takes_the_vehicles_mass_into_its_controller(tmp_path: Path) -> None:
    p = _bad(tmp_path, "vehicle:\n  mass_kg: 1.5\n  hover_thrust: 0.4\n")
    ctrl = load_settings(p).settings.controller
    assert (ctrl.mass_kg, ctrl.hover_thrust) == (1.5, 0.4)
    assert load_scenario(p).config.autopilot.mpc_thr_hover == 0.4  # the autopilot assumes the true hover thrust
    mistuned = _bad(tmp_path, "vehicle:\n  hover_thrust: 0.4\nautopilot:\n  mpc_thr_hover: 0.45\n")
    assert load_settings(mistuned).settings.controller.hover_thrust == 0.45  # what the autopilot is told
    with pytest.raises(ConfigError, match=r"controller\.mass_kg: must match vehicle\.mass_kg"):
        load_settings(_bad(tmp_path, "vehicle:\n  mass_kg: 1.5\ncontroller:\n  mass_kg: 1.0\n"))


def test_that_hills_and_mountains_meet_the_papers_geometry() -> None:
    hills = load_scenario(CONFIGS / "scenarios" / "grating_hills.yaml").config
    assert 2 * hills.terrain.amplitude_m >= 0.5 * hills.start_agl_m
    assert hills.terrain.wavelength_m <= 15 * hills.start_agl_m
    mountain = load_scenario(CONFIGS / "scenarios" / "mountain.yaml").config
    assert mountain.terrain.peak_height_m >= mountain.start_agl_m
    for name, c in (("grating_hills", hills), ("mountain", mountain)):
        cruise_m_s = load_settings(CONFIGS / "scenarios" / f"{name}.yaml").settings.companion.cruise_m_s
        omega = cruise_m_s / c.start_agl_m * 57.29578
        assert 200 <= omega <= 300  # deg/s, as for a bee or a small drone
        assert 2 <= cruise_m_s <= 4 and 0.5 <= c.start_agl_m <= 1.5


def test_that_the_seed_varies_every_seeded_part() -> None:
    a, b = Seeds.from_seed(0), Seeds.from_seed(1)
    assert len({a.terrain, a.texture, a.start, a.noise, a.wind, a.latency}) == 6 and 0 <= a.wind < 2**31
    assert a.terrain != b.terrain and a.texture != b.texture and a.start != b.start and a.noise != b.noise
    s0 = load_scenario(CONFIGS / "scenarios" / "mountain.yaml", seed=0)
    s1 = load_scenario(CONFIGS / "scenarios" / "mountain.yaml", seed=1)
    assert s0.start_x_m != s1.start_x_m


def _bad(tmp_path: Path, text: str) -> Path:
    (tmp_path / "avdm.yaml").write_text((CONFIGS / "avdm.yaml").read_text())
    p = tmp_path / "bad.yaml"
    p.write_text("model: avdm.yaml\nphysics_rate_hz: 1000.0\n" + text)  # a scenario (a vehicle-side key)
    return p


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("speed_kmh: 3\n", "speed_kmh"),
        ("vehicle:\n  mass_kg: -2\n", "mass_kg"),
        ("vehicle:\n  forward_speed_m_s: 3\n", "forward_speed_m_s"),  # the point mass's speed hold is gone
        ("autopilot:\n  mass_kg: 0.8\n", "autopilot.mass_kg"),  # the autopilot flies the vehicle it is in
        ("wind:\n  turbulence: hurricane\n", "turbulence"),
        ("companion:\n  cruise_steps: [[5, 40]]\n", "cruise_steps"),
        ("terrain:\n  kind: volcano\n", "kind"),
        ("terrain:\n  kind: file\n  file: nowhere.csv\n", "nowhere.csv"),
        ("texture:\n  kind: image\n  file: missing.png\n  size_m: [4, 4]\n", "missing.png"),
        ("camera:\n  frame_rate_hz: 333\n", "frame_rate_hz"),
        ("controller:\n  mass_kg: 2.0\n", "controller.mass_kg"),
        ("controller:\n  climb_gain_m_s_per_deg_s: 0\n", "climb_gain_m_s_per_deg_s"),
        ("companion:\n  roi_rows: 100\n", "roi_rows"),
        ("duration_s: 0\n", "duration_s"),
    ],
)
def test_that_a_bad_scenario_is_refused_naming_the_key(tmp_path: Path, text: str, key: str) -> None:
    with pytest.raises(ConfigError, match=key):
        flight = load_flight(_bad(tmp_path, text))  # both sides: the world's and the companion's
        SimWorld(flight.scenario)  # files named in the scenario are read when the world is built


def test_that_a_missing_model_file_is_named(tmp_path: Path) -> None:
    p = tmp_path / "s.yaml"
    p.write_text("model: no_such_model.yaml\n")
    with pytest.raises(ConfigError, match="model: file not found"):
        load_settings(p)
    load_scenario(p)  # the vehicle's side has no model to find


def test_that_a_camera_the_decoder_was_not_fitted_for_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="refit"):
        load_settings(_bad(tmp_path, "camera:\n  pixel_pitch_deg: 1.5\n"))


def test_that_paths_are_relative_to_the_scenario_file(tmp_path: Path) -> None:
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "avdm.yaml").write_text((CONFIGS / "avdm.yaml").read_text())
    (tmp_path / "sub" / "ground.csv").write_text("distance_m,height_m\n0,0\n10,0.5\n400,0.5\n")
    p = tmp_path / "sub" / "s.yaml"
    p.write_text("model: avdm.yaml\nterrain:\n  kind: file\n  file: ground.csv\n")
    world = SimWorld(load_scenario(p))
    assert load_settings(p).model_path == tmp_path / "sub" / "avdm.yaml"
    assert world.terrain.height_m(5.0) == pytest.approx(0.25)
