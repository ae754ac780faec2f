"""Seeded textures for the model's tests: a 2-D noise texture translated down the rows.

The translation is exact at any sub-pixel shift (a Fourier phase ramp on a periodic
texture), so frame-to-frame the image moves by precisely ``omega / (pitch * rate)`` rows.
"""

from __future__ import annotations

import numpy as np

_BINOMIAL = np.array([1.0, 4.0, 6.0, 4.0, 1.0]) / 16.0


def _smooth(base: np.ndarray, passes: int) -> np.ndarray:
    """Circular binomial smoothing along both axes (keeps the texture periodic)."""
    for _ in range(passes):
        for axis in (0, 1):
            base = sum(w * np.roll(base, k - 2, axis=axis) for k, w in enumerate(_BINOMIAL))
    return base


def noise_texture_frames(
    omega_deg_s: float,
    n_frames: int,
    shape: tuple[int, int] = (66, 60),
    seed: int = 0,
    smooth_passes: int = 2,
    pixel_pitch_deg: float = 2.0,
    frame_rate_hz: float = 200.0,
) -> np.ndarray:
    """(n_frames, rows, cols) float32 in [0, 1]: blurred uniform noise moving toward increasing row index."""
    rng = np.random.default_rng(seed)
    rows, cols = shape
    tall = 4 * rows  # the texture's period along the motion axis
    base = _smooth(rng.random((tall, cols)), smooth_passes)
    base = (base - base.min()) / (base.max() - base.min())
    spectrum = np.fft.rfft(base, axis=0)
    freq = np.fft.rfftfreq(tall)
    speed_px = omega_deg_s / (pixel_pitch_deg * frame_rate_hz)
    frames = np.empty((n_frames, rows, cols), np.float32)
    for i in range(n_frames):
        ramp = np.exp(-2j * np.pi * freq * speed_px * i)[:, None]
        frames[i] = np.clip(np.fft.irfft(spectrum * ramp, n=tall, axis=0)[:rows], 0.0, 1.0)
    return frames
