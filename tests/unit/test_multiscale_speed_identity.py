"""Speed work must not change a single bit: ``avdm-ms``, ``avdm`` and ``avdm-cal`` give the
estimates recorded in ``data/estimates_identity.npz`` on seeded streams.

The fixture was recorded from the model code before the multiscale decoder's speed-up
(``avdm_uav/model`` as of commit 42249a5) by running this module as a script
(``python -m tests.unit.test_multiscale_speed_identity``), which rewrites it; do that only for
a change that is *meant* to change estimates, and say so. Re-recorded once since: the noise
gate of the multiscale decoder's blurred scales (``multiscale.noise_coherence``) changed
``avdm-ms``'s confidences, and nothing else (every omega, validity and reason the same).
Re-recorded for ``avdm-ms`` and ``avdm-ms-unfitted`` only (``python -m
tests.unit.test_multiscale_speed_identity avdm-ms avdm-ms-unfitted``, which checks that the
others are unchanged bit for bit): the blend's reference speed weighs each coarser scale by its
confidence (``multiscale._reference``), which changed blended omegas and confidences.

The streams: sine and square gratings (``avdm_uav.stimuli``, float and uint8), a 1/f-noise
texture, the bench's drifting texture at 320 x 240 (no timestamps), the companion's 30-row
eye, and a 66 x 61 uint16 eye whose NaN lies outside the coarser scales' blocks (only the
finest scale sees it) and which is reset mid-stream. Timestamps drop one frame, drop three
(bridged), drop six (a restart), repeat one (ignored) and give one that is not finite; each
stream has one NaN frame. Every detector runs with the shipped config (``configs/avdm.yaml``,
fitted multiscale tables) and ``avdm-ms`` also unfitted (each scale decoded by q alone).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from avdm_uav.commands.bench import texture_frames as bench_texture_frames
from avdm_uav.detectors import get_detector
from avdm_uav.model import AVDMConfig
from avdm_uav.paths import DEFAULT_AVDM_CONFIG
from avdm_uav.stimuli import Eye, Grating, Texture, TextureKind, Waveform, grating_frames, texture_frames

FIXTURE = Path(__file__).parent / "data" / "estimates_identity.npz"
RATE_HZ = 200.0
N_FRAMES = 160
DETECTORS = ("avdm", "avdm-cal", "avdm-ms", "avdm-ms-unfitted")
FIELDS = ("omega_deg_s", "confidence", "contrast", "period_deg", "response")


def _u8(frames: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(frames * 255.0), 0, 255).astype(np.uint8)


def _streams() -> dict[str, np.ndarray]:
    eye = Eye(66, 60)
    small = Eye(30, 60)
    return {
        "sine-38deg-200dps-f32": grating_frames(Grating(38.0, 200.0, 0.8, Waveform.SINE, phase_deg=17.0), eye, N_FRAMES),
        "square-19deg-600dps-u8": _u8(grating_frames(Grating(19.0, 600.0, 0.6, Waveform.SQUARE, phase_deg=5.0), eye, N_FRAMES)),
        "sine-72deg-90dps-reverse-u8": _u8(grating_frames(Grating(72.0, 90.0, 1.0, Waveform.SINE, -1), eye, N_FRAMES)),
        "pink-300dps-f32": texture_frames(Texture(TextureKind.PINK, 300.0, seed=3), eye, N_FRAMES),
        "pink-150dps-30rows-u8": _u8(texture_frames(Texture(TextureKind.PINK, 150.0, seed=5), small, N_FRAMES)),
        "bench-texture-320x240-u8": bench_texture_frames((240, 320), 60, seed=2, speed_px=1.3),
        # 61 columns and 66 rows leave the last column and rows out of the coarser scales'
        # blocks: its NaN frame has the NaN there (only the finest scale sees it), and the
        # detector is reset at frame 120.
        "edge-pink-250dps-66x61-u16": np.rint(
            texture_frames(Texture(TextureKind.PINK, 250.0, seed=9), Eye(66, 61), N_FRAMES) * 65535.0
        ).astype(np.uint16),
    }


def _timestamps(n: int) -> list[float | None]:
    """Frame i at i / rate, with frame 30 dropped, 54-56 dropped (a bridged gap), 77-82
    dropped (a restart), frame 88 repeating 87's time and frame 95's time not finite."""
    t: list[float | None] = []
    k = 0
    for i in range(n):
        if i == 30:
            k += 1
        elif i == 54:
            k += 3
        elif i == 77:
            k += 6
        t.append(k / RATE_HZ)
        k += 1
    if n > 95:
        t[88] = t[87]
        t[95] = math.nan
    return t


def _detector(name: str, config: AVDMConfig, shape: tuple[int, int]):  # type: ignore[no-untyped-def]
    if name == "avdm-ms-unfitted":
        config = dataclasses.replace(config, decoder=dataclasses.replace(config.decoder, multiscale=None))
        name = "avdm-ms"
    return get_detector(name, config, None, shape)


def _record(name: str, stream: str, frames: np.ndarray, config: AVDMConfig) -> dict[str, np.ndarray]:
    """Every estimate of one detector over one stream, as arrays (reasons as strings)."""
    det = _detector(name, config, frames.shape[1:])
    timed = not stream.startswith("bench")  # the bench stream runs without timestamps
    times = _timestamps(len(frames)) if timed else [None] * len(frames)
    nan_at = 45 if stream.startswith("edge") else len(frames) // 2 + 3
    estimates = []
    for i, (frame, t_s) in enumerate(zip(frames, times, strict=True)):
        if i == nan_at:
            frame = frame.astype(np.float32) / {np.dtype(np.uint8): 255.0, np.dtype(np.uint16): 65535.0}.get(frame.dtype, 1.0)
            frame[(-1, -1) if stream.startswith("edge") else (frame.shape[0] // 3, 7)] = np.nan
        if i == 120 and stream.startswith("edge"):
            det.reset()
        estimates.append(det.step(frame, t_s))
    out = {f: np.array([getattr(e, f) for e in estimates], np.float64) for f in FIELDS}
    out["valid"] = np.array([e.valid for e in estimates])
    out["reason"] = np.array(["" if e.reason is None else str(e.reason) for e in estimates])
    out["frame_index"] = np.array([e.frame_index for e in estimates], np.int64)
    out["t_s"] = np.array([math.inf if e.t_s is None else e.t_s for e in estimates], np.float64)
    return out


def record_all() -> dict[str, np.ndarray]:
    config = AVDMConfig.from_yaml(DEFAULT_AVDM_CONFIG)
    flat: dict[str, np.ndarray] = {}
    for stream, frames in _streams().items():
        for name in DETECTORS:
            for key, values in _record(name, stream, frames, config).items():
                flat[f"{name}|{stream}|{key}"] = values
    return flat


@pytest.fixture(scope="module")
def recorded() -> dict[str, np.ndarray]:
    return record_all()


def test_that_the_fixture_covers_valid_and_invalid_estimates_of_every_kind() -> None:
    with np.load(FIXTURE) as saved:
        reasons = {r for k in saved.files if k.endswith("|reason") for r in saved[k]}
        valid = sum(int(saved[k].sum()) for k in saved.files if k.endswith("|valid"))
    assert {"", "warming-up", "non-finite-pixels", "frame-gap", "timestamp-not-increasing", "timestamp-not-finite"} <= reasons
    assert valid > 1000


@pytest.mark.parametrize("name", DETECTORS)
def test_that_the_estimates_are_bit_identical_to_the_recorded_ones(recorded: dict[str, np.ndarray], name: str) -> None:
    with np.load(FIXTURE) as saved:
        keys = [k for k in saved.files if k.startswith(f"{name}|")]
        assert keys and {k for k in recorded if k.startswith(f"{name}|")} == set(keys)
        for key in keys:
            want, got = saved[key], recorded[key]
            assert want.dtype == got.dtype and want.shape == got.shape, key
            if want.dtype == np.float64:  # the same bits (NaN as NaN, and -0.0 is not 0.0)
                same = (want.view(np.uint64) == got.view(np.uint64)) | (np.isnan(want) & np.isnan(got))
                assert same.all(), f"{key}: first difference at frame {int(np.argmin(same))}"
            else:
                assert np.array_equal(want, got), key


def rerecord(names: Sequence[str]) -> dict[str, np.ndarray]:
    """The fixture with only ``names``' entries recorded again; every other detector's must
    still match the saved ones bit for bit (ValueError naming the first that does not)."""
    unknown = [n for n in names if n not in DETECTORS]
    if unknown:
        raise ValueError(f"unknown detector {unknown[0]!r}; the fixture's: {', '.join(DETECTORS)}")
    fresh = record_all()
    with np.load(FIXTURE) as saved:
        kept = {k: saved[k] for k in saved.files}
    for key, want in kept.items():
        if key.split("|")[0] in names:
            continue
        got = fresh[key]
        same = (
            want.dtype == got.dtype
            and want.shape == got.shape
            and (
                bool(((want.view(np.uint64) == got.view(np.uint64)) | (np.isnan(want) & np.isnan(got))).all())
                if want.dtype == np.float64
                else np.array_equal(want, got)
            )
        )
        if not same:
            raise ValueError(f"{key} changed, and its detector is not among those re-recorded")
    return {**kept, **{k: v for k, v in fresh.items() if k.split("|")[0] in names}}


if __name__ == "__main__":  # re-record the fixture (only for a change meant to change estimates)
    # with detector names, only theirs (the others must be unchanged); without, every entry
    import sys

    FIXTURE.parent.mkdir(parents=True, exist_ok=True)
    flat = rerecord(sys.argv[1:]) if sys.argv[1:] else record_all()
    np.savez_compressed(FIXTURE, **flat)  # type: ignore[arg-type]  # numpy stubs: the names could be allow_pickle
    print(f"wrote {FIXTURE}" + (f" ({', '.join(sys.argv[1:])} re-recorded)" if sys.argv[1:] else ""))
