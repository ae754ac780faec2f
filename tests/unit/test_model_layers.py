"""The model's layers against hand-derived values and a plain NumPy reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from avdm_uav.model import AVDM, AVDMConfig
from avdm_uav.model import kernels as K
from avdm_uav.model.decoder import michelson, period_from_boundaries
from avdm_uav.stimuli import Eye, Grating, Waveform, grating_frames
from tests.unit.reference_model import ReferenceAVDM


def test_that_persistence_coefficients_follow_eq_4() -> None:
    p = AVDMConfig(persistence_steps=3, persistence_mu=1.0).persistence_coefficients
    assert p == pytest.approx((1 / (1 + math.e), 1 / (1 + math.e**2), 1 / (1 + math.e**3)))
    assert p[0] == pytest.approx(0.268941, abs=1e-6)


@pytest.mark.parametrize(
    ("tau_s", "rate_hz", "frames"),
    [(0.005, 200.0, 1), (0.08, 200.0, 16), (0.01, 100.0, 1), (0.015, 200.0, 3), (0.002, 500.0, 1)],
)
def test_that_the_delay_in_frames_is_tau_times_the_rate(tau_s: float, rate_hz: float, frames: int) -> None:
    assert AVDMConfig(tau_s=tau_s, frame_rate_hz=rate_hz).delay_frames == frames


def test_that_a_delay_that_is_not_whole_frames_is_refused() -> None:
    with pytest.raises(ValueError, match="tau_s"):
        AVDMConfig(tau_s=0.0075, frame_rate_hz=200.0)


def test_that_michelson_contrast_of_a_known_frame_is_exact() -> None:
    frame = np.full((10, 4), 0.2, np.float32)
    frame[::2] = 0.6
    model = AVDM(AVDMConfig(rows=10, cols=4), shape=(10, 4))
    est = model.step(frame)
    assert est.contrast == pytest.approx((0.6 - 0.2) / (0.6 + 0.2), rel=1e-6)
    assert michelson(0.0, 0.0) != michelson(0.0, 0.0)  # NaN for a black frame


def test_that_the_period_of_a_square_grating_is_counted_from_its_boundaries() -> None:
    # 66 rows at 2 deg/px; a square wave of period 10 px (20 deg) with edges between rows.
    rows = np.arange(66)
    line = np.where((rows // 5) % 2 == 0, 1.0, 0.25).astype(np.float32)
    frame = np.repeat(line[:, None], 60, axis=1)
    boundaries = np.count_nonzero(line[1:] != line[:-1])
    assert boundaries == 13  # by hand: 65 intervals, an edge every 5 rows
    model = AVDM(AVDMConfig())
    est = model.step(frame)
    assert est.period_deg == pytest.approx(2 * 65 * 2.0 / 13)
    assert period_from_boundaries(13.0, 66, 2.0) == pytest.approx(20.0)
    assert math.isnan(period_from_boundaries(0.0, 66, 2.0))


def _run_both(frames: np.ndarray, config: AVDMConfig) -> tuple[list[np.ndarray], list[dict[str, float]]]:
    model = AVDM(config, frames.shape[1:])
    ref = ReferenceAVDM(frames.shape[1:], config.persistence_steps, config.persistence_mu, config.delay_frames)
    rows, refs = [], []
    for f in frames:
        model.step(f)
        rows.append(model._ring[(model._since - 1) % model._window].copy())
        refs.append(ref.step(f.astype(np.float64) / (255.0 if f.dtype == np.uint8 else 1.0)))
    return rows, refs


@pytest.mark.parametrize("waveform", [Waveform.SINE, Waveform.SQUARE, Waveform.CHECKERBOARD])
@pytest.mark.parametrize("delay", [1, 3, 16])
def test_that_the_compiled_layers_match_the_numpy_reference(waveform: Waveform, delay: int) -> None:
    config = AVDMConfig(tau_s=delay / 200.0)
    frames = grating_frames(Grating(24.0, 240.0, 0.5, waveform, 1, 17.0), Eye(), 40)
    rows, refs = _run_both(frames, config)
    keys = {
        "imin": K.S_IMIN,
        "imax": K.S_IMAX,
        "boundaries": K.S_BOUNDARIES,
        "pref": K.S_CORR_PREF,
        "null": K.S_CORR_NULL,
        "grad": K.S_GRAD,
        "grad_sq": K.S_GRAD_SQ,
    }
    for row, ref in zip(rows[1:], refs[1:], strict=True):
        for name, col in keys.items():
            assert row[col] == pytest.approx(ref[name], rel=2e-4, abs=1e-9), name


def test_that_uint8_frames_give_the_same_layers_as_their_float_values() -> None:
    rng = np.random.default_rng(3)
    frames = (rng.random((25, 20, 12)) * 255).astype(np.uint8)
    rows_u8, _ = _run_both(frames, AVDMConfig(rows=20, cols=12))
    rows_f, _ = _run_both((frames / 255.0).astype(np.float32), AVDMConfig(rows=20, cols=12))
    np.testing.assert_allclose(np.array(rows_u8), np.array(rows_f), rtol=1e-5, atol=1e-9)


def _arms(direction: int, waveform: Waveform = Waveform.SINE, omega: float = 200.0) -> tuple[float, float]:
    model = AVDM(AVDMConfig())
    frames = grating_frames(Grating(30.0, omega, 0.8, waveform, direction, 40.0), Eye(), 60)
    for f in frames:
        model.step(f)
    out = model.window_aggregate()
    return out[K.S_CORR_PREF], out[K.S_CORR_NULL]


@pytest.mark.parametrize("waveform", [Waveform.SINE, Waveform.SQUARE])
def test_that_preferred_motion_makes_the_preferred_arm_stronger(waveform: Waveform) -> None:
    pref, null = _arms(+1, waveform)
    assert pref > null > 0


@pytest.mark.parametrize("waveform", [Waveform.SINE, Waveform.SQUARE])
def test_that_opposite_motion_makes_the_null_arm_stronger(waveform: Waveform) -> None:
    pref, null = _arms(-1, waveform)
    assert null > pref > 0


def test_that_opposite_motion_gives_a_smaller_paper_response_that_is_still_positive() -> None:
    # alpha = 0.25 is only partly direction-selective: R = pref - alpha null stays > 0.
    fwd = _arms(+1)
    rev = _arms(-1)
    r_fwd = fwd[0] - 0.25 * fwd[1]
    r_rev = rev[0] - 0.25 * rev[1]
    assert 0 < r_rev < r_fwd


def test_that_a_static_scene_gives_zero_response() -> None:
    frame = grating_frames(Grating(20.0, 0.0, 0.7), Eye(), 1)[0]
    model = AVDM(AVDMConfig())
    for _ in range(40):
        est = model.step(frame)
    assert est.response == 0.0
    assert not est.valid and est.reason.value == "non-positive-response"
    assert math.isnan(est.omega_deg_s)


def test_that_the_first_valid_estimate_comes_after_the_warm_up() -> None:
    config = AVDMConfig()
    model = AVDM(config)
    frames = grating_frames(Grating(30.0, 200.0), Eye(), 40)
    valid = [model.step(f).valid for f in frames]
    assert config.warm_up_frames == 20  # max(m, delay) + window = 10 + 10
    assert not any(valid[: config.warm_up_frames])
    assert all(valid[config.warm_up_frames :])


def test_that_reset_and_rerun_give_identical_estimates(shipped_config: AVDMConfig) -> None:
    frames = grating_frames(Grating(38.0, 300.0, 0.5, Waveform.SQUARE), Eye(), 60)
    model = AVDM(shipped_config)
    first = [model.step(f, i / 200.0) for i, f in enumerate(frames)]
    model.reset()
    second = [model.step(f, i / 200.0) for i, f in enumerate(frames)]
    assert [e.omega_deg_s for e in first[25:]] == [e.omega_deg_s for e in second[25:]]
    assert [e.valid for e in first] == [e.valid for e in second]


def test_that_memory_per_instance_is_small() -> None:
    assert AVDM(AVDMConfig()).memory_bytes < 300 * 1024
