"""``avdm-uav fly``: the offboard launcher.

Waits for the autopilot's heartbeat (PX4 or ArduPilot, told apart by it), streams a neutral
setpoint, switches to OFFBOARD / GUIDED, optionally arms, calibrates omega_set in level
flight, then streams setpoints from the model and the controller at the configured rate.
Ctrl-C or SIGTERM hands control back (Hold / Loiter) and prints a summary.
"""

from __future__ import annotations

import dataclasses
import json
import math
import signal
import statistics
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np

from avdm_common.camera import CameraGeometry
from avdm_common.configio import to_mapping
from avdm_common.errors import ConfigError
from avdm_common.mavwire import load_key
from avdm_uav.camera_sources import open_source
from avdm_uav.companion import Companion, OffboardPilot
from avdm_uav.control import ControlLaw
from avdm_uav.cpu import reaped_children_cpu_s
from avdm_uav.flightloop import FlightLoop, Inbox, LoopOutcome, StopFlag, WallClock, loop_faults
from avdm_uav.guidance import Guidance
from avdm_uav.jsonsafe import json_safe
from avdm_uav.link.flight import FlightLink, open_link
from avdm_uav.link.session import SessionConfig
from avdm_uav.recording import FlightRecording, attachments_for, camera_doc, flight_config
from avdm_uav.settings import Loaded, load_settings
from avdm_uav.telemetry import VehicleTelemetry
from avdm_uav.tracefile import write_csv

TRACE_NAME = "fly_trace.csv"  # the companion's trace, one row per frame (flightloop.COMPANION_COLUMNS)


@dataclass
class FlyOptions:
    connect: str
    camera: str
    config: Path
    backend: str = "pymavlink"
    mode: str | None = None  # climb-rate | thrust (default: the config's law)
    arm: bool = False
    land: bool = False  # hand back by landing (PX4 AUTO.LAND, ArduPilot LAND), not Hold / Loiter
    vehicle_system_id: int | None = None  # fly this MAVLink system only (None: the first autopilot heard)
    vehicle_address: str | None = None  # "host:port": the only UDP peer talked to (None: the first autopilot's)
    rate_hz: float | None = None  # default: the config's setpoint rate, at most one per frame
    duration_s: float | None = None
    out: Path | None = None
    signing_key: Path | None = None
    connect_timeout_s: float = 15.0
    quiet: bool = False
    cruise_m_s: float | None = None  # default: the config's companion.cruise_m_s
    course_deg: float | str | None = None  # degrees, "auto" (the heading at take-over), or None: the config's
    derotation: bool | None = None  # default: the config's companion.derotation
    optical_flow: str | None = None  # px4 | ardupilot | off (default: the config's companion.optical_flow)
    optical_flow_rate_hz: float | None = None  # default: the config's companion.optical_flow_rate_hz


@dataclass
class FlyResult:
    summary: dict[str, Any]
    trace: dict[str, np.ndarray] = field(default_factory=dict)  # the companion's trace (COMPANION_COLUMNS)


def default_out_dir() -> Path:
    """Every flight is recorded: without --out, under runs/fly/<UTC time>/."""
    return Path("runs") / "fly" / time.strftime("%Y%m%d-%H%M%S", time.gmtime())


def open_fly_recording(out: Path, loaded: Loaded, controller: Any, opts: FlyOptions) -> FlightRecording:
    cam = loaded.settings.camera
    doc = flight_config(
        loaded.model, loaded.settings.companion, controller, camera_doc(cam),
        {"mode": "fly", "backend": opts.backend, "connect": opts.connect, "camera_source": opts.camera,
         "confidence": to_mapping(loaded.settings.confidence), "supervisor": to_mapping(loaded.settings.supervisor)},
    )  # fmt: skip
    return FlightRecording(out, doc, attachments_for(loaded.path, loaded.model_path), realtime=True)


def run(opts: FlyOptions, loaded: Loaded | None = None) -> FlyResult:
    loaded = loaded if loaded is not None else load_settings(opts.config)
    settings = loaded.settings
    controller = settings.controller
    if opts.mode is not None:
        controller = dataclasses.replace(controller, law=ControlLaw(opts.mode))
    companion_cfg = settings.companion
    changes: dict[str, Any] = {}
    if opts.cruise_m_s is not None:
        changes["cruise_m_s"] = opts.cruise_m_s
    if opts.course_deg is not None:
        changes["course_deg"] = None if opts.course_deg == "auto" else float(opts.course_deg)
    if opts.derotation is not None:
        changes["derotation"] = opts.derotation
    if opts.optical_flow is not None:
        changes["optical_flow"] = opts.optical_flow
    if opts.optical_flow_rate_hz is not None:
        changes["optical_flow_rate_hz"] = opts.optical_flow_rate_hz
    if changes:
        try:
            companion_cfg = dataclasses.replace(companion_cfg, **changes)
        except ConfigError as exc:
            raise ConfigError(f"fly: {exc}") from None
        try:
            settings = dataclasses.replace(settings, companion=companion_cfg)
        except ConfigError as exc:  # optical flow with a tilted camera
            raise ConfigError(f"fly: {exc}") from None
        loaded = dataclasses.replace(loaded, settings=settings)
    law = controller.law
    rate = min(opts.rate_hz or loaded.setpoint_rate_hz, settings.camera.frame_rate_hz)
    key = load_key(opts.signing_key) if opts.signing_key is not None else None
    cam = settings.camera
    out = opts.out if opts.out is not None else default_out_dir()
    recording = open_fly_recording(out, loaded, controller, opts)  # any problem with the log: here, before flying
    try:
        source = open_source(opts.camera, cam.frame_rate_hz, shape=cam.shape)  # a first frame of another size: malformed
    except Exception:
        recording.close()
        raise
    telemetry = VehicleTelemetry()
    companion = Companion.build(loaded.model, companion_cfg, controller, cam, telemetry, settings.confidence)
    warm_up(
        Companion.build(loaded.model, companion_cfg, controller, cam, confidence=settings.confidence), cam
    )  # compiled before any frame is due
    guidance = Guidance(companion_cfg.cruise, law, controller.hover_thrust)
    session = SessionConfig(setpoint_rate_hz=rate, arm=opts.arm, connect_timeout_s=opts.connect_timeout_s,
                            vehicle_system_id=opts.vehicle_system_id, vehicle_address=opts.vehicle_address)  # fmt: skip
    inbox = Inbox(telemetry, recording)
    try:
        link: FlightLink = open_link(opts.backend, opts.connect, law, guidance.neutral(), session, key=key,
                                     on_message=inbox.on_message, tlog=recording.tlog)  # fmt: skip
    except Exception:
        recording.close()
        source.close()
        raise
    stop = StopFlag()
    on_signal = _SignalStop(stop)
    old = (
        {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        if threading.current_thread() is threading.main_thread()
        else {}
    )
    clock = WallClock()
    pilot = OffboardPilot(companion, link, guidance, telemetry, on_event=recording.event, camera=cam,
                          supervisor=settings.supervisor, land=opts.land, takeoff=companion_cfg)  # fmt: skip
    loop = FlightLoop(pilot, source, clock, recording, duration_s=opts.duration_s, stop=stop)
    try:
        if not opts.quiet:
            print(f"fly: {opts.backend} link on {opts.connect}; camera {source.description}; {law} law; setpoints at {rate:g} Hz")
        outcome = loop.run()
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        source.close()
        link.close()
        rec = recording.close()
    follower = companion.follower
    lat = sorted(outcome.latencies_s)
    summary = {
        "backend": opts.backend,
        "connect": opts.connect,
        "camera": source.description,
        "law": str(law),
        "end": outcome.end,
        "vision_lost": pilot.hand_back_reason is not None and pilot.hand_back_reason.startswith("vision lost"),
        "handed_back": pilot.hand_back_reason,
        "ceiling_above_start_m": pilot.supervisor.ceiling_m - pilot.supervisor.start_altitude_m,
        # the autopilot's (climb, descent) limits the controller flew within; None: not read (ArduPilot, no answer)
        "vertical_limits_m_s": None if pilot.vertical_limits_m_s is None else list(pilot.vertical_limits_m_s),
        # calibrated on rising ground: the frames' times of the level flight omega_set came from (None: a window)
        "calibration_reference_s": None if pilot.calibration_reference_s is None else list(pilot.calibration_reference_s),
        "faults": loop_faults(outcome, pilot),
        "link_state": str(link.state),
        "link_reason": link.reason,
        "autopilot": str(link.vehicle.autopilot),
        "frames": outcome.frames,
        "frames_dropped": outcome.frames_dropped,
        "setpoints": link.setpoints_sent,
        "setpoint_rate_hz": rate,
        "omega_set_deg_s": follower.omega_set_deg_s,
        "offboard_at_s": link.activated_at_s,  # wall seconds since the launcher started
        "calibrated_at_s": follower.calibrated_at_s,  # frame time (the simulation's clock in SITL)
        "invalid_reasons": dict(follower.invalid_reasons),
        "latency_median_ms": 1000 * statistics.median(lat) if lat else math.nan,
        "latency_p99_ms": 1000 * float(np.percentile(lat, 99)) if lat else math.nan,
        "telemetry_received": inbox.counts,
        "derotation_missing_rates": companion.derotator.missing if companion.derotator is not None else None,
        "optical_flow": flow_summary(companion),
        "events": [f"{t:.2f}s {e}" for t, e in link.events],
        "wall_s": round(clock.now_s(), 3),
        "discovered_after_s": link.discovered_after_s,
        "recording": rec,
        "cpu": cpu_use(outcome, reaped_children_cpu_s()),
    }
    summary = json_safe(summary)  # NaN (not measured) is None, in the file and for callers
    trace = loop.trace.columns()
    if not opts.quiet:  # first: a full disk must not cost the user the summary
        print(one_paragraph(summary))
        print(f"recorded {rec['mcap']} and {rec['tlog']}" + (f"; {rec['error']}" if rec["error"] else ""))
    for name, write in (("fly_summary.json", lambda p: p.write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")),
                        (TRACE_NAME, lambda p: write_csv(p, trace))):  # fmt: skip
        try:
            write(out / name)
        except OSError as exc:  # the flight is over and handed back; say what could not be kept
            print(f"fly: could not write {out / name}: {exc.strerror or exc}", file=sys.stderr)
    return FlyResult(summary, trace)


def flow_summary(companion: Companion) -> dict[str, Any] | None:
    """What the companion sent as the autopilot's optical-flow sensor (None: it was not one)."""
    f = companion.flow
    if f is None:
        return None
    return {"output": str(f.output), "messages": f.sent, "with_quality": f.sent_valid}


def warm_up(companion: Companion, camera: CameraGeometry) -> None:
    """Run a throwaway companion over a few frames, so the model's kernels are compiled (or
    loaded from numba's cache) before the flight: a first run in a fresh install compiles for
    many seconds, and frames must not queue up behind it."""
    rng = np.random.default_rng(0)
    for k in range(3):
        companion.on_frame((rng.random(camera.shape) * 255).astype(np.uint8), (k + 1) / camera.frame_rate_hz)


def cpu_use(outcome: LoopOutcome, recorder_total_cpu_s: float) -> dict[str, float]:
    """What the flight cost the computer from its first frame to its last: the companion (this
    process, every thread) and its recorder process, as a share of one core and per frame."""
    wall_s = outcome.last_frame_s - outcome.first_frame_s
    recorder_s = recorder_total_cpu_s - outcome.recorder_cpu_at_first_frame_s  # its start-up (imports) is not the flight's
    n = max(outcome.frames, 1)
    return {
        "frames": outcome.frames,
        "wall_s": wall_s,
        "companion_cpu_s": outcome.cpu_s,
        "recorder_cpu_s": recorder_s,
        "companion_core_pct": 100.0 * outcome.cpu_s / wall_s if wall_s > 0 else math.nan,
        "recorder_core_pct": 100.0 * recorder_s / wall_s if wall_s > 0 else math.nan,
        "companion_us_per_frame": 1e6 * outcome.cpu_s / n,
        "recorder_us_per_frame": 1e6 * recorder_s / n,
    }


class _SignalStop:
    """SIGINT / SIGTERM: the flight loop stops after the frame in progress and hands back."""

    def __init__(self, stop: StopFlag) -> None:
        self.stop = stop

    def __call__(self, signum: int, _frame: FrameType | None) -> None:
        self.stop.request(f"stopped by {signal.Signals(signum).name}")


def one_paragraph(s: dict[str, Any]) -> str:
    def ms(v: float | None) -> str:
        return "n/a" if v is None else f"{v:.2f} ms"

    omega = "n/a" if s["omega_set_deg_s"] is None else f"{s['omega_set_deg_s']:.1f} deg/s"
    f = s.get("faults") or {}
    faults = [f"{f[k]} {label}" for k, label in (("stale_periods", "stale periods"), ("frame_gaps", "frame gaps"),
              ("malformed_frames", "malformed frames"), ("brakes", "brakes"), ("ceiling_cuts", "climbs cut at the ceiling"),
              ("non_finite_setpoints", "non-finite setpoints")) if f.get(k)]  # fmt: skip
    rejected = sum((f.get("rejected_timestamps") or {}).values())
    if rejected:
        faults.append(f"{rejected} frame times not believed")
    garbage = sum(v for k, v in (f.get("mavlink") or {}).items() if k not in ("link_losses",))
    if garbage:
        faults.append(f"{garbage} MAVLink packets ignored")
    head = "VISION LOST: " if s.get("vision_lost") else ""
    return (
        f"fly ({s['backend']}, {s['autopilot']}): {head}{s['end']}; link {s['link_state']}"
        + (f" ({s['link_reason']})" if s["link_reason"] else "")
        + f". {s['frames']} frames ({s['frames_dropped']} dropped), {s['setpoints']} setpoints at {s['setpoint_rate_hz']:g} Hz; "
        f"omega_set {omega}; frame-to-setpoint latency median {ms(s['latency_median_ms'])}, "
        f"p99 {ms(s['latency_p99_ms'])}; {s['wall_s']:.1f} s." + (f" Faults: {', '.join(faults)}." if faults else "")
    )
