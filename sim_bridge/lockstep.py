"""A lockstep SITL flight: the simulated world and the companion advanced together.

Deterministic and faster than real time: physics at a fixed step, a camera frame every
``physics_rate / frame_rate`` steps, the companion's model and controller on each frame, a
setpoint to the autopilot at the setpoint rate. The same seed gives the same flight, bit for
bit. The world (``SimWorld``) and the companion (``Companion``) only meet through frames and
setpoints, as they do across processes in the real-time run.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from avdm_common.mavwire import MemoryEndpoint, MemoryLink, Wire
from avdm_uav.companion import CentreCrop, Companion, OffboardPilot
from avdm_uav.control import Command, Phase, TerrainFollower, level_command
from avdm_uav.detectors import get_detector
from avdm_uav.link.flight import MavlinkFlightLink
from avdm_uav.link.session import OffboardSession, SessionConfig, State
from avdm_uav.model import Estimate
from avdm_uav.recording import FlightRecording
from sim_bridge.autopilot import InnerController
from sim_bridge.camera import Camera
from sim_bridge.jsbsim_vehicle import JSBSimVehicle, VehicleState
from sim_bridge.mavlink_vehicle import EndpointConfig, Personality, VehicleEndpoint
from sim_bridge.scenario import Scenario
from sim_bridge.terrain import Terrain
from sim_bridge.textures import GroundTexture

RAD_TO_DEG = 180.0 / math.pi
ORACLE = "oracle"


class SimWorld:
    """Vehicle, autopilot, terrain and camera: everything on the simulator's side.

    ``lift`` gives the motors' lift for a state and a loop step; by default the autopilot's
    loops (a MAVLink endpoint passes its own, which is 0 while disarmed).
    """

    def __init__(
        self, scenario: Scenario, lift: Callable[[VehicleState, float], float] | None = None, on_ground: bool = False
    ) -> None:
        c = scenario.config
        seeds = scenario.seeds
        self.scenario = scenario
        self.terrain = Terrain(c.terrain, seed=seeds.terrain, base_dir=scenario.base_dir)
        self.texture = GroundTexture(c.texture, seed=seeds.texture, base_dir=scenario.base_dir)
        self.camera = Camera(c.camera, self.terrain, self.texture, seed=seeds.noise)
        x0 = scenario.start_x_m
        if on_ground:  # landed: at rest on the skids, not moving
            self.vehicle = JSBSimVehicle(c.vehicle, self.terrain.height_m, x0_m=x0, landed=True)
            alt0 = float(self.terrain.height_m(x0)) + self.vehicle.rest_agl_m
        else:
            alt0 = float(self.terrain.height_m(x0)) + c.start_agl_m
            self.vehicle = JSBSimVehicle(c.vehicle, self.terrain.height_m, x0_m=x0, altitude0_m=alt0)
        self.autopilot = InnerController(c.autopilot, c.vehicle.mass_kg, c.vehicle.gravity_m_s2)
        self.autopilot.hold(alt0)  # airborne in Hold until the companion takes over
        self.steps_per_frame = round(c.physics_rate_hz / c.camera.frame_rate_hz)
        self.dt_s = 1.0 / c.physics_rate_hz
        self.steps_per_loop = max(1, round(c.physics_rate_hz / c.autopilot.rate_hz))  # the inner loop's rate
        self.lift_n = self.autopilot.weight_n
        self.state: VehicleState = self.vehicle.state
        self._lift = lift if lift is not None else self._autopilot_lift
        self._cruise_m_s = c.vehicle.forward_speed_m_s
        self._step = 0

    def _autopilot_lift(self, s: VehicleState, dt_s: float) -> float:
        return self.autopilot.lift_n(s.altitude_m, s.vz_up_m_s, dt_s)

    def advance_frame(self) -> VehicleState:
        """Physics up to the next frame time; the autopilot's loop runs at its own rate.

        On the ground the forward-speed hold is set to 0, standing in for the friction the
        skids do not model (a landed vehicle stays where it is); in the air it cruises.
        """
        veh, lift = self.vehicle, self._lift
        loop_dt = self.steps_per_loop * self.dt_s
        s = self.state
        veh.set_forward_speed_m_s(0.0 if s.ground_contact else self._cruise_m_s)  # a no-op in flight
        for _ in range(self.steps_per_frame):
            if self._step % self.steps_per_loop == 0:
                self.lift_n = lift(s, loop_dt)
            s = veh.step(self.lift_n)
            self._step += 1
        self.state = s
        return s

    def render(self, frame_index: int) -> np.ndarray:
        s = self.state
        return self.camera.render(s.x_m, 0.0, s.altitude_m, frame_index)

    def true_omega_deg_s(self) -> float:
        """The ventral angular velocity straight down: forward speed over height above ground."""
        s = self.state
        return s.vx_m_s / s.agl_m * RAD_TO_DEG if s.agl_m > 0 else math.inf


class OracleDetector:
    """An 'estimate' that is the truth, for the baseline that regulates the true v/h."""

    name = ORACLE

    def __init__(self, world: SimWorld) -> None:
        self.world = world
        self.shape = (world.scenario.config.camera.rows, world.scenario.config.camera.cols)
        self._i = -1

    def reset(self) -> None:
        self._i = -1

    def step(self, frame: np.ndarray, t_s: float | None = None) -> Estimate:
        self._i += 1
        w = self.world.true_omega_deg_s()
        if not math.isfinite(w):
            return Estimate(math.nan, False, None, math.nan, math.nan, math.nan, t_s, self._i)
        return Estimate(w, True, None, math.nan, math.nan, math.nan, t_s, self._i)


TRACE_COLUMNS = (
    "t_s", "x_m", "altitude_m", "terrain_m", "agl_m", "vz_up_m_s", "vx_m_s", "omega_true_deg_s",
    "omega_est_deg_s", "omega_used_deg_s", "valid", "phase", "climb_sp_m_s", "thrust_sp", "lift_n", "sent",
)  # fmt: skip
PHASE_CODES = {p: i for i, p in enumerate(Phase)}


@dataclass
class FlightResult:
    scenario: Scenario
    detector: str
    trace: dict[str, np.ndarray]
    reasons: list[str | None]
    crashed: bool
    frames: int
    setpoints: int
    omega_set_deg_s: float
    calibrated_at_s: float
    wall_s: float
    aborted: str | None = None
    extra: dict[str, float] = field(default_factory=dict)


def make_companion(name: str | None, scenario: Scenario, world: SimWorld) -> Companion:
    """The companion for a scenario; ``name`` overrides the scenario's detector."""
    c = scenario.config
    name = name or c.companion.detector
    follower = TerrainFollower(c.controller)
    if name == ORACLE:
        return Companion(OracleDetector(world), follower)
    shape = (c.camera.rows, c.camera.cols)
    roi = c.companion.roi_shape(*shape)
    return Companion(get_detector(name, scenario.model, shape=roi), follower, CentreCrop(shape, roi))


@dataclass
class LockstepLinks:
    """The MAVLink of a lockstep flight: the vehicle's and the companion's ends, in memory."""

    endpoint: VehicleEndpoint
    vehicle_port: MemoryEndpoint
    link: MavlinkFlightLink


def make_links(scenario: Scenario, world: SimWorld, personality: Personality, neutral: Command,
               on_message: Callable[[Any, float], None] | None = None) -> LockstepLinks:  # fmt: skip
    c = scenario.config
    endpoint = VehicleEndpoint(EndpointConfig(personality=personality), world.autopilot, world.state)
    mem = MemoryLink(Wire(1, 1), Wire(SessionConfig().system_id, SessionConfig().component_id))
    rate = min(c.setpoint_rate_hz, c.camera.frame_rate_hz)
    session = OffboardSession(SessionConfig(setpoint_rate_hz=rate), c.controller.law, neutral)
    return LockstepLinks(endpoint, mem.a, MavlinkFlightLink(session, mem.b, on_message))


def run_lockstep(
    scenario: Scenario,
    detector: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    recording: FlightRecording | None = None,
    personality: Personality = Personality.PX4,
) -> FlightResult:
    """Fly a scenario in lockstep and return the trace.

    The companion flies exactly as ``avdm-uav fly`` does: its setpoints are MAVLink messages
    (encoded, carried in memory, decoded) to the simulated autopilot's MAVLink personality,
    which must first be put in OFFBOARD; only the transport and the clock differ.
    """
    t_wall = time.perf_counter()
    holder: dict[str, VehicleEndpoint] = {}
    world = SimWorld(scenario, lift=lambda st, dt: holder["ep"].lift_n(st, dt))
    companion = make_companion(detector, scenario, world)
    detector = companion.detector.name
    cfg = scenario.config
    neutral = level_command(cfg.controller.law, cfg.controller.hover_thrust)
    links = make_links(scenario, world, personality, neutral, recording.message if recording else None)
    ep, port = links.endpoint, links.vehicle_port
    holder["ep"] = ep
    sim_now = [0.0]
    if recording is not None:
        links.link.port.tlog = recording.tlog  # the companion's side: what it sent and what it received
        base_s = time.time()
        recording.clock_s = lambda: base_s + sim_now[0]  # log times: the simulation's clock from a wall-clock start
    pilot = OffboardPilot(companion, links.link, neutral, recording.event if recording else None)
    n = scenario.frames
    table = np.full((n, len(TRACE_COLUMNS)), np.nan)
    reasons: list[str | None] = []
    crashed = False
    frames = 0
    frame_dt = 1.0 / cfg.camera.frame_rate_hz
    for k in range(n):
        s = world.advance_frame()
        t = (k + 1) * frame_dt
        sim_now[0] = t
        for m in ep.tick(t, s):
            port.send(m)
        frame = world.render(k)
        est, cmd, sent = pilot.on_frame(frame, t, t)
        for m in port.poll():
            for r in ep.handle(m, t, s):
                port.send(r)
        frames += 1
        if recording is not None:
            recording.frame(k, t, frame, est, cmd, sent)
        table[k] = (t, s.x_m, s.altitude_m, s.terrain_m, s.agl_m, s.vz_up_m_s, s.vx_m_s, world.true_omega_deg_s(),
                    est.omega_deg_s, cmd.omega_deg_s, float(est.valid), PHASE_CODES[cmd.phase], cmd.climb_rate_m_s,
                    cmd.thrust_norm, world.lift_n, float(sent))  # fmt: skip
        reasons.append(None if est.reason is None else str(est.reason))
        if s.agl_m <= cfg.crash_agl_m or s.ground_contact:
            crashed = True
            break
        if cmd.phase is Phase.ABORTED or links.link.state is State.FAILED:
            break
        if progress is not None and k % 200 == 0:
            progress(k, n)
    if progress is not None:
        progress(n, n)
    trace = {name: table[:frames, j].copy() for j, name in enumerate(TRACE_COLUMNS)}
    f = companion.follower
    aborted = None
    if f.phase is Phase.ABORTED:
        aborted = "calibration found no valid estimate"
    elif links.link.state is State.FAILED:
        aborted = f"MAVLink: {links.link.reason}"
    elif not links.link.active:
        aborted = "the vehicle never entered OFFBOARD"
    return FlightResult(
        scenario=scenario,
        detector=detector,
        trace=trace,
        reasons=reasons,
        crashed=crashed,
        frames=frames,
        setpoints=links.link.setpoints_sent,
        omega_set_deg_s=f.omega_set_deg_s,
        calibrated_at_s=f.calibrated_at_s,
        wall_s=time.perf_counter() - t_wall,
        aborted=aborted,
        extra={"offboard_at_s": links.link.activated_at_s, "setpoints_applied": float(ep.setpoints_applied)},
    )
