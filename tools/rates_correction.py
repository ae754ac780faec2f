"""The frame-rate set before and after the multiscale tables' correction for natural textures.

    PYTHONPATH=. python tools/rates_correction.py BEFORE/rates.json AFTER/rates.json [--out docs/figures/rates_correction.png]

Both files are ``avdm-uav gratings --detectors avdm-ms --rates ...`` runs (each rate's own fit,
without and with ``decoder.multiscale.saturation``; docs/MODEL.md, "The tables' correction for
natural textures"). Prints the median |error| per rate and speed, gratings and textures
apart, writes the figure (median error against speed, one line per rate, before dashed) and
``OUT.json`` beside it.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from avdm_uav import plots
from avdm_uav.commands.gratings import rate_axes

Table = dict[str, dict[str, dict[str, float]]]  # set -> rate -> speed -> median |error| in %


def medians(path: Path) -> Table:
    """Median |error| in % per set ("all", "gratings", "textures"), rate and speed; gratings at or
    above temporal Nyquist left out, no estimate counted as 100 %."""
    points = json.loads(path.read_text())["points"]
    groups: dict[tuple[str, float, float], list[float]] = {}
    for p in points:
        lam = p["period_deg"]
        if lam is not None and math.isfinite(lam) and p["omega_true_deg_s"] / lam >= 0.5 * p["frame_rate_hz"]:
            continue
        dec = p["omega_decoded_deg_s"]
        err = 100.0 if dec is None or not math.isfinite(dec) else 100.0 * abs(dec / p["omega_true_deg_s"] - 1.0)
        for s in ("all", p["set"]):
            groups.setdefault((s, p["frame_rate_hz"], p["omega_true_deg_s"]), []).append(err)
    out: Table = {}
    for (s, rate, w), errs in sorted(groups.items()):
        out.setdefault(s, {}).setdefault(f"{rate:g}", {})[f"{w:g}"] = float(np.median(errs))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("before", type=Path)
    ap.add_argument("after", type=Path)
    ap.add_argument("--out", type=Path, default=Path("runs/rates_correction.png"))
    a = ap.parse_args(argv)
    before, after = medians(a.before), medians(a.after)
    for s in ("all", "gratings", "textures"):
        print(f"{s}: median |error| in %, before -> after")
        for rate, by_speed in after[s].items():
            cells = [f"{w}: {before[s].get(rate, {}).get(w, math.nan):.1f} -> {v:.1f}" for w, v in by_speed.items()]
            print(f"  {rate} Hz  " + "  ".join(cells))
    fig, axes = plots.figure(1, 2, figsize=(12.5, 4.4), sharey=True)
    for ax, s in zip(axes[0], ("gratings", "textures"), strict=True):
        speeds: set[float] = set()
        for i, rate in enumerate(after[s]):
            color = f"C{i}"
            for table, style, label in ((before, "--", " before"), (after, "o-", "")):
                by_speed = table[s].get(rate, {})
                ws = sorted(float(w) for w in by_speed)
                speeds.update(ws)
                ax.plot(ws, [by_speed[f"{w:g}"] for w in ws], style, color=color, ms=3, lw=1.2 if style == "o-" else 0.8,
                        alpha=1.0 if style == "o-" else 0.6, label=f"{rate} Hz{label}")  # fmt: skip
        ax.axhline(8, color="grey", lw=0.8, ls=":", label="8 %")
        rate_axes(ax, sorted(speeds))
        ax.set_xlabel("omega, deg/s")
        ax.set_title(f"{s}: solid with the correction, dashed without")
    axes[0][0].set_ylabel("median |error|, % (no estimate: 100 %)")
    plots.legend_outside(axes[0][-1], title="frame rate", fontsize=7)
    fig.suptitle("avdm-ms on the frame-rate set, each rate's own fit: the tables' correction for natural textures", fontsize=10)
    plots.save(fig, a.out)
    a.out.with_suffix(".json").write_text(json.dumps({"before": before, "after": after}, indent=1) + "\n")
    print(f"wrote {a.out} and {a.out.with_suffix('.json').name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
