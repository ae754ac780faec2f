"""The simulated vehicle on a MAVLink port: the world and its autopilot personality, one frame a step.

The same object runs the vehicle process (``avdm-sim serve``: a UDP port, paced by the wall
clock, frames published on the frame stream) and the vehicle's side of a lockstep flight
(an in-memory port, stepped by the companion's reads through ``LockstepCamera``). Either way
one frame is:

1. ``receive()``: the personality handles what arrived, at the time of the last frame and
   with the vehicle's state then (modes, arming, setpoints; its replies go out at once);
2. ``step()``: the world's physics up to the next frame's time under the autopilot's loops,
   the frame rendered, its truth recorded (``TRUTH_COLUMNS``), the telemetry that is due sent,
   and a crash detected.

Times: the simulation's clock starts at 0 and frame ``k`` is exposed at ``(k + 1) /
frame_rate_hz``. The personality's clock (time since boot in its telemetry) runs
``clock_offset_s`` ahead of it: a vehicle process that waits for its companion before the
simulation starts keeps answering meanwhile. A frame carries its exposure time on the
personality's clock (what a camera driver with TIMESYNC gives), so the companion can match
it with the body rates in the telemetry.

Delivery: a real camera hands a frame over tens of milliseconds after its exposure
(``frame_latency_s`` plus a seeded ``frame_jitter_s``, frames kept in order). ``deliverable()``
gives the frames whose delivery time has come; ``avdm-sim serve`` publishes them then, and a
lockstep read steps the world until one is due.

Camera faults (the scenario's ``faults:``, ``CameraFaults``) are applied here, as each frame
is taken, so a lockstep flight and ``avdm-sim serve`` fly the same faulty camera: a stalled
camera hands nothing over (a lockstep read steps the world and returns no frame; serve
publishes nothing, the stream open), the other faults change what a frame carries (its time,
its number, its pixels, its size). The truth's ``camera_fault`` column has the faults that hit
each frame (``FAULT_BITS``), and ``setpoints_rx``, ``setpoint_vz_max_abs_m_s`` and
``setpoint_last_s`` what the vehicle received meanwhile, so a test can check what the
companion told the vehicle, and when, once its camera went wrong.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from avdm_common.frames import EndOfSource, SourceFrame
from avdm_common.setpoints import VelocityBodySetpoint, VelocityNedSetpoint
from sim_bridge.estimator import Estimator
from sim_bridge.jsbsim_vehicle import VehicleState
from sim_bridge.mavlink_vehicle import EndpointConfig, VehicleEndpoint
from sim_bridge.scenario import CameraFault, FaultKind, Scenario
from sim_bridge.world import SimWorld

__all__ = ["FAULT_BITS", "TRUTH_COLUMNS", "CameraFaults", "LockstepCamera", "SimFrame", "SimulatedVehicle", "fault_names"]

TRUTH_COLUMNS = (
    "seq", "t_s", "x_m", "altitude_m", "terrain_m", "agl_m", "vz_up_m_s", "vx_m_s", "omega_true_deg_s", "lift_n", "armed",
    "y_m", "vy_m_s", "roll_deg", "pitch_deg", "pitch_rate_deg_s", "roll_rate_deg_s", "wind_n_m_s", "wind_e_m_s",
    "wind_d_m_s", "delivered_s", "camera_fault", "setpoints_rx", "setpoint_vz_max_abs_m_s", "setpoint_last_s",
)  # fmt: skip
# delivered_s: when the frame was handed over (NaN: never, a stalled camera); camera_fault: the
# faults that hit it (a sum of FAULT_BITS; a clock-step or a restart marks the frame it starts
# on); setpoints_rx: usable setpoints the vehicle received since the frame before, and
# setpoint_vz_max_abs_m_s the largest vertical speed one of them asked for (NaN: none, or
# attitude setpoints only); setpoint_last_s: when the last usable setpoint arrived (the
# simulation's clock; NaN: none yet)
FAULT_BITS = {kind: 1 << i for i, kind in enumerate(FaultKind)}
SETPOINT_MESSAGES = frozenset({"SET_POSITION_TARGET_LOCAL_NED", "SET_ATTITUDE_TARGET"})
RAD_TO_DEG = 180.0 / math.pi
AIRBORNE_AGL_M = 0.1  # a vehicle on the ground is not flying (no crash to have) until it has been this high


class Port(Protocol):
    def send(self, msg: Any) -> None: ...
    def poll(self, max_reads: int = ...) -> list[Any]: ...


@dataclass(frozen=True, slots=True)
class SimFrame:
    seq: int  # the frame's index, 0, 1, 2 ...
    t_s: float  # its exposure time on the simulation's clock
    frame: NDArray[np.uint8]  # (rows, cols) grey
    state: VehicleState  # the vehicle when it was taken
    stamp_s: float  # its exposure time on the personality's clock (time since boot): what the frame carries
    due_s: float  # when it is handed over (the simulation's clock): exposure + latency + jitter
    camera_seq: int = -1  # the number it carries (its index, unless the camera restarted; -1: seq)
    fault: int = 0  # the camera faults that hit it (a sum of FAULT_BITS)

    @property
    def number(self) -> int:
        """The frame number the camera gives it."""
        return self.seq if self.camera_seq < 0 else self.camera_seq


def fault_names(code: float) -> list[str]:
    """The fault kinds in a ``camera_fault`` value (NaN or 0: none)."""
    if not math.isfinite(code):
        return []
    return [str(kind) for kind, bit in FAULT_BITS.items() if int(code) & bit]


@dataclass(frozen=True, slots=True)
class Taken:
    """What the camera makes of one frame: whether it is handed over, and with what."""

    deliver: bool
    camera_seq: int
    stamp_s: float
    frame: NDArray[np.uint8]
    fault: int


class CameraFaults:
    """The scenario's camera faults applied to each frame as it is taken, in order.

    Pure bookkeeping on the simulation's clock (no I/O, no randomness): ``take`` gets a frame's
    index, exposure time, the time it would carry and its pixels, and returns what the camera
    hands over. A fault starts at the first frame exposed at or after its ``at_s`` (a drop loses
    that frame and every ``every``-th after it, the numbers skipped); a one-frame
    fault (nan-stamp, stamp-ahead, wrong-shape) waits for a frame that is handed over. A
    restart makes the camera's clock ``t - at_s`` and its numbers start at 0 (later clock-steps
    add to that clock; earlier ones went with the old one).
    """

    def __init__(self, faults: tuple[CameraFault, ...], shape: tuple[int, int]) -> None:
        self.faults = faults
        self.shape = shape
        self._started: set[int] = set()  # the faults that have begun (one-frame ones: done)
        self._shift_s = 0.0  # clock-steps so far
        self._restart: tuple[float, int] | None = None  # (at_s, first index) of the last restart
        self._frozen: NDArray[np.uint8] | None = None  # the pixels a frozen sensor keeps giving
        self._previous: NDArray[np.uint8] | None = None  # the last frame's pixels as taken
        self.withheld = 0  # frames a stall kept
        self._drop_first: dict[int, int] = {}  # drop fault -> the index of its first frame

    @staticmethod
    def _active(fault: CameraFault, t_s: float) -> bool:
        end = math.inf if fault.for_s is None else fault.at_s + fault.for_s
        return fault.at_s - 1e-9 <= t_s < end - 1e-9

    def take(self, index: int, t_s: float, stamp_s: float, frame: NDArray[np.uint8]) -> Taken:
        code = 0
        deliver = True
        frozen = False
        for i, f in enumerate(self.faults):
            if f.kind is FaultKind.STALL and self._active(f, t_s):
                deliver = False
                code |= FAULT_BITS[f.kind]
            elif f.kind is FaultKind.FREEZE and self._active(f, t_s):
                frozen = True
                code |= FAULT_BITS[f.kind]
            elif f.kind is FaultKind.DROP and self._active(f, t_s):
                first = self._drop_first.setdefault(i, index)
                if (index - first) % (f.every or 1) == 0:
                    deliver = False  # lost on the way: the camera's number and clock go on without it
                    code |= FAULT_BITS[f.kind]
            elif f.kind in (FaultKind.CLOCK_STEP, FaultKind.RESTART) and i not in self._started and t_s >= f.at_s - 1e-9:
                self._started.add(i)
                code |= FAULT_BITS[f.kind]
                if f.kind is FaultKind.RESTART:
                    self._restart, self._shift_s = (f.at_s, index), 0.0
                else:
                    self._shift_s += float(f.by_s or 0.0)
        if frozen:
            if self._frozen is None:  # the last pixels before the freeze, kept
                self._frozen = (self._previous if self._previous is not None else frame).copy()
            frame = self._frozen
        else:
            self._frozen = None
        self._previous = frame
        seq = index
        if self._restart is not None:
            at_s, first = self._restart
            stamp_s, seq = t_s - at_s, index - first
        stamp_s += self._shift_s
        if not deliver:
            self.withheld += 1
            return Taken(False, seq, stamp_s, frame, code)
        for i, f in enumerate(self.faults):  # one-frame faults: on a frame handed over
            if i in self._started or t_s < f.at_s - 1e-9:
                continue
            if f.kind is FaultKind.NAN_STAMP:
                stamp_s = math.nan
            elif f.kind is FaultKind.STAMP_AHEAD:
                stamp_s += float(f.by_s or 0.0)
            elif f.kind is FaultKind.WRONG_SHAPE:
                rows, cols = f.rows or max(1, self.shape[0] // 2), f.cols or max(1, self.shape[1] // 2)
                frame = np.resize(frame, (rows, cols))  # the camera's pixels, re-cut to another size
            else:
                continue
            self._started.add(i)
            code |= FAULT_BITS[f.kind]
        return Taken(True, seq, stamp_s, frame, code)


class SimulatedVehicle:
    """The world and its MAVLink personality on a port; ``frames``: how many frames the run has
    (default: the scenario's duration).

    A ground start (the scenario's ``start_landed``, or ``endpoint.start_armed`` false) puts
    the vehicle at rest on its skids, disarmed, in Hold. A crash is a touchdown (ground
    contact, or ``crash_agl_m``) of a flying vehicle outside LAND. Flying starts once it has
    been ``AIRBORNE_AGL_M`` above the ground and ends when the autopilot's land detector says
    landed (a LAND, or a gentle touchdown that never was a crash), so a landed, disarmed
    vehicle is never a crash, whatever its mode, and can take off again.
    """

    def __init__(self, scenario: Scenario, port: Port, endpoint: EndpointConfig | None = None, frames: int | None = None) -> None:
        endpoint = endpoint if endpoint is not None else EndpointConfig()
        if scenario.config.start_landed and endpoint.start_armed:
            endpoint = dataclasses.replace(endpoint, start_armed=False)  # landed means disarmed, on the ground
        self.scenario = scenario
        self.world = SimWorld(scenario, on_ground=not endpoint.start_armed)
        estimator = Estimator(scenario.config.estimator, scenario.seeds.estimator)
        self.endpoint = VehicleEndpoint(endpoint, self.world.controller, self.world.state, estimator)
        self.port = port
        self.clock_offset_s = 0.0
        self.frames = scenario.frames if frames is None else frames
        self.crashed = False
        self._airborne = self.world.state.agl_m > AIRBORNE_AGL_M
        self._touching = self.world.state.ground_contact
        self._truth = np.full((self.frames, len(TRUTH_COLUMNS)), np.nan)
        c = scenario.config
        self.latency_s, self.jitter_s = c.frame_latency_s, c.frame_jitter_s
        self._jitter = np.random.default_rng(scenario.seeds.latency)
        self._pending: collections.deque[SimFrame] = collections.deque()  # taken, not handed over yet
        self._last_due_s = -math.inf
        self.faults = CameraFaults(c.faults, (c.camera.rows, c.camera.cols))
        self._sp_count = 0  # usable setpoints received since the last frame
        self._sp_vz_max_m_s = math.nan  # ... the largest vertical speed among them

    @property
    def now_s(self) -> float:
        """The personality's clock at the last frame."""
        return self.clock_offset_s + self.world.t_s

    @property
    def done(self) -> bool:
        """Crashed, or every frame of the run taken."""
        return self.crashed or self.world.frames >= self.frames

    @property
    def in_camera(self) -> int:
        """Frames taken and not handed over yet (the camera's latency)."""
        return len(self._pending)

    def deliverable(self, all_: bool = False) -> list[SimFrame]:
        """The frames whose delivery time has come by the simulation's time now (``all_``:
        every frame taken, at the end of the run), in order; each is handed over once."""
        out = []
        t = self.world.t_s
        while self._pending and (all_ or self._pending[0].due_s <= t + 1e-9):
            out.append(self._pending.popleft())
        return out

    def receive(self, now_s: float | None = None) -> bool:
        """Handle what arrived (at ``now_s``, default the last frame's time); True if a
        companion's heartbeat was among it."""
        now = self.now_s if now_s is None else now_s
        ep, state = self.endpoint, self.world.state
        heard = False
        for msg in self.port.poll():
            if msg.get_type() == "HEARTBEAT" and (msg.get_srcSystem(), msg.get_srcComponent()) != (
                ep.config.system_id,
                ep.config.component_id,
            ):
                heard = True  # MAVSDK's companion uses system id 1 too, so tell it apart by (system, component)
            before = ep.latest_setpoint
            for reply in ep.handle(msg, now, state):
                self.port.send(reply)
            if msg.get_type() in SETPOINT_MESSAGES and ep.latest_setpoint is not before:  # a usable one (decoded)
                self._count_setpoint(ep.latest_setpoint)
        return heard

    def _count_setpoint(self, sp: object) -> None:
        self._sp_count += 1
        if isinstance(sp, VelocityNedSetpoint | VelocityBodySetpoint) and sp.down_m_s is not None:
            vz = abs(float(sp.down_m_s))
            if math.isnan(self._sp_vz_max_m_s) or vz > self._sp_vz_max_m_s:
                self._sp_vz_max_m_s = vz

    def tick(self, now_s: float) -> None:
        """What the personality has due at ``now_s`` (heartbeat, telemetry), without moving the world."""
        for msg in self.endpoint.tick(now_s, self.world.state):
            self.port.send(msg)

    def step(self) -> SimFrame:
        """The next frame: physics, camera, truth, telemetry, crash check."""
        if self.done:
            raise RuntimeError("the run is over: every frame taken, or crashed")
        w = self.world
        s, frame = w.step(self.endpoint)
        k, t = w.frames - 1, w.t_s
        due = t + self.latency_s + (float(self._jitter.uniform(0.0, self.jitter_s)) if self.jitter_s > 0 else 0.0)
        due = max(due, self._last_due_s)  # a camera hands its frames over in order
        taken = self.faults.take(k, t, self.clock_offset_s + t, frame)
        if taken.deliver:
            self._last_due_s = due
        wn, we, wd = s.wind_ned_m_s
        sp_last_s = self.endpoint.last_setpoint_s - self.clock_offset_s
        self._truth[k] = (k, t, s.x_m, s.altitude_m, s.terrain_m, s.agl_m, s.vz_up_m_s, s.vx_m_s, w.true_omega_deg_s(),
                          w.lift_n, float(self.endpoint.armed), s.y_m, s.vy_m_s, s.roll_rad * RAD_TO_DEG,
                          s.pitch_rad * RAD_TO_DEG, s.q_rad_s * RAD_TO_DEG, s.p_rad_s * RAD_TO_DEG, wn, we, wd,
                          due if taken.deliver else math.nan, taken.fault, self._sp_count, self._sp_vz_max_m_s,
                          sp_last_s)  # fmt: skip
        self._sp_count, self._sp_vz_max_m_s = 0, math.nan
        self.tick(self.clock_offset_s + t)
        ep = self.endpoint
        if ep.landed:
            self._airborne = False  # on the ground by the land detector: not flying
        elif s.agl_m > AIRBORNE_AGL_M:
            self._airborne = True
        touched = s.agl_m <= self.scenario.config.crash_agl_m or s.ground_contact
        touchdown, self._touching = touched and not self._touching, touched
        if self._airborne and touchdown and ep.mode_name != "LAND":  # touching down while landing is no crash
            self.crashed = True
        f = SimFrame(k, t, taken.frame, s, taken.stamp_s, due, taken.camera_seq, taken.fault)
        if taken.deliver:
            self._pending.append(f)
        return f

    def truth(self) -> dict[str, np.ndarray]:
        """The truth of every frame taken so far, by column."""
        n = self.world.frames
        return {name: self._truth[:n, j].copy() for j, name in enumerate(TRUTH_COLUMNS)}

    def truth_table(self) -> np.ndarray:
        return self._truth[: self.world.frames].copy()


class LockstepCamera:
    """The simulated vehicle as the companion's camera in a lockstep flight.

    A ``FrameSource`` (and the companion's clock): each ``read`` lets the vehicle handle what
    the companion sent, steps the world one frame and returns that frame; ``now_s`` is the
    simulation's time. While the camera is stalled (nothing taken, nothing on its way) a read
    steps the world one frame and returns None, as a real camera's read times out: the
    companion's timers run on the simulation's clock and the vehicle flies on with what it
    was told. After the last frame, or a crash, ``read`` raises ``EndOfSource``.
    """

    def __init__(self, vehicle: SimulatedVehicle) -> None:
        self.vehicle = vehicle
        cam = vehicle.scenario.config.camera
        self.frame_rate_hz: float | None = cam.frame_rate_hz
        self.shape: tuple[int, int] | None = (cam.rows, cam.cols)
        self.description = f"the simulated camera of {vehicle.scenario.config.name} (lockstep)"
        self._ready: collections.deque[SimFrame] = collections.deque()

    def read(self, timeout_s: float = 0.0) -> SourceFrame | None:
        """The next frame handed over: the world steps (the vehicle handling what the companion
        sent before each step) until one is due; after the run, those still in the camera.
        None after one step of a stalled camera (no frame taken, none on its way)."""
        v = self.vehicle
        while not self._ready:
            if v.done:
                self._ready.extend(v.deliverable(all_=not v.crashed))
                if not self._ready:
                    raise EndOfSource("the vehicle crashed" if v.crashed else "the simulation ended")
                break
            v.receive()
            v.step()
            self._ready.extend(v.deliverable())
            if not self._ready and not v.in_camera:
                return None
        f = self._ready.popleft()
        return SourceFrame(f.frame, f.stamp_s, f.seq, f.number)

    def now_s(self) -> float:
        return self.vehicle.world.t_s

    def sleep(self, seconds: float) -> None:
        """Nothing moves between frames in lockstep."""

    def close(self) -> None:
        pass
