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
from avdm_uav.model.certainty import coherence
from avdm_uav.model.config import MultiscaleConfig, SaturationTable
from avdm_uav.model.decoder import michelson, normalised_response, period_from_boundaries
from avdm_uav.model.estimate import Invalid
from avdm_uav.model.fit import build_curves, fit_paper_decoder, fit_power_law, usable_period_rows
from avdm_uav.model.multiscale import scale_config, usable_factors
from avdm_uav.model.pooling import Pyramid
from avdm_uav.stimuli import Eye, Grating, Imaging, Texture, TextureKind, Waveform, grating_frames, texture_frames, texture_seen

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
    # The tables' correction for natural textures (config.SaturationTable): the generated kinds
    # (no photograph: those are held out) at these seeds and feature sizes (the evaluation uses
    # seeds 101 and 102 at 6 deg), through the multiscale widths, at every speed node.
    saturation: bool = True
    saturation_kinds: tuple[str, ...] = ("pink", "dots", "grass", "gravel")
    saturation_seeds: tuple[int, ...] = (1, 2)
    saturation_scales_deg: tuple[float, ...] = (4.0, 9.0)
    saturation_span_deg: float = 30.0  # a texture is measured while it moves this far (within the min/max measure)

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


# The tables' correction for natural textures ---------------------------------------------
#
# A scale's table is indexed by the period estimate and fitted on gratings. Natural ground
# with the same period estimate saturates differently once its image moves about a pixel per
# frame (docs/MODEL.md, "Frame rates and their limits"), and no single measured variable puts
# gratings and textures on one curve; (sharpness, kappa, log q) with textures in the fit does.
# The correction is the residual of the table, log(omega / omega_table), measured on the
# gratings of the table's own fit set and on natural textures of the fit's seeds, averaged
# with a Gaussian kernel onto a grid in those three coordinates, and pulled to 0 where the fit
# saw nothing (the grating table then stands alone).

SATURATION_SHARPNESS_NODES = tuple(round(0.1 * i, 1) for i in range(11))  # 0 .. 1
SATURATION_KAPPA_NODES = tuple(round(-0.5 + 0.1 * i, 1) for i in range(16))  # -0.5 .. 1
# Kernel widths: half a node spacing along each axis (sharpness, kappa, log q: the speed nodes'
# step), and the weight of "no correction", one point's at zero distance. Chosen within the fit
# set alone (each texture kind left out in turn, gratings in halves, at 30 and 60 frames/s):
# half a spacing beat one and two on every scale (30 Hz, 4 x 4, 100-700 deg/s: the left-out kind
# 5.7 / 17.0 % against 6.3 / 17.9 and 9.1 / 22.7; uncorrected 13.1 / 28.3), a grid of half the
# spacing gave no clear gain for four times the size, and priors of 0.3 and 3 no consistent one.
# No evaluation set was used.
SATURATION_WIDTH_NODES = 0.5
SATURATION_PRIOR_WEIGHT = 1.0
# A scale is fitted on speeds at which its image moves at most this many of its pixels per frame:
# beyond, the one-frame correlator aliases (its features fold back onto slower motion) and nothing
# can be decoded; the blend leaves a finer scale for a coarser one well before.
SATURATION_MAX_SHIFT_PX = 2.0


@dataclass(frozen=True)
class SaturationPoint:
    """One stimulus at one speed at one scale: the window's mean inputs and the table's decode."""

    stimulus: str  # waveform or texture kind
    omega_deg_s: float
    sharpness: float
    kappa: float
    q_deg_s: float
    omega_table_deg_s: float  # the scale's table alone (mean |omega| of its valid frames)

    @property
    def log_ratio(self) -> float:
        return math.log(self.omega_deg_s / self.omega_table_deg_s)


def _saturation_features(model: AVDM, frames: np.ndarray, settle: int, rate_hz: float) -> tuple[float, float, float, float]:
    """Mean (sharpness, kappa, q, |omega| of the table) over the valid frames after ``settle``;
    NaN unless at least half of them are valid."""
    cfg = model.config
    rows: list[tuple[float, float, float, float]] = []
    n = 0
    for i in range(frames.shape[0]):
        est = model.step(frames[i], i / rate_hz)
        if i < settle or est.reason is Invalid.WARMING_UP:
            continue
        n += 1
        if not est.valid:
            continue
        o = model.window_aggregate()
        q, sharp = normalised_response(cfg, o)
        kappa = coherence(o)
        if math.isfinite(q) and math.isfinite(kappa):
            rows.append((sharp, kappa, q, abs(est.omega_deg_s)))
    if n == 0 or len(rows) < 0.5 * n:
        return math.nan, math.nan, math.nan, math.nan
    a = np.asarray(rows)
    return float(a[:, 0].mean()), float(a[:, 1].mean()), float(math.exp(np.log(a[:, 2]).mean())), float(a[:, 3].mean())


def collect_saturation(
    config: AVDMConfig, spec: FitSpec, progress: Callable[[int, int], None] | None = None
) -> dict[int, list[SaturationPoint]]:
    """Per scale of ``config``'s fitted multiscale decoder (its tables, no correction): the
    multiscale fit's gratings (each scale at the periods its table holds) and the generated
    natural textures of ``spec.saturation_*``, through the multiscale fit's imaging models,
    at every speed node."""
    ms = config.decoder.multiscale
    if ms is None or not ms.tables:
        raise ValueError("collect_saturation: the config needs fitted multiscale tables")
    ms = dataclasses.replace(ms, saturation=())
    config = dataclasses.replace(config, decoder=dataclasses.replace(config.decoder, multiscale=ms))
    rng = np.random.default_rng(spec.seed + 2000)
    shape = (config.rows, config.cols)
    factors = usable_factors(ms, shape)
    cfgs = [scale_config(config, k, shape, i) for i, k in enumerate(factors)]
    rate = config.frame_rate_hz
    settle = max(round(spec.settle_s * rate), config.warm_up_frames)
    eyes = fit_eyes(config, spec.multiscale_widths)
    jobs: list[tuple[Eye, object, float]] = []
    for eye in eyes:
        for lam in spec.period_nodes_deg:
            for wf in (Waveform.SINE, Waveform.SQUARE):
                jobs += [(eye, (lam, wf), om) for om in spec.omega_nodes_deg_s]
        for kind in spec.saturation_kinds:
            for seed in spec.saturation_seeds:
                for scale in spec.saturation_scales_deg:
                    texture = Texture(TextureKind(kind), 0.0, seed=seed, scale_deg=scale)
                    jobs += [(eye, texture, om) for om in spec.omega_nodes_deg_s]
    fastest = SATURATION_MAX_SHIFT_PX * config.pixel_pitch_deg * factors[-1] * rate
    jobs = [j for j in jobs if j[2] <= fastest]  # no scale would use it
    out: dict[int, list[SaturationPoint]] = {k: [] for k in factors}
    seen_for: tuple[Eye, Texture] | None = None  # the jobs go texture by texture: the last one's imaged tile
    seen = np.zeros(0)
    for n, (eye, what, om) in enumerate(jobs):
        if isinstance(what, Texture):
            if seen_for != (eye, what):
                seen_for, seen = (eye, what), texture_seen(what, eye)
            span_s = min(spec.max_measure_s, max(spec.min_measure_s, spec.saturation_span_deg / om))
            frames = texture_frames(dataclasses.replace(what, omega_deg_s=om), eye, settle + round(span_s * rate), seen=seen)
            stimulus, period = str(what.kind), math.nan
        else:
            lam, wf = what  # type: ignore[misc]
            g = Grating(lam, om, spec.multiscale_contrast, wf, 1, float(rng.uniform(0.0, 360.0)))
            frames = grating_frames(g, eye, settle + spec.measure_frames(g, rate))
            stimulus, period = str(wf), lam
        for i, (k, cfg) in enumerate(zip(factors, cfgs, strict=True)):
            table = ms.tables[i]
            if math.isfinite(period) and period < table.period_nodes_deg[0] * 0.999:
                continue  # a grating this scale's table does not hold
            if om / rate > SATURATION_MAX_SHIFT_PX * cfg.pixel_pitch_deg:
                continue  # aliased at this scale
            level = Pyramid(shape, k)
            pooled = np.stack([level.pool(f, 1.0).copy() for f in frames])
            sharp, kappa, q, omega_table = _saturation_features(AVDM(cfg, level.shape), pooled, settle, rate)
            if math.isfinite(omega_table) and omega_table > 0.0:
                out[k].append(SaturationPoint(stimulus, om, sharp, kappa, q, omega_table))
        if progress:
            progress(n + 1, len(jobs))
    return out


def fit_saturation_table(
    points: list[SaturationPoint],
    q_nodes_deg_s: tuple[float, ...],
    width_nodes: float = SATURATION_WIDTH_NODES,
    prior_weight: float | None = None,
) -> SaturationTable:
    """The grid of log(omega / omega_table): at each node the Gaussian-kernel mean of the
    points' log ratios (widths ``width_nodes`` node spacings), with a weight
    ``prior_weight`` (default ``SATURATION_PRIOR_WEIGHT``) on 0."""
    prior = SATURATION_PRIOR_WEIGHT if prior_weight is None else prior_weight
    s_nodes, k_nodes = np.asarray(SATURATION_SHARPNESS_NODES), np.asarray(SATURATION_KAPPA_NODES)
    lq_nodes = np.log(np.asarray(q_nodes_deg_s, np.float64))
    spacing = (s_nodes[1] - s_nodes[0], k_nodes[1] - k_nodes[0], float(np.mean(np.diff(lq_nodes))))
    widths = tuple(width_nodes * d for d in spacing)
    ok = [p for p in points if all(math.isfinite(x) for x in (p.sharpness, p.kappa, p.q_deg_s, p.log_ratio)) and p.q_deg_s > 0]
    x = np.array([(p.sharpness, p.kappa, math.log(p.q_deg_s)) for p in ok]).reshape(-1, 3)
    y = np.array([p.log_ratio for p in ok])
    grid = np.stack(np.meshgrid(s_nodes, k_nodes, lq_nodes, indexing="ij"), axis=-1).reshape(-1, 3)
    d2 = np.zeros((grid.shape[0], x.shape[0]))
    for a in range(3):
        d2 += ((grid[:, None, a] - x[None, :, a]) / widths[a]) ** 2
    w = np.exp(-0.5 * d2)
    values = (w @ y) / (w.sum(axis=1) + prior)
    return SaturationTable(
        sharpness_nodes=SATURATION_SHARPNESS_NODES,
        kappa_nodes=SATURATION_KAPPA_NODES,
        q_nodes_deg_s=tuple(q_nodes_deg_s),
        log_ratio=tuple(float(f"{v:.5f}") for v in values),
    )


def fit_saturation(config: AVDMConfig, spec: FitSpec, points: dict[int, list[SaturationPoint]]) -> MultiscaleConfig:
    """``config``'s multiscale settings with one correction per scale from :func:`collect_saturation`."""
    ms = config.decoder.multiscale
    assert ms is not None
    factors = usable_factors(ms, (config.rows, config.cols))
    sat = tuple(fit_saturation_table(points.get(k, []), ms.tables[i].omega_nodes_deg_s) for i, k in enumerate(factors))
    return dataclasses.replace(ms, saturation=sat)
