"""Seeded natural ground textures: periodic float32 tiles in [0, 1], pure NumPy.

Every generator takes ``rng`` (a :class:`numpy.random.Generator` or a whole-number seed),
``shape = (ny, nx)`` in texels and its scale parameters in texels, and returns a float32
array of that shape in [0, 1] that is periodic in both axes (it tiles without seams: every
one is built either by FFT synthesis on the tile's torus or with distances wrapped around
it). The same seed gives the same tile, bit for bit. The caller turns metres into texels.

* :func:`pink_noise` -- 1/f ("pink") noise: a Gaussian random field whose Fourier amplitude
  falls as ``f^-exponent`` (default 1, as in natural images: power spectral density
  ``f^-2``, so the power summed over an annulus of radius ``f`` falls as ``f^-1`` and every
  octave holds the same variance) between ``max_period`` and ``min_period`` texels. Mean
  ``mean``, standard deviation ``rms`` before the clip to [0, 1] (with the defaults 0.5 and
  0.15 the clip touches 0.09 % of the texels).
* :func:`random_dots` -- a Boolean model of discs: centres uniform on the tile (Poisson),
  radii uniform in ``[radius_min, radius_max]``, value 1 inside and 0 outside, overlaps merged;
  rims are grey over about two texels (a one-texel antialiased rim, placed to a fraction of
  a texel by bilinear splatting). The covered fraction is ``coverage`` (in
  expectation, ``1 - exp(-density * E[pi r^2])``).
* :func:`grass` -- oriented noise: white noise blurred by an anisotropic Gaussian
  (standard deviations ``blade_length`` along a blade and ``blade_width`` across), in
  ``orientations`` directions spread by ``spread_deg`` around ``orientation_deg`` (0 is
  along x, the flight direction), blended by a smooth random field with patches about
  ``patch`` texels across (each patch leans one way), then pink-like normalised (mean
  ``mean``, rms ``rms``, clipped). Its spectrum is concentrated across the blades.
* :func:`gravel` -- blobs: stones on a jittered grid of ``stone`` texel cells (cellular,
  "Worley", noise): each texel belongs to its nearest stone centre; a stone's grey is
  uniform in ``[0.35, 1]``, darkened towards its rim by ``shading`` (a rounded top lit from
  above), with dark gaps (value ``gap_value``) where the nearest and second-nearest centres
  are within ``gap`` texels of equidistant (antialiased over one texel). Mean about 0.43,
  standard deviation about 0.22 (defaults).

Statistics are checked by ``tests/unit/test_natural_textures.py``.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["PATTERNS", "generate", "grass", "gravel", "pink_noise", "radial_power_spectrum", "random_dots"]

FloatTile = NDArray[np.float32]
MAX_TEXELS = 4096 * 4096  # a tile's texels (64 MiB as float32)
GRAVEL_BLOCK_ROWS = 256  # gravel is computed in blocks of this many rows


def _rng(rng: np.random.Generator | int) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, bool) or not isinstance(rng, (int, np.integer)):
        raise TypeError(f"rng must be a numpy Generator or a whole-number seed, got {rng!r}")
    return np.random.default_rng(int(rng))


def _shape(shape: tuple[int, int]) -> tuple[int, int]:
    try:
        ny, nx = (int(v) for v in shape)
    except (TypeError, ValueError):
        raise ValueError(f"shape must be (ny, nx) texels, got {shape!r}") from None
    if ny < 8 or nx < 8 or ny * nx > MAX_TEXELS:
        raise ValueError(f"shape must be at least 8 x 8 texels and at most {MAX_TEXELS:,} texels, got {shape!r}")
    return ny, nx


def _positive(name: str, value: float, minimum: float = 0.0) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > minimum):
        raise ValueError(f"{name} must be a finite number > {minimum:g}, got {value!r}")
    return v


def _frequencies(ny: int, nx: int) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Spatial frequencies (cycles per texel) of an rfft2 grid: fy (ny, 1), fx (1, nx // 2 + 1)."""
    fy = np.fft.fftfreq(ny).astype(np.float32)[:, None]
    fx = np.fft.rfftfreq(nx).astype(np.float32)[None, :]
    return fy, fx


def _standardised(field: np.ndarray, mean: float, rms: float) -> FloatTile:
    """mean + rms * (field - its mean) / its std, clipped to [0, 1], float32."""
    f = field.astype(np.float32, copy=False)
    f -= np.float32(f.mean())
    std = float(f.std())
    if std > 0:
        f *= np.float32(rms / std)
    f += np.float32(mean)
    np.clip(f, 0.0, 1.0, out=f)
    return f


def pink_noise(
    rng: np.random.Generator | int,
    shape: tuple[int, int],
    *,
    min_period: float = 2.0,
    max_period: float | None = None,
    exponent: float = 1.0,
    mean: float = 0.5,
    rms: float = 0.15,
) -> FloatTile:
    """1/f noise, periodic, (ny, nx) float32 in [0, 1]; see the module docstring.

    ``min_period`` / ``max_period`` (texels) bound the wavelengths present (the finest and
    coarsest structure; ``max_period`` None: the tile). ``exponent`` is the Fourier
    amplitude's slope (1: pink, 0: white, 2: brown)."""
    gen = _rng(rng)
    ny, nx = _shape(shape)
    min_period = _positive("min_period", min_period, 1.999)
    max_period = float(max(ny, nx)) if max_period is None else _positive("max_period", max_period)
    if max_period < min_period:
        raise ValueError(f"max_period ({max_period:g}) must be >= min_period ({min_period:g})")
    if not math.isfinite(exponent):
        raise ValueError(f"exponent must be finite, got {exponent!r}")
    fy, fx = _frequencies(ny, nx)
    f = np.sqrt(fy * fy + fx * fx)
    band = (f >= np.float32(1.0 / max_period * 0.999)) & (f <= np.float32(1.0 / min_period * 1.001))
    amplitude = np.where(band, np.maximum(f, np.float32(1e-12)) ** np.float32(-exponent), np.float32(0.0))
    del f, band
    white = gen.standard_normal((ny, nx), dtype=np.float32)
    spec = np.fft.rfft2(white)
    del white
    spec *= amplitude.astype(np.float32)
    del amplitude
    field = np.fft.irfft2(spec, s=(ny, nx))
    return _standardised(field, mean, rms)


def random_dots(
    rng: np.random.Generator | int,
    shape: tuple[int, int],
    *,
    radius_min: float = 2.0,
    radius_max: float | None = None,
    coverage: float = 0.3,
    radius_classes: int = 4,
) -> FloatTile:
    """Discs (value 1) on a background of 0, periodic, (ny, nx) float32 in [0, 1].

    Radii are uniform in ``[radius_min, radius_max]`` texels (``radius_max`` None: twice
    ``radius_min``); centres are uniform over the tile, as many as make ``coverage`` the
    expected covered fraction. Centres are placed to a fraction of a texel (bilinear
    splatting) and the radii drawn into ``radius_classes`` classes, each class rendered with
    its rms radius (the area is kept) by one FFT convolution with an antialiased disc."""
    gen = _rng(rng)
    ny, nx = _shape(shape)
    r_lo = _positive("radius_min", radius_min, 0.499)
    r_hi = 2.0 * r_lo if radius_max is None else _positive("radius_max", radius_max)
    if r_hi < r_lo:
        raise ValueError(f"radius_max ({r_hi:g}) must be >= radius_min ({r_lo:g})")
    if r_hi > min(ny, nx) / 4:
        raise ValueError(f"radius_max ({r_hi:g}) must be at most a quarter of the tile ({min(ny, nx) / 4:g} texels)")
    if not (0.0 < float(coverage) < 0.99):
        raise ValueError(f"coverage must be in (0, 0.99), got {coverage!r}")
    if not (isinstance(radius_classes, int) and radius_classes >= 1):
        raise ValueError(f"radius_classes must be a whole number >= 1, got {radius_classes!r}")
    mean_area = math.pi * (r_lo * r_lo + r_lo * r_hi + r_hi * r_hi) / 3.0
    density = -math.log(1.0 - float(coverage)) / mean_area  # Boolean model: covered = 1 - exp(-density * E[area])
    n = int(gen.poisson(density * ny * nx))
    radii = gen.uniform(r_lo, r_hi, n)
    ys = gen.uniform(0.0, ny, n)
    xs = gen.uniform(0.0, nx, n)
    edges = np.linspace(r_lo, r_hi, radius_classes + 1)
    klass = np.clip(np.searchsorted(edges, radii, side="right") - 1, 0, radius_classes - 1)
    # the disc kernel's distances from texel (0, 0) on the torus
    dy = np.minimum(np.arange(ny), ny - np.arange(ny)).astype(np.float32)[:, None]
    dx = np.minimum(np.arange(nx), nx - np.arange(nx)).astype(np.float32)[None, :]
    dist = np.sqrt(dy * dy + dx * dx)
    total = np.zeros((ny, nx // 2 + 1), np.complex64)
    for k in range(radius_classes):
        sel = klass == k
        if not sel.any():
            continue
        r_k = np.float32(math.sqrt(float(np.mean(radii[sel] ** 2))))
        disc = np.clip(r_k + np.float32(0.5) - dist, 0.0, 1.0)
        total += np.fft.rfft2(_splat(ys[sel], xs[sel], ny, nx)) * np.fft.rfft2(disc)
    out = np.fft.irfft2(total, s=(ny, nx)).astype(np.float32)
    np.clip(out, 0.0, 1.0, out=out)
    return out


def _splat(ys: np.ndarray, xs: np.ndarray, ny: int, nx: int) -> NDArray[np.float32]:
    """Unit impulses at fractional positions, spread bilinearly over four texels, wrapped."""
    iy = np.floor(ys).astype(np.int64)
    ix = np.floor(xs).astype(np.int64)
    fy = ys - iy
    fx = xs - ix
    acc = np.zeros(ny * nx, np.float64)
    for oy, wy in ((0, 1.0 - fy), (1, fy)):
        for ox, wx in ((0, 1.0 - fx), (1, fx)):
            idx = ((iy + oy) % ny) * nx + (ix + ox) % nx
            acc += np.bincount(idx, weights=wy * wx, minlength=ny * nx)
    return acc.reshape(ny, nx).astype(np.float32)


def grass(
    rng: np.random.Generator | int,
    shape: tuple[int, int],
    *,
    blade_length: float = 12.0,
    blade_width: float = 1.0,
    orientation_deg: float | None = None,
    spread_deg: float = 180.0,
    orientations: int = 6,
    patch: float | None = None,
    mean: float = 0.5,
    rms: float = 0.15,
) -> FloatTile:
    """Oriented noise like grass seen from above, periodic, (ny, nx) float32 in [0, 1].

    White noise blurred by an anisotropic Gaussian (standard deviations ``blade_length``
    along the blade and ``blade_width`` across, texels) at ``orientations`` angles spread over
    ``spread_deg`` around ``orientation_deg`` (degrees from +x; None: drawn from ``rng``), each
    normalised to unit variance and blended by smooth random weights with patches about
    ``patch`` texels across (None: four blade lengths), so each patch leans mostly one way."""
    gen = _rng(rng)
    ny, nx = _shape(shape)
    length = _positive("blade_length", blade_length)
    width = _positive("blade_width", blade_width)
    if not (isinstance(orientations, int) and orientations >= 1):
        raise ValueError(f"orientations must be a whole number >= 1, got {orientations!r}")
    if not (math.isfinite(spread_deg) and 0.0 <= spread_deg <= 180.0):
        raise ValueError(f"spread_deg must be in [0, 180], got {spread_deg!r}")
    patch_t = 4.0 * length if patch is None else _positive("patch", patch)
    centre = float(gen.uniform(0.0, 180.0)) if orientation_deg is None else float(orientation_deg)
    if not math.isfinite(centre):
        raise ValueError(f"orientation_deg must be finite or None, got {orientation_deg!r}")
    fy, fx = _frequencies(ny, nx)
    base = np.fft.rfft2(gen.standard_normal((ny, nx), dtype=np.float32))
    lowpass = np.exp(np.float32(-2.0 * math.pi**2 * (patch_t / 2.0) ** 2) * (fy * fy + fx * fx))
    blended = np.zeros((ny, nx), np.float32)
    total = np.zeros((ny, nx), np.float32)
    for k in range(orientations):
        theta = math.radians(centre + spread_deg * ((k + 0.5) / orientations - 0.5))
        c, s = np.float32(math.cos(theta)), np.float32(math.sin(theta))
        f_along = fx * c + fy * s
        f_across = fy * c - fx * s
        g = np.exp(np.float32(-2.0 * math.pi**2) * (np.float32(length**2) * f_along**2 + np.float32(width**2) * f_across**2))
        field = np.fft.irfft2(base * g, s=(ny, nx)).astype(np.float32)
        field /= np.float32(max(float(field.std()), 1e-12))
        logit = np.fft.irfft2(np.fft.rfft2(gen.standard_normal((ny, nx), dtype=np.float32)) * lowpass, s=(ny, nx))
        logit = (logit * (3.0 / max(float(logit.std()), 1e-12))).astype(np.float32)  # 3: sharpness of the patches' edges
        w = np.exp(logit)  # softmax weights (|logit| stays far below float32's exp overflow at 88)
        blended += w * field
        total += w
    blended /= total
    return _standardised(blended, mean, rms)


def gravel(
    rng: np.random.Generator | int,
    shape: tuple[int, int],
    *,
    stone: float = 10.0,
    gap: float = 1.0,
    shading: float = 0.4,
    gap_value: float = 0.08,
) -> FloatTile:
    """Stones (cellular noise on a jittered grid of ``stone``-texel cells) with dark gaps,
    periodic, (ny, nx) float32 in [0, 1]; see the module docstring."""
    gen = _rng(rng)
    ny, nx = _shape(shape)
    stone = _positive("stone", stone, 1.999)
    if stone > min(ny, nx) / 2:
        raise ValueError(f"stone ({stone:g}) must be at most half the tile ({min(ny, nx) / 2:g} texels)")
    if not (math.isfinite(gap) and 0.0 <= gap < stone / 2):
        raise ValueError(f"gap must be in [0, stone / 2), got {gap!r}")
    if not (math.isfinite(shading) and 0.0 <= shading <= 1.0):
        raise ValueError(f"shading must be in [0, 1], got {shading!r}")
    if not (math.isfinite(gap_value) and 0.0 <= gap_value <= 1.0):
        raise ValueError(f"gap_value must be in [0, 1], got {gap_value!r}")
    cy, cx = max(2, round(ny / stone)), max(2, round(nx / stone))
    sy, sx = ny / cy, nx / cx
    jy = gen.random((cy, cx))
    jx = gen.random((cy, cx))
    grey = gen.uniform(0.35, 1.0, (cy, cx)).astype(np.float32)
    x = np.arange(nx, dtype=np.float64) + 0.5
    ix = np.minimum((x / sx).astype(np.int64), cx - 1)
    out = np.empty((ny, nx), np.float32)
    for r0 in range(0, ny, GRAVEL_BLOCK_ROWS):  # in blocks of rows, to keep the scratch arrays small
        y = np.arange(r0, min(ny, r0 + GRAVEL_BLOCK_ROWS), dtype=np.float64) + 0.5
        iy = np.minimum((y / sy).astype(np.int64), cy - 1)
        d1 = np.full((y.size, nx), np.inf, np.float32)
        d2 = np.full((y.size, nx), np.inf, np.float32)
        owner = np.zeros((y.size, nx), np.int64)
        for oy in (-1, 0, 1):
            cell_y = iy + oy  # unwrapped cell row of each texel row's neighbour
            wy = cell_y % cy
            for ox in (-1, 0, 1):
                cell_x = ix + ox
                wx = cell_x % cx
                py = (cell_y[:, None] + jy[wy][:, wx]) * sy  # that neighbour's centre, unwrapped
                px = (cell_x[None, :] + jx[wy][:, wx]) * sx
                d = np.sqrt((py - y[:, None]) ** 2 + (px - x[None, :]) ** 2).astype(np.float32)
                nearer = d < d1
                d2 = np.where(nearer, d1, np.minimum(d2, d))
                owner = np.where(nearer, wy[:, None] * cx + wx[None, :], owner)
                d1 = np.where(nearer, d, d1)
        rim = np.float32(2.0) * d1 / np.maximum(d1 + d2, np.float32(1e-6))  # 0 at a stone's centre, 1 on its border
        value = grey.ravel()[owner] * (np.float32(1.0) - np.float32(shading) * rim * rim)
        edge = (d2 - d1) * np.float32(0.5)  # about the distance to the border between two stones
        mask = np.clip(edge - np.float32(gap / 2.0) + np.float32(0.5), 0.0, 1.0)
        out[r0 : r0 + y.size] = np.float32(gap_value) + mask * (value - np.float32(gap_value))
    np.clip(out, 0.0, 1.0, out=out)
    return out


PATTERNS = {"pink": pink_noise, "dots": random_dots, "grass": grass, "gravel": gravel}


def generate(pattern: str, rng: np.random.Generator | int, shape: tuple[int, int], **params: float) -> FloatTile:
    """A tile of the named pattern (``PATTERNS``); unknown names raise ValueError listing them."""
    try:
        make = PATTERNS[pattern]
    except KeyError:
        raise ValueError(f"unknown natural texture pattern {pattern!r}; available: {', '.join(PATTERNS)}") from None
    return make(rng, shape, **params)  # type: ignore[operator]


def radial_power_spectrum(tile: np.ndarray, bins: int = 32) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(f, P): the tile's power summed over annuli of log-spaced radial frequency ``f``
    (cycles per texel, from the fundamental to Nyquist), mean removed. Pink noise (amplitude
    ``f^-1``) gives ``P ~ f^-1``: a slope of -1 on log-log axes."""
    a = np.asarray(tile, np.float64)
    if a.ndim != 2:
        raise ValueError(f"tile must be 2-D, got shape {a.shape}")
    ny, nx = a.shape
    power = np.abs(np.fft.fft2(a - a.mean())) ** 2
    fy = np.fft.fftfreq(ny)[:, None]
    fx = np.fft.fftfreq(nx)[None, :]
    f = np.sqrt(fy * fy + fx * fx).ravel()
    edges = np.geomspace(1.0 / max(ny, nx), 0.5, bins + 1)
    idx = np.searchsorted(edges, f, side="right") - 1
    ok = (idx >= 0) & (idx < bins)
    total = np.bincount(idx[ok], weights=power.ravel()[ok], minlength=bins)
    centres = np.sqrt(edges[:-1] * edges[1:])
    width = np.diff(edges)
    return centres, total / width  # per unit frequency, so the slope does not depend on the bins
