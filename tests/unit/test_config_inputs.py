"""Malformed companion configs: one ConfigError line naming the file and the key, never an
OverflowError, a MemoryError or an accepted infinity (issue #11 item 12; the cases a fuzz of
``load_settings`` over the shipped configs found)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from avdm_common.errors import ConfigError
from avdm_uav.cli import main
from avdm_uav.settings import load_settings
from tests.conftest import CONFIGS


def _companion(tmp_path: Path, sections: dict, model: dict | None = None) -> Path:
    """A companion file with ``sections`` over the defaults, next to a copy of the shipped model."""
    data = yaml.safe_load((CONFIGS / "avdm.yaml").read_text())
    data.update(model or {})
    (tmp_path / "avdm.yaml").write_text(yaml.safe_dump(data))
    path = tmp_path / "companion.yaml"
    path.write_text(yaml.safe_dump({"model": "avdm.yaml", **sections}))
    return path


@pytest.mark.parametrize(
    ("sections", "key", "needle"),
    [
        ({"setpoint_rate_hz": float("inf")}, "setpoint_rate_hz", "finite"),
        ({"setpoint_rate_hz": 1e308}, "setpoint_rate_hz", "(0, 1000] Hz"),
        ({"setpoint_rate_hz": -1}, "setpoint_rate_hz", "(0, 1000] Hz"),
        ({"setpoint_rate_hz": float("nan")}, "setpoint_rate_hz", "NaN"),
        ({"setpoint_rate_hz": "text"}, "setpoint_rate_hz", "must be a number"),
        ({"camera": {"rows": 1e308}}, "camera.rows", "at most"),
        ({"camera": {"cols": 1e308}}, "camera.cols", "at most"),
        ({"camera": {"rows": 30000, "cols": 30000}}, "camera.rows", "more than a camera frame can be"),
        ({"camera": {"frame_rate_hz": 1e308}}, "camera.frame_rate_hz", "at most 10000 Hz"),
        ({"controller": {"max_climb_m_s": float("inf")}}, "controller.max_climb_m_s", "finite"),
        ({"controller": {"hold_s": float("-inf")}}, "controller.hold_s", "finite"),
        ({"controller": {"mass_kg": "heavy"}}, "controller.mass_kg", "must be a number"),
        ({"controller": {"kalman": {"process_noise_deg_s2": float("inf")}}}, "controller.kalman.process_noise_deg_s2", "finite"),
        ({"companion": {"roi_rows": -1}}, "roi_rows", ">= 8"),
        ({"companion": {"cruise_m_s": float("nan")}}, "companion.cruise_m_s", "NaN"),
        ({"companion": {"no_such_key": 1}}, "companion.no_such_key", "unknown key"),
        ({"no_such_section": 1}, "no_such_section", "unknown key"),
    ],
)
def test_that_a_bad_companion_value_is_one_config_error_naming_the_file_and_key(
    tmp_path: Path, sections: dict, key: str, needle: str
) -> None:
    path = _companion(tmp_path, sections)
    with pytest.raises(ConfigError) as info:
        load_settings(path)
    msg = str(info.value)
    assert "\n" not in msg and str(path) in msg and key in msg and needle in msg, msg


@pytest.mark.parametrize(
    ("model", "key"),
    [({"tau_s": 1e308}, "tau_s"), ({"window_s": 1e308}, "window_s"), ({"persistence_mu": 1e308}, "persistence_mu")],
)
def test_that_a_model_value_that_overflowed_is_a_config_error_naming_the_model_file_and_key(
    tmp_path: Path, model: dict, key: str
) -> None:
    path = _companion(tmp_path, {}, model)
    with pytest.raises(ConfigError, match=rf"avdm\.yaml: {key}: must be at most"):
        load_settings(path)


def test_that_fly_with_a_malformed_config_exits_2_with_one_line_naming_the_key(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _companion(tmp_path, {"setpoint_rate_hz": float("inf")})
    rc = main(["fly", "--connect", "udpin:127.0.0.1:9", "--camera", str(tmp_path), "--config", str(path),
               "--out", str(tmp_path / "out"), "--connect-timeout", "0.1"])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert err.startswith("avdm-uav fly: error: ") and "setpoint_rate_hz: must be a finite number, got inf" in err


def test_that_every_shipped_companion_config_still_loads() -> None:
    assert load_settings(CONFIGS / "companion.yaml").settings.setpoint_rate_hz > 0
    for scenario in sorted((CONFIGS / "scenarios").glob("*.yaml")):
        assert load_settings(scenario).model.rows >= 8, scenario
