"""Natural ground textures (avdm_common.natural_textures): seeds, range, tiling, statistics."""

from __future__ import annotations

import numpy as np
import pytest

from avdm_common import natural_textures as nt

SHAPE = (256, 256)


def _slope(tile: np.ndarray, f_lo: float, f_hi: float) -> float:
    f, p = nt.radial_power_spectrum(tile)
    sel = (f > f_lo) & (f < f_hi)
    return float(np.polyfit(np.log(f[sel]), np.log(p[sel]), 1)[0])


@pytest.mark.parametrize("pattern", sorted(nt.PATTERNS))
def test_that_a_seed_gives_the_same_tile_and_another_seed_a_different_one(pattern: str) -> None:
    a = nt.generate(pattern, 7, SHAPE)
    b = nt.generate(pattern, np.random.default_rng(7), SHAPE)
    c = nt.generate(pattern, 8, SHAPE)
    assert a.dtype == np.float32 and a.shape == SHAPE
    assert np.array_equal(a, b)
    assert np.mean(np.abs(a - c)) > 0.05


@pytest.mark.parametrize("pattern", sorted(nt.PATTERNS))
def test_that_every_pattern_lies_in_the_unit_range_and_has_contrast(pattern: str) -> None:
    a = nt.generate(pattern, 1, (128, 192))
    assert a.shape == (128, 192)
    assert float(a.min()) >= 0.0 and float(a.max()) <= 1.0
    assert float(a.std()) > 0.1


@pytest.mark.parametrize("pattern", sorted(nt.PATTERNS))
def test_that_a_tile_has_no_seam_where_it_wraps(pattern: str) -> None:
    """The step across the wrap is like any step between neighbouring texels."""
    a = nt.generate(pattern, 2, SHAPE).astype(np.float64)
    inner_x = np.mean(np.abs(np.diff(a, axis=1)))
    inner_y = np.mean(np.abs(np.diff(a, axis=0)))
    assert np.mean(np.abs(a[:, 0] - a[:, -1])) < 1.5 * inner_x
    assert np.mean(np.abs(a[0, :] - a[-1, :])) < 1.5 * inner_y


def test_that_pink_noise_has_a_radial_power_slope_of_minus_one() -> None:
    tile = nt.pink_noise(3, (512, 512))
    assert _slope(tile, 4 / 512, 0.2) == pytest.approx(-1.0, abs=0.15)
    assert float(tile.mean()) == pytest.approx(0.5, abs=0.01)
    assert float(tile.std()) == pytest.approx(0.15, abs=0.01)


def test_that_the_exponent_sets_the_slope_and_the_band_limits_the_structure() -> None:
    white = nt.pink_noise(3, (512, 512), exponent=0.0)
    brown = nt.pink_noise(3, (512, 512), exponent=2.0, rms=0.1)
    assert _slope(white, 4 / 512, 0.4) == pytest.approx(1.0, abs=0.15)  # flat PSD: annulus power grows as f
    assert _slope(brown, 4 / 512, 0.2) == pytest.approx(-3.0, abs=0.3)
    fine_cut = nt.pink_noise(3, (512, 512), min_period=16.0)
    f, p = nt.radial_power_spectrum(fine_cut)
    assert p[f > 1 / 12].max() < 1e-6 * p.max()  # nothing finer than 16 texels (with a bin's margin)


def test_that_random_dots_cover_the_requested_fraction_with_discs_of_the_requested_size() -> None:
    tile = nt.random_dots(4, (512, 512), radius_min=6.0, radius_max=6.0, coverage=0.2)
    assert float(tile.mean()) == pytest.approx(0.2, abs=0.02)  # antialiased rims count by area
    # inside a disc 1, outside 0; grey only on rims about two texels wide (the rim's
    # antialiasing and the sub-texel placement): 2 x 2 pi r of each disc's pi r^2 (0.67 of it)
    inside, grey = float(np.mean(tile > 0.999)), float(np.mean((tile > 0.001) & (tile < 0.999)))
    assert inside > 0.1
    assert grey < 0.8 * 0.2 + 0.02


def test_that_grass_is_oriented_along_its_blades() -> None:
    """Blades along x: the image changes much more across them (y) than along them (x)."""
    tile = nt.grass(5, SHAPE, orientation_deg=0.0, spread_deg=0.0, orientations=1).astype(np.float64)
    along = np.mean(np.abs(np.diff(tile, axis=1)))
    across = np.mean(np.abs(np.diff(tile, axis=0)))
    assert across > 4.0 * along


def test_that_gravel_has_stones_of_the_requested_size_with_dark_gaps() -> None:
    tile = nt.gravel(6, (400, 400), stone=20.0, gap=2.0, gap_value=0.05)
    assert float(np.mean(tile < 0.06)) == pytest.approx(
        0.2, abs=0.08
    )  # 2-texel gaps between 20-texel stones: about a fifth of the area
    # the autocorrelation falls to half within about a stone's radius
    a = tile - tile.mean()
    ac = np.fft.irfft2(np.abs(np.fft.rfft2(a)) ** 2, s=a.shape)[0]
    ac /= ac[0]
    half = int(np.argmax(ac < 0.5))
    assert 3 <= half <= 12


def test_that_unknown_patterns_and_bad_parameters_are_refused_by_name() -> None:
    with pytest.raises(ValueError, match="available: pink, dots, grass, gravel"):
        nt.generate("moss", 0, SHAPE)
    with pytest.raises(ValueError, match="min_period"):
        nt.pink_noise(0, SHAPE, min_period=1.0)
    with pytest.raises(ValueError, match="coverage"):
        nt.random_dots(0, SHAPE, coverage=1.0)
    with pytest.raises(ValueError, match="shape"):
        nt.gravel(0, (4, 4))
    with pytest.raises(TypeError, match="rng"):
        nt.grass(1.5, SHAPE)  # type: ignore[arg-type]
