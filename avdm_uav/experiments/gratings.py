"""The moving-grating experiment (paper Fig 4) for any set of detectors.

Each sweep point is one drifting grating shown to a fresh detector for a settling time and a
measurement window of at least one temporal period; the point's decoded omega is the mean
of the valid per-frame estimates in the window, and its spread their standard deviation.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from avdm_uav.detectors import get_detector
from avdm_uav.detectors.config import PeersConfig
from avdm_uav.model import AVDMConfig
from avdm_uav.stimuli import Eye, Grating, Waveform, grating_frames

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
