"""The vehicle's downward camera, rendered over the terrain and its ground texture.

World frame: x forward (the flight direction), y right, z up, metres. The vehicle flies
along +x without roll or yaw; the camera looks straight down, its optical axis tilted
forward by ``tilt_deg`` about the y axis. Image rows lie along the flight direction, row 0
(the top) looking forward, so ground features move toward increasing row index as the
vehicle flies on; column 0 looks left (-y). ``altitude_m`` is the camera's height above the
datum z = 0 (the terrain's flat base), not above the ground below it.

Rays. Equiangular: pixel (r, c) has along-track angle ``theta = (r_c - r) pitch`` and
cross-track angle ``psi = (c - c_c) pitch`` (``r_c = (rows - 1) / 2``), direction
``R_tilt (cos psi sin theta, sin psi, -cos psi cos theta)``. Pinhole: the ray through the
point ``(u, v) = ((r_c - r) p, (c - c_c) p)`` of an image plane at unit distance,
``p = 2 tan(fov / 2) / rows``. Both are scaled so that the x and z parts depend on the row
only (equiangular: ``(sin theta, tan psi, -cos theta)``), so one ray cast per row finds the
ground x and the distance ``t``; the column then sees ``y = y0 + t tan_psi``.

Acceptance. Each pixel integrates a Gaussian of FWHM ``acceptance_deg`` centred on its axis
(not truncated at the pixel edge: to 3 sigma), by weighting ``supersample^2`` sub-samples per
pixel on a grid extended beyond the image edge by the kernel's reach. The Gaussian is exact
in angle for the equiangular eye; for the pinhole its width in pixels follows each row's and
each column's local angular pitch (exact on the image axes, separable off them).

Rays that miss the ground see ``SKY_INTENSITY``. Frames are ``clip(floor(255 (I + n) +
0.5), 0, 255)`` with Gaussian noise ``n`` of std ``noise_std`` that is a pure function of
(camera seed, frame index, pixel). A Camera holds scratch buffers: one per thread.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from avdm_common import camera as geometry
from avdm_common.configio import require
from avdm_common.errors import ConfigError
from sim_bridge import render_kernels as rk
from sim_bridge.terrain import Terrain, coerce_enum
from sim_bridge.textures import GroundTexture

SKY_INTENSITY = 0.9  # what rays above the horizon see
FWHM_PER_SIGMA = 2.0 * math.sqrt(2.0 * math.log(2.0))
KERNEL_SIGMAS = 3.0  # the acceptance Gaussian is integrated to this many sigma
MAX_SUPERSAMPLE = 8
MAX_ACCEPTANCE_PITCHES = 8.0
MAX_CROSS_DEG = 88.0  # the sampled cross-track field must stay inside +-this
LINE_SPAN = 8  # texels per sub-column the per-row blended line holds; rows spread wider are looked up directly


class Projection(enum.StrEnum):
    EQUIANGULAR = geometry.EQUIANGULAR
    PINHOLE = geometry.PINHOLE


@dataclass(frozen=True)
class CameraConfig:
    """The downward camera; see the module docstring for the geometry."""

    rows: int = geometry.DEFAULT_ROWS  # image rows lie along the flight direction; row 0 (image top) looks forward
    cols: int = geometry.DEFAULT_COLS  # col 0 is to the left (-y), increasing to the right (+y)
    projection: Projection = Projection.EQUIANGULAR
    pixel_pitch_deg: float = geometry.DEFAULT_PIXEL_PITCH_DEG  # equiangular: constant degrees per pixel in both axes (like an insect eye)
    fov_deg: float = geometry.DEFAULT_FOV_DEG  # pinhole: field of view across the rows (square pixels)
    frame_rate_hz: float = geometry.DEFAULT_FRAME_RATE_HZ
    tilt_deg: float = 0.0  # optical axis tilted forward from straight down (pitch only)
    acceptance_deg: float | None = None  # Gaussian FWHM; None: the pixel pitch; 0: point sampling
    supersample: int = 3  # sub-samples per pixel per axis integrating the acceptance function
    noise_std: float = 0.01  # Gaussian sensor noise, intensity units (0: none)

    def __post_init__(self) -> None:
        object.__setattr__(self, "projection", coerce_enum(Projection, self.projection, "projection"))
        for name in ("rows", "cols", "supersample"):
            value = getattr(self, name)
            require(isinstance(value, int) and not isinstance(value, bool), name, f"must be a whole number, got {value!r}")
        for name in ("pixel_pitch_deg", "fov_deg", "frame_rate_hz", "tilt_deg", "noise_std", "acceptance_deg"):
            value = getattr(self, name)
            if value is None and name == "acceptance_deg":
                continue
            require(
                isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value),
                name,
                f"must be a finite number, got {value!r}",
            )
        require(self.rows >= 1, "rows", f"must be >= 1, got {self.rows}")
        require(self.cols >= 1, "cols", f"must be >= 1, got {self.cols}")
        require(self.pixel_pitch_deg > 0, "pixel_pitch_deg", f"must be > 0, got {self.pixel_pitch_deg}")
        require(0 < self.fov_deg < 170, "fov_deg", f"must be in (0, 170), got {self.fov_deg}")
        require(self.frame_rate_hz > 0, "frame_rate_hz", f"must be > 0, got {self.frame_rate_hz}")
        require(-90 < self.tilt_deg < 90, "tilt_deg", f"must be in (-90, 90), got {self.tilt_deg}")
        require(
            1 <= self.supersample <= MAX_SUPERSAMPLE, "supersample", f"must be in 1..{MAX_SUPERSAMPLE}, got {self.supersample}"
        )
        require(0 <= self.noise_std <= 1, "noise_std", f"must be in [0, 1], got {self.noise_std}")
        pitch = self.effective_pixel_pitch_deg
        if self.acceptance_deg is not None:
            require(
                0 <= self.acceptance_deg <= MAX_ACCEPTANCE_PITCHES * pitch,
                "acceptance_deg",
                f"must be in [0, {MAX_ACCEPTANCE_PITCHES:g} pixel pitches = {MAX_ACCEPTANCE_PITCHES * pitch:.3g}], got {self.acceptance_deg}",
            )
        if self.projection is Projection.EQUIANGULAR:
            require(
                self.rows * self.pixel_pitch_deg <= 180,
                "pixel_pitch_deg",
                f"rows * pixel_pitch_deg must be <= 180 deg, got {self.rows * self.pixel_pitch_deg:g}",
            )
            reach = self.cols / 2 * pitch + KERNEL_SIGMAS * self.effective_acceptance_deg / FWHM_PER_SIGMA + pitch
            require(
                reach < MAX_CROSS_DEG,
                "cols",
                f"the sampled cross-track field reaches {reach:.1f} deg (cols * pixel_pitch_deg / 2 plus the acceptance margin); "
                f"it must stay below {MAX_CROSS_DEG:g}",
            )

    @property
    def effective_pixel_pitch_deg(self) -> float:
        """Degrees per pixel along the rows: the pitch, or the pinhole's mean fov / rows."""
        return geometry.effective_pixel_pitch_deg(self.projection, self.pixel_pitch_deg, self.fov_deg, self.rows)

    @property
    def geometry(self) -> geometry.CameraGeometry:
        """What the companion knows of this camera (the same as it reads from the scenario file)."""
        return geometry.CameraGeometry(self.rows, self.cols, self.effective_pixel_pitch_deg, self.frame_rate_hz)

    @property
    def effective_acceptance_deg(self) -> float:
        """The acceptance FWHM actually used (None means one pixel pitch)."""
        return self.effective_pixel_pitch_deg if self.acceptance_deg is None else float(self.acceptance_deg)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.rows, self.cols)


@dataclass(frozen=True)
class SamplingGrid:
    """Ray directions of every sub-sample row and column and the acceptance weights."""

    supersample: int  # s: sub-samples per pixel per axis (1 for point sampling)
    dir_x: NDArray[np.float64]  # (Q,) x part of each sub-row's ray, scaled so it holds for every column
    dir_z_down: NDArray[np.float64]  # (Q,) downward z part
    tan_psi: NDArray[np.float32]  # (NC,) y part of each sub-column's ray, stored by column phase
    w_rows: NDArray[np.float32]  # (rows, T) weights of sub-rows r s .. r s + T - 1 for pixel row r
    w_cols_t: NDArray[np.float32]  # (T, cols) weights of sub-columns c s + j for pixel column c
    centre_dir_x: NDArray[np.float64]  # (rows,) the pixel rows' centre rays
    centre_dir_z_down: NDArray[np.float64]


def sampling_grid(config: CameraConfig) -> SamplingGrid:
    """Sub-sample rays and weights for a camera config (see the module docstring)."""
    rows, cols = config.shape
    acceptance = config.effective_acceptance_deg
    s = config.supersample if acceptance > 0 else 1
    tilt = math.radians(config.tilt_deg)
    r_c, c_c = (rows - 1) / 2.0, (cols - 1) / 2.0
    sigma_rad = math.radians(acceptance) / FWHM_PER_SIGMA
    if config.projection is Projection.EQUIANGULAR:
        pitch = math.radians(config.pixel_pitch_deg)
        sigma_r = np.full(rows, sigma_rad / pitch)
        sigma_c = np.full(cols, sigma_rad / pitch)
    else:
        pitch = 2.0 * math.tan(math.radians(config.fov_deg) / 2.0) / rows  # on the unit image plane
        u = (r_c - np.arange(rows)) * pitch
        v = (np.arange(cols) - c_c) * pitch
        sigma_r = sigma_rad * (1.0 + u * u) / pitch  # the local angular pitch is pitch / (1 + u^2)
        sigma_c = sigma_rad * (1.0 + v * v) / pitch
    reach = KERNEL_SIGMAS * max(float(sigma_r.max()), float(sigma_c.max()))
    ext = max(0, math.ceil(reach - (s - 1) / (2.0 * s) - 1e-9)) if acceptance > 0 else 0  # pixels beyond each edge
    taps = (2 * ext + 1) * s
    offsets = (np.arange(taps) - ext * s - (s - 1) / 2.0) / s  # sub-sample minus pixel centre, in pixels
    sub_rows = (np.arange(rows * s + 2 * ext * s) - ext * s - (s - 1) / 2.0) / s  # pixel-unit positions
    sub_cols = (np.arange(cols * s + 2 * ext * s) - ext * s - (s - 1) / 2.0) / s

    def rays(pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if config.projection is Projection.EQUIANGULAR:
            theta = (r_c - pos) * pitch + tilt
            return np.sin(theta), np.cos(theta)
        u = (r_c - pos) * pitch
        return u * math.cos(tilt) + math.sin(tilt), math.cos(tilt) - u * math.sin(tilt)

    dir_x, dir_z = rays(sub_rows)
    cx, cz = rays(np.arange(rows, dtype=np.float64))
    if config.projection is Projection.EQUIANGULAR:
        tan_psi = np.tan((sub_cols - c_c) * pitch)
    else:
        tan_psi = (sub_cols - c_c) * pitch
    m = cols + 2 * ext
    by_phase = tan_psi.reshape(m, s).T.reshape(-1)  # sub-column m s + k at k M + m

    def weights(sigma: np.ndarray) -> np.ndarray:
        if acceptance == 0:
            return np.ones((sigma.size, 1))
        w = np.exp(-0.5 * (offsets[None, :] / sigma[:, None]) ** 2)
        return w / w.sum(axis=1, keepdims=True)

    return SamplingGrid(
        supersample=s,
        dir_x=np.ascontiguousarray(dir_x),
        dir_z_down=np.ascontiguousarray(dir_z),
        tan_psi=np.ascontiguousarray(by_phase, dtype=np.float32),
        w_rows=np.ascontiguousarray(weights(sigma_r), dtype=np.float32),
        w_cols_t=np.ascontiguousarray(weights(sigma_c).T, dtype=np.float32),
        centre_dir_x=np.ascontiguousarray(cx),
        centre_dir_z_down=np.ascontiguousarray(cz),
    )


class Camera:
    """Renders the camera's frames over a terrain and ground texture."""

    def __init__(self, config: CameraConfig, terrain: Terrain, texture: GroundTexture, seed: int = 0) -> None:
        if not isinstance(seed, int) or isinstance(seed, bool):
            raise ConfigError(f"seed: must be a whole number, got {seed!r}")
        self.config = config
        self.terrain = terrain
        self.texture = texture
        self.seed = seed
        self.grid = sampling_grid(config)
        g = self.grid
        self._seed_u64 = np.uint64(seed & 0xFFFF_FFFF_FFFF_FFFF)
        self._heights = np.ascontiguousarray(terrain.heights_m, dtype=np.float64)
        self._params = np.zeros(rk.N_PARAMS, np.float64)
        p = self._params
        p[rk.P_HX0] = terrain.x0_m
        p[rk.P_INV_DX] = 1.0 / terrain.dx_m
        p[rk.P_H_MAX] = terrain.max_height_m
        p[rk.P_SLOPE] = terrain.max_slope * (1.0 + 1e-9)
        p[rk.P_ORIGIN_X] = texture.origin_x_m
        p[rk.P_ORIGIN_Y] = texture.origin_y_m
        p[rk.P_INV_TX] = 1.0 / texture.texel_m
        p[rk.P_INV_TY] = 1.0 / texture.texel_y_m
        p[rk.P_SKY] = SKY_INTENSITY
        p[rk.P_NOISE_STD] = config.noise_std
        p[rk.P_TP_MIN] = float(g.tan_psi.min())
        p[rk.P_TP_MAX] = float(g.tan_psi.max())
        p[rk.P_TY] = texture.shape[0]
        self._t_rows = np.empty(g.dir_x.size, np.float64)
        self._sub = np.empty((g.dir_x.size, g.tan_psi.size), np.float32)
        self._acc = np.empty(g.tan_psi.size, np.float32)
        self._img = np.empty(config.shape, np.float32)
        self._line = np.zeros(max(LINE_SPAN * g.tan_psi.size, g.dir_x.size) + 8, np.float32)
        self._tp_rel = (g.tan_psi - np.float32(p[rk.P_TP_MIN])).astype(np.float32)
        self._tp_rel[self._tp_rel < 0] = 0.0
        self._noise = np.empty(config.rows * config.cols, np.float32)
        self._work = np.empty((5, (config.rows * config.cols + 1) // 2), np.float32)
        self._no_output = np.empty((0, 0), np.uint8)

    def render(self, x_m: float, y_m: float, altitude_m: float, frame_index: int) -> NDArray[np.uint8]:
        """One frame (rows, cols) uint8 with sensor noise, from the camera at (x, y, altitude)."""
        if frame_index < 0:
            raise ValueError(f"frame_index must be >= 0, got {frame_index}")
        out = np.empty(self.config.shape, np.uint8)
        self._render(x_m, y_m, altitude_m, frame_index, out)
        return out

    def render_intensity(self, x_m: float, y_m: float, altitude_m: float) -> NDArray[np.float32]:
        """The noise-free intensity image (rows, cols) float32, [0, 1]."""
        self._render(x_m, y_m, altitude_m, 0, self._no_output)
        return self._img.copy()

    def ground_x_m(self, x_m: float, altitude_m: float) -> NDArray[np.float64]:
        """(rows,) ground x that each pixel row's centre ray meets; NaN where it sees sky."""
        t = np.empty(self.config.rows, np.float64)
        p = self._params
        rk.cast_rows(
            float(x_m),
            float(altitude_m),
            self.grid.centre_dir_x,
            self.grid.centre_dir_z_down,
            self._heights,
            p[rk.P_HX0],
            p[rk.P_INV_DX],
            p[rk.P_H_MAX],
            p[rk.P_SLOPE],
            t,
        )
        return np.where(t < 0, np.nan, x_m + t * self.grid.centre_dir_x)

    def _render(self, x_m: float, y_m: float, altitude_m: float, frame_index: int, out: np.ndarray) -> None:
        p = self._params
        p[rk.P_X0] = x_m
        p[rk.P_Y0] = y_m
        p[rk.P_Z0] = altitude_m
        g = self.grid
        rk.render_frame(
            p,
            g.dir_x,
            g.dir_z_down,
            self._tp_rel,
            self._heights,
            self.texture.texels_padded,
            g.supersample,
            g.w_rows,
            g.w_cols_t,
            self._t_rows,
            self._line,
            self._sub,
            self._acc,
            self._img,
            self._seed_u64,
            np.uint64(frame_index),
            self._noise,
            self._work,
            out,
        )
