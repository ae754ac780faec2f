"""``avdm-uav gratings``: the paper's grating sweep (Fig 4) for any detectors, then the
held-out sets (gratings through every imaging model, natural textures) for the same ones.

``run_rates`` measures the frame-rate set for configs fitted at several rates (``avdm-uav fit
--frame-rate-hz R --tau-s 1/R``). Figures here are drawn with ``avdm_uav.plots``' helpers
(constrained layout, legends outside, missing values marked), as the sweep's are."""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from avdm_common.configio import to_mapping
from avdm_uav import plots
from avdm_uav.detectors import available_detectors
from avdm_uav.detectors.config import PeersConfig
from avdm_uav.experiments.gratings import (
    DetectorMetrics,
    HeldOutPoint,
    HeldOutSpec,
    PointResult,
    SetMetrics,
    SweepSpec,
    heldout_metrics,
    metrics,
    rate_metrics,
    rate_spec,
    run_heldout,
    run_sweep,
)
from avdm_uav.model import AVDMConfig
from avdm_uav.progress import Progress
from avdm_uav.stimuli import Eye

if TYPE_CHECKING:
    from matplotlib.axes import Axes

QUICK = SweepSpec(
    periods_deg=(12.0, 38.0, 72.0),
    omegas_deg_s=(50.0, 200.0, 500.0),
    contrasts=(0.2, 1.0),
    min_measure_s=0.3,
    max_measure_s=0.6,
)
QUICK_HELDOUT = HeldOutSpec(
    periods_deg=(19.0, 54.0),
    omegas_deg_s=(50.0, 300.0),
    waveforms=(HeldOutSpec().waveforms[1],),
    imaging=("point", "box"),
    texture_kinds=("pink",),
    texture_seeds=(101,),
    texture_imaging=("box",),
    min_measure_s=0.3,
    max_measure_s=0.6,
)


def eye_for(config: AVDMConfig, acceptance_deg: float | None) -> Eye:
    return Eye(
        rows=config.rows,
        cols=config.cols,
        pixel_pitch_deg=config.pixel_pitch_deg,
        frame_rate_hz=config.frame_rate_hz,
        acceptance_deg=config.pixel_pitch_deg if acceptance_deg is None else acceptance_deg,
    )


def format_table(ms: Sequence[DetectorMetrics]) -> str:
    pct = lambda x: "  n/a" if not math.isfinite(x) else f"{100 * x:5.1f}%"  # noqa: E731
    lines = [
        "Errors over periods 12-72 deg, omega 50-700 deg/s, contrast 0.2-1, sine and square (|decoded - true| / true):",
        f"{'detector':<12} {'median':>7} {'p90':>7} {'sine med':>8} {'square med':>10} {'checker med':>11} {'C0.2 vs C1 max':>14} {'valid':>6} {'reverse':>8}",
    ]
    for m in ms:
        wf = m.by_waveform
        lines.append(
            f"{m.detector:<12} {pct(m.median_rel_error):>7} {pct(m.p90_rel_error):>7} {pct(wf.get('sine', (math.nan,))[0]):>8} "
            f"{pct(wf.get('square', (math.nan,))[0]):>10} {pct(wf.get('checkerboard', (math.nan,))[0]):>11} "
            f"{pct(m.contrast_dev_max):>14} {pct(m.valid_fraction):>6} {m.reverse_ratio_median:>+8.2f}"
        )
    lines.append(
        "reverse: median decoded/true for motion against the preferred direction (-1 is right; + means reported as forward)"
    )
    return "\n".join(lines)


def default_detectors(config: AVDMConfig) -> list[str]:
    """Every registered detector (``avdm-ms`` without fitted tables decodes by q alone)."""
    return list(available_detectors())


def format_sets(ms: Sequence[SetMetrics], title: str) -> str:
    pct = lambda x: "  n/a" if not math.isfinite(x) else f"{100 * x:5.1f}%"  # noqa: E731
    detectors = list(dict.fromkeys(m.detector for m in ms))
    sets = list(dict.fromkeys(m.set for m in ms))
    by = {(m.set, m.detector): m for m in ms}
    lines = [
        title,
        f"{'set':<22} " + " ".join(f"{d:>17}" for d in detectors),
        f"{'':<22} " + " ".join(f"{'median / p90':>17}" for _ in detectors),
    ]
    for name in sets:
        cells = []
        for d in detectors:
            m = by.get((name, d))
            cells.append(f"{pct(m.median_rel_error)} / {pct(m.p90_rel_error)}" if m else "")
        lines.append(f"{name:<22} " + " ".join(f"{c:>17}" for c in cells))
    return "\n".join(lines)


def heldout_figure(ms: Sequence[SetMetrics], path: Path, title: str) -> Path:
    """Median (bar) and p90 (tick) error per set and detector."""
    from matplotlib.lines import Line2D

    detectors = list(dict.fromkeys(m.detector for m in ms))
    sets = list(dict.fromkeys(m.set for m in ms))
    by = {(m.set, m.detector): m for m in ms}
    fig, axes = plots.figure(1, 1, figsize=(max(7.0, 0.9 * len(sets) * len(detectors) / 2.5) + 2.0, 4.6))
    ax = axes[0][0]
    width = 0.8 / len(detectors)
    x = np.arange(len(sets))
    for j, d in enumerate(detectors):
        med = [100 * by[(s, d)].median_rel_error if (s, d) in by else np.nan for s in sets]
        p90 = [100 * by[(s, d)].p90_rel_error if (s, d) in by else np.nan for s in sets]
        pos = x + (j - (len(detectors) - 1) / 2) * width
        ax.bar(pos, med, width, label=f"{d} median")
        ax.scatter(pos, p90, marker="_", s=120, color="k")
        missing = [p for p, m in zip(pos, med, strict=True) if not math.isfinite(m)]
        if missing:  # a set the detector has no result for: said, not left as a gap
            ax.plot(missing, [0.0] * len(missing), **plots.FLOOR_MARKER)
    ax.set_xticks(x, sets, rotation=40, ha="right")
    ax.set_yscale("symlog", linthresh=5)
    ax.set_ylim(bottom=0)
    ax.set_ylabel("|decoded - true| / true, %")
    ax.set_title(title)
    handles, labels = ax.get_legend_handles_labels()
    handles.append(Line2D([], [], marker="_", color="k", ls="none", ms=12))
    labels.append("p90 (tick)")
    plots.legend_outside(ax, handles, labels)
    return plots.save(fig, path)


def decoded_figure(results: Sequence[HeldOutPoint], path: Path, title: str) -> Path:
    """Decoded against true omega, one panel per detector (gratings grey, textures coloured);
    points with no valid estimate (or zero, or negative) drawn on the floor, marked."""
    from matplotlib.lines import Line2D
    from matplotlib.ticker import LogLocator, NullFormatter

    detectors = list(dict.fromkeys(r.detector for r in results))
    kinds = list(dict.fromkeys(r.stimulus for r in results))
    cols = min(4, len(detectors))
    rows = math.ceil(len(detectors) / cols)
    fig, axes = plots.figure(rows, cols, figsize=(3.6 * cols + 2.2, 3.5 * rows), sharey=True)
    lo = min(r.omega_true_deg_s for r in results)
    top = max(r.omega_true_deg_s for r in results)
    floor, ceiling = lo / 4, top * 4
    colors = {k: f"C{i}" for i, k in enumerate(kinds)}
    for idx, d in enumerate(detectors):
        ax = axes[idx // cols][idx % cols]
        mine = [r for r in results if r.detector == d]
        for kind in kinds:
            pts = [r for r in mine if r.stimulus == kind]
            xs = [r.omega_true_deg_s for r in pts]
            ys = np.array([r.omega_decoded_deg_s for r in pts], dtype=np.float64)
            ax.scatter(xs, np.where(ys > 0, ys, np.nan), s=8, color=colors[kind], alpha=0.6)
            plots.log_floor_points(ax, xs, ys, floor, ceiling)
        ax.plot([lo, top], [lo, top], "k--", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylim(floor, ceiling)
        for axis in (ax.xaxis, ax.yaxis):  # decades only: the minor labels (2 x 10^2, 3 x 10^2...) collide
            axis.set_major_locator(LogLocator(base=10))
            axis.set_minor_formatter(NullFormatter())
        ax.set_title(d)
        ax.set_xlabel("true omega, deg/s")
        if idx % cols == 0:
            ax.set_ylabel("decoded omega, deg/s")
    for idx in range(len(detectors), rows * cols):
        axes[idx // cols][idx % cols].axis("off")
    handles = [Line2D([], [], marker="o", color=colors[k], ls="none", ms=4) for k in kinds]
    handles += [
        Line2D([], [], color="k", ls="--", lw=0.8),
        Line2D([], [], **plots.FLOOR_MARKER),
        Line2D([], [], **plots.BEYOND_MARKER),
    ]
    fig.legend(handles, [*kinds, "truth", plots.FLOOR_LABEL, plots.BEYOND_LABEL], loc="outside right upper", fontsize=8)
    fig.suptitle(title)
    return plots.save(fig, path)


def run_heldout_sets(
    out: Path,
    detectors: Sequence[str],
    config: AVDMConfig,
    peers: PeersConfig,
    spec: HeldOutSpec | None = None,
    quiet: bool = False,
) -> list[SetMetrics]:
    """The held-out sets for ``config``'s eye: ``heldout.json``, ``heldout.png``, ``heldout_decoded.png``."""
    spec = spec if spec is not None else HeldOutSpec()
    eye = eye_for(config, None)
    bar = Progress("held-out", stream=None if quiet else sys.stderr)
    t0 = time.perf_counter()
    results = run_heldout(spec, eye, detectors, config, peers, progress=bar.update)
    bar.close()
    ms = heldout_metrics(results)
    doc = {
        "eye": to_mapping(eye),
        "spec": to_mapping(spec),
        "detectors": list(detectors),
        "wall_s": round(time.perf_counter() - t0, 2),
        "metrics": [dataclasses.asdict(m) for m in ms],
        "points": [dataclasses.asdict(r) | {"aliased": r.aliased} for r in results],
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "heldout.json").write_text(json.dumps(doc, indent=1, allow_nan=True) + "\n")
    title = f"held-out sets, {eye.rows} x {eye.cols} eye, {eye.pixel_pitch_deg:g} deg/px, {eye.frame_rate_hz:g} frames/s"
    heldout_figure(ms, out / "heldout.png", title)
    textures = [r for r in results if r.set == "textures" and r.imaging != "point"]
    if textures:
        decoded_figure(textures, out / "heldout_decoded.png", "natural textures")
    if not quiet:
        print(
            format_sets(
                ms,
                f"Held-out sets ({title}); gratings at or above temporal Nyquist left out ({sum(r.aliased for r in results) // max(1, len(detectors))} points):",
            )
        )
        print(f"wrote {out / 'heldout.json'}, heldout.png and heldout_decoded.png")
    return ms


def run_rates(
    out: Path,
    configs: dict[float, AVDMConfig],
    detectors: Sequence[str],
    peers: PeersConfig | None = None,
    quiet: bool = False,
) -> list[SetMetrics]:
    """The frame-rate set (``rate_spec``) for each rate's fitted config: ``rates.json``, ``rates.png``."""
    peers = peers if peers is not None else PeersConfig()
    spec = rate_spec()
    results: list[HeldOutPoint] = []
    for rate, config in sorted(configs.items()):
        eye = eye_for(config, None)
        if eye.frame_rate_hz != rate:
            raise ValueError(f"the config given for {rate:g} Hz runs at {eye.frame_rate_hz:g} Hz")
        bar = Progress(f"rates {rate:g} Hz", stream=None if quiet else sys.stderr)
        results += run_heldout(spec, eye, detectors, config, peers, progress=bar.update)
        bar.close()
    ms = rate_metrics(results)
    out.mkdir(parents=True, exist_ok=True)
    doc = {
        "spec": to_mapping(spec),
        "rates_hz": sorted(configs),
        "detectors": list(detectors),
        "metrics": [dataclasses.asdict(m) for m in ms],
        "points": [dataclasses.asdict(r) | {"aliased": r.aliased} for r in results],
    }
    (out / "rates.json").write_text(json.dumps(doc, indent=1, allow_nan=True) + "\n")
    _rates_figure(results, out / "rates.png")
    if not quiet:
        print(format_sets(ms, "Frame rates: gratings below temporal Nyquist and natural textures, by speed band:"))
        print(f"wrote {out / 'rates.json'} and rates.png")
    return ms


def rate_axes(ax: Axes, speeds: Sequence[float]) -> None:
    """Log speed with the set's speeds as plain ticks; error linear to 10 %, logarithmic to 100 %."""
    from matplotlib.ticker import FixedFormatter, FixedLocator, NullLocator

    ax.set_xscale("log")
    ax.xaxis.set_major_locator(FixedLocator(list(speeds)))
    ax.xaxis.set_major_formatter(FixedFormatter([f"{w:g}" for w in speeds]))
    ax.xaxis.set_minor_locator(NullLocator())
    ax.set_yscale("symlog", linthresh=10, linscale=2)
    ticks = [0, 2, 4, 6, 8, 10, 20, 50, 100]
    ax.yaxis.set_major_locator(FixedLocator(ticks))
    ax.yaxis.set_major_formatter(FixedFormatter([str(t) for t in ticks]))
    ax.yaxis.set_minor_locator(NullLocator())
    ax.set_ylim(0, 110)
    ax.grid(alpha=0.3)


def _rates_figure(results: Sequence[HeldOutPoint], path: Path) -> Path:
    """Median error against speed, one panel per detector, one line per frame rate."""
    detectors = list(dict.fromkeys(r.detector for r in results))
    rates = sorted({r.frame_rate_hz for r in results})
    fig, axes = plots.figure(1, len(detectors), figsize=(4.2 * len(detectors) + 1.6, 4.0), sharey=True)
    for ax, d in zip(axes[0], detectors, strict=True):
        for rate in rates:
            mine = [r for r in results if r.detector == d and r.frame_rate_hz == rate and not r.aliased]
            speeds = sorted({r.omega_true_deg_s for r in mine})
            med = [100 * float(np.median([r.relative_error for r in mine if r.omega_true_deg_s == w])) for w in speeds]
            ax.plot(speeds, med, "o-", ms=3, label=f"{rate:g} Hz")
        ax.axhline(8, color="grey", lw=0.8, ls=":", label="8 %")
        rate_axes(ax, sorted({r.omega_true_deg_s for r in results}))
        ax.set_title(d)
        ax.set_xlabel("omega, deg/s")
    axes[0][0].set_ylabel("median error, % (no estimate: 100 %)")
    plots.legend_outside(axes[0][-1], title="frame rate")
    return plots.save(fig, path)


def run(
    out: Path,
    detectors: Sequence[str] | None = None,
    config: AVDMConfig | None = None,
    peers: PeersConfig | None = None,
    spec: SweepSpec | None = None,
    acceptance_deg: float | None = None,
    quiet: bool = False,
    heldout: HeldOutSpec | None = None,
    with_heldout: bool = True,
) -> list[DetectorMetrics]:
    """The sweep (``gratings.json`` and its figures), then, unless ``with_heldout`` is False, the
    held-out sets (``heldout.json``; with the quick sweep a quick held-out set)."""
    config = config if config is not None else AVDMConfig()
    peers = peers if peers is not None else PeersConfig()
    quick = spec is QUICK
    spec = spec if spec is not None else SweepSpec()
    detectors = list(detectors) if detectors else default_detectors(config)
    unknown = [d for d in detectors if d not in available_detectors()]
    if unknown:
        raise ValueError(f"unknown detector {unknown[0]!r}; available: {', '.join(available_detectors())}")
    eye = eye_for(config, acceptance_deg)
    out.mkdir(parents=True, exist_ok=True)
    bar = Progress("gratings", stream=None if quiet else sys.stderr)
    t0 = time.perf_counter()
    results: list[PointResult] = run_sweep(spec, eye, detectors, config, peers, progress=bar.update)
    bar.close()
    ms = metrics(results)
    doc = {
        "eye": to_mapping(eye),
        "spec": to_mapping(spec),
        "detectors": detectors,
        "wall_s": round(time.perf_counter() - t0, 2),
        "metrics": [dataclasses.asdict(m) for m in ms],
        "points": [dataclasses.asdict(r) for r in results],
    }
    (out / "gratings.json").write_text(json.dumps(doc, indent=1, allow_nan=True) + "\n")
    avdms = [d for d in ("avdm", "avdm-cal") if d in detectors] or detectors[:1]
    top_c = max(spec.contrasts)
    plots.grating_decoding_figure(results, out / "fig4_decoding.png", avdms, contrast=top_c)
    mid_omega = min(spec.omegas_deg_s, key=lambda w: abs(w - 300.0))
    plots.contrast_figure(results, out / "contrast.png", detectors, omega_deg_s=mid_omega)
    mid_c = min(spec.contrasts, key=lambda c: abs(c - 0.6))
    plots.detectors_figure(results, out / "detectors.png", detectors, contrast=mid_c)
    if spec.reverse_contrast is not None:
        plots.direction_figure(
            results, out / "direction.png", [d for d in ("avdm", "avdm-cal", "farneback") if d in detectors] or detectors[:1]
        )
    if not quiet:
        print(format_table(ms))
        print(f"wrote {out / 'gratings.json'} and figures in {out}")
    if with_heldout:
        run_heldout_sets(
            out, detectors, config, peers, heldout if heldout is not None else (QUICK_HELDOUT if quick else None), quiet
        )
    return ms
