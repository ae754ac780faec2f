"""Closed-loop speed of the JSBSim vehicle: set lift + write terrain + step + read state.

    .venv/bin/python tools/bench_vehicle.py [--seconds 2] [--json out.json]

Two loops over a sloping, wavy terrain at the default 1 kHz step:
``closed_loop`` changes the lift every step (a height controller's case; each step then
costs two JSBSim runs, see sim_bridge/jsbsim_vehicle.py), ``constant_lift`` holds it.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from sim_bridge.jsbsim_vehicle import JSBSimVehicle, VehicleConfig


@dataclass(frozen=True)
class VehicleBench:
    closed_loop_steps_per_s: float
    constant_lift_steps_per_s: float
    realtime_factor: float  # closed-loop simulated seconds per wall-clock second
    dt_s: float
    seconds_per_loop: float


def terrain_m(x_m: float) -> float:
    return 0.05 * x_m + 0.2 * math.sin(0.5 * x_m)


def _steps_per_s(vehicle: JSBSimVehicle, seconds: float, vary_lift: bool) -> float:
    target_agl_m, kp_n_per_m, kd_n_per_m_s = 1.5, 4.0, 3.0
    steps, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds:
        for _ in range(1000):
            state = vehicle.state
            if vary_lift:  # a PD controller on height above ground
                lift_n = vehicle.hover_lift_n + kp_n_per_m * (target_agl_m - state.agl_m) - kd_n_per_m_s * state.vz_up_m_s
            else:
                lift_n = vehicle.hover_lift_n
            vehicle.step(lift_n)
        steps += 1000
        if vehicle.state.ground_contact:
            raise RuntimeError("the benchmark flight touched the ground")
    return steps / elapsed


def bench(seconds: float = 2.0) -> VehicleBench:
    config = VehicleConfig()
    vehicle = JSBSimVehicle(config, terrain_m, altitude0_m=1.5)
    closed = _steps_per_s(vehicle, seconds, vary_lift=True)
    vehicle.reset(altitude0_m=500.0)  # high enough to clear the rising terrain without control
    constant = _steps_per_s(vehicle, seconds, vary_lift=False)
    return VehicleBench(closed, constant, closed * config.dt_s, config.dt_s, seconds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="wall-clock seconds per loop")
    parser.add_argument("--json", type=Path, default=None, help="also write the result here")
    args = parser.parse_args()
    result = bench(args.seconds)
    print(f"closed loop (lift changes every step): {result.closed_loop_steps_per_s:,.0f} steps/s")
    print(f"constant lift:                         {result.constant_lift_steps_per_s:,.0f} steps/s")
    print(f"real-time factor at dt = {result.dt_s} s:       {result.realtime_factor:,.0f}x")
    if args.json is not None:
        args.json.write_text(json.dumps(asdict(result), indent=2) + "\n")


if __name__ == "__main__":
    main()
