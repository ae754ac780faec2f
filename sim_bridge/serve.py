"""``avdm-sim serve``: the simulated vehicle as a MAVLink vehicle, in real time.

The JSBSim world of a scenario runs paced by the wall clock (or ``speed`` times faster);
its autopilot personality (``mavlink_vehicle.VehicleEndpoint``, PX4 or ArduPilot) speaks
MAVLink 2 on a pymavlink connection URL, and each rendered camera frame goes out on the
frame stream with its simulation timestamp. At the end it writes the truth trace (what
happened, frame by frame) for the SITL summary.

The scenario's camera faults (``faults:``) are the vehicle's (``SimulatedVehicle``): a stalled
camera publishes nothing (the stream stays open, no end marker), a wrong-shape frame goes out
with its own size, a restarted camera's numbers start at 0 again. The one fault the stream
cannot carry is a NaN time (its writer refuses one): that frame is not sent, and counted in
``frames_unsent``.
"""

from __future__ import annotations

import json
import math
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np

from avdm_common.errors import AVDMError, ConfigError
from avdm_common.framestream import FramePublisher
from avdm_common.mavwire import MavConnection, TlogWriter, Wire, load_key
from sim_bridge.mavlink_vehicle import EndpointConfig, Personality
from sim_bridge.scenario import MAX_DURATION_S, Scenario
from sim_bridge.simvehicle import TRUTH_COLUMNS, SimFrame, SimulatedVehicle


@dataclass
class ServeOptions:
    mavlink: str = "udpout:127.0.0.1:14540"  # or a serial device: /dev/ttyUSB1, serial:///dev/ttyUSB1:921600
    baud: int | None = None  # a serial device's bits/s when the URL gives none (default 57600); an error with a network URL
    autopilot: Personality = Personality.PX4
    frames: str = "tcp://127.0.0.1:5600"
    speed: float = 1.0
    duration_s: float | None = None  # default: the scenario's
    signing_key: Path | None = None
    start_armed: bool = True
    out: Path | None = None  # truth.npz and serve_summary.json
    tlog: Path | None = None
    wait_for_companion_s: float = 0.0  # hold the clock until a companion's heartbeat arrives (0: start at once)
    quiet: bool = False


class _Stop:
    """Set by SIGINT / SIGTERM: the run ends after the frame in progress."""

    def __init__(self) -> None:
        self.requested = False

    def __call__(self, _signum: int, _frame: FrameType | None) -> None:
        self.requested = True


class NoCompanion(AVDMError):
    """No companion's heartbeat arrived within ``wait_for_companion_s``."""


MAX_WAIT_S = 3600.0


def serve(scenario: Scenario, opts: ServeOptions) -> dict[str, Any]:
    if not (opts.speed > 0 and math.isfinite(opts.speed)):
        raise ConfigError(f"speed: must be a finite number > 0, got {opts.speed}")
    if not 0 <= opts.wait_for_companion_s <= MAX_WAIT_S:  # NaN fails too
        raise ConfigError(f"wait_for_companion_s: must be in [0, {MAX_WAIT_S:g}] s, got {opts.wait_for_companion_s}")
    c = scenario.config
    duration = opts.duration_s if opts.duration_s is not None else c.duration_s
    if not 0 < duration <= MAX_DURATION_S:  # the truth table is allocated for the whole run
        raise ConfigError(f"duration_s: must be in (0, {MAX_DURATION_S:g}] s, got {duration}")
    key = load_key(opts.signing_key) if opts.signing_key is not None else None
    tlog = TlogWriter(opts.tlog) if opts.tlog is not None else None  # flood-capped (TlogWriter.cap)
    conn = MavConnection(opts.mavlink, Wire(1, 1, key=key), tlog=tlog, baud=opts.baud)
    endpoint = EndpointConfig(personality=opts.autopilot, start_armed=opts.start_armed)
    vehicle = SimulatedVehicle(scenario, conn, endpoint, frames=round(duration * c.camera.frame_rate_hz))
    pub = FramePublisher(opts.frames)
    stop = _Stop()
    old = _install(stop)
    frame_dt = 1.0 / c.camera.frame_rate_hz
    late = 0
    unsent = 0  # faulty frames the frame stream cannot carry (a NaN time)
    t0 = time.monotonic()
    s0 = vehicle.world.state
    vehicle.world.camera.render(s0.x_m, 0.0, s0.altitude_m, 0)  # warm up (compiled kernels, caches): no late first frames
    if not opts.quiet:  # after the warm-up: from this line on the vehicle is on the air
        where = conn.serial.url if conn.serial is not None else opts.mavlink  # a serial device: with its baud
        print(f"avdm-sim: {c.name} ({opts.autopilot}) on {where}, frames on {pub.address}, "
              f"{opts.speed:g}x real time, {duration:g} s", flush=True)  # fmt: skip
    try:
        if opts.wait_for_companion_s > 0:  # the personality's clock runs through the wait; the simulation's starts after it
            pre = _wait_for_companion(vehicle, opts.wait_for_companion_s, stop)
            if pre < 0 and not stop.requested:
                raise NoCompanion(f"no companion heartbeat on {opts.mavlink} within {opts.wait_for_companion_s:g} s "
                                  "(is the companion running, listening where this vehicle sends?)")  # fmt: skip
            vehicle.clock_offset_s = max(pre, 0.0)
        t0 = time.monotonic()
        while not vehicle.done and not stop.requested:
            wall_due = t0 + (vehicle.world.t_s + frame_dt) / opts.speed
            while True:  # serve MAVLink while waiting for the frame's time
                vehicle.receive()
                slack = wall_due - time.monotonic()
                if slack <= 0:
                    break
                time.sleep(min(slack, 0.001))
            if time.monotonic() - wall_due > frame_dt:
                late += 1
            vehicle.step()
            for f in vehicle.deliverable():  # handed over after the camera's latency, stamped with its exposure
                unsent += _publish(pub, f)
        for f in vehicle.deliverable(all_=not vehicle.crashed):  # the frames still in the camera at the end
            unsent += _publish(pub, f)
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
        pub.close()
        conn.close()
        if tlog is not None:
            tlog.close()
    wall = time.monotonic() - t0
    ep = vehicle.endpoint
    frames = vehicle.world.frames
    summary = {
        "scenario": c.name,
        "autopilot": str(opts.autopilot),
        "frames_sent": frames,
        "crashed": vehicle.crashed,
        "armed_at_end": ep.armed,
        "landed_at_end": ep.landed,  # the land detector (EXTENDED_SYS_STATE ON_GROUND)
        "mode_at_end": ep.mode_name,
        "sim_s": frames * frame_dt,
        "wall_s": round(wall, 3),
        "speed": opts.speed,
        "late_frames": late,
        "setpoints_applied": ep.setpoints_applied,
        "setpoints_ignored": ep.setpoints_ignored,
        "events": [f"{t:.2f}s {e}" for t, e in ep.events],
        "events_dropped": ep.events_dropped,
        "mavlink_bad_input": conn.wire.bad,
        "mavlink_foreign_datagrams": conn.counters.get("foreign_datagrams", 0),  # UDP from others than the peer: dropped unparsed
        "serial_dropped": conn.counters.get("serial_dropped", 0),  # packets a saturated serial line could not take
        "tlog_capped": tlog.cap.dropped_total if tlog is not None else 0,  # packets over the tlog's flood cap
        "camera_faults": [f"{f.kind} at {f.at_s:g} s" for f in c.faults],
        "frames_withheld": vehicle.faults.withheld,  # frames a stalled camera (or a drop) never handed over
        "frames_unsent": unsent,  # faulty frames the stream cannot carry (a NaN time): not sent
    }
    if opts.out is not None:
        opts.out.mkdir(parents=True, exist_ok=True)
        np.savez(opts.out / "truth.npz", columns=np.array(TRUTH_COLUMNS), data=vehicle.truth_table())
        (opts.out / "serve_summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if not opts.quiet:
        print(f"avdm-sim: {frames} frames in {wall:.1f} s, {'CRASHED' if vehicle.crashed else 'no crash'}, "
              f"{ep.setpoints_applied} setpoints applied, {late} frames late")  # fmt: skip
    return summary


def _publish(pub: FramePublisher, f: SimFrame) -> int:
    """One frame on the stream, with the number and time its camera gave it; 1 if the stream
    cannot carry it (the protocol's writer refuses a NaN time), 0 if sent. A wrong-shape
    frame goes out with its own rows and columns."""
    if not math.isfinite(f.stamp_s):
        return 1
    pub.publish(f.number, f.stamp_s, f.frame)
    return 0


def _install(handler: _Stop) -> dict[int, Any]:
    """SIGINT/SIGTERM handlers, from the main thread only (a thread cannot install them)."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    return {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}


def _wait_for_companion(vehicle: SimulatedVehicle, timeout_s: float, stop: _Stop) -> float:
    """Before the clock starts: heartbeats out (udpout speaks first), listen for the companion.

    Returns the seconds waited, or -1 if no companion came.
    """
    t0 = time.monotonic()
    while (now := time.monotonic() - t0) < timeout_s and not stop.requested:
        vehicle.tick(now)
        if vehicle.receive(now):
            return now
        time.sleep(0.01)
    return -1.0


def load_truth(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as z:
        cols = [str(c) for c in z["columns"]]
        data = z["data"]
    return {c: data[:, i] for i, c in enumerate(cols)} if data.size else {c: np.array([]) for c in cols}
