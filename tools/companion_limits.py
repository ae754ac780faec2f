"""The shipped real-vehicle controller (``configs/companion.yaml``: gain, setpoint rate and
clamps) flown in lockstep over a scenario, with its clamps as shipped and equal, per seed.

Why: over a noisy estimate unequal climb and descent clamps rectify the noise into flying high
(docs/SITL.md, "Equal climb and descent limits"). The scenarios fly 1.5 / 1.5; the launcher's
config for a real vehicle has 1.0 / 0.7. This measures whether that pair costs the same there.

    python tools/companion_limits.py configs/scenarios/snow_mountain.yaml --seeds 0-9 \\
        --variants 1.0/0.7,1.0/1.0 --out runs/companion_limits

Prints a table (per variant: crashed, handed back, median and worst agl_cal_dev_p95 and
agl_dev_p95, lowest AGL, mean height over the calibration height) and writes ``limits.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import statistics
from pathlib import Path

import numpy as np

from avdm_uav.cli import _seeds as parse_seeds
from avdm_uav.commands.simflight import fly_lockstep, load_flight
from avdm_uav.settings import load_settings
from sim_bridge.summary import summarise

ROOT = Path(__file__).resolve().parents[1]


def _variant(text: str) -> tuple[float, float]:
    up, down = (float(x) for x in text.split("/"))
    return up, down


def fly(scenario: Path, seed: int, up: float, down: float, duration_s: float | None) -> dict:
    flight = load_flight(scenario, seed=seed, duration_s=duration_s)
    real = load_settings(ROOT / "configs" / "companion.yaml").settings
    controller = dataclasses.replace(real.controller, max_climb_m_s=up, max_descent_m_s=down)
    s = flight.settings.settings
    settings = dataclasses.replace(s, controller=controller, setpoint_rate_hz=real.setpoint_rate_hz)
    r = fly_lockstep(dataclasses.replace(flight, settings=dataclasses.replace(flight.settings, settings=settings)))
    out = summarise(r)
    t, agl = r.trace["t_s"], r.trace["agl_m"]
    after = t > r.calibrated_at_s
    at_cal = float(np.interp(r.calibrated_at_s, t, agl)) if math.isfinite(r.calibrated_at_s) else math.nan
    out["height_over_cal"] = float(np.mean(agl[after]) / at_cal) if after.any() and at_cal > 0 else math.nan
    out["seed"] = seed
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", type=Path)
    p.add_argument("--seeds", default="0-9")
    p.add_argument("--variants", default="1.0/0.7,1.0/1.0", help="climb/descent clamps, comma separated")
    p.add_argument("--duration", type=float, default=None)
    p.add_argument("--out", type=Path, default=ROOT / "runs" / "companion_limits")
    a = p.parse_args()
    seeds = parse_seeds(a.seeds)
    variants = [_variant(v) for v in a.variants.split(",")]
    a.out.mkdir(parents=True, exist_ok=True)
    doc: dict = {"scenario": str(a.scenario), "seeds": seeds, "variants": {}}
    print(f"{'clamps':>9} {'crashed':>8} {'handed':>7} {'cal p95 med':>12} {'worst':>6} {'p95 med':>8} {'worst':>6} "
          f"{'min m':>6} {'h/h_cal':>8}")  # fmt: skip
    for up, down in variants:
        rows = [fly(a.scenario, seed, up, down, a.duration) for seed in seeds]
        key = f"{up:g}/{down:g}"
        doc["variants"][key] = rows
        cal = [r["agl_cal_dev_p95"] for r in rows if r["agl_cal_dev_p95"] is not None]
        dev = [r["agl_dev_p95"] for r in rows if r["agl_dev_p95"] is not None]
        print(f"{key:>9} {sum(bool(r['crashed']) for r in rows):>8} {sum(r['handed_back'] is not None for r in rows):>7} "
              f"{statistics.median(cal):>12.3f} {max(cal):>6.3f} {statistics.median(dev):>8.3f} {max(dev):>6.3f} "
              f"{min(r['agl_min_m'] for r in rows):>6.2f} {statistics.median(r['height_over_cal'] for r in rows):>8.3f}",
              flush=True)  # fmt: skip
    (a.out / "limits.json").write_text(json.dumps(doc, indent=1, default=str))
    print(f"wrote {a.out / 'limits.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
