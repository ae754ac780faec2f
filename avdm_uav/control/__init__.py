"""Terrain following by constant angular velocity: the controller that turns estimates into
vertical setpoints. Pure: no JSBSim, no sockets, no clocks."""

from __future__ import annotations

from avdm_uav.control.config import CalibrationConfig, ControlLaw, ControllerConfig, KalmanConfig
from avdm_uav.control.follower import Command, Phase, TerrainFollower, level_command

__all__ = [
    "CalibrationConfig",
    "Command",
    "ControlLaw",
    "ControllerConfig",
    "KalmanConfig",
    "Phase",
    "TerrainFollower",
    "level_command",
]
