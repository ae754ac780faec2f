"""Wall time of a lockstep SITL flight (the issue's target: a 60 s flight, 66 x 60 camera at
200 Hz, in <= 4 s), with and without its flight log, per scenario.

    .venv/bin/python tools/bench_sitl.py [--duration 60] [--rounds 2] [--json runs/bench_sitl.json]

"flight" is ``fly_lockstep``'s own wall time (world construction, kernels loaded from the
numba cache, 12,000 frames), what ``summary.json`` reports as ``wall_s``; "command" adds
opening and closing the log (the recorder process starting and catching up), the trace,
the figure: the whole ``avdm-uav sitl`` after its imports. Best of ``--rounds``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from avdm_uav.commands import sitl
from avdm_uav.commands.simflight import fly_lockstep, load_flight

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = ("grating_hills", "mountain", "snow_mountain", "flat")
TARGET_S = 4.0


@dataclass(frozen=True)
class SitlBenchRow:
    scenario: str
    duration_s: float
    unrecorded_flight_s: float  # fly_lockstep without a log
    recorded_flight_s: float  # fly_lockstep recording flight.mcap and flight.tlog (summary.json's wall_s)
    recorded_command_s: float  # the whole `avdm-uav sitl` after its imports
    realtime_factor: float  # duration over the recorded flight's wall time
    target_met: bool  # recorded flight <= 4 s per 60 s of flight


def bench(name: str, duration_s: float, rounds: int) -> SitlBenchRow:
    path = REPO / "configs" / "scenarios" / f"{name}.yaml"
    plain, recorded, command = [], [], []
    for _ in range(rounds):
        plain.append(fly_lockstep(load_flight(path, duration_s=duration_s)).wall_s)
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            summary = sitl.run(path, Path(tmp) / "out", duration_s=duration_s, quiet=True)
            command.append(time.perf_counter() - t0)
            recorded.append(summary["wall_s"])
            if summary["recording"]["error"]:
                raise RuntimeError(f"{name}: the flight log failed: {summary['recording']['error']}")
    best = min(recorded)
    return SitlBenchRow(name, duration_s, min(plain), best, min(command), duration_s / best, best <= TARGET_S * duration_s / 60.0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="simulated seconds per flight")
    parser.add_argument("--rounds", type=int, default=2, help="flights per case (the best counts)")
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), choices=SCENARIOS)
    parser.add_argument("--json", type=Path, help="also write the rows here")
    args = parser.parse_args(argv)
    fly_lockstep(load_flight(REPO / "configs" / "scenarios" / "flat.yaml", duration_s=0.5))  # load the kernels once
    rows = []
    print(f"{'scenario':<15}{'no log':>9}{'with log':>10}{'command':>9}{'x real':>8}  target <= {TARGET_S:g} s / 60 s")
    for name in args.scenarios:
        r = bench(name, args.duration, args.rounds)
        rows.append(r)
        print(f"{r.scenario:<15}{r.unrecorded_flight_s:>8.2f}s{r.recorded_flight_s:>9.2f}s{r.recorded_command_s:>8.2f}s"
              f"{r.realtime_factor:>7.1f}x  {'met' if r.target_met else 'MISSED'}")  # fmt: skip
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps([asdict(r) for r in rows], indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
