"""The simulator's natural and photo grounds (sim_bridge.textures): seeds, levels, keys, the pre-filter."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from avdm_common.configio import build
from avdm_common.errors import ConfigError
from avdm_common.natural_textures import radial_power_spectrum
from sim_bridge.textures import GroundTexture, NaturalPattern, TextureConfig, TextureKind, photo_available
from tests.conftest import REPO

SMALL = {"tile_m": 2.56, "texel_m": 0.01}  # 256 x 256 texels


@pytest.mark.parametrize("pattern", list(NaturalPattern))
def test_that_a_natural_ground_is_the_same_for_a_seed_and_another_for_another_seed(pattern: NaturalPattern) -> None:
    feature = None if pattern is NaturalPattern.PINK else 0.1
    config = TextureConfig(kind=TextureKind.NATURAL, pattern=pattern, feature_m=feature, **SMALL)
    a, b, c = GroundTexture(config, seed=3), GroundTexture(config, seed=3), GroundTexture(config, seed=4)
    assert a.shape == (256, 256) and a.texel_m == pytest.approx(0.01)
    assert np.array_equal(a.tile, b.tile) and (a.origin_x_m, a.origin_y_m) == (b.origin_x_m, b.origin_y_m)
    assert float(np.mean(np.abs(a.tile - c.tile))) > 0.01


def test_that_natural_levels_follow_brightness_and_contrast() -> None:
    """Dots are 0 or 1 in the generator: on the ground the brightness and b (1 - C) / (1 + C)."""
    config = TextureConfig(kind="natural", pattern="dots", feature_m=0.2, brightness=0.8, contrast=0.6, **SMALL)  # type: ignore[arg-type]
    tile = GroundTexture(config, seed=1).tile
    assert float(tile.max()) == pytest.approx(0.8, abs=1e-6)
    assert float(tile.min()) == pytest.approx(0.8 * 0.4 / 1.6, abs=1e-6)


def test_that_a_natural_ground_defaults_to_1_over_f_noise_over_the_whole_tile() -> None:
    config = build(TextureConfig, {"kind": "natural", **SMALL})
    assert config.pattern is NaturalPattern.PINK
    f, p = radial_power_spectrum(GroundTexture(config, seed=0).tile)
    sel = (f > 4 / 256) & (f < 0.2)
    assert float(np.polyfit(np.log(f[sel]), np.log(p[sel]), 1)[0]) == pytest.approx(-1.0, abs=0.2)


@pytest.mark.parametrize(
    ("mapping", "key"),
    [
        ({"kind": "natural", "pattern": "moss"}, "pattern"),
        ({"kind": "sine", "pattern": "pink"}, "pattern"),
        ({"kind": "snow-rock", "feature_m": 0.1}, "feature_m"),
        ({"kind": "natural", "feature_m": 0.001}, "feature_m"),
        ({"kind": "natural", "feature_m": 30.0}, "feature_m"),
        ({"kind": "natural", "feature_m": "big"}, "feature_m"),
        ({"kind": "photo"}, "photo"),
        ({"kind": "photo", "photo": "lawn"}, "photo"),
        ({"kind": "sine", "photo": "grass"}, "photo"),
        ({"kind": "photo", "photo": "brick", "size_m": [1.0, -1.0]}, "size_m"),
        ({"kind": "natural", "size_m": [1.0, 1.0]}, "size_m"),
        ({"kind": "natural", "blur_m": -0.1}, "blur_m"),
        ({"kind": "natural", "patern": "pink"}, "patern"),
    ],
)
def test_that_a_bad_natural_or_photo_key_is_named(mapping: dict, key: str) -> None:
    with pytest.raises(ConfigError, match=key):
        build(TextureConfig, mapping)


def test_that_the_pre_filter_attenuates_a_grating_as_a_gaussian_does() -> None:
    """A sine of period P blurred by sd s keeps exp(-2 pi^2 s^2 / P^2) of its amplitude, and its phase."""
    base = GroundTexture(TextureConfig(kind=TextureKind.SINE, period_m=0.4, texel_m=0.004), seed=2)
    blurred = base.blurred(0.05)
    x = np.linspace(0.0, 0.8, 400)
    a0, a1 = base.sample(x, 0.0), blurred.sample(x, 0.0)
    gain = (a1 - a1.mean()).std() / (a0 - a0.mean()).std()
    assert gain == pytest.approx(math.exp(-2 * math.pi**2 * 0.05**2 / 0.4**2), rel=0.01)
    assert float(np.corrcoef(a0, a1)[0, 1]) > 0.999
    assert blurred.config.blur_m == pytest.approx(0.05)
    assert (blurred.origin_x_m, blurred.shape) == (base.origin_x_m, base.shape)
    same = GroundTexture(TextureConfig(kind=TextureKind.SINE, period_m=0.4, texel_m=0.004, blur_m=0.05), seed=2)
    assert np.allclose(same.tile, blurred.tile, atol=1e-5)


@pytest.mark.skipif(not photo_available(), reason="the photographs come with scikit-image (the photos extra)")
@pytest.mark.parametrize("photo", ["grass", "gravel", "brick"])
def test_that_a_photo_is_laid_mirrored_into_a_seamless_tile(photo: str) -> None:
    ground = GroundTexture(build(TextureConfig, {"kind": "photo", "photo": photo, "size_m": [1.0, 2.0]}), seed=0)
    tile = ground.tile
    assert tile.shape == (1024, 1024)
    assert ground.texel_m == pytest.approx(1.0 / 512) and ground.texel_y_m == pytest.approx(2.0 / 512)
    assert np.array_equal(tile[:512], tile[512:][::-1]) and np.array_equal(tile[:, :512], tile[:, 512:][:, ::-1])
    assert float(tile.min()) >= 0.0 and float(tile.max()) <= 1.0 and float(tile.std()) > 0.05


@pytest.mark.slow  # a fresh interpreter and a small sweep: about 10 s
def test_that_without_scikit_image_a_photo_is_a_config_error_and_the_sweep_skips_the_photos(tmp_path: Path) -> None:
    """In a fresh interpreter where scikit-image cannot be imported (Python's own blocking:
    ``sys.modules["skimage"] = None``), not a stand-in for it."""
    script = f"""
import sys
sys.modules["skimage"] = None
from avdm_common.errors import ConfigError
from sim_bridge.textures import GroundTexture, TextureConfig, photo_available
assert not photo_available()
try:
    GroundTexture(TextureConfig(kind="photo", photo="grass"))
except ConfigError as exc:
    print("ERROR", exc)
from avdm_uav.commands import textures
from avdm_uav.experiments.textures import TexturesSpec
spec = TexturesSpec(grounds=("photo-grass", "sine"), heights_m=(1.0,), omegas_deg_s=(100.0,), measure_s=0.05, faults=False)
textures.run(__import__("pathlib").Path({str(tmp_path)!r}), ["farneback"], spec=spec, quiet=False)
"""
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert done.returncode == 0, done.stderr
    assert (
        "ERROR photo: grass: the photographs come with scikit-image, which is not installed: pip install -e '.[photos]'"
        in done.stdout
    )
    assert "textures: skipped grounds photo-grass: scikit-image is not installed" in done.stderr
    doc = json.loads((tmp_path / "textures.json").read_text())
    assert list(doc["grounds"]) == ["sine"] and "photo-grass" in doc["skipped"]
