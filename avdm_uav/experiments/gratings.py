"""The moving-grating experiment (paper Fig 4) for any set of detectors.

Each sweep point is one drifting grating shown to a fresh detector for a settling time and a
measurement window of at least one temporal period; the point's decoded omega is the mean
of the valid per-frame estimates in the window, and its spread their standard deviation.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from avdm_uav.detectors import get_detector
from avdm_uav.detectors.config import PeersConfig
from avdm_uav.model import AVDMConfig
from avdm_uav.stimuli import Eye, Grating, Imaging, Texture, TextureKind, Waveform, grating_frames, texture_frames, texture_kinds

# The paper's periods; speeds from 25 to 1000 deg/s; the target range is 50..700.
PAPER_PERIODS_DEG = (12.0, 19.0, 38.0, 54.0, 72.0)
SWEEP_OMEGAS_DEG_S = (25.0, 35.0, 50.0, 70.0, 100.0, 140.0, 200.0, 250.0, 300.0, 400.0, 500.0, 600.0, 700.0, 850.0, 1000.0)
SWEEP_CONTRASTS = (0.2, 0.4, 0.6, 0.8, 1.0)
TARGET_OMEGA_RANGE = (50.0, 700.0)


@dataclass(frozen=True)
class SweepSpec:
    periods_deg: tuple[float, ...] = PAPER_PERIODS_DEG
    omegas_deg_s: tuple[float, ...] = SWEEP_OMEGAS_DEG_S
    contrasts: tuple[float, ...] = SWEEP_CONTRASTS
    waveforms: tuple[Waveform, ...] = (Waveform.SINE, Waveform.SQUARE, Waveform.CHECKERBOARD)
    reverse_contrast: float | None = 0.6  # also run the opposite direction at this contrast
    settle_s: float = 0.15
    min_measure_s: float = 0.5
    max_measure_s: float = 3.0
    seed: int = 0  # spatial phase of each grating

    def points(self) -> list[Grating]:
        """Every grating of the sweep; one random phase per (waveform, period, speed), shared
        by its contrasts and directions so that those compare like with like."""
        rng = np.random.default_rng(self.seed)
        out: list[Grating] = []
        for wf in self.waveforms:
            for lam in self.periods_deg:
                for om in self.omegas_deg_s:
                    phase = float(rng.uniform(0.0, 360.0))
                    series = [(c, 1) for c in self.contrasts]
                    if self.reverse_contrast is not None:
                        series.append((self.reverse_contrast, -1))
                    out.extend(Grating(lam, om, c, wf, d, phase) for c, d in series)
        return out

    def measure_frames(self, grating: Grating, frame_rate_hz: float) -> int:
        temporal_period_s = grating.period_deg / grating.omega_deg_s if grating.omega_deg_s > 0 else math.inf
        seconds = min(self.max_measure_s, max(self.min_measure_s, temporal_period_s))
        return max(1, round(seconds * frame_rate_hz))


@dataclass(frozen=True)
class PointResult:
    detector: str
    waveform: str
    period_deg: float
    contrast: float
    direction: int
    omega_true_deg_s: float
    omega_decoded_deg_s: float  # NaN when no frame was valid
    omega_std_deg_s: float
    valid_fraction: float
    frames: int

    @property
    def signed_true_deg_s(self) -> float:
        return self.direction * self.omega_true_deg_s

    @property
    def relative_error(self) -> float:
        """|decoded - true| / true, with a point that never gave a valid estimate as 1."""
        if not math.isfinite(self.omega_decoded_deg_s):
            return 1.0
        return abs(self.omega_decoded_deg_s - self.signed_true_deg_s) / self.omega_true_deg_s


def measure(
    grating: Grating,
    eye: Eye,
    detectors: Sequence[str],
    config: AVDMConfig,
    peers: PeersConfig,
    spec: SweepSpec,
) -> list[PointResult]:
    """Show one grating to a fresh instance of each detector."""
    settle = round(spec.settle_s * eye.frame_rate_hz)
    n_meas = spec.measure_frames(grating, eye.frame_rate_hz)
    frames = grating_frames(grating, eye, settle + n_meas)
    results = []
    for name in detectors:
        det = get_detector(name, config, peers, eye.shape)
        values = []
        for i in range(settle + n_meas):
            est = det.step(frames[i], i / eye.frame_rate_hz)
            if i >= settle and est.valid:
                values.append(est.omega_deg_s)
        v = np.asarray(values)
        results.append(
            PointResult(
                detector=name,
                waveform=str(grating.waveform),
                period_deg=grating.period_deg,
                contrast=grating.contrast,
                direction=grating.direction,
                omega_true_deg_s=grating.omega_deg_s,
                omega_decoded_deg_s=float(v.mean()) if v.size else math.nan,
                omega_std_deg_s=float(v.std()) if v.size else math.nan,
                valid_fraction=v.size / n_meas,
                frames=n_meas,
            )
        )
    return results


def run_sweep(
    spec: SweepSpec,
    eye: Eye,
    detectors: Sequence[str],
    config: AVDMConfig,
    peers: PeersConfig,
    progress: Callable[[int, int], None] | None = None,
) -> list[PointResult]:
    points = spec.points()
    out: list[PointResult] = []
    for k, g in enumerate(points):
        out.extend(measure(g, eye, detectors, config, peers, spec))
        if progress:
            progress(k + 1, len(points))
    return out


@dataclass(frozen=True)
class DetectorMetrics:
    detector: str
    points: int
    median_rel_error: float
    p90_rel_error: float
    valid_fraction: float
    contrast_dev_median: float  # |decoded(C=0.2) / decoded(C=1) - 1|, median over the range
    contrast_dev_max: float
    reverse_ratio_median: float  # decoded / |true| for motion the other way (-1 is right)
    reverse_ratio_range: tuple[float, float]
    frame_cv_median: float  # per-frame spread / decoded value
    by_waveform: dict[str, tuple[float, float]] = field(default_factory=dict)  # median, p90


TARGET_WAVEFORMS = ("sine", "square")


def _in_target(r: PointResult) -> bool:
    """The issue's target range: periods 12-72 deg, omega 50-700 deg/s, sine and square."""
    lo, hi = TARGET_OMEGA_RANGE
    return lo <= r.omega_true_deg_s <= hi and 12.0 <= r.period_deg <= 72.0 and r.waveform in TARGET_WAVEFORMS


def _in_range(r: PointResult) -> bool:
    lo, hi = TARGET_OMEGA_RANGE
    return lo <= r.omega_true_deg_s <= hi and 12.0 <= r.period_deg <= 72.0


def metrics(results: Iterable[PointResult]) -> list[DetectorMetrics]:
    """Error metrics per detector over the target range (periods 12-72, omega 50-700)."""
    by_det: dict[str, list[PointResult]] = {}
    for r in results:
        by_det.setdefault(r.detector, []).append(r)
    out = []
    for name, rs in by_det.items():
        fwd = [r for r in rs if r.direction == 1 and _in_target(r)]
        err = np.array([r.relative_error for r in fwd])
        per_wf = {}
        for wf in sorted({r.waveform for r in rs}):
            e = np.array([r.relative_error for r in rs if r.waveform == wf and r.direction == 1 and _in_range(r)])
            per_wf[wf] = (float(np.median(e)), float(np.percentile(e, 90)))
        lo_c = min(r.contrast for r in fwd)
        hi_c = max(r.contrast for r in fwd)
        pairs: dict[tuple[str, float, float], dict[float, float]] = {}
        for r in fwd:
            if r.contrast in (lo_c, hi_c):
                pairs.setdefault((r.waveform, r.period_deg, r.omega_true_deg_s), {})[r.contrast] = r.omega_decoded_deg_s
        dev = [
            abs(p[lo_c] / p[hi_c] - 1.0) for p in pairs.values() if len(p) == 2 and p[hi_c] and math.isfinite(p[lo_c] / p[hi_c])
        ]
        rev = [
            r.omega_decoded_deg_s / r.omega_true_deg_s
            for r in rs
            if r.direction == -1 and _in_target(r) and math.isfinite(r.omega_decoded_deg_s)
        ]
        cv = [
            r.omega_std_deg_s / abs(r.omega_decoded_deg_s)
            for r in fwd
            if math.isfinite(r.omega_decoded_deg_s) and r.omega_decoded_deg_s != 0
        ]
        out.append(
            DetectorMetrics(
                detector=name,
                points=len(fwd),
                median_rel_error=float(np.median(err)),
                p90_rel_error=float(np.percentile(err, 90)),
                valid_fraction=float(np.mean([r.valid_fraction for r in fwd])),
                contrast_dev_median=float(np.median(dev)) if dev else math.nan,
                contrast_dev_max=float(np.max(dev)) if dev else math.nan,
                reverse_ratio_median=float(np.median(rev)) if rev else math.nan,
                reverse_ratio_range=(float(np.min(rev)), float(np.max(rev))) if rev else (math.nan, math.nan),
                frame_cv_median=float(np.median(cv)) if cv else math.nan,
                by_waveform=per_wf,
            )
        )
    return out


# ---------------------------------------------------------------------------------------
# Held-out sets: gratings through every imaging model, natural textures, frame rates.
# Nothing here is in any fit set: the fits (``experiments/fitting.py``) use log-spaced
# period nodes 8-120 deg (none of the paper's periods), speed nodes 15-1500 deg/s (none of
# the speeds below), their own phases (seed 1 and 1001), Gaussian widths 0.75, 1 and 1.5
# pitches and box pixels, and no natural texture at all.

IMAGING_MODELS = ("point", "box", "gauss0.5", "gauss1", "gauss2")
HELDOUT_OMEGAS_DEG_S = (25.0, 50.0, 100.0, 220.0, 400.0, 700.0)
TEXTURE_IMAGING = ("box", "gauss1")  # cameras; point sampling is reported apart


def imaging_eye(eye: Eye, label: str) -> Eye:
    """``eye`` with the imaging model named ``point``, ``box`` or ``gauss<FWHM in pitches>``."""
    if label == "point":
        return dataclasses.replace(eye, imaging=Imaging.GAUSSIAN, acceptance_deg=0.0)
    if label == "box":
        return dataclasses.replace(eye, imaging=Imaging.BOX)
    if label.startswith("gauss"):
        return dataclasses.replace(eye, imaging=Imaging.GAUSSIAN, acceptance_deg=float(label[5:]) * eye.pixel_pitch_deg)
    raise ValueError(f"unknown imaging model {label!r}; available: point, box, gauss<width in pitches>")


@dataclass(frozen=True)
class HeldOutSpec:
    periods_deg: tuple[float, ...] = PAPER_PERIODS_DEG
    omegas_deg_s: tuple[float, ...] = HELDOUT_OMEGAS_DEG_S
    contrast: float = 0.5
    waveforms: tuple[Waveform, ...] = (Waveform.SINE, Waveform.SQUARE, Waveform.CHECKERBOARD)
    imaging: tuple[str, ...] = IMAGING_MODELS
    texture_kinds: tuple[str, ...] = ()  # () : every kind this installation renders
    texture_seeds: tuple[int, ...] = (101, 102)
    texture_imaging: tuple[str, ...] = (*TEXTURE_IMAGING, "point")
    settle_s: float = 0.15
    min_measure_s: float = 0.5
    max_measure_s: float = 1.0
    seed: int = 11  # grating phases

    def kinds(self) -> tuple[str, ...]:
        return self.texture_kinds or tuple(str(k) for k in texture_kinds())


@dataclass(frozen=True)
class HeldOutPoint:
    set: str  # "gratings" or "textures"
    detector: str
    stimulus: str  # waveform or texture kind
    imaging: str
    period_deg: float  # NaN for textures
    seed: int  # texture seed (gratings: -1)
    frame_rate_hz: float
    omega_true_deg_s: float
    omega_decoded_deg_s: float
    valid_fraction: float

    @property
    def aliased(self) -> bool:
        """A grating whose temporal frequency is at or above half the frame rate: no detector
        can decode it (its frames are those of a slower grating, or of one moving backwards)."""
        return math.isfinite(self.period_deg) and self.omega_true_deg_s / self.period_deg >= 0.5 * self.frame_rate_hz

    @property
    def relative_error(self) -> float:
        if not math.isfinite(self.omega_decoded_deg_s):
            return 1.0
        return abs(self.omega_decoded_deg_s - self.omega_true_deg_s) / self.omega_true_deg_s


def _decode_all(
    frames: np.ndarray, detectors: Sequence[str], config: AVDMConfig, peers: PeersConfig, settle: int, rate_hz: float
) -> list[tuple[str, float, float]]:
    out = []
    for name in detectors:
        det = get_detector(name, config, peers, frames.shape[1:])
        values = []
        for i in range(frames.shape[0]):
            est = det.step(frames[i], i / rate_hz)
            if i >= settle and est.valid:
                values.append(est.omega_deg_s)
        n = frames.shape[0] - settle
        out.append((name, float(np.mean(values)) if values else math.nan, len(values) / n))
    return out


def heldout_jobs(spec: HeldOutSpec, eye: Eye) -> list[tuple[str, str, str, float, int, float, float]]:
    """(set, stimulus, imaging, period, seed, omega, phase) of every held-out point for ``eye``."""
    rng = np.random.default_rng(spec.seed)
    jobs: list[tuple[str, str, str, float, int, float, float]] = []
    for im in spec.imaging:
        for wf in spec.waveforms:
            for lam in spec.periods_deg:
                for om in spec.omegas_deg_s:
                    jobs.append(("gratings", str(wf), im, lam, -1, om, float(rng.uniform(0.0, 360.0))))
    for im in spec.texture_imaging:
        for kind in spec.kinds():
            for seed in spec.texture_seeds:
                for om in spec.omegas_deg_s:
                    jobs.append(("textures", kind, im, math.nan, seed, om, 0.0))
    return jobs


def run_heldout(
    spec: HeldOutSpec,
    eye: Eye,
    detectors: Sequence[str],
    config: AVDMConfig,
    peers: PeersConfig,
    progress: Callable[[int, int], None] | None = None,
) -> list[HeldOutPoint]:
    """Every held-out point shown to a fresh instance of each detector (mean of the valid
    estimates after ``settle_s``, over at least one temporal period for gratings)."""
    rate = eye.frame_rate_hz
    settle = max(round(spec.settle_s * rate), config.warm_up_frames + 1)  # at 30 Hz the warm-up is 0.4 s
    jobs = heldout_jobs(spec, eye)
    out: list[HeldOutPoint] = []
    for n, (kind_set, stim, im, lam, seed, om, phase) in enumerate(jobs):
        e = imaging_eye(eye, im)
        if kind_set == "gratings":
            g = Grating(lam, om, spec.contrast, Waveform(stim), 1, phase)
            seconds = min(spec.max_measure_s, max(spec.min_measure_s, lam / om))
            frames = grating_frames(g, e, settle + round(seconds * rate))
        else:
            frames = texture_frames(Texture(TextureKind(stim), om, seed=seed), e, settle + round(spec.min_measure_s * rate))
        for name, decoded, valid in _decode_all(frames, detectors, config, peers, settle, rate):
            out.append(HeldOutPoint(kind_set, name, stim, im, lam, seed, rate, om, decoded, valid))
        if progress:
            progress(n + 1, len(jobs))
    return out


@dataclass(frozen=True)
class SetMetrics:
    set: str  # gratings, gratings/<imaging>, textures, textures/<kind>, textures/point, ...
    detector: str
    points: int
    median_rel_error: float
    p90_rel_error: float
    valid_fraction: float


def _summary(name: str, detector: str, rs: list[HeldOutPoint]) -> SetMetrics:
    err = np.array([r.relative_error for r in rs])
    return SetMetrics(
        name,
        detector,
        len(rs),
        float(np.median(err)) if err.size else math.nan,
        float(np.percentile(err, 90)) if err.size else math.nan,
        float(np.mean([r.valid_fraction for r in rs])) if rs else math.nan,
    )


def heldout_metrics(results: Iterable[HeldOutPoint]) -> list[SetMetrics]:
    """Per detector: gratings over every imaging model (not aliased) and per imaging model;
    natural textures through cameras (box, Gaussian) pooled, per kind, and point-sampled apart."""
    rs = list(results)
    out: list[SetMetrics] = []
    for det in dict.fromkeys(r.detector for r in rs):
        mine = [r for r in rs if r.detector == det]
        grat = [r for r in mine if r.set == "gratings" and not r.aliased]
        if grat:
            out.append(_summary("gratings", det, grat))
        for im in dict.fromkeys(r.imaging for r in grat):
            out.append(_summary(f"gratings/{im}", det, [r for r in grat if r.imaging == im]))
        for wf in dict.fromkeys(r.stimulus for r in grat):
            out.append(_summary(f"gratings/{wf}", det, [r for r in grat if r.stimulus == wf]))
        tex = [r for r in mine if r.set == "textures"]
        cams = [r for r in tex if r.imaging != "point"]
        if cams:
            out.append(_summary("textures", det, cams))
        for kind in dict.fromkeys(r.stimulus for r in cams):
            out.append(_summary(f"textures/{kind}", det, [r for r in cams if r.stimulus == kind]))
        point = [r for r in tex if r.imaging == "point"]
        if point:
            out.append(_summary("textures/point", det, point))
    return out


# Frame rates ----------------------------------------------------------------------------

RATES_HZ = (30.0, 60.0, 90.0, 120.0, 200.0)
RATE_SPEED_BANDS = ((25.0, 400.0), (401.0, 700.0))


def rate_spec() -> HeldOutSpec:
    """The frame-rate set: a Gaussian eye of one pitch; sine and square gratings at three
    held-out periods and every natural texture kind at two seeds, 25-700 deg/s."""
    return HeldOutSpec(
        periods_deg=(19.0, 38.0, 72.0),
        omegas_deg_s=(25.0, 50.0, 100.0, 220.0, 300.0, 400.0, 550.0, 700.0),
        waveforms=(Waveform.SINE, Waveform.SQUARE),
        imaging=("gauss1",),
        texture_seeds=(101, 102),
        texture_imaging=("box",),
    )


def rate_metrics(results: Iterable[HeldOutPoint]) -> list[SetMetrics]:
    """Per detector and frame rate: gratings below temporal Nyquist and textures pooled, by
    speed band (25-400 and 401-700 deg/s)."""
    rs = list(results)
    out = []
    for det in dict.fromkeys(r.detector for r in rs):
        for rate in sorted({r.frame_rate_hz for r in rs}):
            mine = [r for r in rs if r.detector == det and r.frame_rate_hz == rate and not r.aliased]
            for lo, hi in RATE_SPEED_BANDS:
                band = [r for r in mine if lo <= r.omega_true_deg_s <= hi]
                out.append(_summary(f"{rate:g}Hz/{lo:g}-{hi:g}", det, band))
    return out
