"""Does the coarsest scale's saturation collapse onto one measured variable, gratings and textures alike?

    PYTHONPATH=. python tools/rates_saturation.py --configs 30=A.yaml,60=B.yaml [--out runs/rates_saturation]

At 30 and 60 frames/s around 220-400 deg/s only the multiscale decoder's coarsest scale (4 x 4,
8 deg pixels on the 66 x 60 eye) is usable, and it moves about a pixel per frame: its q reads
slow (saturates), and its table, indexed by the texture's period estimate and fitted on
gratings, over-corrects natural textures (docs/MODEL.md, "Frame rates and their limits"). This
measures, at that scale, per stimulus and speed: ``q / omega`` (the saturation), the coherence
``kappa = (S - X) / (S + X)``, the direction index, the period estimate, the sharpness
``G / <g^2>``, and what the scale's fitted table decodes, for

- the fit's gratings: its period nodes the scale's table holds (38.8-120 deg), sine and
  square, through the fit's imaging models (Gaussian 0.75 and 1.5 pitches, box pixels);
- natural textures: the generated kinds (1/f noise, dots, grass, gravel) at FIT seeds 1-3
  (the evaluation uses 101 and 102), box pixels and a one-pitch Gaussian;

at the fit's speed nodes 95-754 deg/s (none of the evaluation's speeds). Each point is one
fresh scale model over the pooled frames (the fit's way: ``experiments.fitting``), its window
statistics averaged after the warm-up.

Then, for each candidate index ``x`` (the period estimate, the sharpness, kappa, the direction
index, and pairs of them), how well a decode by ``x`` would do: ``log(q / omega)`` interpolated
at ``(x, log q)`` (what a window measures; ``omega = q / ratio``) linearly over a training set's
points (Delaunay in coordinates normalised by their spread, the nearest point outside their
hull; with log q alone, the median of the 9 nearest), the error on a test set in % of omega
(:func:`carry`), over 180-400 deg/s:

- gratings -> textures: does the gratings' saturation carry to the textures at the same index
  (a table fitted on gratings alone)?
- gratings and three kinds -> the fourth kind (a table fitted on gratings and FIT-seed textures,
  used on a kind it never saw);
- gratings, an interior period left out, from the other periods alone and with the textures
  (what the textures in the fit would cost the gratings);

and what the scale's shipped table (the period index) decodes on the textures. An index
"collapses" the saturation if the first error is small where the period's is large.

Prints the table; writes ``OUT/rates_saturation.json`` (every point and the table) and
``OUT/rates_saturation.png`` (q / omega against kappa and against the period estimate, and where
each stimulus lies in (sharpness, kappa)). About 8 minutes for both rates (the table half of it); ``--from-json``
redraws a run (``--reanalyse``: and recomputes its table, a few minutes).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from avdm_uav.model import AVDM, AVDMConfig
from avdm_uav.model import kernels as K
from avdm_uav.model.certainty import coherence
from avdm_uav.model.decoder import normalised_response, period_from_boundaries
from avdm_uav.model.estimate import Invalid
from avdm_uav.model.multiscale import scale_config, usable_factors
from avdm_uav.model.pooling import Pyramid
from avdm_uav.stimuli import Eye, Grating, Imaging, Texture, TextureKind, Waveform, grating_frames, texture_frames

Point = dict[str, Any]  # one stimulus at one speed: its description and the scale's mean statistics

FACTOR = 4
SPEEDS_DEG_S = (94.644, 119.149, 150.0, 188.839, 237.734, 299.289, 376.783, 474.342, 597.161, 751.781)  # fit nodes
GRATING_IMAGING = ("gauss0.75", "gauss1.5", "box")  # the multiscale fit's
TEXTURE_IMAGING = ("box", "gauss1")
TEXTURE_KINDS = ("pink", "dots", "grass", "gravel")
FIT_SEEDS = (1, 2, 3)
TEXTURE_SCALE_DEG = 6.0  # the kinds' default feature size (the evaluation's)
COARSER_SCALES_DEG = (12.0, 24.0)  # the same kinds with coarser features (box pixels): a family the fit never saw
CONTRAST = 0.6
SETTLE_S = 0.15
MEASURE_S = 0.8


def _eye(config: AVDMConfig, label: str) -> Eye:
    base = Eye(config.rows, config.cols, config.pixel_pitch_deg, config.frame_rate_hz)
    if label == "box":
        return dataclasses.replace(base, imaging=Imaging.BOX)
    return dataclasses.replace(base, acceptance_deg=float(label[5:]) * config.pixel_pitch_deg)


def _measure(config: AVDMConfig, frames: np.ndarray) -> dict[str, float]:
    """Scale FACTOR's window statistics over the frames (means after the warm-up) and its decode."""
    shape = (config.rows, config.cols)
    ms = config.decoder.multiscale
    assert ms is not None and ms.tables, "the config needs fitted multiscale tables"
    factors = usable_factors(ms, shape)
    index = factors.index(FACTOR)
    cfg = scale_config(config, FACTOR, shape, index)
    level = Pyramid(shape, FACTOR)
    model = AVDM(cfg, level.shape)
    rate = config.frame_rate_hz
    settle = max(round(SETTLE_S * rate), config.warm_up_frames + 1)
    rows: dict[str, list[float]] = {k: [] for k in ("q", "sharpness", "kappa", "di", "period", "omega", "on_share")}
    for i in range(frames.shape[0]):
        est = model.step(level.pool(frames[i], 1.0).copy(), i / rate)
        if i < settle or est.reason is Invalid.WARMING_UP:
            continue
        o = model.window_aggregate()
        q, sharp = normalised_response(cfg, o)
        same = o[K.S_CORR_PREF] + o[K.S_CORR_NULL]
        rows["q"].append(q)
        rows["sharpness"].append(sharp)
        rows["kappa"].append(coherence(o))
        rows["di"].append(float((o[K.S_CORR_PREF] - o[K.S_CORR_NULL]) / same) if same > 0 else math.nan)
        rows["period"].append(period_from_boundaries(o[K.S_BOUNDARIES], level.shape[0], cfg.pixel_pitch_deg))
        rows["omega"].append(est.omega_deg_s if est.valid else math.nan)
        rows["on_share"].append(float(o[K.S_ON] / same) if same > 0 else math.nan)
    return {k: float(np.nanmean(v)) if np.isfinite(v).any() else math.nan for k, v in rows.items()}


def collect(config: AVDMConfig, rate_hz: float, seed: int = 7) -> list[Point]:
    """Every stimulus of the measurement at one rate, measured at scale FACTOR (see the module docstring)."""
    rng = np.random.default_rng(seed)
    ms = config.decoder.multiscale
    assert ms is not None
    table = ms.tables[usable_factors(ms, (config.rows, config.cols)).index(FACTOR)]
    n = max(round(SETTLE_S * rate_hz), config.warm_up_frames + 1) + round(MEASURE_S * rate_hz)
    out: list[Point] = []
    for im in GRATING_IMAGING:
        eye = _eye(config, im)
        for lam in table.period_nodes_deg:
            for wf in (Waveform.SINE, Waveform.SQUARE):
                for om in SPEEDS_DEG_S:
                    g = Grating(lam, om, CONTRAST, wf, 1, float(rng.uniform(0.0, 360.0)))
                    m = _measure(config, grating_frames(g, eye, n))
                    out.append({"set": "grating", "stimulus": str(wf), "imaging": im, "period_deg": lam, "seed": -1,
                                "rate_hz": rate_hz, "omega_deg_s": om, **m})  # fmt: skip
    for im in TEXTURE_IMAGING:
        eye = _eye(config, im)
        for kind in TEXTURE_KINDS:
            for s in FIT_SEEDS:
                for om in SPEEDS_DEG_S:
                    m = _measure(config, texture_frames(Texture(TextureKind(kind), om, seed=s), eye, n))
                    out.append({"set": "texture", "stimulus": kind, "imaging": im, "period_deg": math.nan, "seed": s,
                                "scale_deg": TEXTURE_SCALE_DEG, "rate_hz": rate_hz, "omega_deg_s": om, **m})  # fmt: skip
        print(f"  {rate_hz:g} Hz {im}: done", file=sys.stderr)
    eye = _eye(config, "box")
    for scale in COARSER_SCALES_DEG:
        for kind in TEXTURE_KINDS:
            for s in FIT_SEEDS:
                for om in SPEEDS_DEG_S:
                    t = Texture(TextureKind(kind), om, seed=s, scale_deg=scale)
                    m = _measure(config, texture_frames(t, eye, n))
                    out.append({"set": "texture-coarse", "stimulus": kind, "imaging": "box", "period_deg": math.nan, "seed": s,
                                "scale_deg": scale, "rate_hz": rate_hz, "omega_deg_s": om, **m})  # fmt: skip
    print(f"  {rate_hz:g} Hz coarser textures: done", file=sys.stderr)
    return out


# ---- how well each candidate index carries the saturation from one set to another ----

CANDIDATES = (
    "q alone", "period", "sharpness", "kappa", "di", "period+sharpness", "period+kappa", "sharpness+kappa",
    "period+sharpness+kappa", "kappa+di",
)  # fmt: skip


def _features(p: Point, name: str) -> tuple[float, ...]:
    """The index ``name`` of a point, then log q (always measured: the decode's input)."""
    values = {
        "period": math.log(p["period"]),
        "sharpness": p["sharpness"],
        "kappa": p["kappa"],
        "di": p["di"],
    }
    parts = () if name == "q alone" else tuple(values[k] for k in name.split("+"))
    return (*parts, math.log(p["q"]))


def _log_ratio(ps: list[Point]) -> np.ndarray:
    return np.array([math.log(p["q"] / p["omega_deg_s"]) for p in ps])


def _predict(train_x: np.ndarray, train_y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """log(q / omega) at ``x`` from the training points': linear interpolation over them
    (Delaunay, in coordinates normalised by their spread), the nearest one outside their hull;
    with log q alone, the median of the 9 nearest (the points are not one curve of log q)."""
    from scipy.interpolate import LinearNDInterpolator, NearestNDInterpolator

    scale = train_x.std(axis=0)
    scale[scale == 0] = 1.0
    tx, xx = train_x / scale, x / scale
    if tx.shape[1] == 1:
        d = np.abs(tx[None, :, 0] - xx[:, None, 0])
        return np.median(train_y[np.argsort(d, axis=1)[:, :9]], axis=1)
    lin = LinearNDInterpolator(tx, train_y)(xx)
    near = NearestNDInterpolator(tx, train_y)(xx)
    return np.where(np.isfinite(lin), lin, near)


def _errors(train: list[Point], test: list[Point], name: str) -> list[float]:
    """|predicted q/omega / true - 1| in % (the relative error of omega = q / predicted ratio)."""
    if not test:
        return []
    tx = np.array([_features(p, name) for p in train])
    vx = np.array([_features(p, name) for p in test])
    return list(np.abs(np.exp(_predict(tx, _log_ratio(train), vx) - _log_ratio(test)) - 1.0) * 100.0)


def _stats(err: list[float]) -> dict[str, float]:
    return {"median": float(np.median(err)), "p90": float(np.percentile(err, 90)), "points": len(err)} if err else {}


def carry(points: list[Point], rate_hz: float, lo: float = 180.0, hi: float = 400.0) -> dict[str, dict[str, dict[str, float]]]:
    """Per candidate index, over true speeds lo-hi (errors in % of omega, median / p90):

    - ``gratings -> textures``: each texture point predicted from every grating point (a table
      fitted on gratings alone);
    - ``+textures -> unseen kind``: each texture kind predicted from the gratings and the
      other kinds (a table fitted on gratings and FIT-seed textures, used on a kind it never saw);
    - ``gratings, a period left out``: each interior period of the gratings (every imaging
      model and waveform; the first and last would be extrapolation) from the other periods; ``... with the textures``: from the other gratings and every texture
      (what putting the textures in the fit would cost the gratings).

    ``shipped table`` is what the scale's fitted table (period index) decodes on the textures."""
    ok = [
        p for p in points
        if p["rate_hz"] == rate_hz and all(math.isfinite(p[k]) and (k != "q" or p[k] > 0) for k in ("q", "kappa", "period", "di"))
    ]  # fmt: skip
    grat = [p for p in ok if p["set"] == "grating"]
    tex = [p for p in ok if p["set"] == "texture"]
    coarse = [p for p in ok if p["set"] == "texture-coarse"]

    def band(ps: list[Point]) -> list[Point]:
        return [p for p in ps if lo <= p["omega_deg_s"] <= hi]

    kinds = sorted({p["stimulus"] for p in tex})
    groups = sorted({p["period_deg"] for p in grat})[1:-1]  # interior periods: interpolation, not extrapolation
    out: dict[str, dict[str, dict[str, float]]] = {}
    for name in CANDIDATES:
        unseen: list[float] = []
        for kind in kinds:
            unseen += _errors(
                grat + [p for p in tex if p["stimulus"] != kind], band([p for p in tex if p["stimulus"] == kind]), name
            )
        lopo: list[float] = []
        lopo_tex: list[float] = []
        for key in groups:
            rest = [p for p in grat if p["period_deg"] != key]
            test = band([p for p in grat if p["period_deg"] == key])
            lopo += _errors(rest, test, name)
            lopo_tex += _errors(rest + tex, test, name)
        out[name] = {
            "gratings -> textures": _stats(_errors(grat, band(tex), name)),
            "+textures -> unseen kind": _stats(unseen),
            "gratings -> coarser textures": _stats(_errors(grat, band(coarse), name)),
            "+textures -> coarser textures": _stats(_errors(grat + tex, band(coarse), name)),
            "gratings, a period left out": _stats(lopo),
            "gratings, a period left out, with the textures": _stats(lopo_tex),
        }
    shipped = [abs(p["omega"] / p["omega_deg_s"] - 1.0) * 100.0 for p in band(tex) if math.isfinite(p["omega"])]
    shipped_coarse = [abs(p["omega"] / p["omega_deg_s"] - 1.0) * 100.0 for p in band(coarse) if math.isfinite(p["omega"])]
    out["shipped table"] = {"gratings -> textures": _stats(shipped), "gratings -> coarser textures": _stats(shipped_coarse)}
    return out


def figure(points: list[Point], path: Path) -> None:
    """Per rate: q / omega against kappa and against the period estimate; kappa against the
    sharpness, coloured by q / omega (where the textures lie that no grating reaches)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rates = sorted({p["rate_hz"] for p in points})
    fig, axes = plt.subplots(len(rates), 3, figsize=(16, 4.8 * len(rates)), squeeze=False)
    colors = {"pink": "tab:purple", "dots": "tab:red", "grass": "tab:green", "gravel": "tab:brown"}
    markers = {"sine": "o", "square": "s"}
    for r, rate in enumerate(rates):
        mine = [p for p in points if p["rate_hz"] == rate and math.isfinite(p["q"]) and p["q"] > 0]
        grat = [p for p in mine if p["set"] == "grating"]
        tex = [p for p in mine if p["set"] == "texture"]
        coarse = [p for p in mine if p["set"] == "texture-coarse"]
        for c, (key, label) in enumerate((("kappa", "coherence kappa"), ("period", "period estimate (deg)"))):
            ax = axes[r, c]
            for wf, marker in markers.items():
                g = [p for p in grat if p["stimulus"] == wf]
                ax.scatter([p[key] for p in g], [p["q"] / p["omega_deg_s"] for p in g], c=[math.log10(p["omega_deg_s"]) for p in g],
                           cmap="Greys", vmin=1.6, vmax=3.0, marker=marker, s=14, alpha=0.8, label=f"grating, {wf} (darker: faster)")  # fmt: skip
            for kind, col in colors.items():
                t = [p for p in tex if p["stimulus"] == kind]
                ax.scatter(
                    [p[key] for p in t],
                    [p["q"] / p["omega_deg_s"] for p in t],
                    color=col,
                    marker="^",
                    s=20,
                    label=f"{kind} (seeds 1-3)",
                )
            ax.scatter([p[key] for p in coarse], [p["q"] / p["omega_deg_s"] for p in coarse], color="tab:blue", marker="x", s=14,
                       alpha=0.6, label="the kinds, 12 and 24 deg features")  # fmt: skip
            if key == "period":
                ax.set_xscale("log")
            ax.set_xlabel(label)
            ax.set_ylabel("q / omega at the 4 x 4 scale")
            ax.set_title(f"{rate:g} frames/s: q / omega against {label.split(' (')[0]}")
            ax.grid(alpha=0.3)
            if r == 0 and c == 0:
                ax.legend(fontsize=7, loc="lower right")
        ax = axes[r, 2]
        for ps, marker, label in ((grat, "o", "gratings"), (tex, "^", "textures"), (coarse, "X", "textures, coarser features")):
            sc = ax.scatter([p["sharpness"] for p in ps], [p["kappa"] for p in ps], c=[p["q"] / p["omega_deg_s"] for p in ps],
                            cmap="viridis", vmin=0.4, vmax=1.1, marker=marker, s=18 if marker == "o" else 30, label=label,
                            edgecolors="none" if marker == "o" else "k", linewidths=0.4)  # fmt: skip
        fig.colorbar(sc, ax=ax, label="q / omega")
        ax.set_xlabel("sharpness G / <g^2>")
        ax.set_ylabel("coherence kappa")
        ax.set_title(f"{rate:g} frames/s: where each stimulus lies (colour: q / omega)")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


SHORT = {
    "gratings -> textures": "gr -> tex",
    "+textures -> unseen kind": "+tex -> kind",
    "gratings -> coarser textures": "gr -> coarse",
    "+textures -> coarser textures": "+tex -> coarse",
    "gratings, a period left out": "gr, period out",
    "gratings, a period left out, with the textures": "+tex, period out",
}


def format_carry(summary: dict[str, dict[str, dict[str, dict[str, float]]]], lo: float, hi: float) -> str:
    cols = (
        "gratings -> textures",
        "+textures -> unseen kind",
        "gratings -> coarser textures",
        "+textures -> coarser textures",
        "gratings, a period left out",
        "gratings, a period left out, with the textures",
    )
    lines = []
    for rate, res in summary.items():
        lines.append(
            f"{rate} frames/s, scale {FACTOR} x {FACTOR}, {lo:g}-{hi:g} deg/s: |omega error| median / p90 in %, omega = q / (q/omega at the index)"
        )
        lines.append("  index (and log q)        " + " | ".join(f"{SHORT[c]:>15s}" for c in cols))
        for name, v in res.items():
            cells = [f"{v[c]['median']:5.1f} / {v[c]['p90']:5.1f}" if v.get(c) else "" for c in cols]
            lines.append(f"  {name:24s} " + " | ".join(f"{x:>15s}" for x in cells))
    lines.append("  (" + "; ".join(f"{v}: {k}" for k, v in SHORT.items()) + ")")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--configs", default="", help="RATE=config.yaml,... (each rate's own fit)")
    ap.add_argument("--out", type=Path, default=Path("runs/rates_saturation"))
    ap.add_argument("--from-json", action="store_true", help="use OUT/rates_saturation.json's points, measure nothing")
    ap.add_argument("--reanalyse", action="store_true", help="with --from-json: recompute the table, not the stored one")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    path = a.out / "rates_saturation.json"
    if a.from_json:
        points = json.loads(path.read_text())["points"]
    else:
        if not a.configs:
            ap.error("--configs is required unless --from-json")
        points = []
        for item in a.configs.split(","):
            rate_s, cfg_path = item.split("=", 1)
            config = AVDMConfig.from_yaml(cfg_path)
            if not math.isclose(config.frame_rate_hz, float(rate_s)):
                ap.error(f"{cfg_path} runs at {config.frame_rate_hz:g} Hz, not {rate_s}")
            points += collect(config, float(rate_s))
    lo, hi = 180.0, 400.0
    if a.from_json and not a.reanalyse and "carry" in json.loads(path.read_text()):
        summary = json.loads(path.read_text())["carry"]
    else:  # a few minutes: every candidate, every split
        summary = {f"{r:g}": carry(points, r, lo, hi) for r in sorted({p["rate_hz"] for p in points})}
    path.write_text(json.dumps({"band_deg_s": [lo, hi], "points": points, "carry": summary}, indent=1, allow_nan=True) + "\n")
    figure(points, a.out / "rates_saturation.png")
    print(format_carry(summary, lo, hi))
    print(f"wrote {path} and rates_saturation.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
