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
* ``natural``: a seeded natural ground from :mod:`avdm_common.natural_textures`, a
  ``tile_m`` square of ``texel_m`` texels, its pattern chosen by ``pattern`` and its scale by
  ``feature_m``: ``pink`` 1/f noise (amplitude spectrum ``f^-1``, wavelengths from 2 texels up
  to ``feature_m``, default the tile), ``dots`` discs of diameters 2/3 to 4/3 ``feature_m``
  (default 5 cm) covering 30 % of the ground, ``grass`` blades about ``feature_m`` long
  (Gaussian sd, default 5 cm) and a tenth as wide in patches leaning different ways,
  ``gravel`` stones ``feature_m`` across (default 4 cm) with dark gaps a tenth as wide. The
  generator's value ``t`` in [0, 1] becomes ``I = brightness (1 + C (2 t - 1)) / (1 + C)``
  as for the gratings (dots: ``t`` is 0 or 1, so ``C`` is their Michelson contrast).
* ``photo``: a real ground photograph shipped with scikit-image (the optional ``photos``
  extra; read from the installed package's files, never downloaded), ``photo: grass``,
  ``gravel`` or ``brick``, grey, laid like ``image`` over ``size_m`` (default: about its real
  size, ``PHOTO_SIZES_M``) and mirrored into a seamless 2 x 2 tile (so it repeats every
  ``2 size_m``); grey values / 255 as for ``image``. Without scikit-image it is a
  ConfigError that says how to install it (:func:`photo_available` tells beforehand).

Any kind may be pre-filtered: ``blur_m`` convolves the tile (periodically) with a Gaussian
of that standard deviation on the ground, as a mipmap level would. The renderer samples the
ground at ``supersample`` points per pixel and a texture much finer than their spacing on the
ground (a 1 mm texel seen from 5 m, where they are 6 cm apart) would alias into noise that a
real camera, integrating over its pixels, does not see. ``GroundTexture.blurred`` gives the
same ground pre-filtered for another height.

2-D procedural tiles are capped at ``MAX_TILE_TEXELS`` per side; a finer ``texel_m`` is
coarsened to fit (a 40 m snow-rock tile has 9.8 mm texels, 64 MiB).
"""

from __future__ import annotations

import dataclasses
import enum
import importlib.machinery
import importlib.util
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
    NATURAL = "natural"
    PHOTO = "photo"


class NaturalPattern(enum.StrEnum):
    PINK = "pink"
    DOTS = "dots"
    GRASS = "grass"
    GRAVEL = "gravel"


class Photo(enum.StrEnum):
    GRASS = "grass"
    GRAVEL = "gravel"
    BRICK = "brick"


FEATURE_DEFAULTS_M = {NaturalPattern.DOTS: 0.05, NaturalPattern.GRASS: 0.05, NaturalPattern.GRAVEL: 0.04}  # pink: the tile
PHOTO_SIZES_M = {Photo.GRASS: (0.5, 0.5), Photo.GRAVEL: (0.4, 0.4), Photo.BRICK: (0.8, 0.8)}  # about what each shows
PHOTOS_EXTRA = "pip install -e '.[photos]' (scikit-image)"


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
    pattern: NaturalPattern | None = None  # kind natural: pink | dots | grass | gravel (null: pink)
    feature_m: float | None = None  # kind natural: the pattern's scale (see the module docstring); null: its default
    photo: Photo | None = None  # kind photo: grass | gravel | brick (scikit-image's photographs)
    blur_m: float = 0.0  # Gaussian pre-filter of the tile (sd, metres): detail a camera high above cannot resolve

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", coerce_enum(TextureKind, self.kind, "kind"))
        if self.pattern is not None:
            object.__setattr__(self, "pattern", coerce_enum(NaturalPattern, self.pattern, "pattern"))
        if self.photo is not None:
            object.__setattr__(self, "photo", coerce_enum(Photo, self.photo, "photo"))
        if isinstance(self.file, str):
            object.__setattr__(self, "file", Path(self.file))
        for name in ("period_m", "contrast", "brightness", "snow_fraction", "rock_scale_m", "texel_m", "tile_m", "blur_m"):
            value = getattr(self, name)
            require(isinstance(value, (int, float)) and math.isfinite(value), name, f"must be a finite number, got {value!r}")
        require(self.period_m > 0, "period_m", f"must be > 0, got {self.period_m}")
        require(0 < self.contrast <= 1, "contrast", f"must be in (0, 1], got {self.contrast}")
        require(0 < self.brightness <= 1, "brightness", f"must be in (0, 1], got {self.brightness}")
        require(0 <= self.snow_fraction <= 1, "snow_fraction", f"must be in [0, 1], got {self.snow_fraction}")
        require(self.rock_scale_m > 0, "rock_scale_m", f"must be > 0, got {self.rock_scale_m}")
        require(self.texel_m > 0, "texel_m", f"must be > 0, got {self.texel_m}")
        require(0 <= self.blur_m <= 10, "blur_m", f"must be in [0, 10] metres, got {self.blur_m}")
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
        if self.kind is TextureKind.NATURAL:
            if self.pattern is None:
                object.__setattr__(self, "pattern", NaturalPattern.PINK)
            if self.feature_m is not None:
                f = self.feature_m
                require(isinstance(f, (int, float)) and not isinstance(f, bool) and math.isfinite(f) and f > 0, "feature_m",
                        f"must be a finite number > 0 (metres) or null, got {f!r}")  # fmt: skip
                require(f >= 4 * self.natural_texel_m, "feature_m",
                        f"must span at least 4 texels of {self.natural_texel_m:.3g} m, got {f!r}")  # fmt: skip
                require(
                    f <= self.tile_m / 4, "feature_m", f"must be at most a quarter of tile_m ({self.tile_m / 4:g} m), got {f!r}"
                )
        else:
            require(self.pattern is None, "pattern", f"is only used with kind: natural (kind is {self.kind.value})")
            require(self.feature_m is None, "feature_m", f"is only used with kind: natural (kind is {self.kind.value})")
        if self.kind is TextureKind.PHOTO:
            require(self.photo is not None, "photo", f"is required for kind: photo ({' | '.join(p.value for p in Photo)})")
        else:
            require(self.photo is None, "photo", f"is only used with kind: photo (kind is {self.kind.value})")
        if self.kind is TextureKind.IMAGE:
            require(self.file is not None, "file", "is required for kind: image")
            require(self.size_m is not None, "size_m", "is required for kind: image (x extent, y extent in metres)")
        else:
            require(self.file is None, "file", f"is only used with kind: image (kind is {self.kind.value})")
        if self.kind in (TextureKind.IMAGE, TextureKind.PHOTO):
            if self.size_m is not None:
                require(
                    len(self.size_m) == 2
                    and all(isinstance(v, (int, float)) and math.isfinite(v) and v > 0 for v in self.size_m),
                    "size_m",
                    f"must be two positive extents (x, y) in metres, got {self.size_m!r}",
                )
                object.__setattr__(self, "size_m", (float(self.size_m[0]), float(self.size_m[1])))
        else:
            require(self.size_m is None, "size_m", f"is only used with kind: image or photo (kind is {self.kind.value})")

    @property
    def natural_texel_m(self) -> float:
        """The texel of a natural tile: ``texel_m``, coarsened to fit ``MAX_TILE_TEXELS`` per side."""
        return self.tile_m / min(max(round(self.tile_m / self.texel_m), 16), MAX_TILE_TEXELS)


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
        if config.blur_m > 0:
            tile = blur_tile(tile, self.texel_m, self.texel_y_m, config.blur_m)
        self._lay(tile)

    def _lay(self, tile: np.ndarray) -> None:
        ty, tx = tile.shape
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

    def blurred(self, blur_m: float) -> GroundTexture:
        """The same ground (tile, texels and phase) pre-filtered by a Gaussian of standard
        deviation ``blur_m`` metres on top of the config's own ``blur_m`` (see the module
        docstring); the config of the copy carries the total."""
        require(isinstance(blur_m, (int, float)) and math.isfinite(blur_m) and blur_m >= 0, "blur_m",
                f"must be a finite number >= 0, got {blur_m!r}")  # fmt: skip
        out = object.__new__(GroundTexture)
        out.config = dataclasses.replace(self.config, blur_m=math.hypot(self.config.blur_m, blur_m))
        out.texel_m, out.texel_y_m = self.texel_m, self.texel_y_m
        out.origin_x_m, out.origin_y_m = self.origin_x_m, self.origin_y_m
        tile = np.array(self.tile)
        out._lay(blur_tile(tile, self.texel_m, self.texel_y_m, blur_m) if blur_m > 0 else tile)
        return out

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


def blur_tile(tile: np.ndarray, texel_x_m: float, texel_y_m: float, sigma_m: float) -> NDArray[np.float32]:
    """A periodic tile (ty, tx) convolved with a Gaussian of standard deviation ``sigma_m``
    on the ground (exact on the torus, by FFT); the values stay in the tile's range."""
    a = np.asarray(tile, np.float32)
    ty, tx = a.shape
    fy = np.fft.fftfreq(ty, d=texel_y_m)[:, None]  # cycles per metre
    fx = np.fft.rfftfreq(tx, d=texel_x_m)[None, :]
    gain = np.exp(-2.0 * math.pi**2 * sigma_m**2 * (fy * fy + fx * fx)).astype(np.float32)
    out = np.fft.irfft2(np.fft.rfft2(a) * gain, s=(ty, tx)).astype(np.float32)
    return np.clip(out, float(a.min()), float(a.max()))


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


def _natural(config: TextureConfig, rng: np.random.Generator, base_dir: Path | None) -> tuple[np.ndarray, float, float]:
    from avdm_common import natural_textures as nt

    texel = config.natural_texel_m
    n = round(config.tile_m / texel)
    pattern = config.pattern
    feature_tx = (config.feature_m if config.feature_m is not None else FEATURE_DEFAULTS_M.get(pattern, config.tile_m)) / texel  # type: ignore[arg-type]
    if pattern is NaturalPattern.PINK:
        t = nt.pink_noise(rng, (n, n), min_period=2.0, max_period=max(2.0, feature_tx))
    elif pattern is NaturalPattern.DOTS:
        t = nt.random_dots(rng, (n, n), radius_min=max(0.5, feature_tx / 3.0), radius_max=max(0.5, 2.0 * feature_tx / 3.0))
    elif pattern is NaturalPattern.GRASS:
        t = nt.grass(rng, (n, n), blade_length=feature_tx, blade_width=max(1.0, feature_tx / 10.0))
    else:
        t = nt.gravel(rng, (n, n), stone=feature_tx, gap=max(1.0, feature_tx / 10.0))
    return _levels(config, np.float32(2.0) * t - np.float32(1.0)), texel, texel


def photo_available() -> bool:
    """Whether scikit-image, which ships the ``photo`` kind's pictures, is installed."""
    return _skimage_spec() is not None


def _skimage_spec() -> importlib.machinery.ModuleSpec | None:
    """scikit-image's import spec, without importing it; None where it is not installed."""

    try:
        return importlib.util.find_spec("skimage")
    except (ImportError, ValueError):  # ValueError: blocked (sys.modules["skimage"] is None) or half-imported
        return None


def photo_path(photo: Photo | str) -> Path:
    """The file of one of scikit-image's photographs, in the installed package (no download)."""
    which = coerce_enum(Photo, photo, "photo")
    spec = _skimage_spec()
    if spec is None or spec.origin is None:
        raise ConfigError(f"photo: {which.value}: the photographs come with scikit-image, which is not installed: {PHOTOS_EXTRA}")
    path = Path(spec.origin).parent / "data" / f"{which.value}.png"
    if not path.is_file():
        raise ConfigError(f"photo: {which.value}: {path} is missing from the installed scikit-image")
    return path


def _photo(config: TextureConfig, rng: np.random.Generator, base_dir: Path | None) -> tuple[np.ndarray, float, float]:
    assert config.photo is not None  # checked by TextureConfig
    path = photo_path(config.photo)
    picture = cv.read_image(path)
    if picture is None:
        raise ConfigError(f"photo: {path}: not an image OpenCV can read")
    size_x, size_y = config.size_m if config.size_m is not None else PHOTO_SIZES_M[config.photo]
    h, w = picture.shape
    tile = (picture[::-1, :].T / np.float32(255.0)).astype(np.float32)  # (y = picture column, x = up the picture)
    tile = np.concatenate([tile, tile[::-1, :]], axis=0)  # mirrored: seamless across both edges
    tile = np.concatenate([tile, tile[:, ::-1]], axis=1)
    return np.ascontiguousarray(tile), size_x / h, size_y / w


_BUILDERS = {
    TextureKind.SINE: _grating,
    TextureKind.SQUARE: _grating,
    TextureKind.CHECKERBOARD: _checkerboard,
    TextureKind.SNOW_ROCK: _snow_rock,
    TextureKind.IMAGE: _image,
    TextureKind.NATURAL: _natural,
    TextureKind.PHOTO: _photo,
}
