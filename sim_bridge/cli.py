"""The ``avdm-sim`` command line: parsing only."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from avdm_common.errors import AVDMError, ConfigError
from avdm_common.versions import VersionAction


class _Parser(argparse.ArgumentParser):
    """Usage errors in one line (the option, what is wrong) with exit code 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _baud(text: str) -> int:
    """A --baud value: a positive whole number of bits/s (``serialport.check_baud``)."""
    from avdm_common.serialport import check_baud

    try:
        return check_baud(text, where="")
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def cmd_serve(args: argparse.Namespace) -> int:
    from sim_bridge.mavlink_vehicle import Personality
    from sim_bridge.scenario import load_scenario
    from sim_bridge.serve import ServeOptions, serve

    scenario = load_scenario(args.scenario, seed=args.seed, duration_s=args.duration)  # --duration checked as duration_s
    opts = ServeOptions(
        mavlink=args.mavlink,
        baud=args.baud,
        autopilot=Personality(args.autopilot),
        frames=args.frames,
        speed=args.speed,
        duration_s=args.duration,
        signing_key=args.signing_key,
        start_armed=not args.ground_start,
        out=args.out,
        tlog=args.tlog,
        wait_for_companion_s=args.wait_for_companion,
    )
    summary = serve(scenario, opts)
    return 1 if summary["crashed"] else 0


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="avdm-sim", description="The SITL vehicle: JSBSim, terrain, camera, MAVLink.")
    p.add_argument("--version", action=VersionAction)
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    s = sub.add_parser("serve", help="run a scenario's vehicle in real time as a MAVLink vehicle with a frame stream")
    s.add_argument("scenario", type=Path)
    s.add_argument(
        "--mavlink",
        default="udpout:127.0.0.1:14540",
        help="pymavlink URL (default udpout:127.0.0.1:14540, PX4 SITL style), or a serial device: /dev/ttyUSB1, "
        "serial:///dev/ttyUSB1:921600 (the vehicle at the far end of a serial line)",
    )
    s.add_argument("--baud", type=_baud, default=None, metavar="N",
                   help="a serial --mavlink device's bits/s (default 57600, as ArduPilot's telemetry ports)")  # fmt: skip
    s.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4", help="the MAVLink personality")
    s.add_argument(
        "--frames", default="tcp://127.0.0.1:5600", help="where to publish camera frames (ZeroMQ; loopback by default)"
    )
    s.add_argument("--speed", type=float, default=1.0, help="simulation speed as a multiple of real time")
    s.add_argument("--duration", type=float, default=None, help="seconds of simulation (default: the scenario's)")
    s.add_argument("--seed", type=int, default=None)
    s.add_argument(
        "--signing-key", type=Path, default=None, help="MAVLink 2 signing key: only correctly signed commands are obeyed"
    )
    s.add_argument("--ground-start", action="store_true", help="start landed and disarmed instead of airborne in Hold")
    s.add_argument("--out", type=Path, default=None, help="write truth.npz and serve_summary.json here")
    s.add_argument("--tlog", type=Path, default=None, help="record the MAVLink traffic (both directions) as a tlog")
    s.add_argument(
        "--wait-for-companion",
        type=float,
        default=0.0,
        metavar="S",
        help="hold the clock (and the frames) until a companion's heartbeat arrives, up to S seconds",
    )
    s.set_defaults(func=cmd_serve)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        from avdm_common.jitnotice import compile_notice

        with compile_notice():  # the camera's kernels, compiled by the warm-up render on a first run
            return int(args.func(args) or 0)
    except (AVDMError, ValueError, OSError) as exc:  # a bad input or a port in use: one line, never a traceback
        print(f"avdm-sim {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
