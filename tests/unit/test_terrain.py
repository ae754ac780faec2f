"""Terrain profiles: each kind's shape, seeds, the CSV loader and its errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from avdm_common.errors import ConfigError
from sim_bridge.terrain import X_START_M, Terrain, TerrainConfig, TerrainKind


def _xs(terrain: Terrain) -> np.ndarray:
    return terrain.x0_m + terrain.dx_m * np.arange(terrain.heights_m.size)


def _local_maxima(h: np.ndarray) -> np.ndarray:
    return np.nonzero((h[1:-1] > h[:-2]) & (h[1:-1] >= h[2:]))[0] + 1


@pytest.mark.parametrize("kind", [TerrainKind.HILLS, TerrainKind.MOUNTAIN])
def test_that_a_profile_is_the_same_for_a_seed_and_differs_across_seeds(kind: TerrainKind) -> None:
    config = TerrainConfig(kind=kind)
    a, b, c = Terrain(config, seed=4), Terrain(config, seed=4), Terrain(config, seed=5)
    assert np.array_equal(a.heights_m, b.heights_m)
    assert not np.allclose(a.heights_m, c.heights_m, atol=1e-3)


def test_that_flat_ground_is_level_at_the_datum() -> None:
    t = Terrain(TerrainConfig(), seed=3)
    assert np.all(t.heights_m == 0.0)
    assert t.max_slope == 0.0
    assert t.x0_m == X_START_M


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_that_hills_have_peak_to_peak_twice_the_amplitude_and_period_the_wavelength(seed: int) -> None:
    config = TerrainConfig(kind=TerrainKind.HILLS, amplitude_m=0.3, wavelength_m=6.0, lead_in_m=10.0)
    t = Terrain(config, seed=seed)
    x = np.linspace(config.lead_in_m + config.wavelength_m, 300.0, 200_001)
    h = t.height_m(x)
    assert h.max() - h.min() == pytest.approx(2 * config.amplitude_m, abs=1e-4)  # 1 cm samples clip a peak by ~1e-5
    assert np.allclose(t.height_m(x + config.wavelength_m), h, atol=1e-6)  # periodic with the wavelength
    # ... and not with a shorter period: the peaks are one wavelength apart
    peaks = x[_local_maxima(h)]
    assert np.allclose(np.diff(peaks), config.wavelength_m, atol=0.01)


def test_that_hills_start_from_the_flat_lead_in_smoothly() -> None:
    config = TerrainConfig(kind=TerrainKind.HILLS, lead_in_m=8.0)
    t = Terrain(config, seed=7)
    assert np.all(t.height_m(np.linspace(X_START_M, 8.0, 1000)) == 0.0)
    # the entry has no kink: the slope just after the lead-in is tiny
    assert abs(t.height_m(8.05) - t.height_m(8.0)) / 0.05 < 0.01
    assert t.max_slope == pytest.approx(2 * np.pi * config.amplitude_m / config.wavelength_m, rel=0.02)


def test_that_the_seed_sets_the_phase_of_the_hills() -> None:
    config = TerrainConfig(kind=TerrainKind.HILLS)
    x = np.linspace(30.0, 38.0, 801)
    a, b = Terrain(config, seed=0).height_m(x), Terrain(config, seed=1).height_m(x)
    assert np.ptp(a) == pytest.approx(np.ptp(b), abs=1e-4)  # the same hills, shifted
    assert np.abs(a - b).max() > 0.05


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_that_mountain_peaks_reach_the_peak_height_and_stay_gentle(seed: int) -> None:
    config = TerrainConfig(kind=TerrainKind.MOUNTAIN, peak_height_m=1.5)
    t = Terrain(config, seed=seed)
    assert t.heights_m.max() == pytest.approx(1.5, abs=1e-12)
    assert t.heights_m.min() >= 0.0
    assert np.all(t.height_m(np.linspace(X_START_M, config.lead_in_m, 500)) == 0.0)  # the flat lead-in
    assert t.max_slope < 0.6 * 1.5  # about 0.3 per metre of peak height at feature_length 5 m
    h = t.heights_m
    peaks = h[_local_maxima(h)]
    assert len(peaks) > 20  # many peaks over 400 m ...
    assert np.std(peaks) > 0.1 * 1.5  # ... of different heights: irregular
    valleys = -h[_local_maxima(-h)]
    assert valleys.min() < 0.3 * 1.5  # with valleys between them


def test_that_height_is_the_exact_linear_interpolation_of_the_samples() -> None:
    t = Terrain(TerrainConfig(kind=TerrainKind.MOUNTAIN), seed=2)
    xs = _xs(t)
    mid = 0.5 * (xs[1000:2000] + xs[1001:2001])
    assert np.allclose(t.height_m(mid), 0.5 * (t.heights_m[1000:2000] + t.heights_m[1001:2001]), atol=1e-12)
    assert np.allclose(t.height_m(mid), np.interp(mid, xs, t.heights_m), atol=1e-12)
    k = 1234
    assert t.height_m(float(xs[k])) == pytest.approx(t.heights_m[k], abs=1e-12)
    assert isinstance(t.height_m(3.0), float)
    assert t.height_m(np.array([1.0, 2.0])).shape == (2,)
    assert t.height_m(-1000.0) == t.heights_m[0]
    assert t.height_m(1e6) == t.heights_m[-1]  # the end value holds beyond the profile


@pytest.mark.parametrize("kind", [k for k in TerrainKind if k is not TerrainKind.FILE])
def test_that_scalar_and_array_heights_agree_bit_for_bit(kind: TerrainKind) -> None:
    """The physics step asks one float at a time (a fast path without numpy); the camera
    asks arrays. Both must give the same bits, at and between samples and beyond the ends."""
    t = Terrain(TerrainConfig(kind=kind), seed=5)
    rng = np.random.default_rng(0)
    xs = np.concatenate([
        rng.uniform(X_START_M - 10.0, t.config.length_m + 10.0, 3000),
        _xs(t)[::97],  # exactly on samples
        [-1e9, X_START_M, X_START_M + 1e-12, 0.0, -0.0, t.config.length_m, t.config.length_m - 1e-12, 1e9],
    ])  # fmt: skip
    array = t.height_m(xs)
    scalar = [t.height_m(x) for x in xs.tolist()]
    assert all(type(h) is float for h in scalar)
    assert np.array_equal(np.array(scalar).view(np.int64), array.view(np.int64))
    # np.float64 (a float), ints and other numpy scalars take the scalar path too.
    assert [t.height_m(x) for x in xs[:100]] == scalar[:100]
    for x in (-25, 0, 3, 17, 399, 400, 5000):
        assert t.height_m(x) == t.height_m(float(x)) == t.height_m(np.array([x], np.float64))[0]
    assert isinstance(t.height_m(np.float32(3.25)), float) and isinstance(t.height_m(np.array(3.25)), float)


def _csv(tmp_path: Path, text: str, name: str = "profile.csv") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_that_a_csv_profile_is_linearly_interpolated_and_relative_to_the_base_dir(tmp_path: Path) -> None:
    _csv(tmp_path, "distance_m,height_m\n0,0\n10,1.0\n20,-0.5\n25.5,-0.5\n")
    t = Terrain(TerrainConfig(kind=TerrainKind.FILE, file=Path("profile.csv")), base_dir=tmp_path)
    assert t.height_m(5.0) == pytest.approx(0.5, abs=1e-9)
    assert t.height_m(15.0) == pytest.approx(0.25, abs=1e-9)
    assert t.height_m(12.5) == pytest.approx(0.625, abs=1e-9)
    assert t.height_m(-10.0) == pytest.approx(0.0)  # the first value holds before the file starts
    assert t.height_m(300.0) == pytest.approx(-0.5)  # the last holds after it ends
    assert t.max_slope == pytest.approx(0.15, abs=1e-9)


def test_that_a_missing_csv_names_the_path(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"file: .*nope\.csv: file not found"):
        Terrain(TerrainConfig(kind=TerrainKind.FILE, file=Path("nope.csv")), base_dir=tmp_path)


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("distance,height\n0,0\n1,1\n", r"line 1: the header must be exactly 'distance_m,height_m'"),
        ("", r"line 1: the header must be exactly"),
        ("distance_m,height_m\n0,0\n1,abc\n", r"line 3: height_m is not a number: 'abc'"),
        ("distance_m,height_m\n0,0\nx,1\n", r"line 3: distance_m is not a number"),
        ("distance_m,height_m\n0,0\n2,1\n1,0\n", r"line 4: distance_m must increase"),
        ("distance_m,height_m\n0,0\n0,1\n", r"line 3: distance_m must increase"),
        ("distance_m,height_m\n0,0\n1,nan\n", r"line 3: height_m must be finite"),
        ("distance_m,height_m\n0,0\n1,1,2\n", r"line 3: expected 2 values, got 3"),
        ("distance_m,height_m\n0,0\n", r"needs at least 2 data rows"),
    ],
)
def test_that_a_bad_csv_is_rejected_naming_the_file_and_line(tmp_path: Path, text: str, problem: str) -> None:
    path = _csv(tmp_path, text, "bad.csv")
    with pytest.raises(ConfigError, match=r"bad\.csv: " + problem):
        Terrain(TerrainConfig(kind=TerrainKind.FILE, file=path))


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"kind": "volcano"}, "kind"),
        ({"wavelength_m": 0.0}, "wavelength_m"),
        ({"amplitude_m": -0.1}, "amplitude_m"),
        ({"lead_in_m": -1.0}, "lead_in_m"),
        ({"length_m": 5.0}, "length_m"),
        ({"peak_height_m": float("nan")}, "peak_height_m"),
        ({"feature_length_m": 0.0}, "feature_length_m"),
        ({"sample_m": 0.0}, "sample_m"),
        ({"sample_m": 1e-7}, "sample_m"),
        ({"kind": "file"}, "file"),
        ({"kind": "hills", "file": Path("x.csv")}, "file"),
    ],
)
def test_that_a_bad_terrain_config_names_the_key(kwargs: dict, key: str) -> None:
    with pytest.raises(ConfigError, match=rf"^{key}: "):
        TerrainConfig(**kwargs)


def test_that_the_kind_may_be_given_as_its_string() -> None:
    assert TerrainConfig(kind="mountain").kind is TerrainKind.MOUNTAIN  # type: ignore[arg-type]
