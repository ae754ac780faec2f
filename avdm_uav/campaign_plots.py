"""A campaign's distribution figures: per scenario and detector, how a metric spreads over the
flights (histogram and ECDF), crashes and fly-aways marked, failed flights counted.

Written next to ``compare.json`` as ``dist_<metric>.png`` (one figure per metric: a row per
scenario; left the histograms, right the ECDFs). Matplotlib's object API only (a ``Figure``
with the Agg canvas): no pyplot, no global backend or state.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

METRICS = {  # summary key -> axis label
    "agl_dev_p95": "agl_dev_p95: 95th percentile of |AGL / h_ref - 1|",
    "following_ratio": "following ratio (0: perfect, 1: no better than level)",
}
CRASH_STYLE = {"marker": "x", "color": "red", "s": 36, "zorder": 5}
AWAY_STYLE = {"marker": "^", "facecolors": "none", "edgecolors": "darkorange", "s": 44, "zorder": 5}


def _finite(values: Sequence[Any]) -> np.ndarray:
    return np.array([v for v in values if isinstance(v, int | float) and math.isfinite(v)], dtype=float)


def _label(det: str, mine: Sequence[dict[str, Any]], n_failed: int, n_value: int) -> str:
    crashed = sum(bool(s["crashed"]) for s in mine)
    away = sum(bool(s.get("flew_away")) for s in mine)
    parts = [f"{crashed} crashed" if crashed else "", f"{away} flew away" if away else "",
             f"{n_failed} FAILED" if n_failed else "", f"{len(mine) - n_value} n/a" if len(mine) > n_value else ""]  # fmt: skip
    extra = ", ".join(p for p in parts if p)
    return f"{det}: {n_value} of {len(mine) + n_failed} flights" + (f" ({extra})" if extra else "")


def distribution_figure(summaries: Sequence[dict[str, Any]], failed: Sequence[dict[str, Any]],
                        detectors: Sequence[str], metric: str) -> Any:  # fmt: skip
    """The figure of ``metric`` (a ``matplotlib.figure.Figure``). ``failed``: the failed
    flights' keys (``scenario_name``, ``detector``), counted in the legends."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import FormatStrFormatter, LogLocator, NullFormatter

    names = [s["scenario"] for s in summaries] + [k["scenario_name"] for k in failed]
    scenarios = list(dict.fromkeys(names)) or ["(no flights)"]
    fig = Figure(figsize=(11.0, 0.6 + 2.7 * len(scenarios)), layout="constrained")
    axes = fig.subplots(len(scenarios), 2, squeeze=False)
    colours = {d: f"C{i % 10}" for i, d in enumerate(detectors)}
    for row, scen in zip(axes, scenarios, strict=True):
        hist_ax, ecdf_ax = row
        per = {d: [s for s in summaries if s["scenario"] == scen and s["detector"] == d] for d in detectors}
        every = _finite([s.get(metric) for d in detectors for s in per[d]])
        log_x = bool(every.size and every.min() > 0 and every.max() / every.min() > 30)
        if every.size:
            lo, hi = float(every.min()), float(every.max())
            bins = np.geomspace(lo, hi, 21) if log_x else np.linspace(lo, hi if hi > lo else lo + 1e-9, 21)
        for d in detectors:
            mine = per[d]
            n_failed = sum(1 for k in failed if k["scenario_name"] == scen and k["detector"] == d)
            vals = [(s.get(metric), s) for s in mine]
            good = [(float(v), s) for v, s in vals if isinstance(v, int | float) and math.isfinite(v)]
            good.sort(key=lambda vs: vs[0])
            label = _label(d, mine, n_failed, len(good))
            if not good:
                ecdf_ax.plot([], [], color=colours[d], label=label)
                continue
            x = np.array([v for v, _ in good])
            y = np.arange(1, x.size + 1) / x.size
            hist_ax.hist(x, bins=bins, histtype="step", color=colours[d], linewidth=1.5)
            ecdf_ax.step(x, y, where="post", color=colours[d], label=label)
            ecdf_ax.plot(x, y, ".", color=colours[d], markersize=3)
            crash = np.array([bool(s["crashed"]) for _, s in good])
            away = np.array([bool(s.get("flew_away")) for _, s in good])
            if crash.any():
                ecdf_ax.scatter(x[crash], y[crash], **CRASH_STYLE)
                hist_ax.scatter(x[crash], np.zeros(int(crash.sum())), clip_on=False, **CRASH_STYLE)
            if away.any():
                ecdf_ax.scatter(x[away], y[away], **AWAY_STYLE)
                hist_ax.scatter(x[away], np.zeros(int(away.sum())), clip_on=False, **AWAY_STYLE)
        for ax in row:
            if log_x:  # ticks at 1, 2, 5 a decade, labelled plainly; minor ones unlabelled (they collided)
                ax.set_xscale("log")
                ax.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
                ax.xaxis.set_major_formatter(FormatStrFormatter("%g"))
                ax.xaxis.set_minor_formatter(NullFormatter())
            ax.grid(alpha=0.3)
            ax.set_xlabel(METRICS.get(metric, metric))
        hist_ax.set_ylabel("flights")
        hist_ax.set_title(scen, loc="left")
        ecdf_ax.set_ylabel("share of flights at or below")
        ecdf_ax.set_ylim(0.0, 1.02)
        ecdf_ax.scatter([], [], label="crashed", **CRASH_STYLE)
        ecdf_ax.scatter([], [], label="flew away", **AWAY_STYLE)
        ecdf_ax.legend(fontsize=7, loc="lower right")
    fig.suptitle(f"{metric} over the campaign's flights (n/a: no value, e.g. crashed before calibrating)")
    return fig


def write_distributions(summaries: Sequence[dict[str, Any]], failed: Sequence[dict[str, Any]],
                        detectors: Sequence[str], out: Path) -> list[Path]:  # fmt: skip
    """``out/dist_<metric>.png`` for each of ``METRICS``; returns the paths."""
    paths = []
    for metric in METRICS:
        fig = distribution_figure(summaries, failed, detectors, metric)
        path = out / f"dist_{metric}.png"
        fig.savefig(path, dpi=110)
        paths.append(path)
    return paths
