"""A SITL flight: the simulated vehicle (``sim_bridge``) and the companion (``avdm_uav``) together.

The one place, with the command modules that call it (``sitl``, ``compare``), where the
companion meets the simulator. The vehicle's side is read from the scenario file by
``sim_bridge.scenario`` and the companion's side from the same file by
``avdm_uav.settings``; neither side reads the other's sections.

- ``fly_lockstep``: both sides in this process, deterministic. The companion runs its one
  ``FlightLoop`` with the simulated vehicle as its camera and clock
  (``sim_bridge.simvehicle.LockstepCamera``) and in-memory MAVLink as its link; the same
  seed gives the same flight, bit for bit.
- ``fly_realtime``: the same flight as two processes, ``avdm-sim serve`` and ``avdm-uav fly``,
  over loopback UDP and the frame stream. The children die with the parent: SIGTERM, SIGINT
  or SIGHUP to it terminates them (then SIGKILL after ``CHILD_GRACE_S``), and on Linux each
  child asks the kernel for a SIGTERM when its parent dies (``PR_SET_PDEATHSIG``), so even a
  SIGKILLed parent leaves no vehicle and no companion behind (the companion's recorder ends
  when the companion's pipe closes).

Either way the vehicle records its truth (``TRUTH_COLUMNS``) and the companion its trace
(``COMPANION_COLUMNS``); ``merge_traces`` joins them by frame ``seq`` into the one trace a
summary (``sim_bridge.summary.summarise``), ``trace.csv`` and the figure are made from.
"""

from __future__ import annotations

import collections
import ctypes
import ctypes.util
import dataclasses
import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np

from avdm_common.errors import ConfigError
from avdm_common.frames import EndOfSource
from avdm_common.mavwire import MavMessage, MemoryEndpoint, Wire
from avdm_uav.commands.fly import flow_summary
from avdm_uav.companion import Companion, OffboardPilot
from avdm_uav.control import ControlLaw, Phase, TerrainFollower
from avdm_uav.flightloop import (
    ABORTED,
    COMPANION_COLUMNS,
    NOT_PROCESSED,
    REASON_CODES,
    REASONS,
    FlightLoop,
    Inbox,
    loop_faults,
)
from avdm_uav.guidance import Guidance
from avdm_uav.link.flight import MavlinkFlightLink
from avdm_uav.link.session import OffboardSession, SessionConfig, State
from avdm_uav.model import Estimate
from avdm_uav.progress import Progress
from avdm_uav.recording import MCAP_NAME, TLOG_NAME, FlightRecording
from avdm_uav.settings import Loaded, load_settings, replace_controller
from avdm_uav.telemetry import VehicleTelemetry
from avdm_uav.tracefile import read_csv
from sim_bridge.mavlink_vehicle import EndpointConfig, Personality
from sim_bridge.scenario import FaultKind, Scenario, load_scenario
from sim_bridge.serve import load_truth
from sim_bridge.simvehicle import FAULT_BITS, TRUTH_COLUMNS, LockstepCamera, SimulatedVehicle
from sim_bridge.summary import FlightResult

ORACLE = "oracle"
CHILD_GRACE_S = 10.0  # a child told to stop (SIGTERM) gets this long to hand back and write its summary
PR_SET_PDEATHSIG = 1  # linux/prctl.h
TRACE_COLUMNS = TRUTH_COLUMNS + tuple(c for c in COMPANION_COLUMNS if c not in ("seq", "t_s"))  # the one trace schema


@dataclass(frozen=True)
class SitlFlight:
    """Both sides of a scenario: the world and the companion's settings, and the detector flown."""

    scenario: Scenario
    settings: Loaded
    detector: str  # a registry name, or "oracle" (the true v/h)


def load_flight(path: str | Path, seed: int | None = None, duration_s: float | None = None, detector: str | None = None,
                law: ControlLaw | str | None = None, derotation: bool | None = None) -> SitlFlight:  # fmt: skip
    """Load a scenario's both sides; ``detector``, ``law`` and ``derotation`` override the file's."""
    scenario = load_scenario(path, seed=seed, duration_s=duration_s)
    settings = load_settings(path, detector=None if detector == ORACLE else detector)
    c = settings.settings.companion
    heading_deg = ((c.course_deg or 0.0) + c.crab_deg) % 360.0  # the vehicle starts heading north
    if min(heading_deg, 360.0 - heading_deg) > 1e-6:
        raise ConfigError(f"{path}: companion course_deg + crab_deg = {heading_deg:g} deg, but the simulator's camera renders "
                          "a heading of 0 only (north, the terrain's x axis): fly a course off it crabwise "
                          "(crab_deg = -course_deg)")  # fmt: skip
    if law is not None:
        settings = replace_controller(settings, law=ControlLaw(law))
    if derotation is not None:
        s = settings.settings
        settings = dataclasses.replace(
            settings, settings=dataclasses.replace(s, companion=dataclasses.replace(s.companion, derotation=derotation))
        )
    return SitlFlight(scenario, settings, detector or settings.settings.companion.detector)


class OracleDetector:
    """An 'estimate' that is the truth, for the baseline that regulates the true v/h."""

    name = ORACLE

    def __init__(self, vehicle: SimulatedVehicle) -> None:
        self.vehicle = vehicle
        cam = vehicle.scenario.config.camera
        self.shape = (cam.rows, cam.cols)
        self._i = -1

    def reset(self) -> None:
        self._i = -1

    def step(self, frame: np.ndarray, t_s: float | None = None) -> Estimate:
        self._i += 1
        w = self.vehicle.world.true_omega_deg_s()
        if not math.isfinite(w):
            return Estimate(math.nan, False, None, math.nan, math.nan, math.nan, t_s, self._i, confidence=0.0)
        return Estimate(w, True, None, math.nan, math.nan, math.nan, t_s, self._i)


def make_companion(flight: SitlFlight, vehicle: SimulatedVehicle, telemetry: VehicleTelemetry) -> Companion:
    s = flight.settings.settings
    if flight.detector == ORACLE:  # the truth needs no rotation compensation
        return Companion(OracleDetector(vehicle), TerrainFollower(s.controller))
    return Companion.build(flight.settings.model, s.companion, s.controller, s.camera, telemetry, s.confidence)


class _SimulationTime:
    """Log times of a lockstep flight: the simulation's clock from a wall-clock start."""

    def __init__(self, camera: LockstepCamera) -> None:
        self.camera = camera
        self.base_s = time.time()

    def __call__(self) -> float:
        return self.base_s + self.camera.now_s()


class _Progress:
    """The lockstep camera, reporting progress every 200 frames."""

    def __init__(self, camera: LockstepCamera, progress: Callable[[int, int], None]) -> None:
        self.camera = camera
        self.progress = progress
        self.frame_rate_hz, self.shape, self.description = camera.frame_rate_hz, camera.shape, camera.description

    def read(self, timeout_s: float = 0.0) -> Any:
        f = self.camera.read(timeout_s)
        if f is not None and f.index % 200 == 0:  # None: a stalled camera delivered nothing this step
            self.progress(f.index, self.camera.vehicle.frames)
        return f

    def close(self) -> None:
        self.camera.close()


class _Tap(collections.deque[bytes]):
    """The companion-to-vehicle queue, every packet also parsed (its own parser) for a listener:
    what the vehicle's side of the link receives, e.g. the companion's optical flow."""

    def __init__(self, listener: Callable[[MavMessage], None]) -> None:
        super().__init__()
        self.listener = listener
        self.wire = Wire(1, 1)

    def append(self, data: bytes) -> None:
        super().append(data)
        for msg in self.wire.parse(data, datagram=True):
            self.listener(msg)


def fly_lockstep(flight: SitlFlight, progress: Callable[[int, int], None] | None = None,
                 recording: Callable[[Callable[[], float]], FlightRecording] | None = None,
                 personality: Personality = Personality.PX4,
                 on_vehicle_message: Callable[[MavMessage], None] | None = None) -> FlightResult:  # fmt: skip
    """Fly a scenario in lockstep and return the joined trace.

    The companion flies exactly as ``avdm-uav fly`` does (the same ``FlightLoop``): its
    setpoints are MAVLink messages, encoded, carried in memory and decoded by the simulated
    autopilot's personality, which must first be put in OFFBOARD; only the camera, the clock
    and the transport differ. ``recording`` opens the flight log given its clock;
    ``on_vehicle_message`` is given every message the vehicle receives from the companion.
    """
    t_wall = time.perf_counter()
    loaded = flight.settings
    settings = loaded.settings
    to_vehicle: collections.deque[bytes] = collections.deque() if on_vehicle_message is None else _Tap(on_vehicle_message)
    to_companion: collections.deque[bytes] = collections.deque()
    vehicle = SimulatedVehicle(flight.scenario, MemoryEndpoint(Wire(1, 1), to_companion, to_vehicle),
                               EndpointConfig(personality=personality))  # fmt: skip
    camera = LockstepCamera(vehicle)
    rec = recording(_SimulationTime(camera)) if recording is not None else None
    # a vehicle on the ground is armed by the companion (fly --arm), which then takes off
    session_cfg = SessionConfig(setpoint_rate_hz=loaded.setpoint_rate_hz, arm=flight.scenario.config.start_landed)
    port = MemoryEndpoint(Wire(session_cfg.system_id, session_cfg.component_id), to_vehicle, to_companion,
                          tlog=rec.tlog if rec is not None else None)  # fmt: skip
    law = settings.controller.law
    telemetry = VehicleTelemetry()
    guidance = Guidance(settings.companion.cruise, law, settings.controller.hover_thrust)
    link = MavlinkFlightLink(OffboardSession(session_cfg, law, guidance.neutral()), port, Inbox(telemetry, rec).on_message)
    companion = make_companion(flight, vehicle, telemetry)
    pilot = OffboardPilot(companion, link, guidance, telemetry, rec.event if rec is not None else None,
                          camera=settings.camera if flight.detector != ORACLE else None,
                          supervisor=settings.supervisor, takeoff=settings.companion)  # fmt: skip
    source = _Progress(camera, progress) if progress is not None else camera
    loop = FlightLoop(pilot, source, camera, rec, hand_back_s=0.0, trace_capacity=vehicle.frames)
    try:
        outcome = loop.run()
        handed_back_at_s = camera.now_s() if pilot.hand_back_reason is not None else math.nan
        _coast(camera, link)
    finally:
        if progress is not None:
            progress(vehicle.frames, vehicle.frames)
        record = rec.close() if rec is not None else None
    trace, reasons = merge_traces(vehicle.truth(), loop.trace.columns())
    f = companion.follower
    sup = pilot.supervisor
    return FlightResult(
        scenario=flight.scenario,
        detector=companion.detector.name,
        trace=trace,
        reasons=reasons,
        crashed=vehicle.crashed,
        setpoints=link.setpoints_sent,
        setpoint_rate_hz=settings.setpoint_rate_hz,
        min_confidence=settings.controller.min_confidence,
        omega_set_deg_s=f.omega_set_deg_s,
        calibrated_at_s=f.calibrated_at_s,
        calibration_reference_s=pilot.calibration_reference_s,
        wall_s=time.perf_counter() - t_wall,
        aborted=_aborted(f.phase is Phase.ABORTED, link.state is State.FAILED, link.reason, link.activated_at_s),
        handed_back=pilot.hand_back_reason,
        handed_back_at_s=handed_back_at_s,
        extra={
            "offboard_at_s": link.activated_at_s,
            "companion_end": outcome.end,
            "ceiling_above_start_m": sup.ceiling_m - sup.start_altitude_m,
            "vertical_limits_m_s": None if pilot.vertical_limits_m_s is None else list(pilot.vertical_limits_m_s),
            "faults": loop_faults(outcome, pilot),
            "setpoints_applied": float(vehicle.endpoint.setpoints_applied),
            "optical_flow": flow_summary(companion),
            **({"recording": record} if record is not None else {}),
        },
    )


def _coast(camera: LockstepCamera, link: MavlinkFlightLink) -> None:
    """After the companion has let go (the vision lost, calibration failed, the link failed), the
    vehicle flies on with what its autopilot was last told, to the scenario's end: a lockstep
    flight is judged on the whole flight, as a real one is. The link still carries our
    heartbeat and the hand-back request; the companion processes no frame."""
    while True:
        try:
            camera.read()
        except EndOfSource:
            return
        link.service(camera.now_s())


def _aborted(calibration_failed: bool, link_failed: bool, link_reason: str | None, offboard_at_s: float | None) -> str | None:
    """Why the companion never flew the vehicle, if it did not (leaving at the end is fine)."""
    if calibration_failed:
        return ABORTED
    if link_failed:
        return f"MAVLink: {link_reason}"
    if offboard_at_s is None or math.isnan(offboard_at_s):
        return "the vehicle never entered OFFBOARD"
    return None


def merge_traces(
    truth: dict[str, np.ndarray], companion: dict[str, np.ndarray]
) -> tuple[dict[str, np.ndarray], list[str | None]]:
    """The vehicle's truth joined with the companion's trace by frame number (``TRACE_COLUMNS``),
    and each frame's invalid reason. A frame the companion never processed has NaN in its
    columns, ``valid`` and ``sent`` 0 and the reason ``frame-not-processed``.

    The companion knows a frame by the number the camera gave it, which a restarted camera
    starts again from 0: both sides are in time order, so each companion row is matched to the
    next truth row, from the last match on, that carries its number."""
    n = len(truth["seq"])
    numbers = _camera_numbers(truth)
    by_number: dict[int, list[int]] = collections.defaultdict(list)
    for i, num in enumerate(numbers):
        by_number[int(num)].append(i)
    rows = np.full(n, -1, dtype=np.int64)
    last = -1
    for j, num in enumerate(companion["seq"]):
        cands = by_number.get(int(num), []) if math.isfinite(num) else []
        k = next((i for i in cands if i > last), -1)  # (a handful of candidates: one per restart)
        if k >= 0:
            rows[k] = j
            last = k
    seen = rows >= 0
    trace = {c: truth[c] for c in TRUTH_COLUMNS}
    for c in TRACE_COLUMNS[len(TRUTH_COLUMNS) :]:
        col = np.full(n, 0.0 if c in ("valid", "sent", "active") else np.nan)
        col[seen] = companion[c][rows[seen]]
        trace[c] = col
    trace["reason"][~seen] = REASON_CODES[NOT_PROCESSED]
    reasons = [REASONS.get(int(code)) for code in trace["reason"]]
    return trace, reasons


def _reference_span(value: Any) -> tuple[float, float] | None:
    """The fly summary's ``calibration_reference_s`` (two finite times), or None."""
    if isinstance(value, list) and len(value) == 2 and all(isinstance(v, (int, float)) and math.isfinite(v) for v in value):
        return float(value[0]), float(value[1])
    return None


def _handed_back_at_s(fly_summary: dict[str, Any], trace: dict[str, np.ndarray]) -> float:
    """When a real-time companion handed back, on the trace's clock: its last processed frame."""
    if not fly_summary.get("handed_back"):
        return math.nan
    seen = trace["t_s"][np.isfinite(trace["guard"])] if "guard" in trace else np.array([])
    return float(seen[-1]) if seen.size else math.nan


def _camera_numbers(truth: dict[str, np.ndarray]) -> np.ndarray:
    """The number each frame carried: its index, counted again from 0 after a camera restart
    (the ``camera_fault`` column marks the frame a restart starts on)."""
    seq = truth["seq"].astype(np.int64)
    if "camera_fault" not in truth:
        return seq
    code = np.nan_to_num(truth["camera_fault"], nan=0.0).astype(np.int64)
    restarts = (code & FAULT_BITS[FaultKind.RESTART]) != 0
    if not restarts.any():
        return seq
    start = np.maximum.accumulate(np.where(restarts, seq, 0))
    return seq - start


# -- real time: two processes ---------------------------------------------------------------


def _free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _die_with_parent(parent_pid: int) -> Callable[[], None]:
    """A ``preexec_fn``: the child gets SIGTERM when this process dies, however it dies (Linux
    ``prctl(PR_SET_PDEATHSIG)``; kept across exec). If the parent is already gone by then, the
    child exits at once. Elsewhere a no-op: the parent's signal handlers still stop the children."""

    def preexec() -> None:
        if not sys.platform.startswith("linux"):
            return
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        if os.getppid() != parent_pid:
            os._exit(1)

    return preexec


class _Stopped(BaseException):
    """This process was told to stop (SIGTERM, SIGHUP): its children are stopped, then it exits."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"stopped by {signal.Signals(signum).name}")
        self.signum = signum


def _raise_stopped(signum: int, _frame: FrameType | None) -> None:
    raise _Stopped(signum)


def _stop_children(procs: list[subprocess.Popen[bytes]]) -> None:
    """SIGTERM to each child still running (the companion hands back, the vehicle writes its
    truth), then SIGKILL to any still running ``CHILD_GRACE_S`` later."""
    for p in procs:
        if p.poll() is None:
            p.terminate()
    deadline = time.monotonic() + CHILD_GRACE_S
    for p in procs:
        try:
            p.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def fly_realtime(flight: SitlFlight, out: Path, backend: str = "pymavlink", autopilot: str = "px4", speed: float = 1.0,
                 quiet: bool = False) -> FlightResult:  # fmt: skip
    """The same flight as two processes: ``avdm-sim serve`` and ``avdm-uav fly`` over loopback.

    The vehicle writes its truth to ``out/sim``, the companion its trace and recording to
    ``out/companion``; the result joins them as a lockstep flight's does.
    """
    scenario = flight.scenario
    duration = scenario.config.duration_s
    udp = _free_port(socket.SOCK_DGRAM)
    tcp = _free_port(socket.SOCK_STREAM)
    frames_addr = f"tcp://127.0.0.1:{tcp}"
    connect = f"udpin://127.0.0.1:{udp}" if backend == "mavsdk" else f"udpin:127.0.0.1:{udp}"
    py = sys.executable
    fly_cmd = [py, "-m", "avdm_uav.cli", "fly", "--connect", connect, "--camera", frames_addr, "--config", str(scenario.path),
               "--backend", backend, "--out", str(out / "companion"), "--duration", str(duration / speed + 30.0)]  # fmt: skip
    if scenario.config.start_landed:
        fly_cmd.append("--arm")  # on the ground: arm, take off, then cruise
    if flight.detector != flight.settings.settings.companion.detector:
        raise ValueError(f"a real-time flight flies the scenario's detector ({flight.settings.settings.companion.detector})")
    sim_cmd = [py, "-m", "sim_bridge.cli", "serve", str(scenario.path), "--mavlink", f"udpout:127.0.0.1:{udp}", "--frames",
               frames_addr, "--autopilot", autopilot, "--speed", str(speed), "--duration", str(duration),
               "--seed", str(scenario.config.seed), "--out", str(out / "sim"), "--wait-for-companion", "20"]  # fmt: skip
    t0 = time.perf_counter()
    logs = {n: (out / f"{n}.log").open("w") for n in ("companion", "sim")}
    old = {}
    if threading.current_thread() is threading.main_thread():  # only the main thread can install handlers
        old = {s: signal.signal(s, _raise_stopped) for s in (signal.SIGTERM, signal.SIGHUP)}
    children: list[subprocess.Popen[bytes]] = []
    bar = Progress(f"sitl --realtime {scenario.config.name}", stream=None if quiet else sys.stderr)
    try:
        preexec = _die_with_parent(os.getpid())
        fly = subprocess.Popen(fly_cmd, stdout=logs["companion"], stderr=subprocess.STDOUT, preexec_fn=preexec)
        children.append(fly)
        sim = subprocess.Popen(sim_cmd, stdout=logs["sim"], stderr=subprocess.STDOUT, preexec_fn=preexec)
        children.append(sim)
        while sim.poll() is None:
            if fly.poll() is not None and not (out / "companion" / "fly_summary.json").is_file():
                sim.terminate()  # the companion died before flying: no need to wait for the vehicle's timeout
                break
            bar.update(min(time.perf_counter() - t0, duration / speed), duration / speed)
            time.sleep(0.2)
        fly.wait(timeout=30)
        sim.wait(timeout=30)
    except _Stopped as exc:
        _stop_children(children)
        raise SystemExit(128 + exc.signum) from None  # the shell's convention for "killed by this signal"
    except BaseException:
        _stop_children(children)
        raise
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)
        for fh in logs.values():
            fh.close()
        bar.close()
    wall = time.perf_counter() - t0
    truth_path, comp_path = out / "sim" / "truth.npz", out / "companion" / "fly_trace.csv"
    if not truth_path.is_file() or not comp_path.is_file():
        raise RuntimeError(f"the realtime run failed: see {out / 'sim.log'} and {out / 'companion.log'}")
    fly_summary = json.loads((out / "companion" / "fly_summary.json").read_text())
    sim_summary = json.loads((out / "sim" / "serve_summary.json").read_text())
    trace, reasons = merge_traces(load_truth(truth_path), read_csv(comp_path))
    seen = [r != NOT_PROCESSED for r in reasons]
    processed = sum(seen)
    last_seen = max((i for i, v in enumerate(seen) if v), default=-1)
    after_companion = len(seen) - 1 - last_seen  # the frames taken after the companion let go (a hand-back)

    def num(key: str) -> float:
        v = fly_summary[key]
        return float(v) if v is not None else math.nan

    rec = dict(fly_summary.get("recording") or {})
    for key, name in (("mcap", MCAP_NAME), ("tlog", TLOG_NAME)):  # the companion's recording, where lockstep puts its own
        src = out / "companion" / name
        if src.is_file():
            src.replace(out / name)
            rec[key] = str(out / name)
    return FlightResult(
        scenario=scenario,
        detector=flight.detector,
        trace=trace,
        reasons=reasons,
        crashed=bool(sim_summary["crashed"]),
        setpoints=int(fly_summary["setpoints"]),
        setpoint_rate_hz=flight.settings.settings.setpoint_rate_hz,
        min_confidence=flight.settings.settings.controller.min_confidence,
        omega_set_deg_s=num("omega_set_deg_s"),
        calibrated_at_s=num("calibrated_at_s"),
        calibration_reference_s=_reference_span(fly_summary.get("calibration_reference_s")),
        wall_s=wall,
        handed_back=fly_summary.get("handed_back"),
        handed_back_at_s=_handed_back_at_s(fly_summary, trace),
        aborted=_aborted(
            fly_summary["end"] == ABORTED,
            fly_summary["link_state"] == "failed",
            fly_summary["link_reason"],
            fly_summary["offboard_at_s"],
        ),
        extra={
            "companion_end": fly_summary["end"],
            "ceiling_above_start_m": fly_summary.get("ceiling_above_start_m"),
            "vertical_limits_m_s": fly_summary.get("vertical_limits_m_s"),
            "faults": fly_summary.get("faults"),
            "frames_processed": processed,
            "frames_dropped": len(reasons) - processed - after_companion,  # lost on the way while it flew
            "frames_after_companion": after_companion,
            "latency_median_ms": fly_summary["latency_median_ms"],
            "latency_p99_ms": fly_summary["latency_p99_ms"],
            "setpoints_applied": sim_summary["setpoints_applied"],
            "late_frames": sim_summary["late_frames"],
            "cpu": fly_summary.get("cpu"),
            "recording": rec,
        },
    )


__all__ = ["ORACLE", "TRACE_COLUMNS", "FlightResult", "SitlFlight", "fly_lockstep", "fly_realtime", "load_flight", "merge_traces"]
