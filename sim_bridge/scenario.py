"""A SITL scenario: the world, the vehicle, its camera, and the companion's settings.

One YAML file (``configs/scenarios/*.yaml``), loaded once into frozen dataclasses; unknown
keys and bad values stop the run before it flies, naming the key. File paths in a scenario
(the model config, a terrain CSV, a texture image) are relative to the scenario file.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from avdm_common.configio import build, load_yaml, require
from avdm_common.errors import ConfigError
from avdm_uav.companion import CompanionConfig
from avdm_uav.control import ControllerConfig
from avdm_uav.model import AVDM, AVDMConfig
from sim_bridge.autopilot import AutopilotConfig
from sim_bridge.camera import CameraConfig
from sim_bridge.jsbsim_vehicle import VehicleConfig
from sim_bridge.terrain import TerrainConfig
from sim_bridge.textures import TextureConfig


@dataclass(frozen=True)
class ScenarioConfig:
    name: str = "scenario"
    seed: int = 0  # varies the terrain, the texture's phase, the start position and the sensor noise
    duration_s: float = 60.0  # flight time, calibration included
    start_agl_m: float = 0.75  # initial height above the ground
    start_x_m: float = 0.0  # nominal start position along the track
    start_jitter_m: float = 0.5  # the seed moves the start by up to this much either way
    crash_agl_m: float = 0.02  # at or below this height above ground the run ends as crashed
    setpoint_rate_hz: float = 20.0  # how often the companion sends setpoints (at most one per frame)
    physics_rate_hz: float = 1000.0  # JSBSim's fixed step
    model: Path = Path("../avdm.yaml")  # the AVDM config, relative to this file
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    autopilot: AutopilotConfig = field(default_factory=AutopilotConfig)
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    texture: TextureConfig = field(default_factory=TextureConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    companion: CompanionConfig = field(default_factory=CompanionConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)

    def __post_init__(self) -> None:
        require(self.duration_s > 0 and math.isfinite(self.duration_s), "duration_s", f"must be > 0, got {self.duration_s}")
        require(self.start_agl_m > self.crash_agl_m, "start_agl_m", "must be above crash_agl_m")
        require(self.start_jitter_m >= 0, "start_jitter_m", "must be >= 0")
        require(self.crash_agl_m >= 0, "crash_agl_m", "must be >= 0")
        require(self.setpoint_rate_hz > 0, "setpoint_rate_hz", "must be > 0")
        require(self.physics_rate_hz > 0, "physics_rate_hz", "must be > 0")
        steps = self.physics_rate_hz / self.camera.frame_rate_hz
        require(abs(steps - round(steps)) < 1e-9 and round(steps) >= 1, "camera.frame_rate_hz",
                f"must divide physics_rate_hz ({self.physics_rate_hz} Hz) into whole steps")  # fmt: skip
        require(abs(self.vehicle.dt_s * self.physics_rate_hz - 1.0) < 1e-9, "vehicle.dt_s", "must be 1 / physics_rate_hz")
        self.companion.roi_shape(self.camera.rows, self.camera.cols)  # the ROI must fit the camera


@dataclass(frozen=True)
class Seeds:
    """Independent seeds for each seeded part, all derived from the scenario seed."""

    terrain: int
    texture: int
    start: int
    noise: int

    @staticmethod
    def from_seed(seed: int) -> Seeds:
        children = np.random.SeedSequence(seed).spawn(4)
        ints = [int(c.generate_state(1)[0]) for c in children]
        return Seeds(*ints)


@dataclass(frozen=True)
class Scenario:
    """A loaded scenario: its config, its folder, and the model config it names."""

    config: ScenarioConfig
    path: Path
    model: AVDMConfig

    @property
    def base_dir(self) -> Path:
        return self.path.parent

    @property
    def seeds(self) -> Seeds:
        return Seeds.from_seed(self.config.seed)

    @property
    def start_x_m(self) -> float:
        c = self.config
        rng = np.random.default_rng(self.seeds.start)
        return c.start_x_m + float(rng.uniform(-c.start_jitter_m, c.start_jitter_m))

    @property
    def frames(self) -> int:
        return round(self.config.duration_s * self.config.camera.frame_rate_hz)


def _inherit(data: dict[str, Any]) -> dict[str, Any]:
    """The controller knows the vehicle it flies: mass, g and hover thrust default to the
    vehicle's and the autopilot's; set explicitly, they must agree."""
    data = dict(data)
    ctrl = dict(data.get("controller") or {})
    vehicle = data.get("vehicle") or {}
    autopilot = data.get("autopilot") or {}
    defaults = {
        "mass_kg": vehicle.get("mass_kg", VehicleConfig().mass_kg),
        "gravity_m_s2": vehicle.get("gravity_m_s2", VehicleConfig().gravity_m_s2),
        "hover_thrust": autopilot.get("hover_thrust", AutopilotConfig().hover_thrust),
    }
    for key, value in defaults.items():
        ctrl.setdefault(key, value)
    if isinstance(data.get("controller"), dict) or ctrl:
        data["controller"] = ctrl
    return data


def load_scenario(path: str | Path, seed: int | None = None, duration_s: float | None = None) -> Scenario:
    """Load and check a scenario; ``seed`` and ``duration_s`` override the file's."""
    p = Path(path).resolve()
    data = load_yaml(p)
    if seed is not None:
        data["seed"] = seed
    if duration_s is not None:
        data["duration_s"] = duration_s
    data.setdefault("name", p.stem)
    try:
        config = build(ScenarioConfig, _inherit(data))
        c = config.controller
        for key, want in (("mass_kg", config.vehicle.mass_kg), ("gravity_m_s2", config.vehicle.gravity_m_s2),
                          ("hover_thrust", config.autopilot.hover_thrust)):  # fmt: skip
            require(getattr(c, key) == want, f"controller.{key}", f"must match the vehicle's ({want}), got {getattr(c, key)}")
        model_path = config.model if config.model.is_absolute() else p.parent / config.model
        if not model_path.is_file():
            raise ConfigError(f"model: file not found: {model_path}")
        model = AVDMConfig.from_yaml(model_path)
        # One source of truth: the model sees through the scenario's camera (its ROI).
        cam = config.camera
        rows, cols = config.companion.roi_shape(cam.rows, cam.cols)
        model = model.with_camera(cam.effective_pixel_pitch_deg, cam.frame_rate_hz, rows, cols)
        AVDM(model)  # a decoder fitted for another camera stops the run here, before it flies
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None
    return Scenario(config=config, path=p, model=model)


def replace_controller(scenario: Scenario, **changes: Any) -> Scenario:
    """The same scenario with some controller settings changed (for sweeps and tests)."""
    cfg = dataclasses.replace(scenario.config, controller=dataclasses.replace(scenario.config.controller, **changes))
    return dataclasses.replace(scenario, config=cfg)
