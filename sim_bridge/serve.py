"""``avdm-sim serve``: the simulated vehicle as a MAVLink vehicle, in real time.

The JSBSim world of a scenario runs paced by the wall clock (or ``speed`` times faster);
its autopilot personality (``mavlink_vehicle.VehicleEndpoint``, PX4 or ArduPilot) speaks
MAVLink 2 on a pymavlink connection URL, and each rendered camera frame goes out on the
frame stream with its simulation timestamp. At the end it writes the truth trace (what
happened, frame by frame) for the SITL summary.
"""

from __future__ import annotations

import json
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from avdm_common.framestream import FramePublisher
from avdm_common.mavwire import MavConnection, TlogWriter, Wire, load_key
from sim_bridge.lockstep import SimWorld
from sim_bridge.mavlink_vehicle import EndpointConfig, Personality, VehicleEndpoint
from sim_bridge.scenario import Scenario

TRUTH_COLUMNS = (
    "seq",
    "t_s",
    "x_m",
    "altitude_m",
    "terrain_m",
    "agl_m",
    "vz_up_m_s",
    "vx_m_s",
    "omega_true_deg_s",
    "lift_n",
    "armed",
)


@dataclass
class ServeOptions:
    mavlink: str = "udpout:127.0.0.1:14540"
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


def serve(scenario: Scenario, opts: ServeOptions) -> dict[str, Any]:
    if not opts.speed > 0:
        raise ValueError(f"speed must be > 0, got {opts.speed}")
    c = scenario.config
    duration = opts.duration_s if opts.duration_s is not None else c.duration_s
    key = load_key(opts.signing_key) if opts.signing_key is not None else None
    holder: dict[str, VehicleEndpoint] = {}
    world = SimWorld(scenario, lift=lambda s, dt: holder["ep"].lift_n(s, dt), on_ground=not opts.start_armed)
    ep = VehicleEndpoint(EndpointConfig(personality=opts.autopilot, start_armed=opts.start_armed), world.autopilot, world.state)
    holder["ep"] = ep
    tlog = TlogWriter(opts.tlog) if opts.tlog is not None else None
    conn = MavConnection(opts.mavlink, Wire(1, 1, key=key), tlog=tlog)
    pub = FramePublisher(opts.frames)
    stop = {"flag": False}

    def on_signal(_n: int, _f: object) -> None:
        stop["flag"] = True

    old = _install(on_signal)
    n_frames = round(duration * c.camera.frame_rate_hz)
    frame_dt = 1.0 / c.camera.frame_rate_hz
    truth = np.full((n_frames, len(TRUTH_COLUMNS)), np.nan)
    crashed = False
    airborne = world.state.agl_m > 0.1  # a ground start is not a crash until it has flown
    frames = 0
    late = 0
    t0 = time.monotonic()
    world.render(0)  # warm up (compiled kernels, caches) so the first real-time frames are not late
    if not opts.quiet:  # after the warm-up: from this line on the vehicle is on the air
        print(f"avdm-sim: {c.name} ({opts.autopilot}) on {opts.mavlink}, frames on {pub.address}, "
              f"{opts.speed:g}x real time, {duration:g} s", flush=True)  # fmt: skip
    try:
        pre = 0.0  # the endpoint's clock runs through the wait; the simulation's starts after it
        if opts.wait_for_companion_s > 0:
            pre = _wait_for_companion(conn, ep, world, opts.wait_for_companion_s, stop)
            if pre < 0:
                raise TimeoutError(f"no companion heartbeat on {opts.mavlink} within {opts.wait_for_companion_s:g} s")
        t0 = time.monotonic()
        for k in range(n_frames):
            if stop["flag"]:
                break
            t_sim = (k + 1) * frame_dt
            wall_due = t0 + t_sim / opts.speed
            while True:  # serve MAVLink while waiting for the frame's time
                _io(conn, ep, pre + t_sim - frame_dt, world)
                slack = wall_due - time.monotonic()
                if slack <= 0:
                    break
                time.sleep(min(slack, 0.001))
            if time.monotonic() - wall_due > frame_dt:
                late += 1
            s = world.advance_frame()
            frame = world.render(k)
            pub.publish(k, t_sim, frame)
            frames += 1
            truth[k] = (k, t_sim, s.x_m, s.altitude_m, s.terrain_m, s.agl_m, s.vz_up_m_s, s.vx_m_s, world.true_omega_deg_s(),
                        world.lift_n, float(ep.armed))  # fmt: skip
            for m in ep.tick(pre + t_sim, s):
                conn.send(m)
            airborne = airborne or s.agl_m > 0.1
            if airborne and (s.agl_m <= c.crash_agl_m or s.ground_contact) and not _on_purpose(ep):
                crashed = True
                break
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
        pub.close()
        conn.close()
        if tlog is not None:
            tlog.close()
    wall = time.monotonic() - t0
    summary = {
        "scenario": c.name,
        "autopilot": str(opts.autopilot),
        "frames_sent": frames,
        "crashed": crashed,
        "sim_s": frames * frame_dt,
        "wall_s": round(wall, 3),
        "speed": opts.speed,
        "late_frames": late,
        "setpoints_applied": ep.setpoints_applied,
        "setpoints_ignored": ep.setpoints_ignored,
        "events": [f"{t:.2f}s {e}" for t, e in ep.events],
        "mavlink_bad_input": conn.wire.bad,
    }
    if opts.out is not None:
        opts.out.mkdir(parents=True, exist_ok=True)
        np.savez(opts.out / "truth.npz", columns=np.array(TRUTH_COLUMNS), data=truth[:frames])
        (opts.out / "serve_summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if not opts.quiet:
        print(f"avdm-sim: {frames} frames in {wall:.1f} s, {'CRASHED' if crashed else 'no crash'}, "
              f"{ep.setpoints_applied} setpoints applied, {late} frames late")  # fmt: skip
    return summary


def _install(handler: object) -> dict:
    """SIGINT/SIGTERM handlers, from the main thread only (a thread cannot install them)."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    return {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}


def _on_purpose(ep: VehicleEndpoint) -> bool:
    """Touching the ground while landing is not a crash."""
    return ep.mode_name == "LAND"


def _io(conn: MavConnection, ep: VehicleEndpoint, t_sim: float, world: SimWorld) -> bool:
    """Handle what arrived; True if a companion's (non-autopilot) heartbeat was among it."""
    heard = False
    for msg in conn.poll():
        if msg.get_type() == "HEARTBEAT" and (msg.get_srcSystem(), msg.get_srcComponent()) != (
            ep.config.system_id,
            ep.config.component_id,
        ):
            heard = True  # MAVSDK's companion uses system id 1 too, so tell it apart by (system, component)
        for reply in ep.handle(msg, t_sim, world.state):
            conn.send(reply)
    return heard


def _wait_for_companion(conn: MavConnection, ep: VehicleEndpoint, world: SimWorld, timeout_s: float, stop: dict) -> float:
    """Before the clock starts: heartbeats out (udpout speaks first), listen for the companion.

    Returns the seconds waited, or -1 if no companion came.
    """
    t0 = time.monotonic()
    while (now := time.monotonic() - t0) < timeout_s and not stop["flag"]:
        for m in ep.tick(now, world.state):
            conn.send(m)
        if _io(conn, ep, now, world):
            return now
        time.sleep(0.01)
    return -1.0


def load_truth(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as z:
        cols = [str(c) for c in z["columns"]]
        data = z["data"]
    return {c: data[:, i] for i, c in enumerate(cols)} if data.size else {c: np.array([]) for c in cols}
