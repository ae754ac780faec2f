"""Companion latency: from a frame's reception to its setpoint leaving, in a real-time SITL.

Runs ``avdm-uav sitl --realtime`` (simulator and companion as two processes on loopback,
66 x 60 frames at 200 Hz) for each backend and prints the median and 99th percentile of the
companion's frame-to-setpoint latency, the frames dropped and the setpoint rate achieved.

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
            "active_s": active,
        })  # fmt: skip
    print("companion latency, frame reception -> setpoint sent (real-time SITL, 66 x 60 at 200 Hz, two processes)")
    print(f"{'backend':<10} {'median':>8} {'p99':>8} {'frames':>7} {'dropped':>8} {'setpoints':>9} {'ratio':>6}")
    for r in rows:
        print(f"{r['backend']:<10} {r['latency_median_ms']:>6.2f}ms {r['latency_p99_ms']:>6.2f}ms {r['frames']:>7} "
              f"{r['frames_dropped']:>8} {r['setpoints']:>9} {r['following_ratio']:>6.3f}")  # fmt: skip
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
