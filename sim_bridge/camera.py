"""The vehicle's downward camera, rendered over the terrain and its ground texture.

World frame: x forward (north, the flight direction, the terrain's x axis), y right (east),
z up, metres: the NED frame of the vehicle with z flipped. ``altitude_m`` is the camera's
height above the datum z = 0 (the terrain's flat base), not above the ground below it.

Camera frame and mounting. The level camera looks straight down, image rows along the
flight direction, row 0 (the top) looking forward, column 0 looking left (-y); so ground
features move toward increasing row index as the vehicle flies on. On its mount the camera
has the attitude ``tilt_deg`` (pitch: the optical axis turned forward from straight down)
and ``mount_roll_deg`` (roll: turned to the left, i.e. the right side down, about the camera's
forward axis) relative to the body, as ZYX Euler angles with yaw 0: ``R_body_cam =
Ry(tilt) Rx(mount_roll)``, the convention of the vehicle's attitude (roll_rad positive right
side down, pitch_rad positive nose up, FRD body). ``mount: body`` (the default) fixes the
camera to the body, which has the vehicle's pitch and roll (``R_world_cam = Ry(pitch)
Rx(roll) R_body_cam``); ``mount: gimbal`` keeps it level whatever the vehicle does (the
render ignores the vehicle's pitch and roll; the mount angles still apply). Yaw is always 0:
in SITL the course is along the terrain's x axis, and the rendering's one-ray-cast-per-row
needs the image rows along it.

Pitch is exact: it turns every row's ray about the y axis, so the ray of row r is at
``theta_r + tilt + pitch`` from the nadir (equiangular: ``theta_r = (r_c - r) pitch_px``),
ray-cast per sub-row as before. Roll is a small-angle model: it shifts the cross-track
angle ``psi`` of every sample of sub-row q by ``delta_q = mount_roll cos a_q + roll cos b_q``
(``a_q``, ``b_q``: the row's angle from the camera's and from the body's z axis, i.e.
``theta_r`` and ``theta_r + tilt``), the exact first-order change of ``psi`` under those
rotations. It keeps each row's rays in one vertical plane through the track, so a row still
meets the ground at one x: the roll's along-track image motion (``-roll sin a tan psi``,
antisymmetric about the centre column) and second-order terms are not rendered. Over a
texture that varies along x only (sine, square) a roll does not show, except where it lifts
rays above the horizon (``|psi - delta| >= 90 deg``: sky).

Image motion of rotation, body-fixed camera (equiangular; ``pitch_px`` the pixel pitch in
rad): a nose-up pitch rate q (rad/s) moves the image content toward increasing row index
(down the image, as forward flight does) at ``q / pitch_px`` rows/s, at every pixel; a roll
rate p (right side down) moves it toward increasing column index (to the right) at
``p cos(theta_r + tilt) / pitch_px`` columns/s (``p / pitch_px`` at the nadir). A gimbal
camera's image does not move with the vehicle's rotation.

Rays. Equiangular: pixel (r, c) has along-track angle ``theta = (r_c - r) pitch`` and
cross-track angle ``psi = (c - c_c) pitch`` (``r_c = (rows - 1) / 2``), direction
``R_tilt (cos psi sin theta, sin psi, -cos psi cos theta)``. Pinhole: the ray through the
point ``(u, v) = ((r_c - r) p, (c - c_c) p)`` of an image plane at unit distance,
``p = 2 tan(fov / 2) / rows``. Both are scaled so that the x and z parts depend on the row
only (equiangular: ``(sin theta, tan psi, -cos theta)``), so one ray cast per row finds the
ground x and the distance ``t``; the column then sees ``y = y0 + t tan_psi`` (rolled:
``y = y0 + t rho tan(atan(tan_psi / rho) - delta)``, ``rho`` the length of the row's scaled
x-z ray, 1 for the equiangular camera).

Acceptance. Each pixel integrates a Gaussian of FWHM ``acceptance_deg`` centred on its axis
(not truncated at the pixel edge: to 3 sigma), by weighting ``supersample^2`` sub-samples per
pixel on a grid extended beyond the image edge by the kernel's reach. The Gaussian is exact
in angle for the equiangular eye; for the pinhole its width in pixels follows each row's and
each column's local angular pitch (exact on the image axes, separable off them). The
acceptance is the camera's: the same weights at every attitude.

Rays that miss the ground see ``SKY_INTENSITY``. Frames are ``clip(floor(255 (I + n) +
0.5), 0, 255)`` with Gaussian noise ``n`` of std ``noise_std`` that is a pure function of
(camera seed, frame index, pixel), whatever the attitude. At zero pitch and roll the frames
are bit-identical to those of the renderer before it could rotate. A Camera holds scratch
buffers: one per thread.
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
MAX_MOUNT_ROLL_DEG = 30.0  # the roll is a small-angle model (see the module docstring)
LINE_SPAN = 8  # texels per sub-column the per-row blended line holds; rows spread wider are looked up directly


class Projection(enum.StrEnum):
    EQUIANGULAR = geometry.EQUIANGULAR
    PINHOLE = geometry.PINHOLE


class Mount(enum.StrEnum):
    BODY = geometry.BODY  # fixed to the body: the camera pitches and rolls with the vehicle
    GIMBAL = geometry.GIMBAL  # stabilised: the camera stays level whatever the vehicle's attitude


@dataclass(frozen=True)
class CameraConfig:
    """The downward camera; see the module docstring for the geometry."""

    rows: int = geometry.DEFAULT_ROWS  # image rows lie along the flight direction; row 0 (image top) looks forward
    cols: int = geometry.DEFAULT_COLS  # col 0 is to the left (-y), increasing to the right (+y)
    projection: Projection = Projection.EQUIANGULAR
    pixel_pitch_deg: float = geometry.DEFAULT_PIXEL_PITCH_DEG  # equiangular: degrees per pixel in both axes (an insect eye)
    fov_deg: float = geometry.DEFAULT_FOV_DEG  # pinhole: field of view across the rows (square pixels)
    frame_rate_hz: float = geometry.DEFAULT_FRAME_RATE_HZ
    mount: Mount = Mount.BODY  # body: rotates with the vehicle; gimbal: stays level (ignores pitch and roll)
    tilt_deg: float = 0.0  # mount pitch: optical axis tilted forward from straight down, deg
    mount_roll_deg: float = 0.0  # mount roll: right side down (the view turned left), deg, within +-30
    acceptance_deg: float | None = None  # Gaussian FWHM; None: the pixel pitch; 0: point sampling
    supersample: int = 3  # sub-samples per pixel per axis integrating the acceptance function
    noise_std: float = 0.01  # Gaussian sensor noise, intensity units (0: none)

    def __post_init__(self) -> None:
        object.__setattr__(self, "projection", coerce_enum(Projection, self.projection, "projection"))
        object.__setattr__(self, "mount", coerce_enum(Mount, self.mount, "mount"))
        for name in ("rows", "cols", "supersample"):
            value = getattr(self, name)
            require(isinstance(value, int) and not isinstance(value, bool), name, f"must be a whole number, got {value!r}")
        for name in ("pixel_pitch_deg", "fov_deg", "frame_rate_hz", "tilt_deg", "mount_roll_deg", "noise_std", "acceptance_deg"):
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
            abs(self.mount_roll_deg) <= MAX_MOUNT_ROLL_DEG,
            "mount_roll_deg",
            f"must be within +-{MAX_MOUNT_ROLL_DEG:g} (the roll is rendered as a small-angle shift), got {self.mount_roll_deg}",
        )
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
        return geometry.CameraGeometry(
            rows=self.rows,
            cols=self.cols,
            pixel_pitch_deg=self.effective_pixel_pitch_deg,
            frame_rate_hz=self.frame_rate_hz,
            mount=self.mount.value,
            tilt_deg=float(self.tilt_deg),
        )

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
    cos_cam: NDArray[np.float64]  # (Q,) cosine of each sub-row's ray angle from the camera's z axis (mount roll)
    cos_body: NDArray[np.float64]  # (Q,) the same from the body's z axis, the tilt included (vehicle roll)
    rho: NDArray[np.float64]  # (Q,) length of each sub-row's scaled x-z ray (1 for equiangular)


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
        rho = np.ones_like(dir_x)
        cos_cam = np.cos((r_c - sub_rows) * pitch)
    else:
        rho = np.sqrt(1.0 + ((r_c - sub_rows) * pitch) ** 2)  # the rotated (u, 1) keeps its length
        cos_cam = 1.0 / rho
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
        cos_cam=np.ascontiguousarray(cos_cam),
        cos_body=np.ascontiguousarray(dir_z / rho),
        rho=np.ascontiguousarray(rho),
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
        p[rk.P_MOUNT_ROLL] = math.radians(config.mount_roll_deg)
        p[rk.P_PSI_MAX] = math.atan(max(abs(p[rk.P_TP_MIN]), abs(p[rk.P_TP_MAX])))  # the rows' rho >= 1 only lowers it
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
        q = g.dir_x.size
        self._row_terms = np.ascontiguousarray(np.stack([g.cos_cam, g.cos_body, g.rho]))
        self._row_scratch = np.empty((5, q), np.float64)  # the rows' pitched rays and roll coefficients
        self._col_scratch = np.zeros((2, g.tan_psi.size), np.float32)  # a rolled row's texel weights and indices
        self._gimbal = config.mount is Mount.GIMBAL
        self._centre = np.empty((2, config.rows), np.float64)

    def render(
        self, x_m: float, y_m: float, altitude_m: float, frame_index: int, pitch_rad: float = 0.0, roll_rad: float = 0.0
    ) -> NDArray[np.uint8]:
        """One frame (rows, cols) uint8 with sensor noise, from the camera at (x, y, altitude).

        ``pitch_rad`` (nose up positive) and ``roll_rad`` (right side down positive) are the
        vehicle's attitude, yaw 0; a gimbal camera ignores them (see the module docstring).
        """
        if frame_index < 0:
            raise ValueError(f"frame_index must be >= 0, got {frame_index}")
        out = np.empty(self.config.shape, np.uint8)
        self._render(x_m, y_m, altitude_m, frame_index, pitch_rad, roll_rad, out)
        return out

    def render_intensity(
        self, x_m: float, y_m: float, altitude_m: float, pitch_rad: float = 0.0, roll_rad: float = 0.0
    ) -> NDArray[np.float32]:
        """The noise-free intensity image (rows, cols) float32, [0, 1]; attitude as for render."""
        self._render(x_m, y_m, altitude_m, 0, pitch_rad, roll_rad, self._no_output)
        return self._img.copy()

    def ground_x_m(self, x_m: float, altitude_m: float, pitch_rad: float = 0.0) -> NDArray[np.float64]:
        """(rows,) ground x that each pixel row's centre ray meets; NaN where it sees sky.

        ``pitch_rad`` as for render (a gimbal camera ignores it); the roll does not move a
        row's ground x in the small-angle roll model.
        """
        t = np.empty(self.config.rows, np.float64)
        p = self._params
        pitch_rad, _ = self._attitude(pitch_rad, 0.0)
        cx, cz = rk.pitched_rows(pitch_rad, self.grid.centre_dir_x, self.grid.centre_dir_z_down, self._centre[0], self._centre[1])
        rk.cast_rows(
            float(x_m), float(altitude_m), cx, cz, self._heights, p[rk.P_HX0], p[rk.P_INV_DX], p[rk.P_H_MAX], p[rk.P_SLOPE], t
        )
        return np.where(t < 0, np.nan, x_m + t * cx)

    def _attitude(self, pitch_rad: float, roll_rad: float) -> tuple[float, float]:
        """The camera's pitch and roll beyond its mount: the vehicle's (body), or 0 (gimbal)."""
        if not (math.isfinite(pitch_rad) and math.isfinite(roll_rad)):
            raise ValueError(f"pitch_rad and roll_rad must be finite, got {pitch_rad!r}, {roll_rad!r}")
        if self._gimbal:
            return 0.0, 0.0
        return float(pitch_rad), float(roll_rad)

    def _render(
        self, x_m: float, y_m: float, altitude_m: float, frame_index: int, pitch_rad: float, roll_rad: float, out: np.ndarray
    ) -> None:
        p = self._params
        p[rk.P_X0] = x_m
        p[rk.P_Y0] = y_m
        p[rk.P_Z0] = altitude_m
        pitch_rad, roll_rad = self._attitude(pitch_rad, roll_rad)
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
            g.tan_psi,
            self._row_terms,
            self._row_scratch,
            self._col_scratch,
            pitch_rad,
            roll_rad,
        )
