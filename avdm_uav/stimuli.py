"""Drifting grating, checkerboard and natural-texture stimuli for any eye (size, pitch, imaging).

Intensity follows the paper's eq 7: ``I = (1 + C s) / (1 + C)`` where ``s`` in [-1, 1] is the
waveform, so the pattern's Michelson contrast is exactly ``C`` and its brightest value is 1.
Stripes lie across the motion axis: intensity varies down the rows, and ``direction=+1``
moves the pattern toward increasing row index (the model's preferred direction).

How each ommatidium (pixel) sees the scene is the eye's ``imaging`` model:

- ``gaussian`` (the default): a Gaussian acceptance function of full width at half maximum
  ``acceptance_deg`` (insect eyes: about the pixel pitch; 0 gives point sampling);
- ``point``: the scene sampled at the pixel's optical axis (the literal eq 7);
- ``box``: a camera pixel of 100 % fill factor, the scene integrated over a square of one
  pitch (``acceptance_deg`` is ignored).

For gratings the imaging is applied analytically (a Gaussian scales Fourier harmonic k of a
square wave by ``exp(-2 pi^2 (k sigma / lambda)^2)``; a box average of a square wave is the
difference of its triangle-wave antiderivative), so the frames are exact and nothing aliases
in space beyond what the sampling implies.

Natural textures (:class:`Texture`: 1/f noise, dots, and the procedural grass and gravel of
``avdm_common.natural_textures`` where that module has them) are periodic tiles of texels
``1 / oversample`` pixel pitch wide, filtered by the imaging model in the Fourier domain of
the tile (exact on its torus), then sampled at the pixels' axes, linearly interpolated along
the motion axis between texels.

Drift at an angle (the 2-D motion a cross-track decoder needs): ``angle_deg`` turns the drift
from the motion axis (0: toward increasing row index) toward increasing column index (90),
for natural textures and checkerboards (2-D patterns; a drifting texture is then bilinearly
interpolated between texels in both axes); a 1-D grating's motion along its stripes is
invisible, so a sine or square grating refuses an angle.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from avdm_common.errors import ConfigError

FWHM_PER_SIGMA = 2.0 * math.sqrt(2.0 * math.log(2.0))  # 2.3548...


class Imaging(enum.StrEnum):
    """How a pixel sees the scene (see the module docstring)."""

    GAUSSIAN = "gaussian"  # Gaussian acceptance of FWHM acceptance_deg (0: point sampling)
    POINT = "point"  # the scene at the optical axis
    BOX = "box"  # the scene averaged over a square one pitch wide (a camera pixel)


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
    angle_deg: float = 0.0  # checkerboards: drift turned from the motion axis toward increasing column

    def __post_init__(self) -> None:
        if not math.isfinite(self.angle_deg):
            raise ConfigError(f"angle_deg: must be finite, got {self.angle_deg}")
        if self.angle_deg != 0.0 and self.waveform != Waveform.CHECKERBOARD:
            raise ConfigError(
                "angle_deg: a 1-D grating's motion along its stripes is invisible; drift a checkerboard at an angle"
            )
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
    imaging: Imaging = Imaging.GAUSSIAN  # how a pixel sees the scene

    def __post_init__(self) -> None:
        object.__setattr__(self, "imaging", Imaging(self.imaging))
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

    @property
    def sigma_deg(self) -> float:
        """The Gaussian acceptance's standard deviation, deg (0 unless imaging is gaussian)."""
        return self.acceptance_deg / FWHM_PER_SIGMA if self.imaging is Imaging.GAUSSIAN else 0.0

    @property
    def box_deg(self) -> float:
        """The width a pixel integrates over, deg (0 unless imaging is box)."""
        return self.pixel_pitch_deg if self.imaging is Imaging.BOX else 0.0

    def transfer(self, cycles_per_deg: NDArray[np.floating]) -> NDArray[np.float64]:
        """The imaging model's gain for a sinusoid of this spatial frequency (one axis)."""
        f = np.asarray(cycles_per_deg, dtype=np.float64)
        if self.imaging is Imaging.BOX:
            return np.sinc(f * self.pixel_pitch_deg)
        return np.exp(-2.0 * math.pi**2 * (self.sigma_deg * f) ** 2)

    @property
    def label(self) -> str:
        """``point``, ``box`` or ``gauss0.5`` (the FWHM in pitches) for tables."""
        if self.imaging is Imaging.BOX:
            return "box"
        if self.sigma_deg == 0.0:
            return "point"
        return f"gauss{self.acceptance_deg / self.pixel_pitch_deg:g}"


def _box_square(theta: NDArray[np.float64], width_over_period: float) -> NDArray[np.float64]:
    """sign(sin theta) averaged over a box ``width_over_period`` periods wide (exact).

    The antiderivative of sign(sin u) in u is the triangle wave ``pi - |(u mod 2 pi) - pi|``.
    """
    half = math.pi * width_over_period  # half the box, in radians

    def tri(u: NDArray[np.float64]) -> NDArray[np.float64]:
        return math.pi - np.abs(np.mod(u, 2.0 * math.pi) - math.pi)

    return (tri(theta + half) - tri(theta - half)) / (2.0 * half)


def _blurred_wave(
    theta: NDArray[np.float64], waveform: Waveform, sigma_over_period: float, box_over_period: float = 0.0
) -> NDArray[np.float64]:
    """The waveform at phase ``theta`` (rad) seen through a Gaussian of sigma (in periods), or
    averaged over a box ``box_over_period`` periods wide (when that is > 0)."""
    if box_over_period > 0.0:
        if waveform is Waveform.SINE:
            return np.sin(theta) * float(np.sinc(box_over_period))
        return _box_square(theta, box_over_period)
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
    s = _blurred_wave(theta, grating.waveform, eye.sigma_deg / grating.period_deg, eye.box_deg / grating.period_deg)
    c = grating.contrast
    return np.clip((1.0 + c * s) / (1.0 + c), 0.0, 1.0)


def grating_frames(
    grating: Grating, eye: Eye, n_frames: int, start_frame: int = 0, dtype: type = np.float32
) -> NDArray[np.floating]:
    """Frames of a drifting grating: shape (n_frames, rows, cols), values in [0, 1]."""
    if grating.waveform is Waveform.CHECKERBOARD:
        return checkerboard_frames(
            grating.period_deg / 2.0, grating.omega_deg_s, eye, n_frames, grating.contrast,
            grating.direction, start_frame, dtype, grating.phase_deg, grating.angle_deg,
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
    angle_deg: float = 0.0,
) -> NDArray[np.floating]:
    """A drifting checkerboard of squares ``square_deg`` wide (period = 2 squares), drifting
    ``angle_deg`` from the motion axis toward increasing column index."""
    if not square_deg > 0:
        raise ConfigError(f"square_deg: must be > 0, got {square_deg}")
    if not 0 < contrast <= 1:
        raise ConfigError(f"contrast: must be in (0, 1], got {contrast}")
    period = 2.0 * square_deg
    sigma = eye.sigma_deg / period
    box = eye.box_deg / period
    t_s = (start_frame + np.arange(n_frames, dtype=np.float64)) / eye.frame_rate_hz
    y_deg = np.arange(eye.rows, dtype=np.float64) * eye.pixel_pitch_deg
    x_deg = np.arange(eye.cols, dtype=np.float64) * eye.pixel_pitch_deg
    if not math.isfinite(angle_deg):
        raise ConfigError(f"angle_deg: must be finite, got {angle_deg}")
    u, v = (1.0, 0.0) if angle_deg == 0.0 else (math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg)))
    theta_r = 2.0 * math.pi * (y_deg[None, :] - direction * u * omega_deg_s * t_s[:, None]) / period
    theta_r += math.radians(phase_deg)
    along = _blurred_wave(theta_r, Waveform.SQUARE, sigma, box)  # (n, rows); both filters are separable
    if v == 0.0:
        across = _blurred_wave(2.0 * math.pi * x_deg / period, Waveform.SQUARE, sigma, box)  # (cols,)
        s = along[:, :, None] * across[None, None, :]
    else:
        theta_c = 2.0 * math.pi * (x_deg[None, :] - direction * v * omega_deg_s * t_s[:, None]) / period
        s = along[:, :, None] * _blurred_wave(theta_c, Waveform.SQUARE, sigma, box)[:, None, :]
    return np.clip((1.0 + contrast * s) / (1.0 + contrast), 0.0, 1.0).astype(dtype)


# ---------------------------------------------------------------------------------------
# Natural textures


class TextureKind(enum.StrEnum):
    PINK = "pink"  # 1/f noise (natural images' spectrum)
    DOTS = "dots"  # random discs on a plain ground
    GRASS = "grass"  # oriented blades (procedural, avdm_common.natural_textures)
    GRAVEL = "gravel"  # stones with dark gaps (procedural, avdm_common.natural_textures)
    PHOTO_GRASS = "photo-grass"  # scikit-image's bundled photographs, where it is installed
    PHOTO_GRAVEL = "photo-gravel"
    PHOTO_BRICK = "photo-brick"


_PHOTOS = {TextureKind.PHOTO_GRASS: "grass", TextureKind.PHOTO_GRAVEL: "gravel", TextureKind.PHOTO_BRICK: "brick"}


def _skimage_data():  # the optional dependency (extra "photos"): None where it is missing
    try:
        from skimage import data
    except (ImportError, ValueError):  # not installed, or blocked (sys.modules entry None)
        return None
    return data


def texture_kinds() -> tuple[TextureKind, ...]:
    """The kinds this installation can render (grass and gravel need their generators, the
    photographs scikit-image; nothing is ever downloaded)."""
    from avdm_common import natural_textures as nt

    photos = _skimage_data() is not None
    return tuple(
        k for k in TextureKind if k in (TextureKind.PINK, TextureKind.DOTS) or hasattr(nt, str(k)) or (photos and k in _PHOTOS)
    )


@dataclass(frozen=True)
class Texture:
    """A seeded natural texture drifting along the motion axis at ``omega_deg_s``.

    ``scale_deg``: the texture's feature size (dots: mean diameter; 1/f noise: its coarsest
    period is 16 times this and its finest is the texel); the tile repeats every
    ``tile_rows`` texels along the motion axis.
    """

    kind: TextureKind
    omega_deg_s: float
    seed: int = 0
    scale_deg: float = 6.0
    direction: int = 1
    oversample: int = 4  # texels per pixel pitch
    tile_rows: int = 2048
    angle_deg: float = 0.0  # the drift turned from the motion axis toward increasing column (90: across)
    tile_cols: int | None = None  # texels across the motion axis (None: the eye's width, at least 64)

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", TextureKind(self.kind))
        if not math.isfinite(self.angle_deg):
            raise ConfigError(f"angle_deg: must be finite, got {self.angle_deg}")
        if self.tile_cols is not None and not 64 <= self.tile_cols <= 8192:
            raise ConfigError(f"tile_cols: must be 64..8192 texels or None, got {self.tile_cols}")
        if not self.omega_deg_s >= 0:
            raise ConfigError(f"omega_deg_s: must be >= 0 (use direction), got {self.omega_deg_s}")
        if not self.scale_deg > 0:
            raise ConfigError(f"scale_deg: must be > 0, got {self.scale_deg}")
        if self.direction not in (1, -1):
            raise ConfigError(f"direction: must be +1 or -1, got {self.direction}")
        if not 1 <= self.oversample <= 16:
            raise ConfigError(f"oversample: must be 1..16, got {self.oversample}")


def _dots(rng: np.random.Generator, shape: tuple[int, int], radius: float, coverage: float = 0.35) -> NDArray[np.float32]:
    """The fallback where ``natural_textures.random_dots`` is missing: discs of radius 0.5-1.5 ``radius`` texels, uniform centres on the torus, antialiased."""
    ny, nx = shape
    mean_area = math.pi * radius**2 * (1.0 + 1.0 / 12.0)  # E[r^2] for r uniform in [0.5, 1.5] radius
    n = max(1, round(-math.log(1.0 - coverage) * ny * nx / mean_area))
    cy = rng.uniform(0.0, ny, n)
    cx = rng.uniform(0.0, nx, n)
    r = rng.uniform(0.5 * radius, 1.5 * radius, n)
    tile = np.zeros(shape, np.float32)
    for y0, x0, rr in zip(cy, cx, r, strict=True):
        k = math.ceil(rr) + 1
        ys = np.arange(math.floor(y0) - k, math.floor(y0) + k + 1)
        xs = np.arange(math.floor(x0) - k, math.floor(x0) + k + 1)
        d = np.hypot(ys[:, None] + 0.5 - y0, xs[None, :] + 0.5 - x0)
        cover = np.clip(rr + 0.5 - d, 0.0, 1.0).astype(np.float32)
        iy, ix = np.ix_(ys % ny, xs % nx)
        tile[iy, ix] = np.maximum(tile[iy, ix], cover)
    return 0.2 + 0.6 * tile  # grey dots on a dark ground: contrast 0.6


def texture_tile(texture: Texture, eye: Eye) -> NDArray[np.float32]:
    """The texture's periodic tile, (tile_rows, cols * oversample) texels, in [0, 1], before imaging."""
    from avdm_common import natural_textures as nt

    s = texture.oversample
    texel_deg = eye.pixel_pitch_deg / s
    shape = (texture.tile_rows, texture.tile_cols if texture.tile_cols is not None else max(64, eye.cols * s))
    scale_tx = texture.scale_deg / texel_deg
    rng = np.random.default_rng(texture.seed)
    kind = texture.kind
    if kind is TextureKind.PINK:
        return nt.pink_noise(rng, shape, min_period=2.0, max_period=16.0 * scale_tx)
    if kind is TextureKind.DOTS:
        if hasattr(nt, "random_dots"):
            return nt.random_dots(rng, shape, radius_min=scale_tx / 3.0, radius_max=2.0 * scale_tx / 3.0)
        return _dots(rng, shape, 0.5 * scale_tx)
    if kind is TextureKind.GRASS and hasattr(nt, "grass"):
        return nt.grass(rng, shape, blade_length=scale_tx, blade_width=max(1.0, scale_tx / 8.0))
    if kind is TextureKind.GRAVEL and hasattr(nt, "gravel"):
        return nt.gravel(rng, shape, stone=scale_tx, gap=max(1.0, scale_tx / 10.0))
    data = _skimage_data()
    if kind in _PHOTOS and data is not None:
        # One photograph pixel per texel; mirrored so the tile repeats without seams; the
        # seed picks the starting row and column.
        photo = np.asarray(getattr(data, _PHOTOS[kind])(), np.float32)
        photo = photo.mean(axis=2) if photo.ndim == 3 else photo
        photo /= 255.0
        mirrored = np.concatenate([photo, photo[::-1]], axis=0)
        mirrored = np.concatenate([mirrored, mirrored[:, ::-1]], axis=1)
        my, mx = mirrored.shape
        y0, x0 = int(rng.integers(my)), int(rng.integers(mx))
        rows = (y0 + np.arange(shape[0])) % my
        cols = (x0 + np.arange(shape[1])) % mx
        return np.ascontiguousarray(mirrored[np.ix_(rows, cols)])
    raise ConfigError(f"texture kind {kind!r} needs avdm_common.natural_textures.{kind}, which this installation lacks")


def texture_seen(texture: Texture, eye: Eye) -> NDArray[np.float64]:
    """The texture's tile through the eye's imaging model, texels (the same for any speed and
    direction of ``texture``: a sweep may compute it once and pass it to ``texture_frames``)."""
    tile = texture_tile(texture, eye).astype(np.float64)
    texel_deg = eye.pixel_pitch_deg / texture.oversample
    ny, nx = tile.shape
    fy = np.fft.fftfreq(ny, d=texel_deg)[:, None]  # cycles per degree
    fx = np.fft.rfftfreq(nx, d=texel_deg)[None, :]
    return np.fft.irfft2(np.fft.rfft2(tile) * eye.transfer(fy) * eye.transfer(fx), s=(ny, nx))


def texture_frames(
    texture: Texture, eye: Eye, n_frames: int, start_frame: int = 0, seen: NDArray[np.float64] | None = None
) -> NDArray[np.float32]:
    """Frames of a drifting natural texture seen through ``eye``: (n_frames, rows, cols), [0, 1]
    (``seen``: ``texture_seen(texture, eye)``, if already computed)."""
    seen = texture_seen(texture, eye) if seen is None else seen
    s = texture.oversample
    texel_deg = eye.pixel_pitch_deg / s
    ny, nx = seen.shape
    t_s = (start_frame + np.arange(n_frames, dtype=np.float64)) / eye.frame_rate_hz
    if texture.angle_deg != 0.0:
        return _drift_2d(seen, texture, eye, t_s)
    cols = (np.arange(eye.cols) * s) % nx
    seen = seen[:, cols]  # (ny, cols): the columns' optical axes
    shift_tx = texture.direction * texture.omega_deg_s * t_s / texel_deg
    y_tx = np.arange(eye.rows, dtype=np.float64)[None, :] * s - shift_tx[:, None]  # (n, rows)
    y0 = np.floor(y_tx)
    frac = (y_tx - y0)[:, :, None]
    i0 = (y0.astype(np.int64) % ny)[:, :, None]
    i1 = (i0 + 1) % ny
    col = np.arange(eye.cols)[None, None, :]
    out = (1.0 - frac) * seen[i0, col] + frac * seen[i1, col]
    return np.clip(out, 0.0, 1.0).astype(np.float32)


def _drift_2d(seen: NDArray[np.float64], texture: Texture, eye: Eye, t_s: NDArray[np.float64]) -> NDArray[np.float32]:
    """The imaged tile ``seen`` (texels) drifting at ``texture.angle_deg``, sampled at the
    pixels' axes, bilinear between texels: (n_frames, rows, cols), [0, 1]."""
    s = texture.oversample
    ny, nx = seen.shape
    a = math.radians(texture.angle_deg)
    speed_tx = texture.direction * texture.omega_deg_s * t_s / (eye.pixel_pitch_deg / s)
    y = np.arange(eye.rows, dtype=np.float64)[None, :] * s - (speed_tx * math.cos(a))[:, None]  # (n, rows)
    x = np.arange(eye.cols, dtype=np.float64)[None, :] * s - (speed_tx * math.sin(a))[:, None]  # (n, cols)
    y0, x0 = np.floor(y), np.floor(x)
    fy, fx = (y - y0)[:, :, None], (x - x0)[:, None, :]
    iy0 = (y0.astype(np.int64) % ny)[:, :, None]
    ix0 = (x0.astype(np.int64) % nx)[:, None, :]
    iy1, ix1 = (iy0 + 1) % ny, (ix0 + 1) % nx
    top = (1.0 - fx) * seen[iy0, ix0] + fx * seen[iy0, ix1]
    bottom = (1.0 - fx) * seen[iy1, ix0] + fx * seen[iy1, ix1]
    return np.clip((1.0 - fy) * top + fy * bottom, 0.0, 1.0).astype(np.float32)
