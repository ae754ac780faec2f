"""Estimate.confidence of the AVDM, and the gate on noise alone (issue 12)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from avdm_uav.model import AVDM, AVDMConfig, Estimate, Invalid
from avdm_uav.model import kernels as K
from avdm_uav.model.certainty import G_FLOOR, TEXTURE_NOISE_FLOOR, evidence_floor, relative_coherence
from avdm_uav.model.multiscale import MultiscaleAVDM, noise_coherence
from avdm_uav.stimuli import Eye, Grating, Waveform, grating_frames
from tests.unit.moving_textures import noise_texture_frames

DT = 1.0 / 200.0
SETTLE = 25


def _run(
    config: AVDMConfig, frames: np.ndarray, noise_sigma: float = 0.0, seed: int = 0, multiscale: bool = False
) -> list[Estimate]:
    rng = np.random.default_rng(seed)
    model = (MultiscaleAVDM if multiscale else AVDM)(config, frames.shape[1:])
    out = []
    for i, f in enumerate(frames):
        if noise_sigma > 0.0:
            f = np.clip(f + rng.normal(0.0, noise_sigma, f.shape), 0.0, 1.0).astype(np.float32)
        out.append(model.step(f, i * DT))
    return out[SETTLE:]


def _static(kind: str, n: int = 70) -> np.ndarray:
    if kind == "noise":
        return np.repeat(noise_texture_frames(0.0, 1, seed=2), n, axis=0)
    return grating_frames(Grating(30.0, 0.0, 0.6, Waveform.SINE, 1, 10.0), Eye(), n)


@pytest.mark.parametrize("kind", ["noise", "sine"])
@pytest.mark.parametrize("sigma", [0.003, 0.01, 0.03])
def test_that_a_static_scene_with_pixel_noise_reads_no_motion(shipped_config: AVDMConfig, kind: str, sigma: float) -> None:
    # It read 15-37 deg/s forward, valid: the rectified products of independent noise are not zero-mean.
    for e in _run(shipped_config, _static(kind), sigma):
        assert not e.valid or abs(e.omega_deg_s) < 5.0
        assert e.valid or e.confidence == 0.0


@pytest.mark.parametrize("kind", ["noise", "sine"])
@pytest.mark.parametrize("sigma", [0.003, 0.01, 0.03])
@pytest.mark.parametrize("rows", [66, 30])
def test_that_the_multiscale_decoder_reads_no_motion_in_a_static_noisy_scene(
    shipped_config: AVDMConfig, kind: str, sigma: float, rows: int
) -> None:
    # Its scales are blurred [1, 2, 1], so neighbours share their noise: it read up to 49 deg/s, valid.
    frames = _static(kind)[:, :rows]
    ests = _run(shipped_config.with_camera(2.0, 200.0, rows, 60), frames, sigma, multiscale=True)
    assert all(e.reason is Invalid.NO_MOTION and e.confidence == 0.0 for e in ests)


@pytest.mark.parametrize(
    "frames",
    [
        grating_frames(Grating(38.0, 25.0, 0.6, Waveform.SINE, 1, 10.0), Eye(), 60),
        noise_texture_frames(25.0, 60, seed=1),
        noise_texture_frames(600.0, 60, seed=4),
    ],
    ids=["sine-25", "noise-texture-25", "noise-texture-600"],
)
def test_that_the_multiscale_decoder_still_sees_slow_and_fast_motion(shipped_config: AVDMConfig, frames: np.ndarray) -> None:
    ests = _run(shipped_config, frames, multiscale=True)
    assert all(e.valid and e.confidence > 0.3 for e in ests)


def test_that_blurred_noise_has_a_coherence_of_its_own_and_unblurred_noise_none(shipped_config: AVDMConfig) -> None:
    k0 = noise_coherence(shipped_config)
    assert -0.6 < k0 < -0.25  # measured -0.43 for the [1, 2, 1] blur
    frames = np.repeat(noise_texture_frames(0.0, 1, seed=2), 70, axis=0)
    model = AVDM(shipped_config, frames.shape[1:])
    rng = np.random.default_rng(4)
    kappas = []
    for i, f in enumerate(frames):
        model.step(np.clip(f + rng.normal(0.0, 0.01, f.shape), 0.0, 1.0).astype(np.float32), i * DT)
        o = model.window_aggregate()
        same = o[K.S_CORR_PREF] + o[K.S_CORR_NULL]
        if i >= SETTLE:
            kappas.append((same - o[K.S_CROSS]) / (same + o[K.S_CROSS]))
    assert abs(float(np.mean(kappas))) < 0.03  # a camera's own pixels: independent noise, no offset


def test_that_relative_coherence_maps_the_noise_to_zero_and_keeps_the_ends() -> None:
    for k0 in (-0.43, 0.2):
        assert relative_coherence(k0, k0) == 0.0
        assert relative_coherence(1.0, k0) == pytest.approx(1.0)
        assert relative_coherence(-1.0, k0) == pytest.approx(-1.0)
        xs = [relative_coherence(k, k0) for k in np.linspace(-0.99, 0.99, 41)]
        assert all(b > a for a, b in itertools.pairwise(xs))
    assert relative_coherence(0.37, 0.0) == 0.37


def test_that_the_compiled_gate_is_the_python_one() -> None:
    from avdm_uav.model import certainty

    rng = np.random.default_rng(3)
    for _ in range(200):
        o = np.zeros(K.N_STATS)
        o[K.S_CORR_PREF], o[K.S_CORR_NULL], o[K.S_CROSS] = rng.uniform(0.01, 1.0, 3)
        o[K.S_GRAD] = 1.0
        o[K.S_ON] = 0.5 * (o[K.S_CORR_PREF] + o[K.S_CORR_NULL])
        for k0 in (0.0, -0.43):
            floor = float(certainty.motion_evidence(o, k0))  # exactly at the gate: passes; a hair above: fails
            assert certainty.assess(o, 0.25, 0.01, floor, k0, 100.0, math.nan) != certainty.NOISE_ONLY or floor == 0.0
            assert certainty.assess(o, 0.25, 0.01, floor * (1 + 1e-9) + 1e-12, k0, 100.0, math.nan) == certainty.NOISE_ONLY


def test_that_a_static_noisy_scene_is_gated_as_noise_in_a_small_eye_too(shipped_config: AVDMConfig) -> None:
    frames = np.repeat(noise_texture_frames(0.0, 1, shape=(30, 60), seed=3), 70, axis=0)
    ests = _run(shipped_config.with_camera(2.0, 200.0, 30, 60), frames, 0.01)
    assert all(e.reason is Invalid.NO_MOTION for e in ests)


@pytest.mark.parametrize(
    ("frames", "truth"),
    [
        (grating_frames(Grating(38.0, 25.0, 0.6, Waveform.SINE, 1, 10.0), Eye(), 60), 25.0),
        (grating_frames(Grating(19.0, 25.0, 0.6, Waveform.SQUARE, 1, 10.0), Eye(), 60), 25.0),
        (noise_texture_frames(25.0, 60, seed=1), 25.0),
    ],
    ids=["sine", "square", "noise-texture"],
)
def test_that_slow_real_motion_still_decodes(shipped_config: AVDMConfig, frames: np.ndarray, truth: float) -> None:
    ests = _run(shipped_config, frames)
    assert all(e.valid for e in ests)
    assert float(np.median([e.omega_deg_s for e in ests])) == pytest.approx(truth, rel=0.12)
    assert min(e.confidence for e in ests) > 0.5


@pytest.mark.parametrize(
    "frames",
    [
        grating_frames(Grating(38.0, 300.0, 0.6, Waveform.SINE, 1, 10.0), Eye(), 60),
        grating_frames(Grating(19.0, 100.0, 0.3, Waveform.SQUARE, 1, 10.0), Eye(), 60),
        grating_frames(Grating(54.0, 200.0, 1.0, Waveform.SQUARE, 1, 10.0), Eye(), 60),
        noise_texture_frames(150.0, 60, seed=5),
    ],
    ids=["sine", "square-low-contrast", "square", "noise-texture"],
)
def test_that_a_moving_texture_gets_a_high_confidence(shipped_config: AVDMConfig, frames: np.ndarray) -> None:
    conf = [e.confidence for e in _run(shipped_config, frames)]
    assert float(np.median(conf)) > 0.75 and min(conf) > 0.6


def test_that_frames_of_noise_alone_are_invalid(shipped_config: AVDMConfig) -> None:
    frames = np.random.default_rng(9).random((60, 66, 60)).astype(np.float32)
    ests = _run(shipped_config, frames)
    assert all(e.reason is Invalid.NO_MOTION and e.confidence == 0.0 for e in ests)


@pytest.mark.parametrize("level", [0.2, 0.9])
def test_that_a_uniform_patch_is_invalid_with_or_without_noise(shipped_config: AVDMConfig, level: float) -> None:
    frames = np.full((60, 66, 60), level, np.float32)
    assert all(not e.valid and e.confidence == 0.0 for e in _run(shipped_config, frames))
    assert all(not e.valid and e.confidence == 0.0 for e in _run(shipped_config, frames, 0.01))


def test_that_noise_on_slow_motion_lowers_the_confidence(shipped_config: AVDMConfig) -> None:
    frames = noise_texture_frames(25.0, 60, seed=1)
    clean = np.median([e.confidence for e in _run(shipped_config, frames)])
    noisy = np.median([e.confidence if e.valid else 0.0 for e in _run(shipped_config, frames, 0.01)])
    assert clean > 0.7 and noisy < 0.5 * clean


def test_that_a_change_of_lighting_on_a_static_scene_is_not_trusted(shipped_config: AVDMConfig) -> None:
    base = noise_texture_frames(0.0, 1, seed=2)[0]
    frames = np.stack([base * (0.5 + 0.004 * i) for i in range(60)]).astype(np.float32)  # only brightening: ON alone
    assert all(e.confidence < 0.05 for e in _run(shipped_config, frames))


def test_that_halves_that_disagree_are_not_trusted(shipped_config: AVDMConfig) -> None:
    moving = grating_frames(Grating(30.0, 300.0, 0.6, Waveform.SINE, 1, 10.0), Eye(), 60)
    still = grating_frames(Grating(30.0, 0.0, 0.6, Waveform.SINE, 1, 10.0), Eye(), 60)
    reverse = grating_frames(Grating(30.0, 300.0, 0.6, Waveform.SINE, -1, 10.0), Eye(), 60)
    for other in (still, reverse):
        frames = moving.copy()
        frames[:, 33:] = other[:, 33:]
        assert all(e.confidence < 0.05 for e in _run(shipped_config, frames))
    assert min(e.confidence for e in _run(shipped_config, moving)) > 0.6


def test_that_a_jump_in_speed_lowers_the_confidence_for_a_window(shipped_config: AVDMConfig) -> None:
    slow = grating_frames(Grating(38.0, 100.0, 0.6, Waveform.SINE, 1, 10.0), Eye(), 60)
    fast = grating_frames(Grating(38.0, 400.0, 0.6, Waveform.SINE, 1, 10.0), Eye(), 60, start_frame=60)
    ests = _run(shipped_config, np.concatenate([slow, fast]))
    steady = [e.confidence for e in ests[: 60 - SETTLE]]
    after = [e.confidence for e in ests[60 - SETTLE : 60 - SETTLE + 20]]
    assert min(after) < 0.6 * min(steady)
    assert ests[-1].confidence > 0.7  # and recovers once the speed holds


def test_that_confidence_is_in_0_1_and_zero_exactly_when_invalid(shipped_config: AVDMConfig) -> None:
    rng = np.random.default_rng(4)
    stimuli = [
        grating_frames(Grating(12.0, 700.0, 0.5, Waveform.SQUARE, 1, 3.0), Eye(), 50),
        grating_frames(Grating(72.0, 50.0, 0.2, Waveform.SINE, -1, 3.0), Eye(), 50),
        noise_texture_frames(400.0, 50, seed=6),
        rng.random((50, 66, 60)).astype(np.float32),
    ]
    for frames in stimuli:
        for e in _run(shipped_config, frames, 0.005):
            assert 0.0 <= e.confidence <= 1.0
            assert (e.confidence == 0.0) if not e.valid else math.isfinite(e.confidence)


def test_that_the_same_frames_give_the_same_estimates_and_confidences(shipped_config: AVDMConfig) -> None:
    frames = (noise_texture_frames(220.0, 80, seed=8) * 255).astype(np.uint8)
    model = AVDM(shipped_config)
    first = [model.step(f, i * DT) for i, f in enumerate(frames)]
    model.reset()
    second = [model.step(f, i * DT) for i, f in enumerate(frames)]
    third = [AVDM(shipped_config).step(f, i * DT) for i, f in enumerate(frames[:1])]
    assert [(e.valid, e.reason, e.confidence) for e in first] == [(e.valid, e.reason, e.confidence) for e in second]
    assert [e.omega_deg_s for e in first[30:]] == [e.omega_deg_s for e in second[30:]]
    assert first[0].confidence == third[0].confidence == 0.0
    assert all(e.confidence > 0.0 for e in first[30:])


def test_that_the_texture_floor_is_the_gradient_energy_of_white_noise_at_the_floor() -> None:
    rng = np.random.default_rng(0)
    model = AVDM(AVDMConfig(), (66, 60))
    for i in range(5):
        model.step(np.clip(0.5 + rng.normal(0.0, TEXTURE_NOISE_FLOOR, (66, 60)), 0, 1).astype(np.float32), i * DT)
    assert model.window_aggregate()[K.S_GRAD] == pytest.approx(G_FLOOR, rel=0.05)


def test_that_the_noise_gate_narrows_with_more_detectors() -> None:
    assert evidence_floor(66, 60, 10) == pytest.approx(8.0 / math.sqrt(65 * 60 * 10))
    assert evidence_floor(66, 60, 10) < evidence_floor(30, 60, 10) < evidence_floor(8, 8, 10) <= 1.0
