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


def flight_figure(trace: dict[str, np.ndarray], path: Path, title: str, calibrated_at_s: float, omega_set_deg_s: float) -> Path:
    """Paper Figs 5-7: terrain, trajectory and estimated vs true angular velocity."""
    x = trace["x_m"]
    t = trace["t_s"]
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(12, 6.5), sharex=True, gridspec_kw={"height_ratios": [3, 1.4]})
    terrain = trace["terrain_m"]
    lo = float(np.nanmin(terrain)) - 0.2
    ax.fill_between(x, lo, terrain, color="0.25", label="terrain")
    ax.plot(x, trace["altitude_m"], color="tab:blue", lw=1.6, label="trajectory")
    cal = np.isfinite(calibrated_at_s) and (t >= calibrated_at_s).any()
    if cal:
        k = int(np.argmax(t >= calibrated_at_s))
        ax.axvline(x[k], color="0.5", ls=":", lw=1)
        level = trace["altitude_m"][k]
        ax.plot(x[k:], np.full(x.size - k, level), color="tab:blue", ls="--", lw=0.8, alpha=0.6, label="level flight")
        ax.annotate("calibrated", (x[k], level), textcoords="offset points", xytext=(4, 8), fontsize=8, color="0.4")
    ax.set_ylabel("height (m)")
    ax.set_ylim(lo, float(np.nanmax(trace["altitude_m"])) + 0.4)
    ax.set_title(title)
    axw = ax.twinx()
    axw.plot(x, trace["omega_true_deg_s"], color="0.6", lw=0.8, label="true v/h")
    axw.plot(x, trace["omega_est_deg_s"], color="tab:red", lw=0.8, label="estimated omega")
    if np.isfinite(omega_set_deg_s):
        axw.axhline(omega_set_deg_s, color="tab:red", ls=":", lw=0.8)
    top = np.nanpercentile(np.concatenate([trace["omega_true_deg_s"], trace["omega_est_deg_s"]]), 99.5)
    axw.set_ylim(0, 2.6 * max(top, 1.0))
    axw.set_ylabel("angular velocity (deg/s)", color="tab:red")
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = axw.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="upper left", fontsize=8, ncol=5)
    ax2.plot(x, trace["agl_m"], color="tab:blue", lw=1.2, label="height above ground")
    if cal:
        ax2.plot(x[k:], level - terrain[k:], color="tab:blue", ls="--", lw=0.8, alpha=0.6, label="level flight")
    ax2.axhline(0, color="k", lw=0.6)
    ax2.set_ylabel("AGL (m)")
    ax2.set_xlabel("distance flown (m)")
    ax2.legend(loc="upper left", fontsize=8)
    return _save(fig, path)


def replay_figure(t_s: np.ndarray, replayed: np.ndarray, path: Path, title: str, logged: np.ndarray | None = None,
                  omega_set_deg_s: float | None = None, commands: dict[str, np.ndarray] | None = None) -> Path:  # fmt: skip
    """The estimate over time (and the logged one, and the controller's output, where there are)."""
    rows = 2 if commands else 1
    fig, axes = plt.subplots(rows, 1, figsize=(11, 3.6 * rows), sharex=True, squeeze=False)
    ax = axes[0][0]
    if logged is not None:
        ax.plot(t_s, logged, color="0.65", lw=2.5, label="logged estimate")
    ax.plot(t_s, replayed, color="tab:red", lw=0.8, label="replayed estimate")
    if omega_set_deg_s is not None and math.isfinite(omega_set_deg_s):
        ax.axhline(omega_set_deg_s, color="tab:red", ls=":", lw=0.8, label="omega_set")
    invalid = ~np.isfinite(replayed)
    if invalid.any():
        ax.plot(t_s[invalid], np.zeros(int(invalid.sum())), "|", color="k", ms=6, label="invalid")
    ax.set_ylabel("angular velocity (deg/s)")
    ax.set_title(title)
    ax.legend(fontsize=8, loc="upper right")
    if commands:
        ax2 = axes[1][0]
        for name, values in commands.items():
            ax2.plot(t_s, values, lw=0.9, label=name)
        ax2.set_ylabel("command")
        ax2.legend(fontsize=8, loc="upper right")
    axes[-1][0].set_xlabel("time (s)")
    return _save(fig, path)
