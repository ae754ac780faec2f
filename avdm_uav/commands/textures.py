"""``avdm-uav textures``: every detector over every ground kind, seen by the simulator's camera.

See :mod:`avdm_uav.experiments.textures` for the sweep and its truth. Writes
``textures.json`` (spec, metrics, every point), ``textures_decoding.png`` (decoded vs true
omega per ground) and ``bias_height.png`` (bias vs height per detector), and prints the table.
The two figures are drawn here with matplotlib's headless backend (``avdm_uav.plots`` holds
the grating sweep's figures, which take grating points).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from avdm_common.configio import to_mapping
from avdm_common.errors import AVDMError
from avdm_uav.detectors import available_detectors, get_detector
from avdm_uav.detectors.config import PeersConfig
from avdm_uav.experiments import textures as tx
from avdm_uav.model import AVDMConfig
from avdm_uav.progress import Progress
from sim_bridge.textures import PHOTOS_EXTRA, TextureKind, photo_available

QUICK = tx.TexturesSpec(
    grounds=("sine", "pink", "gravel", "photo-grass"),
    heights_m=(0.5, 2.0, 5.0),
    omegas_deg_s=(100.0, 400.0),
    settle_s=0.12,
    measure_s=0.2,
    fault_measure_s=0.3,
)


def _pct(x: float) -> str:
    return "  n/a" if not math.isfinite(x) else f"{100 * x:5.1f}%"


def _signed(x: float) -> str:
    return "   n/a" if not math.isfinite(x) else f"{100 * x:+6.1f}"


def format_table(gms: Sequence[tx.GroundMetrics], sums: Sequence[tx.DetectorSummary], spec: tx.TexturesSpec, cos2: float) -> str:
    heights = [f"{h:g}" for h in spec.heights_m]
    cam = spec.camera
    lines = [
        f"Flat ground, the simulator's camera ({cam.rows} x {cam.cols}, {cam.effective_pixel_pitch_deg:g} deg, "
        f"{cam.frame_rate_hz:g} Hz, noise {cam.noise_std:g}), the companion's central {spec.roi_rows} rows; "
        f"heights {min(spec.heights_m):g}-{max(spec.heights_m):g} m, omega {min(spec.omegas_deg_s):g}-{max(spec.omegas_deg_s):g} deg/s.",
        f"Truth: nadir v/h x {cos2:.3f} (mean cos^2 theta over the region's rows); relative error = (decoded - truth) / truth.",
        "",
        f"{'detector':<12} {'ground':<13} {'median':>7} {'p90':>7} "
        + " ".join(f"{'b@' + h + 'm':>7}" for h in heights)
        + f" {'valid':>6} {'featureless':>11}",
    ]
    for g in gms:
        flat = (
            "" if not g.featureless_points else f"{g.featureless_points:>3} ({_pct(g.featureless_valid_fraction).strip()} valid)"
        )
        lines.append(
            f"{g.detector:<12} {g.ground:<13} {_pct(g.median_rel_error):>7} {_pct(g.p90_rel_error):>7} "
            + " ".join(f"{_signed(g.bias_by_height.get(h, math.nan)):>7}" for h in heights)
            + f" {_pct(g.valid_fraction):>6} {flat}"
        )
    first = [g for g in gms if g.detector == gms[0].detector] if gms else []
    lines.append(f"{'texture rms':<12} {'(no noise)':<13} {'':>7} {'':>7} " + " ".join(f"{'':>7}" for _ in heights))
    for g in first:
        lines.append(
            f"{'':<12} {g.ground:<13} {'':>7} {'':>7} "
            + " ".join(f"{g.texture_rms_by_height.get(h, math.nan):7.3f}" for h in heights)
        )
    lines += [
        "b@h: median signed error (%) at that height, over the speeds; featureless: points whose region's texture std "
        f"is below {tx.FEATURELESS_SNR:g} x the sensor noise (not in the errors) and the detector's valid share there (ideally 0).",
        "",
        f"{'detector':<12} {'natural med':>11} {'p90':>6} {'(all med':>8} {'p90)':>6} {'gratings med':>12} {'p90':>6}  "
        + " ".join(f"{'sp@' + h:>6}" for h in heights)
        + f"  {'static valid':>12} {'|w| p95':>8} {'drop valid':>10} {'drop err':>8}  targets met",
    ]
    for s in sums:
        met = [k for k, ok in s.targets.items() if ok]
        missed = [k for k, ok in s.targets.items() if not ok]
        lines.append(
            f"{s.detector:<12} {_pct(s.natural_median):>11} {_pct(s.natural_p90):>6} {_pct(s.natural_all_median):>8} "
            f"{_pct(s.natural_all_p90):>6} {_pct(s.grating_median):>12} {_pct(s.grating_p90):>6}  "
            + " ".join(f"{s.spread_by_height.get(h, math.nan):6.1f}" for h in heights)
            + f"  {_pct(s.static_valid_fraction):>12} {s.static_abs_p95_deg_s:8.1f} {_pct(s.drop_valid_fraction):>10} "
            f"{_pct(s.drop_median_rel_error):>8}  {', '.join(met) or '-'}" + (f" (missed: {', '.join(missed)})" if missed else "")
        )
    lines += [
        f"natural: |error| pooled over the natural grounds' textured points (target median <= {100 * tx.TARGET_MEDIAN:g} %, "
        f"p90 <= {100 * tx.TARGET_P90:g} %); all: every point, a featureless one counted as decoded (-100 % if never valid); "
        f"sp@h: spread of the natural grounds' biases at that height, points (target <= {tx.TARGET_SPREAD_POINTS:g}).",
        f"static: the natural grounds at {tx.FAULT_HEIGHT_M:g} m, not moving, sensor noise {cam.noise_std:g}: share of valid frames and "
        f"the worst ground's 95th percentile |omega| of those (target: none valid, or < {tx.STATIC_MAX_DEG_S:g} deg/s).",
        f"drop: {tx.FAULT_OMEGA_DEG_S:g} deg/s at {tx.FAULT_HEIGHT_M:g} m with one frame in {spec.drop_every} dropped: the lowest ground's "
        f"share of valid delivered frames (target >= {100 * tx.DROP_MIN_VALID:g} %) and the median |error|.",
        "",
        f"What the companion acts on (valid and confidence >= {tx.USABLE_CONFIDENCE:g}; less sure estimates hold the altitude), "
        "natural grounds' textured points; not the targets' measure:",
        f"{'detector':<12} {'usable':>7} {'med':>6} {'p90':>6}  " + " ".join(f"{'sp@' + h:>6}" for h in heights),
    ]
    for s in sums:
        lines.append(
            f"{s.detector:<12} {_pct(s.usable_fraction):>7} {_pct(s.usable_natural_median):>6} {_pct(s.usable_natural_p90):>6}  "
            + " ".join(f"{s.usable_spread_by_height.get(h, math.nan):6.1f}" for h in heights)
        )
    lines.append(
        "usable: share of those frames; med, p90: |error| of the usable estimates' mean per point (-100 % with none); "
        "sp@h: spread of the grounds' biases from them."
    )
    return "\n".join(lines)


def _usable(
    detectors: Sequence[str], config: AVDMConfig, peers: PeersConfig, shape: tuple[int, int]
) -> tuple[list[str], dict[str, str]]:
    """The detectors that can be built for the region of interest, and why the others cannot."""
    ok, skipped = [], {}
    for name in detectors:
        try:
            get_detector(name, config, peers, shape)
        except AVDMError as exc:
            skipped[name] = str(exc)
        else:
            ok.append(name)
    return ok, skipped


def _prepare_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"--out {out}: cannot create the directory ({exc.strerror or exc})") from None
    if not os.access(out, os.W_OK):
        raise ValueError(f"--out {out}: the directory is not writable")


def run(
    out: Path,
    detectors: Sequence[str] | None = None,
    config: AVDMConfig | None = None,
    peers: PeersConfig | None = None,
    spec: tx.TexturesSpec | None = None,
    jobs: int = 1,
    quiet: bool = False,
) -> list[tx.DetectorSummary]:
    spec = spec if spec is not None else tx.TexturesSpec()
    peers = peers if peers is not None else PeersConfig()
    cam = spec.camera
    rows, cols = spec.roi_shape
    config = (config if config is not None else AVDMConfig()).with_camera(
        cam.effective_pixel_pitch_deg, cam.frame_rate_hz, rows, cols
    )
    names = list(detectors) if detectors else list(available_detectors())
    unknown = [d for d in names if d not in available_detectors()]
    if unknown:
        raise ValueError(f"unknown detector {unknown[0]!r}; available: {', '.join(available_detectors())}")
    _prepare_out(out)
    say = (lambda msg: None) if quiet else (lambda msg: print(msg, file=sys.stderr))
    names, skipped = _usable(names, config, peers, spec.roi_shape)
    for name, why in skipped.items():
        say(f"textures: skipped detector {name}: {why}")
    if not names:
        raise ValueError("no detector can be built for this camera's region of interest")
    grounds = list(spec.grounds)
    if not photo_available():
        photos = [g for g in grounds if tx.GROUNDS[g].texture.kind is TextureKind.PHOTO]
        if photos:
            say(f"textures: skipped grounds {', '.join(photos)}: scikit-image is not installed ({PHOTOS_EXTRA})")
            for g in photos:
                skipped[g] = f"scikit-image is not installed ({PHOTOS_EXTRA})"
            grounds = [g for g in grounds if g not in photos]
    spec = dataclasses.replace(spec, grounds=tuple(grounds))
    if jobs > 1 and importlib.util.find_spec("dask") is None:
        say(f"textures: Dask (the sweep extra: pip install -e '.[sweep]') is not installed: one process, not {jobs}")
        jobs = 1
    bar = Progress("textures", stream=None if quiet else sys.stderr)
    t0 = time.perf_counter()
    results = tx.run_sweep(spec, names, config, peers, jobs=jobs, progress=bar.update)
    bar.close()
    wall_s = time.perf_counter() - t0
    gms = tx.ground_metrics(results)
    sums = tx.summaries(results, gms)
    cos2 = tx.roi_cos2(cam, spec.roi_rows)
    doc = {
        "spec": to_mapping(spec),
        "truth": {"omega": "nadir v / h times roi_cos2", "roi_cos2": cos2, "roi_rows": spec.roi_rows},
        "grounds": {g: {"family": tx.GROUNDS[g].family, "texture": to_mapping(tx.GROUNDS[g].texture)} for g in grounds},
        "detectors": names,
        "skipped": skipped,
        "jobs": jobs,
        "wall_s": round(wall_s, 2),
        "summary": [dataclasses.asdict(s) for s in sums],
        "grounds_metrics": [dataclasses.asdict(g) for g in gms],
        "points": [dataclasses.asdict(r) for r in results],
    }
    (out / "textures.json").write_text(json.dumps(doc, indent=1, allow_nan=True) + "\n")
    _decoding_figure(results, out / "textures_decoding.png", names, grounds)
    _bias_figure(gms, out / "bias_height.png", names)
    if not quiet:
        print(format_table(gms, sums, spec, cos2))
        print(f"wrote {out / 'textures.json'} and figures in {out} ({wall_s:.0f} s, {jobs} job{'s' if jobs > 1 else ''})")
    return sums


def _decoding_figure(results: Sequence[tx.PointResult], path: Path, detectors: Sequence[str], grounds: Sequence[str]) -> None:
    """Decoded vs true (region) omega, one panel per ground, one line per detector (median over
    heights); no valid estimate is drawn on the floor, above the axis on its top, both marked."""
    import numpy as np
    from matplotlib.lines import Line2D

    from avdm_uav import plots

    cols = min(4, len(grounds))
    rows_n = math.ceil(len(grounds) / cols)
    fig, axes = plots.figure(rows_n, cols, figsize=(3.8 * cols + 2.0, 3.5 * rows_n), sharey=True)
    colors = [f"C{i}" for i in range(10)]
    top = max(r.omega_roi_deg_s for r in results if r.case == "sweep")
    ceiling = top * 1.3
    for k, ground in enumerate(grounds):
        ax = axes[k // cols][k % cols]
        ax.plot([0, top], [0, top], color="0.6", lw=0.8, ls="--")
        for i, det in enumerate(detectors):
            color = colors[i % len(colors)]
            rs = [r for r in results if r.case == "sweep" and r.ground == ground and r.detector == det]
            truths = sorted({r.omega_roi_deg_s for r in rs})
            xs = [r.omega_roi_deg_s for r in rs]
            ys = [r.omega_decoded_deg_s for r in rs]
            ax.scatter(xs, ys, s=6, color=color, alpha=0.35)
            vals = [[r.omega_decoded_deg_s for r in rs if r.omega_roi_deg_s == t] for t in truths]
            med = [float(np.nanmedian(v)) if np.isfinite(v).any() else math.nan for v in vals]
            ax.plot(truths, med, color=color, lw=1.2, label=det)
            xa, ya = np.asarray(xs, dtype=np.float64), np.asarray(ys, dtype=np.float64)
            high, low = ya > ceiling, ~np.isfinite(ya) | (ya < 0)
            if high.any():  # (an empty unclipped line would stretch the layout to the origin)
                ax.plot(xa[high], np.full(int(high.sum()), ceiling), clip_on=False, **{**plots.BEYOND_MARKER, "color": color})
            if low.any():
                ax.plot(xa[low], np.zeros(int(low.sum())), clip_on=False, **{**plots.FLOOR_MARKER, "color": color})
        ax.set_title(ground, fontsize=9)
        ax.set_xlim(0, top * 1.05)
        ax.set_ylim(0, ceiling)
        ax.set_xlabel("true omega (region) [deg/s]", fontsize=8)
        if k % cols == 0:
            ax.set_ylabel("decoded [deg/s]", fontsize=8)
    for k in range(len(grounds), rows_n * cols):
        axes[k // cols][k % cols].axis("off")
    handles, labels = axes[0][0].get_legend_handles_labels()
    handles += [Line2D([], [], color="0.6", lw=0.8, ls="--"), Line2D([], [], **{**plots.FLOOR_MARKER, "color": "0.3"}),
                Line2D([], [], **{**plots.BEYOND_MARKER, "color": "0.3"})]  # fmt: skip
    labels += ["truth", "no valid estimate (drawn at 0)", plots.BEYOND_LABEL]
    fig.legend(handles, labels, loc="outside right upper", fontsize=8)
    plots.save(fig, path, dpi=100)


def _bias_figure(gms: Sequence[tx.GroundMetrics], path: Path, detectors: Sequence[str]) -> None:
    """Median signed error vs height, one panel per detector, one line per ground (gratings
    dashed); beyond +-100 % drawn on the edge, featureless heights (NaN) marked at 0."""
    from matplotlib.lines import Line2D

    from avdm_uav import plots

    cols = min(4, len(detectors))
    rows_n = math.ceil(len(detectors) / cols)
    fig, axes = plots.figure(rows_n, cols, figsize=(3.8 * cols + 2.2, 3.3 * rows_n), sharey=True)
    grounds = list(dict.fromkeys(g.ground for g in gms))
    colors = [f"C{i}" for i in range(10)] + ["0.2", "tab:olive", "tab:cyan"]
    styles = {}
    for k, det in enumerate(detectors):
        ax = axes[k // cols][k % cols]
        ax.axhspan(-5, 5, color="0.92")
        for g in (g for g in gms if g.detector == det):
            hs = [float(h) for h in g.bias_by_height]
            bs = [100 * b for b in g.bias_by_height.values()]
            color = colors[grounds.index(g.ground) % len(colors)]
            ls = "--" if g.family == "grating" else "-"
            styles[g.ground] = (color, ls)
            ax.plot(hs, bs, marker="o", ms=3, color=color, ls=ls, label=g.ground)
            for h, b in zip(hs, bs, strict=True):
                if not math.isfinite(b):
                    ax.plot([h], [0.0], **{**plots.FLOOR_MARKER, "color": color})
                elif abs(b) > 100:
                    ax.plot([h], [math.copysign(100, b)], clip_on=False, **{**plots.BEYOND_MARKER, "color": color,
                            "marker": "^" if b > 0 else "v"})  # fmt: skip
        ax.set_xscale("log")
        hs = sorted({float(h) for g in gms for h in g.bias_by_height})
        ax.set_xticks(hs, [f"{h:g}" for h in hs], fontsize=7)
        ax.minorticks_off()
        ax.set_title(det, fontsize=9)
        ax.set_xlabel("height [m]", fontsize=8)
        if k % cols == 0:
            ax.set_ylabel("bias [%]", fontsize=8)
        ax.set_ylim(-100, 100)
    for k in range(len(detectors), rows_n * cols):
        axes[k // cols][k % cols].axis("off")
    handles = [Line2D([], [], color=c, ls=ls, marker="o", ms=3) for c, ls in styles.values()]
    labels = list(styles)
    handles += [Line2D([], [], color="0.92", lw=6), Line2D([], [], **{**plots.BEYOND_MARKER, "color": "0.3"}),
                Line2D([], [], **{**plots.FLOOR_MARKER, "color": "0.3"})]  # fmt: skip
    labels += ["within 5 %", "beyond +-100 % (drawn at the edge)", "featureless there (no bias)"]
    fig.legend(handles, labels, loc="outside right upper", fontsize=7)
    plots.save(fig, path, dpi=100)
