"""Ground textures: intensity on the ground plane, rasterised to a periodic tile.

Ground coordinates are metres, ``x`` forward (the flight direction) and ``y`` to the right.
A texture is a float32 tile in [0, 1], periodic in both axes, looked up bilinearly:
texel ``(j, i)`` of ``tile`` (shape ``(ty, tx)``) holds the intensity at ground
``x = i * texel_m - origin_x_m``, ``y = j * texel_y_m - origin_y_m``. The seed sets the
phase offsets ``origin_x_m, origin_y_m`` (and the noise of the procedural textures), unless
``origin_m`` puts the tile's first texel at a given ground point.

Kinds:

* ``sine``, ``square``: gratings, stripes across the flight direction (intensity varies
  with x only), ``I = brightness (1 + C s) / (1 + C)`` with ``s`` the waveform in [-1, 1],
  so the Michelson contrast is ``C`` and the brightest value ``brightness``. The tile is one
  texel tall and one period long; the texel is shrunk to fit a whole number of texels into
  the period. Square edges are box-filtered over one texel.
* ``checkerboard``: squares of half the period, ``s = sign(sin) * sign(sin)``, one period
  square.
* ``snow-rock``: a ``tile_m`` square of large, nearly uniform bright snow (``snow_fraction``
  of the area, a few per cent of slow variation) with darker rock patches about
  ``rock_scale_m`` across, from thresholded multi-octave value noise, and fine rock texture
  (value noise down to 2 cm) inside them. The rock's darkest value gives the contrast ``C``
  against the snow's brightest.
* ``image``: a grey PNG/JPG laid on the ground as a map seen from above, top of the picture
  forward (+x) and its right to the right (+y), covering ``size_m = (x extent, y extent)``
  and repeating beyond; the picture's pixels are the texels (so ``texel_y_m`` may differ
  from ``texel_m``), its grey values / 255 the intensities (contrast and brightness unused).

2-D procedural tiles are capped at ``MAX_TILE_TEXELS`` per side; a finer ``texel_m`` is
coarsened to fit (a 40 m snow-rock tile has 9.8 mm texels, 64 MiB).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from avdm_common import cv
from avdm_common.configio import require
from avdm_common.errors import ConfigError
from sim_bridge import render_kernels as rk
from sim_bridge.terrain import coerce_enum

MAX_TILE_TEXELS = 4096  # per side of a 2-D tile
MAX_GRATING_TEXELS = 1_000_000  # along one grating period
MAX_IMAGE_PIXELS = MAX_TILE_TEXELS * MAX_TILE_TEXELS  # an image texture's pixels: 64 MiB as a float32 tile
SNOW_VARIATION = 0.06  # snow's intensity varies by this fraction of its brightness
FINE_ROCK_M = 0.02  # the finest octave of the rock texture
SNOW_EDGE_TEXELS = 1.0  # width of the antialiased snow line, in texels (roughly)


class TextureKind(enum.StrEnum):
    SINE = "sine"
    SQUARE = "square"
    CHECKERBOARD = "checkerboard"
    SNOW_ROCK = "snow-rock"
    IMAGE = "image"


GRATINGS = (TextureKind.SINE, TextureKind.SQUARE)


@dataclass(frozen=True)
class TextureConfig:
    """The ground's pattern; see the module docstring for each kind."""

    kind: TextureKind = TextureKind.SINE
    period_m: float = 0.4  # gratings: stripes across the flight direction; checkerboard: 2 squares
    contrast: float = 0.8  # Michelson contrast of the pattern
    brightness: float = 0.6  # brightest value (gratings: I = brightness * (1 + C s) / (1 + C))
    snow_fraction: float = 0.55  # snow-rock: share of bright, nearly uniform snow
    rock_scale_m: float = 1.5  # snow-rock: typical size of rock patches
    file: Path | None = None  # kind image: PNG/JPG file, read grey
    size_m: tuple[float, float] | None = None  # kind image: ground size (x extent, y extent), metres
    texel_m: float = 0.005  # texel size of the rasterised tile
    tile_m: float = 40.0  # extent of the periodic tile for 2-D procedural textures
    origin_m: tuple[float, float] | None = None  # where the tile's first texel lies (x, y); null: seeded phase

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", coerce_enum(TextureKind, self.kind, "kind"))
        if isinstance(self.file, str):
            object.__setattr__(self, "file", Path(self.file))
        for name in ("period_m", "contrast", "brightness", "snow_fraction", "rock_scale_m", "texel_m", "tile_m"):
            value = getattr(self, name)
            require(isinstance(value, (int, float)) and math.isfinite(value), name, f"must be a finite number, got {value!r}")
        require(self.period_m > 0, "period_m", f"must be > 0, got {self.period_m}")
        require(0 < self.contrast <= 1, "contrast", f"must be in (0, 1], got {self.contrast}")
        require(0 < self.brightness <= 1, "brightness", f"must be in (0, 1], got {self.brightness}")
        require(0 <= self.snow_fraction <= 1, "snow_fraction", f"must be in [0, 1], got {self.snow_fraction}")
        require(self.rock_scale_m > 0, "rock_scale_m", f"must be > 0, got {self.rock_scale_m}")
        require(self.texel_m > 0, "texel_m", f"must be > 0, got {self.texel_m}")
        require(self.tile_m >= self.rock_scale_m, "tile_m", f"must be >= rock_scale_m ({self.rock_scale_m}), got {self.tile_m}")
        if self.kind in GRATINGS or self.kind is TextureKind.CHECKERBOARD:
            n = self.period_m / self.texel_m
            require(n >= 4, "period_m", f"must span at least 4 texels of texel_m = {self.texel_m}, got {n:.3g}")
            require(n <= MAX_GRATING_TEXELS, "texel_m", f"gives {n:.3g} texels per period (at most {MAX_GRATING_TEXELS:,})")
        if self.origin_m is not None:
            try:
                origin = tuple(float(v) for v in self.origin_m)
            except (TypeError, ValueError):
                raise ConfigError(f"origin_m: must be [x, y] in metres or null, got {self.origin_m!r}") from None
            require(len(origin) == 2 and all(math.isfinite(v) and abs(v) <= 1e6 for v in origin), "origin_m",
                    f"must be [x, y] in metres (finite, |v| <= 1e6) or null, got {self.origin_m!r}")  # fmt: skip
            object.__setattr__(self, "origin_m", origin)
        if self.kind is TextureKind.IMAGE:
            require(self.file is not None, "file", "is required for kind: image")
            require(self.size_m is not None, "size_m", "is required for kind: image (x extent, y extent in metres)")
            assert self.size_m is not None
            require(
                len(self.size_m) == 2 and all(math.isfinite(s) and s > 0 for s in self.size_m),
                "size_m",
                f"must be two positive extents (x, y) in metres, got {self.size_m!r}",
            )
        else:
            require(self.file is None, "file", f"is only used with kind: image (kind is {self.kind.value})")
            require(self.size_m is None, "size_m", f"is only used with kind: image (kind is {self.kind.value})")


class GroundTexture:
    """A seeded, periodic, rasterised ground texture; see the module docstring."""

    def __init__(self, config: TextureConfig, seed: int = 0, base_dir: Path | None = None) -> None:
        self.config = config
        rng = np.random.default_rng(seed)
        tile, self.texel_m, self.texel_y_m = _BUILDERS[config.kind](config, rng, base_dir)
        ty, tx = tile.shape
        self.origin_x_m = float(rng.uniform(0.0, tx * self.texel_m))
        self.origin_y_m = float(rng.uniform(0.0, ty * self.texel_y_m))
        if config.origin_m is not None:  # a layout that must stay put (a bare patch at a known place)
            self.origin_x_m, self.origin_y_m = -config.origin_m[0], -config.origin_m[1]
        # The renderer's layout: transposed (a run along y is contiguous, and one image row
        # sees one ground x) with the first texel repeated after the last along each axis.
        # Each column is padded to an odd number of 64-byte cache lines, so neighbouring
        # columns do not map onto the same cache sets (a 4096-texel column would).
        ty1 = ty + 1
        stride = ty1 if ty1 < 32 else ty1 + (16 - ty1) % 32
        buf = np.zeros((tx + 1, stride), np.float32)
        buf[:tx, :ty] = tile.T
        buf[tx, :ty] = tile[:, 0]
        buf[:, ty] = buf[:, 0]
        buf.setflags(write=False)
        self.texels_padded: NDArray[np.float32] = buf  # (tx + 1, >= ty + 1): what the renderer reads
        self.texels_xy: NDArray[np.float32] = buf[:, :ty1]  # (tx + 1, ty + 1) view, [0, 1]
        self.shape = (ty, tx)  # of the tile

    @property
    def tile(self) -> NDArray[np.float32]:
        """The periodic tile, (ty, tx) float32 in [0, 1] (a view of ``texels_xy``)."""
        ty, tx = self.shape
        return self.texels_xy[:tx, :ty].T

    def sample(self, x_m: float | np.ndarray, y_m: float | np.ndarray) -> np.ndarray:
        """Bilinear, periodic lookup at ground points (the reference for the renderer)."""
        ty, tx = self.shape
        u = np.mod((np.asarray(x_m, np.float64) + self.origin_x_m) / self.texel_m, tx)
        v = np.mod((np.asarray(y_m, np.float64) + self.origin_y_m) / self.texel_y_m, ty)
        i = np.minimum(u.astype(np.int64), tx - 1)
        j = np.minimum(v.astype(np.int64), ty - 1)
        fx, fy = u - i, v - j
        t = self.texels_xy
        t00, t10 = t[i, j].astype(np.float64), t[i + 1, j].astype(np.float64)
        t01, t11 = t[i, j + 1].astype(np.float64), t[i + 1, j + 1].astype(np.float64)
        a = t00 + fx * (t10 - t00)
        b = t01 + fx * (t11 - t01)
        return a + fy * (b - a)


def _levels(config: TextureConfig, s: np.ndarray) -> np.ndarray:
    c = config.contrast
    return (config.brightness * (1.0 + c * s) / (1.0 + c)).astype(np.float32)


def _grating(config: TextureConfig, rng: np.random.Generator, base_dir: Path | None) -> tuple[np.ndarray, float, float]:
    n = round(config.period_m / config.texel_m)
    texel = config.period_m / n
    phase = 2.0 * np.pi * np.arange(n) / n
    if config.kind is TextureKind.SINE:
        s = np.sin(phase)
    else:  # box-filtered over each texel: texels centred on an edge get its mean
        s = _box_square(n)
    return _levels(config, s)[None, :], texel, texel


def _box_square(n: int) -> np.ndarray:
    """sign(sin(2 pi x)) averaged over texels of width 1/n centred on x = i/n."""
    edges = (np.arange(n + 1) - 0.5) / n  # texel boundaries, in periods
    antiderivative = 0.5 - np.abs(np.mod(edges, 1.0) - 0.5)  # the triangle wave
    return np.diff(antiderivative) * n


def _checkerboard(config: TextureConfig, rng: np.random.Generator, base_dir: Path | None) -> tuple[np.ndarray, float, float]:
    n = min(round(config.period_m / config.texel_m), MAX_TILE_TEXELS)
    texel = config.period_m / n
    s = _box_square(n)
    return _levels(config, s[:, None] * s[None, :]), texel, texel


def _snow_rock(config: TextureConfig, rng: np.random.Generator, base_dir: Path | None) -> tuple[np.ndarray, float, float]:
    n = min(max(round(config.tile_m / config.texel_m), 16), MAX_TILE_TEXELS)
    texel = config.tile_m / n

    def octaves(scale_m: float, finest_m: float, gain: float) -> np.ndarray:
        total = np.zeros((n, n), np.float32)
        weight = 1.0
        while scale_m >= finest_m * 0.999 and scale_m >= 2.0 * texel:
            _add_value_noise(total, rng, max(1, round(config.tile_m / scale_m)), weight)
            weight *= gain
            scale_m /= 2.0
        return total

    mask = octaves(config.rock_scale_m, config.rock_scale_m / 8.0, 0.5)  # rock where it is high
    if config.snow_fraction <= 0.0:
        rock = np.ones((n, n), np.float32)
    elif config.snow_fraction >= 1.0:
        rock = np.zeros((n, n), np.float32)
    else:
        sub = mask[::4, ::4].ravel()
        threshold = np.quantile(sub, config.snow_fraction)
        # soft over about a texel: the mask's slope is of the order of its spread per scale
        width = np.float32(SNOW_EDGE_TEXELS * texel / config.rock_scale_m * 4.0 * float(sub.std()))
        rock = np.clip((mask - np.float32(threshold)) / width + np.float32(0.5), 0.0, 1.0)
    del mask
    fine = _normalised(octaves(0.3, FINE_ROCK_M, 0.7))
    drifts = _normalised(octaves(4.0, 0.5, 0.5))
    b = np.float32(config.brightness)
    dark = np.float32(config.brightness * (1.0 - config.contrast) / (1.0 + config.contrast))
    snow = b * (np.float32(1.0) - np.float32(SNOW_VARIATION) * drifts)
    stone = dark + (b - dark) * np.float32(0.5) * fine
    tile = snow + rock * (stone - snow)
    return np.clip(tile, 0.0, 1.0).astype(np.float32), texel, texel


def _add_value_noise(total: np.ndarray, rng: np.random.Generator, cells: int, weight: float) -> None:
    """total += weight * periodic value noise in [0, 1] with cells x cells random lattice values."""
    n = total.shape[0]
    lattice = rng.random((cells, cells), dtype=np.float32)
    pos = np.arange(n, dtype=np.float64) * (cells / n)
    i0 = np.floor(pos).astype(np.int64)
    f = pos - i0
    f = (f * f * (3.0 - 2.0 * f)).astype(np.float32)  # smoothstep fade: C1 across cells
    i0 %= cells
    i1 = (i0 + 1) % cells
    along_x = np.ascontiguousarray(lattice[:, i0] + f[None, :] * (lattice[:, i1] - lattice[:, i0]))  # (cells, n)
    rk.add_blended_rows(total, along_x, i0, i1, f, weight)


def _normalised(a: np.ndarray) -> np.ndarray:
    lo, hi = float(a.min()), float(a.max())
    return (a - np.float32(lo)) / np.float32(hi - lo) if hi > lo else np.zeros_like(a)


def image_size(path: Path) -> tuple[int, int]:
    """(width, height) of an image from its header, without decoding it (Pillow reads only the
    header until asked for the pixels); a file it cannot identify is not an image."""
    from PIL import Image, UnidentifiedImageError  # Pillow comes with matplotlib

    limit = Image.MAX_IMAGE_PIXELS
    Image.MAX_IMAGE_PIXELS = None  # the caller checks the size (and says what it is); restored below
    try:
        with Image.open(path) as im:
            return int(im.size[0]), int(im.size[1])
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError) as exc:
        raise ConfigError(f"file: {path}: not an image OpenCV can read ({type(exc).__name__})") from None
    finally:
        Image.MAX_IMAGE_PIXELS = limit


def _image(config: TextureConfig, rng: np.random.Generator, base_dir: Path | None) -> tuple[np.ndarray, float, float]:
    assert config.file is not None and config.size_m is not None  # checked by TextureConfig
    path = config.file if config.file.is_absolute() or base_dir is None else base_dir / config.file
    if not path.is_file():
        raise ConfigError(f"file: {path}: file not found")
    width, height = image_size(path)  # from the header: a huge picture is refused before it is decoded
    require(width * height <= MAX_IMAGE_PIXELS, "file", f"{path}: {width} x {height} pixels, more than the "
            f"{MAX_IMAGE_PIXELS:,} a ground image may have ({MAX_TILE_TEXELS} x {MAX_TILE_TEXELS})")  # fmt: skip
    picture = cv.read_image(path)
    if picture is None:
        raise ConfigError(f"file: {path}: not an image OpenCV can read")
    h, w = picture.shape
    require(h >= 2 and w >= 2, "file", f"{path}: the image must be at least 2 x 2 pixels, got {w} x {h}")
    tile = (picture[::-1, :].T / np.float32(255.0)).astype(np.float32)  # (y = picture column, x = up the picture)
    return tile, config.size_m[0] / h, config.size_m[1] / w


_BUILDERS = {
    TextureKind.SINE: _grating,
    TextureKind.SQUARE: _grating,
    TextureKind.CHECKERBOARD: _checkerboard,
    TextureKind.SNOW_ROCK: _snow_rock,
    TextureKind.IMAGE: _image,
}
