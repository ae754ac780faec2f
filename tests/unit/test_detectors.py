"""Every registered detector obeys the same interface."""

from __future__ import annotations

import math

import numpy as np
import pytest

from avdm_common.errors import FrameError
from avdm_uav.detectors import Detector, available_detectors, get_detector
from avdm_uav.detectors.config import PeersConfig
from avdm_uav.model import AVDMConfig, Estimate, Invalid
from avdm_uav.paths import DEFAULT_PEERS_CONFIG
from avdm_uav.stimuli import Eye, Grating, Waveform, grating_frames

NAMES = available_detectors()


def test_that_the_registry_has_the_papers_peers() -> None:
    assert set(NAMES) >= {"avdm", "avdm-cal", "hr", "hr-balanced", "c-hr", "farneback"}


def test_that_an_unknown_name_lists_the_available_ones() -> None:
    with pytest.raises(ValueError, match="available: avdm, avdm-cal"):
        get_detector("lucas-kanade")


@pytest.fixture(params=NAMES)
def detector(request: pytest.FixtureRequest, shipped_config: AVDMConfig) -> Detector:
    return get_detector(request.param, shipped_config, PeersConfig.from_yaml(DEFAULT_PEERS_CONFIG))


def test_that_every_detector_returns_estimates_valid_after_warm_up(detector: Detector) -> None:
    assert isinstance(detector, Detector)
    frames = grating_frames(Grating(30.0, 250.0, 0.7, Waveform.CHECKERBOARD, 1, 5.0), Eye(), 80)
    ests = [detector.step(f, i / 200.0) for i, f in enumerate(frames)]
    assert all(isinstance(e, Estimate) for e in ests)
    assert not ests[0].valid and ests[0].reason is Invalid.WARMING_UP
    assert ests[-1].valid and math.isfinite(ests[-1].omega_deg_s) and ests[-1].omega_deg_s > 0
    for e in ests:
        assert e.valid == (e.reason is None)
        assert e.valid or math.isnan(e.omega_deg_s)
    assert [e.frame_index for e in ests] == list(range(80))


def test_that_every_detector_resets(detector: Detector) -> None:
    frames = grating_frames(Grating(30.0, 250.0, 0.7, Waveform.CHECKERBOARD), Eye(), 60)
    a = [detector.step(f).omega_deg_s for f in frames]
    detector.reset()
    b = [detector.step(f).omega_deg_s for f in frames]
    assert np.array_equal(np.array(a), np.array(b), equal_nan=True)


def test_that_every_detector_rejects_a_wrong_shape(detector: Detector) -> None:
    with pytest.raises(FrameError):
        detector.step(np.zeros((10, 10), np.uint8))


def test_that_every_detector_flags_nan_pixels_and_black_frames(detector: Detector) -> None:
    frames = grating_frames(Grating(30.0, 250.0, 0.7, Waveform.CHECKERBOARD), Eye(), 60)
    for f in frames:
        detector.step(f)
    bad = frames[0].copy()
    bad[3, 3] = np.nan
    assert detector.step(bad).reason is Invalid.NON_FINITE
    for _ in range(40):
        est = detector.step(np.zeros((66, 60), np.uint8))
    assert est.reason is Invalid.BLACK_FRAME


def test_that_every_detector_ignores_a_timestamp_going_backwards(detector: Detector) -> None:
    frames = grating_frames(Grating(30.0, 250.0, 0.7, Waveform.CHECKERBOARD), Eye(), 10)
    detector.step(frames[0], 1.0)
    assert detector.step(frames[1], 0.5).reason is Invalid.TIMESTAMP_BACKWARDS


def test_that_peers_delays_become_whole_frames_at_another_rate() -> None:
    p = PeersConfig()
    assert p.for_frame_rate(200.0) is p  # already whole frames (1 and 3 at 200 Hz)
    q = p.for_frame_rate(60.0)
    assert q.hr_balanced.tau_s == pytest.approx(1 / 60)
    assert q.c_hr.tau_fast_s == pytest.approx(1 / 60) and q.c_hr.tau_slow_s == pytest.approx(2 / 60)  # slow > fast
    r = p.for_frame_rate(1000.0)
    assert r.hr_balanced.tau_s == pytest.approx(0.005) and r.c_hr.tau_slow_s == pytest.approx(0.015)
    assert q.hr_balanced.alpha == p.hr_balanced.alpha and q.c_hr.decoder == p.c_hr.decoder


PEERS = ("hr", "hr-balanced", "c-hr", "farneback")


def test_that_every_peer_is_built_for_a_60_hz_eye_with_the_shipped_peers() -> None:
    # The shipped 5 ms delays are shorter than one 60 Hz frame: get_detector rounds them up
    # (this raised ConfigError: "c_hr.tau_fast_s: 0.005 s is shorter than one frame at 60 Hz").
    config = AVDMConfig(frame_rate_hz=60.0, tau_s=1 / 60)
    eye = Eye(frame_rate_hz=60.0)
    frames = grating_frames(Grating(30.0, 60.0, 0.7, Waveform.SINE), eye, 40)
    for name in PEERS:
        det = get_detector(name, config)
        assert det.step(frames[0]).reason is Invalid.WARMING_UP
        ests = [det.step(f) for f in frames[1:]]
        assert ests[-1].valid and ests[-1].omega_deg_s > 0, name
    assert get_detector("hr-balanced", config)._d == 1
    chr_ = get_detector("c-hr", config)
    assert (chr_._fast, chr_._slow) == (1, 2)


def test_that_at_200_hz_get_detector_builds_the_shipped_peers_unchanged(shipped_config: AVDMConfig) -> None:
    from avdm_uav.detectors.correlators import CHR, HRBalanced

    peers = PeersConfig.from_yaml(DEFAULT_PEERS_CONFIG)
    assert shipped_config.frame_rate_hz == 200.0
    assert peers.for_frame_rate(200.0) is peers  # the delays are already whole frames
    hrb, chr_ = get_detector("hr-balanced", shipped_config, peers), get_detector("c-hr", shipped_config, peers)
    direct_hrb, direct_chr = HRBalanced(shipped_config, peers.hr_balanced), CHR(shipped_config, peers.c_hr)
    assert hrb._d == direct_hrb._d == 1 and hrb.warm_up_frames == direct_hrb.warm_up_frames
    assert (chr_._fast, chr_._slow) == (direct_chr._fast, direct_chr._slow) == (1, 3)
    assert chr_.warm_up_frames == direct_chr.warm_up_frames
    frames = grating_frames(Grating(30.0, 250.0, 0.7, Waveform.SINE), Eye(), 40)
    for det, direct in ((hrb, direct_hrb), (chr_, direct_chr)):
        assert [repr(det.step(f)) for f in frames] == [repr(direct.step(f)) for f in frames]  # NaN-safe


def test_that_without_peers_the_shipped_fits_are_used() -> None:
    det = get_detector("hr-balanced")
    assert det.decoder == PeersConfig.from_yaml(DEFAULT_PEERS_CONFIG).hr_balanced.decoder != PeersConfig().hr_balanced.decoder


@pytest.mark.parametrize("dtype", [np.uint8, np.float32])
def test_that_no_detector_writes_into_the_callers_frame(detector: Detector, dtype: type) -> None:
    frames = grating_frames(Grating(30.0, 250.0, 0.7, Waveform.SINE), Eye(), 5)
    frames = (frames * 255).astype(np.uint8) if dtype is np.uint8 else frames.astype(np.float32)
    kept = frames.copy()
    for f in frames:
        detector.step(f)
    assert np.array_equal(frames, kept)


def test_that_every_detector_gives_a_confidence_in_0_1_and_0_when_invalid(detector: Detector) -> None:
    frames = grating_frames(Grating(30.0, 250.0, 0.7, Waveform.CHECKERBOARD, 1, 5.0), Eye(), 60)
    ests = [detector.step(f, i / 200.0) for i, f in enumerate(frames)]
    for e in ests:
        assert 0.0 <= e.confidence <= 1.0  # never NaN: every detector measures it
        assert e.valid or e.confidence == 0.0
    assert ests[-1].confidence > 0.7  # a checkerboard moving steadily


@pytest.mark.parametrize("name", ["hr", "hr-balanced", "c-hr", "farneback"])
def test_that_the_peers_distrust_frames_of_noise_alone(name: str, shipped_config: AVDMConfig) -> None:
    det = get_detector(name, shipped_config, PeersConfig.from_yaml(DEFAULT_PEERS_CONFIG))
    frames = np.random.default_rng(2).random((60, 66, 60)).astype(np.float32)
    conf = [det.step(f, i / 200.0).confidence for i, f in enumerate(frames)][20:]
    assert float(np.median(conf)) < 0.1


def test_that_farneback_says_it_cannot_see_a_1d_grating_move(shipped_config: AVDMConfig) -> None:
    det = get_detector("farneback", shipped_config, PeersConfig.from_yaml(DEFAULT_PEERS_CONFIG))
    frames = grating_frames(Grating(38.0, 300.0, 0.6, Waveform.SINE, 1, 5.0), Eye(), 30)
    ests = [det.step(f, i / 200.0) for i, f in enumerate(frames)][5:]
    assert all(abs(e.omega_deg_s) < 10.0 for e in ests)  # the aperture problem: no flow
    assert all(e.confidence < 0.05 for e in ests)
