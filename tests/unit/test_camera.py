"""The rendered downward camera against analytic projections, and its ground textures."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import pytest

from avdm_common import cv
from avdm_common.camera import geometry_from_section
from avdm_common.configio import build
from avdm_common.errors import ConfigError
from sim_bridge.camera import FWHM_PER_SIGMA, SKY_INTENSITY, Camera, CameraConfig, Mount, Projection
from sim_bridge.terrain import Terrain, TerrainConfig, TerrainKind
from sim_bridge.textures import GroundTexture, TextureConfig, TextureKind

FLAT = Terrain(TerrainConfig())
POINT = {"acceptance_deg": 0.0, "supersample": 1, "noise_std": 0.0}  # point sampling, no noise
C, B = 0.8, 0.6  # the textures' default contrast and brightness


@pytest.fixture(scope="module")
def fine_sine() -> GroundTexture:
    """A sine grating of period 0.4 m with 1 mm texels (bilinear error below 1e-5)."""
    return GroundTexture(TextureConfig(kind=TextureKind.SINE, period_m=0.4, texel_m=0.001), seed=5)


@pytest.fixture(scope="module")
def snow() -> GroundTexture:
    return GroundTexture(TextureConfig(kind=TextureKind.SNOW_ROCK, tile_m=4.0), seed=3)


def _angles(config: CameraConfig) -> tuple[np.ndarray, np.ndarray]:
    """(theta_r, psi_c) in radians of an equiangular camera's pixel centres."""
    r_c, c_c = (config.rows - 1) / 2, (config.cols - 1) / 2
    pitch = math.radians(config.pixel_pitch_deg)
    return (r_c - np.arange(config.rows)) * pitch, (np.arange(config.cols) - c_c) * pitch


def _sine(tex: GroundTexture, x: np.ndarray) -> np.ndarray:
    period = tex.config.period_m
    return B * (1 + C * np.sin(2 * np.pi * (x + tex.origin_x_m) / period)) / (1 + C)


@pytest.mark.parametrize("h", [0.4, 1.5, 8.0])  # 8 m: rows spread over many texels take the direct lookup
def test_that_flat_ground_renders_as_the_analytic_equiangular_projection(
    fine_sine: GroundTexture, snow: GroundTexture, h: float
) -> None:
    config = CameraConfig(**POINT)
    x0, y0 = 2.3, 0.7
    theta, psi = _angles(config)
    # row r sees ground x = x0 + h tan(theta_r); column c, y = y0 + h tan(psi_c) / cos(theta_r)
    x = x0 + h * np.tan(theta)[:, None] + 0 * psi[None, :]
    y = y0 + h * np.tan(psi)[None, :] / np.cos(theta)[:, None]
    img = Camera(config, FLAT, fine_sine).render_intensity(x0, y0, h)
    assert img.shape == (66, 60) and img.dtype == np.float32
    assert np.abs(img - _sine(fine_sine, x)).max() < 1e-4
    img = Camera(config, FLAT, snow).render_intensity(x0, y0, h)
    assert np.abs(img - snow.sample(x, y)).max() < 1e-4
    assert img.std() > 0.05  # the 2-D texture does vary across the image


def test_that_a_tilted_camera_sees_the_ground_further_ahead(snow: GroundTexture) -> None:
    tilt = 30.0
    config = CameraConfig(tilt_deg=tilt, **POINT)
    h, x0 = 1.2, 5.0
    ahead = Camera(config, FLAT, snow).ground_x_m(x0, h)
    down = Camera(CameraConfig(**POINT), FLAT, snow).ground_x_m(x0, h)
    seen = ~np.isnan(ahead)
    assert seen.sum() > 40 and np.all(ahead[seen] > down[seen])
    assert 0.5 * (ahead[32] + ahead[33]) == pytest.approx(x0 + h * math.tan(math.radians(tilt)), abs=0.01)
    theta, psi = _angles(config)
    theta = theta + math.radians(tilt)  # the tilt adds to the along-track angle of every row
    rows = np.nonzero(theta < math.radians(80))[0]
    x = x0 + h * np.tan(theta[rows])[:, None] + 0 * psi[None, :]
    y = h * np.tan(psi)[None, :] / np.cos(theta[rows])[:, None]
    img = Camera(config, FLAT, snow).render_intensity(x0, 0.0, h)
    assert np.abs(img[rows] - snow.sample(x, y)).max() < 1e-4


@pytest.mark.parametrize("tilt", [0.0, 20.0])
def test_that_a_pinhole_render_of_flat_ground_matches_its_projection(snow: GroundTexture, tilt: float) -> None:
    config = CameraConfig(projection=Projection.PINHOLE, fov_deg=90.0, tilt_deg=tilt, **POINT)
    h, x0, y0 = 1.0, -3.0, 0.25
    p = 2 * math.tan(math.radians(45.0)) / config.rows  # image plane at unit distance
    u = ((config.rows - 1) / 2 - np.arange(config.rows))[:, None] * p
    v = (np.arange(config.cols) - (config.cols - 1) / 2)[None, :] * p
    tau = math.radians(tilt)
    down = math.cos(tau) - u * math.sin(tau)  # the ray (u, v, -1) rotated forward by the tilt
    x = x0 + h * (u * math.cos(tau) + math.sin(tau)) / down + 0 * v
    y = y0 + h * v / down
    img = Camera(config, FLAT, snow).render_intensity(x0, y0, h)
    assert np.abs(img - snow.sample(x, y)).max() < 1e-4
    assert config.effective_pixel_pitch_deg == pytest.approx(90.0 / 66)


def test_that_a_gratings_image_period_near_the_nadir_matches_the_projection(fine_sine: GroundTexture) -> None:
    config = CameraConfig(noise_std=0.0)  # the default acceptance: a Gaussian of FWHM one pitch
    h, x0, period = 2.0, 1.234, fine_sine.config.period_m
    column = Camera(config, FLAT, fine_sine).render_intensity(x0, 0.0, h)[:, 30].astype(np.float64)
    d = column - B / (1 + C)  # the grating's mean: zero crossings of the stripes
    k = np.nonzero(np.sign(d[:-1]) != np.sign(d[1:]))[0]
    crossing_row = k + d[k] / (d[k] - d[k + 1])
    theta = np.radians((32.5 - crossing_row) * config.pixel_pitch_deg)
    nearest = np.sort(theta[np.argsort(np.abs(theta))[:3]])
    assert np.diff(nearest) * 2 == pytest.approx([period / h] * 2, rel=0.03)  # angular period ~ L / h rad
    # each crossing sits where the projection puts it: h tan(theta) = n L / 2 - x0 - origin
    n = np.round((h * np.tan(theta) + x0 + fine_sine.origin_x_m) / (period / 2))
    predicted = np.arctan((n * period / 2 - x0 - fine_sine.origin_x_m) / h)
    near = np.abs(theta) < math.radians(20)
    assert np.degrees(np.abs(theta - predicted))[near].max() / config.pixel_pitch_deg < 0.1


def test_that_the_acceptance_is_a_gaussian_of_the_given_width(fine_sine: GroundTexture) -> None:
    """A sine's amplitude near the nadir drops by the Gaussian's transfer, not a pixel box's."""
    h, x0, period = 2.0, 0.3, fine_sine.config.period_m
    theta, _ = _angles(CameraConfig())
    rows = slice(26, 40)  # within 13 deg of the nadir
    x = x0 + h * np.tan(theta[rows]) + fine_sine.origin_x_m
    design = np.stack([np.ones(x.size), np.sin(2 * np.pi * x / period), np.cos(2 * np.pi * x / period)], axis=1)

    def amplitude(config: CameraConfig) -> float:
        column = Camera(config, FLAT, fine_sine).render_intensity(x0, 0.0, h)[rows, 30]
        coef, *_ = np.linalg.lstsq(design, column, rcond=None)
        return math.hypot(coef[1], coef[2]) / (B * C / (1 + C))

    sigma_rad = math.radians(2.0) / FWHM_PER_SIGMA
    gaussian = math.exp(-2 * math.pi**2 * sigma_rad**2 * (h / period) ** 2)  # 0.897 at the nadir
    box = math.sin(math.pi * math.radians(2.0) * h / period) / (math.pi * math.radians(2.0) * h / period)  # 0.950
    measured = amplitude(CameraConfig(noise_std=0.0))
    assert measured == pytest.approx(gaussian, abs=0.015)
    assert measured < box - 0.03
    assert amplitude(CameraConfig(**POINT)) == pytest.approx(1.0, abs=1e-3)
    assert amplitude(CameraConfig(noise_std=0.0, acceptance_deg=4.0)) < measured - 0.2  # wider: blurrier


def test_that_a_grating_finer_than_the_pixels_does_not_alias() -> None:
    h = 1.0
    period = h * math.radians(2.0) * 1.1  # 1.1 pixels per period at the nadir
    tex = GroundTexture(TextureConfig(kind=TextureKind.SINE, period_m=period, texel_m=period / 40), seed=1)
    rows = slice(24, 42)
    point = Camera(CameraConfig(**POINT), FLAT, tex).render_intensity(0.0, 0.0, h)[rows, 30]
    blurred = Camera(CameraConfig(noise_std=0.0), FLAT, tex).render_intensity(0.0, 0.0, h)[rows, 30]
    assert point.std() > 0.15  # point sampling: a strong, false, slow pattern
    assert blurred.std() < 0.1 * point.std()


def test_that_flying_forward_moves_the_image_toward_increasing_row_index(snow: GroundTexture) -> None:
    config = CameraConfig(noise_std=0.0)
    cam = Camera(config, FLAT, snow)
    h = 1.0
    step = h * math.tan(math.radians(2 * config.pixel_pitch_deg))  # two pixels at the nadir
    before = cam.render_intensity(10.0, 0.0, h)
    after = cam.render_intensity(10.0 + step, 0.0, h)
    core = slice(25, 41)  # near the nadir a ground step moves the image by a near-constant number of rows

    def mismatch(shift: int) -> float:
        return float(np.mean((after[25 + shift : 41 + shift] - before[core]) ** 2))

    shifts = range(-4, 5)
    assert min(shifts, key=mismatch) == 2
    assert mismatch(2) < 0.15 * mismatch(-2)


def test_that_rays_above_the_horizon_see_the_sky(snow: GroundTexture) -> None:
    config = CameraConfig(tilt_deg=60.0, **POINT)  # rows looking more than 30 deg above the axis point up
    cam = Camera(config, FLAT, snow)
    theta, _ = _angles(config)
    up = theta + math.radians(60.0) >= math.radians(90.0)
    img = cam.render_intensity(0.0, 0.0, 1.0)
    assert up.sum() > 5 and np.all(img[up] == np.float32(SKY_INTENSITY))
    assert np.all(img[~up] != np.float32(SKY_INTENSITY))
    assert np.all(np.isnan(cam.ground_x_m(0.0, 1.0)[up]))
    blurred = Camera(CameraConfig(tilt_deg=60.0, noise_std=0.0), FLAT, snow).render_intensity(0.0, 0.0, 1.0)
    assert np.allclose(blurred[:5], SKY_INTENSITY, atol=1e-6)  # well inside the sky, the blur sees only sky


def test_that_a_rising_ray_still_meets_a_mountain_above_the_camera(snow: GroundTexture) -> None:
    terrain = Terrain(TerrainConfig(kind=TerrainKind.MOUNTAIN, peak_height_m=3.0), seed=1)
    config = CameraConfig(tilt_deg=80.0, **POINT)
    theta, _ = _angles(config)
    r = int(np.argmin(np.abs(theta + math.radians(80.0) - math.radians(95.0))))  # 5 deg above level
    x_peak = float(terrain.x0_m + terrain.dx_m * np.argmax(terrain.heights_m))
    x0 = x_peak - 6.0
    z0 = terrain.height_m(x0) + 0.2
    assert z0 < 3.0 - 6.0 * math.tan(math.radians(5.0))  # the ray passes below the summit
    hit = Camera(config, terrain, snow).ground_x_m(x0, z0)[r]
    assert x0 < hit < x_peak
    a = theta[r] + math.radians(80.0)
    t = (hit - x0) / math.sin(a)
    assert z0 - t * math.cos(a) == pytest.approx(terrain.height_m(hit), abs=1e-9)  # on the ground


@pytest.mark.parametrize("kind", [TerrainKind.HILLS, TerrainKind.MOUNTAIN])
def test_that_the_ray_cast_finds_the_first_ground_hit(snow: GroundTexture, kind: TerrainKind) -> None:
    terrain = Terrain(TerrainConfig(kind=kind, amplitude_m=0.5, wavelength_m=4.0, peak_height_m=2.0, feature_length_m=3.0))
    t = np.linspace(0.0, 40.0, 400_001)
    for tilt in (0.0, 45.0):
        cam = Camera(CameraConfig(tilt_deg=tilt, **POINT), terrain, snow)
        theta, _ = _angles(cam.config)
        for x0 in (-25.0, 12.0, 37.3, 399.5):
            z0 = terrain.height_m(x0) + 0.7
            hits = cam.ground_x_m(x0, z0)
            for r in range(0, 66, 5):
                a = theta[r] + math.radians(tilt)
                f = z0 - t * math.cos(a) - terrain.height_m(x0 + t * math.sin(a))  # height above the ground
                below = np.nonzero(f <= 0)[0]
                if below.size == 0:
                    assert np.isnan(hits[r])
                    continue
                i = below[0]
                t_hit = t[i - 1] + (t[i] - t[i - 1]) * f[i - 1] / (f[i - 1] - f[i])
                assert hits[r] == pytest.approx(x0 + t_hit * math.sin(a), abs=1e-6)


def test_that_the_same_seed_and_frame_give_identical_bytes(snow: GroundTexture) -> None:
    config = CameraConfig(noise_std=0.02)
    a, b = Camera(config, FLAT, snow, seed=9), Camera(config, FLAT, snow, seed=9)
    frames = [a.render(0.01 * k, 0.0, 1.0, k) for k in range(5)]
    assert frames[0].dtype == np.uint8 and frames[0].shape == (66, 60)
    assert b.render(0.03, 0.0, 1.0, 3).tobytes() == frames[3].tobytes()  # any frame renders alone
    assert a.render(0.03, 0.0, 1.0, 3).tobytes() == frames[3].tobytes()
    assert not np.array_equal(a.render(0.03, 0.0, 1.0, 4), frames[3])  # another frame: other noise
    other = Camera(config, FLAT, snow, seed=10).render(0.03, 0.0, 1.0, 3)
    assert not np.array_equal(other, frames[3])


def test_that_the_noise_has_the_configured_std_and_no_bias(snow: GroundTexture) -> None:
    std = 0.02
    cam = Camera(CameraConfig(noise_std=std), FLAT, snow, seed=1)
    clean = 255.0 * cam.render_intensity(0.0, 0.0, 1.0).astype(np.float64)
    inside = (clean > 20) & (clean < 235)  # away from clipping
    residual = np.concatenate([(cam.render(0.0, 0.0, 1.0, k) - clean)[inside] for k in range(20)])
    expected = math.sqrt((255 * std) ** 2 + 1 / 12)  # plus the quantisation's uniform error
    assert residual.std() == pytest.approx(expected, rel=0.03)
    assert abs(residual.mean()) < 0.05
    assert abs(np.mean(residual**3)) / residual.std() ** 3 < 0.05  # symmetric
    assert np.mean(residual**4) / residual.std() ** 4 == pytest.approx(3.0, abs=0.15)  # Gaussian tails


def test_that_without_noise_a_frame_is_the_rounded_intensity(snow: GroundTexture) -> None:
    cam = Camera(CameraConfig(noise_std=0.0), FLAT, snow)
    clean = cam.render_intensity(2.0, 1.0, 0.8)
    expected = np.clip(np.floor(255.0 * clean.astype(np.float64) + 0.5), 0, 255)
    assert np.abs(cam.render(2.0, 1.0, 0.8, 7).astype(np.float64) - expected).max() <= 1.0
    assert np.mean(cam.render(2.0, 1.0, 0.8, 7) == expected) > 0.99


def test_that_a_uniform_field_stays_uniform_through_the_acceptance_filter() -> None:
    tex = GroundTexture(TextureConfig(kind=TextureKind.SINE, period_m=0.4), seed=0)
    sky = Camera(CameraConfig(tilt_deg=89.0, noise_std=0.0, rows=10, pixel_pitch_deg=2.0), FLAT, tex)
    img = sky.render_intensity(0.0, 0.0, 1.0)
    assert np.allclose(img[:3], SKY_INTENSITY, atol=1e-6)  # all sky rows: the weights sum to one


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"rows": 0}, "rows"),
        ({"cols": 2.5}, "cols"),
        ({"projection": "fisheye"}, "projection"),
        ({"pixel_pitch_deg": -1.0}, "pixel_pitch_deg"),
        ({"pixel_pitch_deg": 3.0}, "pixel_pitch_deg"),  # 66 rows x 3 deg > 180
        ({"cols": 100}, "cols"),  # 100 x 2 deg across: rays parallel to the ground
        ({"fov_deg": 175.0}, "fov_deg"),
        ({"frame_rate_hz": 0.0}, "frame_rate_hz"),
        ({"tilt_deg": 90.0}, "tilt_deg"),
        ({"tilt_deg": "ahead"}, "tilt_deg"),
        ({"mount": "tripod"}, "mount"),
        ({"mount_roll_deg": 31.0}, "mount_roll_deg"),
        ({"mount_roll_deg": -45.0}, "mount_roll_deg"),
        ({"mount_roll_deg": float("nan")}, "mount_roll_deg"),
        ({"mount_roll_deg": True}, "mount_roll_deg"),
        ({"acceptance_deg": -0.5}, "acceptance_deg"),
        ({"acceptance_deg": 50.0}, "acceptance_deg"),
        ({"supersample": 0}, "supersample"),
        ({"noise_std": -0.01}, "noise_std"),
        ({"noise_std": float("nan")}, "noise_std"),
    ],
)
def test_that_a_bad_camera_config_names_the_key(kwargs: dict, key: str) -> None:
    with pytest.raises(ConfigError, match=rf"^{key}: "):
        CameraConfig(**kwargs)


def test_that_the_models_pixel_pitch_comes_from_the_camera() -> None:
    assert CameraConfig().effective_pixel_pitch_deg == 2.0
    assert CameraConfig(pixel_pitch_deg=1.5, rows=60).effective_pixel_pitch_deg == 1.5
    assert CameraConfig(projection=Projection.PINHOLE, fov_deg=120.0, rows=60).effective_pixel_pitch_deg == 2.0


# ---------------------------------------------------------------------------------------
# Frames at zero attitude: recorded before the camera could pitch and roll (sha256 prefixes of
# the uint8 frame and the float32 intensity of three poses per case, numba 0.68.1, numpy 2.4.6,
# x86-64 AVX2, an Intel CPU). A new vectoriser or CPU model may round the fastmath kernels
# differently: an AMD EPYC (znver3) did in 12 cases until every kernel was compiled for one
# model (``avdm_common/numba_target.py``: ``skylake``). Re-record these on the old code, do not
# edit them to match.

ZERO_ATTITUDE_HASHES = {
    "sine/flat/default": "7e77cae58d479c0c",
    "sine/flat/point-tilt20": "3d6d312bfcae28e4",
    "sine/flat/pinhole-tilt10": "f752f413b7f94ce7",
    "sine/flat/sky-tilt60": "1f113114710be9aa",
    "sine/mountain/default": "a2369c413fcf9136",
    "sine/mountain/point-tilt20": "44298ba822ec953b",
    "sine/mountain/pinhole-tilt10": "a712c4f4ece45603",
    "sine/mountain/sky-tilt60": "614da6fed551c932",
    "square/flat/default": "b76d8ffe1aab07ca",
    "square/flat/point-tilt20": "136b26ccaccf271e",
    "square/flat/pinhole-tilt10": "3fd4d736a549358d",
    "square/flat/sky-tilt60": "6cfb2df72bf0a7ee",
    "square/mountain/default": "307b91769d1616b7",
    "square/mountain/point-tilt20": "4af957ebfe804c48",
    "square/mountain/pinhole-tilt10": "8f4a748d91c3a66c",
    "square/mountain/sky-tilt60": "c1bdbb947407d517",
    "checkerboard/flat/default": "09b07d61cca3befc",
    "checkerboard/flat/point-tilt20": "f5882a336b910438",
    "checkerboard/flat/pinhole-tilt10": "46d1a4a56f71f294",
    "checkerboard/flat/sky-tilt60": "05d34514201311c4",
    "checkerboard/mountain/default": "166644fd7e7b1e38",
    "checkerboard/mountain/point-tilt20": "9582e9166fcf6875",
    "checkerboard/mountain/pinhole-tilt10": "8293666fc0e436e6",
    "checkerboard/mountain/sky-tilt60": "a4cb999102c2cc66",
    "snow-rock/flat/default": "205d17eb29061f96",
    "snow-rock/flat/point-tilt20": "b80190e24d2f11b5",
    "snow-rock/flat/pinhole-tilt10": "a6f6d8decc7da824",
    "snow-rock/flat/sky-tilt60": "a3984f191fcb1eca",
    "snow-rock/mountain/default": "c45bf39fbc935daf",
    "snow-rock/mountain/point-tilt20": "cd8c2996565d49c8",
    "snow-rock/mountain/pinhole-tilt10": "6f6128dd718622ca",
    "snow-rock/mountain/sky-tilt60": "9dde5f81f959b03b",
    "image/flat/default": "fed813f5959906c3",
    "image/flat/point-tilt20": "6fc5d4a785fa9c8d",
    "image/flat/pinhole-tilt10": "7dbd8c56015e18cc",
    "image/flat/sky-tilt60": "d6ef75f0007ff57a",
    "image/mountain/default": "d3bb75a54df9fc9c",
    "image/mountain/point-tilt20": "1dcd6a71428e07d8",
    "image/mountain/pinhole-tilt10": "49d96d84b296405e",
    "image/mountain/sky-tilt60": "98c31381019f7f3f",
}


def _zero_attitude_frame_hashes(tmp_path: Path) -> dict[str, str]:
    """The cases behind ZERO_ATTITUDE_HASHES: every texture kind x flat and mountain x four cameras."""
    terrains = {
        "flat": FLAT,
        "mountain": Terrain(TerrainConfig(kind=TerrainKind.MOUNTAIN, peak_height_m=1.5), seed=2),
    }
    picture = (np.random.default_rng(4).random((64, 48)) * 255).astype(np.uint8)
    cv.write_png(tmp_path / "ground.png", picture)
    textures = {
        "sine": GroundTexture(TextureConfig(kind=TextureKind.SINE), seed=1),
        "square": GroundTexture(TextureConfig(kind=TextureKind.SQUARE, period_m=0.3), seed=2),
        "checkerboard": GroundTexture(TextureConfig(kind=TextureKind.CHECKERBOARD, period_m=0.5), seed=3),
        "snow-rock": GroundTexture(TextureConfig(kind=TextureKind.SNOW_ROCK, tile_m=4.0), seed=4),
        "image": GroundTexture(TextureConfig(kind=TextureKind.IMAGE, file=tmp_path / "ground.png", size_m=(3.2, 2.4)), seed=5),
    }
    configs = {
        "default": CameraConfig(),
        "point-tilt20": CameraConfig(tilt_deg=20.0, **POINT),
        "pinhole-tilt10": CameraConfig(projection=Projection.PINHOLE, fov_deg=90.0, tilt_deg=10.0, noise_std=0.02),
        "sky-tilt60": CameraConfig(tilt_deg=60.0, rows=40, cols=30),
    }
    hashes = {}
    for tex_name, tex in textures.items():
        for ter_name, terrain in terrains.items():
            for cfg_name, config in configs.items():
                cam = Camera(config, terrain, tex, seed=7)
                digest = hashlib.sha256()
                for k, (x, y, agl) in enumerate([(0.0, 0.0, 1.0), (3.3, 0.4, 0.6), (11.7, -1.2, 8.0)]):
                    alt = float(terrain.height_m(x)) + agl
                    digest.update(cam.render(x, y, alt, k).tobytes())
                    digest.update(cam.render_intensity(x, y, alt).tobytes())
                hashes[f"{tex_name}/{ter_name}/{cfg_name}"] = digest.hexdigest()[:16]
    return hashes


def test_that_frames_at_zero_attitude_are_the_recorded_ones(tmp_path: Path) -> None:
    assert _zero_attitude_frame_hashes(tmp_path) == ZERO_ATTITUDE_HASHES


# ---------------------------------------------------------------------------------------
# Attitude: pitch (exact per row), roll (a small-angle cross-track shift), the mount


def _equiangular_ground(
    config: CameraConfig, x0: float, y0: float, h: float, pitch_rad: float, roll_rad: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, y, sky) per pixel over flat ground, the module docstring's model for the equiangular camera.

    Row r looks at theta_r + tilt + pitch from the nadir; column c at psi_c - delta_r across
    the track, delta_r = mount_roll cos(theta_r) + roll cos(theta_r + tilt); t = h / cos(along).
    """
    theta, psi = _angles(config)
    tilt, mount = math.radians(config.tilt_deg), math.radians(config.mount_roll_deg)
    along = theta + tilt + pitch_rad
    delta = mount * np.cos(theta) + roll_rad * np.cos(theta + tilt)
    across = psi[None, :] - delta[:, None]
    x = x0 + h * np.tan(along)[:, None] + 0 * across
    y = y0 + h * np.tan(across) / np.cos(along)[:, None]
    sky = (np.abs(across) >= math.pi / 2) | (along[:, None] >= math.pi / 2)
    return x, y, sky


@pytest.mark.parametrize("h", [0.4, 1.5, 8.0])  # 8 m: the direct lookup of far rows
@pytest.mark.parametrize(
    ("pitch_deg", "roll_deg", "tilt_deg", "mount_roll_deg"),
    [(12.0, 0.0, 0.0, 0.0), (-20.0, 0.0, 15.0, 0.0), (0.0, 7.0, 0.0, 0.0), (-6.0, -11.0, 10.0, 4.0)],
)
def test_that_a_rotated_camera_renders_flat_ground_as_its_model(
    snow: GroundTexture, h: float, pitch_deg: float, roll_deg: float, tilt_deg: float, mount_roll_deg: float
) -> None:
    config = CameraConfig(tilt_deg=tilt_deg, mount_roll_deg=mount_roll_deg, **POINT)
    x0, y0 = 2.3, 0.7
    pitch, roll = math.radians(pitch_deg), math.radians(roll_deg)
    x, y, sky = _equiangular_ground(config, x0, y0, h, pitch, roll)
    assert not sky.any()
    img = Camera(config, FLAT, snow).render_intensity(x0, y0, h, pitch_rad=pitch, roll_rad=roll)
    assert np.abs(img - snow.sample(x, y)).max() < 1e-4


@pytest.mark.parametrize("tilt_deg", [0.0, 20.0])
@pytest.mark.parametrize("pitch_deg", [-25.0, 8.0, 30.0])
def test_that_a_pitched_camera_sees_the_ground_at_altitude_tan_row_angle_plus_pitch(
    snow: GroundTexture, tilt_deg: float, pitch_deg: float
) -> None:
    config = CameraConfig(tilt_deg=tilt_deg, **POINT)
    cam = Camera(config, FLAT, snow)
    h, x0 = 1.3, 4.0
    theta, _ = _angles(config)
    along = theta + math.radians(tilt_deg + pitch_deg)
    seen = np.abs(along) < math.radians(85)
    up = np.abs(along) > math.radians(90.5)
    ground = cam.ground_x_m(x0, h, pitch_rad=math.radians(pitch_deg))
    assert seen.sum() > 20 and np.all(np.isnan(ground[up])) and not np.isnan(ground[seen]).any()
    assert np.abs(ground[seen] - (x0 + h * np.tan(along[seen]))).max() < 1e-9
    # the same rays as a camera mounted with that much more tilt, over a mountain too
    terrain = Terrain(TerrainConfig(kind=TerrainKind.MOUNTAIN, peak_height_m=2.0), seed=1)
    if abs(tilt_deg + pitch_deg) < 90:
        tilted = Camera(CameraConfig(tilt_deg=tilt_deg + pitch_deg, **POINT), terrain, snow)
        for x in (3.0, 11.5, 27.0):
            z = terrain.height_m(x) + 0.6
            a = Camera(config, terrain, snow).ground_x_m(x, z, pitch_rad=math.radians(pitch_deg))
            b = tilted.ground_x_m(x, z)
            assert np.array_equal(np.isnan(a), np.isnan(b))
            assert np.nanmax(np.abs(a - b)) < 1e-9


def test_that_a_pinhole_camera_pitches_and_rolls_as_its_model(snow: GroundTexture) -> None:
    config = CameraConfig(projection=Projection.PINHOLE, fov_deg=90.0, tilt_deg=10.0, **POINT)
    h, x0, y0 = 1.0, -3.0, 0.25
    pitch, roll = math.radians(-8.0), math.radians(6.0)
    p = 2 * math.tan(math.radians(45.0)) / config.rows
    u = ((config.rows - 1) / 2 - np.arange(config.rows))[:, None] * p
    v = (np.arange(config.cols) - (config.cols - 1) / 2)[None, :] * p
    tau = math.radians(config.tilt_deg)
    bx, bz = u * math.cos(tau) + math.sin(tau), math.cos(tau) - u * math.sin(tau)  # the mounted ray (u, v, -1)
    wx, wz = bx * math.cos(pitch) + bz * math.sin(pitch), bz * math.cos(pitch) - bx * math.sin(pitch)
    rho = np.sqrt(1 + u * u)
    delta = roll * bz / rho  # the roll times the cosine of the row's angle from the body's z axis
    across = rho * np.tan(np.arctan(v / rho) - delta)
    x = x0 + h * wx / wz + 0 * v
    y = y0 + h * across / wz
    img = Camera(config, FLAT, snow).render_intensity(x0, y0, h, pitch_rad=pitch, roll_rad=roll)
    assert np.abs(img - snow.sample(x, y)).max() < 1e-4


def test_that_a_roll_turns_the_nadir_row_exactly_across_the_track(snow: GroundTexture) -> None:
    config = CameraConfig(rows=65, **POINT)  # row 32 looks straight down
    h, y0 = 1.1, -0.4
    _, psi = _angles(config)
    for roll_deg in (-15.0, 3.0, 25.0):
        roll = math.radians(roll_deg)
        row = Camera(config, FLAT, snow).render_intensity(1.0, y0, h, roll_rad=roll)[32]
        exact = snow.sample(np.full(psi.size, 1.0), y0 + h * np.tan(psi - roll))  # the ray rotated about the x axis
        assert np.abs(row - exact).max() < 1e-4


def test_that_rays_a_roll_lifts_above_the_horizon_see_the_sky(snow: GroundTexture) -> None:
    config = CameraConfig(**POINT)
    roll = math.radians(40.0)  # the left columns of the rows near the nadir look past the horizon
    x, y, sky = _equiangular_ground(config, 0.5, 0.0, 1.0, 0.0, roll)
    assert 20 < sky.sum() < 200 and not sky[:, 10:].any()
    img = Camera(config, FLAT, snow).render_intensity(0.5, 0.0, 1.0, roll_rad=roll)
    assert np.all(img[sky] == np.float32(SKY_INTENSITY))
    near = ~sky & (np.abs(np.arctan(np.tan(_angles(config)[1])[None, :]) - roll) < math.radians(80))
    assert np.abs(img[near] - snow.sample(x[near], y[near])).max() < 1e-4
    # a grating does not show the roll, but it does show the sky
    tex = GroundTexture(TextureConfig(kind=TextureKind.SINE, period_m=0.4), seed=2)
    level = Camera(config, FLAT, tex).render_intensity(0.5, 0.0, 1.0)
    assert np.array_equal(Camera(config, FLAT, tex).render_intensity(0.5, 0.0, 1.0, roll_rad=math.radians(5.0)), level)
    rolled = Camera(config, FLAT, tex).render_intensity(0.5, 0.0, 1.0, roll_rad=roll)
    assert np.all(rolled[sky] == np.float32(SKY_INTENSITY))
    assert np.abs(rolled[~sky] - level[~sky]).max() < 1e-5


def _image_shift_px(before: np.ndarray, after: np.ndarray, axis: int, margin: int = 8) -> float:
    """The shift s (pixels along axis) with after[i + s] ~ before[i]: the peak of the normalised
    cross-correlation over whole-pixel lags, refined by a parabola through its neighbours."""
    n = before.shape[axis]
    a = np.take(before, range(margin, n - margin), axis=axis).astype(np.float64)
    a -= a.mean()
    lags = np.arange(-margin + 1, margin)
    score = []
    for k in lags:
        b = np.take(after, range(margin + k, n - margin + k), axis=axis).astype(np.float64)
        b -= b.mean()
        score.append(float((a * b).sum() / math.sqrt((a * a).sum() * (b * b).sum())))
    i = int(np.argmax(score))
    assert 0 < i < len(score) - 1
    left, mid, right = score[i - 1], score[i], score[i + 1]
    return float(lags[i] + 0.5 * (left - right) / (left - 2 * mid + right))


@pytest.mark.parametrize("steps_px", [1.0, 1.6, -2.3])
def test_that_a_nose_up_pitch_moves_the_image_toward_increasing_row_index(snow: GroundTexture, steps_px: float) -> None:
    """Body-fixed camera: a pitch step dq shifts the image by dq / pixel pitch rows, + for nose up."""
    config = CameraConfig(noise_std=0.0)  # the default acceptance
    cam = Camera(config, FLAT, snow)
    dq = math.radians(steps_px * config.pixel_pitch_deg)
    before = cam.render_intensity(3.0, 0.2, 1.0)
    after = cam.render_intensity(3.0, 0.2, 1.0, pitch_rad=dq)
    assert _image_shift_px(before, after, axis=0) == pytest.approx(steps_px, abs=0.08)
    if steps_px == 1.0:  # a whole pixel: every row sees what its upper neighbour saw
        assert np.abs(after[1:] - before[:-1]).max() < 1e-5


@pytest.mark.parametrize("steps_px", [1.0, 1.6, -2.3])
def test_that_a_right_side_down_roll_moves_the_image_toward_increasing_column_index(snow: GroundTexture, steps_px: float) -> None:
    """Body-fixed camera: a roll step dp shifts the rows near the nadir by dp cos(theta) / pitch columns."""
    config = CameraConfig(noise_std=0.0)
    cam = Camera(config, FLAT, snow)
    dp = math.radians(steps_px * config.pixel_pitch_deg)
    rows = slice(28, 38)  # within 9 deg of the nadir
    before = cam.render_intensity(3.0, 0.2, 1.0)[rows]
    after = cam.render_intensity(3.0, 0.2, 1.0, roll_rad=dp)[rows]
    theta, _ = _angles(config)
    expected = steps_px * float(np.mean(np.cos(theta[rows])))
    assert _image_shift_px(before, after, axis=1) == pytest.approx(expected, abs=0.08)
    far = slice(2, 12)  # 53-64 deg ahead: cos(theta) ~ 0.5, half the shift
    shift_far = _image_shift_px(
        cam.render_intensity(3.0, 0.2, 1.0)[far], cam.render_intensity(3.0, 0.2, 1.0, roll_rad=dp)[far], axis=1
    )
    assert shift_far == pytest.approx(steps_px * float(np.mean(np.cos(theta[far]))), abs=0.1)


def test_that_a_gimbal_camera_ignores_the_attitude(snow: GroundTexture) -> None:
    body = Camera(CameraConfig(tilt_deg=10.0), FLAT, snow, seed=4)
    gimbal = Camera(CameraConfig(tilt_deg=10.0, mount=Mount.GIMBAL), FLAT, snow, seed=4)
    level = body.render(1.0, 0.5, 1.2, 6)
    assert np.array_equal(gimbal.render(1.0, 0.5, 1.2, 6, pitch_rad=0.3, roll_rad=-0.2), level)
    assert np.array_equal(gimbal.render_intensity(1.0, 0.5, 1.2, 0.3, -0.2), body.render_intensity(1.0, 0.5, 1.2))
    assert np.array_equal(gimbal.ground_x_m(1.0, 1.2, pitch_rad=0.3), body.ground_x_m(1.0, 1.2), equal_nan=True)
    assert not np.array_equal(body.render(1.0, 0.5, 1.2, 6, pitch_rad=0.3, roll_rad=-0.2), level)


def test_that_a_mount_roll_is_a_body_roll_when_the_camera_is_not_tilted(snow: GroundTexture) -> None:
    mounted = Camera(CameraConfig(mount_roll_deg=6.0, noise_std=0.0), FLAT, snow)
    body = Camera(CameraConfig(noise_std=0.0), FLAT, snow)
    assert np.array_equal(
        mounted.render_intensity(1.0, 0.0, 1.0), body.render_intensity(1.0, 0.0, 1.0, roll_rad=math.radians(6.0))
    )
    both = mounted.render_intensity(1.0, 0.0, 1.0, roll_rad=math.radians(-6.0))  # the vehicle rolls it back level
    assert np.abs(both - body.render_intensity(1.0, 0.0, 1.0)).max() < 1e-5


def test_that_a_pitched_camera_keeps_its_gaussian_acceptance(fine_sine: GroundTexture) -> None:
    """Near the ground's nadir a pitched camera's sine amplitude drops by the same Gaussian transfer."""
    h, x0, period = 2.0, 0.3, fine_sine.config.period_m
    config = CameraConfig(noise_std=0.0)
    theta, _ = _angles(config)
    pitch = math.radians(10.0)  # 5 rows: the nadir is at row 37.5
    rows = slice(31, 45)
    x = x0 + h * np.tan(theta[rows] + pitch) + fine_sine.origin_x_m
    design = np.stack([np.ones(x.size), np.sin(2 * np.pi * x / period), np.cos(2 * np.pi * x / period)], axis=1)
    column = Camera(config, FLAT, fine_sine).render_intensity(x0, 0.0, h, pitch_rad=pitch)[rows, 30]
    coef, *_ = np.linalg.lstsq(design, column, rcond=None)
    sigma_rad = math.radians(2.0) / FWHM_PER_SIGMA
    gaussian = math.exp(-2 * math.pi**2 * sigma_rad**2 * (h / period) ** 2)
    assert math.hypot(coef[1], coef[2]) / (B * C / (1 + C)) == pytest.approx(gaussian, abs=0.015)


def test_that_the_noise_of_a_frame_does_not_depend_on_the_attitude(snow: GroundTexture) -> None:
    cam = Camera(CameraConfig(noise_std=0.02), FLAT, snow, seed=3)
    residuals = []
    for pitch, roll in ((0.0, 0.0), (0.15, -0.1)):
        clean = 255.0 * cam.render_intensity(0.0, 0.0, 1.0, pitch, roll).astype(np.float64)
        residuals.append((cam.render(0.0, 0.0, 1.0, 5, pitch, roll) - clean, (clean > 20) & (clean < 235)))
    (a, ok_a), (b, ok_b) = residuals
    inside = ok_a & ok_b
    assert np.abs(a - b)[inside].max() <= 1.0 + 1e-6  # the same noise, rounded around other intensities
    assert np.corrcoef(a[inside], b[inside])[0, 1] > 0.99
    assert a[inside].std() == pytest.approx(255 * 0.02, rel=0.05)


def test_that_a_non_finite_attitude_is_refused(snow: GroundTexture) -> None:
    cam = Camera(CameraConfig(), FLAT, snow)
    with pytest.raises(ValueError, match="pitch_rad and roll_rad must be finite"):
        cam.render(0.0, 0.0, 1.0, 0, pitch_rad=float("nan"))
    with pytest.raises(ValueError, match="pitch_rad and roll_rad must be finite"):
        cam.render_intensity(0.0, 0.0, 1.0, roll_rad=float("inf"))


@pytest.mark.parametrize(
    "section",
    [{}, {"mount": "gimbal", "tilt_deg": 15.0}, {"projection": "pinhole", "fov_deg": 90.0, "tilt_deg": -5, "mount": "body"}],
)
def test_that_the_companion_reads_the_simulators_mounting_from_the_same_section(section: dict) -> None:
    assert build(CameraConfig, section).geometry == geometry_from_section(section)


def test_that_the_mounting_keys_load_from_a_scenario_section() -> None:
    config = build(CameraConfig, {"mount": "gimbal", "tilt_deg": 12.5, "mount_roll_deg": -3})
    assert (config.mount, config.tilt_deg, config.mount_roll_deg) == (Mount.GIMBAL, 12.5, -3)
    assert CameraConfig().mount is Mount.BODY
    with pytest.raises(ConfigError, match=r"^mount_yaw_deg: unknown key"):
        build(CameraConfig, {"mount_yaw_deg": 5.0})


# ---------------------------------------------------------------------------------------
# Ground textures


@pytest.mark.parametrize("kind", [TextureKind.SINE, TextureKind.SQUARE, TextureKind.CHECKERBOARD])
def test_that_a_pattern_has_the_configured_contrast_and_brightness(kind: TextureKind) -> None:
    tex = GroundTexture(TextureConfig(kind=kind, contrast=0.5, brightness=0.9), seed=2)
    lo, hi = float(tex.tile.min()), float(tex.tile.max())
    assert hi == pytest.approx(0.9, abs=1e-6)
    assert (hi - lo) / (hi + lo) == pytest.approx(0.5, abs=1e-6)
    assert tex.tile.dtype == np.float32
    if kind is not TextureKind.CHECKERBOARD:
        assert tex.tile.shape[0] == 1  # a grating is one texel tall
        x = np.linspace(0, 3, 1000)
        assert np.allclose(tex.sample(x, 0.0), tex.sample(x, 7.3))  # stripes across the flight direction


def test_that_a_texture_repeats_with_its_tile(snow: GroundTexture) -> None:
    ty, tx = snow.shape
    x, y = np.random.default_rng(0).uniform(-5, 5, (2, 500))
    period_x, period_y = tx * snow.texel_m, ty * snow.texel_y_m
    assert np.allclose(snow.sample(x + period_x, y - 2 * period_y), snow.sample(x, y), atol=1e-6)


def test_that_snow_rock_is_deterministic_per_seed_and_mostly_snow() -> None:
    config = TextureConfig(kind=TextureKind.SNOW_ROCK, tile_m=6.0, snow_fraction=0.6)
    a, b, c = GroundTexture(config, seed=1), GroundTexture(config, seed=1), GroundTexture(config, seed=2)
    assert np.array_equal(a.tile, b.tile) and (a.origin_x_m, a.origin_y_m) == (b.origin_x_m, b.origin_y_m)
    assert not np.array_equal(a.tile, c.tile)
    tile = a.tile
    snow = tile > 0.8 * config.brightness
    assert snow.mean() == pytest.approx(0.6, abs=0.05)
    assert tile[snow].std() < 0.03 * config.brightness  # snow: bright and nearly uniform
    rock = tile < 0.5 * config.brightness
    assert rock.mean() > 0.3 and tile[rock].std() > 0.03  # rock: darker, with fine texture
    assert float(tile.min()) >= 0.0 and float(tile.max()) <= 1.0


def test_that_an_image_texture_is_laid_with_its_top_forward(tmp_path: Path) -> None:
    picture = np.zeros((40, 20), np.uint8)  # 40 rows (along x), 20 columns (along y)
    picture[:10, :] = 255  # the top quarter white
    picture[:, 15:] = 128  # the right quarter grey
    cv.write_png(tmp_path / "ground.png", picture)
    config = TextureConfig(kind=TextureKind.IMAGE, file=Path("ground.png"), size_m=(4.0, 2.0))
    tex = GroundTexture(config, seed=0, base_dir=tmp_path)
    assert tex.shape == (20, 40) and tex.texel_m == pytest.approx(0.1) and tex.texel_y_m == pytest.approx(0.1)
    x_top = 3.5 - tex.origin_x_m  # 0.5 m from the far (forward) edge
    y_left = 0.45 - tex.origin_y_m
    assert tex.sample(x_top, y_left) == pytest.approx(1.0)
    assert tex.sample(x_top - 2.0, y_left) == pytest.approx(0.0)
    assert tex.sample(x_top - 2.0, y_left + 1.3) == pytest.approx(128 / 255)


def test_that_a_missing_or_broken_image_is_named(tmp_path: Path) -> None:
    config = TextureConfig(kind=TextureKind.IMAGE, file=tmp_path / "none.png", size_m=(1.0, 1.0))
    with pytest.raises(ConfigError, match=r"file: .*none\.png: file not found"):
        GroundTexture(config)
    (tmp_path / "junk.png").write_bytes(b"not a picture")
    with pytest.raises(ConfigError, match=r"junk\.png: not an image"):
        GroundTexture(TextureConfig(kind=TextureKind.IMAGE, file=tmp_path / "junk.png", size_m=(1.0, 1.0)))


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"kind": "marble"}, "kind"),
        ({"contrast": 0.0}, "contrast"),
        ({"contrast": 1.5}, "contrast"),
        ({"brightness": 0.0}, "brightness"),
        ({"period_m": 0.01}, "period_m"),  # two texels
        ({"snow_fraction": 1.2}, "snow_fraction"),
        ({"texel_m": -0.001}, "texel_m"),
        ({"kind": "image", "size_m": (1.0, 1.0)}, "file"),
        ({"kind": "image", "file": Path("a.png")}, "size_m"),
        ({"kind": "image", "file": Path("a.png"), "size_m": (1.0, 0.0)}, "size_m"),
        ({"file": Path("a.png")}, "file"),
    ],
)
def test_that_a_bad_texture_config_names_the_key(kwargs: dict, key: str) -> None:
    with pytest.raises(ConfigError, match=rf"^{key}: "):
        TextureConfig(**kwargs)
