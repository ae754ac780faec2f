"""Drifting grating and checkerboard stimuli for any eye (frame size, pixel pitch).

Intensity follows the paper's eq 7: ``I = (1 + C s) / (1 + C)`` where ``s`` in [-1, 1] is the
waveform, so the pattern's Michelson contrast is exactly ``C`` and its brightest value is 1.
Stripes lie across the motion axis: intensity varies down the rows, and ``direction=+1``
moves the pattern toward increasing row index (the model's preferred direction).

Each ommatidium (pixel) sees the pattern through a Gaussian acceptance function of
full width at half maximum ``acceptance_deg`` (insect eyes: about the pixel pitch; 0 gives
point sampling, the literal eq 7). The blur is applied analytically, per Fourier component,
so a square wave is exact and nothing aliases in space beyond what the sampling implies.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from avdm_common.errors import ConfigError

FWHM_PER_SIGMA = 2.0 * math.sqrt(2.0 * math.log(2.0))  # 2.3548...


class Waveform(enum.StrEnum):
    SINE = "sine"
    SQUARE = "square"
    CHECKERBOARD = "checkerboard"  # squares of half the period, drifting along the rows


@dataclass(frozen=True)
class Grating:
    """A drifting grating: period and angular velocity in degrees, Michelson contrast."""

    period_deg: float
    omega_deg_s: float
    contrast: float = 1.0
    waveform: Waveform = Waveform.SINE
    direction: int = 1  # +1: toward increasing row index; -1: the other way
    phase_deg: float = 0.0  # spatial phase at t = 0, row 0

    def __post_init__(self) -> None:
        if not self.period_deg > 0:
            raise ConfigError(f"period_deg: must be > 0, got {self.period_deg}")
        if not self.omega_deg_s >= 0:
            raise ConfigError(f"omega_deg_s: must be >= 0 (use direction), got {self.omega_deg_s}")
        if not 0 < self.contrast <= 1:
            raise ConfigError(f"contrast: must be in (0, 1], got {self.contrast}")
        if self.direction not in (1, -1):
            raise ConfigError(f"direction: must be +1 or -1, got {self.direction}")


@dataclass(frozen=True)
class Eye:
    """A rectangular equiangular eye: rows along the motion axis, constant pitch."""

    rows: int = 66
    cols: int = 60
    pixel_pitch_deg: float = 2.0
    frame_rate_hz: float = 200.0
    acceptance_deg: float = 2.0  # FWHM of the Gaussian acceptance function; 0: point sampling

    def __post_init__(self) -> None:
        if self.rows < 2 or self.cols < 1:
            raise ConfigError(f"rows, cols: need at least 2 x 1 pixels, got {self.rows} x {self.cols}")
        if not self.pixel_pitch_deg > 0:
            raise ConfigError(f"pixel_pitch_deg: must be > 0, got {self.pixel_pitch_deg}")
        if not self.frame_rate_hz > 0:
            raise ConfigError(f"frame_rate_hz: must be > 0, got {self.frame_rate_hz}")
        if not self.acceptance_deg >= 0:
            raise ConfigError(f"acceptance_deg: must be >= 0, got {self.acceptance_deg}")

    @property
    def shape(self) -> tuple[int, int]:
        return (self.rows, self.cols)


def _blurred_wave(theta: NDArray[np.float64], waveform: Waveform, sigma_over_period: float) -> NDArray[np.float64]:
    """The waveform at phase ``theta`` (rad) seen through a Gaussian of sigma (in periods)."""
    if waveform is Waveform.SINE:
        return np.sin(theta) * math.exp(-2.0 * math.pi**2 * sigma_over_period**2)
    if sigma_over_period < 1e-4:
        return np.where(np.sin(theta) >= 0.0, 1.0, -1.0)
    # sign(sin x) = 4/pi * sum_{k odd} sin(k x) / k; a Gaussian scales harmonic k by g_k.
    out = np.zeros_like(theta)
    k = 1
    while True:
        g = math.exp(-2.0 * math.pi**2 * (sigma_over_period * k) ** 2)
        if g / k < 1e-9 or k > 20001:
            break
        out += (4.0 / math.pi) * g / k * np.sin(k * theta)
        k += 2
    return out


def grating_profiles(grating: Grating, eye: Eye, n_frames: int, start_frame: int = 0) -> NDArray[np.float64]:
    """Intensity along the motion axis: shape (n_frames, rows), values in [0, 1]."""
    t_s = (start_frame + np.arange(n_frames, dtype=np.float64)) / eye.frame_rate_hz
    x_deg = np.arange(eye.rows, dtype=np.float64) * eye.pixel_pitch_deg
    shift = grating.direction * grating.omega_deg_s * t_s
    theta = 2.0 * math.pi * (x_deg[None, :] - shift[:, None]) / grating.period_deg
    theta += math.radians(grating.phase_deg)
    sigma = eye.acceptance_deg / FWHM_PER_SIGMA
    s = _blurred_wave(theta, grating.waveform, sigma / grating.period_deg)
    c = grating.contrast
    return np.clip((1.0 + c * s) / (1.0 + c), 0.0, 1.0)


def grating_frames(
    grating: Grating, eye: Eye, n_frames: int, start_frame: int = 0, dtype: type = np.float32
) -> NDArray[np.floating]:
    """Frames of a drifting grating: shape (n_frames, rows, cols), values in [0, 1]."""
    if grating.waveform is Waveform.CHECKERBOARD:
        return checkerboard_frames(
            grating.period_deg / 2.0, grating.omega_deg_s, eye, n_frames, grating.contrast,
            grating.direction, start_frame, dtype, grating.phase_deg,
        )  # fmt: skip
    prof: np.ndarray = grating_profiles(grating, eye, n_frames, start_frame).astype(dtype)
    return np.ascontiguousarray(np.broadcast_to(prof[:, :, None], (n_frames, eye.rows, eye.cols)))


def checkerboard_frames(
    square_deg: float,
    omega_deg_s: float,
    eye: Eye,
    n_frames: int,
    contrast: float = 1.0,
    direction: int = 1,
    start_frame: int = 0,
    dtype: type = np.float32,
    phase_deg: float = 0.0,
) -> NDArray[np.floating]:
    """A drifting checkerboard of squares ``square_deg`` wide (period = 2 squares)."""
    if not square_deg > 0:
        raise ConfigError(f"square_deg: must be > 0, got {square_deg}")
    if not 0 < contrast <= 1:
        raise ConfigError(f"contrast: must be in (0, 1], got {contrast}")
    period = 2.0 * square_deg
    sigma = eye.acceptance_deg / FWHM_PER_SIGMA / period
    t_s = (start_frame + np.arange(n_frames, dtype=np.float64)) / eye.frame_rate_hz
    y_deg = np.arange(eye.rows, dtype=np.float64) * eye.pixel_pitch_deg
    x_deg = np.arange(eye.cols, dtype=np.float64) * eye.pixel_pitch_deg
    theta_r = 2.0 * math.pi * (y_deg[None, :] - direction * omega_deg_s * t_s[:, None]) / period
    theta_r += math.radians(phase_deg)
    along = _blurred_wave(theta_r, Waveform.SQUARE, sigma)  # (n, rows)
    across = _blurred_wave(2.0 * math.pi * x_deg / period, Waveform.SQUARE, sigma)  # (cols,)
    s = along[:, :, None] * across[None, None, :]
    return np.clip((1.0 + contrast * s) / (1.0 + contrast), 0.0, 1.0).astype(dtype)
