"""The multiscale decoder's compiled steady path (``avdm_uav/model/steady.py``) gives the same
bits as the Python path it replaces (``AVDM.advance`` per scale, ``Decoder.decode``,
``_QDecoder.by_q``, ``MultiscaleAVDM._blend``), frame by frame, on streams that exercise every
branch: moving textures and gratings both ways, a static noisy scene (the noise gate), slow
motion with noise (the noise taken out of the statistics), a
uniform frame, a frame whose NaN only the finest scale sees, gaps, a reset, fitted and unfitted;
and the blend's choice alone (``steady.choose`` against ``MultiscaleAVDM._choose``) on drawn
rows that reach every branch of it (confidences of 0, 1, NaN and out of range, scales invalid
or disallowed by their period)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from avdm_uav.model import AVDMConfig
from avdm_uav.model.config import SaturationTable
from avdm_uav.model.multiscale import MultiscaleAVDM
from avdm_uav.model.steady import CODE_VALID, N_RESULTS, R_CODE, R_CONF, R_OMEGA, R_PERIOD, SteadyScales, choose
from avdm_uav.paths import DEFAULT_AVDM_CONFIG
from avdm_uav.stimuli import Eye, Grating, Texture, TextureKind, Waveform, grating_frames, texture_frames

N = 90
FIELDS = ("omega_deg_s", "valid", "reason", "contrast", "period_deg", "response", "t_s", "frame_index", "confidence")


def _u8(frames: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(frames * 255.0), 0, 255).astype(np.uint8)


def _streams() -> dict[str, np.ndarray]:
    eye = Eye(66, 61)  # the last column lies outside the coarser scales' blocks
    rng = np.random.default_rng(4)
    static = np.clip(0.5 + 0.2 * rng.standard_normal((1, 66, 61)), 0, 1) + 0.01 * rng.standard_normal((N, 66, 61))
    frames = {
        "pink-u8": _u8(texture_frames(Texture(TextureKind.PINK, 250.0, seed=2), eye, N)),
        "square-reverse-f32": grating_frames(Grating(19.0, 500.0, 0.7, Waveform.SQUARE, -1), eye, N).astype(np.float32),
        "sine-slow-f64": grating_frames(Grating(45.0, 40.0, 0.5, Waveform.SINE), eye, N),
        "static-noise-f32": np.clip(static, 0.0, 1.0).astype(np.float32),
        # slow, with 2 % noise: the noise taken out of the statistics (multiscale.NoiseMeter, _ScaleDecoder)
        "pink-slow-noisy-u8": _u8(
            texture_frames(Texture(TextureKind.PINK, 50.0, seed=3), eye, N) + 0.02 * rng.standard_normal((N, 66, 61))
        ),
    }
    uniform = frames["pink-u8"].copy()
    uniform[60:70] = 128  # ten uniform frames: low contrast at every scale
    frames["pink-uniform-u8"] = uniform
    return frames


def _times(n: int) -> list[float | None]:
    t = [i / 200.0 for i in range(n)]
    t[40:] = [x + 2 / 200.0 for x in t[40:]]  # two frames missed: bridged
    t[75:] = [x + 9 / 200.0 for x in t[75:]]  # nine: a restart
    out: list[float | None] = list(t)
    out[50] = math.nan  # ignored
    return out


def _run(det: MultiscaleAVDM, frames: np.ndarray) -> dict[str, list[object]]:
    got: dict[str, list[object]] = {f: [] for f in FIELDS}
    for i, (frame, t_s) in enumerate(zip(frames, _times(len(frames)), strict=True)):
        if i == 33:  # NaN in the last column: only the finest scale sees it
            frame = frame.astype(np.float32) / (255.0 if frame.dtype == np.uint8 else 1.0)
            frame[10, -1] = np.nan
        if i == 84:
            det.reset()
        e = det.step(frame, t_s)
        for f in FIELDS:
            v = getattr(e, f)
            got[f].append(np.float64(v).view(np.uint64) if isinstance(v, float) else v)  # bits, NaN included
    return got


def with_saturation(config: AVDMConfig, seed: int = 5) -> AVDMConfig:
    """``config`` with a drawn correction for natural textures at every scale (|log ratio| up to 0.4)."""
    ms = config.decoder.multiscale
    assert ms is not None and ms.tables
    rng = np.random.default_rng(seed)
    s_nodes, k_nodes, q_nodes = (0.0, 0.3, 0.6, 1.0), (-0.5, 0.0, 0.5, 1.0), (10.0, 100.0, 1000.0)
    sat = tuple(
        SaturationTable(s_nodes, k_nodes, q_nodes, tuple(rng.uniform(-0.4, 0.4, len(s_nodes) * len(k_nodes) * len(q_nodes))))
        for _ in ms.tables
    )
    return dataclasses.replace(
        config, decoder=dataclasses.replace(config.decoder, multiscale=dataclasses.replace(ms, saturation=sat))
    )


@pytest.mark.parametrize("kind", ["fitted", "unfitted", "saturation"])
def test_that_the_steady_path_gives_the_same_bits_as_the_python_path(kind: str, monkeypatch: pytest.MonkeyPatch) -> None:
    config = AVDMConfig.from_yaml(DEFAULT_AVDM_CONFIG)
    if kind == "unfitted":
        config = dataclasses.replace(config, decoder=dataclasses.replace(config.decoder, multiscale=None))
    if kind == "saturation":
        plain = MultiscaleAVDM(config, (66, 61))
        config = with_saturation(config)
        corrected = MultiscaleAVDM(config, (66, 61))
        frames = _streams()["pink-u8"]
        a = [plain.step(f, i / 200.0).omega_deg_s for i, f in enumerate(frames)]
        b = [corrected.step(f, i / 200.0).omega_deg_s for i, f in enumerate(frames)]
        changed = [x != y for x, y in zip(a, b, strict=True) if math.isfinite(x)]
        assert changed and all(changed)  # the correction is in effect on every valid frame
    runs = 0
    run = SteadyScales.run

    def counted(self: SteadyScales, frame: np.ndarray, scale: float, noise_slot: int = -1, integers: bool = False) -> np.ndarray:
        nonlocal runs
        runs += 1
        return run(self, frame, scale, noise_slot, integers)

    for name, frames in _streams().items():
        shape = frames.shape[1:]
        monkeypatch.setattr(SteadyScales, "run", counted)
        fast = _run(MultiscaleAVDM(config, shape), frames)
        monkeypatch.setattr(SteadyScales, "ready", lambda self, timing: False)
        slow = _run(MultiscaleAVDM(config, shape), frames)
        monkeypatch.undo()
        for f in FIELDS:
            assert fast[f] == slow[f], (
                f"{name}: {f} differs first at frame {next(i for i, (a, b) in enumerate(zip(fast[f], slow[f], strict=True)) if a != b)}"
            )
        reasons = {r for r in fast["reason"] if r is not None}
        assert any(fast["valid"]) or name.startswith("static"), name
        assert name != "static-noise-f32" or "no-motion-above-noise" in reasons
        assert name != "pink-uniform-u8" or "low-contrast" in reasons
    assert runs > 150  # the steady path did run (about 35 frames a stream)
    noisy = MultiscaleAVDM(config, (66, 61))
    for frame in _streams()["pink-slow-noisy-u8"][:40]:
        noisy.step(frame)
    assert noisy._noise.variance > 2e-4  # the noise correction was exercised (about 2 % noise)


def test_that_float_frames_out_of_range_with_a_nan_raise_on_the_steady_path_too() -> None:
    config = AVDMConfig.from_yaml(DEFAULT_AVDM_CONFIG)
    frames = texture_frames(Texture(TextureKind.PINK, 250.0, seed=2), Eye(66, 61), 40).astype(np.float32)
    det = MultiscaleAVDM(config, (66, 61))
    for frame in frames[:35]:
        det.step(frame)
    bad = frames[35].copy()
    bad[10, -1] = np.nan  # the finest scale sees the NaN ...
    bad[20:28, 4:12] = 1.5  # ... the coarser ones intensities above 1
    with pytest.raises(ValueError, match=r"float frames must hold intensities in \[0, 1\]"):
        det.step(bad)


def test_that_the_compiled_choice_gives_the_same_bits_as_the_python_blend_for_any_rows() -> None:
    det = MultiscaleAVDM(AVDMConfig.from_yaml(DEFAULT_AVDM_CONFIG), (66, 60))
    assert det.factors == (1, 2, 4)
    levels, min_period_deg, shift_unit = det._steady._choice
    rng = np.random.default_rng(12)
    confs_drawn = [0.0, 1.0, math.nan, -0.2, 1.3, 1e-9]
    blended = 0
    for _ in range(3000):
        n = 3
        omegas = (rng.choice([-1.0, 1.0], n) * 10.0 ** rng.uniform(0.5, 3.3, n)).tolist()
        periods = [float(p) if rng.random() > 0.1 else math.nan for p in 10.0 ** rng.uniform(0.7, 2.2, n)]
        confs = [float(c) if rng.random() > 0.3 else float(rng.choice(confs_drawn)) for c in rng.random(n)]
        valid = [i for i in range(n) if rng.random() > 0.2]
        rows = np.zeros((n, N_RESULTS))
        rows[:, R_CODE] = [CODE_VALID if i in valid else 3.0 for i in range(n)]
        rows[:, R_OMEGA] = [omegas[i] if i in valid else math.nan for i in range(n)]
        rows[:, R_PERIOD] = periods
        rows[:, R_CONF] = [confs[i] if i in valid else 0.0 for i in range(n)]
        out = np.zeros(3)
        choose(rows, levels, min_period_deg, shift_unit, out)
        assert out[0] == len(valid)
        if not valid:
            continue
        omega, confidence = det._choose(omegas, periods, confs, valid)
        got = np.array([out[1], out[2]]).view(np.uint64).tolist()
        want = np.array([omega, confidence]).view(np.uint64).tolist()
        nan_same = [math.isnan(a) and math.isnan(b) for a, b in ((out[1], omega), (out[2], confidence))]
        assert all(g == w or same for g, w, same in zip(got, want, nan_same, strict=True)), (omegas, periods, confs, valid)
        blended += len(det._allowed(periods, valid)) > 1
    assert blended > 500  # the reference from more than one scale was exercised
