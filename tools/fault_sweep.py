"""Issue 11's targets, measured over seeds the tests never fly: faulty cameras and bare ground.

For each seed, in lockstep (the same companion, supervisor and link as ``avdm-uav fly``):

- a camera that stalls for good at a random time between 8 and 14 s (climbing or descending
  over the hills, whichever it is doing then): the time from the last frame to the last
  setpoint asking for a vertical speed (target <= 1.5 s), to the last setpoint at all (the
  hand-back, 2 s), and the altitude's change from 2 s to 8 s after the last frame (<= 0.5 m);
- the broken frame times of ``faults_stamps.yaml`` (a NaN stamp, one 1000 s ahead, the clock
  stepped back 30 s, a camera restart, a half-size frame): crash or not, the valid share after
  calibration;
- a frozen sensor for 3 s;
- the three bare grounds (uniform, pure noise, stripes along the track): crash, fly-away,
  the highest climb against the ceiling, vision lost.

    python tools/fault_sweep.py --seeds 20-29 --out runs/faults      # faults.json, and a table
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from avdm_uav.commands.simflight import SitlFlight, fly_lockstep, load_flight
from sim_bridge.scenario import CameraFault, FaultKind
from sim_bridge.summary import FlightResult, summarise

SCENARIOS = Path(__file__).resolve().parent.parent / "configs" / "scenarios"


def _with(flight: SitlFlight, duration_s: float, faults: tuple[CameraFault, ...]) -> SitlFlight:
    c = dataclasses.replace(flight.scenario.config, faults=faults, duration_s=duration_s)
    return dataclasses.replace(flight, scenario=dataclasses.replace(flight.scenario, config=c))


def stall(seed: int) -> dict[str, Any]:
    at_s = float(np.random.default_rng(1000 + seed).uniform(8.0, 14.0))
    flight = _with(load_flight(SCENARIOS / "grating_hills.yaml", seed=seed), at_s + 9.0, (CameraFault(FaultKind.STALL, at_s),))
    r = fly_lockstep(flight)
    tr = r.trace
    t = tr["t_s"]
    delivered = np.isfinite(tr["delivered_s"])
    last = float(t[delivered].max())
    rx = tr["setpoints_rx"] > 0
    asking = rx & (tr["setpoint_vz_max_abs_m_s"] > 1e-6)
    climb = float(np.interp(last, t, tr["vz_up_m_s"]))
    window = (t >= last + 2.0) & (t <= last + 8.0)
    return {
        "seed": seed,
        "stall_at_s": round(at_s, 3),
        "vz_at_stall_m_s": climb,
        "last_vz_setpoint_after_s": float(t[asking].max()) - last if asking.any() else math.nan,
        "last_setpoint_after_s": float(t[rx].max()) - last,
        "altitude_change_2_8_s_m": float(np.ptp(tr["altitude_m"][window])) if window.any() else math.nan,
        "crashed": bool(r.crashed),
        "handed_back": r.handed_back,
    }


def _judged(r: FlightResult) -> dict[str, Any]:
    s = summarise(r)
    climb = float(np.max(r.trace["altitude_m"]) - r.trace["altitude_m"][0])
    return {
        "crashed": s["crashed"],
        "flew_away": s["flew_away"],
        "vision_lost": s["vision_lost"],
        "handed_back": s["handed_back"],
        "agl_dev_p95": s["agl_dev_p95"],
        "valid_fraction": s["valid_fraction"],
        "climb_above_start_m": climb,
        "ceiling_above_start_m": s.get("ceiling_above_start_m"),
        "rejected_timestamps": (s.get("faults") or {}).get("rejected_timestamps"),
        "malformed_frames": (s.get("faults") or {}).get("malformed_frames"),
    }


def scenario(name: str, seed: int, duration_s: float) -> dict[str, Any]:
    return {"scenario": name, "seed": seed, **_judged(fly_lockstep(load_flight(SCENARIOS / f"{name}.yaml", seed=seed,
                                                                               duration_s=duration_s)))}  # fmt: skip


def _seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", default="20-29")
    ap.add_argument("--out", type=Path, default=Path("runs/faults"))
    args = ap.parse_args()
    seeds = _seeds(args.seeds)
    doc: dict[str, Any] = {"stall": [], "scenarios": []}
    for seed in seeds:
        m = stall(seed)
        doc["stall"].append(m)
        print(f"stall seed {seed:3d} at {m['stall_at_s']:5.2f} s (vz {m['vz_at_stall_m_s']:+.2f} m/s): last vz setpoint "
              f"{m['last_vz_setpoint_after_s']:.3f} s after the last frame, last setpoint {m['last_setpoint_after_s']:.3f} s, "
              f"altitude change 2-8 s {m['altitude_change_2_8_s_m']:.3f} m, crashed {m['crashed']}", flush=True)  # fmt: skip
    for name, duration in (("faults_stamps", 30.0), ("faults_freeze", 20.0), ("bare_uniform", 30.0), ("bare_noise", 30.0),
                           ("bare_stripes_along", 30.0)):  # fmt: skip
        for seed in seeds:
            m = scenario(name, seed, duration)
            doc["scenarios"].append(m)
            print(f"{name:20s} seed {seed:3d}: crashed {m['crashed']}, flew away {m['flew_away']}, vision lost "
                  f"{m['vision_lost']}, climb {m['climb_above_start_m']:.2f} m (ceiling {m['ceiling_above_start_m']}), "
                  f"valid {m['valid_fraction']:.3f}", flush=True)  # fmt: skip
    st = doc["stall"]
    doc["totals"] = {
        "stall_worst_last_vz_setpoint_after_s": max(m["last_vz_setpoint_after_s"] for m in st),
        "stall_worst_last_setpoint_after_s": max(m["last_setpoint_after_s"] for m in st),
        "stall_worst_altitude_change_2_8_s_m": max(m["altitude_change_2_8_s_m"] for m in st),
        "stall_crashes": sum(m["crashed"] for m in st),
        "crashes": sum(m["crashed"] for m in doc["scenarios"]),
        "fly_aways": sum(m["flew_away"] for m in doc["scenarios"]),
        "bare_vision_lost": sum(m["vision_lost"] for m in doc["scenarios"] if m["scenario"].startswith("bare")),
        "bare_flights": sum(m["scenario"].startswith("bare") for m in doc["scenarios"]),
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "faults.json").write_text(json.dumps(doc, indent=1, default=str) + "\n")
    print(json.dumps(doc["totals"], indent=1))
    print(f"wrote {args.out / 'faults.json'}")


if __name__ == "__main__":
    main()
