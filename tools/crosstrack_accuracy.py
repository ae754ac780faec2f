"""How well the cross-track decode (``avdm_uav.model.crosstrack``) measures 2-D image motion.

    .venv/bin/python tools/crosstrack_accuracy.py [--out runs/crosstrack] [--quick]

Textures drifting at an angle (``avdm_uav.stimuli``: ``angle_deg``) through the companion's
region of interest (30 rows along the track x 60 columns, 2 deg/px, 200 frames/s, Gaussian
acceptance of one pitch, 1 % sensor noise), the shipped model (``configs/avdm.yaml``). Each
run is 110 frames; the decode is sampled every 5th frame from frame 30 (16 samples a run).

- **fit** (1/f noise and dots, seeds 0-2, angles 0-90 deg by 15, 50/100/200/400 deg/s): the
  speed gain by the angle from the nearer axis (``CrossTrackConfig.speed_gain``), fitted so
  that motion at an angle reads what motion of the same speed along an axis reads (the
  model's own calibration is left alone on the axes);
- **held-out** (gravel, grass, checkerboards: textures never fitted on; seeds 10-11; angles
  5-80 deg by 15; 50/120/250/400 deg/s): median and p90 of the along- and cross-track
  components' errors (deg/s and per cent of the speed), with the fitted gain and without;
- **signs** (held-out textures, directions 105-330 deg, 120 and 250 deg/s): the share of
  samples whose components have the true sign (where a component is over 20 % of the speed);
- **forward** (held-out textures, pure along-track motion, 50-400 deg/s): the false lateral
  flow;
- **stripes** (sine and square gratings across the track) and **hover** (a static texture):
  the share reported unknown (must be all).

Prints the table, writes ``OUT/crosstrack.json`` and ``OUT/crosstrack.png`` (decoded against
true cross-track flow on the held-out set).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from avdm_uav.model import AVDMConfig
from avdm_uav.model.crosstrack import CrossTrackAVDM, CrossTrackConfig, Flow2D
from avdm_uav.stimuli import (
    Eye,
    Grating,
    Texture,
    TextureKind,
    Waveform,
    checkerboard_frames,
    grating_frames,
    texture_frames,
    texture_seen,
)

REPO = Path(__file__).resolve().parents[1]
EYE = Eye(rows=30, cols=60)
NOISE_STD = 0.01
N_FRAMES = 110
FIRST_SAMPLE, EVERY = 30, 5
FIT_KINDS, FIT_SEEDS = ("pink", "dots"), (0, 1, 2)
FIT_ANGLES, FIT_SPEEDS = (0.0, 15.0, 30.0, 45.0, 60.0, 75.0, 90.0), (50.0, 100.0, 200.0, 400.0)
HELD_KINDS, HELD_SEEDS = ("gravel", "grass", "checkerboard"), (10, 11)
HELD_ANGLES, HELD_SPEEDS = (5.0, 20.0, 35.0, 50.0, 65.0, 80.0), (50.0, 120.0, 250.0, 400.0)
SIGN_ANGLES, SIGN_SPEEDS = (105.0, 150.0, 195.0, 240.0, 285.0, 330.0), (120.0, 250.0)
GAIN_ANGLES = (0.0, 15.0, 30.0, 45.0)
LOG_RATIO = True


@dataclass(frozen=True)
class Case:
    kind: str  # a TextureKind, or "checkerboard"
    seed: int
    angle_deg: float
    speed_deg_s: float


class Frames:
    """Frames of a case, the imaged tiles computed once per texture and seed."""

    def __init__(self) -> None:
        self._seen: dict[tuple[str, int], np.ndarray] = {}

    def __call__(self, c: Case) -> np.ndarray:
        if c.kind == "checkerboard":
            square = 4.0 + 2.0 * (c.seed % 3)  # 4-8 deg squares
            fr = checkerboard_frames(square, c.speed_deg_s, EYE, N_FRAMES, angle_deg=c.angle_deg, phase_deg=17.0 * c.seed)
        else:
            tex = Texture(TextureKind(c.kind), c.speed_deg_s, seed=c.seed, angle_deg=c.angle_deg, tile_rows=512, tile_cols=512)
            key = (c.kind, c.seed)
            if key not in self._seen:
                self._seen[key] = texture_seen(tex, EYE)
            fr = texture_frames(tex, EYE, N_FRAMES, seen=self._seen[key])
        return noisy(fr, c.seed * 7919 + round(c.angle_deg * 10 + c.speed_deg_s))


def noisy(frames: np.ndarray, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(frames + rng.normal(0.0, NOISE_STD, frames.shape).astype(np.float32), 0.0, 1.0)


def decode(frames: np.ndarray, model: AVDMConfig, ct: CrossTrackConfig) -> list[Flow2D]:
    """The samples of one run."""
    dec = CrossTrackAVDM(model, EYE.shape, cross_config=ct)
    out = []
    for k, f in enumerate(frames):
        flow = dec.step(f, k / EYE.frame_rate_hz)
        if k >= FIRST_SAMPLE and (k - FIRST_SAMPLE) % EVERY == 0:
            out.append(flow)
    return out


@dataclass
class Sample:
    case: Case
    along_deg_s: float
    cross_deg_s: float
    confidence: float
    valid: bool
    reason: str | None

    @property
    def true_along(self) -> float:
        return self.case.speed_deg_s * math.cos(math.radians(self.case.angle_deg))

    @property
    def true_cross(self) -> float:
        return self.case.speed_deg_s * math.sin(math.radians(self.case.angle_deg))


def run(cases: Iterable[Case], frames: Frames, model: AVDMConfig, ct: CrossTrackConfig) -> list[Sample]:
    out = []
    for c in cases:
        for f in decode(frames(c), model, ct):
            out.append(Sample(c, f.along_deg_s, f.cross_deg_s, f.confidence, f.valid, f.reason.value if f.reason else None))
    return out


def grid(kinds: Iterable[str], seeds: Iterable[int], angles: Iterable[float], speeds: Iterable[float]) -> list[Case]:
    return [Case(k, s, a, w) for k in kinds for s in seeds for a in angles for w in speeds]


def off_axis_deg(angle_deg: float) -> float:
    a = abs(angle_deg) % 90.0
    return min(a, 90.0 - a)


def fit_gain(samples: list[Sample]) -> CrossTrackConfig:
    """The speed gain by the angle from the nearer axis: at each angle node and speed, the
    median on-axis reading (angle 0 or 90) over the median reading at that angle, at the
    median weighted speed read there (so 1 on the axes)."""
    by: dict[tuple[float, float], list[float]] = {}
    for s in samples:
        if s.valid:
            by.setdefault((off_axis_deg(s.case.angle_deg), s.case.speed_deg_s), []).append(
                math.hypot(s.along_deg_s, s.cross_deg_s)
            )
    speeds = sorted({w for _, w in by})
    rows: list[list[tuple[float, float]]] = []
    for a in GAIN_ANGLES:
        row = []
        for w in speeds:
            on_axis, at = by.get((0.0, w)), by.get((a, w))
            if on_axis and at:
                row.append((float(np.median(at)), float(np.median(on_axis)) / float(np.median(at))))
        rows.append(row)
    nodes = [float(np.exp(np.mean([math.log(r[i][0]) for r in rows]))) for i in range(len(speeds))]
    gains = [[float(np.interp(math.log(n), [math.log(p[0]) for p in r], [p[1] for p in r])) for n in nodes] for r in rows]
    gains[0] = [1.0] * len(nodes)
    return CrossTrackConfig(log_ratio=LOG_RATIO, angle_nodes_deg=GAIN_ANGLES, speed_nodes_deg_s=tuple(round(n, 2) for n in nodes),
                            speed_gain=tuple(tuple(round(g, 4) for g in r) for r in gains))  # fmt: skip


def errors(samples: list[Sample]) -> dict[str, float]:
    """Median and p90 of the components' absolute errors (deg/s and % of the speed), valid share, confidence."""
    v = [s for s in samples if s.valid]
    out: dict[str, float] = {"samples": len(samples), "valid_share": len(v) / max(1, len(samples))}
    if not v:
        return out
    ea = np.array([abs(s.along_deg_s - s.true_along) for s in v])
    ec = np.array([abs(s.cross_deg_s - s.true_cross) for s in v])
    w = np.array([s.case.speed_deg_s for s in v])
    for name, e in (("along", ea), ("cross", ec)):
        out[f"{name}_median_deg_s"] = float(np.median(e))
        out[f"{name}_p90_deg_s"] = float(np.percentile(e, 90))
        out[f"{name}_median_pct"] = float(np.median(100 * e / w))
        out[f"{name}_p90_pct"] = float(np.percentile(100 * e / w, 90))
    ang = np.array([abs(math.degrees(math.atan2(s.cross_deg_s, s.along_deg_s)) - s.case.angle_deg) for s in v])
    out["direction_median_deg"] = float(np.median(ang))
    out["direction_p90_deg"] = float(np.percentile(ang, 90))
    out["confidence_median"] = float(np.median([s.confidence for s in v]))
    return out


def signs(samples: list[Sample]) -> dict[str, float]:
    ok_a = ok_c = n_a = n_c = 0
    for s in samples:
        if not s.valid:
            continue
        w = s.case.speed_deg_s
        if abs(s.true_along) > 0.2 * w:
            n_a += 1
            ok_a += math.copysign(1, s.along_deg_s) == math.copysign(1, s.true_along)
        if abs(s.true_cross) > 0.2 * w:
            n_c += 1
            ok_c += math.copysign(1, s.cross_deg_s) == math.copysign(1, s.true_cross)
    return {"along_right_sign": ok_a / max(1, n_a), "cross_right_sign": ok_c / max(1, n_c), "along_n": n_a, "cross_n": n_c,
            "valid_share": sum(s.valid for s in samples) / max(1, len(samples))}  # fmt: skip


def forward(samples: list[Sample]) -> dict[str, float]:
    v = [s for s in samples if s.valid]
    c = np.array([abs(s.cross_deg_s) for s in v])
    r = np.array([100 * abs(s.cross_deg_s) / s.case.speed_deg_s for s in v])
    return {"valid_share": len(v) / max(1, len(samples)), "false_cross_median_deg_s": float(np.median(c)),
            "false_cross_p90_deg_s": float(np.percentile(c, 90)), "false_cross_median_pct": float(np.median(r)),
            "false_cross_p90_pct": float(np.percentile(r, 90))}  # fmt: skip


def unknown_share(model: AVDMConfig, ct: CrossTrackConfig) -> dict[str, float]:
    out = {}
    for name, wave in (("stripes_sine", Waveform.SINE), ("stripes_square", Waveform.SQUARE)):
        fl = [f for p in (12.0, 30.0, 60.0) for w in (50.0, 250.0)
              for f in decode(noisy(grating_frames(Grating(p, w, waveform=wave), EYE, N_FRAMES), 3), model, ct)]  # fmt: skip
        out[name] = sum(not f.valid for f in fl) / len(fl)
    still = Texture(TextureKind.PINK, 0.0, seed=4, tile_rows=512)
    base = texture_frames(still, EYE, 1)
    fl = decode(noisy(np.repeat(base, N_FRAMES, axis=0), 5), model, ct)
    out["hover"] = sum(not f.valid for f in fl) / len(fl)
    return out


def experiment(quick: bool = False) -> dict:
    model = AVDMConfig.from_yaml(REPO / "configs" / "avdm.yaml")
    frames = Frames()
    fit_seeds, held_seeds = (FIT_SEEDS[:1], HELD_SEEDS[:1]) if quick else (FIT_SEEDS, HELD_SEEDS)
    plain = CrossTrackConfig(log_ratio=LOG_RATIO)
    fit_samples = run(grid(FIT_KINDS, fit_seeds, FIT_ANGLES, FIT_SPEEDS), frames, model, plain)
    fitted = fit_gain(fit_samples)
    held_cases = grid(HELD_KINDS, held_seeds, HELD_ANGLES, HELD_SPEEDS)
    result: dict = {"fitted": dataclasses.asdict(fitted), "fit": {"plain": errors(fit_samples)}}
    held: dict[str, list[Sample]] = {}
    for name, ct in (("plain", plain), ("fitted", fitted)):
        held[name] = run(held_cases, frames, model, ct)
        result["fit"][name] = (
            errors(run(grid(FIT_KINDS, fit_seeds, FIT_ANGLES, FIT_SPEEDS), frames, model, ct))
            if name == "fitted"
            else result["fit"]["plain"]
        )
        result.setdefault("held_out", {})[name] = {"all": errors(held[name])}
        for k in HELD_KINDS:
            result["held_out"][name][k] = errors([s for s in held[name] if s.case.kind == k])
        for w in HELD_SPEEDS:
            result["held_out"][name][f"{w:g}deg_s"] = errors([s for s in held[name] if s.case.speed_deg_s == w])
    result["signs"] = signs(run(grid(HELD_KINDS, held_seeds, SIGN_ANGLES, SIGN_SPEEDS), frames, model, fitted))
    fwd = run(grid(HELD_KINDS, held_seeds, (0.0,), (50.0, 120.0, 250.0, 400.0)), frames, model, fitted)
    result["forward"] = {"all": forward(fwd), **{k: forward([s for s in fwd if s.case.kind == k]) for k in HELD_KINDS}}
    result["unknown"] = unknown_share(model, fitted)
    result["held_samples"] = [
        {"kind": s.case.kind, "seed": s.case.seed, "angle_deg": s.case.angle_deg, "speed_deg_s": s.case.speed_deg_s,
         "along_deg_s": s.along_deg_s, "cross_deg_s": s.cross_deg_s, "confidence": s.confidence, "valid": s.valid}
        for s in held["fitted"]
    ]  # fmt: skip
    return result


def table(result: dict) -> str:
    lines = [
        "set                        valid  along med/p90 deg/s (% speed)   cross med/p90 deg/s (% speed)   dir med/p90 deg  conf"
    ]

    def row(name: str, e: dict) -> str:
        if "along_median_deg_s" not in e:
            return f"{name:26s} {e['valid_share']:5.2f}  (nothing valid)"
        return (f"{name:26s} {e['valid_share']:5.2f}  {e['along_median_deg_s']:6.1f} / {e['along_p90_deg_s']:6.1f} "
                f"({e['along_median_pct']:4.1f} / {e['along_p90_pct']:5.1f})   {e['cross_median_deg_s']:6.1f} / "
                f"{e['cross_p90_deg_s']:6.1f} ({e['cross_median_pct']:4.1f} / {e['cross_p90_pct']:5.1f})   "
                f"{e['direction_median_deg']:5.1f} / {e['direction_p90_deg']:5.1f}    {e['confidence_median']:.2f}")  # fmt: skip

    lines.append(row("fit (pink, dots)", result["fit"]["plain"]))
    lines.append(row("fit, fitted gain", result["fit"]["fitted"]))
    for name in ("plain", "fitted"):
        for k, e in result["held_out"][name].items():
            lines.append(row(f"held-out {name} {k}", e))
    s = result["signs"]
    lines.append(f"signs 105-330 deg: along right {100 * s['along_right_sign']:.1f} % of {s['along_n']}, "
                 f"cross right {100 * s['cross_right_sign']:.1f} % of {s['cross_n']} (valid {s['valid_share']:.2f})")  # fmt: skip
    for k, f in result["forward"].items():
        lines.append(f"forward {k:12s}: false lateral median {f['false_cross_median_deg_s']:.1f} deg/s "
                     f"({f['false_cross_median_pct']:.1f} %), p90 {f['false_cross_p90_deg_s']:.1f} deg/s "
                     f"({f['false_cross_p90_pct']:.1f} %), valid {f['valid_share']:.2f}")  # fmt: skip
    u = result["unknown"]
    lines.append("unknown share: " + ", ".join(f"{k} {v:.2f}" for k, v in u.items()))
    lines.append(f"fitted gain: angles {result['fitted']['angle_nodes_deg']}, speeds {result['fitted']['speed_nodes_deg_s']}")
    for a, g in zip(result["fitted"]["angle_nodes_deg"], result["fitted"]["speed_gain"], strict=True):
        lines.append(f"  {a:4.0f} deg: {', '.join(f'{x:.3f}' for x in g)}")
    return "\n".join(lines)


def figure(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 5))
    colours = {"gravel": "tab:brown", "grass": "tab:green", "checkerboard": "tab:blue"}
    for k, colour in colours.items():
        pts = [s for s in result["held_samples"] if s["kind"] == k and s["valid"]]
        tc = [s["speed_deg_s"] * math.sin(math.radians(s["angle_deg"])) for s in pts]
        ta = [s["speed_deg_s"] * math.cos(math.radians(s["angle_deg"])) for s in pts]
        axes[0].scatter(tc, [s["cross_deg_s"] for s in pts], s=4, alpha=0.4, color=colour, label=k)
        axes[1].scatter(ta, [s["along_deg_s"] for s in pts], s=4, alpha=0.4, color=colour, label=k)
    for ax, what in zip(axes, ("cross-track", "along-track"), strict=True):
        ax.plot([0, 420], [0, 420], color="k", lw=0.8)
        ax.set_xlabel(f"true {what} image motion (deg/s)")
        ax.set_ylabel(f"decoded {what} (deg/s)")
        ax.set_title(f"{what}, held-out textures, 5-80 deg, 50-400 deg/s")
        ax.legend(markerscale=3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=REPO / "runs" / "crosstrack")
    p.add_argument("--quick", action="store_true", help="one seed per set")
    p.add_argument("--di", action="store_true", help="direction from the direction indices themselves, not their atanh")
    args = p.parse_args(argv)
    global LOG_RATIO
    LOG_RATIO = not args.di
    result = experiment(args.quick)
    print(table(result))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "crosstrack.json").write_text(json.dumps(result, indent=1))
    figure(result, args.out / "crosstrack.png")
    print(f"wrote {args.out / 'crosstrack.json'} and {args.out / 'crosstrack.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
