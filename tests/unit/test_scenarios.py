"""Every shipped scenario loads; bad scenarios stop before flying, naming the key."""

from __future__ import annotations

from pathlib import Path

import pytest

from avdm_common.errors import ConfigError
from sim_bridge.scenario import Seeds, load_scenario
from tests.conftest import CONFIGS

SCENARIOS = sorted((CONFIGS / "scenarios").glob("*.yaml"))


def test_that_the_four_paper_scenarios_are_shipped() -> None:
    assert {p.stem for p in SCENARIOS} >= {"grating_hills", "mountain", "snow_mountain", "flat"}


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_that_every_shipped_scenario_loads(path: Path) -> None:
    s = load_scenario(path)
    assert s.config.name == path.stem
    # One source of truth: the model's pitch and rate come from the camera (and its ROI).
    assert s.model.pixel_pitch_deg == s.config.camera.effective_pixel_pitch_deg
    assert s.model.frame_rate_hz == s.config.camera.frame_rate_hz
    assert s.model.rows == (s.config.companion.roi_rows or s.config.camera.rows)


def test_that_hills_and_mountains_meet_the_papers_geometry() -> None:
    hills = load_scenario(CONFIGS / "scenarios" / "grating_hills.yaml").config
    assert 2 * hills.terrain.amplitude_m >= 0.5 * hills.start_agl_m
    assert hills.terrain.wavelength_m <= 15 * hills.start_agl_m
    mountain = load_scenario(CONFIGS / "scenarios" / "mountain.yaml").config
    assert mountain.terrain.peak_height_m >= mountain.start_agl_m
    for c in (hills, mountain):
        omega = c.vehicle.forward_speed_m_s / c.start_agl_m * 57.29578
        assert 200 <= omega <= 300  # deg/s, as for a bee or a small drone
        assert 2 <= c.vehicle.forward_speed_m_s <= 4 and 0.5 <= c.start_agl_m <= 1.5


def test_that_the_seed_varies_every_seeded_part() -> None:
    a, b = Seeds.from_seed(0), Seeds.from_seed(1)
    assert len({a.terrain, a.texture, a.start, a.noise}) == 4
    assert a.terrain != b.terrain and a.texture != b.texture and a.start != b.start and a.noise != b.noise
    s0 = load_scenario(CONFIGS / "scenarios" / "mountain.yaml", seed=0)
    s1 = load_scenario(CONFIGS / "scenarios" / "mountain.yaml", seed=1)
    assert s0.start_x_m != s1.start_x_m


def _bad(tmp_path: Path, text: str) -> Path:
    (tmp_path / "avdm.yaml").write_text((CONFIGS / "avdm.yaml").read_text())
    p = tmp_path / "bad.yaml"
    p.write_text("model: avdm.yaml\n" + text)
    return p


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("speed_kmh: 3\n", "speed_kmh"),
        ("vehicle:\n  forward_speed_m_s: -2\n", "forward_speed_m_s"),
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
        s = load_scenario(_bad(tmp_path, text))
        # Files named in the scenario are read when the world is built.
        from sim_bridge.lockstep import SimWorld

        SimWorld(s)


def test_that_a_missing_model_file_is_named(tmp_path: Path) -> None:
    p = tmp_path / "s.yaml"
    p.write_text("model: no_such_model.yaml\n")
    with pytest.raises(ConfigError, match="model: file not found"):
        load_scenario(p)


def test_that_a_camera_the_decoder_was_not_fitted_for_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="refit"):
        load_scenario(_bad(tmp_path, "camera:\n  pixel_pitch_deg: 1.5\n"))


def test_that_paths_are_relative_to_the_scenario_file(tmp_path: Path) -> None:
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "avdm.yaml").write_text((CONFIGS / "avdm.yaml").read_text())
    (tmp_path / "sub" / "ground.csv").write_text("distance_m,height_m\n0,0\n10,0.5\n400,0.5\n")
    p = tmp_path / "sub" / "s.yaml"
    p.write_text("model: avdm.yaml\nterrain:\n  kind: file\n  file: ground.csv\n")
    from sim_bridge.lockstep import SimWorld

    world = SimWorld(load_scenario(p))
    assert world.terrain.height_m(5.0) == pytest.approx(0.25)
