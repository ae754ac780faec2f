"""The ``avdm-uav`` command line: parsing only; each command is a typed function elsewhere."""

from __future__ import annotations

import argparse
import dataclasses
import math
import shlex
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

from avdm_common.errors import AVDMError, ConfigError
from avdm_common.versions import VersionAction


def _detectors(text: str) -> list[str]:
    return [d.strip() for d in text.split(",") if d.strip()]


class _Parser(argparse.ArgumentParser):
    """An argparse parser whose usage errors are one line (the option, what is wrong, where
    to read more) with exit code 2, instead of the usage block and the error."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _number(lo: float, hi: float, unit: str = "", *, lo_open: bool = True) -> Callable[[str], float]:
    """An argparse type: a finite float in (lo, hi] (or [lo, hi] with ``lo_open=False``);
    NaN, infinities and values out of range are usage errors that give the range."""
    left = "(" if lo_open else "["
    where = f"{left}{lo:g}, {hi:g}]" + (f" {unit}" if unit else "")

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number in {where}, got {text!r}") from None
        if not (math.isfinite(value) and (value > lo if lo_open else value >= lo) and value <= hi):
            raise argparse.ArgumentTypeError(f"must be a finite number in {where}, got {text!r}")
        return value

    return parse


def _whole(lo: int, hi: int) -> Callable[[str], int]:
    """An argparse type: a whole number in [lo, hi]."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a whole number in [{lo}, {hi}], got {text!r}") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"must be a whole number in [{lo}, {hi}], got {text!r}")
        return value

    return parse


BENCH_MAX_SIDE_PX = 4096  # bench frames: at most this many pixels a side ...
BENCH_MAX_PIXELS = 1920 * 1080  # ... and this many in all (bench holds 200 frames of each size: ~400 MB here)
BENCH_MIN_ROWS = 8  # the model needs 8 rows along the motion axis


def _size(text: str) -> tuple[int, int]:
    """A bench frame size WxH, within the bench's limits (it renders 200 frames of it)."""
    try:
        w, h = text.lower().split("x")
        rows, cols = int(h), int(w)
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must look like 320x240 (width x height), got {text!r}") from None
    if not (BENCH_MIN_ROWS <= rows <= BENCH_MAX_SIDE_PX and 1 <= cols <= BENCH_MAX_SIDE_PX and rows * cols <= BENCH_MAX_PIXELS):
        raise argparse.ArgumentTypeError(
            f"size {text!r} is out of range: width 1..{BENCH_MAX_SIDE_PX}, height {BENCH_MIN_ROWS}..{BENCH_MAX_SIDE_PX} "
            f"and at most {BENCH_MAX_PIXELS} pixels (1920x1080)"
        )
    return rows, cols


def _load_avdm(path: Path | None):
    from avdm_uav.model import AVDMConfig
    from avdm_uav.paths import DEFAULT_AVDM_CONFIG, shipped

    return AVDMConfig.from_yaml(path if path is not None else shipped(DEFAULT_AVDM_CONFIG))


def _load_peers(path: Path | None):
    from avdm_uav.detectors import shipped_peers
    from avdm_uav.detectors.config import PeersConfig

    return PeersConfig.from_yaml(path) if path is not None else shipped_peers()


def cmd_gratings(args: argparse.Namespace) -> int:
    from avdm_uav.commands import gratings

    if args.rates:  # the frame-rate set only, each rate with its own fitted config
        configs = {rate: _load_avdm(path) for rate, path in args.rates.items()}
        for rate, config in configs.items():
            if config.frame_rate_hz != rate:
                raise ConfigError(f"--rates: the config given for {rate:g} Hz runs at {config.frame_rate_hz:g} Hz; "
                                  f"fit one with `avdm-uav fit --frame-rate-hz {rate:g} --tau-s {1 / rate:.6g} --out ...`")  # fmt: skip
        detectors = args.detectors or gratings.default_detectors(next(iter(configs.values())))
        gratings.run_rates(args.out, configs, detectors, _load_peers(args.peers))
        return 0
    spec = gratings.QUICK if args.quick else None
    gratings.run(args.out, args.detectors, _load_avdm(args.config), _load_peers(args.peers), spec, args.acceptance_deg,
                 with_heldout=not args.no_heldout)  # fmt: skip
    return 0


def _rate_configs(text: str) -> dict[float, Path]:
    """``30=a.yaml,60=b.yaml``: a fitted model config per frame rate."""
    out: dict[float, Path] = {}
    for part in text.split(","):
        rate, sep, path = part.partition("=")
        try:
            hz = float(rate)
        except ValueError:
            hz = math.nan
        if not sep or not path or not (math.isfinite(hz) and 0 < hz <= 10000):
            raise argparse.ArgumentTypeError(f"expected RATE_HZ=CONFIG.yaml[,...], got {part!r}")
        out[hz] = Path(path)
    return out


def cmd_textures(args: argparse.Namespace) -> int:
    from avdm_uav.commands import textures

    spec = textures.QUICK if args.quick else None
    textures.run(args.out, args.detectors, _load_avdm(args.config), _load_peers(args.peers), spec, args.jobs)
    return 0


def cmd_fit(args: argparse.Namespace) -> int:
    from avdm_uav.commands import fit
    from avdm_uav.model import AVDMConfig
    from avdm_uav.paths import DEFAULT_AVDM_CONFIG

    src = args.config if args.config is not None else DEFAULT_AVDM_CONFIG
    config = AVDMConfig.from_yaml(src) if src.is_file() else AVDMConfig()
    command = "avdm-uav fit " + " ".join(shlex.quote(a) for a in sys.argv[2:]) if len(sys.argv) > 2 else "avdm-uav fit"
    spec = fit.QUICK if args.quick else fit.FitSpec()
    if args.no_saturation:
        spec = dataclasses.replace(spec, saturation=False)
    if args.only == "saturation":
        eye_options = ("pixel_pitch_deg", "frame_rate_hz", "rows", "cols", "tau_s", "acceptance_deg", "peers_out")
        given = [f"--{k.replace('_', '-')}" for k in eye_options if getattr(args, k) is not None]
        if given or args.no_saturation:
            print(
                f"avdm-uav fit: error: --only saturation keeps the config's eye and fits; drop {', '.join(given) or '--no-saturation'}",
                file=sys.stderr,
            )
            return 2
        fit.run_saturation(config, args.out, spec, command.strip(), force=args.force)
        return 0
    overrides = {
        k: v
        for k, v in (
            ("pixel_pitch_deg", args.pixel_pitch_deg),
            ("frame_rate_hz", args.frame_rate_hz),
            ("rows", args.rows),
            ("cols", args.cols),
            ("tau_s", args.tau_s),
        )
        if v is not None
    }
    if overrides:
        # A new eye: the old fit does not apply to it, so start from an unfitted decoder.
        from avdm_uav.model import DecoderConfig

        config = dataclasses.replace(config, **overrides, decoder=DecoderConfig(kind=config.decoder.kind))
    from avdm_uav.model import DecoderKind

    config = dataclasses.replace(config, decoder=dataclasses.replace(config.decoder, kind=DecoderKind(args.decoder), table=None))
    fit.run(
        config,
        args.out,
        _load_peers(None),
        args.peers_out,
        spec,
        args.acceptance_deg,
        command.strip(),
        force=args.force,
    )
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from avdm_uav.commands import bench

    bench.run(tuple(args.sizes) if args.sizes else ((66, 60), (240, 320)), _load_avdm(args.config), args.seconds, args.json)
    return 0


def cmd_sitl(args: argparse.Namespace) -> int:
    from avdm_uav.commands import sitl

    if args.realtime:
        summary = sitl.run_realtime(args.scenario, args.out, args.duration, args.seed, args.backend, args.autopilot, args.speed)
    else:
        summary = sitl.run(args.scenario, args.out, args.duration, args.seed, args.detector)
    return 1 if summary["crashed"] or summary["aborted"] else 0


def cmd_compare(args: argparse.Namespace) -> int:
    from avdm_uav.commands import compare

    if args.scheduler is not None and args.jobs is not None:
        raise ValueError("--jobs sets the local cluster's workers; with --scheduler the cluster's own workers fly")
    result = compare.run(args.scenarios, args.seeds, args.out, args.detectors, args.duration,
                         2 if args.jobs is None else args.jobs, scheduler=args.scheduler, retry_failed=args.retry_failed,
                         figures=not args.no_figures)  # fmt: skip
    return compare.INTERRUPTED_EXIT if result.interrupted else 0


def _course(text: str) -> float | str:
    """A --course-deg value: degrees, or "auto"."""
    if text.strip().lower() == "auto":
        return "auto"
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a course is degrees from north or auto, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"a course must be finite, got {text!r}")
    return value


def _baud(text: str) -> int:
    """A --baud value: a positive whole number of bits/s (``serialport.check_baud``)."""
    from avdm_common.serialport import check_baud

    try:
        return check_baud(text, where="")
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _serial_connect(url: str, baud: int | None) -> str:
    """A serial --connect with its baud as ``serial://DEVICE:BAUD`` (both backends' form),
    the device checked now (missing, busy, no permission: one line before the camera and the
    model start); any other URL as given (--baud with it: an error)."""
    from avdm_common.serialport import probe, serial_for
    from avdm_uav.link.session import SessionConfig, telemetry_bytes_per_s

    serial = serial_for(url, baud)
    if serial is None:
        return url
    probe(serial)
    line_bytes_s, need_bytes_s = serial.baud / 10.0, telemetry_bytes_per_s(SessionConfig())  # 8N1: 10 bits a byte
    if need_bytes_s > 0.8 * line_bytes_s:
        print(f"warning: {serial.baud} baud carries {line_bytes_s / 1e3:.1f} kB/s; the telemetry the companion asks for "
              f"(body rates at 100 Hz for rotation compensation) takes up to {need_bytes_s / 1e3:.1f} kB/s before "
              "anything else the autopilot sends: use a faster port (--baud 921600, PX4 TELEM2) or USB", file=sys.stderr)  # fmt: skip
    return serial.url


def cmd_fly(args: argparse.Namespace) -> int:
    from avdm_uav.commands import fly
    from avdm_uav.paths import CONFIG_DIR

    opts = fly.FlyOptions(
        connect=_serial_connect(args.connect, args.baud),
        camera=args.camera,
        config=args.config if args.config is not None else CONFIG_DIR / "companion.yaml",
        backend=args.backend,
        mode=args.mode,
        arm=args.arm,
        land=args.land,
        vehicle_system_id=args.vehicle_sysid,
        vehicle_address=args.vehicle_address,
        rate_hz=args.rate,
        duration_s=args.duration,
        out=args.out,
        signing_key=args.signing_key,
        connect_timeout_s=args.connect_timeout,
        cruise_m_s=args.cruise_m_s,
        course_deg=args.course_deg,
        derotation=False if args.no_derotation else None,
        optical_flow=args.optical_flow,
        optical_flow_rate_hz=args.optical_flow_rate,
    )
    result = fly.run(opts)
    return 0 if result.summary["link_state"] in ("done",) else 1


def cmd_replay(args: argparse.Namespace) -> int:
    from avdm_uav.commands import replay

    replay.run(args.source, args.out, args.config, args.detector, args.rate, args.pixel_pitch_deg, args.fov_deg, args.roi_rows)
    return 0


MAX_SEEDS = 100_000  # seeds in one campaign: more would be a typo (0-1000000000)


def _seeds(text: str) -> list[int]:
    out: list[int] = []
    try:
        for part in text.split(","):
            if "-" in part:
                a, b = part.split("-", 1)
                if int(b) - int(a) >= MAX_SEEDS:
                    raise argparse.ArgumentTypeError(f"at most {MAX_SEEDS} seeds, got {text!r}")
                out.extend(range(int(a), int(b) + 1))
            elif part.strip():
                out.append(int(part))
    except ValueError:
        raise argparse.ArgumentTypeError(f"seeds look like 0-19 or 0,3,7 (whole numbers >= 0), got {text!r}") from None
    if not out or len(out) > MAX_SEEDS:
        raise argparse.ArgumentTypeError(f"between 1 and {MAX_SEEDS} seeds, got {text!r}")
    return out


def _scheduler(text: str) -> str:
    """A --scheduler address: [tcp://|tls://]host:port."""
    scheme, sep, rest = text.partition("://")
    if not sep:
        scheme, rest = "tcp", text
    host, colon, port = rest.rpartition(":")
    if scheme not in ("tcp", "tls") or not colon or not host or not port.isdigit() or not 0 < int(port) < 65_536:
        raise argparse.ArgumentTypeError(f"a Dask scheduler address looks like tcp://host:8786, got {text!r}")
    return f"{scheme}://{rest}"


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="avdm-uav", description="Visually guided terrain following with the AVDM.")
    p.add_argument("--version", action=VersionAction)
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    g = sub.add_parser("gratings", help="the paper's grating sweep (Fig 4) for the detectors")
    g.add_argument("--out", type=Path, required=True, help="output directory")
    g.add_argument("--detectors", type=_detectors, default=None, help="comma-separated names (default: all)")
    g.add_argument("--config", type=Path, default=None, help="model config (default: configs/avdm.yaml)")
    g.add_argument("--peers", type=Path, default=None, help="peer detectors config (default: configs/peers.yaml)")
    g.add_argument(
        "--acceptance-deg", type=_number(0, 90, "deg"), default=None, help="ommatidial acceptance angle FWHM (default: the pitch)"
    )
    g.add_argument("--quick", action="store_true", help="a small sweep (for smoke tests)")
    g.add_argument("--no-heldout", action="store_true", help="the sweep only, not the held-out sets after it")
    g.add_argument("--rates", type=_rate_configs, default=None, metavar="HZ=YAML,...",
                   help="instead of the sweep: the frame-rate set, each rate with its fitted config (rates.json, rates.png)")  # fmt: skip
    g.set_defaults(func=cmd_gratings)

    t = sub.add_parser("textures", help="every detector over flat ground of every texture kind, the simulator's camera")
    t.add_argument("--out", type=Path, required=True, help="output directory")
    t.add_argument("--detectors", type=_detectors, default=None, help="comma-separated names (default: all)")
    t.add_argument("--config", type=Path, default=None, help="model config (default: configs/avdm.yaml)")
    t.add_argument("--peers", type=Path, default=None, help="peer detectors config (default: configs/peers.yaml)")
    t.add_argument("--jobs", type=_whole(1, 64), default=2, help="worker processes, one ground each (default: 2)")
    t.add_argument("--quick", action="store_true", help="a small sweep (for smoke tests)")
    t.set_defaults(func=cmd_textures)

    f = sub.add_parser("fit", help="fit the decoders (eq 10 and the calibrated table) for an eye")
    f.add_argument("--config", type=Path, default=None, help="config to start from (default: configs/avdm.yaml)")
    f.add_argument(
        "--out", type=Path, required=True, help="where to write the fitted config (required; a new file unless --force)"
    )
    fp = f.add_mutually_exclusive_group()
    fp.add_argument("--peers-out", type=Path, default=None, help="also fit the peers' power laws and write them here")
    fp.add_argument("--no-peers", action="store_true", help="do not fit or write the peers (the default without --peers-out)")
    f.add_argument(
        "--force", action="store_true", help="overwrite an existing --out / --peers-out, a shipped config under configs/ included"
    )
    f.add_argument("--pixel-pitch-deg", type=_number(0, 30, "deg"), default=None)
    f.add_argument("--frame-rate-hz", type=_number(0, 10_000, "Hz"), default=None)
    f.add_argument("--rows", type=_whole(8, 4096), default=None)
    f.add_argument("--cols", type=_whole(1, 4096), default=None)
    f.add_argument("--tau-s", type=_number(0, 10, "s"), default=None)
    f.add_argument(
        "--acceptance-deg", type=_number(0, 90, "deg"), default=None, help="acceptance angle FWHM (default: the pitch)"
    )
    f.add_argument(
        "--decoder",
        choices=("calibrated", "paper", "multiscale"),
        default="calibrated",
        help="the decoder the written config selects",
    )
    f.add_argument("--quick", action="store_true", help="a coarse fit (for smoke tests)")
    f.add_argument(
        "--only",
        choices=("saturation",),
        default=None,
        help="refit only this part of an already fitted --config (saturation: the multiscale tables' correction for natural textures)",
    )
    f.add_argument(
        "--no-saturation", action="store_true", help="fit the multiscale tables without their correction for natural textures"
    )
    f.set_defaults(func=cmd_fit)

    b = sub.add_parser("bench", help="time AVDM.step against OpenCV Farneback")
    b.add_argument("--seconds", type=_number(0, 3600, "s"), default=4.0, help="timing per size and detector")
    b.add_argument("--sizes", type=_size, nargs="*", default=None, help="frame sizes WxH (default: 60x66 320x240)")
    b.add_argument("--config", type=Path, default=None)
    b.add_argument("--json", type=Path, default=None, help="also write the figures as JSON here")
    b.set_defaults(func=cmd_bench)

    s = sub.add_parser("sitl", help="a terrain-following flight in the simulator (lockstep, deterministic)")
    s.add_argument("scenario", type=Path, help="scenario YAML (see configs/scenarios/)")
    s.add_argument("--out", type=Path, required=True, help="output directory")
    s.add_argument(
        "--duration", type=_number(0, 86_400, "s"), default=None, help="flight time in seconds (default: the scenario's)"
    )
    s.add_argument("--seed", type=int, default=None, help="varies terrain, texture phase, start position, sensor noise")
    s.add_argument("--detector", default=None, help="the scenario's (avdm-cal), avdm, a peer, or oracle (the true v/h)")
    s.add_argument("--realtime", action="store_true", help="run avdm-sim serve and avdm-uav fly as two processes over loopback")
    s.add_argument(
        "--backend", choices=("pymavlink", "mavsdk"), default="pymavlink", help="--realtime: the companion's MAVLink library"
    )
    s.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4", help="--realtime: the simulated autopilot")
    s.add_argument("--speed", type=_number(0, 100), default=1.0, help="--realtime: simulation speed as a multiple of real time")
    s.set_defaults(func=cmd_sitl)

    fl = sub.add_parser("fly", help="the offboard launcher: camera -> model -> controller -> autopilot over MAVLink")
    fl.add_argument(
        "--connect",
        required=True,
        help="pymavlink: udpin:127.0.0.1:14540, udpout:..., tcp:..., /dev/ttyUSB0; MAVSDK: udpin://127.0.0.1:14540; "
        "either: a serial device (/dev/ttyUSB0, /dev/ttyACM0, /dev/serial/by-id/..., serial:///dev/ttyUSB0:921600)",
    )
    fl.add_argument("--baud", type=_baud, default=None, metavar="N",
                    help="a serial device's bits/s (default 57600: ArduPilot's telemetry ports, PX4 TELEM1; "
                    "PX4 TELEM2 to a companion: 921600; USB: any)")  # fmt: skip
    fl.add_argument(
        "--camera",
        required=True,
        help="tcp://127.0.0.1:5600 (the simulator's frames), device:0, /dev/video0, a video file, or a folder of images",
    )
    fl.add_argument(
        "--config", type=Path, default=None, help="companion settings or a scenario (default: configs/companion.yaml)"
    )
    fl.add_argument("--mode", choices=("climb-rate", "thrust"), default=None, help="the control law (default: the config's)")
    fl.add_argument("--backend", choices=("pymavlink", "mavsdk"), default="pymavlink")
    fl.add_argument("--arm", action="store_true",
                    help="arm the vehicle if it is not armed; on the ground it takes off to companion.takeoff_height_m first")  # fmt: skip
    fl.add_argument("--land", action="store_true", help="hand back by landing (PX4 AUTO.LAND, ArduPilot LAND), not Hold / Loiter")
    fl.add_argument(
        "--vehicle-sysid",
        type=_whole(1, 255),
        default=None,
        help="fly only this MAVLink system id (default: the first autopilot heard; others are ignored and counted)",
    )
    fl.add_argument("--vehicle-address", default=None, metavar="HOST:PORT",
                    help="UDP: talk only to this address (default: the first autopilot heartbeat's)")  # fmt: skip
    fl.add_argument(
        "--rate", type=_number(0, 1000, "Hz"), default=None, help="setpoints per second (default 20, at most one per frame)"
    )
    fl.add_argument(
        "--duration", type=_number(0, 1e6, "s"), default=None, help="stop after this many seconds (default: until Ctrl-C)"
    )
    fl.add_argument("--out", type=Path, default=None,
                    help="the flight's directory: flight.mcap, flight.tlog, fly_summary.json, fly_trace.csv (default: runs/fly/<UTC time>)")  # fmt: skip
    fl.add_argument(
        "--signing-key", type=Path, default=None, help="MAVLink 2 signing key file (32 bytes or 64 hex digits; pymavlink only)"
    )
    fl.add_argument(
        "--connect-timeout", type=_number(0, 3600, "s"), default=15.0, help="seconds to wait for the autopilot's heartbeat"
    )
    fl.add_argument("--cruise-m-s", type=_number(0, 20, "m/s", lo_open=False), default=None, metavar="S",
                    help="ground speed to cruise at along the course (default: the config's companion.cruise_m_s)")  # fmt: skip
    fl.add_argument("--course-deg", type=_course, default=None, metavar="D|auto",
                    help="course over the ground, degrees from north, or auto: the heading when the companion takes over")  # fmt: skip
    fl.add_argument("--no-derotation", action="store_true", help="do not remove the vehicle's rotation from the estimate")
    fl.add_argument("--optical-flow", choices=("px4", "ardupilot", "off"), default=None,
                    help="also be the autopilot's optical-flow sensor: OPTICAL_FLOW_RAD (px4) or OPTICAL_FLOW (ardupilot) (default: the config's companion.optical_flow)")  # fmt: skip
    fl.add_argument("--optical-flow-rate", type=_number(0, 1000, "Hz"), default=None, metavar="HZ",
                    help="flow messages per second (default: the config's companion.optical_flow_rate_hz; null there: one per frame)")  # fmt: skip
    fl.set_defaults(func=cmd_fly)

    r = sub.add_parser("replay", help="the model and controller over a recorded flight (MCAP), a video or a folder of images")
    r.add_argument("source", type=Path, help="flight.mcap, a video file, or a folder of images (sorted by name)")
    r.add_argument("--out", type=Path, required=True, help="output directory (replay.json, replay.png)")
    r.add_argument("--config", type=Path, default=None, help="model config (default: the flight's own, or configs/avdm.yaml)")
    r.add_argument("--detector", default=None, help="registry name (default: the flight's, or avdm-cal)")
    r.add_argument(
        "--rate",
        type=_number(0, 10_000, "Hz"),
        default=None,
        help="frames per second (required for a folder; overrides a video's)",
    )
    r.add_argument(
        "--pixel-pitch-deg",
        type=_number(0, 30, "deg"),
        default=None,
        help="a video's degrees per pixel (resampled to the model's)",
    )
    r.add_argument(
        "--fov-deg", type=_number(0, 360, "deg"), default=None, help="or a video's field of view across its rows, degrees"
    )
    r.add_argument("--roi-rows", type=_whole(8, 65_535), default=None, help="feed only the central rows to the model")
    r.set_defaults(func=cmd_replay)

    c = sub.add_parser("compare", help="AVDM against the oracle over scenarios and seeds, in one table")
    c.add_argument("scenarios", type=Path, nargs="+", help="scenario YAML files")
    c.add_argument("--seeds", type=_seeds, default=list(range(20)), help="e.g. 0-19 (default) or 0,3,7")
    c.add_argument("--out", type=Path, required=True,
                   help="output directory: flights/ (one file per finished flight: a re-run resumes), compare.json, dist_*.png")  # fmt: skip
    c.add_argument("--detectors", type=_detectors, default=["avdm-cal", "oracle"],
                   help="default: avdm-cal,oracle; NAME:no-derotation flies NAME without rotation compensation")  # fmt: skip
    c.add_argument("--duration", type=_number(0, 86_400, "s"), default=None)
    c.add_argument("--jobs", type=_whole(1, 256), default=None,
                   help="worker processes of the local Dask cluster (default 2); 1 flies in this process")  # fmt: skip
    c.add_argument("--scheduler", type=_scheduler, default=None, metavar="ADDRESS",
                   help="fly on a running Dask cluster instead: its scheduler's tcp://host:port (docs/CAMPAIGNS.md)")  # fmt: skip
    c.add_argument("--retry-failed", action="store_true", help="fly the flights that failed in an earlier run again")
    c.add_argument("--no-figures", action="store_true", help="no distribution figures (dist_*.png)")
    c.set_defaults(func=cmd_compare)

    return p


COMPILING = frozenset({"sitl", "gratings", "textures", "fit", "fly", "bench", "replay"})  # start with the model's kernels


def _run(args: argparse.Namespace) -> int:
    """The command; those that start by compiling the kernels say so while numba compiles."""
    if args.command not in COMPILING:
        return int(args.func(args) or 0)
    from avdm_common.jitnotice import compile_notice
    from avdm_uav.progress import write_line

    with compile_notice(write_line):  # above the progress bar, if one is drawn
        return int(args.func(args) or 0)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return _run(args)
    except (AVDMError, ValueError, OSError) as exc:  # OSError: an output that cannot be written (file and reason in the message)
        print(f"avdm-uav {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"avdm-uav {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
