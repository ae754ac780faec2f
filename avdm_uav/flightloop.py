"""The companion's frame loop: one loop body for every flight, in lockstep or in real time.

    frame = source.read()                           the camera (or the simulated one)
    estimate, command, sent, active = pilot.on_frame(...)   crop -> model -> controller -> link
    recording.frame(...); trace.add(...)            the flight log and the trace

What differs between a lockstep SITL flight and a real one is only what the loop is given:

=================  ==========================================  ===========================================
                   lockstep (``avdm-uav sitl``)                 real time (``avdm-uav fly``)
=================  ==========================================  ===========================================
source             ``sim_bridge.simvehicle.LockstepCamera``:    the frame stream, a camera, a video
                   each read steps the simulated vehicle
clock              the same object: the simulation's time       ``WallClock``: monotonic seconds since start
link transport     in-memory MAVLink (``MemoryLink``)           UDP / TCP / serial, or MAVSDK
=================  ==========================================  ===========================================

The loop ends when the source ends, the link fails, calibration is aborted, the duration
is reached or a stop is requested (SIGINT / SIGTERM in ``fly``); then it hands the vehicle
back (Hold / Loiter) for up to ``hand_back_s`` seconds of its clock.

Every processed frame adds one row to the ``CompanionTrace`` (``COMPANION_COLUMNS``): the
same schema in both modes, joined with the vehicle's truth by ``seq`` for a SITL summary.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from avdm_common.errors import FrameError
from avdm_common.frames import EndOfSource, FrameSource, SourceFrame
from avdm_common.mavwire import MavMessage
from avdm_common.setpoints import VelocityNedSetpoint
from avdm_uav.camera_sources import MalformedFrame
from avdm_uav.companion import OffboardPilot
from avdm_uav.control import Phase
from avdm_uav.cpu import own_cpu_s, process_cpu_s
from avdm_uav.link.session import State
from avdm_uav.model import Invalid
from avdm_uav.recording import FlightRecording
from avdm_uav.supervisor import GUARD_CODES
from avdm_uav.telemetry import RAD_TO_DEG, VehicleTelemetry

__all__ = [
    "COMPANION_COLUMNS",
    "NOT_PROCESSED",
    "PHASE_CODES",
    "REASON_CODES",
    "Clock",
    "CompanionTrace",
    "FlightLoop",
    "Inbox",
    "LoopOutcome",
    "StopFlag",
    "WallClock",
    "loop_faults",
]

COMPANION_COLUMNS = (
    "seq", "t_s", "arrival_s", "omega_est_deg_s", "valid", "contrast", "omega_used_deg_s", "omega_set_deg_s",
    "climb_sp_m_s", "thrust_sp", "phase", "active", "sent", "latency_s", "agl_telemetry_m", "reason",
    "rotation_deg_s", "vn_sp_m_s", "ve_sp_m_s", "pitch_telemetry_deg", "pitch_rate_telemetry_deg_s",
    "guard", "vz_sp_m_s", "altitude_telemetry_m", "texture_snr", "confidence",
)  # fmt: skip
PHASE_CODES = {p: i for i, p in enumerate(Phase)}  # the trace's phase column
PHASES = dict(enumerate(Phase))
NOT_PROCESSED = "frame-not-processed"  # in a joined SITL trace: a frame the vehicle took that the companion never saw
REASON_CODES: dict[str | None, int] = {None: 0, **{str(r): i + 1 for i, r in enumerate(Invalid)}, NOT_PROCESSED: len(Invalid) + 1}
REASONS = {code: reason for reason, code in REASON_CODES.items()}
ABORTED = "calibration found no valid estimate"


class Clock(Protocol):
    def now_s(self) -> float: ...
    def sleep(self, seconds: float) -> None: ...


class WallClock:
    """Monotonic seconds since the clock was made."""

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now_s(self) -> float:
        return time.monotonic() - self._t0

    def sleep(self, seconds: float) -> None:
        time.sleep(seconds)


class StopFlag:
    """A stop request from outside the loop (a signal handler); read once per frame."""

    def __init__(self) -> None:
        self.reason: str | None = None

    def request(self, reason: str) -> None:
        self.reason = reason


class Inbox:
    """Every MAVLink message the flight link received: into the telemetry the companion flies
    by, counted by name, and recorded."""

    def __init__(self, telemetry: VehicleTelemetry, recording: FlightRecording | None = None) -> None:
        self.telemetry = telemetry
        self.recording = recording
        self.counts: dict[str, int] = {}

    def on_message(self, msg: MavMessage, now_s: float) -> None:
        name = msg.get_type()
        self.counts[name] = self.counts.get(name, 0) + 1
        self.telemetry.on_message(msg, now_s)
        if self.recording is not None:
            self.recording.message(msg)


class CompanionTrace:
    """The companion's side of a flight, one row per processed frame (``COMPANION_COLUMNS``)."""

    def __init__(self, capacity: int = 1024) -> None:
        self._rows = np.full((max(1, capacity), len(COMPANION_COLUMNS)), np.nan)
        self.n = 0

    def add(self, row: tuple[float, ...]) -> None:
        if self.n == len(self._rows):
            grown = np.full((2 * len(self._rows), len(COMPANION_COLUMNS)), np.nan)
            grown[: self.n] = self._rows
            self._rows = grown
        self._rows[self.n] = row
        self.n += 1

    def columns(self) -> dict[str, np.ndarray]:
        return {name: self._rows[: self.n, j].copy() for j, name in enumerate(COMPANION_COLUMNS)}


@dataclass
class LoopOutcome:
    end: str  # why the loop ended
    frames: int  # frames processed
    first_seq: int | None
    last_seq: int | None
    latencies_s: list[float] = field(default_factory=list)  # frame arrival to setpoint out, while following
    first_frame_s: float = math.nan  # the loop's clock at the first frame and after the last
    last_frame_s: float = math.nan
    cpu_s: float = math.nan  # this process's CPU seconds from the first frame to the last (every thread)
    recorder_cpu_at_first_frame_s: float = math.nan  # the recorder process's CPU seconds when the first frame came
    malformed_frames: int = 0  # frames the camera delivered that could not be used (wrong shape, dtype, ...)
    rejected_times: dict[str, int] = field(default_factory=dict)  # frames whose timestamp was not believed, by why
    frame_gaps: int = 0  # jumps in the source's frame numbers (frames that never arrived)
    malformed_examples: list[str] = field(default_factory=list)  # the first few malformed frames' errors

    @property
    def frames_dropped(self) -> int:
        """Frames the source numbered but the loop never saw (a stream's gaps)."""
        if self.first_seq is None or self.last_seq is None:
            return 0
        return max(0, self.last_seq - self.first_seq + 1 - self.frames)


def loop_faults(outcome: LoopOutcome, pilot: OffboardPilot) -> dict[str, Any]:
    """What went wrong on the way, for a summary: frames that never came or could not be used,
    times not believed, what the supervisor had to do, and the MAVLink link's garbage counters."""
    sup = pilot.supervisor.stats
    counters = getattr(pilot.link, "counters", None)
    return {
        "frame_gaps": outcome.frame_gaps,
        "frames_dropped": outcome.frames_dropped,
        "stale_periods": sup.stale_periods,
        "longest_frame_gap_s": round(sup.longest_gap_s, 4),
        "malformed_frames": outcome.malformed_frames,
        "malformed_examples": list(outcome.malformed_examples),
        "rejected_timestamps": dict(outcome.rejected_times),
        "brakes": sup.brakes,
        "vision_gaps": sup.vision_gaps,
        "ceiling_cuts": sup.ceiling_cuts,
        "non_finite_setpoints": sup.non_finite,
        "unanswered_climbs": sup.unanswered_climbs,
        "calibrations_on_rise": sup.calibrations_on_rise,
        "mavlink": dict(counters) if counters else {},
    }


class FlightLoop:
    """Frames from ``source`` through ``pilot``, on ``clock``, until the flight ends."""

    def __init__(self, pilot: OffboardPilot, source: FrameSource, clock: Clock, recording: FlightRecording | None = None, *,
                 duration_s: float | None = None, stop: StopFlag | None = None, hand_back_s: float = 3.0,
                 trace_capacity: int = 1024) -> None:  # fmt: skip
        self.pilot = pilot
        self.source = source
        self.clock = clock
        self.recording = recording
        self.duration_s = duration_s
        self.stop = stop if stop is not None else StopFlag()
        self.hand_back_s = hand_back_s
        self.trace = CompanionTrace(trace_capacity)
        self._cpu0_s = math.nan

    def run(self) -> LoopOutcome:
        link, clock = self.pilot.link, self.clock
        out = LoopOutcome("duration reached", 0, None, None)
        link.begin(clock.now_s())
        while True:
            end = self._why_end(clock.now_s())
            if end is not None:
                out.end = end
                break
            try:
                f = self.source.read(timeout_s=0.01)
            except EndOfSource as exc:
                out.end = str(exc) or "the camera stream ended"
                break
            except MalformedFrame as exc:  # the source skipped one frame it could not use: no frame, counted
                self._malformed(out, exc)
                continue
            if f is None:
                self.pilot.idle(clock.now_s())
                continue
            try:
                self._on_frame(f, out)
            except FrameError as exc:  # a frame of the wrong size or type: counted, the flight goes on
                self._malformed(out, exc)
        if out.frames:
            out.last_frame_s = clock.now_s()
            out.cpu_s = own_cpu_s() - self._cpu0_s
        out.rejected_times = dict(self.pilot.frame_clock.rejected)
        self._hand_back()
        return out

    def _malformed(self, out: LoopOutcome, exc: Exception) -> None:
        out.malformed_frames += 1
        if len(out.malformed_examples) < 5:
            out.malformed_examples.append(str(exc))
        self.pilot.idle(self.clock.now_s())

    def _why_end(self, now_s: float) -> str | None:
        if self.stop.reason is not None:
            return self.stop.reason
        if self.duration_s is not None and now_s >= self.duration_s:
            return "duration reached"
        link = self.pilot.link
        if link.state is State.FAILED:
            return f"link failed: {link.reason}"
        if self.pilot.companion.follower.phase is Phase.ABORTED:
            return ABORTED
        if self.pilot.hand_back_reason is not None:
            return self.pilot.hand_back_reason
        return None

    def _on_frame(self, f: SourceFrame, out: LoopOutcome) -> None:
        clock, link = self.clock, self.pilot.link
        arrival_s = clock.now_s()
        seq = f.seq if f.seq is not None else f.index
        if out.first_seq is None and math.isnan(self._cpu0_s):
            self._cpu0_s = own_cpu_s()
        step = self.pilot.on_frame(f.frame, f.t_s, arrival_s)
        if step is None:  # its time was not believed: the model never saw it
            return
        if out.last_seq is not None and seq > out.last_seq + 1:
            out.frame_gaps += 1
        if out.first_seq is None:
            out.first_seq = seq
            out.first_frame_s = arrival_s
            if self.recording is not None:
                out.recorder_cpu_at_first_frame_s = process_cpu_s(self.recording.recorder_pid)
        out.last_seq = seq
        out.frames += 1
        est, cmd, sent, active, setpoint, steady, guard, speed_ratio = step
        latency_s = clock.now_s() - arrival_s if sent else math.nan
        if sent and active:
            out.latencies_s.append(latency_s)
        if self.recording is not None:
            self.recording.frame(seq, f.t_s, f.frame, est, cmd, sent, active, steady, speed_ratio)
        reason = REASON_CODES.get(None if est.reason is None else str(est.reason), 0)
        vn_sp, ve_sp = (
            (setpoint.north_m_s, setpoint.east_m_s) if isinstance(setpoint, VelocityNedSetpoint) else (math.nan, math.nan)
        )
        tel = self.pilot.telemetry
        last = tel.rates[-1] if tel.rates else None
        vz_sp = setpoint.down_m_s if isinstance(setpoint, VelocityNedSetpoint) else math.nan
        texture = self.pilot.companion.texture
        texture_snr = texture.snr if texture is not None else math.nan
        self.trace.add((seq, f.t_s, arrival_s, est.omega_deg_s, float(est.valid), est.contrast, cmd.omega_deg_s,
                        cmd.omega_set_deg_s, cmd.climb_rate_m_s, cmd.thrust_norm, PHASE_CODES[cmd.phase], float(active),
                        float(sent), latency_s, link.vehicle.agl_m, reason, est.rotation_deg_s,
                        math.nan if vn_sp is None else vn_sp, math.nan if ve_sp is None else ve_sp,
                        tel.pitch_rad * RAD_TO_DEG, math.nan if last is None else last.q_rad_s * RAD_TO_DEG,
                        GUARD_CODES[guard], vz_sp, tel.altitude_m, texture_snr, est.confidence))  # fmt: skip

    def _hand_back(self) -> None:
        """Hold / Loiter, waited for up to ``hand_back_s`` of the loop's clock."""
        link, clock = self.pilot.link, self.clock
        t_leave = clock.now_s()
        if self.pilot.land:
            link.leave(t_leave, land=True)
        else:
            link.leave(t_leave)
        while link.state not in (State.DONE, State.FAILED) and clock.now_s() - t_leave < self.hand_back_s:
            link.service(clock.now_s())
            clock.sleep(0.01)
