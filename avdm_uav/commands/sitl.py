"""``avdm-uav sitl``: one terrain-following flight in the simulator, with its outputs."""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from avdm_uav import plots
from avdm_uav.progress import Progress


def _finite_or_none(v: Any) -> Any:
    """JSON-safe: NaN and inf become null, recursively (JSON has no NaN)."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _finite_or_none(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite_or_none(x) for x in v]
    return v


def write_trace_csv(path: Path, trace: dict[str, np.ndarray], reasons: list[str | None]) -> None:
    from sim_bridge.lockstep import PHASE_CODES

    phases = {code: str(p) for p, code in PHASE_CODES.items()}
    names = list(trace)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([*names, "reason"])
        cols = [trace[k] for k in names]
        for i in range(len(cols[0])):
            row: list[Any] = []
            for name, col in zip(names, cols, strict=True):
                v = col[i]
                if name == "phase":
                    row.append(phases.get(int(v), ""))
                elif name in ("valid", "sent"):
                    row.append(int(v))
                else:
                    row.append("" if not math.isfinite(v) else f"{v:.9g}")
            row.append(reasons[i] or "")
            w.writerow(row)


def run(
    scenario_path: Path,
    out: Path,
    duration_s: float | None = None,
    seed: int | None = None,
    detector: str | None = None,
    quiet: bool = False,
) -> dict[str, Any]:
    from sim_bridge.lockstep import run_lockstep
    from sim_bridge.scenario import load_scenario
    from sim_bridge.summary import one_paragraph, summarise

    scenario = load_scenario(scenario_path, seed=seed, duration_s=duration_s)
    out.mkdir(parents=True, exist_ok=True)
    bar = Progress(f"sitl {scenario.config.name}", stream=None if quiet else sys.stderr)
    result = run_lockstep(scenario, detector, progress=bar.update)
    bar.close()
    summary = summarise(result)
    (out / "summary.json").write_text(json.dumps(_finite_or_none(summary), indent=2, allow_nan=False) + "\n")
    write_trace_csv(out / "trace.csv", result.trace, result.reasons)
    title = f"{scenario.config.name}, seed {scenario.config.seed}, {result.detector}: " + (
        "crashed" if summary["crashed"] else f"following ratio {summary['following_ratio']:.3f}"
    )
    plots.flight_figure(result.trace, out / "flight.png", title, result.calibrated_at_s, result.omega_set_deg_s)
    if not quiet:
        print(one_paragraph(summary))
        print(f"wrote {out / 'summary.json'}, {out / 'trace.csv'} and {out / 'flight.png'}")
    return summary
