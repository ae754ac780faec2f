"""Steps per second of the JSBSim rigid-body multirotor, closed loop with the flight controller and open loop.

    .venv/bin/python tools/bench_vehicle.py [--seconds 2] [--json runs/bench_vehicle.json]

Two loops of ``JSBSimMultirotor.step`` (rotor lag, terrain written, one JSBSim run, the
state read; see sim_bridge/jsbsim_vehicle.py) over a wavy terrain at the default 1 kHz step,
no wind:

* ``closed_loop``: the PX4-like ``FlightController`` (default config, armed) flies a 3 m/s
  north velocity setpoint at 1.5 m, called every ``1 / rate_hz`` (4 physics steps at
  250 Hz) with its command held in between, as the world runs it. The command changes at
  every call, so the rotors' lag moves and is written every step. The controller's own
  share of the time is measured separately.
* ``open_loop``: the hover thrust held, no controller: the vehicle's floor (the rotors settle
  and nothing is written but the terrain).

Wall-clock seconds per loop are ``--seconds``; the vehicle is built and reset outside the
timing.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sim_bridge.flight_control import FlightController, MulticopterConfig
from sim_bridge.jsbsim_vehicle import Actuators, JSBSimMultirotor, MultirotorConfig

ALTITUDE_M = 1.5  # start height above the datum; the terrain stays within +-0.2 m of it
CRUISE_M_S = 3.0  # north, closed loop
STEPS_PER_CHUNK = 1000  # steps between clock reads and ground checks


@dataclass(frozen=True)
class VehicleBench:
    closed_loop_steps_per_s: float  # physics steps per wall second, controller included
    open_loop_steps_per_s: float  # physics steps per wall second, hover thrust held
    realtime_factor: float  # closed-loop simulated seconds per wall-clock second
    controller_us_per_call: float  # FlightController.control alone, closed loop
    controller_rate_hz: float
    dt_s: float
    seconds_per_loop: float


def terrain_m(x_m: float) -> float:
    """A wavy profile along north, m (zero mean: level flight clears it)."""
    return 0.2 * math.sin(0.5 * x_m) + 0.05 * math.sin(2.3 * x_m)


def _closed_loop(vehicle: JSBSimMultirotor, controller: FlightController, seconds: float) -> tuple[float, float]:
    """(steps per second, microseconds per controller call) of the controller flying the vehicle."""
    steps_per_loop = round(1.0 / (controller.config.rate_hz * vehicle.config.dt_s))
    loop_dt_s = steps_per_loop * vehicle.config.dt_s
    step, control, clock = vehicle.step, controller.control, time.perf_counter
    state, command = vehicle.state, Actuators(vehicle.hover_thrust_n)
    steps, calls, in_controller_s = 0, 0, 0.0
    start = clock()
    while (elapsed := clock() - start) < seconds:
        for n in range(steps, steps + STEPS_PER_CHUNK):
            if n % steps_per_loop == 0:
                t0 = clock()
                command = control(state, loop_dt_s)
                in_controller_s += clock() - t0
                calls += 1
            state = step(command)
        steps += STEPS_PER_CHUNK
        if state.ground_contact:
            raise RuntimeError(f"the closed-loop flight touched the ground at t = {state.t_s:.3f} s")
    if abs(state.vx_m_s - CRUISE_M_S) > 0.1 or abs(state.altitude_m - ALTITUDE_M) > 0.1:
        raise RuntimeError(
            f"the controller did not fly the setpoint: vx {state.vx_m_s:.3f} m/s, altitude {state.altitude_m:.3f} m"
        )
    return steps / elapsed, in_controller_s / calls * 1e6


def _open_loop(vehicle: JSBSimMultirotor, seconds: float) -> float:
    """Steps per second with the hover thrust held."""
    step, hover, clock = vehicle.step, Actuators(vehicle.hover_thrust_n), time.perf_counter
    steps, start = 0, clock()
    while (elapsed := clock() - start) < seconds:
        for _ in range(STEPS_PER_CHUNK):
            state = step(hover)
        steps += STEPS_PER_CHUNK
        if state.ground_contact:
            raise RuntimeError(f"the open-loop hover touched the ground at t = {state.t_s:.3f} s")
    return steps / elapsed


def bench(seconds: float = 2.0) -> VehicleBench:
    """Both loops, ``seconds`` of wall clock each."""
    config = MultirotorConfig()
    vehicle = JSBSimMultirotor(config, terrain_m, altitude0_m=ALTITUDE_M)
    controller = FlightController(MulticopterConfig(), armed=True)
    controller.set_velocity(CRUISE_M_S, 0.0, 0.0)
    closed, controller_us = _closed_loop(vehicle, controller, seconds)
    vehicle.reset(altitude0_m=ALTITUDE_M)
    opened = _open_loop(vehicle, seconds)
    rate_hz = controller.config.rate_hz
    return VehicleBench(closed, opened, closed * config.dt_s, controller_us, rate_hz, config.dt_s, seconds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="wall-clock seconds per loop")
    parser.add_argument("--json", type=Path, default=None, help="also write the result here")
    args = parser.parse_args()
    r = bench(args.seconds)
    print(f"closed loop (FlightController at {r.controller_rate_hz:g} Hz): {r.closed_loop_steps_per_s:,.0f} steps/s")
    print(f"  of which the controller:                 {r.controller_us_per_call:.1f} us per call")
    print(f"open loop (hover thrust held):             {r.open_loop_steps_per_s:,.0f} steps/s")
    print(f"real-time factor, closed loop, dt = {r.dt_s:g} s: {r.realtime_factor:,.0f}x")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(asdict(r), indent=2) + "\n")


if __name__ == "__main__":
    main()
