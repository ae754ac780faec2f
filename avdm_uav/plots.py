"""Figures (matplotlib, headless Agg backend; the commands' other figures use the helpers here).

Every figure is laid out by matplotlib's constrained layout and saved with a tight bounding
box (no title or label clipped), its legends outside the axes or where they cover least with
a frame, every drawn line named. Axis limits follow the data robustly (percentiles, with what
must be seen, such as omega_set, inside); what falls outside them, zeros and missing values
on log axes included, is drawn on the axis edge with its own marker and legend entry, never
dropped. A flight that crashed, flew away or lost its vision shows it (marked, shaded).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from avdm_uav.experiments.gratings import PointResult

_COLORS = plt.get_cmap("viridis")
DPI = 110
FLOOR_MARKER: dict[str, Any] = {
    "marker": "v",
    "color": "tab:red",
    "ls": "none",
    "ms": 5,
    "mfc": "none",
}  # zero / no estimate on a log axis
BEYOND_MARKER: dict[str, Any] = {"marker": "^", "color": "tab:red", "ls": "none", "ms": 5, "mfc": "none"}  # above the axis
FLOOR_LABEL = "zero, negative or no estimate (drawn at the floor)"
BEYOND_LABEL = "beyond the axis (drawn at its edge)"


def figure(rows: int = 1, cols: int = 1, **kw: Any) -> tuple[Figure, np.ndarray]:
    """``plt.subplots`` with constrained layout and ``squeeze=False``."""
    kw.setdefault("squeeze", False)
    return plt.subplots(rows, cols, layout="constrained", **kw)


def save(fig: Figure, path: Path, dpi: int = DPI) -> Path:
    """Write ``fig`` with a tight bounding box (nothing clipped) and close it."""
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return path


_save = save


def legend_outside(ax: Axes, handles: list[Any] | None = None, labels: list[str] | None = None, **kw: Any) -> Any:
    """The axes' legend to their right, outside the data."""
    if handles is None or labels is None:
        handles, labels = ax.get_legend_handles_labels()
    kw = {"fontsize": 8, "loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "borderaxespad": 0.0, "framealpha": 0.9, **kw}
    return ax.legend(handles, labels, **kw)


def legend_best(ax: Axes, **kw: Any) -> Any:
    """The axes' legend where it covers least, framed."""
    return ax.legend(**{"fontsize": 8, "loc": "best", "framealpha": 0.85, **kw})


def robust_limits(
    values: Iterable[np.ndarray | Sequence[float]],
    include: Iterable[float] = (),
    percentiles: tuple[float, float] = (1.0, 99.0),
    pad: float = 0.1,
    floor: float | None = None,
) -> tuple[float, float]:
    """(lo, hi) from the finite values' ``percentiles``, widened to hold every finite value of
    ``include``, padded by ``pad`` of the span each side (and not below ``floor``); (0, 1)
    without data."""
    finite = [np.asarray(v, dtype=np.float64).ravel() for v in values]
    data = np.concatenate([v[np.isfinite(v)] for v in finite]) if finite else np.array([])
    extra = [float(x) for x in include if x is not None and math.isfinite(float(x))]
    if data.size:
        lo, hi = (float(x) for x in np.percentile(data, percentiles))
    elif extra:
        lo, hi = min(extra), max(extra)
    else:
        return (0.0, 1.0)
    lo, hi = min([lo, *extra]), max([hi, *extra])
    span = hi - lo if hi > lo else max(abs(hi), 1.0)
    lo, hi = lo - pad * span, hi + pad * span
    if floor is not None:
        lo = max(lo, floor)
    return lo, hi


def mark_outside(ax: Axes, x: np.ndarray, y: np.ndarray, lo: float, hi: float, label: bool = True) -> int:
    """Points of (x, y) above ``hi`` drawn on the top edge (and below ``lo`` on the bottom
    edge), so a clipped spike is still seen; returns how many."""
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    above, below = np.isfinite(y) & (y > hi), np.isfinite(y) & (y < lo)
    if above.any():
        ax.plot(x[above], np.full(int(above.sum()), hi), clip_on=False, label=BEYOND_LABEL if label else None, **BEYOND_MARKER)
    if below.any():
        ax.plot(x[below], np.full(int(below.sum()), lo), clip_on=False, **{**BEYOND_MARKER, "marker": "v"})
    return int(above.sum() + below.sum())


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """The [start, stop) index ranges where ``mask`` is True."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    d = np.flatnonzero(np.diff(m.astype(np.int8)))
    return list(zip(d[::2].tolist(), d[1::2].tolist(), strict=True))


def shade(ax: Axes, x: np.ndarray, mask: np.ndarray, label: str, **kw: Any) -> int:
    """Shade the stretches of x where ``mask`` holds (one legend entry); returns how many."""
    spans = runs(mask)
    x = np.asarray(x, dtype=np.float64)
    style = {"color": "tab:orange", "alpha": 0.18, "lw": 0, **kw}
    for k, (i, j) in enumerate(spans):
        right = x[j] if j < x.size else x[-1]
        ax.axvspan(x[i], right if right > x[i] else x[i] + 1e-9, label=label if k == 0 else None, **style)
    return len(spans)


def log_floor_points(
    ax: Axes, x: Sequence[float] | np.ndarray, y: Sequence[float] | np.ndarray, floor: float, top: float, **kw: Any
) -> tuple[int, int]:
    """On a log y axis: points whose y is not above ``floor`` (zero, negative, NaN) drawn on the
    floor, and those above ``top`` on the top, each with its own marker; returns the counts."""
    xa, ya = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    low = ~(ya > floor)
    high = ya > top
    if low.any():
        ax.plot(xa[low], np.full(int(low.sum()), floor), clip_on=False, **{**FLOOR_MARKER, **kw})
    if high.any():
        ax.plot(xa[high], np.full(int(high.sum()), top), clip_on=False, **{**BEYOND_MARKER, **kw})
    return int(low.sum()), int(high.sum())


def _series(results: Sequence[PointResult], **match) -> list[PointResult]:
    return sorted(
        (r for r in results if all(getattr(r, k) == v for k, v in match.items())),
        key=lambda r: r.omega_true_deg_s,
    )


def grating_decoding_figure(results: Sequence[PointResult], path: Path, detectors: Sequence[str], contrast: float) -> Path:
    """Paper Fig 4: decoded vs true omega per spatial period, one panel per detector and waveform."""
    waveforms = [w for w in ("sine", "square") if any(r.waveform == w for r in results)]
    periods = sorted({r.period_deg for r in results})
    fig, axes = figure(len(detectors), len(waveforms), figsize=(5.2 * len(waveforms) + 1.2, 4.2 * len(detectors)))
    top = max(r.omega_true_deg_s for r in results)
    ceiling = 1.3 * top
    for i, det in enumerate(detectors):
        for j, wf in enumerate(waveforms):
            ax = axes[i][j]
            for k, lam in enumerate(periods):
                s = _series(results, detector=det, waveform=wf, period_deg=lam, contrast=contrast, direction=1)
                xs = [r.omega_true_deg_s for r in s]
                ys = [r.omega_decoded_deg_s for r in s]
                color = _COLORS(k / max(1, len(periods) - 1))
                ax.plot(xs, ys, "o-", ms=3, color=color, label=f"{lam:g} deg")
                _edge_points(ax, xs, ys, 0.0, ceiling, color)
            ax.plot([0, top], [0, top], "k--", lw=0.8, label="truth")
            ax.set_xlim(0, top)
            ax.set_ylim(0, ceiling)
            ax.set_title(f"{det}: {wf} gratings, C = {contrast:g}")
            ax.set_xlabel("true angular velocity (deg/s)")
            ax.set_ylabel("decoded angular velocity (deg/s)")
    _outside_markers_legend(axes[0][-1], "period", title_fontsize=7)
    return save(fig, path)


def _edge_points(ax: Axes, xs: Sequence[float], ys: Sequence[float], lo: float, hi: float, color: Any) -> None:
    """Decoded values outside [lo, hi] (or missing) drawn on the nearer edge, in the series' colour."""
    xa, ya = np.asarray(xs, dtype=np.float64), np.asarray(ys, dtype=np.float64)
    high, low = ya > hi, ~(ya >= lo)
    if high.any():
        ax.plot(xa[high], np.full(int(high.sum()), hi), clip_on=False, **{**BEYOND_MARKER, "color": color})
    if low.any():
        ax.plot(xa[low], np.full(int(low.sum()), lo), clip_on=False, **{**FLOOR_MARKER, "color": color})


def _outside_markers_legend(ax: Axes, title: str | None = None, **kw: Any) -> None:
    """``ax``'s legend outside, with the edge markers' meaning appended."""
    from matplotlib.lines import Line2D

    handles, labels = ax.get_legend_handles_labels()
    handles += [Line2D([], [], **{**BEYOND_MARKER, "color": "0.3"}), Line2D([], [], **{**FLOOR_MARKER, "color": "0.3"})]
    labels += [BEYOND_LABEL, "below the axis or no estimate (drawn at the edge)"]
    legend_outside(ax, handles, labels, title=title, fontsize=7, **kw)


def contrast_figure(results: Sequence[PointResult], path: Path, detectors: Sequence[str], omega_deg_s: float) -> Path:
    """Decoded / true omega against contrast, per detector (median over periods, range shaded)."""
    fig, axes = figure(1, 2, figsize=(12.5, 4.4), sharey=True)
    ceiling = 2.5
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
            med = [float(np.nanmedian(v)) if np.isfinite(v).any() else math.nan for v in ratios]
            lo = [float(np.nanmin(v)) if np.isfinite(v).any() else math.nan for v in ratios]
            hi = [float(np.nanmax(v)) if np.isfinite(v).any() else math.nan for v in ratios]
            color = plt.get_cmap("tab10")(k)
            ax.plot(cs, med, "o-", color=color, label=det)
            ax.fill_between(cs, lo, hi, color=color, alpha=0.12)
            _edge_points(ax, cs, med, 0.0, ceiling, color)
        ax.axhline(1.0, color="k", ls="--", lw=0.8, label="truth")
        ax.set_ylim(0, ceiling)
        ax.set_title(f"{wf} gratings at {omega_deg_s:g} deg/s (band: range over periods)")
        ax.set_xlabel("Michelson contrast")
        ax.set_ylabel("decoded / true omega")
    _outside_markers_legend(axes[0][1])
    return save(fig, path)


def detectors_figure(results: Sequence[PointResult], path: Path, detectors: Sequence[str], contrast: float) -> Path:
    """Every detector side by side: decoded vs true omega, all periods and waveforms (log-log).

    A decoded value that a log axis cannot show (zero, negative, no estimate) or one below
    the axis (Farneback's ~1e-6 deg/s on 1-D gratings) is drawn on the floor with a red
    down-triangle, one above the axis on the top with an up-triangle: both in the legend."""
    from matplotlib.lines import Line2D

    n = len(detectors)
    cols = min(3, n)
    rows = math.ceil(n / cols)
    fig, axes = figure(rows, cols, figsize=(4.0 * cols + 2.6, 3.6 * rows), sharey=True)
    marks = {"sine": "o", "square": "s", "checkerboard": "^"}
    lo = min(r.omega_true_deg_s for r in results)
    hi = max(r.omega_true_deg_s for r in results)
    floor, top = lo / 4, hi * 4
    periods = sorted({r.period_deg for r in results})
    shown_waves: set[str] = set()
    for idx, det in enumerate(detectors):
        ax = axes[idx // cols][idx % cols]
        for k, lam in enumerate(periods):
            for wf, m in marks.items():
                s = _series(results, detector=det, waveform=wf, period_deg=lam, contrast=contrast, direction=1)
                if not s:
                    continue
                shown_waves.add(wf)
                xs = [r.omega_true_deg_s for r in s]
                ys = np.array([r.omega_decoded_deg_s for r in s], dtype=np.float64)
                color = _COLORS(k / max(1, len(periods) - 1))
                ax.plot(xs, np.where(ys > 0, ys, np.nan), m, ms=3, ls="-", lw=0.6, color=color)
                log_floor_points(ax, xs, ys, floor, top)
        ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylim(floor, top)
        ax.set_xlim(lo / 1.15, hi * 1.15)
        ax.set_title(det)
        ax.set_xlabel("true omega (deg/s)")
        if idx % cols == 0:
            ax.set_ylabel("decoded omega (deg/s)")
    for idx in range(n, rows * cols):
        axes[idx // cols][idx % cols].axis("off")
    handles = [Line2D([], [], color=_COLORS(k / max(1, len(periods) - 1)), lw=1.5) for k in range(len(periods))]
    labels = [f"period {lam:g} deg" for lam in periods]
    for wf in (w for w in marks if w in shown_waves):
        handles.append(Line2D([], [], marker=marks[wf], color="0.3", ls="none", ms=4))
        labels.append(wf)
    handles += [Line2D([], [], color="k", ls="--", lw=0.8), Line2D([], [], **FLOOR_MARKER), Line2D([], [], **BEYOND_MARKER)]
    labels += ["truth", FLOOR_LABEL, BEYOND_LABEL]
    fig.legend(handles, labels, loc="outside right upper", fontsize=8, framealpha=0.9)
    fig.suptitle(f"All detectors, C = {contrast:g}", fontsize=10)
    return save(fig, path)


def direction_figure(results: Sequence[PointResult], path: Path, detectors: Sequence[str]) -> Path:
    """What each detector reports for motion against the preferred direction.

    Sine gratings, except for optical flow, which cannot see 1-D gratings (the aperture
    problem leaves its 2-D solve singular): it is shown on checkerboards.
    """
    fig, axes = figure(1, len(detectors), figsize=(4.3 * len(detectors) + 1.6, 4.2), sharey=True)
    periods = sorted({r.period_deg for r in results})
    lo, hi = -1.6, 1.6
    for j, det in enumerate(detectors):
        ax = axes[0][j]
        wf = "checkerboard" if det == "farneback" else "sine"
        for k, lam in enumerate(periods):
            s = _series(results, detector=det, waveform=wf, period_deg=lam, direction=-1)
            xs = [r.omega_true_deg_s for r in s]
            ys = [r.omega_decoded_deg_s / r.omega_true_deg_s for r in s]
            color = _COLORS(k / max(1, len(periods) - 1))
            ax.plot(xs, ys, "o-", ms=3, color=color, label=f"{lam:g} deg")
            _edge_points(ax, xs, ys, lo, hi, color)
        ax.axhline(-1.0, color="k", ls="--", lw=0.8, label="truth (-1)")
        ax.axhline(0.0, color="grey", lw=0.5)
        ax.set_xscale("log")
        ax.set_ylim(lo, hi)
        ax.set_title(f"{det}: {wf}\nmoving the other way", fontsize=10)
        ax.set_xlabel("true speed (deg/s)")
        ax.set_ylabel("decoded / |true| (signed)")
        ax.label_outer()
    _outside_markers_legend(axes[0][-1], "period", title_fontsize=7)
    return save(fig, path)


def flight_figure(trace: Mapping[str, np.ndarray], path: Path, title: str, calibrated_at_s: float, omega_set_deg_s: float,
                  *, crashed: bool = False, flew_away: bool = False, handed_back: str | None = None,
                  handed_back_at_s: float = math.nan) -> Path:  # fmt: skip
    """Paper Figs 5-7: terrain and trajectory, estimated vs true angular velocity, height above
    ground, against the distance flown.

    The omega panel's limits are the 1st-99th percentiles of the true and estimated omega
    with omega_set inside (spikes beyond them on the edge, marked); frames without a valid
    estimate are shaded on every panel; a crash is marked where it happened, a hand-back
    (the vision lost, a fault) where the companion let go, a fly-away at the highest point.
    """
    x = np.asarray(trace["x_m"], dtype=np.float64)
    t = np.asarray(trace["t_s"], dtype=np.float64)
    fig, axes = figure(3, 1, figsize=(12.5, 8.2), sharex=True, gridspec_kw={"height_ratios": [2.6, 1.6, 1.3]})
    ax, axw, ax2 = axes[0][0], axes[1][0], axes[2][0]
    terrain = np.asarray(trace["terrain_m"], dtype=np.float64)
    alt = np.asarray(trace["altitude_m"], dtype=np.float64)
    agl = np.asarray(trace["agl_m"], dtype=np.float64)
    lo = float(np.nanmin(terrain)) - 0.2
    invalid = ~(np.asarray(trace["valid"], dtype=np.float64) > 0) if "valid" in trace else np.zeros(x.size, bool)
    for a in (ax, axw, ax2):
        shade(a, x, invalid, "no valid estimate")
    ax.fill_between(x, lo, terrain, color="0.25", label="terrain")
    ax.plot(x, alt, color="tab:blue", lw=1.6, label="trajectory")
    cal = math.isfinite(calibrated_at_s) and bool((t >= calibrated_at_s).any())
    k = int(np.argmax(t >= calibrated_at_s)) if cal else 0
    level = float(alt[k]) if cal else math.nan
    if cal:
        for a in (ax, axw, ax2):
            a.axvline(x[k], color="0.5", ls=":", lw=1, label="calibrated" if a is ax else None)
        ax.plot(x[k:], np.full(x.size - k, level), color="tab:blue", ls="--", lw=0.8, alpha=0.6, label="level flight")
    ax.set_ylabel("height (m)")
    ax.set_ylim(lo, float(np.nanmax(alt)) + 0.4)
    ax.set_title(title)
    _mark_fate(ax, x, t, alt, crashed, flew_away, handed_back, handed_back_at_s)
    legend_outside(ax)

    true_w = np.asarray(trace["omega_true_deg_s"], dtype=np.float64)
    est_w = np.asarray(trace["omega_est_deg_s"], dtype=np.float64)
    w_lo, w_hi = robust_limits([true_w, est_w], include=[omega_set_deg_s], pad=0.25, floor=0.0)
    axw.plot(x, true_w, color="0.55", lw=0.9, label="true v/h")
    axw.plot(x, est_w, color="tab:red", lw=0.8, label="estimated omega")
    if math.isfinite(omega_set_deg_s):
        axw.axhline(omega_set_deg_s, color="tab:red", ls=":", lw=1.0, label=f"omega_set {omega_set_deg_s:.0f} deg/s")
    axw.set_ylim(w_lo, w_hi)
    mark_outside(axw, x, est_w, w_lo, w_hi)
    axw.set_ylabel("angular velocity (deg/s)")
    legend_outside(axw)

    ax2.plot(x, agl, color="tab:blue", lw=1.2, label="height above ground")
    if cal:
        ax2.plot(x[k:], level - terrain[k:], color="tab:blue", ls="--", lw=0.8, alpha=0.6, label="level flight")
    ax2.axhline(0, color="k", lw=0.6)
    if crashed and x.size:
        ax2.plot(x[-1], agl[-1], "X", color="tab:red", ms=10, label="crash")
    ax2.set_ylabel("AGL (m)")
    ax2.set_xlabel("distance flown (m)")
    legend_outside(ax2)
    return save(fig, path)


def _mark_fate(ax: Axes, x: np.ndarray, t: np.ndarray, alt: np.ndarray, crashed: bool, flew_away: bool,
               handed_back: str | None, handed_back_at_s: float) -> None:  # fmt: skip
    """The crash, the fly-away and the hand-back drawn where they happened (with legend entries)."""
    bad: dict[str, Any] = {"color": "tab:red", "fontsize": 10, "fontweight": "bold"}
    if handed_back is not None and math.isfinite(handed_back_at_s) and (t >= handed_back_at_s).any():
        j = int(np.argmax(t >= handed_back_at_s))
        ax.axvline(x[j], color="tab:red", ls="-.", lw=1.2, label=f"handed back: {handed_back}"[:60])
    if crashed and x.size:
        ax.plot(x[-1], alt[-1], "X", color="tab:red", ms=12, label="CRASHED here")
        ax.annotate("CRASHED", (x[-1], alt[-1]), textcoords="offset points", xytext=(-60, 12), **bad)
    if flew_away and x.size:
        j = int(np.nanargmax(alt))
        ax.plot(x[j], alt[j], "^", color="tab:red", ms=11, label="FLEW AWAY (highest point)")
        ax.annotate("FLEW AWAY", (x[j], alt[j]), textcoords="offset points", xytext=(-70, -16), **bad)


def replay_figure(t_s: np.ndarray, replayed: np.ndarray, path: Path, title: str, logged: np.ndarray | None = None,
                  omega_set_deg_s: float | None = None, commands: dict[str, np.ndarray] | None = None) -> Path:  # fmt: skip
    """The estimate over time (and the logged one, and the controller's output, where there are).

    Frames without a replayed estimate are shaded; the limits are the estimates' 1st-99th
    percentiles with omega_set inside, spikes beyond them marked on the edge."""
    rows = 2 if commands else 1
    fig, axes = figure(rows, 1, figsize=(12, 3.8 * rows), sharex=True)
    ax = axes[0][0]
    t = np.asarray(t_s, dtype=np.float64)
    rep = np.asarray(replayed, dtype=np.float64)
    invalid = ~np.isfinite(rep)
    shade(ax, t, invalid, "no replayed estimate")
    series = [rep]
    if logged is not None:
        series.append(np.asarray(logged, dtype=np.float64))
        ax.plot(t, logged, color="0.65", lw=2.5, label="logged estimate")
    ax.plot(t, rep, color="tab:red", lw=0.8, label="replayed estimate")
    w_set = omega_set_deg_s if omega_set_deg_s is not None and math.isfinite(omega_set_deg_s) else math.nan
    if math.isfinite(w_set):
        ax.axhline(w_set, color="tab:red", ls=":", lw=1.0, label=f"omega_set {w_set:.0f} deg/s")
    w_lo, w_hi = robust_limits(series, include=[w_set], floor=0.0)
    ax.set_ylim(w_lo, w_hi)
    mark_outside(ax, t, rep, w_lo, w_hi)
    ax.set_ylabel("angular velocity (deg/s)")
    ax.set_title(title)
    legend_outside(ax)
    if commands:
        ax2 = axes[1][0]
        for name, values in commands.items():
            ax2.plot(t, values, lw=0.9, label=name)
        ax2.set_ylabel("command")
        legend_outside(ax2)
    axes[-1][0].set_xlabel("time (s)")
    return save(fig, path)
