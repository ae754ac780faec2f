"""Bad input: programming errors raise, bad data gives an invalid estimate with a reason."""

from __future__ import annotations

import math

import numpy as np
import pytest

from avdm_common.errors import ConfigError, FrameError
from avdm_uav.model import AVDM, AVDMConfig, Invalid
from avdm_uav.stimuli import Eye, Grating, grating_frames

DT = 1.0 / 200.0


@pytest.fixture
def frames() -> np.ndarray:
    return grating_frames(Grating(30.0, 250.0, 0.6), Eye(), 80)


def _settled(config: AVDMConfig | None = None) -> tuple[AVDM, np.ndarray]:
    model = AVDM(config or AVDMConfig())
    fr = grating_frames(Grating(30.0, 250.0, 0.6), Eye(), 80)
    for i in range(40):
        model.step(fr[i], i * DT)
    return model, fr


@pytest.mark.parametrize(
    "bad",
    [
        np.zeros((60, 66), np.float32),
        np.zeros((66,), np.float32),
        np.zeros((66, 60, 3), np.uint8),
        np.zeros((1, 66, 60), np.float32),
    ],
)
def test_that_a_wrong_shape_raises_a_frame_error(bad: np.ndarray) -> None:
    with pytest.raises(FrameError):
        AVDM(AVDMConfig()).step(bad)


@pytest.mark.parametrize("dtype", [np.int32, np.bool_, np.complex64, np.int8])
def test_that_an_unsupported_dtype_raises_a_frame_error(dtype: type) -> None:
    with pytest.raises(FrameError, match="dtype"):
        AVDM(AVDMConfig()).step(np.zeros((66, 60), dtype))


def test_that_a_list_is_not_a_frame() -> None:
    with pytest.raises(FrameError, match="numpy array"):
        AVDM(AVDMConfig()).step([[0.0] * 60] * 66)  # type: ignore[arg-type]


def test_that_a_colour_frame_error_says_to_convert_to_grey() -> None:
    with pytest.raises(FrameError, match="grey"):
        AVDM(AVDMConfig()).step(np.zeros((66, 60, 3), np.uint8))


def test_that_float_frames_outside_0_1_raise_with_the_range() -> None:
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        AVDM(AVDMConfig()).step(np.full((66, 60), 255.0, np.float32))


def test_that_a_too_small_shape_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="shape"):
        AVDM(AVDMConfig(), shape=(4, 60))


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_that_non_finite_pixels_give_an_invalid_estimate_and_refill_the_delay_lines(value: float) -> None:
    model, fr = _settled()
    bad = fr[40].copy()
    bad[10, 10] = value
    est = model.step(bad, 40 * DT)
    assert not est.valid and est.reason is Invalid.NON_FINITE and math.isnan(est.omega_deg_s)
    # The stream restarts after the bad frame: a fresh model fed the same frames agrees.
    fresh = AVDM(AVDMConfig())
    for i in range(41, 80):
        a, b = model.step(fr[i], i * DT), fresh.step(fr[i], i * DT)
        assert a.valid == b.valid and a.reason == b.reason
        assert a.omega_deg_s == b.omega_deg_s or (math.isnan(a.omega_deg_s) and math.isnan(b.omega_deg_s))
    assert model.step(fr[79], 80 * DT).valid


def test_that_a_black_frame_is_invalid_not_a_crash() -> None:
    model, _ = _settled()
    for i in range(40, 70):
        est = model.step(np.zeros((66, 60), np.uint8), i * DT)
    assert not est.valid and est.reason is Invalid.BLACK_FRAME and math.isnan(est.omega_deg_s)


def test_that_a_uniform_frame_has_zero_contrast_and_is_invalid() -> None:
    model, _ = _settled()
    for i in range(40, 70):
        est = model.step(np.full((66, 60), 0.4, np.float32), i * DT)
    assert est.contrast == 0.0
    assert not est.valid and est.reason is Invalid.LOW_CONTRAST


def test_that_low_contrast_below_the_threshold_is_invalid() -> None:
    model = AVDM(AVDMConfig(min_contrast=0.05))
    fr = grating_frames(Grating(30.0, 250.0, 0.03), Eye(), 60)
    ests = [model.step(f) for f in fr]
    assert all(e.reason is Invalid.LOW_CONTRAST for e in ests[30:])


def test_that_a_timestamp_going_backwards_is_ignored_and_changes_nothing() -> None:
    model, fr = _settled()
    twin, _ = _settled()
    est = model.step(fr[40], 30 * DT)  # earlier than the last frame
    assert not est.valid and est.reason is Invalid.TIMESTAMP_BACKWARDS
    assert model.step(fr[40], 30 * DT).reason is Invalid.TIMESTAMP_BACKWARDS  # repeated too
    for i in range(40, 60):  # the model carries on as if the bad frames never came
        assert model.step(fr[i], i * DT).omega_deg_s == twin.step(fr[i], i * DT).omega_deg_s


def test_that_a_non_finite_timestamp_is_ignored() -> None:
    model, fr = _settled()
    assert model.step(fr[40], math.nan).reason is Invalid.TIMESTAMP_NON_FINITE


def test_that_a_gap_refills_the_delay_lines_instead_of_correlating_across_it() -> None:
    model, fr = _settled()
    est = model.step(fr[50], 50 * DT)  # frames 40..49 never arrived
    assert not est.valid and est.reason is Invalid.GAP
    fresh = AVDM(AVDMConfig())
    fresh.step(fr[50], 50 * DT)
    for i in range(51, 80):
        a, b = model.step(fr[i], i * DT), fresh.step(fr[i], i * DT)
        assert a.reason == b.reason and (a.omega_deg_s == b.omega_deg_s or not a.valid)
    assert a.valid


def test_that_frames_faster_than_the_configured_rate_are_flagged() -> None:
    model, fr = _settled()
    t = 39 * DT
    for i in range(40, 70):
        t += DT / 3
        est = model.step(fr[i], t)
    assert not est.valid and est.reason is Invalid.RATE_MISMATCH


def test_that_jitter_within_tolerance_is_accepted() -> None:
    model, fr = _settled()
    rng = np.random.default_rng(0)
    ests = [model.step(fr[i], i * DT + rng.uniform(-0.2, 0.2) * DT) for i in range(40, 80)]  # intervals 0.6-1.4 frames
    assert all(e.valid for e in ests)


def test_that_frames_without_timestamps_are_taken_as_consecutive(frames: np.ndarray) -> None:
    a, b = AVDM(AVDMConfig()), AVDM(AVDMConfig())
    for i, f in enumerate(frames):
        ea, eb = a.step(f), b.step(f, i * DT)
    assert ea.omega_deg_s == eb.omega_deg_s and ea.valid
