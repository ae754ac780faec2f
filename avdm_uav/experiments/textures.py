"""The flat-ground texture sweep: the simulator's camera over textured flat ground.

Each sweep point is one ground (a texture of ``sim_bridge.textures``), one height ``h`` and
one nadir angular velocity ``omega = v / h``: the simulator's camera (``sim_bridge.camera``,
the scenario's 66 x 60 equiangular eye by default, with its acceptance, supersampling and
sensor noise) flies level at ``h`` over flat ground at ``v = omega h``, and every detector
sees the central rows the companion crops (:class:`avdm_uav.companion.CentreCrop`, 30 rows
by default), from a fresh start. The point's decoded omega is the mean of the valid
estimates after a settling time, as in the grating sweep.

Truth. Over flat ground a row whose ray is ``theta`` from the nadir sees the ground at
``x = h tan theta``, so the image moves at ``d theta / dt = (v / h) cos^2 theta``: the rows of
the region of interest move slower than the nadir. A detector pooling the region's rows
measures their mean, ``(v / h) * mean(cos^2 theta)`` over the rows (:func:`roi_cos2`: 0.914
for the central 30 rows of 2 deg, +-29 deg). That is the truth errors are measured against
(``omega_roi_deg_s``); the nadir ``v / h`` is kept beside it in the results.

Grounds. Natural grounds (``natural`` family: snow-rock, the ``natural`` kind's 1/f noise,
dots, grass and gravel, and the scikit-image photographs where installed) are one ground
seen from every height, as a flight sees it. Their features are 10-20 cm (the photographs
laid over 2-3 m), so that each has texture at the camera's scale from 0.5 m (a 2 deg pixel
covers 1.7 cm of ground) to 5 m (17 cm); the 1/f noise has every scale from 2 cm to 20 m. The gratings (sine, square, checkerboard) are
laid at every height with the ground period that the nadir sees as ``GRATING_PERIOD_DEG``, so
that they stay inside the range the grating sweep measures. Every ground is pre-filtered at
each height by a Gaussian of one sub-sample spacing on the ground at the nadir
(``GroundTexture.blurred``): the renderer samples each pixel at ``supersample^2`` points, and
detail much finer than their spacing would alias into noise that a camera integrating over
its pixels does not see (it widens the 2 deg acceptance by 8 % at supersample 3).

Faults, on the natural grounds at ``FAULT_HEIGHT_M``: a static scene (v = 0) with the
camera's sensor noise (1 % by default; target: every frame invalid or ``|omega| < 5``), and
the sweep's motion at ``FAULT_OMEGA_DEG_S`` with one frame in ``drop_every`` dropped (the
detector is given the frames it gets with their true timestamps; target: >= 90 % of the
delivered frames valid).
"""

from __future__ import annotations

import dataclasses
import math
import zlib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from avdm_common.errors import ConfigError
from avdm_uav.companion import CentreCrop
from avdm_uav.control.config import ControllerConfig
from avdm_uav.detectors import get_detector
from avdm_uav.detectors.config import PeersConfig
from avdm_uav.model import AVDMConfig
from sim_bridge.camera import Camera, CameraConfig, sampling_grid
from sim_bridge.terrain import Terrain, TerrainConfig, TerrainKind
from sim_bridge.textures import GroundTexture, NaturalPattern, Photo, TextureConfig, TextureKind, photo_available

HEIGHTS_M = (0.5, 1.0, 2.0, 3.5, 5.0)
OMEGAS_DEG_S = (50.0, 100.0, 200.0, 300.0, 450.0, 700.0)
GRATING_PERIOD_DEG = 30.0  # gratings: the nadir sees this period at every height
FAULT_HEIGHT_M = 1.0
FAULT_OMEGA_DEG_S = 200.0
STATIC_MAX_DEG_S = 5.0  # static scene: a valid estimate must be below this
DROP_MIN_VALID = 0.9  # dropped frames: at least this share of the delivered frames valid
TARGET_SPREAD_POINTS = 10.0  # bias spread across the natural grounds at each height, percentage points
TARGET_MEDIAN, TARGET_P90 = 0.06, 0.20  # natural grounds pooled
FEATURELESS_SNR = 3.0  # a region whose texture std is below this many noise stds is featureless
# What the companion acts on: a valid estimate at least this sure (its default min_confidence;
# less sure ones hold the altitude). The "usable" view beside the targets' (which count every
# valid estimate) shows the error of those estimates and how much of the flight they cover.
USABLE_CONFIDENCE = ControllerConfig().min_confidence
NATURAL_TILE_M, NATURAL_TEXEL_M = 20.0, 0.01  # the procedural natural tiles: 2048 texels a side


@dataclass(frozen=True)
class Ground:
    """One ground of the sweep: a texture config, or a grating whose period follows the height."""

    name: str
    family: str  # "grating" or "natural"
    texture: TextureConfig

    def texture_at(self, height_m: float) -> TextureConfig:
        if self.family != "grating":
            return self.texture
        period_m = height_m * math.radians(GRATING_PERIOD_DEG)
        return dataclasses.replace(self.texture, period_m=period_m, texel_m=period_m / 64.0)


def _natural(pattern: str, feature_m: float | None) -> TextureConfig:
    kind, which = TextureKind.NATURAL, NaturalPattern(pattern)
    return TextureConfig(kind=kind, pattern=which, feature_m=feature_m, tile_m=NATURAL_TILE_M, texel_m=NATURAL_TEXEL_M)


def _photo(photo: str, size_m: float) -> TextureConfig:
    return TextureConfig(kind=TextureKind.PHOTO, photo=Photo(photo), size_m=(size_m, size_m))


GROUNDS: dict[str, Ground] = {
    g.name: g
    for g in (
        Ground("sine", "grating", TextureConfig(kind=TextureKind.SINE)),
        Ground("square", "grating", TextureConfig(kind=TextureKind.SQUARE)),
        Ground("checkerboard", "grating", TextureConfig(kind=TextureKind.CHECKERBOARD)),
        Ground("snow-rock", "natural", TextureConfig(kind=TextureKind.SNOW_ROCK, tile_m=NATURAL_TILE_M, texel_m=NATURAL_TEXEL_M)),
        Ground("pink", "natural", _natural("pink", None)),  # every scale, 2 cm to the tile
        Ground("dots", "natural", _natural("dots", 0.15)),  # diameters 10-20 cm
        Ground("grass", "natural", _natural("grass", 0.15)),  # tufts 15 cm (sd) long, 1.5 cm wide
        Ground("gravel", "natural", _natural("gravel", 0.12)),  # cobbles 12 cm
        Ground("photo-grass", "natural", _photo("grass", 2.0)),  # the photographs' 512 pixels over 2-3 m
        Ground("photo-gravel", "natural", _photo("gravel", 2.0)),
        Ground("photo-brick", "natural", _photo("brick", 3.0)),
    )
}


def available_grounds() -> tuple[str, ...]:
    """The grounds this installation can lay (the photographs need scikit-image)."""
    return tuple(n for n, g in GROUNDS.items() if g.texture.kind is not TextureKind.PHOTO or photo_available())


@dataclass(frozen=True)
class TexturesSpec:
    grounds: tuple[str, ...] = tuple(GROUNDS)
    heights_m: tuple[float, ...] = HEIGHTS_M
    omegas_deg_s: tuple[float, ...] = OMEGAS_DEG_S
    camera: CameraConfig = field(default_factory=CameraConfig)
    roi_rows: int = 30  # the companion's region of interest (configs/companion.yaml)
    settle_s: float = 0.15
    measure_s: float = 0.5
    faults: bool = True
    fault_measure_s: float = 1.0
    drop_every: int = 10
    seed: int = 0

    def __post_init__(self) -> None:
        unknown = [g for g in self.grounds if g not in GROUNDS]
        if unknown:
            raise ConfigError(f"grounds: unknown ground {unknown[0]!r}; available: {', '.join(GROUNDS)}")
        if not self.heights_m or min(self.heights_m) <= 0:
            raise ConfigError(f"heights_m: must be positive heights, got {self.heights_m!r}")
        if not self.omegas_deg_s or min(self.omegas_deg_s) <= 0:
            raise ConfigError(f"omegas_deg_s: must be positive, got {self.omegas_deg_s!r}")
        if not 8 <= self.roi_rows <= self.camera.rows:
            raise ConfigError(f"roi_rows: must be in 8..{self.camera.rows} (the camera's rows), got {self.roi_rows}")
        if self.drop_every < 2:
            raise ConfigError(f"drop_every: must be >= 2, got {self.drop_every}")

    @property
    def roi_shape(self) -> tuple[int, int]:
        return (self.roi_rows, self.camera.cols)


def roi_cos2(camera: CameraConfig, roi_rows: int) -> float:
    """mean(cos^2 theta) over the central ``roi_rows`` rows' centre rays (theta from the
    nadir, level camera): the region's image speed over flat ground is this times v / h."""
    g = sampling_grid(camera)
    theta = np.arctan2(g.centre_dir_x, g.centre_dir_z_down)
    crop = CentreCrop(camera.shape, (roi_rows, camera.cols))
    return float(np.mean(np.cos(theta[crop.rows]) ** 2))


@dataclass(frozen=True)
class PointResult:
    detector: str
    ground: str
    family: str
    height_m: float
    case: str  # "sweep", "static" or "drop"
    omega_nadir_deg_s: float  # v / h
    omega_roi_deg_s: float  # v / h * mean cos^2 over the region of interest: the truth
    omega_decoded_deg_s: float  # mean of the valid estimates; NaN when none was valid
    omega_std_deg_s: float
    abs_p95_deg_s: float  # 95th percentile of |omega| over the valid estimates (the static case's measure)
    texture_rms: float  # the region's spatial intensity std, sensor noise removed, mean over the frames ([0, 1] units)
    textured: bool  # texture_rms >= FEATURELESS_SNR * the sensor's noise std: the error metrics count the point
    valid_fraction: float  # of the frames measured (the frames delivered, with drops)
    frames: int
    omega_usable_deg_s: float = math.nan  # mean of the valid estimates with confidence >= USABLE_CONFIDENCE
    usable_fraction: float = math.nan  # their share of the frames measured

    @property
    def relative_error(self) -> float:
        """(decoded - truth) / truth against the region's truth; a point never valid is -1."""
        return self._error(self.omega_decoded_deg_s)

    @property
    def usable_error(self) -> float:
        """``relative_error`` of the usable estimates; a point with none is -1."""
        return self._error(self.omega_usable_deg_s)

    def _error(self, decoded: float) -> float:
        if not math.isfinite(decoded):
            return -1.0
        return (decoded - self.omega_roi_deg_s) / self.omega_roi_deg_s


@dataclass(frozen=True)
class Job:
    ground: str
    spec: TexturesSpec
    detectors: tuple[str, ...]
    config: AVDMConfig
    peers: PeersConfig


def _rng(spec: TexturesSpec, *keys: float | str) -> np.random.Generator:
    words = [spec.seed] + [round(k * 1000) if isinstance(k, float) else zlib.crc32(k.encode()) for k in keys]
    return np.random.default_rng(words)


def _run_point(
    job: Job,
    texture: GroundTexture,
    terrain: Terrain,
    height_m: float,
    omega_deg_s: float,
    case: str,
) -> list[PointResult]:
    spec, cam_cfg = job.spec, job.spec.camera
    rate = cam_cfg.frame_rate_hz
    settle = round(spec.settle_s * rate)
    n_meas = round((spec.fault_measure_s if case != "sweep" else spec.measure_s) * rate)
    rng = _rng(spec, job.ground, height_m, omega_deg_s, case)
    x0, y0 = float(rng.uniform(0.0, 200.0)), float(rng.uniform(-50.0, 50.0))
    v_m_s = 0.0 if case == "static" else math.radians(omega_deg_s) * height_m
    camera = Camera(cam_cfg, terrain, texture, seed=int(rng.integers(0, 2**31)))
    crop = CentreCrop(cam_cfg.shape, spec.roi_shape)
    kept = [i for i in range(settle + n_meas) if case != "drop" or i % spec.drop_every != spec.drop_every - 1]
    frames = [crop(camera.render(x0 + v_m_s * i / rate, y0, height_m, i)) for i in kept]
    variance = float(np.mean([np.var(f / np.float32(255.0)) for f in frames])) - cam_cfg.noise_std**2
    texture_rms = math.sqrt(max(0.0, variance))
    cos2 = roi_cos2(cam_cfg, spec.roi_rows)
    nadir = 0.0 if case == "static" else omega_deg_s
    out = []
    for name in job.detectors:
        det = get_detector(name, job.config, job.peers, spec.roi_shape)
        values, sure, measured = [], [], 0
        for i, frame in zip(kept, frames, strict=True):
            est = det.step(frame, i / rate)
            if i >= settle:
                measured += 1
                if est.valid and math.isfinite(est.omega_deg_s):
                    values.append(est.omega_deg_s)
                    if est.confidence >= USABLE_CONFIDENCE:
                        sure.append(est.omega_deg_s)
        v = np.asarray(values)
        out.append(
            PointResult(
                detector=name,
                ground=job.ground,
                family=GROUNDS[job.ground].family,
                height_m=height_m,
                case=case,
                omega_nadir_deg_s=nadir,
                omega_roi_deg_s=nadir * cos2,
                omega_decoded_deg_s=float(v.mean()) if v.size else math.nan,
                omega_std_deg_s=float(v.std()) if v.size else math.nan,
                abs_p95_deg_s=float(np.percentile(np.abs(v), 95)) if v.size else math.nan,
                texture_rms=texture_rms,
                textured=texture_rms >= FEATURELESS_SNR * max(cam_cfg.noise_std, 1.0 / 255.0),
                valid_fraction=v.size / max(1, measured),
                frames=measured,
                omega_usable_deg_s=float(np.mean(sure)) if sure else math.nan,
                usable_fraction=len(sure) / max(1, measured),
            )
        )
    return out


def run_ground(job: Job) -> list[PointResult]:
    """Every point of one ground (a module-level function: the sweep's unit of parallel work)."""
    spec, ground = job.spec, GROUNDS[job.ground]
    terrain = Terrain(TerrainConfig(kind=TerrainKind.FLAT), seed=spec.seed)
    base = None if ground.family == "grating" else GroundTexture(ground.texture, seed=spec.seed)
    pitch_rad = math.radians(spec.camera.effective_pixel_pitch_deg)
    out: list[PointResult] = []
    for h in spec.heights_m:
        blur_m = h * pitch_rad / spec.camera.supersample  # one sub-sample spacing on the ground at the nadir
        tex = (base if base is not None else GroundTexture(ground.texture_at(h), seed=spec.seed)).blurred(blur_m)
        for om in spec.omegas_deg_s:
            out.extend(_run_point(job, tex, terrain, h, om, "sweep"))
        if spec.faults and ground.family == "natural" and math.isclose(h, FAULT_HEIGHT_M):
            out.extend(_run_point(job, tex, terrain, h, 0.0, "static"))
            out.extend(_run_point(job, tex, terrain, h, FAULT_OMEGA_DEG_S, "drop"))
    if spec.faults and ground.family == "natural" and not any(math.isclose(h, FAULT_HEIGHT_M) for h in spec.heights_m):
        tex = base.blurred(FAULT_HEIGHT_M * pitch_rad / spec.camera.supersample)  # type: ignore[union-attr]
        out.extend(_run_point(job, tex, terrain, FAULT_HEIGHT_M, 0.0, "static"))
        out.extend(_run_point(job, tex, terrain, FAULT_HEIGHT_M, FAULT_OMEGA_DEG_S, "drop"))
    return out


def run_sweep(
    spec: TexturesSpec,
    detectors: Sequence[str],
    config: AVDMConfig,
    peers: PeersConfig,
    jobs: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> list[PointResult]:
    """Every ground, height and speed for every detector; grounds in ``jobs`` processes."""
    from avdm_uav.sweep import map_jobs

    work = [Job(g, spec, tuple(detectors), config, peers) for g in spec.grounds]
    # the slowest grounds (2-D procedural tiles) first, so that two workers finish together
    work.sort(key=lambda j: GROUNDS[j.ground].family != "natural")
    if jobs <= 1:
        out: list[PointResult] = []
        for k, j in enumerate(work):
            out.extend(run_ground(j))
            if progress:
                progress(k + 1, len(work))
        return out
    results = map_jobs(run_ground, work, jobs)
    if progress:
        progress(len(work), len(work))
    return [r for rs in results for r in rs]


# Metrics


@dataclass(frozen=True)
class GroundMetrics:
    detector: str
    ground: str
    family: str
    median_rel_error: float  # of |relative error| over the textured points' heights and speeds
    p90_rel_error: float
    bias_by_height: dict[str, float]  # median signed relative error at each height ("0.5": -0.03, ...); NaN: featureless there
    valid_fraction: float  # over the textured points
    texture_rms_by_height: dict[str, float]  # the region's texture std at each height (median over the speeds)
    featureless_points: int  # points below FEATURELESS_SNR (not in the errors)
    featureless_valid_fraction: float  # the detector's valid share on those (ideally 0); NaN without any
    usable_bias_by_height: dict[str, float] = field(default_factory=dict)  # bias_by_height of the usable estimates
    usable_fraction: float = math.nan  # the usable share over the textured points


@dataclass(frozen=True)
class DetectorSummary:
    detector: str
    natural_median: float  # |relative error| pooled over the natural grounds' textured points
    natural_p90: float
    natural_all_median: float  # the same over every point, featureless ones included
    natural_all_p90: float
    grating_median: float
    grating_p90: float
    spread_by_height: dict[str, float]  # max - min of the natural grounds' biases at each height, points
    static_valid_fraction: float  # static scene: valid estimates among the measured frames, pooled
    static_abs_p95_deg_s: float  # ... the largest per-ground 95th percentile of |omega| when valid
    drop_valid_fraction: float  # one frame in drop_every dropped: valid among the delivered frames (lowest ground)
    drop_median_rel_error: float
    targets: dict[str, bool]
    # the usable view (estimates the companion acts on, confidence >= USABLE_CONFIDENCE); not the targets'
    usable_natural_median: float = math.nan  # a point with no usable estimate counts as -100 %
    usable_natural_p90: float = math.nan
    usable_fraction: float = math.nan  # usable share of the natural grounds' textured frames
    usable_spread_by_height: dict[str, float] = field(default_factory=dict)


def _key(h: float) -> str:
    return f"{h:g}"


def _abs(rs: Iterable[PointResult], usable: bool = False) -> np.ndarray:
    return np.array([abs(r.usable_error if usable else r.relative_error) for r in rs])


def _stat(a: np.ndarray, q: float) -> float:
    return float(np.percentile(a, q)) if a.size else math.nan


def ground_metrics(results: Sequence[PointResult]) -> list[GroundMetrics]:
    out = []
    present = {(r.detector, r.ground) for r in results if r.case == "sweep"}
    keys = [(d, g) for d in dict.fromkeys(r.detector for r in results) for g in GROUNDS if (d, g) in present]
    for det, ground in keys:
        every = [r for r in results if r.case == "sweep" and r.detector == det and r.ground == ground]
        rs = [r for r in every if r.textured]
        flat = [r for r in every if not r.textured]
        err = _abs(rs)
        heights = sorted({r.height_m for r in every})
        bias = {_key(h): _median([r.relative_error for r in rs if r.height_m == h]) for h in heights}
        usable_bias = {_key(h): _median([r.usable_error for r in rs if r.height_m == h]) for h in heights}
        rms = {_key(h): _median([r.texture_rms for r in every if r.height_m == h]) for h in heights}
        out.append(
            GroundMetrics(
                detector=det,
                ground=ground,
                family=every[0].family,
                median_rel_error=_stat(err, 50),
                p90_rel_error=_stat(err, 90),
                bias_by_height=bias,
                valid_fraction=_mean([r.valid_fraction for r in rs]),
                texture_rms_by_height=rms,
                featureless_points=len(flat),
                featureless_valid_fraction=_mean([r.valid_fraction for r in flat]),
                usable_bias_by_height=usable_bias,
                usable_fraction=_mean([r.usable_fraction for r in rs]),
            )
        )
    return out


def _median(a: Sequence[float]) -> float:
    return float(np.median(a)) if len(a) else math.nan


def _mean(a: Sequence[float]) -> float:
    return float(np.mean(a)) if len(a) else math.nan


def summaries(results: Sequence[PointResult], gms: Sequence[GroundMetrics]) -> list[DetectorSummary]:
    out = []
    for det in dict.fromkeys(r.detector for r in results):
        sweep = [r for r in results if r.detector == det and r.case == "sweep"]
        nat_points = [r for r in sweep if r.family == "natural" and r.textured]
        nat = _abs(nat_points)
        nat_all = _abs(r for r in sweep if r.family == "natural")
        grat = _abs(r for r in sweep if r.family == "grating" and r.textured)
        natural = [g for g in gms if g.detector == det and g.family == "natural"]
        heights = sorted({r.height_m for r in sweep})
        spread = _spread(heights, [g.bias_by_height for g in natural])
        usable_spread = _spread(heights, [g.usable_bias_by_height for g in natural])
        usable = _abs(nat_points, usable=True)
        static = [r for r in results if r.detector == det and r.case == "static"]
        drop = [r for r in results if r.detector == det and r.case == "drop"]
        s_frames = sum(r.frames for r in static)
        s_valid = sum(r.valid_fraction * r.frames for r in static) / s_frames if s_frames else math.nan
        s_p95 = max((r.abs_p95_deg_s for r in static if math.isfinite(r.abs_p95_deg_s)), default=math.nan)
        d_valid = min((r.valid_fraction for r in drop), default=math.nan)
        d_err = _stat(_abs(drop), 50)
        nat_med, nat_p90 = _stat(nat, 50), _stat(nat, 90)
        targets = {
            "natural_median": nat_med <= TARGET_MEDIAN,
            "natural_p90": nat_p90 <= TARGET_P90,
            # at every height where two or more natural grounds are textured
            "spread": any(math.isfinite(v) for v in spread.values())
            and all(v <= TARGET_SPREAD_POINTS for v in spread.values() if math.isfinite(v)),
        }
        if static:
            targets["static"] = s_valid == 0.0 or (math.isfinite(s_p95) and s_p95 < STATIC_MAX_DEG_S)
        if drop:
            targets["drop"] = d_valid >= DROP_MIN_VALID
        out.append(
            DetectorSummary(
                detector=det,
                natural_median=nat_med,
                natural_p90=nat_p90,
                natural_all_median=_stat(nat_all, 50),
                natural_all_p90=_stat(nat_all, 90),
                grating_median=_stat(grat, 50),
                grating_p90=_stat(grat, 90),
                spread_by_height=spread,
                static_valid_fraction=s_valid,
                static_abs_p95_deg_s=s_p95,
                drop_valid_fraction=d_valid,
                drop_median_rel_error=d_err,
                targets=targets,
                usable_natural_median=_stat(usable, 50),
                usable_natural_p90=_stat(usable, 90),
                usable_fraction=_mean([r.usable_fraction for r in nat_points]),
                usable_spread_by_height=usable_spread,
            )
        )
    return out


def _spread(heights: Sequence[float], biases_by_height: Sequence[dict[str, float]]) -> dict[str, float]:
    """max - min, in points, of the grounds' biases at each height (a ground featureless there has none)."""
    out = {}
    for h in heights:
        biases = [b[_key(h)] for b in biases_by_height if math.isfinite(b.get(_key(h), math.nan))]
        out[_key(h)] = 100.0 * (max(biases) - min(biases)) if len(biases) >= 2 else math.nan
    return out
