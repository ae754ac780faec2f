"""Imaging models of the stimuli: point sampling, box pixels, Gaussian acceptance; natural textures."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from avdm_common.errors import ConfigError
from avdm_uav.stimuli import (
    Eye,
    Grating,
    Imaging,
    Texture,
    TextureKind,
    Waveform,
    grating_frames,
    grating_profiles,
    texture_frames,
    texture_kinds,
)

POINT = Eye(acceptance_deg=0.0)
BOX = Eye(imaging=Imaging.BOX)
GAUSS = Eye()  # FWHM = pitch


def _profile(eye: Eye, waveform: Waveform, period_deg: float = 20.0, phase_deg: float = 0.0) -> np.ndarray:
    return grating_profiles(Grating(period_deg, 100.0, 1.0, waveform, 1, phase_deg), eye, 1)[0]


def test_that_a_point_sampled_square_wave_takes_only_its_two_values() -> None:
    p = _profile(POINT, Waveform.SQUARE, phase_deg=7.0)
    assert set(np.round(p, 9)) == {0.0, 1.0}


def test_that_a_box_pixel_straddling_an_edge_sees_the_covered_fraction() -> None:
    # 20 deg period, 2 deg pixels: an edge at 0.5 deg inside the pixel centred on row 0
    # (phase 180 + 9 deg puts an edge at x = 0.5 deg): the box sees 1/4 of one side, 3/4 of the other.
    p = _profile(BOX, Waveform.SQUARE, phase_deg=180.0 + 9.0)
    edge_px = [v for v in p if 0.01 < v < 0.99]
    assert len(edge_px) >= 2
    assert any(math.isclose(v, 0.75, abs_tol=1e-9) or math.isclose(v, 0.25, abs_tol=1e-9) for v in edge_px)
    # Away from edges a box pixel sees the plain value.
    assert p.max() == pytest.approx(1.0) and p.min() == pytest.approx(0.0)


def test_that_a_box_pixel_attenuates_a_sine_by_the_sinc_of_its_width() -> None:
    period = 8.0  # 4 pixels
    p = _profile(BOX, Waveform.SINE, period)
    amplitude = (p.max() - p.min()) / 2.0 * 2.0  # (1 + C s)/(1 + C) with C = 1: amplitude of s is 2x that of I
    assert amplitude == pytest.approx(np.sinc(2.0 / period), rel=0.02)


def test_that_the_three_models_differ_at_edges_and_agree_on_a_wide_sine() -> None:
    sq = [_profile(e, Waveform.SQUARE, phase_deg=31.0) for e in (POINT, BOX, GAUSS)]
    assert np.abs(sq[0] - sq[1]).max() > 0.1
    assert np.abs(sq[1] - sq[2]).max() > 0.01
    wide = [_profile(e, Waveform.SINE, 200.0, 31.0) for e in (POINT, BOX, GAUSS)]
    assert np.abs(wide[0] - wide[1]).max() < 1e-3 and np.abs(wide[0] - wide[2]).max() < 1e-3


def test_that_the_default_eye_keeps_the_gaussian_and_zero_width_means_point_sampling() -> None:
    assert Eye().imaging is Imaging.GAUSSIAN and Eye().label == "gauss1"
    assert POINT.label == "point" and BOX.label == "box"
    assert Eye(imaging="box").imaging is Imaging.BOX  # type: ignore[arg-type]  # a YAML string is accepted


def test_that_a_box_checkerboard_is_the_product_of_two_box_square_waves() -> None:
    g = Grating(20.0, 0.0, 1.0, Waveform.CHECKERBOARD, 1, 13.0)
    f = grating_frames(g, dataclasses.replace(BOX, rows=12, cols=12), 1)[0]
    assert f.min() >= 0.0 and f.max() <= 1.0
    assert len(np.unique(np.round(f, 6))) > 2  # pixels straddling edges are grey


@pytest.mark.parametrize("kind", list(texture_kinds()))
def test_that_natural_textures_are_seeded_drift_and_stay_in_range(kind: TextureKind) -> None:
    eye = dataclasses.replace(GAUSS, rows=20, cols=16)
    a = texture_frames(Texture(kind, 200.0, seed=3, tile_rows=256), eye, 6)
    b = texture_frames(Texture(kind, 200.0, seed=3, tile_rows=256), eye, 6)
    c = texture_frames(Texture(kind, 200.0, seed=4, tile_rows=256), eye, 6)
    assert a.shape == (6, 20, 16) and a.dtype == np.float32
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert a.min() >= 0.0 and a.max() <= 1.0 and a.std() > 0.02
    # 200 deg/s at 200 frames/s is 1 deg per frame: two frames later the rows have moved one 2-deg pixel down.
    assert np.allclose(a[2, 1:], a[0, :-1], atol=1e-4)


def test_that_box_and_gaussian_imaging_smooth_a_texture_that_point_sampling_aliases() -> None:
    eye = dataclasses.replace(GAUSS, rows=40, cols=40)
    t = Texture(TextureKind.PINK, 0.0, seed=5, tile_rows=256)

    def roughness(e: Eye) -> float:
        f = texture_frames(t, e, 1)[0].astype(np.float64)
        return float(np.mean(np.diff(f, axis=0) ** 2) / f.var())

    point, box, gauss = (
        roughness(dataclasses.replace(eye, **kw)) for kw in ({"acceptance_deg": 0.0}, {"imaging": Imaging.BOX}, {})
    )
    assert point > box and point > gauss


def test_that_bad_textures_are_refused() -> None:
    with pytest.raises(ConfigError):
        Texture(TextureKind.PINK, -1.0)
    with pytest.raises(ConfigError):
        Texture(TextureKind.PINK, 1.0, direction=0)
    with pytest.raises(ValueError):
        Texture("marble", 1.0)  # type: ignore[arg-type]
