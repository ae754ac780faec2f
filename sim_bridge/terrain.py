"""Terrain height profiles along the flight direction.

The ground height depends on the along-track coordinate ``x`` only (it is constant across
``y``), which is what lets the camera ray-cast once per image row. Every profile is sampled
once, at construction, on a regular grid from ``X_START_M`` to ``length_m``; heights between
samples are the exact linear interpolation of the samples, and beyond either end the end
value holds. All heights are metres above the datum ``z = 0`` (the flat base).

Kinds:

* ``flat``: height 0 everywhere.
* ``hills``: flat for ``lead_in_m``, then the sinusoid ``A sin(k (x - lead_in) + phase)``
  with the seed choosing the phase. Its amplitude is faded in by a smoothstep over the first
  wavelength, so the profile leaves the flat lead-in at height 0 with zero slope; from one
  wavelength past the lead-in on it is the plain sinusoid (peak-to-peak ``2 A``, period
  ``wavelength_m``).
* ``mountain``: flat for ``lead_in_m``, then a seeded sum of smooth compact bumps
  ``a (1 - u^2)^3`` (twice differentiable) of random heights and widths, peaks about
  ``2 feature_length_m`` apart, scaled so the highest point is exactly ``peak_height_m``
  above the base. Heights never go below the base.
* ``file``: a CSV with the header ``distance_m,height_m`` (distance along x, metres),
  linearly interpolated onto the grid; kinks between file points that fall between grid
  samples are rounded off within one ``sample_m``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar, overload

import numpy as np
from numpy.typing import NDArray

from avdm_common.configio import require
from avdm_common.errors import ConfigError

X_START_M = -20.0  # the profile starts this far behind the origin
MAX_SAMPLES = 20_000_000  # a profile finer or longer than this is a config mistake
MAX_HEIGHT_M = 10_000.0  # |height| (and distance, file profiles) beyond this is a mistake, and overflows the physics
CSV_HEADER = ("distance_m", "height_m")

E = TypeVar("E", bound=enum.Enum)


def coerce_enum(cls: type[E], value: object, key: str) -> E:
    """``value`` as a member of ``cls`` (members and their string values are accepted)."""
    try:
        return cls(value)
    except ValueError:
        raise ConfigError(f"{key}: must be one of {[m.value for m in cls]}, got {value!r}") from None


class TerrainKind(enum.StrEnum):
    FLAT = "flat"
    HILLS = "hills"
    MOUNTAIN = "mountain"
    FILE = "file"


@dataclass(frozen=True)
class TerrainConfig:
    """The ground under the flight path; height varies along x only."""

    kind: TerrainKind = TerrainKind.FLAT
    lead_in_m: float = 8.0  # flat ground before the first feature (the controller calibrates over it)
    length_m: float = 400.0  # profile extends from x = -20 m to length_m (beyond: hold the end value)
    amplitude_m: float = 0.25  # hills: half of peak-to-peak
    wavelength_m: float = 8.0  # hills: period
    peak_height_m: float = 1.0  # mountain: the highest peak above the base
    feature_length_m: float = 5.0  # mountain: typical distance between peaks and valleys
    file: Path | None = None  # kind file: CSV with header distance_m,height_m, linearly interpolated
    sample_m: float = 0.01  # resolution of the sampled profile

    def __post_init__(self) -> None:
        def finite(name: str) -> float:
            value = float(getattr(self, name))
            require(math.isfinite(value), name, f"must be a finite number, got {value}")
            return value

        object.__setattr__(self, "kind", coerce_enum(TerrainKind, self.kind, "kind"))
        if isinstance(self.file, str):
            object.__setattr__(self, "file", Path(self.file))
        require(finite("lead_in_m") >= 0, "lead_in_m", f"must be >= 0, got {self.lead_in_m}")
        require(finite("length_m") > max(0.0, self.lead_in_m), "length_m", f"must be > lead_in_m and > 0, got {self.length_m}")
        require(
            0 <= finite("amplitude_m") <= MAX_HEIGHT_M, "amplitude_m", f"must be in [0, {MAX_HEIGHT_M:g}], got {self.amplitude_m}"
        )
        require(finite("wavelength_m") > 0, "wavelength_m", f"must be > 0, got {self.wavelength_m}")
        require(0 <= finite("peak_height_m") <= MAX_HEIGHT_M, "peak_height_m",
                f"must be in [0, {MAX_HEIGHT_M:g}], got {self.peak_height_m}")  # fmt: skip
        require(finite("feature_length_m") > 0, "feature_length_m", f"must be > 0, got {self.feature_length_m}")
        require(finite("sample_m") > 0, "sample_m", f"must be > 0, got {self.sample_m}")
        n = (self.length_m - X_START_M) / self.sample_m
        require(n <= MAX_SAMPLES, "sample_m", f"gives {n:.3g} samples over the profile (at most {MAX_SAMPLES:,})")
        if self.kind is TerrainKind.FILE:
            require(self.file is not None, "file", "is required for kind: file")
        else:
            require(self.file is None, "file", f"is only used with kind: file (kind is {self.kind.value})")


class Terrain:
    """A sampled height profile h(x) in metres above the datum; see the module docstring."""

    def __init__(self, config: TerrainConfig, seed: int = 0, base_dir: Path | None = None) -> None:
        self.config = config
        n = round((config.length_m - X_START_M) / config.sample_m) + 1
        self.x0_m = X_START_M
        self.dx_m = (config.length_m - X_START_M) / (n - 1)
        xs_m = self.x0_m + self.dx_m * np.arange(n, dtype=np.float64)
        self.heights_m: NDArray[np.float64] = _PROFILES[config.kind](config, xs_m, seed, base_dir)  # (n,)
        self.heights_m.setflags(write=False)
        self._heights_list: list[float] = self.heights_m.tolist()  # fast scalar lookups
        self._last_u = float(n - 1)  # the scalar path's clip bound and last interval, as Python numbers
        self._last_i = n - 2
        self.max_slope = float(np.max(np.abs(np.diff(self.heights_m)))) / self.dx_m
        self.min_height_m = float(self.heights_m.min())
        self.max_height_m = float(self.heights_m.max())

    @overload
    def height_m(self, x_m: float) -> float: ...
    @overload
    def height_m(self, x_m: np.ndarray) -> np.ndarray: ...
    def height_m(self, x_m: float | np.ndarray) -> float | np.ndarray:
        """Ground height at x: linear interpolation of the samples, end values held beyond."""
        if isinstance(x_m, (float, int)) or np.ndim(x_m) == 0:
            # The per-physics-step case: Python floats (np.float64 is one), no numpy calls.
            # The same operations as the array path below, so the same bits.
            u = min(max((float(x_m) - self.x0_m) / self.dx_m, 0.0), self._last_u)
            i = min(int(u), self._last_i)
            heights = self._heights_list
            h0 = heights[i]
            return h0 + (u - i) * (heights[i + 1] - h0)
        last = self.heights_m.size - 1
        ua = np.clip((np.asarray(x_m, np.float64) - self.x0_m) / self.dx_m, 0.0, last)
        ia = np.minimum(ua.astype(np.int64), last - 1)
        h = self.heights_m
        return h[ia] + (ua - ia) * (h[ia + 1] - h[ia])


def _flat(config: TerrainConfig, xs: np.ndarray, seed: int, base_dir: Path | None) -> np.ndarray:
    return np.zeros_like(xs)


def _hills(config: TerrainConfig, xs: np.ndarray, seed: int, base_dir: Path | None) -> np.ndarray:
    phase = np.random.default_rng(seed).uniform(0.0, 2.0 * math.pi)
    s = xs - config.lead_in_m
    ramp = np.clip(s / config.wavelength_m, 0.0, 1.0)
    ramp = ramp * ramp * (3.0 - 2.0 * ramp)  # smoothstep: 0 with zero slope at the lead-in's end
    return config.amplitude_m * ramp * np.sin(2.0 * math.pi * s / config.wavelength_m + phase)


def _mountain(config: TerrainConfig, xs: np.ndarray, seed: int, base_dir: Path | None) -> np.ndarray:
    rng = np.random.default_rng(seed)
    fl = config.feature_length_m
    h = np.zeros_like(xs)
    half_w = fl * rng.uniform(0.9, 1.6)
    centre = config.lead_in_m + half_w  # the first bump starts where the lead-in ends
    while centre - half_w < config.length_m:
        a = rng.uniform(0.3, 1.0)
        lo, hi = np.searchsorted(xs, [centre - half_w, centre + half_w])
        u = (xs[lo:hi] - centre) / half_w
        h[lo:hi] += a * np.maximum(1.0 - u * u, 0.0) ** 3
        next_w = fl * rng.uniform(0.9, 1.6)
        centre += rng.uniform(1.4, 2.6) * fl  # neighbours overlap: valleys between peaks are irregular
        centre = max(centre, config.lead_in_m + next_w)
        half_w = next_w
    top = h.max()
    return h * (config.peak_height_m / top) if top > 0 else h


def _file(config: TerrainConfig, xs: np.ndarray, seed: int, base_dir: Path | None) -> np.ndarray:
    assert config.file is not None  # checked by TerrainConfig
    path = config.file if config.file.is_absolute() or base_dir is None else base_dir / config.file
    distance, height = read_profile_csv(path)
    return np.interp(xs, distance, height)


def read_profile_csv(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(distance_m, height_m) from a CSV with that exact header; errors name file and line."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise ConfigError(f"file: {path}: file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"file: {path}: cannot read ({exc})") from None
    lines = text.splitlines()
    if not lines or tuple(f.strip() for f in lines[0].split(",")) != CSV_HEADER:
        got = lines[0].strip() if lines else "an empty file"
        raise ConfigError(f"file: {path}: line 1: the header must be exactly 'distance_m,height_m', got {got!r}")
    distance: list[float] = []
    height: list[float] = []
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        fields = line.split(",")
        if len(fields) != 2:
            raise ConfigError(f"file: {path}: line {number}: expected 2 values, got {len(fields)}")
        values = []
        for name, field in zip(CSV_HEADER, fields, strict=True):
            try:
                value = float(field)
            except ValueError:
                raise ConfigError(f"file: {path}: line {number}: {name} is not a number: {field.strip()!r}") from None
            if not math.isfinite(value):
                raise ConfigError(f"file: {path}: line {number}: {name} must be finite, got {field.strip()!r}")
            if name == "height_m" and abs(value) > MAX_HEIGHT_M:
                raise ConfigError(f"file: {path}: line {number}: height_m must be within +-{MAX_HEIGHT_M:g} m, got {value:g}")
            values.append(value)
        if distance and values[0] <= distance[-1]:
            raise ConfigError(
                f"file: {path}: line {number}: distance_m must increase (sorted, no repeats): {values[0]} after {distance[-1]}"
            )
        distance.append(values[0])
        height.append(values[1])
    if len(distance) < 2:
        raise ConfigError(f"file: {path}: needs at least 2 data rows, got {len(distance)}")
    return np.asarray(distance), np.asarray(height)


_PROFILES = {
    TerrainKind.FLAT: _flat,
    TerrainKind.HILLS: _hills,
    TerrainKind.MOUNTAIN: _mountain,
    TerrainKind.FILE: _file,
}
