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


@dataclass(frozen=True)
class Job:
    scenario: str
    seed: int
    detector: str
    duration_s: float | None


def fly_one(job: Job) -> dict[str, Any]:
    flight = load_flight(job.scenario, seed=job.seed, duration_s=job.duration_s, detector=job.detector)
    return summarise(fly_lockstep(flight))


def table(summaries: Sequence[dict[str, Any]], detectors: Sequence[str]) -> tuple[str, list[dict[str, Any]]]:
    rows: list[dict[str, Any]] = []
    for scen in dict.fromkeys(s["scenario"] for s in summaries):
        row: dict[str, Any] = {"scenario": scen}
        for det in detectors:
            mine = [s for s in summaries if s["scenario"] == scen and s["detector"] == det]
            ratios = np.array(
                [s["following_ratio"] for s in mine if s["following_ratio"] is not None and math.isfinite(s["following_ratio"])]
            )
            rel = np.array([s["agl_rel_rms"] for s in mine if s["agl_rel_rms"] is not None and math.isfinite(s["agl_rel_rms"])])
            row[det] = {
                "flights": len(mine),
                "crashes": sum(bool(s["crashed"]) for s in mine),
                "aborted": sum(bool(s["aborted"]) for s in mine),
                "following_ratio_median": float(np.median(ratios)) if ratios.size else math.nan,
                "following_ratio_max": float(np.max(ratios)) if ratios.size else math.nan,
                "agl_rel_rms_median": float(np.median(rel)) if rel.size else math.nan,
                "agl_min_m": float(min(s["agl_min_m"] for s in mine)) if mine else math.nan,
            }
        rows.append(row)
    f = lambda x: "  n/a" if not math.isfinite(x) else f"{x:5.3f}"  # noqa: E731
    head = f"{'scenario':<16}" + "".join(f" | {d:^38}" for d in detectors)
    sub = f"{'':<16}" + "".join(f" | {'crashes':>7} {'ratio med':>9} {'ratio max':>9} {'rel rms':>8}" for _ in detectors)
    lines = [head, sub, "-" * len(sub)]
    for r in rows:
        cells = ""
        for d in detectors:
            c = r[d]
            cells += f" | {c['crashes']:>3}/{c['flights']:<3} {f(c['following_ratio_median']):>9} {f(c['following_ratio_max']):>9} {f(c['agl_rel_rms_median']):>8}"
        lines.append(f"{r['scenario']:<16}{cells}")
    lines.append("ratio: following_ratio = agl_rel_rms / level_agl_rel_rms (0 perfect, 1 = flying level); rel rms: agl_rel_rms")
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
