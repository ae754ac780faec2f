"""A campaign of 1,000 lockstep flights: 5 scenarios x 100 seeds x 2 detectors (avdm-cal and
the oracle) of 12 s each, on a local Dask cluster or a running one, resumable. A 12 s flight
took 2.2-4.4 s of CPU alone (avdm-cal about 1.5x the oracle) and about 5.8 s on average in a
campaign on a machine loaded by other work, so the 1,000 take about 30-50 min on two free cores.

    .venv/bin/python tools/campaign_1000.py --out runs/campaign_1000 [--jobs 2 | --scheduler tcp://host:8786]
    .venv/bin/python tools/campaign_1000.py --out runs/campaign_small --seeds 0-1      # 20 flights: a try-out

It is ``avdm-uav compare`` with these scenarios, seeds and detectors (the command it runs is
printed first): each flight is written to ``OUT/flights/`` as it finishes, Ctrl-C stops it
with the count done, the same command again flies only the missing flights, and once all
are done it writes ``OUT/compare.json``, the table and ``OUT/dist_agl_dev_p95.png``,
``OUT/dist_following_ratio.png``. Then it prints the flights' mean wall time per detector
and what the 1,000 would take on ``--jobs`` workers (measured from the flights, not assumed).
docs/CAMPAIGNS.md has the rest.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from avdm_uav.cli import main as avdm_uav

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = ("grating_hills", "mountain", "snow_mountain", "gusty_hills", "natural_flat")
DETECTORS = ("avdm-cal", "oracle")
SEEDS = "0-99"  # 5 x 100 x 2 = 1,000 flights
DURATION_S = 12.0  # calibrated at ~4.5 s, then ~7.5 s over the terrain
FULL_FLIGHTS = 1000


def estimate(out: Path, workers: int) -> str:
    """Mean flight wall time per detector in ``out/compare.json``, and the 1,000's wall time on ``workers``."""
    doc = json.loads((out / "compare.json").read_text())
    per: dict[str, list[float]] = {}
    for f in doc["flights"]:
        per.setdefault(f["detector"], []).append(float(f["wall_s"]))
    if not per:
        return "no finished flights to time"
    means = {d: sum(w) / len(w) for d, w in per.items()}
    mean_s = sum(means.values()) / len(means)  # the campaign flies each detector equally often
    parts = ", ".join(f"{d} {m:.2f} s" for d, m in means.items())
    return (f"flight wall time: {parts} (mean {mean_s:.2f} s, on workers sharing this machine's load); "
            f"{FULL_FLIGHTS} flights on {workers} workers: about {FULL_FLIGHTS * mean_s / workers / 60:.0f} min")  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, required=True, help="the campaign's directory (the same one to resume)")
    p.add_argument("--seeds", default=SEEDS, help=f"default {SEEDS} (1,000 flights); e.g. 0-1 for a try-out of 20")
    p.add_argument("--duration", type=float, default=DURATION_S, help=f"seconds per flight (default {DURATION_S:g})")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--jobs", type=int, default=None, help="local cluster's worker processes (default 2)")
    where.add_argument("--scheduler", default=None, help="a running Dask scheduler's tcp://host:port")
    args = p.parse_args(argv)
    cmd = ["compare", *(str(REPO / "configs" / "scenarios" / f"{s}.yaml") for s in SCENARIOS), "--seeds", args.seeds,
           "--detectors", ",".join(DETECTORS), "--duration", f"{args.duration:g}", "--out", str(args.out)]  # fmt: skip
    cmd += ["--scheduler", args.scheduler] if args.scheduler else ["--jobs", str(args.jobs or 2)]
    print("avdm-uav " + shlex.join(cmd), flush=True)
    rc = avdm_uav(cmd)
    if rc == 0 and args.scheduler is None:
        print(estimate(args.out, args.jobs or 2))
    return rc


if __name__ == "__main__":
    raise SystemExit(main())
