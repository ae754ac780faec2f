"""``avdm-uav fly``: the offboard launcher.

Waits for the autopilot's heartbeat (PX4 or ArduPilot, told apart by it), streams a neutral
setpoint, switches to OFFBOARD / GUIDED, optionally arms, calibrates omega_set in level
flight, then streams setpoints from the model and the controller at the configured rate.
Ctrl-C or SIGTERM hands control back (Hold / Loiter) and prints a summary.
"""

from __future__ import annotations

import csv
import json
import math
import signal
import statistics
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from avdm_common.mavwire import load_key
from avdm_uav.camera_sources import EndOfSource, open_source
from avdm_uav.companion import CentreCrop, Companion, OffboardPilot
from avdm_uav.control import ControlLaw, TerrainFollower, level_command
from avdm_uav.detectors import get_detector
from avdm_uav.jsonsafe import json_safe
from avdm_uav.link.flight import FlightLink, open_link
from avdm_uav.link.session import SessionConfig, State
from avdm_uav.recording import FlightRecording, attachments_for, camera_doc, flight_config
from avdm_uav.settings import Loaded, load_settings

COLUMNS = ("seq", "t_s", "arrival_s", "omega_est_deg_s", "valid", "contrast", "omega_used_deg_s", "omega_set_deg_s",
           "climb_sp_m_s", "thrust_sp", "phase", "sent", "latency_s", "agl_m")  # fmt: skip


@dataclass
class FlyOptions:
    connect: str
    camera: str
    config: Path
    backend: str = "pymavlink"
    mode: str | None = None  # climb-rate | thrust (default: the config's law)
    arm: bool = False
    rate_hz: float | None = None  # default: the config's setpoint rate, at most one per frame
    duration_s: float | None = None
    out: Path | None = None
    signing_key: Path | None = None
    connect_timeout_s: float = 15.0
    quiet: bool = False


@dataclass
class FlyResult:
    summary: dict[str, Any]
    rows: list[tuple] = field(default_factory=list)


class _Stop:
    def __init__(self) -> None:
        self.requested = False
        self.signal_name: str | None = None

    def __call__(self, signum: int, _frame: object) -> None:
        self.requested = True
        self.signal_name = signal.Signals(signum).name


def default_out_dir() -> Path:
    """Every flight is recorded: without --out, under runs/fly/<UTC time>/."""
    return Path("runs") / "fly" / time.strftime("%Y%m%d-%H%M%S", time.gmtime())


def open_fly_recording(out: Path, loaded: Loaded, controller: Any, opts: FlyOptions) -> FlightRecording:
    cam = loaded.settings.camera
    doc = flight_config(
        loaded.model, loaded.settings.companion, controller, camera_doc(cam.rows, cam.cols, cam.pixel_pitch_deg, cam.frame_rate_hz),
        {"mode": "fly", "backend": opts.backend, "connect": opts.connect, "camera_source": opts.camera},
    )  # fmt: skip
    model_path = loaded.settings.model if loaded.settings.model.is_absolute() else loaded.path.parent / loaded.settings.model
    return FlightRecording(out, doc, attachments_for(loaded.path, model_path), realtime=True)


def run(opts: FlyOptions, loaded: Loaded | None = None) -> FlyResult:
    import dataclasses

    loaded = loaded if loaded is not None else load_settings(opts.config)
    settings = loaded.settings
    controller = settings.controller
    if opts.mode is not None:
        controller = dataclasses.replace(controller, law=ControlLaw(opts.mode))
    law = controller.law
    rate = min(opts.rate_hz or loaded.setpoint_rate_hz, settings.camera.frame_rate_hz)
    key = load_key(opts.signing_key) if opts.signing_key is not None else None
    cam = settings.camera
    out = opts.out if opts.out is not None else default_out_dir()
    recording = open_fly_recording(out, loaded, controller, opts)  # any problem with the log: here, before flying
    try:
        source = open_source(opts.camera, cam.frame_rate_hz)
    except Exception:
        recording.close()
        raise
    roi = settings.companion.roi_shape(cam.rows, cam.cols)
    detector = get_detector(settings.companion.detector, loaded.model, shape=roi)
    follower = TerrainFollower(controller)
    companion = Companion(detector, follower, CentreCrop((cam.rows, cam.cols), roi))
    neutral = level_command(law, controller.hover_thrust)
    session = SessionConfig(setpoint_rate_hz=rate, arm=opts.arm, connect_timeout_s=opts.connect_timeout_s)
    telemetry_counts: dict[str, int] = {}

    def on_message(msg: Any, _t: float) -> None:
        name = msg.get_type()
        telemetry_counts[name] = telemetry_counts.get(name, 0) + 1
        recording.message(msg)

    try:
        link: FlightLink = open_link(opts.backend, opts.connect, law, neutral, session, key=key, on_message=on_message,
                                     tlog=recording.tlog)  # fmt: skip
    except Exception:
        recording.close()
        source.close()
        raise
    stop = _Stop()
    old = (
        {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
        if threading.current_thread() is threading.main_thread()
        else {}
    )
    rows: list[tuple] = []
    latencies: list[float] = []
    t0 = time.monotonic()
    frames = 0
    first_seq: int | None = None
    last_seq: int | None = None
    end_reason = "duration reached"
    pilot = OffboardPilot(companion, link, neutral, on_event=recording.event)
    try:
        link.begin(0.0)
        if not opts.quiet:
            print(f"fly: {opts.backend} link on {opts.connect}; camera {source.description}; {law} law; setpoints at {rate:g} Hz")
        while True:
            now = time.monotonic() - t0
            if stop.requested:
                end_reason = f"stopped by {stop.signal_name}"
                break
            if opts.duration_s is not None and now >= opts.duration_s:
                break
            if link.state is State.FAILED:
                end_reason = f"link failed: {link.reason}"
                break
            try:
                f = source.read(timeout_s=0.01)
            except EndOfSource:
                end_reason = "the camera stream ended"
                break
            if f is None:
                pilot.idle(time.monotonic() - t0)
                continue
            arrival = time.monotonic() - t0
            frames += 1
            if f.seq is not None:
                first_seq = f.seq if first_seq is None else first_seq
                last_seq = f.seq
            est, cmd, sent = pilot.on_frame(f.frame, f.t_s, arrival)
            latency = time.monotonic() - t0 - arrival if sent else math.nan
            seq = f.seq if f.seq is not None else f.index
            recording.frame(seq, f.t_s, f.frame, est, cmd, sent)
            if sent and link.active:
                latencies.append(latency)
            agl = link.vehicle.agl_m
            rows.append((seq, f.t_s, arrival, est.omega_deg_s, int(est.valid), est.contrast,
                         cmd.omega_deg_s, cmd.omega_set_deg_s, cmd.climb_rate_m_s, cmd.thrust_norm, str(cmd.phase) if link.active else "waiting",
                         int(sent), latency, agl))  # fmt: skip
        # Hand control back.
        t_leave = time.monotonic()
        link.leave(time.monotonic() - t0)
        while link.state not in (State.DONE, State.FAILED) and time.monotonic() - t_leave < 3.0:
            link.service(time.monotonic() - t0)
            time.sleep(0.01)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        source.close()
        link.close()
        rec = recording.close()
    wall = time.monotonic() - t0
    dropped = (last_seq - first_seq + 1 - frames) if first_seq is not None and last_seq is not None else 0
    lat = sorted(latencies)
    summary = {
        "backend": opts.backend,
        "connect": opts.connect,
        "camera": source.description,
        "law": str(law),
        "end": end_reason,
        "link_state": str(link.state),
        "link_reason": link.reason,
        "autopilot": str(link.vehicle.autopilot),
        "frames": frames,
        "frames_dropped": max(0, dropped),
        "setpoints": link.setpoints_sent,
        "setpoint_rate_hz": rate,
        "omega_set_deg_s": follower.omega_set_deg_s,
        "offboard_at_s": link.activated_at_s,  # wall seconds since the launcher started
        "calibrated_at_s": follower.calibrated_at_s,  # frame time (the simulation's clock in SITL)
        "invalid_reasons": dict(follower.invalid_reasons),
        "latency_median_ms": 1000 * statistics.median(lat) if lat else math.nan,
        "latency_p99_ms": 1000 * float(np.percentile(lat, 99)) if lat else math.nan,
        "telemetry_received": telemetry_counts,
        "events": [f"{t:.2f}s {e}" for t, e in link.events],
        "wall_s": round(wall, 3),
        "discovered_after_s": link.discovered_after_s,
        "recording": rec,
    }
    summary = json_safe(summary)  # NaN (not measured) is None, in the file and for callers
    (out / "fly_summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
    with (out / "fly_trace.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow(["" if isinstance(v, float) and not math.isfinite(v) else v for v in r])
    if not opts.quiet:
        print(one_paragraph(summary))
        print(f"recorded {rec['mcap']} and {rec['tlog']}" + (f"; {rec['error']}" if rec["error"] else ""))
    return FlyResult(summary, rows)


def one_paragraph(s: dict[str, Any]) -> str:
    def ms(v: float | None) -> str:
        return "n/a" if v is None else f"{v:.2f} ms"

    omega = "n/a" if s["omega_set_deg_s"] is None else f"{s['omega_set_deg_s']:.1f} deg/s"
    return (
        f"fly ({s['backend']}, {s['autopilot']}): {s['end']}; link {s['link_state']}"
        + (f" ({s['link_reason']})" if s["link_reason"] else "")
        + f". {s['frames']} frames ({s['frames_dropped']} dropped), {s['setpoints']} setpoints at {s['setpoint_rate_hz']:g} Hz; "
        f"omega_set {omega}; frame-to-setpoint latency median {ms(s['latency_median_ms'])}, "
        f"p99 {ms(s['latency_p99_ms'])}; {s['wall_s']:.1f} s."
    )
