"""The texture confidence (issue 11 item 5): noise alone, a uniform grey and stripes along the
track are not texture to fly by; a grating the vehicle flies over is."""

from __future__ import annotations

import math

import numpy as np
import pytest

from avdm_common.errors import ConfigError
from avdm_uav.confidence import ConfidenceConfig, TextureConfidence

ROWS, COLS, DT = 30, 60, 0.005


def frames(kind: str, noise: float, n: int = 120, speed_px_s: float = 115.0, seed: int = 0) -> list[np.ndarray]:
    """ROI frames (rows along the motion axis) of a scene moving ``speed_px_s`` along the rows."""
    rng = np.random.default_rng(seed)
    r = np.arange(ROWS)[:, None]
    c = np.arange(COLS)[None, :]
    out = []
    for k in range(n):
        shift = speed_px_s * k * DT
        if kind == "grating":  # stripes across the track, 11.5 px period, moving along the rows
            scene = 0.33 + 0.27 * np.sin(2 * np.pi * (r - shift) / 11.5) + 0 * c
        elif kind == "along":  # stripes along the track: vary across only, the motion leaves them
            scene = 0.33 + 0.27 * np.sin(2 * np.pi * c / 11.5) + 0 * r
        elif kind == "uniform":
            scene = np.full((ROWS, COLS), 0.45)
        else:
            raise ValueError(kind)
        img = scene + rng.normal(0.0, noise, (ROWS, COLS))
        out.append(np.clip(np.round(img * 255), 0, 255).astype(np.uint8))
    return out


def verdicts(kind: str, noise: float, **kw: float) -> list[bool]:
    tc = TextureConfidence(ConfidenceConfig())
    return [tc.update(f, k * DT).confident for k, f in enumerate(frames(kind, noise, **kw))][10:]


@pytest.mark.parametrize("noise", [0.0, 0.01, 0.05, 0.2])
@pytest.mark.parametrize("kind", ["uniform", "along"])
def test_that_nothing_to_see_is_never_confident(kind: str, noise: float) -> None:
    assert not any(verdicts(kind, noise))


@pytest.mark.parametrize("noise", [0.0, 0.01, 0.05])
def test_that_a_grating_flown_over_is_confident(noise: float) -> None:
    assert all(verdicts("grating", noise))


def test_that_a_grating_at_a_30_hz_camera_is_confident_too() -> None:
    tc = TextureConfidence(ConfidenceConfig())
    dt = 1 / 30
    seen = [tc.update(f, k * dt).confident for k, f in enumerate(frames("grating", 0.01, n=40, speed_px_s=115.0 * dt / DT))]
    assert all(seen[3:])


def test_that_a_hover_over_a_grating_is_not_confident() -> None:
    """No motion, no v/h to measure."""
    assert not any(verdicts("grating", 0.01, speed_px_s=0.0))


def test_that_the_vehicles_own_pitching_is_not_motion_over_the_ground() -> None:
    """A scene that moves along the rows only because the vehicle pitches (a static grating seen
    through a rotating camera): with the rotation known, no translation is left."""
    tc = TextureConfidence(ConfidenceConfig(), pixel_pitch_deg=2.0)
    rot_deg_s = 230.0  # the image motion of the rotation (115 px/s at 2 deg per pixel)
    seen = [tc.update(f, k * DT, rot_deg_s).confident for k, f in enumerate(frames("grating", 0.01))]
    assert not any(seen[10:])


def test_that_a_broken_frame_is_not_confident() -> None:
    tc = TextureConfidence(ConfidenceConfig())
    bad = np.full((ROWS, COLS), np.nan, np.float32)
    assert not tc.update(bad, 0.0).confident
    assert not tc.update(np.zeros((1, COLS), np.uint8), DT).confident


@pytest.mark.parametrize(
    ("key", "value"), [("min_snr", -1.0), ("noise_floor", math.nan), ("max_shift_px", 0), ("enabled", "yes")]
)
def test_that_a_bad_confidence_config_names_its_key(key: str, value: object) -> None:
    with pytest.raises(ConfigError, match=key):
        ConfidenceConfig(**{key: value})  # type: ignore[arg-type]


def _fine_ground(n: int, px_per_frame: float, noise: float, seed: int = 0) -> list[np.ndarray]:
    """A texture finer than two pixels (white, box-averaged over a third of a pixel: gravel seen
    from high up) moving ``px_per_frame`` along the rows, with ``noise``, as uint8."""
    rng = np.random.default_rng(seed)
    fine = rng.random((3 * (ROWS + int(px_per_frame * n) + 4), COLS))
    out = []
    for k in range(n):
        start = round(3 * px_per_frame * (n - k))  # moving toward increasing row index
        box = fine[start : start + 3 * ROWS].reshape(ROWS, 3, COLS).mean(axis=1)
        img = 0.2 + 0.6 * box + rng.normal(0.0, noise, (ROWS, COLS))
        out.append(np.clip(np.round(img * 255), 0, 255).astype(np.uint8))
    return out


@pytest.mark.parametrize("px_per_frame", [1.0, 2.0, 3.3, 6.7])
def test_that_fine_ground_moving_pixels_a_frame_at_a_slow_camera_is_texture(px_per_frame: float) -> None:
    """30 frames/s at 2 deg per pixel: 100-400 deg/s are 1.7-6.7 pixels a frame. The same
    pixel's product has decorrelated after one frame and the neighbour's within the frame, but
    the product at the shift the ground moved by has not."""
    tc = TextureConfidence(ConfidenceConfig())
    dt = 1 / 30
    seen = [tc.update(f, k * dt) for k, f in enumerate(_fine_ground(30, px_per_frame, 0.01))]
    assert all(v.confident for v in seen[5:])
    # the texture's variance, not a noise-sized fluke (noise alone: about 0); a third of a pixel off the
    # nearest whole shift (3.3, 6.7) leaves a third of this white texture's variance uncorrelated: about 2
    assert min(v.snr for v in seen[5:]) > (10.0 if px_per_frame == round(px_per_frame) else 1.4)


def test_that_noise_alone_has_no_texture_at_any_shift() -> None:
    """The shift is chosen on one half of the columns and read on the other: noise gains nothing
    by the search (texture energy within a few sampling spreads of 0)."""
    rng = np.random.default_rng(5)
    tc = TextureConfidence(ConfidenceConfig())
    out = [tc.update(np.clip(np.round((0.45 + 0.05 * rng.standard_normal((ROWS, COLS))) * 255), 0, 255).astype(np.uint8),
                     k / 30) for k in range(60)]  # fmt: skip
    var = 0.05**2
    assert all(abs(v.texture_energy) < 0.1 * var and not v.confident for v in out[5:])
