"""A SITL scenario, the vehicle's side of it: the world, the vehicle, its autopilot and camera.

One YAML file (``configs/scenarios/*.yaml``), loaded once into frozen dataclasses; unknown
keys and bad values stop the run before it flies, naming the key. File paths in a scenario
(a terrain CSV, a texture image) are relative to the scenario file.

The same file carries the companion's settings (``model``, ``setpoint_rate_hz``,
``companion``, ``controller``: ``COMPANION_KEYS``). They are the companion's business:
``avdm_uav.settings.load_settings`` reads and checks them, without this module; the
simulator leaves them alone, so the vehicle process never loads the companion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from avdm_common.configio import build, load_yaml, require
from avdm_common.errors import ConfigError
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
    physics_rate_hz: float = 1000.0  # JSBSim's fixed step
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    autopilot: AutopilotConfig = field(default_factory=AutopilotConfig)
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    texture: TextureConfig = field(default_factory=TextureConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)

    def __post_init__(self) -> None:
        require(self.duration_s > 0 and math.isfinite(self.duration_s), "duration_s", f"must be > 0, got {self.duration_s}")
        require(self.start_agl_m > self.crash_agl_m, "start_agl_m", "must be above crash_agl_m")
        require(self.start_jitter_m >= 0, "start_jitter_m", "must be >= 0")
        require(self.crash_agl_m >= 0, "crash_agl_m", "must be >= 0")
        require(self.physics_rate_hz > 0, "physics_rate_hz", "must be > 0")
        steps = self.physics_rate_hz / self.camera.frame_rate_hz
        require(abs(steps - round(steps)) < 1e-9 and round(steps) >= 1, "camera.frame_rate_hz",
                f"must divide physics_rate_hz ({self.physics_rate_hz} Hz) into whole steps")  # fmt: skip
        require(abs(self.vehicle.dt_s * self.physics_rate_hz - 1.0) < 1e-9, "vehicle.dt_s", "must be 1 / physics_rate_hz")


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


COMPANION_KEYS = frozenset({"model", "setpoint_rate_hz", "companion", "controller"})  # read by the companion


@dataclass(frozen=True)
class Scenario:
    """A loaded scenario: its config and its folder."""

    config: ScenarioConfig
    path: Path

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


def load_scenario(path: str | Path, seed: int | None = None, duration_s: float | None = None) -> Scenario:
    """Load and check a scenario; ``seed`` and ``duration_s`` override the file's."""
    p = Path(path).resolve()
    data = load_yaml(p)
    if seed is not None:
        data["seed"] = seed
    if duration_s is not None:
        data["duration_s"] = duration_s
    data.setdefault("name", p.stem)
    world = {k: v for k, v in data.items() if k not in COMPANION_KEYS}
    try:
        config = build(ScenarioConfig, world)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None
    return Scenario(config=config, path=p)
