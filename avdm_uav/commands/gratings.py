"""``avdm-uav gratings``: the paper's grating sweep (Fig 4) for any detectors."""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from avdm_common.configio import to_mapping
from avdm_uav import plots
from avdm_uav.detectors import available_detectors
from avdm_uav.detectors.config import PeersConfig
from avdm_uav.experiments.gratings import DetectorMetrics, PointResult, SweepSpec, metrics, run_sweep
from avdm_uav.model import AVDMConfig
from avdm_uav.progress import Progress
from avdm_uav.stimuli import Eye

QUICK = SweepSpec(
    periods_deg=(12.0, 38.0, 72.0),
    omegas_deg_s=(50.0, 200.0, 500.0),
    contrasts=(0.2, 1.0),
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


def run(
    out: Path,
    detectors: Sequence[str] | None = None,
    config: AVDMConfig | None = None,
    peers: PeersConfig | None = None,
    spec: SweepSpec | None = None,
    acceptance_deg: float | None = None,
    quiet: bool = False,
) -> list[DetectorMetrics]:
    config = config if config is not None else AVDMConfig()
    peers = peers if peers is not None else PeersConfig()
    spec = spec if spec is not None else SweepSpec()
    detectors = list(detectors) if detectors else list(available_detectors())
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
    return ms
