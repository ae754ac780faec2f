"""``avdm-uav compare``: the AVDM controller against an oracle (and others) in one table.

Every (scenario, seed, detector) is a lockstep flight with the same control law; the oracle
regulates the true v/h. Flights are distributed over processes with Dask.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from avdm_uav.commands.simflight import fly_lockstep, load_flight
from avdm_uav.jsonsafe import json_safe
from avdm_uav.sweep import map_jobs
from sim_bridge.summary import summarise

NO_DEROTATION = ":no-derotation"  # a detector name with this suffix flies without rotation compensation


@dataclass(frozen=True)
class Job:
    scenario: str
    seed: int
    detector: str  # a registry name or "oracle", optionally with ":no-derotation"
    duration_s: float | None


def fly_one(job: Job) -> dict[str, Any]:
    name = job.detector.removesuffix(NO_DEROTATION)
    flight = load_flight(job.scenario, seed=job.seed, duration_s=job.duration_s, detector=name,
                         derotation=False if job.detector.endswith(NO_DEROTATION) else None)  # fmt: skip
    summary = summarise(fly_lockstep(flight))
    summary["detector"] = job.detector
    return summary


def _values(mine: Sequence[dict[str, Any]], key: str) -> np.ndarray:
    return np.array([s[key] for s in mine if s.get(key) is not None and math.isfinite(s[key])], dtype=float)


def _stat(values: np.ndarray, how: str) -> float:
    if not values.size:
        return math.nan
    return float(np.median(values) if how == "median" else np.max(values))


def table(summaries: Sequence[dict[str, Any]], detectors: Sequence[str]) -> tuple[str, list[dict[str, Any]]]:
    """One row per scenario, one cell per detector: crashes, fly-aways, then what a summary leads
    with (agl_dev_p95: the 95th percentile of |AGL / h_ref - 1|), the following ratio, the
    pitch-rate spread and the share of the rotational error removed."""
    rows: list[dict[str, Any]] = []
    for scen in dict.fromkeys(s["scenario"] for s in summaries):
        row: dict[str, Any] = {"scenario": scen}
        for det in detectors:
            mine = [s for s in summaries if s["scenario"] == scen and s["detector"] == det]
            row[det] = {
                "flights": len(mine),
                "crashes": sum(bool(s["crashed"]) for s in mine),
                "flew_away": sum(bool(s.get("flew_away")) for s in mine),
                "aborted": sum(bool(s["aborted"]) for s in mine),
                "agl_dev_p95_median": _stat(_values(mine, "agl_dev_p95"), "median"),
                "agl_dev_p95_max": _stat(_values(mine, "agl_dev_p95"), "max"),
                "following_ratio_median": _stat(_values(mine, "following_ratio"), "median"),
                "following_ratio_max": _stat(_values(mine, "following_ratio"), "max"),
                "agl_rel_rms_median": _stat(_values(mine, "agl_rel_rms"), "median"),
                "agl_min_m": float(min(s["agl_min_m"] for s in mine)) if mine else math.nan,
                "pitch_rate_std_median_deg_s": _stat(_values(mine, "pitch_rate_std_deg_s"), "median"),
                "rotation_removed_median": _stat(_values(mine, "rotation_removed"), "median"),
            }
        rows.append(row)
    f = lambda x: "  n/a" if not math.isfinite(x) else f"{x:5.3f}"  # noqa: E731
    head = f"{'scenario':<16}" + "".join(f" | {d:^56}" for d in detectors)
    sub = f"{'':<16}" + "".join(f" | {'crash':>5} {'away':>4} {'p95 med':>7} {'p95 max':>7} {'ratio':>6} {'q std':>6} {'derot':>6}"
                                 for _ in detectors)  # fmt: skip
    lines = [head, sub, "-" * len(sub)]
    for r in rows:
        cells = ""
        for d in detectors:
            c = r[d]
            cells += (f" | {c['crashes']:>2}/{c['flights']:<2} {c['flew_away']:>4} {f(c['agl_dev_p95_median']):>7} "
                      f"{f(c['agl_dev_p95_max']):>7} {f(c['following_ratio_median']):>6} "
                      f"{c['pitch_rate_std_median_deg_s']:>6.2f} {f(c['rotation_removed_median']):>6}")  # fmt: skip
        lines.append(f"{r['scenario']:<16}{cells}")
    lines.append("p95: agl_dev_p95 = 95th percentile of |AGL / h_ref - 1|, h_ref = v / omega_set; ratio: following_ratio "
                 "(median); q std: pitch-rate spread, deg/s; derot: share of the rotational error removed")  # fmt: skip
    return "\n".join(lines), rows


def run(
    scenarios: Sequence[Path],
    seeds: Sequence[int],
    out: Path,
    detectors: Sequence[str] = ("avdm-cal", "oracle"),
    duration_s: float | None = None,
    jobs: int = 2,
    quiet: bool = False,
) -> list[dict[str, Any]]:
    out.mkdir(parents=True, exist_ok=True)
    work = [Job(str(p), s, d, duration_s) for p in scenarios for s in seeds for d in detectors]
    t0 = time.perf_counter()
    summaries = map_jobs(fly_one, work, jobs)
    text, rows = table(summaries, detectors)
    doc = {
        "seeds": list(seeds),
        "detectors": list(detectors),
        "wall_s": round(time.perf_counter() - t0, 2),
        "table": rows,
        "flights": summaries,
    }
    (out / "compare.json").write_text(json.dumps(json_safe(doc), indent=1, allow_nan=False) + "\n")
    if not quiet:
        print(text)
        print(f"{len(work)} flights in {doc['wall_s']:.1f} s; wrote {out / 'compare.json'}")
    return summaries
