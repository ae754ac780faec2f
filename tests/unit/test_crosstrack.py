"""The cross-track decode (avdm_uav/model/crosstrack.py) on textures drifting at an angle."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from avdm_common.errors import ConfigError
from avdm_uav.model import AVDM, AVDMConfig, Invalid
from avdm_uav.model.crosstrack import KAPPA_NOISE, CrossTrackAVDM, CrossTrackConfig, Flow2D
from avdm_uav.stimuli import Eye, Grating, Texture, TextureKind, Waveform, checkerboard_frames, grating_frames, texture_frames
from tests.conftest import CONFIGS

EYE = Eye(rows=30, cols=60)  # the companion's region of interest: 30 rows along the track x 60 columns
N = 70


@pytest.fixture(scope="module")
def config() -> AVDMConfig:
    return AVDMConfig.from_yaml(CONFIGS / "avdm.yaml")


def _noisy(frames: np.ndarray, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(frames + rng.normal(0.0, 0.01, frames.shape).astype(np.float32), 0.0, 1.0)


def _decode(config: AVDMConfig, frames: np.ndarray) -> list[Flow2D]:
    dec = CrossTrackAVDM(config, EYE.shape)
    return [dec.step(f, k / EYE.frame_rate_hz) for k, f in enumerate(frames)][30:]


def _pink(speed: float, angle: float, seed: int = 3) -> np.ndarray:
    return _noisy(
        texture_frames(Texture(TextureKind.PINK, speed, seed=seed, angle_deg=angle, tile_rows=512, tile_cols=512), EYE, N)
    )


def _median(flows: list[Flow2D]) -> tuple[float, float, float]:
    assert all(f.valid for f in flows), {f.reason for f in flows}
    return (float(np.median([f.along_deg_s for f in flows])), float(np.median([f.cross_deg_s for f in flows])),
            float(np.median([f.confidence for f in flows])))  # fmt: skip


@pytest.mark.parametrize("angle_deg", [30.0, 60.0, 90.0, 150.0, 240.0, 300.0])
def test_that_both_components_follow_the_drift_with_the_signs_of_the_image_axes(config: AVDMConfig, angle_deg: float) -> None:
    along, cross, conf = _median(_decode(config, _pink(150.0, angle_deg)))
    a, c = 150.0 * math.cos(math.radians(angle_deg)), 150.0 * math.sin(math.radians(angle_deg))
    # measured (tools/crosstrack_accuracy.py): within 6 % of the speed in the median over 1/f noise
    assert abs(along - a) < 0.15 * 150.0 and abs(cross - c) < 0.15 * 150.0
    for got, want in ((along, a), (cross, c)):
        if abs(want) > 30.0:
            assert math.copysign(1.0, got) == math.copysign(1.0, want)
    assert 0.2 < conf <= 1.0


def test_that_pure_forward_motion_over_good_texture_measures_about_zero_lateral_flow(config: AVDMConfig) -> None:
    flows = _decode(config, _pink(229.0, 0.0))
    along, cross, conf = _median(flows)
    assert abs(along - 229.0) < 0.1 * 229.0
    assert abs(cross) < 0.03 * 229.0  # a measured zero, not unknown
    assert conf > 0.3


def test_that_stripes_across_the_track_leave_the_lateral_flow_unknown(config: AVDMConfig) -> None:
    # no texture along the columns: the transposed instance sees noise alone (its own decoder reads 1500 deg/s)
    for wave in (Waveform.SINE, Waveform.SQUARE):
        flows = _decode(config, _noisy(grating_frames(Grating(30.0, 200.0, waveform=wave), EYE, N)))
        assert all(not f.valid and f.reason is Invalid.NO_TEXTURE and f.confidence == 0.0 for f in flows)
        assert all(math.isnan(f.cross_deg_s) and math.isnan(f.along_deg_s) for f in flows)


def test_that_a_still_scene_is_no_motion_not_a_zero(config: AVDMConfig) -> None:
    still = np.repeat(texture_frames(Texture(TextureKind.PINK, 0.0, seed=4, tile_rows=512), EYE, 1), N, axis=0)
    flows = _decode(config, _noisy(still))
    assert all(f.reason is Invalid.NO_MOTION for f in flows)


def test_that_a_checkerboard_drifting_diagonally_reads_equal_components(config: AVDMConfig) -> None:
    speed = 100.0 * math.sqrt(2.0)
    along, cross, _ = _median(_decode(config, _noisy(checkerboard_frames(6.0, speed, EYE, N, angle_deg=45.0))))
    assert along == pytest.approx(cross, rel=0.05) and abs(along - 100.0) < 15.0


def test_that_sharing_the_along_track_instance_changes_nothing_and_gives_the_same_flow(config: AVDMConfig) -> None:
    frames = (_pink(200.0, 20.0) * 255).astype(np.uint8)
    alone = AVDM(config, EYE.shape)
    ref = [alone.step(f, k / 200.0) for k, f in enumerate(frames)]
    shared_model = AVDM(config, EYE.shape)
    shared = CrossTrackAVDM(config, EYE.shape, along=shared_model)
    own = CrossTrackAVDM(config, EYE.shape)
    for k, f in enumerate(frames):
        e = shared_model.step(f, k / 200.0)
        assert e == ref[k]  # the along-track model's outputs are untouched
        a, b = shared.step(f, k / 200.0, e), own.step(f, k / 200.0)
        assert (a.along_deg_s, a.cross_deg_s, a.confidence, a.reason) == pytest.approx(
            (b.along_deg_s, b.cross_deg_s, b.confidence, b.reason), nan_ok=True
        )


def test_that_reset_replays_identically_and_the_warm_up_is_unknown(config: AVDMConfig) -> None:
    frames = _pink(120.0, 70.0)
    dec = CrossTrackAVDM(config, EYE.shape)
    first = [dec.step(f, k / 200.0) for k, f in enumerate(frames)]
    dec.reset()
    again = [dec.step(f, k / 200.0) for k, f in enumerate(frames)]
    assert [repr(dataclasses.replace(f, frame_index=0)) for f in first] == [
        repr(dataclasses.replace(f, frame_index=0)) for f in again
    ]
    assert all(f.reason is Invalid.WARMING_UP for f in first[:20]) and first[-1].valid


def test_that_bad_input_is_a_clear_error_or_an_invalid_flow(config: AVDMConfig) -> None:
    dec = CrossTrackAVDM(config, EYE.shape)
    with pytest.raises(Exception, match="shape"):
        dec.step(np.zeros((60, 30), np.float32), 0.0)
    bad = np.full(EYE.shape, np.nan, np.float32)
    assert dec.step(bad, 0.005).reason is Invalid.NON_FINITE
    with pytest.raises(ValueError, match="needs its estimate"):
        CrossTrackAVDM(config, EYE.shape, along=AVDM(config, EYE.shape)).step(np.zeros(EYE.shape, np.float32), 0.0)
    with pytest.raises(ValueError, match="shape"):
        CrossTrackAVDM(config, EYE.shape, along=AVDM(config, (66, 60)))
    with pytest.raises(ConfigError, match="kappa_texture"):
        CrossTrackConfig(kappa_texture=KAPPA_NOISE)


def test_that_white_noise_sharpness_is_what_the_model_measures_on_noise_and_below_the_gate(config: AVDMConfig) -> None:
    from avdm_uav.model.crosstrack import KAPPA_MARGIN, sharpness

    for seed in range(5):
        rng = np.random.default_rng(seed)
        m = AVDM(config, (60, 30))
        for k in range(15):
            m.step(np.clip(0.5 + rng.normal(0.0, 0.02, (60, 30)), 0.0, 1.0).astype(np.float32), k / 200.0)
        kappa = sharpness(m.window_aggregate())  # measured 0.1137-0.1165 (200 x 200: 0.1128-0.1131)
        assert kappa == pytest.approx(KAPPA_NOISE, abs=0.005) and kappa < KAPPA_NOISE + KAPPA_MARGIN


def test_that_textures_and_checkerboards_refuse_a_bad_angle_and_gratings_any() -> None:
    with pytest.raises(ConfigError, match="angle_deg"):
        Grating(20.0, 100.0, angle_deg=10.0)
    with pytest.raises(ConfigError, match="angle_deg"):
        Texture(TextureKind.PINK, 100.0, angle_deg=math.nan)
    g = grating_frames(Grating(12.0, 400.0, waveform=Waveform.CHECKERBOARD, angle_deg=90.0), EYE, 2)
    assert np.array_equal(g[1][:, 1:], g[0][:, :-1])  # 400 deg/s = one pixel a frame toward increasing column
