"""The simulated world: the multirotor's dynamics, its flight controller, terrain, ground
texture, wind and the downward camera.

``SimWorld.step(motors)`` advances the physics to the next camera frame and renders it:
``state, frame = world.step(motors)``. ``motors`` is whatever turns the vehicle's state into
rotor commands at the autopilot's loop rate (the MAVLink personality, which gates the
flight controller by the arming state); the world holds no reference to it, so nothing ties
the world and the autopilot together but that argument.

Timing: frame ``k`` (0, 1, 2, ...) is taken at ``t = (k + 1) / frame_rate_hz`` after
``physics_rate_hz / frame_rate_hz`` fixed physics steps; the autopilot's loop runs every
``physics_rate_hz / autopilot.rate_hz`` steps and its command is held in between. The
camera sees the ground from the vehicle's position and attitude at that instant (a camera
fixed to the body pitches and rolls with it; ``camera.mount: gimbal`` keeps it level).
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from sim_bridge.camera import Camera
from sim_bridge.flight_control import FlightController
from sim_bridge.jsbsim_vehicle import JSBSimMultirotor
from sim_bridge.rigid_body import Actuators, VehicleState
from sim_bridge.scenario import Scenario
from sim_bridge.terrain import Terrain
from sim_bridge.textures import GroundTexture

RAD_TO_DEG = 180.0 / math.pi


class Motors(Protocol):
    def actuate(self, state: VehicleState, dt_s: float) -> Actuators:
        """The rotor command to hold over the next loop period of ``dt_s`` seconds."""
        ...


class SimWorld:
    """Vehicle, terrain, wind and camera, with the flight controller the vehicle carries.

    ``on_ground``: start landed, at rest on the skids; else hovering at the scenario's start
    height, level and facing north (along the track), with the controller holding it (Hold)
    until told otherwise: nothing moves it forward but the setpoints it obeys.
    """

    def __init__(self, scenario: Scenario, on_ground: bool = False) -> None:
        c = scenario.config
        seeds = scenario.seeds
        self.scenario = scenario
        self.terrain = Terrain(c.terrain, seed=seeds.terrain, base_dir=scenario.base_dir)
        self.texture = GroundTexture(c.texture, seed=seeds.texture, base_dir=scenario.base_dir)
        self.camera = Camera(c.camera, self.terrain, self.texture, seed=seeds.noise)
        x0 = scenario.start_x_m
        h = self.terrain.height_m
        if on_ground:  # landed: at rest on the skids, not moving
            self.vehicle = JSBSimMultirotor(c.vehicle, h, wind=c.wind, seed=seeds.wind, x0_m=x0, landed=True)
        else:
            alt0 = float(h(x0)) + c.start_agl_m
            self.vehicle = JSBSimMultirotor(c.vehicle, h, wind=c.wind, seed=seeds.wind, x0_m=x0, altitude0_m=alt0)
        self.controller = FlightController(c.autopilot, armed=not on_ground)  # in Hold until the companion takes over
        self.steps_per_frame = round(c.physics_rate_hz / c.camera.frame_rate_hz)
        self.dt_s = 1.0 / c.physics_rate_hz
        self.frame_dt_s = 1.0 / c.camera.frame_rate_hz
        self.steps_per_loop = max(1, round(c.physics_rate_hz / c.autopilot.rate_hz))  # the controller's rate
        self.state: VehicleState = self.vehicle.state
        self.actuators = Actuators(self.state.thrust_n)  # the command held until the controller's next step
        self.frames = 0  # frames rendered so far (the next frame's index)
        self._step = 0

    @property
    def t_s(self) -> float:
        """The time of the last frame (0 before the first)."""
        return self.frames * self.frame_dt_s

    def step(self, motors: Motors) -> tuple[VehicleState, NDArray[np.uint8]]:
        """Physics up to the next frame's time, then that frame, rendered from the vehicle's
        position and attitude."""
        veh = self.vehicle
        loop_dt = self.steps_per_loop * self.dt_s
        s = self.state
        act = self.actuators
        loop, last = self.steps_per_loop, self.steps_per_frame - 1
        for k in range(self.steps_per_frame):
            if self._step % loop == 0:
                act = motors.actuate(s, loop_dt)
            self._step += 1
            if k == last or self._step % loop == 0:  # the state is read where it is used: the
                s = veh.step(act)  # autopilot's next loop and the frame
            else:
                veh.step_unread(act)
        self.actuators = act
        self.state = s
        frame = self.camera.render(s.x_m, s.y_m, s.altitude_m, self.frames, s.pitch_rad, s.roll_rad)
        self.frames += 1
        return s, frame

    @property
    def lift_n(self) -> float:
        """The rotors' actual collective thrust now (N)."""
        return self.state.thrust_n

    def true_omega_deg_s(self) -> float:
        """The ventral angular velocity straight down: the speed along the track over the height above ground."""
        s = self.state
        return s.vx_m_s / s.agl_m * RAD_TO_DEG if s.agl_m > 0 else math.inf
