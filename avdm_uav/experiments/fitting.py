"""Fitting every decoder on a grating set for one eye (``avdm-uav fit``).

The fit set is deliberately not the evaluation sweep: its periods and speeds are log-spaced
nodes (8-120 deg, 15-1500 deg/s), each shown as a sine and a square wave at two contrasts
and random phases. The evaluation (``avdm-uav gratings``) uses the paper's periods and
other speeds and phases, so its figures measure interpolation, not memory.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from avdm_uav.detectors import get_detector
from avdm_uav.detectors.config import PeersConfig, PowerLaw
from avdm_uav.model import AVDM, AVDMConfig, CalibrationTable, DecoderConfig
from avdm_uav.model import kernels as K
from avdm_uav.model.config import MultiscaleConfig
from avdm_uav.model.decoder import michelson, normalised_response, period_from_boundaries
from avdm_uav.model.estimate import Invalid
from avdm_uav.model.fit import build_curves, fit_paper_decoder, fit_power_law, usable_period_rows
from avdm_uav.model.multiscale import scale_config, usable_factors
from avdm_uav.model.pooling import Pyramid
from avdm_uav.stimuli import Eye, Grating, Imaging, Waveform, grating_frames

PEERS_FITTED = ("hr", "hr-balanced", "c-hr")


def _log_nodes(lo: float, hi: float, n: int) -> tuple[float, ...]:
    return tuple(float(round(v, 3)) for v in np.geomspace(lo, hi, n))


@dataclass(frozen=True)
class FitSpec:
    period_nodes_deg: tuple[float, ...] = _log_nodes(8.0, 120.0, 13)
    omega_nodes_deg_s: tuple[float, ...] = _log_nodes(15.0, 1500.0, 21)
    contrasts: tuple[float, ...] = (0.3, 1.0)
    phases: int = 2
    settle_s: float = 0.15
    min_measure_s: float = 0.4
    max_measure_s: float = 2.0
    seed: int = 1
    # The multiscale decoder's fit set: every grating above also seen through each of these
    # imaging models (FWHM in pitches; 0 is a box pixel), once, at one contrast and phase.
    multiscale_widths: tuple[float, ...] = (0.75, 1.5, 0.0)
    multiscale_contrast: float = 0.6
    multiscale: MultiscaleConfig = field(default_factory=MultiscaleConfig)

    def measure_frames(self, g: Grating, rate_hz: float) -> int:
        period_s = g.period_deg / g.omega_deg_s
        return round(min(self.max_measure_s, max(self.min_measure_s, period_s)) * rate_hz)


@dataclass(frozen=True)
class FitPoint:
    period_deg: float
    omega_deg_s: float
    waveform: str
    contrast: float
    q_deg_s: float  # mean normalised response (the calibrated decoder's input)
    sharpness: float  # mean kappa
    period_est_deg: float  # mean boundary-count period
    paper_feature: float  # mean (1+C)/(2C) sqrt(R), eq 9's input
    peers: dict[str, float]  # mean raw response of each peer


@dataclass(frozen=True)
class FitResult:
    decoder: DecoderConfig
    peers: PeersConfig
    points: list[FitPoint]
    paper_rms_rel_error: float


def _mean(v: list[float]) -> float:
    return float(np.mean(v)) if v else math.nan


def _avdm_features(model: AVDM, frames: np.ndarray, settle: int, rate_hz: float) -> tuple[float, float, float, float]:
    cfg = model.config
    q, kappa, lam, feat = [], [], [], []
    for i in range(frames.shape[0]):
        est = model.step(frames[i], i / rate_hz)
        if i < settle or est.reason is Invalid.WARMING_UP:
            continue
        out = model.window_aggregate()
        qq, kk = normalised_response(cfg, out)
        if math.isfinite(qq):
            q.append(qq)
            kappa.append(kk)
        c = michelson(out[K.S_IMIN], out[K.S_IMAX])
        p = period_from_boundaries(out[K.S_BOUNDARIES], model.shape[0], cfg.pixel_pitch_deg)
        r = out[K.S_CORR_PREF] - cfg.alpha * out[K.S_CORR_NULL]
        if math.isfinite(p) and c > 0 and r > 0:
            lam.append(p)
            feat.append((1.0 + c) / (2.0 * c) * math.sqrt(r))
    return _mean(q), _mean(kappa), _mean(lam), _mean(feat)


def _peer_response(name: str, config: AVDMConfig, peers: PeersConfig, frames: np.ndarray, settle: int, rate_hz: float) -> float:
    det = get_detector(name, config, peers, frames.shape[1:])
    vals = []
    for i in range(frames.shape[0]):
        est = det.step(frames[i], i / rate_hz)
        if i >= settle and est.reason is None and math.isfinite(est.response):
            vals.append(est.response)
    return _mean(vals)


def collect(
    config: AVDMConfig,
    eye: Eye,
    spec: FitSpec,
    peer_names: tuple[str, ...] = PEERS_FITTED,
    peers: PeersConfig | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[FitPoint]:
    """Show the fit set to the model (and the peers), returning mean features per grating."""
    peers = peers if peers is not None else PeersConfig()
    rng = np.random.default_rng(spec.seed)
    model_cfg = dataclasses.replace(config, decoder=DecoderConfig())  # layers only; no decoder needed
    settle = round(spec.settle_s * eye.frame_rate_hz)
    jobs = [
        (lam, om, wf, c)
        for lam in spec.period_nodes_deg
        for om in spec.omega_nodes_deg_s
        for wf in (Waveform.SINE, Waveform.SQUARE)
        for c in spec.contrasts
        for _ in range(spec.phases)
    ]
    points: list[FitPoint] = []
    for k, (lam, om, wf, c) in enumerate(jobs):
        g = Grating(lam, om, c, wf, 1, float(rng.uniform(0.0, 360.0)))
        frames = grating_frames(g, eye, settle + spec.measure_frames(g, eye.frame_rate_hz))
        q, kappa, lam_est, feat = _avdm_features(AVDM(model_cfg, eye.shape), frames, settle, eye.frame_rate_hz)
        peer_vals = {n: _peer_response(n, config, peers, frames, settle, eye.frame_rate_hz) for n in peer_names}
        points.append(FitPoint(lam, om, str(wf), c, q, kappa, lam_est, feat, peer_vals))
        if progress:
            progress(k + 1, len(jobs))
    return points


def _class_means(spec: FitSpec, points: list[FitPoint], waveform: str) -> tuple[np.ndarray, list[float]]:
    """Geometric-mean q per (period, speed) node and mean sharpness per period node."""
    q = np.full((len(spec.period_nodes_deg), len(spec.omega_nodes_deg_s)), np.nan)
    kappa = []
    for i, lam in enumerate(spec.period_nodes_deg):
        mine = [p for p in points if p.waveform == waveform and p.period_deg == lam]
        kappa.append(_mean([p.sharpness for p in mine if math.isfinite(p.sharpness)]))
        for j, om in enumerate(spec.omega_nodes_deg_s):
            v = [p.q_deg_s for p in mine if p.omega_deg_s == om and p.q_deg_s > 0]
            if v:
                q[i, j] = math.exp(float(np.mean(np.log(v))))
    return q, kappa


def _class_curves(spec: FitSpec, points: list[FitPoint], waveform: str):
    """One texture class's curves of the calibrated table (see :func:`build_curves`)."""
    q, kappa = _class_means(spec, points, waveform)
    return build_curves(spec.period_nodes_deg, spec.omega_nodes_deg_s, q, kappa)


def fit_eyes(config: AVDMConfig, widths: tuple[float, ...]) -> list[Eye]:
    """The imaging models of the multiscale fit set: Gaussian widths in pitches, 0 a box."""
    phi = config.pixel_pitch_deg
    base = Eye(config.rows, config.cols, phi, config.frame_rate_hz)
    return [
        dataclasses.replace(base, imaging=Imaging.BOX) if w == 0 else dataclasses.replace(base, acceptance_deg=w * phi)
        for w in widths
    ]


def _settings(config: AVDMConfig, spec: FitSpec) -> MultiscaleConfig:
    """The multiscale settings to fit: the config's (its tables dropped) or the spec's."""
    ms = config.decoder.multiscale
    return dataclasses.replace(ms, tables=()) if ms is not None else spec.multiscale


def collect_multiscale(
    config: AVDMConfig, spec: FitSpec, progress: Callable[[int, int], None] | None = None
) -> dict[int, list[FitPoint]]:
    """The multiscale fit set shown to the model at every scale: per pooling factor, the mean
    q, sharpness and boundary period of each grating (through each imaging model)."""
    rng = np.random.default_rng(spec.seed + 1000)
    ms = _settings(config, spec)
    shape = (config.rows, config.cols)
    factors = usable_factors(ms, shape)
    layers = dataclasses.replace(config, decoder=dataclasses.replace(config.decoder, multiscale=ms))
    cfgs = [scale_config(layers, k, shape, i) for i, k in enumerate(factors)]
    rate = config.frame_rate_hz
    settle = round(spec.settle_s * rate)
    jobs = [
        (eye, lam, om, wf)
        for eye in fit_eyes(config, spec.multiscale_widths)
        for lam in spec.period_nodes_deg
        for om in spec.omega_nodes_deg_s
        for wf in (Waveform.SINE, Waveform.SQUARE)
    ]
    out: dict[int, list[FitPoint]] = {k: [] for k in factors}
    for n, (eye, lam, om, wf) in enumerate(jobs):
        g = Grating(lam, om, spec.multiscale_contrast, wf, 1, float(rng.uniform(0.0, 360.0)))
        frames = grating_frames(g, eye, settle + spec.measure_frames(g, rate))
        for k, cfg in zip(factors, cfgs, strict=True):
            level = Pyramid(shape, k)
            pooled = np.stack([level.pool(f, 1.0).copy() for f in frames])
            q, kappa, lam_est, _ = _avdm_features(AVDM(cfg, level.shape), pooled, settle, rate)
            out[k].append(FitPoint(lam, om, str(wf), g.contrast, q, kappa, lam_est, math.nan, {}))
        if progress:
            progress(n + 1, len(jobs))
    return out


def _scale_table(spec: FitSpec, points: list[FitPoint], min_period_deg: float) -> CalibrationTable:
    """One scale's calibrated table from its points: the period nodes at least
    ``min_period_deg`` whose response is usable for both texture classes."""
    periods = [p for p in spec.period_nodes_deg if p >= min_period_deg * 0.999] or [spec.period_nodes_deg[-1]]
    sub = dataclasses.replace(spec, period_nodes_deg=tuple(periods))
    rows = None
    for wf in (Waveform.SINE, Waveform.SQUARE):
        q, kappa = _class_means(sub, points, str(wf))
        ok = set(usable_period_rows(q, kappa))
        rows = ok if rows is None else rows & ok
    keep = tuple(p for i, p in enumerate(periods) if rows and i in rows)
    if not keep:
        raise ValueError(f"multiscale fit: no usable period at or above {min_period_deg:g} deg")
    sub = dataclasses.replace(spec, period_nodes_deg=keep)
    return CalibrationTable(
        period_nodes_deg=keep,
        omega_nodes_deg_s=spec.omega_nodes_deg_s,
        smooth=_class_curves(sub, points, str(Waveform.SINE)),
        edges=_class_curves(sub, points, str(Waveform.SQUARE)),
    )


def fit_multiscale(config: AVDMConfig, spec: FitSpec, points: dict[int, list[FitPoint]]) -> MultiscaleConfig:
    """The multiscale decoder's tables, one per usable factor, from :func:`collect_multiscale`."""
    ms = _settings(config, spec)
    factors = tuple(sorted(points))
    tables = tuple(
        _scale_table(spec, points[k], ms.min_period_px * k * config.pixel_pitch_deg if k > 1 else 0.0) for k in factors
    )
    return dataclasses.replace(ms, factors=factors, tables=tables)


def fit_all(config: AVDMConfig, spec: FitSpec, points: list[FitPoint], peers: PeersConfig, command: str) -> FitResult:
    """Fit (a, b) of eq 9, the calibrated tables and the peers' power laws from ``points``."""
    table = CalibrationTable(
        period_nodes_deg=spec.period_nodes_deg,
        omega_nodes_deg_s=spec.omega_nodes_deg_s,
        smooth=_class_curves(spec, points, str(Waveform.SINE)),
        edges=_class_curves(spec, points, str(Waveform.SQUARE)),
    )
    # Eq 10 on the paper's own stimulus (sine gratings) inside its ranges of period and speed.
    use = [p for p in points if 10.0 <= p.period_deg <= 90.0 and 20.0 <= p.omega_deg_s <= 1000.0]
    sine = [p for p in use if p.waveform == str(Waveform.SINE)]
    pf = fit_paper_decoder([p.omega_deg_s for p in sine], [p.period_est_deg for p in sine], [p.paper_feature for p in sine])
    decoder = DecoderConfig(
        kind=config.decoder.kind,
        a=float(f"{pf.a:.6g}"),
        b=float(f"{pf.b:.6g}"),
        table=table,
        fitted_pixel_pitch_deg=config.pixel_pitch_deg,
        fitted_frame_rate_hz=config.frame_rate_hz,
        fitted_tau_s=config.tau_s,
        fitted_by=command,
    )
    laws = {"hr": peers.hr.decoder, "hr-balanced": peers.hr_balanced.decoder, "c-hr": peers.c_hr.decoder}
    for name in PEERS_FITTED:
        if not any(name in p.peers for p in use):
            continue  # not measured (fit without the peers): their laws stay as they were
        a, b = fit_power_law([p.omega_deg_s for p in use], [p.peers.get(name, math.nan) for p in use])
        laws[name] = PowerLaw(a=float(f"{a:.6g}"), b=float(f"{b:.6g}"), fitted_by=command)
    fitted_peers = dataclasses.replace(
        peers,
        hr=dataclasses.replace(peers.hr, decoder=laws["hr"]),
        hr_balanced=dataclasses.replace(peers.hr_balanced, decoder=laws["hr-balanced"]),
        c_hr=dataclasses.replace(peers.c_hr, decoder=laws["c-hr"]),
    )
    return FitResult(decoder=decoder, peers=fitted_peers, points=points, paper_rms_rel_error=pf.rms_relative_error)
