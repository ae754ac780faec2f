"""The model's commands end to end: gratings, fit and bench write what they promise."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from avdm_uav.cli import main
from avdm_uav.commands import bench, fit, gratings
from avdm_uav.detectors.config import PeersConfig
from avdm_uav.model import AVDM, AVDMConfig
from tests.conftest import CONFIGS


@pytest.mark.slow
def test_that_the_grating_sweep_writes_json_figures_and_a_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["gratings", "--out", str(tmp_path), "--quick", "--detectors", "avdm,avdm-cal,hr,farneback"])
    assert code == 0
    doc = json.loads((tmp_path / "gratings.json").read_text())
    names = {p["detector"] for p in doc["points"]}
    assert names == {"avdm", "avdm-cal", "hr", "farneback"}
    first = doc["points"][0]
    for key in ("detector", "waveform", "period_deg", "contrast", "omega_true_deg_s", "omega_decoded_deg_s"):
        assert key in first
    for png in ("fig4_decoding.png", "contrast.png", "detectors.png", "direction.png"):
        assert (tmp_path / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = capsys.readouterr().out
    assert "avdm-cal" in table and "median" in table
    cal = next(m for m in doc["metrics"] if m["detector"] == "avdm-cal")
    assert cal["median_rel_error"] < 0.05  # the calibrated decoder on the quick sweep


def test_that_gratings_refuses_an_unknown_detector(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["gratings", "--out", str(tmp_path), "--quick", "--detectors", "avdm,nope"]) == 2
    assert "available" in capsys.readouterr().err


@pytest.mark.slow
def test_that_fit_writes_a_config_that_loads_and_decodes(tmp_path: Path) -> None:
    out, peers_out = tmp_path / "fitted.yaml", tmp_path / "peers.yaml"
    result = fit.run(AVDMConfig(), out, PeersConfig(), peers_out, fit.QUICK, command="test fit", quiet=True)
    loaded = AVDMConfig.from_yaml(out)
    assert loaded.decoder == result.decoder
    assert loaded.decoder.fitted_by == "test fit" and loaded.decoder.fitted_frame_rate_hz == 200.0
    assert "fitted by: test fit" in out.read_text()
    AVDM(loaded)  # the calibrated decoder builds from the written table
    assert PeersConfig.from_yaml(peers_out).hr.decoder.fitted_by == "test fit"


def test_that_bench_prints_and_writes_its_figures(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rows = bench.run(((20, 16),), AVDMConfig.from_yaml(CONFIGS / "avdm.yaml"), seconds=0.05, json_path=tmp_path / "b.json")
    assert rows[0].avdm_fps > 0 and rows[0].farneback_fps > 0 and rows[0].avdm_memory_bytes > 0
    assert json.loads((tmp_path / "b.json").read_text())[0]["rows"] == 20
    assert "Farneback" in capsys.readouterr().out


def test_that_a_broken_config_is_an_error_message_not_a_traceback(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("alpha: 3\n")
    assert main(["bench", "--config", str(bad), "--seconds", "0.01"]) == 2
    err = capsys.readouterr().err
    assert "alpha" in err and "Traceback" not in err


def test_that_the_quick_specs_are_small() -> None:
    assert len(gratings.QUICK.points()) < 100
