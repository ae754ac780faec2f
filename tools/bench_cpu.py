"""CPU time of lockstep SITL flights: simulated seconds per CPU second, this checkout against
others (a baseline commit checked out with ``git worktree add``), alternated round by round.

    .venv/bin/python tools/bench_cpu.py --tree base=/tmp/base [--tree old=/tmp/old] \\
        [--scenarios snow_mountain grating_hills] [--duration 10] [--rounds 5] [--json runs/speed_snow.json]

On a shared machine wall time says how busy the machine is; the CPU time of one
single-threaded flight (``time.process_time()`` around ``fly_lockstep``, numba and OpenMP
limited to one thread) says what the flight costs, and simulated seconds over it is the real-time
factor the flight would have on a free core. Each flight runs in its own process (the tree's
code on ``PYTHONPATH``, the kernels loaded from its numba cache by a short flight first, not
timed); each round flies every tree once per scenario, in turn, so slow and busy minutes fall on
all of them alike; the median over the rounds counts, and the median of each round's ratio
to this checkout's flight in the same round (the steadier comparison on a busy machine). The timed call includes building the world
(the scenario's terrain and texture), as ``summary.json``'s ``wall_s`` does.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = ("snow_mountain", "grating_hills", "gusty_hills", "ground_start")

# Run in the child, with the tree's code first on the path: one flight, its CPU seconds as JSON.
_CHILD = """
import json, sys, time
from pathlib import Path
from avdm_uav.commands.simflight import fly_lockstep, load_flight
tree, name, duration_s = Path(sys.argv[1]), sys.argv[2], float(sys.argv[3])
fly_lockstep(load_flight(tree / "configs" / "scenarios" / "flat.yaml", duration_s=0.2))  # the kernels, from the cache
flight = load_flight(tree / "configs" / "scenarios" / f"{name}.yaml", duration_s=duration_s)
c0, w0 = time.process_time(), time.perf_counter()
result = fly_lockstep(flight)
cpu_s, wall_s = time.process_time() - c0, time.perf_counter() - w0
frames = int(len(result.trace["t_s"]))
print(json.dumps({"cpu_s": cpu_s, "wall_s": wall_s, "frames": frames}))
"""


@dataclass(frozen=True)
class CpuBenchRow:
    scenario: str
    tree: str  # the name given with --tree ("head": this checkout)
    path: str
    duration_s: float  # simulated seconds per flight
    rounds: int
    cpu_s: list[float]  # each round's CPU seconds, in order
    median_cpu_s: float
    realtime_factor: float  # simulated seconds / median CPU seconds
    median_wall_s: float  # for comparison only: the machine's load is in it
    median_ratio_to_head: float  # the median over rounds of this tree's CPU seconds / head's in the same round


def fly_once(tree: Path, name: str, duration_s: float) -> dict[str, float]:
    """One flight of ``name`` with ``tree``'s code in a fresh single-threaded process."""
    env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1",
               OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", _CHILD, str(tree), name, str(duration_s)], env=env, cwd=tree,
                         capture_output=True, text=True, check=False)  # fmt: skip
    if out.returncode != 0:
        tail = (out.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise RuntimeError(f"{name} with {tree}: the flight failed: {tail}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench(trees: dict[str, Path], scenarios: list[str], duration_s: float, rounds: int,
          log: bool = True) -> list[CpuBenchRow]:  # fmt: skip
    cpu: dict[tuple[str, str], list[float]] = {(s, t): [] for s in scenarios for t in trees}
    wall: dict[tuple[str, str], list[float]] = {(s, t): [] for s in scenarios for t in trees}
    for k in range(rounds):
        for s in scenarios:
            for t, path in trees.items():
                r = fly_once(path, s, duration_s)
                cpu[s, t].append(r["cpu_s"])
                wall[s, t].append(r["wall_s"])
                if log:
                    print(f"round {k + 1}/{rounds} {s:<14} {t:<10} {r['cpu_s']:7.2f} s CPU {r['wall_s']:7.2f} s wall "
                          f"{duration_s / r['cpu_s']:6.1f}x", flush=True)  # fmt: skip
    rows = []
    for s in scenarios:
        for t, path in trees.items():
            med = statistics.median(cpu[s, t])
            paired = statistics.median(c / h for c, h in zip(cpu[s, t], cpu[s, "head"], strict=True))
            rows.append(CpuBenchRow(s, t, str(path), duration_s, rounds, cpu[s, t], med, duration_s / med,
                                    statistics.median(wall[s, t]), paired))  # fmt: skip
    return rows


def _tree(text: str) -> tuple[str, Path]:
    name, sep, path = text.partition("=")
    if not sep or not name or not path:
        raise argparse.ArgumentTypeError(f"--tree takes NAME=PATH, got {text!r}")
    p = Path(path).resolve()
    if not (p / "avdm_uav" / "commands" / "simflight.py").is_file():
        raise argparse.ArgumentTypeError(f"--tree {name}: {p} is not a checkout of this project")
    return name, p


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tree", type=_tree, action="append", default=[], metavar="NAME=PATH",
                        help="another checkout to time (repeatable); this one is 'head'")  # fmt: skip
    parser.add_argument("--scenarios", nargs="+", default=["snow_mountain"], choices=SCENARIOS)
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds per flight")
    parser.add_argument("--rounds", type=int, default=5, help="flights per scenario and tree (the median counts)")
    parser.add_argument("--json", type=Path, help="also write the rows here")
    args = parser.parse_args(argv)
    if not args.duration > 0 or args.rounds < 1:
        parser.error("--duration must be > 0 and --rounds >= 1")
    trees = dict(args.tree)
    if "head" in trees:
        parser.error("--tree head: the name is this checkout's")
    trees = {"head": REPO, **trees}
    try:
        rows = bench(trees, args.scenarios, args.duration, args.rounds)
    except RuntimeError as e:
        print(f"bench_cpu: {e}", file=sys.stderr)
        return 1
    print(f"\n{'scenario':<15}{'tree':<10}{'median CPU':>11}{'x real':>8}{'CPU / head (paired)':>21}")
    for r in rows:
        print(f"{r.scenario:<15}{r.tree:<10}{r.median_cpu_s:>10.2f}s{r.realtime_factor:>7.1f}x"
              f"{r.median_ratio_to_head:>20.2f}x")  # fmt: skip
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        meta = {"method": "time.process_time() of fly_lockstep, one process per flight, NUMBA/OMP threads 1, "
                          "trees alternated each round, medians", "rows": [asdict(r) for r in rows]}  # fmt: skip
        args.json.write_text(json.dumps(meta, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
