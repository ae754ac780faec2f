"""Figures (the only module that imports matplotlib; headless Agg backend)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from avdm_uav.experiments.gratings import PointResult

_COLORS = plt.get_cmap("viridis")


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _series(results: Sequence[PointResult], **match) -> list[PointResult]:
    return sorted(
        (r for r in results if all(getattr(r, k) == v for k, v in match.items())),
        key=lambda r: r.omega_true_deg_s,
    )


def grating_decoding_figure(results: Sequence[PointResult], path: Path, detectors: Sequence[str], contrast: float) -> Path:
    """Paper Fig 4: decoded vs true omega per spatial period, one panel per detector and waveform."""
    waveforms = [w for w in ("sine", "square") if any(r.waveform == w for r in results)]
    periods = sorted({r.period_deg for r in results})
    fig, axes = plt.subplots(len(detectors), len(waveforms), figsize=(5.2 * len(waveforms), 4.2 * len(detectors)), squeeze=False)
    top = max(r.omega_true_deg_s for r in results)
    for i, det in enumerate(detectors):
        for j, wf in enumerate(waveforms):
            ax = axes[i][j]
            for k, lam in enumerate(periods):
                s = _series(results, detector=det, waveform=wf, period_deg=lam, contrast=contrast, direction=1)
                ax.plot(
                    [r.omega_true_deg_s for r in s],
                    [r.omega_decoded_deg_s for r in s],
                    "o-",
                    ms=3,
                    color=_COLORS(k / max(1, len(periods) - 1)),
                    label=f"{lam:g} deg",
                )
            ax.plot([0, top], [0, top], "k--", lw=0.8, label="truth")
            ax.set_xlim(0, top)
            ax.set_ylim(0, 1.3 * top)
            ax.set_title(f"{det}: {wf} gratings, C = {contrast:g}")
            ax.set_xlabel("true angular velocity (deg/s)")
            ax.set_ylabel("decoded angular velocity (deg/s)")
            ax.legend(fontsize=7, title="period", title_fontsize=7)
    return _save(fig, path)


def contrast_figure(results: Sequence[PointResult], path: Path, detectors: Sequence[str], omega_deg_s: float) -> Path:
    """Decoded / true omega against contrast, per detector (median over periods, range shaded)."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), squeeze=False)
    for j, wf in enumerate(("sine", "square")):
        ax = axes[0][j]
        for k, det in enumerate(detectors):
            pts = [
                r
                for r in results
                if r.detector == det and r.waveform == wf and r.direction == 1 and r.omega_true_deg_s == omega_deg_s
            ]
            cs = sorted({r.contrast for r in pts})
            ratios = [[r.omega_decoded_deg_s / r.omega_true_deg_s for r in pts if r.contrast == c] for c in cs]
            med = [np.nanmedian(v) if v else math.nan for v in ratios]
            lo = [np.nanmin(v) if v else math.nan for v in ratios]
            hi = [np.nanmax(v) if v else math.nan for v in ratios]
            color = plt.get_cmap("tab10")(k)
            ax.plot(cs, med, "o-", color=color, label=det)
            ax.fill_between(cs, lo, hi, color=color, alpha=0.12)
        ax.axhline(1.0, color="k", ls="--", lw=0.8)
        ax.set_ylim(0, 2.5)
        ax.set_title(f"{wf} gratings at {omega_deg_s:g} deg/s (band: range over periods)")
        ax.set_xlabel("Michelson contrast")
        ax.set_ylabel("decoded / true omega")
        ax.legend(fontsize=7)
    return _save(fig, path)


def detectors_figure(results: Sequence[PointResult], path: Path, detectors: Sequence[str], contrast: float) -> Path:
    """Every detector side by side: decoded vs true omega, all periods and waveforms (log-log)."""
    n = len(detectors)
    cols = min(3, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.3 * cols, 3.9 * rows), squeeze=False)
    marks = {"sine": "o", "square": "s", "checkerboard": "^"}
    lo = min(r.omega_true_deg_s for r in results)
    hi = max(r.omega_true_deg_s for r in results)
    periods = sorted({r.period_deg for r in results})
    for idx, det in enumerate(detectors):
        ax = axes[idx // cols][idx % cols]
        for k, lam in enumerate(periods):
            for wf, m in marks.items():
                s = _series(results, detector=det, waveform=wf, period_deg=lam, contrast=contrast, direction=1)
                if s:
                    ax.plot(
                        [r.omega_true_deg_s for r in s],
                        [r.omega_decoded_deg_s for r in s],
                        m,
                        ms=3,
                        ls="-",
                        lw=0.6,
                        color=_COLORS(k / max(1, len(periods) - 1)),
                    )
        ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylim(lo / 4, hi * 4)
        ax.set_title(det)
        ax.set_xlabel("true omega (deg/s)")
        ax.set_ylabel("decoded omega (deg/s)")
    for idx in range(n, rows * cols):
        axes[idx // cols][idx % cols].axis("off")
    fig.suptitle(f"All detectors, C = {contrast:g}; colour: period (light = wide); o sine, s square, ^ checkerboard", fontsize=9)
    return _save(fig, path)


def direction_figure(results: Sequence[PointResult], path: Path, detectors: Sequence[str]) -> Path:
    """What each detector reports for motion against the preferred direction.

    Sine gratings, except for optical flow, which cannot see 1-D gratings (the aperture
    problem leaves its 2-D solve singular): it is shown on checkerboards.
    """
    fig, axes = plt.subplots(1, len(detectors), figsize=(4.3 * len(detectors), 3.9), squeeze=False)
    periods = sorted({r.period_deg for r in results})
    for j, det in enumerate(detectors):
        ax = axes[0][j]
        wf = "checkerboard" if det == "farneback" else "sine"
        for k, lam in enumerate(periods):
            s = _series(results, detector=det, waveform=wf, period_deg=lam, direction=-1)
            ax.plot(
                [r.omega_true_deg_s for r in s],
                [r.omega_decoded_deg_s / r.omega_true_deg_s for r in s],
                "o-",
                ms=3,
                color=_COLORS(k / max(1, len(periods) - 1)),
                label=f"{lam:g} deg",
            )
        ax.axhline(-1.0, color="k", ls="--", lw=0.8, label="truth (-1)")
        ax.axhline(0.0, color="grey", lw=0.5)
        ax.set_xscale("log")
        ax.set_ylim(-1.6, 1.6)
        ax.set_title(f"{det}: {wf} moving the other way")
        ax.set_xlabel("true speed (deg/s)")
        ax.set_ylabel("decoded / |true| (signed)")
        ax.legend(fontsize=7)
    return _save(fig, path)
