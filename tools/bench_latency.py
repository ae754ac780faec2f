"""The flight loop's cost: latency from a frame's reception to its setpoint leaving, and CPU.

Runs ``avdm-uav sitl --realtime`` (simulator and companion as two processes on loopback,
66 x 60 frames at 200 Hz) for each backend and prints the median and 99th percentile of the
companion's frame-to-setpoint latency, the frames dropped, the setpoint rate achieved, and
the CPU time the companion process (every thread) and its recorder process spent from the
first frame to the last, as a share of one core and per frame (``fly_summary.json``'s
``cpu``). Targets: companion <= 5 % and recorder <= 5 % of a core, latency p99 <= 1 ms.

    python tools/bench_latency.py [--duration 20] [--backends pymavlink mavsdk] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from avdm_uav.commands.sitl import run_realtime

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", type=Path, default=REPO / "configs" / "scenarios" / "grating_hills.yaml")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--backends", nargs="+", default=["pymavlink", "mavsdk"])
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    rows = []
    for backend in args.backends:
        with tempfile.TemporaryDirectory() as d:
            s = run_realtime(args.scenario, Path(d), duration_s=args.duration, backend=backend, quiet=True)
        active = max(1e-9, args.duration - (s.get("calibrated_at_s") or 0.0))
        rows.append({
            "backend": backend, "latency_median_ms": s["latency_median_ms"], "latency_p99_ms": s["latency_p99_ms"],
            "frames": s["frames"], "frames_dropped": s["frames_dropped"], "setpoints": s["setpoints"],
            "setpoint_rate_hz": s["setpoint_rate_hz"], "following_ratio": s["following_ratio"], "crashed": s["crashed"],
            "active_s": active, **{f"cpu_{k}": v for k, v in (s.get("cpu") or {}).items()},
        })  # fmt: skip
    print("the loop's cost in a real-time SITL (66 x 60 at 200 Hz, two processes): frame reception -> setpoint sent, and CPU")
    print(f"{'backend':<10} {'median':>8} {'p99':>8} {'frames':>7} {'dropped':>8} {'setpoints':>9} {'ratio':>6} "
          f"{'companion':>10} {'recorder':>9} {'us/frame':>9}")  # fmt: skip
    for r in rows:
        print(f"{r['backend']:<10} {r['latency_median_ms']:>6.2f}ms {r['latency_p99_ms']:>6.2f}ms {r['frames']:>7} "
              f"{r['frames_dropped']:>8} {r['setpoints']:>9} {r['following_ratio']:>6.3f} "
              f"{r.get('cpu_companion_core_pct', float('nan')):>9.1f}% {r.get('cpu_recorder_core_pct', float('nan')):>8.1f}% "
              f"{r.get('cpu_companion_us_per_frame', float('nan')):>9.0f}")  # fmt: skip
    print("targets: companion <= 5 % and recorder <= 5 % of one core, latency p99 <= 1 ms")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
