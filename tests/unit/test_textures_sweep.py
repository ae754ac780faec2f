"""The flat-ground texture sweep (`avdm-uav textures`): its truth, its output, its errors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from avdm_uav.cli import main
from avdm_uav.commands import textures as command
from avdm_uav.experiments import textures as tx
from avdm_uav.model import AVDMConfig
from sim_bridge.camera import CameraConfig
from tests.conftest import CONFIGS

TINY = tx.TexturesSpec(
    grounds=("pink",), heights_m=(1.0,), omegas_deg_s=(150.0,), settle_s=0.12, measure_s=0.2, fault_measure_s=0.2
)


def test_that_the_regions_truth_is_the_mean_cos_squared_of_its_rows() -> None:
    """Equiangular rows 2 deg apart, the central 30 of 66: theta = +-1, +-3, ..., +-29 deg."""
    theta = np.radians(np.arange(-29.0, 30.0, 2.0))
    assert tx.roi_cos2(CameraConfig(), 30) == pytest.approx(float(np.mean(np.cos(theta) ** 2)), abs=1e-12)
    assert tx.roi_cos2(CameraConfig(), 30) == pytest.approx(0.914, abs=0.001)
    assert tx.roi_cos2(CameraConfig(rows=66), 66) < tx.roi_cos2(CameraConfig(), 10) < 1.0


def test_that_a_grating_is_laid_with_the_same_angular_period_at_every_height() -> None:
    sine = tx.GROUNDS["sine"]
    for h in (0.5, 5.0):
        assert sine.texture_at(h).period_m == pytest.approx(h * math.radians(tx.GRATING_PERIOD_DEG))
    assert tx.GROUNDS["pink"].texture_at(5.0) is tx.GROUNDS["pink"].texture


def test_that_the_sweep_writes_its_table_and_farneback_reads_1_over_f_ground_near_the_truth(tmp_path: Path) -> None:
    config = AVDMConfig.from_yaml(CONFIGS / "avdm.yaml")
    sums = command.run(tmp_path, ["farneback", "avdm-cal"], config, spec=TINY, jobs=1, quiet=True)
    doc = json.loads((tmp_path / "textures.json").read_text())
    assert {"spec", "truth", "grounds", "detectors", "summary", "grounds_metrics", "points", "wall_s"} <= set(doc)
    assert doc["detectors"] == ["farneback", "avdm-cal"] and [s.detector for s in sums] == doc["detectors"]
    assert doc["truth"]["roi_cos2"] == pytest.approx(tx.roi_cos2(CameraConfig(), 30))
    assert (tmp_path / "textures_decoding.png").stat().st_size > 0 and (tmp_path / "bias_height.png").stat().st_size > 0
    points = doc["points"]
    assert {p["case"] for p in points} == {"sweep", "static", "drop"}
    sweep = [p for p in points if p["case"] == "sweep" and p["detector"] == "farneback"]
    assert len(sweep) == 1
    p = sweep[0]
    assert p["omega_nadir_deg_s"] == 150.0 and p["omega_roi_deg_s"] == pytest.approx(150.0 * doc["truth"]["roi_cos2"])
    assert p["textured"] and p["valid_fraction"] > 0.9
    assert 0.0 <= p["usable_fraction"] <= p["valid_fraction"]  # usable: valid and at least min_confidence sure
    # Farneback pools its inner rows only (border_px 4), whose mean cos^2 is 4.2 % above the region's: +5 % here
    assert p["omega_decoded_deg_s"] == pytest.approx(p["omega_roi_deg_s"], rel=0.08)
    static = next(q for q in points if q["case"] == "static" and q["detector"] == "farneback")
    assert static["omega_nadir_deg_s"] == 0.0 and static["omega_roi_deg_s"] == 0.0
    drop = next(q for q in points if q["case"] == "drop" and q["detector"] == "farneback")
    assert drop["frames"] == 40 - 40 // TINY.drop_every  # 0.2 s at 200 Hz, one frame in ten never delivered
    summary = doc["summary"][0]
    assert set(summary["targets"]) == {"natural_median", "natural_p90", "spread", "static", "drop"}


def test_that_a_bad_out_is_one_line_and_exit_code_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    assert main(["textures", "--out", str(blocker), "--quick"]) == 2
    err = capsys.readouterr().err
    assert err.strip() == f"avdm-uav textures: error: --out {blocker}: exists and is not a directory"
    assert main(["textures", "--out", str(tmp_path / "o"), "--detectors", "nope", "--quick"]) == 2
    assert "unknown detector 'nope'" in capsys.readouterr().err


def test_that_an_unknown_ground_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match="unknown ground 'moss'"):
        tx.TexturesSpec(grounds=("moss",))


def _point(ground: str, h: float, decoded: float, usable: float, usable_fraction: float) -> tx.PointResult:
    return tx.PointResult(
        "avdm-ms", ground, "natural", h, "sweep", 100.0, 100.0, decoded, 1.0, decoded, 0.1, True, 1.0, 100,
        omega_usable_deg_s=usable, usable_fraction=usable_fraction,
    )  # fmt: skip


def test_that_the_usable_view_keeps_only_sure_estimates_and_says_how_much_they_cover() -> None:
    # snow-rock: garbage (+80 %) from its valid estimates, +5 % from the sure ones, which cover 40 % of its frames
    pts = [
        _point("snow-rock", 1.0, 180.0, 105.0, 0.4),
        _point("pink", 1.0, 98.0, 98.0, 1.0),
        _point("dots", 1.0, 102.0, math.nan, 0.0),
    ]
    gms = tx.ground_metrics(pts)
    (s,) = tx.summaries(pts, gms)
    assert s.spread_by_height["1"] == pytest.approx(82.0)  # the targets' view counts every valid estimate
    assert s.targets["spread"] is False
    # the usable view: dots has no sure estimate (-100 %), so its spread is 105 points and it cannot look better
    assert s.usable_spread_by_height["1"] == pytest.approx(105.0)
    assert s.usable_fraction == pytest.approx((0.4 + 1.0 + 0.0) / 3)
    assert s.usable_natural_median == pytest.approx(0.05) and s.usable_natural_p90 == pytest.approx(0.81)
    assert "What the companion acts on" in command.format_table(gms, [s], TINY, 0.914)


def test_that_the_sweep_counts_an_estimate_as_usable_from_the_companions_min_confidence() -> None:
    from avdm_uav.control.config import ControllerConfig

    assert tx.USABLE_CONFIDENCE == ControllerConfig().min_confidence > 0.0
