"""The simulated world: vehicle dynamics, terrain, ground texture and the downward camera.

``SimWorld.step(motors)`` advances the physics to the next camera frame and renders it:
``state, frame = world.step(motors)``. ``motors`` is whatever turns the vehicle's state into
lift at the autopilot's loop rate (the MAVLink personality, which gates the autopilot's
inner loops by the arming state); the world holds no reference to it, so nothing ties the
world and the autopilot together but that argument.

Timing: frame ``k`` (0, 1, 2, ...) is rendered at ``t = (k + 1) / frame_rate_hz`` after
``physics_rate_hz / frame_rate_hz`` fixed physics steps; the autopilot's loop runs every
``physics_rate_hz / autopilot.rate_hz`` steps and its lift is held in between.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from sim_bridge.autopilot import InnerController
from sim_bridge.camera import Camera
from sim_bridge.jsbsim_vehicle import JSBSimVehicle, VehicleState
from sim_bridge.scenario import Scenario
from sim_bridge.terrain import Terrain
from sim_bridge.textures import GroundTexture

RAD_TO_DEG = 180.0 / math.pi


class Motors(Protocol):
    def lift_n(self, state: VehicleState, dt_s: float) -> float:
        """The lift (N, up) to hold over the next loop period of ``dt_s`` seconds."""
        ...


class SimWorld:
    """Vehicle, terrain and camera, with the autopilot's inner loops the vehicle carries.

    ``on_ground``: start landed, at rest on the skids; else airborne at the scenario's start
    height with the autopilot holding it (Hold) until told otherwise.
    """

    def __init__(self, scenario: Scenario, on_ground: bool = False) -> None:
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
        self.frame_dt_s = 1.0 / c.camera.frame_rate_hz
        self.steps_per_loop = max(1, round(c.physics_rate_hz / c.autopilot.rate_hz))  # the inner loop's rate
        self.lift_n = self.autopilot.weight_n
        self.state: VehicleState = self.vehicle.state
        self.frames = 0  # frames rendered so far (the next frame's index)
        self._cruise_m_s = c.vehicle.forward_speed_m_s
        self._step = 0

    @property
    def t_s(self) -> float:
        """The time of the last frame (0 before the first)."""
        return self.frames * self.frame_dt_s

    def step(self, motors: Motors) -> tuple[VehicleState, NDArray[np.uint8]]:
        """Physics up to the next frame's time, then that frame, rendered.

        On the ground the forward-speed hold is set to 0, standing in for the friction the
        skids do not model (a landed vehicle stays where it is); in the air it cruises.
        """
        veh = self.vehicle
        loop_dt = self.steps_per_loop * self.dt_s
        s = self.state
        veh.set_forward_speed_m_s(0.0 if s.ground_contact else self._cruise_m_s)  # a no-op in flight
        for _ in range(self.steps_per_frame):
            if self._step % self.steps_per_loop == 0:
                self.lift_n = motors.lift_n(s, loop_dt)
            s = veh.step(self.lift_n)
            self._step += 1
        self.state = s
        frame = self.camera.render(s.x_m, 0.0, s.altitude_m, self.frames)
        self.frames += 1
        return s, frame

    def true_omega_deg_s(self) -> float:
        """The ventral angular velocity straight down: forward speed over height above ground."""
        s = self.state
        return s.vx_m_s / s.agl_m * RAD_TO_DEG if s.agl_m > 0 else math.inf
