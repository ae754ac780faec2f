"""Every figure the tools write, drawn on small synthetic data, checked for what was once broken
in them: omega squashed on a far too wide axis, omega_set missing from the legend, zeros
invisible on log axes, titles clipped, legends over the data, tick labels colliding, and a
crash or a lost vision that did not show."""

from __future__ import annotations

import importlib.util
import math
import sys
import types
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import pytest

from avdm_uav import plots
from avdm_uav.commands import gratings as gratings_cmd
from avdm_uav.commands import textures as textures_cmd
from avdm_uav.experiments import textures as tx
from avdm_uav.experiments.gratings import HeldOutPoint, PointResult, SetMetrics

matplotlib.use("Agg")
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def figures(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[Figure]]:
    """The figures the functions save (drawn, and kept open to inspect)."""
    kept: list[Figure] = []

    def keep(fig: Figure, path: Path, dpi: int = plots.DPI) -> Path:
        fig.canvas.draw()  # the layout as it is saved (the real save adds a tight bounding box)
        kept.append(fig)
        return Path(path)

    monkeypatch.setattr(plots, "save", keep)
    yield kept
    for f in kept:
        matplotlib.pyplot.close(f)


# -- what every figure must satisfy -----------------------------------------------------------


def _titles(fig: Figure) -> list[Any]:
    out = [t for ax in fig.axes for t in (ax.title, ax._left_title, ax._right_title) if t.get_text()]
    if fig._suptitle is not None and fig._suptitle.get_text():
        out.append(fig._suptitle)
    return out


def _inside(inner: Any, outer: Any, tol: float = 1.0) -> bool:
    return inner.x0 >= outer.x0 - tol and inner.y0 >= outer.y0 - tol and inner.x1 <= outer.x1 + tol and inner.y1 <= outer.y1 + tol


def _overlap(a: Any, b: Any, tol: float = 0.5) -> bool:
    return a.x0 < b.x1 - tol and b.x0 < a.x1 - tol and a.y0 < b.y1 - tol and b.y0 < a.y1 - tol


def _legends(fig: Figure) -> list[Any]:
    return [lg for lg in [*fig.legends, *(ax.get_legend() for ax in fig.axes)] if lg is not None]


def _legend_labels(fig: Figure) -> list[str]:
    return [t.get_text() for lg in _legends(fig) for t in lg.get_texts()]


def _check_layout(fig: Figure) -> None:
    """No title clipped, no legend over any axes, no two tick labels of an axis overlapping."""
    r = fig.canvas.get_renderer()
    for t in _titles(fig):
        assert _inside(t.get_window_extent(r), fig.bbox), f"title {t.get_text()!r} is clipped"
    boxes = [ax.get_window_extent(r) for ax in fig.axes if ax.get_visible() and ax.axison]
    for lg in _legends(fig):
        e = lg.get_window_extent(r)
        assert _inside(e, fig.bbox), "a legend leaves the figure"
        assert not any(_overlap(e, b) for b in boxes), f"a legend ({[t.get_text() for t in lg.get_texts()][:2]}) covers an axes"
    for ax in fig.axes:
        if not (ax.get_visible() and ax.axison):
            continue
        for axis in (ax.xaxis, ax.yaxis):
            labels = [t for t in axis.get_ticklabels() if t.get_visible() and t.get_text()]
            ext = [t.get_window_extent(r) for t in labels]
            for i in range(len(ext)):
                for j in range(i + 1, len(ext)):
                    assert not _overlap(ext[i], ext[j], tol=1.0), (
                        f"tick labels {labels[i].get_text()!r} and {labels[j].get_text()!r} of {ax.get_title()!r} overlap"
                    )


def _axes_by_ylabel(fig: Figure, text: str) -> Any:
    return next(ax for ax in fig.axes if text in ax.get_ylabel())


def _artists_labelled(fig: Figure, label: str) -> list[Any]:
    return [a for ax in fig.axes for a in [*ax.lines, *ax.patches, *ax.collections] if a.get_label() == label]


# -- synthetic data ---------------------------------------------------------------------------


def _flight(n: int = 1200, crash: bool = False) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    t = np.arange(n) / 200.0
    x = 3.0 * t
    terrain = 0.4 * np.maximum(0.0, np.sin(x / 2.0))
    alt = terrain + 0.75 + 0.04 * np.sin(3 * x)
    if crash:
        alt[-100:] = np.linspace(alt[-100], terrain[-1] + 0.01, 100)
    agl = alt - terrain
    true_w = np.degrees(3.0 / agl)
    est = true_w + rng.normal(0.0, 5.0, n)
    est[rng.integers(0, n, 6)] += 1500.0  # spikes that once set the axis
    valid = np.ones(n)
    valid[400:500] = 0.0
    est[valid == 0] = np.nan
    return {"x_m": x, "t_s": t, "terrain_m": terrain, "altitude_m": alt, "agl_m": agl, "omega_true_deg_s": true_w,
            "omega_est_deg_s": est, "valid": valid}  # fmt: skip


def _grating_points() -> list[PointResult]:
    out = []
    for det in ("avdm", "avdm-cal", "farneback", "c-hr"):
        for wf in ("sine", "square", "checkerboard"):
            for lam in (12.0, 72.0):
                for c in (0.2, 1.0):
                    for d in (1, -1):
                        for w in (25.0, 100.0, 400.0, 1000.0):
                            if det == "farneback" and wf != "checkerboard":
                                dec = (1e-6, 0.0, -3.0, math.nan)[int(w > 50) + int(w > 200) + int(w > 500)]
                            elif det == "c-hr":
                                dec = 30.0 * w if w > 500 else w
                            else:
                                dec = d * w * (1.0 + 0.05 * math.sin(lam))
                            out.append(PointResult(det, wf, lam, c, d, w, dec, 1.0, 1.0, 60))
    return out


# -- the flight -------------------------------------------------------------------------------


def test_that_the_flight_figure_shows_omega_on_a_data_driven_axis_with_omega_set_named(figures: list[Figure]) -> None:
    tr = _flight()
    plots.flight_figure(tr, Path("flight.png"), "grating_hills, seed 0, avdm-cal: following ratio 0.090", 1.0, 230.0)
    (fig,) = figures
    _check_layout(fig)
    assert any(label.startswith("omega_set") for label in _legend_labels(fig))
    ax = _axes_by_ylabel(fig, "angular velocity")
    lo, hi = ax.get_ylim()
    both = np.concatenate([tr["omega_true_deg_s"], tr["omega_est_deg_s"]])
    p1, p99 = np.nanpercentile(both, [1, 99])
    assert lo <= p1 and hi >= p99 and lo <= 230.0 <= hi
    assert hi - lo <= 10 * (p99 - p1)  # not the old 0-600 squash (nor 0 to the spikes)
    assert _artists_labelled(fig, plots.BEYOND_LABEL)  # the spikes above it are drawn on its edge
    assert _artists_labelled(fig, "no valid estimate")  # the invalid stretch is shaded
    drawn = {line.get_label() for line in ax.lines if not line.get_label().startswith("_")}
    assert {"true v/h", "estimated omega"} <= drawn and set(drawn) <= set(_legend_labels(fig))


def test_that_a_crashed_flight_with_a_lost_vision_looks_like_it(figures: list[Figure]) -> None:
    tr = _flight(crash=True)
    plots.flight_figure(tr, Path("flight.png"), "snow_mountain: CRASHED", 1.0, 230.0, crashed=True,
                        handed_back="vision lost: no texture for 2 s", handed_back_at_s=4.0)  # fmt: skip
    (fig,) = figures
    _check_layout(fig)
    (mark,) = _artists_labelled(fig, "CRASHED here")
    assert mark.get_xdata()[0] == tr["x_m"][-1]
    assert any(label.startswith("handed back: vision lost") for label in _legend_labels(fig))
    assert any(t.get_text() == "CRASHED" for ax in fig.axes for t in ax.texts)


def test_that_a_clean_flight_has_no_crash_marks(figures: list[Figure]) -> None:
    plots.flight_figure(_flight(), Path("flight.png"), "flat", math.nan, math.nan)
    (fig,) = figures
    _check_layout(fig)
    assert not _artists_labelled(fig, "CRASHED here") and not any("handed back" in x for x in _legend_labels(fig))


def test_that_the_replay_figure_names_omega_set_and_keeps_the_spikes_off_its_axis(figures: list[Figure]) -> None:
    tr = _flight()
    est = tr["omega_est_deg_s"]
    plots.replay_figure(tr["t_s"], est, Path("replay.png"), "replay of flight.mcap: identical to the log", est, 230.0,
                        {"climb_rate_m_s": np.sin(tr["t_s"])})  # fmt: skip
    (fig,) = figures
    _check_layout(fig)
    assert any(label.startswith("omega_set") for label in _legend_labels(fig))
    lo, hi = fig.axes[0].get_ylim()
    p1, p99 = np.nanpercentile(est, [1, 99])
    assert lo <= p1 and hi >= p99 and hi - lo <= 10 * (p99 - p1)
    assert _artists_labelled(fig, "no replayed estimate")


# -- the grating sweep ------------------------------------------------------------------------


def test_that_the_detectors_figure_draws_farnebacks_zeros_on_the_floor_of_its_log_axes(figures: list[Figure]) -> None:
    plots.detectors_figure(_grating_points(), Path("detectors.png"), ["avdm", "avdm-cal", "farneback", "c-hr"], 1.0)
    (fig,) = figures
    _check_layout(fig)
    ax = next(a for a in fig.axes if a.get_title() == "farneback")
    floor = ax.get_ylim()[0]
    at_floor = [ln for ln in ax.lines if ln.get_marker() == "v" and len(ln.get_ydata()) and np.all(ln.get_ydata() == floor)]
    assert sum(len(ln.get_ydata()) for ln in at_floor) == 2 * 2 * 4  # sine and square, 2 periods, all 4 speeds
    chr_ax = next(a for a in fig.axes if a.get_title() == "c-hr")
    assert any(ln.get_marker() == "^" and np.all(ln.get_ydata() == chr_ax.get_ylim()[1]) for ln in chr_ax.lines)
    labels = _legend_labels(fig)
    assert plots.FLOOR_LABEL in labels and plots.BEYOND_LABEL in labels and "truth" in labels


@pytest.mark.parametrize("which", ["fig4", "contrast", "direction"])
def test_that_the_other_grating_figures_are_laid_out_and_name_every_line(figures: list[Figure], which: str) -> None:
    pts = _grating_points()
    if which == "fig4":
        plots.grating_decoding_figure(pts, Path("fig4.png"), ["avdm", "avdm-cal"], 1.0)
    elif which == "contrast":
        plots.contrast_figure(pts, Path("contrast.png"), ["avdm", "avdm-cal", "farneback", "c-hr"], 400.0)
    else:
        plots.direction_figure(pts, Path("direction.png"), ["avdm", "avdm-cal", "farneback"])
    (fig,) = figures
    _check_layout(fig)
    labels = _legend_labels(fig)
    assert any(label.startswith("truth") for label in labels) and plots.BEYOND_LABEL in labels


def test_that_the_held_out_and_rate_figures_are_laid_out_and_mark_missing_estimates(figures: list[Figure]) -> None:
    dets = ["avdm", "avdm-cal", "avdm-ms", "hr", "farneback"]
    ms = [SetMetrics(s, d, 10, 0.05 * (k + 1), 0.3 * (k + 1), 1.0) for s in ("gratings", "gratings/box", "textures/pink")
          for k, d in enumerate(dets)]  # fmt: skip
    gratings_cmd.heldout_figure(ms, Path("heldout.png"), "held-out sets, 66 x 60 eye, 2 deg/px, 200 frames/s")
    pts = [HeldOutPoint("textures", d, "pink", "point", math.nan, s, rate, w, (w * 1.1 if d != "hr" else math.nan), 1.0)
           for d in dets for s in (1, 2) for rate in (30.0, 200.0) for w in (40.0, 100.0, 300.0)]  # fmt: skip
    gratings_cmd.decoded_figure(pts, Path("heldout_decoded.png"), "natural textures")
    gratings_cmd._rates_figure(pts, Path("rates.png"))
    for fig in figures:
        _check_layout(fig)
    decoded = figures[1]
    hr = next(a for a in decoded.axes if a.get_title() == "hr")
    assert any(ln.get_marker() == "v" and np.all(ln.get_ydata() == hr.get_ylim()[0]) for ln in hr.lines)
    assert "p90 (tick)" in _legend_labels(figures[0])


def test_that_the_texture_sweep_figures_are_laid_out(figures: list[Figure]) -> None:
    dets = ["avdm", "avdm-cal", "avdm-ms", "hr", "c-hr"]
    grounds = ["sine", "pink", "gravel", "photo-grass", "snow-rock"]
    pts = []
    for d in dets:
        for g in grounds:
            for h in (0.5, 2.0, 5.0):
                for w in (90.0, 360.0):
                    dec = math.nan if (d == "hr" and g == "gravel") else (w * 40 if d == "c-hr" else w * 1.05)
                    pts.append(tx.PointResult(d, g, "grating" if g == "sine" else "natural", h, "sweep", w, w, dec, 1.0, w,
                                              0.1, True, 1.0, 40))  # fmt: skip
    gms = [tx.GroundMetrics(d, g, "grating" if g == "sine" else "natural", 0.05, 0.2,
                            {"0.5": 0.02, "2": (math.nan if g == "gravel" else 1.8), "5": -0.4}, 1.0, {}, 0, math.nan)
           for d in dets for g in grounds]  # fmt: skip
    textures_cmd._decoding_figure(pts, Path("textures_decoding.png"), dets, grounds)
    textures_cmd._bias_figure(gms, Path("bias_height.png"), dets)
    for fig in figures:
        _check_layout(fig)
    labels = _legend_labels(figures[0])
    assert set(dets) <= set(labels) and "no valid estimate (drawn at 0)" in labels


def test_that_the_step_response_figure_is_laid_out(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    spec = importlib.util.spec_from_file_location("step_response_tool", REPO / "tools" / "step_response.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, mod)  # its dataclasses look themselves up there
    spec.loader.exec_module(mod)
    states = [types.SimpleNamespace(vx_m_s=min(3.0, 0.01 * k), vz_up_m_s=0.0, pitch_rad=-0.05) for k in range(800)]
    captured: list[Figure] = []
    monkeypatch.setattr(matplotlib.pyplot, "close", captured.append)
    mod.plot(states, 100.0, tmp_path / "step_response.png")
    (fig,) = captured
    fig.canvas.draw()
    _check_layout(fig)
    assert (tmp_path / "step_response.png").stat().st_size > 0


def test_that_robust_limits_hold_the_percentiles_and_what_must_be_seen() -> None:
    v = np.r_[np.full(990, 200.0) + np.linspace(-10, 10, 990), np.full(10, 5000.0), [np.nan, np.inf]]
    lo, hi = plots.robust_limits([v], include=[150.0], floor=0.0)
    assert lo <= 150.0 and hi >= np.percentile(v[np.isfinite(v)], 99) and hi < 1000.0
    assert plots.robust_limits([np.array([np.nan])]) == (0.0, 1.0)
    assert plots.runs(np.array([0, 1, 1, 0, 1], bool)) == [(1, 3), (4, 5)]
    assert isinstance(Line2D([], []), Line2D)


def test_that_the_campaign_distributions_log_axes_have_no_colliding_tick_labels() -> None:
    from avdm_uav.campaign_plots import distribution_figure

    rng = np.random.default_rng(3)
    summaries = [
        {"scenario": "snow_mountain", "detector": det, "agl_dev_p95": float(v), "crashed": False, "flew_away": False}
        for det, lo, hi in (("avdm-cal", 0.15, 0.8), ("oracle", 0.015, 0.07))
        for v in rng.uniform(lo, hi, 50)
    ]  # a spread over two decades: a log axis, as snow_mountain's 1,000-flight campaign drew it
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = distribution_figure(summaries, [], ["avdm-cal", "oracle"], "agl_dev_p95")
    FigureCanvasAgg(fig).draw()
    r = fig.canvas.get_renderer()
    logged = [ax for ax in fig.axes if ax.get_xscale() == "log"]
    assert len(logged) == 2
    for ax in logged:
        labels = [t for t in ax.xaxis.get_ticklabels(which="both") if t.get_visible() and t.get_text()]
        assert len(labels) >= 3  # still labelled
        ext = [t.get_window_extent(r) for t in labels]
        for i in range(len(ext)):
            for j in range(i + 1, len(ext)):
                assert not _overlap(ext[i], ext[j], tol=1.0), f"{labels[i].get_text()!r} and {labels[j].get_text()!r} overlap"
