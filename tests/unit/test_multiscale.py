"""The multiscale decoder (``avdm-ms``): pooling, the per-frame choice of scales, and
accuracy on stimuli it was not fitted on, with a small fit made here at 60 frames/s."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from avdm_uav.detectors import get_detector
from avdm_uav.experiments.fitting import FitSpec, collect_multiscale, fit_multiscale
from avdm_uav.experiments.gratings import HeldOutSpec, heldout_jobs
from avdm_uav.model import AVDMConfig
from avdm_uav.model.config import MultiscaleConfig
from avdm_uav.model.estimate import Estimate
from avdm_uav.model.multiscale import MultiscaleAVDM, usable_factors
from avdm_uav.model.pooling import Pyramid, pooled_shape
from avdm_uav.stimuli import Eye, Grating, Imaging, Texture, TextureKind, Waveform, grating_frames, texture_frames

RATE_HZ = 60.0
SMALL_FIT = FitSpec(
    period_nodes_deg=(10.0, 20.0, 40.0, 80.0),
    omega_nodes_deg_s=(15.0, 45.0, 135.0, 400.0, 1200.0),
    min_measure_s=0.4,
    max_measure_s=0.8,
    multiscale_widths=(1.0, 0.0),
)


@pytest.fixture(scope="module")
def fitted() -> AVDMConfig:
    base = AVDMConfig(frame_rate_hz=RATE_HZ, tau_s=1.0 / RATE_HZ)
    ms = fit_multiscale(base, SMALL_FIT, collect_multiscale(base, SMALL_FIT))
    return dataclasses.replace(base, decoder=dataclasses.replace(base.decoder, multiscale=ms))


def _decoded(config: AVDMConfig, frames: np.ndarray, settle: int = 25) -> float:
    det = get_detector("avdm-ms", config, None, frames.shape[1:])
    values = [e.omega_deg_s for i, f in enumerate(frames) if (e := det.step(f, i / RATE_HZ)).valid and i >= settle]
    return float(np.mean(values)) if values else math.nan


def test_that_pooling_averages_blocks_and_blurs_along_the_motion_axis() -> None:
    frame = np.arange(8 * 6, dtype=np.uint8).reshape(8, 6) * 5
    level = Pyramid(frame.shape, 2)
    assert level.shape == pooled_shape(frame.shape, 2) == (2, 3)
    out = level.pool(frame, 1.0 / 255.0)
    blocks = frame.reshape(4, 2, 3, 2).mean(axis=(1, 3)) / 255.0
    expected = 0.25 * blocks[:-2] + 0.5 * blocks[1:-1] + 0.25 * blocks[2:]
    assert out.dtype == np.float32 and np.allclose(out, expected, atol=1e-6)


def test_that_small_frames_drop_the_scales_they_cannot_hold() -> None:
    ms = MultiscaleConfig(factors=(1, 2, 4), min_rows=10)
    assert usable_factors(ms, (66, 60)) == (1, 2, 4)
    assert usable_factors(ms, (30, 60)) == (1, 2)
    assert usable_factors(ms, (12, 60)) == (1,)


def _scales(*rows: tuple[float, float]) -> list[Estimate]:
    """Valid estimates of scales 1, 2, 4 (omega, confidence), periods every scale allows."""
    return [Estimate(om, True, None, 0.5, 80.0, 1.0, 0.0, 0, confidence=c) for om, c in rows]


def test_that_a_coarse_scale_at_confidence_zero_does_not_set_the_reference_speed() -> None:
    det = MultiscaleAVDM(AVDMConfig(), (66, 60))
    assert det.factors == (1, 2, 4)
    # slow motion (0.15 pixel per frame): the finest scale's speed; the coarsest reads garbage, unsure
    unsure = det.blend(_scales((60.0, 0.7), (64.0, 0.5), (1200.0, 0.0)))
    assert unsure.valid and unsure.omega_deg_s == 60.0 and unsure.confidence == 0.7
    # the same garbage, sure of itself, takes the blend to the coarsest scale (as before confidences were used)
    sure = det.blend(_scales((60.0, 0.7), (64.0, 0.5), (1200.0, 1.0)))
    assert sure.omega_deg_s == 1200.0 and sure.confidence == 1.0
    # fast motion (2.25 pixels per frame): finer scales saturated and slow, the coarsest sure: its speed
    fast = det.blend(_scales((250.0, 0.8), (420.0, 0.8), (900.0, 0.9)))
    assert fast.omega_deg_s == 900.0
    # as sure as not: the reference lies between, the finer scales weigh in
    half = det.blend(_scales((250.0, 0.8), (420.0, 0.8), (900.0, 0.5)))
    assert 420.0 < half.omega_deg_s < 900.0


def test_that_without_a_fit_each_scale_is_decoded_by_its_normalised_response() -> None:
    det = MultiscaleAVDM(AVDMConfig())
    assert not det.fitted and det.factors == (1, 2, 4)
    frames = grating_frames(Grating(54.0, 120.0, 0.5, Waveform.SINE, 1, 3.0), Eye(), 60)
    values = [e.omega_deg_s for e in (det.step(f) for f in frames) if e.valid]
    assert values and float(np.mean(values)) == pytest.approx(120.0, rel=0.08)


@pytest.mark.parametrize(
    ("waveform", "period_deg", "omega_deg_s", "imaging"),
    [
        (Waveform.SINE, 19.0, 100.0, Imaging.GAUSSIAN),
        (Waveform.SQUARE, 54.0, 300.0, Imaging.BOX),
        (Waveform.CHECKERBOARD, 38.0, 200.0, Imaging.GAUSSIAN),
    ],
)
def test_that_held_out_gratings_decode_within_ten_percent_at_60_hz(
    fitted: AVDMConfig, waveform: Waveform, period_deg: float, omega_deg_s: float, imaging: Imaging
) -> None:
    eye = Eye(frame_rate_hz=RATE_HZ, imaging=imaging)
    frames = grating_frames(Grating(period_deg, omega_deg_s, 0.5, waveform, 1, 77.0), eye, 25 + 45)
    assert _decoded(fitted, frames) == pytest.approx(omega_deg_s, rel=0.10)


def test_that_a_natural_texture_decodes_within_ten_percent_at_60_hz_where_one_scale_saturates(fitted: AVDMConfig) -> None:
    eye = Eye(frame_rate_hz=RATE_HZ, imaging=Imaging.BOX)
    omega = 350.0  # 5.8 deg = 2.9 pixels per frame at the finest scale
    frames = texture_frames(Texture(TextureKind.PINK, omega, seed=202, tile_rows=512), eye, 25 + 30)
    assert _decoded(fitted, frames) == pytest.approx(omega, rel=0.10)
    ms = fitted.decoder.multiscale
    assert ms is not None
    one = dataclasses.replace(ms, factors=(1,), tables=ms.tables[:1])
    finest = dataclasses.replace(fitted, decoder=dataclasses.replace(fitted.decoder, multiscale=one))
    assert abs(_decoded(finest, frames) / omega - 1.0) > 0.15  # the finest scale alone cannot


def test_that_reverse_motion_is_negative(fitted: AVDMConfig) -> None:
    eye = Eye(frame_rate_hz=RATE_HZ)
    frames = grating_frames(Grating(38.0, 150.0, 0.8, Waveform.SINE, -1, 10.0), eye, 25 + 40)
    assert _decoded(fitted, frames) == pytest.approx(-150.0, rel=0.10)


def test_that_a_uniform_frame_is_invalid(fitted: AVDMConfig) -> None:
    det = get_detector("avdm-ms", fitted, None, (66, 60))
    ests = [det.step(np.full((66, 60), 128, np.uint8), i / RATE_HZ) for i in range(30)]
    assert not any(e.valid for e in ests)


def test_that_run_reset_run_gives_identical_estimates(fitted: AVDMConfig) -> None:
    frames = grating_frames(Grating(38.0, 250.0, 0.6, Waveform.SQUARE, 1, 5.0), Eye(frame_rate_hz=RATE_HZ), 40)
    det = get_detector("avdm-ms", fitted, None, (66, 60))
    first = [det.step(f).omega_deg_s for f in frames]
    det.reset()
    second = [det.step(f).omega_deg_s for f in frames]
    assert np.array_equal(np.array(first), np.array(second), equal_nan=True)


def test_that_the_held_out_sets_share_no_period_speed_or_imaging_width_with_the_fit_sets() -> None:
    fit, held = FitSpec(), HeldOutSpec()
    assert not set(fit.period_nodes_deg) & set(held.periods_deg)
    assert not set(fit.omega_nodes_deg_s) & set(held.omegas_deg_s)
    fit_widths = {w for w in fit.multiscale_widths if w > 0} | {1.0}  # the calibrated fit's eye: FWHM = pitch
    held_widths = {float(im[5:]) for im in held.imaging if im.startswith("gauss")}
    assert held_widths - fit_widths  # widths (and point sampling) the fits never saw
    assert "point" in held.imaging
    phases = {j[6] for j in heldout_jobs(held, Eye()) if j[0] == "gratings"}
    assert len(phases) > 100  # random phases of their own seed
