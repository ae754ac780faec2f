"""The multiscale tables' correction for natural textures (``config.SaturationTable``): its
compiled trilinear lookup, its checks, its YAML round trip, and its fit (a kernel mean of
the table's residuals that falls to no correction away from what the fit saw)."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from avdm_common.errors import ConfigError
from avdm_uav.configfiles import render_avdm_yaml
from avdm_uav.experiments.fitting import (
    SATURATION_MAX_SHIFT_PX,
    FitSpec,
    SaturationPoint,
    collect_saturation,
    fit_saturation_table,
)
from avdm_uav.model import AVDMConfig
from avdm_uav.model import kernels as K
from avdm_uav.model.config import SaturationTable
from avdm_uav.paths import DEFAULT_AVDM_CONFIG

S_NODES = (0.0, 0.5, 1.0)
K_NODES = (-0.5, 0.0, 0.5, 1.0)
Q_NODES = (10.0, 100.0, 1000.0)


def _linear_table() -> SaturationTable:
    """log ratio = 0.2 s - 0.1 k + 0.05 log10 q at every node: trilinear reproduces it exactly between nodes."""
    values = [0.2 * s - 0.1 * k + 0.05 * math.log10(q) for s, k, q in itertools.product(S_NODES, K_NODES, Q_NODES)]
    return SaturationTable(S_NODES, K_NODES, Q_NODES, tuple(values))


def _packed(t: SaturationTable) -> np.ndarray:
    return K.pack_saturation(t.sharpness_nodes, t.kappa_nodes, t.q_nodes_deg_s, t.log_ratio)


def test_that_the_lookup_is_trilinear_between_the_nodes_and_clamped_beyond() -> None:
    sat = _packed(_linear_table())
    for s, k, q in ((0.3, 0.2, 50.0), (0.9, -0.4, 700.0), (0.5, 0.5, 100.0)):
        want = 0.2 * s - 0.1 * k + 0.05 * math.log10(q)
        assert K.saturation_log_ratio(s, k, math.log(q), sat) == pytest.approx(want, abs=1e-12)
    # beyond the nodes: the edge's value (no extrapolation)
    assert K.saturation_log_ratio(2.0, -3.0, math.log(1e5), sat) == pytest.approx(0.2 * 1.0 + 0.05 + 0.05 * 3, abs=1e-12)
    assert K.saturation_log_ratio(-1.0, 9.0, math.log(1.0), sat) == pytest.approx(-0.1 + 0.05, abs=1e-12)


def test_that_no_correction_or_a_coordinate_that_is_not_finite_gives_zero() -> None:
    assert K.saturation_log_ratio(0.3, 0.2, 4.0, K.EMPTY_SATURATION) == 0.0
    sat = _packed(_linear_table())
    for args in ((math.nan, 0.2, 4.0), (0.3, math.nan, 4.0), (0.3, 0.2, math.inf)):
        assert K.saturation_log_ratio(*args, sat) == 0.0


@pytest.mark.parametrize(
    ("change", "key"),
    [
        ({"sharpness_nodes": (0.0, 0.0, 1.0)}, "sharpness_nodes"),
        ({"kappa_nodes": (0.5,)}, "kappa_nodes"),
        ({"q_nodes_deg_s": (-1.0, 10.0, 100.0)}, "q_nodes_deg_s"),
        ({"log_ratio": (0.0,) * 5}, "log_ratio"),
        ({"log_ratio": (math.nan,) * 36}, "log_ratio"),
    ],
)
def test_that_a_malformed_correction_is_refused_naming_its_key(change: dict[str, object], key: str) -> None:
    with pytest.raises(ConfigError, match=key):
        dataclasses.replace(_linear_table(), **change)


def test_that_a_correction_needs_one_table_per_scale() -> None:
    config = AVDMConfig.from_yaml(DEFAULT_AVDM_CONFIG)
    ms = config.decoder.multiscale
    assert ms is not None
    with pytest.raises(ConfigError, match="saturation"):
        dataclasses.replace(ms, saturation=(_linear_table(),))


def test_that_a_config_with_corrections_round_trips_through_its_yaml(tmp_path) -> None:  # type: ignore[no-untyped-def]
    config = AVDMConfig.from_yaml(DEFAULT_AVDM_CONFIG)
    ms = config.decoder.multiscale
    assert ms is not None
    rng = np.random.default_rng(3)
    sat = tuple(
        dataclasses.replace(_linear_table(), log_ratio=tuple(round(float(v), 5) for v in rng.uniform(-0.5, 0.5, 36)))
        for _ in ms.tables
    )
    sat = (dataclasses.replace(sat[0], log_ratio=(1e-05, -0.0, *sat[0].log_ratio[2:])), *sat[1:])  # tiny and signed zeros
    fitted = dataclasses.replace(
        config, decoder=dataclasses.replace(config.decoder, multiscale=dataclasses.replace(ms, saturation=sat))
    )
    path = tmp_path / "avdm.yaml"
    path.write_text(render_avdm_yaml(fitted))
    back = AVDMConfig.from_yaml(path)
    assert back.decoder.multiscale is not None
    assert back.decoder.multiscale.saturation == sat
    assert back == fitted
    # the calibrated decoder's own correction (a config of one's own) is written too, not dropped
    own = dataclasses.replace(fitted, decoder=dataclasses.replace(fitted.decoder, saturation=sat[1]))
    path.write_text(render_avdm_yaml(own))
    assert AVDMConfig.from_yaml(path) == own


def _point(s: float, k: float, q: float, log_ratio: float, stimulus: str = "pink") -> SaturationPoint:
    omega_table = 100.0
    return SaturationPoint(stimulus, omega_table * math.exp(log_ratio), s, k, q, omega_table)


def test_that_the_fit_is_the_residual_where_the_fit_saw_it_and_no_correction_far_from_it() -> None:
    rng = np.random.default_rng(0)
    textures = [_point(0.3 + 0.01 * rng.standard_normal(), 0.4, 200.0, -0.15) for _ in range(40)]
    gratings = [_point(0.9, 0.9, 200.0, 0.0, "sine") for _ in range(40)]
    t = fit_saturation_table(textures + gratings, (20.0, 200.0, 2000.0))
    sat = _packed(t)
    near_textures = K.saturation_log_ratio(0.3, 0.4, math.log(200.0), sat)
    assert -0.15 <= near_textures < -0.13  # the textures' residual, a little pulled toward 0
    assert abs(K.saturation_log_ratio(0.9, 0.9, math.log(200.0), sat)) < 1e-3  # the gratings': none
    assert abs(K.saturation_log_ratio(0.3, -0.5, math.log(20.0), sat)) < 1e-3  # nothing seen there: none
    assert all(abs(v) <= 0.15 for v in t.log_ratio)


def test_that_the_collection_measures_gratings_and_textures_at_every_scale_up_to_two_pixels_a_frame() -> None:
    config = AVDMConfig.from_yaml(DEFAULT_AVDM_CONFIG)
    spec = FitSpec(
        period_nodes_deg=(40.0, 80.0),
        omega_nodes_deg_s=(60.0, 600.0, 2500.0),
        multiscale_widths=(0.0,),
        min_measure_s=0.2,
        max_measure_s=0.3,
        saturation_kinds=("dots",),
        saturation_seeds=(1,),
        saturation_scales_deg=(9.0,),
    )
    points = collect_saturation(config, spec)
    assert set(points) == {1, 2, 4}
    for k, ps in points.items():
        assert {p.stimulus for p in ps} >= {"dots", "sine"}
        assert all(p.omega_deg_s <= SATURATION_MAX_SHIFT_PX * 2.0 * k * 200.0 for p in ps)
        slow = [p for p in ps if p.omega_deg_s == 60.0]
        assert slow and all(abs(p.log_ratio) < 0.3 for p in slow)  # the table is close at a tenth of a pixel a frame
    assert not any(p.omega_deg_s == 2500.0 for p in points[1])  # 6 pixels a frame at scale 1: aliased, not fitted
    assert any(p.omega_deg_s == 2500.0 for p in points[4])  # 1.6 at scale 4
