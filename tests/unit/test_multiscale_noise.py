"""The multiscale decoder takes the camera's noise out of its statistics: the noise's variance
measured from the frames' temporal second difference (``NoiseMeter``), what white noise gives
a scale per unit variance (``noise_alone``: per correlator arm, in S_GRAD and S_GRAD_SQ), the
response from the arms less it (``steady.noise_free_response``, ``multiscale._ScaleDecoder``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from avdm_uav.detectors import get_detector
from avdm_uav.model import AVDMConfig
from avdm_uav.model import kernels as K
from avdm_uav.model.frames import Timing
from avdm_uav.model.multiscale import NoiseMeter, noise_alone
from avdm_uav.model.steady import noise_free_response
from avdm_uav.paths import DEFAULT_AVDM_CONFIG
from tests.unit.moving_textures import noise_texture_frames

SHAPE = (30, 60)  # the companion's region of interest


@pytest.fixture(scope="module")
def config() -> AVDMConfig:
    return AVDMConfig.from_yaml(DEFAULT_AVDM_CONFIG).with_camera(2.0, 200.0, *SHAPE)


def _low_contrast(frames: np.ndarray, contrast: float) -> np.ndarray:
    return (0.5 + contrast * (frames - 0.5)).astype(np.float32)


def _noisy(frames: np.ndarray, sigma: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(frames + sigma * rng.standard_normal(frames.shape), 0.0, 1.0).astype(np.float32)


def test_that_the_noise_meter_measures_the_noise_and_not_a_slowly_moving_texture() -> None:
    clean = _low_contrast(noise_texture_frames(50.0, 40, SHAPE, seed=3), 0.3)  # an eighth of a pixel a frame
    for sigma, lo, hi in ((0.0, 0.0, 1e-7), (0.01, 0.9e-4, 1.1e-4), (0.03, 0.9 * 9e-4, 1.1 * 9e-4)):
        frames = _noisy(clean, sigma, seed=4) if sigma else clean
        meter = NoiseMeter(SHAPE, 10)
        values = [meter.update(f, 1.0, Timing.NEXT if i else Timing.FIRST) for i, f in enumerate(frames)]
        assert values[0] == values[1] == 0.0  # two frames give no second difference
        assert lo <= values[-1] <= hi, (sigma, values[-1])


def test_that_a_gap_restarts_the_differences_and_a_reset_forgets_the_noise() -> None:
    frames = _noisy(np.full((8, *SHAPE), 0.5, np.float32), 0.02, seed=5)
    meter = NoiseMeter(SHAPE, 10)
    meter.EVERY = 1  # every frame that qualifies measured (one in EVERY otherwise: the next test)
    for i in range(4):
        v = meter.update(frames[i], 1.0, Timing.NEXT)
    assert v > 0.0
    assert meter.update(frames[4], 1.0, Timing.GAP) == v  # no difference across a gap: the value holds
    assert meter.update(frames[5], 1.0, Timing.NEXT) == v  # one frame after it: still none
    assert meter.update(frames[6], 1.0, Timing.NEXT) != v
    nan_frame = frames[7].copy()
    nan_frame[0, 0] = np.nan
    held = meter.variance
    assert meter.update(nan_frame, 1.0, Timing.NEXT) == held
    meter.reset()
    assert meter.variance == 0.0


def test_that_one_qualifying_frame_in_every_few_is_measured_and_only_slow_ones_qualify() -> None:
    frames = _noisy(np.full((40, *SHAPE), 0.5, np.float32), 0.01, seed=9)
    meter = NoiseMeter(SHAPE, 10)
    values = [meter.update(f, 1.0, Timing.NEXT, slow=i < 30) for i, f in enumerate(frames)]
    changed = [i for i in range(1, len(values)) if values[i] != values[i - 1]]
    assert changed == list(range(2, 30, meter.EVERY))  # the first once two frames precede it
    assert values[-1] == pytest.approx(1e-4, rel=0.1)


def test_that_the_noise_free_response_is_the_calibrated_one_without_noise_and_never_negative() -> None:
    for pref, null in ((3.0e-6, 1.0e-6), (1.0e-6, 3.0e-6), (2.0e-6, 2.0e-6), (0.0, 5.0e-7)):
        assert noise_free_response(pref, null, 0.25, 0.0) == max(pref, null) - 0.25 * min(pref, null)
    assert noise_free_response(3.0e-6, 2.0e-6, 0.25, 1.0e-6) == pytest.approx(2.0e-6 - 0.25 * 1.0e-6)
    assert noise_free_response(3.0e-6, 2.0e-6, 0.25, 2.5e-6) == pytest.approx(5.0e-7)  # the weaker arm floored at 0
    assert noise_free_response(1.0e-6, 1.0e-6, 0.25, 2.0e-6) == 0.0


def test_that_the_noise_response_per_variance_is_what_white_noise_gives_a_scale(config: AVDMConfig) -> None:
    kappa0, (arm, grad, grad_sq) = noise_alone(config)
    assert -0.6 < kappa0 < -0.3  # the [1, 2, 1] blur's shared noise (see noise_coherence)
    det = get_detector("avdm-ms", config, None, SHAPE)
    rng = np.random.default_rng(6)
    stats = []
    for i in range(60):  # a static scene with 2 % noise: every statistic is the noise's alone
        det.step((0.5 + 0.02 * rng.standard_normal(SHAPE)).astype(np.float32), i / 200.0)
        if i >= 30:
            o = det.models[1].window_aggregate()  # the 2 x 2 scale: a quarter of the variance
            stats.append((0.5 * (o[K.S_CORR_PREF] + o[K.S_CORR_NULL]), o[K.S_GRAD], o[K.S_GRAD_SQ]))
    got = np.mean(stats, axis=0)
    want = np.array([arm, grad, grad_sq]) * 0.02**2 / 4
    assert got == pytest.approx(want, rel=0.1)


def _decoded(config: AVDMConfig, frames: np.ndarray, corrected: bool = True) -> float:
    det = get_detector("avdm-ms", config, None, SHAPE)
    if not corrected:  # the statistics as they are: what the decoder read before it took the noise out
        det._per_variance = [(0.0, 0.0, 0.0)] * len(det._per_variance)
        det._steady.set_noise(det._per_variance)
    values = [e.omega_deg_s for i, f in enumerate(frames) if (e := det.step(f, i / 200.0)).valid and i >= 30]
    return float(np.mean(values)) if values else math.nan


@pytest.mark.parametrize(("omega_deg_s", "raw_min", "corrected_max"), [(50.0, 0.15, 0.12), (200.0, -1.0, 0.06)])
def test_that_noise_no_longer_makes_slow_motion_over_faint_texture_read_fast(
    config: AVDMConfig, omega_deg_s: float, raw_min: float, corrected_max: float
) -> None:
    """A smooth texture of 4 % rms with 1 % noise at an eighth (and half) of a pixel per frame:
    the statistics as they are read +19 % at 50 deg/s against the noise-free frames; less
    the noise, within 12 % (the rest is the rectification's: where the texture's response
    is larger than the noise's, noise adds less than it does alone, so this over-corrects
    dense faint textures, -8 % here), and within 6 % at 200 deg/s."""
    clean = _low_contrast(noise_texture_frames(omega_deg_s, 80, SHAPE, seed=7), 0.3)
    noisy = _noisy(clean, 0.01, seed=8)
    without = _decoded(config, clean)
    assert abs(without / omega_deg_s - 1.0) < 0.1
    assert _decoded(config, clean, corrected=False) == pytest.approx(without, rel=1e-3)  # ~no noise: ~no correction
    raw = _decoded(config, noisy, corrected=False) / without - 1.0
    corrected = _decoded(config, noisy) / without - 1.0
    assert raw > raw_min, raw
    assert abs(corrected) < corrected_max, corrected
