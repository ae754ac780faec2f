"""Velocity step responses of the PX4-like flight controller, as a figure and the issue's figures.

    .venv/bin/python tools/step_response.py [--plant jsbsim|test] [--out runs/step_response.png] [--json runs/step_response.json]

One flight from a hover, the controller at its ``rate_hz`` holding each command over the
plant's steps: north 0 -> 3 m/s (t = 1 s), 3 -> 0 m/s (t = 9 s), then climb 1 m/s (t = 17 s)
and descend 1 m/s (t = 21 s). Printed: the time to stay within 10 % of 3 m/s (target <= 3 s),
the time to stay below 0.3 m/s after the stop (target <= 4 s), the largest pitch of each
(target >= 2 deg), the vertical steps' times to stay within 10 %.

The plant is the unit tests' rigid body (``tests/unit/test_flight_control.py``: 6-DoF, Euler
at 1 kHz, the default vehicle). Any object with ``dt`` (s), ``state()`` (a
``sim_bridge.rigid_body.VehicleState``) and ``step(actuators)`` (one ``dt``) can stand in:
pass ``make_plant`` to :func:`step_responses` (the JSBSim vehicle behind such an adapter).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Protocol

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sim_bridge.flight_control import FlightController, MulticopterConfig
from sim_bridge.rigid_body import Actuators, VehicleState

# (start time s, north m/s, down m/s) of each velocity setpoint after the hover
SCHEDULE = ((1.0, 3.0, 0.0), (9.0, 0.0, 0.0), (17.0, 0.0, -1.0), (21.0, 0.0, 1.0))
END_S = 25.0


class Plant(Protocol):
    @property
    def dt(self) -> float: ...
    def state(self) -> VehicleState: ...
    def step(self, act: Actuators) -> None: ...


@dataclass(frozen=True)
class StepFigures:
    track_3_m_s_within_10pct_s: float  # after the 0 -> 3 m/s step; target <= 3 s
    pitch_accelerating_deg: float  # the largest nose-down pitch while accelerating; target >= 2
    stop_below_0_3_m_s_s: float  # after the 3 -> 0 m/s step; target <= 4 s
    pitch_braking_deg: float  # the largest nose-up pitch while braking; target >= 2
    climb_1_m_s_within_10pct_s: float
    descend_1_m_s_within_10pct_s: float

    def targets_met(self) -> bool:
        return (
            self.track_3_m_s_within_10pct_s <= 3.0
            and self.stop_below_0_3_m_s_s <= 4.0
            and min(self.pitch_accelerating_deg, self.pitch_braking_deg) >= 2.0
        )


def _default_plant() -> Plant:
    from tests.unit.test_flight_control import QuadPlant

    return QuadPlant()


class JSBSimPlant:
    """The simulator's own vehicle (``JSBSimMultirotor``, the default quadrotor, no wind) 10 m
    above flat ground, as a ``Plant``."""

    def __init__(self) -> None:
        from sim_bridge.jsbsim_vehicle import JSBSimMultirotor, MultirotorConfig

        self.vehicle = JSBSimMultirotor(MultirotorConfig(), lambda x_m: 0.0, altitude0_m=10.0)
        self.dt = self.vehicle.config.dt_s

    def state(self) -> VehicleState:
        return self.vehicle.state

    def step(self, act: Actuators) -> None:
        self.vehicle.step(act)


def fly_schedule(make_plant: Callable[[], Plant] = _default_plant, config: MulticopterConfig | None = None) -> list[VehicleState]:
    """The scheduled flight: the state before each control step, at the controller's rate."""
    ctl = FlightController(config, armed=True)
    plant = make_plant()
    rate_hz = ctl.config.rate_hz
    substeps = max(1, round(1.0 / (rate_hz * plant.dt)))
    pending = list(SCHEDULE)
    states = []
    for k in range(round(END_S * rate_hz)):
        t_s = k / rate_hz
        while pending and t_s >= pending[0][0]:
            _, north, down = pending.pop(0)
            ctl.set_velocity(north, 0.0, down)
        s = plant.state()
        states.append(s)
        act = ctl.control(s, 1.0 / rate_hz)
        for _ in range(substeps):
            plant.step(act)
    return states


def _settled_s(ts: list[float], values: list[float], t0: float, t1: float, ok: Callable[[float], bool]) -> float:
    """Seconds after ``t0`` from which ``ok`` holds until ``t1`` (inf if never)."""
    window = [(t, v) for t, v in zip(ts, values, strict=True) if t0 <= t < t1]
    for i, (t, _) in enumerate(window):
        if all(ok(v) for _, v in window[i:]):
            return t - t0
    return math.inf


def figures(states: list[VehicleState], rate_hz: float) -> StepFigures:
    ts = [k / rate_hz for k in range(len(states))]
    vx = [s.vx_m_s for s in states]
    vz = [s.vz_up_m_s for s in states]
    pitch = [math.degrees(s.pitch_rad) for s in states]
    (t_go, _, _), (t_stop, _, _), (t_up, _, _), (t_down, _, _) = SCHEDULE
    in_window = [(t, p) for t, p in zip(ts, pitch, strict=True)]
    return StepFigures(
        _settled_s(ts, vx, t_go, t_stop, lambda v: abs(v - 3.0) <= 0.3),
        -min(p for t, p in in_window if t_go <= t < t_stop),
        _settled_s(ts, vx, t_stop, t_up, lambda v: abs(v) < 0.3),
        max(p for t, p in in_window if t_stop <= t < t_up),
        _settled_s(ts, vz, t_up, t_down, lambda v: abs(v - 1.0) <= 0.1),
        _settled_s(ts, vz, t_down, END_S, lambda v: abs(v + 1.0) <= 0.1),
    )


def plot(states: list[VehicleState], rate_hz: float, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ts = [k / rate_hz for k in range(len(states))]
    sp_n, sp_up = [], []
    for t in ts:
        active = [s for s in SCHEDULE if s[0] <= t]
        sp_n.append(active[-1][1] if active else 0.0)
        sp_up.append(-active[-1][2] if active else 0.0)
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True, layout="constrained")
    axes[0].plot(ts, sp_n, "k--", lw=1, label="setpoint")
    axes[0].plot(ts, [s.vx_m_s for s in states], label="north velocity")
    axes[0].axhspan(2.7, 3.3, color="g", alpha=0.1, label="3 m/s +-10 %")
    axes[0].set_ylabel("m/s")
    axes[1].plot(ts, [math.degrees(s.pitch_rad) for s in states], color="C1", label="pitch (nose up +)")
    axes[1].set_ylabel("deg")
    axes[2].plot(ts, sp_up, "k--", lw=1, label="setpoint")
    axes[2].plot(ts, [s.vz_up_m_s for s in states], color="C2", label="climb rate")
    axes[2].set_ylabel("m/s")
    axes[2].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8, framealpha=0.9)
    fig.suptitle("PX4-like cascade: velocity steps (sim_bridge.flight_control)")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)


def step_responses(
    make_plant: Callable[[], Plant] = _default_plant, config: MulticopterConfig | None = None, out: Path | None = None
) -> StepFigures:
    """Fly the schedule, plot it to ``out`` (if given) and return the figures."""
    rate_hz = (config or MulticopterConfig()).rate_hz
    states = fly_schedule(make_plant, config)
    if out is not None:
        plot(states, rate_hz, out)
    return figures(states, rate_hz)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/step_response.png"), help="the figure (PNG)")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    parser.add_argument("--plant", choices=("jsbsim", "test"), default="jsbsim",
                        help="the simulator's JSBSim quadrotor (default) or the unit tests' rigid body")  # fmt: skip
    args = parser.parse_args(argv)
    f = step_responses(JSBSimPlant if args.plant == "jsbsim" else _default_plant, out=args.out)
    print(f"plant: {'JSBSim quadrotor (sim_bridge.jsbsim_vehicle)' if args.plant == 'jsbsim' else 'the unit tests rigid body'}")
    print(
        f"3 m/s within 10 %:        {f.track_3_m_s_within_10pct_s:5.2f} s  (target <= 3 s), pitch {f.pitch_accelerating_deg:.1f} deg down"
    )
    print(f"stop below 0.3 m/s:       {f.stop_below_0_3_m_s_s:5.2f} s  (target <= 4 s), pitch {f.pitch_braking_deg:.1f} deg up")
    print(f"climb 1 m/s within 10 %:  {f.climb_1_m_s_within_10pct_s:5.2f} s")
    print(f"descend 1 m/s within 10 %: {f.descend_1_m_s_within_10pct_s:4.2f} s")
    print(f"targets {'met' if f.targets_met() else 'MISSED'}; wrote {args.out}")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(asdict(f), indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0 if f.targets_met() else 1


if __name__ == "__main__":
    sys.exit(main())
