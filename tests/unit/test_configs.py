"""Every shipped config loads; a malformed one fails with the key named."""

from __future__ import annotations

from pathlib import Path

import pytest

from avdm_common.errors import ConfigError
from avdm_uav.configfiles import render_avdm_yaml, render_peers_yaml
from avdm_uav.detectors.config import PeersConfig
from avdm_uav.model import AVDM, AVDMConfig
from tests.conftest import CONFIGS


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("avdm*.yaml")), ids=lambda p: p.name)
def test_that_every_shipped_model_config_loads_and_builds_a_model(path: Path) -> None:
    config = AVDMConfig.from_yaml(path)
    AVDM(config)


def test_that_the_shipped_config_describes_the_authors_camera_and_is_fitted() -> None:
    c = AVDMConfig.from_yaml(CONFIGS / "avdm.yaml")
    assert (c.rows, c.cols, c.pixel_pitch_deg, c.frame_rate_hz) == (66, 60, 2.0, 200.0)
    assert c.decoder.table is not None and c.decoder.fitted_by and c.decoder.fitted_by.startswith("avdm-uav fit")


def test_that_the_paper_yaml_is_the_paper_preset() -> None:
    assert AVDMConfig.from_yaml(CONFIGS / "avdm_paper.yaml") == AVDMConfig.preset("paper")


def test_that_the_shipped_peers_config_loads() -> None:
    p = PeersConfig.from_yaml(CONFIGS / "peers.yaml")
    assert p.hr.decoder.fitted_by is not None


def test_that_rendered_yaml_loads_back_identically(tmp_path: Path) -> None:
    config = AVDMConfig.from_yaml(CONFIGS / "avdm.yaml")
    (tmp_path / "a.yaml").write_text(render_avdm_yaml(config, ["x"]))
    assert AVDMConfig.from_yaml(tmp_path / "a.yaml") == config
    peers = PeersConfig.from_yaml(CONFIGS / "peers.yaml")
    (tmp_path / "p.yaml").write_text(render_peers_yaml(peers))
    assert PeersConfig.from_yaml(tmp_path / "p.yaml") == peers


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("alpha: 0.25\nalpah: 1\n", "alpah"),
        ("tau_s: -1\n", "tau_s"),
        ("rows: 6.5\n", "rows"),
        ("frame_rate_hz: fast\n", "frame_rate_hz"),
        ("decoder:\n  kind: magic\n", "kind"),
        ("decoder:\n  a: -3\n", "decoder.a"),
        ("decoder:\n  b: .nan\n", "decoder.b"),
        ("min_contrast: 2\n", "min_contrast"),
        ("pixel_pitch_deg: true\n", "pixel_pitch_deg"),
    ],
)
def test_that_a_bad_key_or_value_is_named(tmp_path: Path, text: str, key: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=key):
        AVDMConfig.from_yaml(path)


def test_that_broken_yaml_says_where(tmp_path: Path) -> None:
    path = tmp_path / "broken.yaml"
    path.write_text("alpha: [0.25\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        AVDMConfig.from_yaml(path)


def test_that_a_missing_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not found"):
        AVDMConfig.from_yaml(tmp_path / "nope.yaml")


def test_that_a_list_at_the_top_level_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "list.yaml"
    path.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="mapping"):
        AVDMConfig.from_yaml(path)
