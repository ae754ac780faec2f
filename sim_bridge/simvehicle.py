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
from sim_bridge.jsbsim_vehicle import VehicleState
from sim_bridge.mavlink_vehicle import EndpointConfig, VehicleEndpoint
from sim_bridge.scenario import Scenario
from sim_bridge.world import SimWorld

__all__ = ["TRUTH_COLUMNS", "LockstepCamera", "SimFrame", "SimulatedVehicle"]

TRUTH_COLUMNS = (
    "seq", "t_s", "x_m", "altitude_m", "terrain_m", "agl_m", "vz_up_m_s", "vx_m_s", "omega_true_deg_s", "lift_n", "armed",
    "y_m", "vy_m_s", "roll_deg", "pitch_deg", "pitch_rate_deg_s", "roll_rate_deg_s", "wind_n_m_s", "wind_e_m_s",
    "wind_d_m_s", "delivered_s",
)  # fmt: skip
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
        self.endpoint = VehicleEndpoint(endpoint, self.world.controller, self.world.state)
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

    @property
    def now_s(self) -> float:
        """The personality's clock at the last frame."""
        return self.clock_offset_s + self.world.t_s

    @property
    def done(self) -> bool:
        """Crashed, or every frame of the run taken."""
        return self.crashed or self.world.frames >= self.frames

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
            for reply in ep.handle(msg, now, state):
                self.port.send(reply)
        return heard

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
        self._last_due_s = due
        wn, we, wd = s.wind_ned_m_s
        self._truth[k] = (k, t, s.x_m, s.altitude_m, s.terrain_m, s.agl_m, s.vz_up_m_s, s.vx_m_s, w.true_omega_deg_s(),
                          w.lift_n, float(self.endpoint.armed), s.y_m, s.vy_m_s, s.roll_rad * RAD_TO_DEG,
                          s.pitch_rad * RAD_TO_DEG, s.q_rad_s * RAD_TO_DEG, s.p_rad_s * RAD_TO_DEG, wn, we, wd, due)  # fmt: skip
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
        f = SimFrame(k, t, frame, s, self.clock_offset_s + t, due)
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
    simulation's time. After the last frame, or a crash, ``read`` raises ``EndOfSource``.
    """

    def __init__(self, vehicle: SimulatedVehicle) -> None:
        self.vehicle = vehicle
        cam = vehicle.scenario.config.camera
        self.frame_rate_hz: float | None = cam.frame_rate_hz
        self.shape: tuple[int, int] | None = (cam.rows, cam.cols)
        self.description = f"the simulated camera of {vehicle.scenario.config.name} (lockstep)"
        self._ready: collections.deque[SimFrame] = collections.deque()

    def read(self, timeout_s: float = 0.0) -> SourceFrame:
        """The next frame handed over: the world steps (the vehicle handling what the companion
        sent before each step) until one is due; after the run, those still in the camera."""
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
        f = self._ready.popleft()
        return SourceFrame(f.frame, f.stamp_s, f.seq, f.seq)

    def now_s(self) -> float:
        return self.vehicle.world.t_s

    def sleep(self, seconds: float) -> None:
        """Nothing moves between frames in lockstep."""

    def close(self) -> None:
        pass
