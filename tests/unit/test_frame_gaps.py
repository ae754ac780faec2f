"""Frame gaps: a few missed frames are bridged, not a restart of the warm-up (issue 12)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from avdm_uav.model import AVDM, AVDMConfig, Invalid
from avdm_uav.stimuli import Eye, Grating, Waveform, grating_frames
from tests.unit.moving_textures import noise_texture_frames

MAX_GAP_FILL_FRAMES = AVDMConfig().gap_fill_max_frames

DT = 1.0 / 200.0
N = 160
SETTLE = 40  # frames after the start before the estimates are compared


def _frames(kind: str, omega: float) -> np.ndarray:
    if kind == "noise":
        return noise_texture_frames(omega, N, seed=4)
    waveform, period = (Waveform.SINE, 30.0) if kind == "sine" else (Waveform.SQUARE, 54.0)
    return grating_frames(Grating(period, omega, 0.6, waveform, 1, 10.0), Eye(), N)


def _run(config: AVDMConfig, frames: np.ndarray, dropped: set[int]) -> dict[int, tuple[bool, float, float]]:
    model = AVDM(config)
    out = {}
    for i, f in enumerate(frames):
        if i not in dropped:
            e = model.step(f, i * DT)
            out[i] = (e.valid, e.omega_deg_s, e.confidence)
    return out


def _median_valid(run: dict[int, tuple[bool, float, float]]) -> tuple[float, float]:
    late = [v for i, v in run.items() if i >= SETTLE]
    omegas = [w for ok, w, _ in late if ok]
    return len(omegas) / len(late), float(np.median(omegas)) if omegas else math.nan


@pytest.mark.parametrize("kind", ["sine", "square", "noise"])
@pytest.mark.parametrize("omega", [60.0, 450.0])
def test_that_one_frame_in_ten_dropped_keeps_the_estimate_valid_and_unchanged(
    shipped_config: AVDMConfig, kind: str, omega: float
) -> None:
    frames = _frames(kind, omega)
    full_valid, full = _median_valid(_run(shipped_config, frames, set()))
    gaps_valid, gaps = _median_valid(_run(shipped_config, frames, set(range(9, N, 10))))
    assert full_valid == 1.0
    assert gaps_valid >= 0.9
    assert gaps == pytest.approx(full, rel=0.03)


@pytest.mark.parametrize("missed", [2, MAX_GAP_FILL_FRAMES])
def test_that_a_gap_of_a_few_frames_is_bridged_at_once(shipped_config: AVDMConfig, missed: int) -> None:
    frames = _frames("sine", 300.0)
    model = AVDM(shipped_config)
    for i in range(50):
        model.step(frames[i], i * DT)
    after = [model.step(frames[i], i * DT) for i in range(50 + missed, 80)]
    assert all(e.valid for e in after)
    assert max(abs(e.omega_deg_s / 300.0 - 1.0) for e in after) < 0.05


def test_that_a_longer_gap_restarts_the_warm_up(shipped_config: AVDMConfig) -> None:
    frames = _frames("sine", 300.0)
    model = AVDM(shipped_config)
    for i in range(50):
        model.step(frames[i], i * DT)
    first = 50 + MAX_GAP_FILL_FRAMES + 1
    est = model.step(frames[first], first * DT)
    assert not est.valid and est.reason is Invalid.GAP and est.confidence == 0.0
    later = [model.step(frames[i], i * DT) for i in range(first + 1, first + 1 + shipped_config.warm_up_frames)]
    assert not any(e.valid for e in later[:-1]) and later[-1].valid


def test_that_the_same_frames_with_the_same_gaps_replay_bit_identically(shipped_config: AVDMConfig) -> None:
    frames = _frames("noise", 250.0)
    dropped = {9, 19, 20, 33, 45, 46, 47, 70, 120}
    a = _run(shipped_config, frames, dropped)
    b = _run(shipped_config, frames, dropped)
    assert a.keys() == b.keys()
    for i in a:
        (va, wa, ca), (vb, wb, cb) = a[i], b[i]
        assert va == vb
        assert (wa == wb or (math.isnan(wa) and math.isnan(wb))) and (ca == cb or (math.isnan(ca) and math.isnan(cb)))


def test_that_the_gap_limits_are_config_keys(shipped_config: AVDMConfig) -> None:
    import dataclasses

    from avdm_common.errors import ConfigError

    assert shipped_config.gap_fill_max_frames == MAX_GAP_FILL_FRAMES == 3 and shipped_config.gap_taint_frames == 2
    frames = _frames("sine", 300.0)
    for fill, bridged in ((0, False), (1, False), (2, True)):  # two missed frames
        model = AVDM(dataclasses.replace(shipped_config, gap_fill_max_frames=fill))
        for i in range(50):
            model.step(frames[i], i * DT)
        est = model.step(frames[52], 52 * DT)
        assert est.valid is bridged and (bridged or est.reason is Invalid.GAP)
    with pytest.raises(ConfigError, match="gap_fill_max_frames"):
        AVDMConfig(gap_fill_max_frames=-1)
    with pytest.raises(ConfigError, match="gap_taint_frames"):
        AVDMConfig(gap_taint_frames=11)
