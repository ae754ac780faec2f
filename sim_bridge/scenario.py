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

import enum
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from avdm_common.configio import build, load_yaml, require
from avdm_common.errors import ConfigError
from sim_bridge.camera import CameraConfig
from sim_bridge.estimator import EstimatorConfig
from sim_bridge.flight_control import MulticopterConfig
from sim_bridge.jsbsim_vehicle import MultirotorConfig, WindConfig
from sim_bridge.terrain import TerrainConfig
from sim_bridge.textures import TextureConfig

MAX_DURATION_S = 3600.0  # the truth table is sized for the whole run (25 float64 a frame: 144 MB at 200 Hz for an hour)
MAX_START_AGL_M = 1000.0  # the camera looks at the ground: a start far above it is a typo


def _number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


class FaultKind(enum.StrEnum):
    """What a camera fault does (``faults:``; ``sim_bridge.simvehicle.CameraFaults`` applies them)."""

    STALL = "stall"  # no frame from at_s for for_s (null: to the end); the stream stays open, the world flies on
    NAN_STAMP = "nan-stamp"  # one frame stamped NaN
    STAMP_AHEAD = "stamp-ahead"  # one frame stamped by_s seconds ahead
    CLOCK_STEP = "clock-step"  # every frame from at_s on stamped by_s seconds off (< 0: the clock stepped back)
    RESTART = "restart"  # the camera's clock and frame numbers start again from 0 at at_s
    WRONG_SHAPE = "wrong-shape"  # one frame of rows x cols pixels (null: half the camera's)
    FREEZE = "freeze"  # from at_s for for_s (null: to the end) new stamps, the same pixels: a frozen sensor
    DROP = "drop"  # from at_s for for_s (null: to the end) one frame in `every` lost (a busy USB bus): its number skipped


MAX_FAULT_BY_S = 1e6  # a clock 11 days off is as broken as any; more is a typo


@dataclass(frozen=True)
class CameraFault:
    """One camera fault, by the simulation's clock: it hits the frames exposed at or after
    ``at_s`` (a one-frame fault: the first such frame handed over, not one lost in a stall)."""

    kind: FaultKind
    at_s: float  # simulation time it starts, s
    for_s: float | None = None  # stall, freeze: how long, s (null: to the end of the run)
    by_s: float | None = None  # stamp-ahead, clock-step: seconds added to the frame's time (stamp-ahead > 0)
    rows: int | None = None  # wrong-shape: the frame's size (null: half the camera's)
    cols: int | None = None
    every: int | None = None  # drop: one frame in this many is lost (the first one at at_s)

    def __post_init__(self) -> None:
        k = self.kind
        require(_number(self.at_s) and self.at_s >= 0, "at_s", f"must be a time >= 0 s, got {self.at_s!r}")
        timed = k in (FaultKind.STALL, FaultKind.FREEZE, FaultKind.DROP)
        require(self.for_s is None or (timed and _number(self.for_s) and self.for_s > 0), "for_s",
                f"is a duration > 0 s (or null: to the end) for stall, freeze and drop only, got {self.for_s!r} for {k}")  # fmt: skip
        e = self.every
        require((e is not None) == (k is FaultKind.DROP), "every", f"is needed by drop, and only by it ({k})")
        require(e is None or (isinstance(e, int) and not isinstance(e, bool) and 2 <= e <= 1000), "every",
                f"must be a whole number of frames in 2..1000 (one in every that many is lost), got {e!r}")  # fmt: skip
        shifted = k in (FaultKind.STAMP_AHEAD, FaultKind.CLOCK_STEP)
        require((self.by_s is not None) == shifted, "by_s", f"is needed by stamp-ahead and clock-step, and only by them ({k})")
        if self.by_s is not None:
            require(_number(self.by_s) and self.by_s != 0 and abs(self.by_s) <= MAX_FAULT_BY_S, "by_s",
                    f"must be a non-zero number of seconds within {MAX_FAULT_BY_S:g}, got {self.by_s!r}")  # fmt: skip
            require(k is not FaultKind.STAMP_AHEAD or self.by_s > 0, "by_s", "must be > 0 for stamp-ahead (ahead, not back)")
        for key in ("rows", "cols"):
            v = getattr(self, key)
            require(v is None or (k is FaultKind.WRONG_SHAPE and 0 < v <= 4096), key,
                    f"is a size in 1..4096 pixels for wrong-shape only, got {v!r} for {k}")  # fmt: skip


@dataclass(frozen=True)
class ScenarioConfig:
    name: str = "scenario"
    seed: int = 0  # varies the terrain, the texture's phase, the start position and the sensor noise
    duration_s: float = 60.0  # flight time, calibration included
    start_agl_m: float = 0.75  # initial height above the ground (in the air, armed, in Hold)
    start_landed: bool = False  # true: start at rest on the ground, disarmed, in Hold (start_agl_m unused)
    start_x_m: float = 0.0  # nominal start position along the track
    start_jitter_m: float = 0.5  # the seed moves the start by up to this much either way
    crash_agl_m: float = 0.02  # at or below this height above ground the run ends as crashed
    physics_rate_hz: float = 1000.0  # JSBSim's fixed step
    frame_latency_s: float = 0.0  # exposure to delivery of a frame (a USB or CSI camera: tens of ms)
    frame_jitter_s: float = 0.0  # ... plus up to this much more, seeded, frames kept in order
    vehicle: MultirotorConfig = field(default_factory=MultirotorConfig)
    autopilot: MulticopterConfig = field(default_factory=MulticopterConfig)
    wind: WindConfig = field(default_factory=WindConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)  # the autopilot's state estimate's errors (none: truth)
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    texture: TextureConfig = field(default_factory=TextureConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    faults: tuple[CameraFault, ...] = ()  # camera faults to fly through (none: a healthy camera)

    def __post_init__(self) -> None:
        require(_number(self.duration_s) and 0 < self.duration_s <= MAX_DURATION_S, "duration_s",
                f"must be in (0, {MAX_DURATION_S:g}] s, got {self.duration_s!r}")  # fmt: skip
        require(_number(self.start_agl_m) and self.crash_agl_m < self.start_agl_m <= MAX_START_AGL_M, "start_agl_m",
                f"must be above crash_agl_m ({self.crash_agl_m:g}) and at most {MAX_START_AGL_M:g} m, got {self.start_agl_m!r}")  # fmt: skip
        require(isinstance(self.start_landed, bool), "start_landed", f"must be true or false, got {self.start_landed!r}")
        require(self.start_jitter_m >= 0, "start_jitter_m", "must be >= 0")
        require(self.crash_agl_m >= 0, "crash_agl_m", "must be >= 0")
        require(self.physics_rate_hz > 0, "physics_rate_hz", "must be > 0")
        steps = self.physics_rate_hz / self.camera.frame_rate_hz
        require(abs(steps - round(steps)) < 1e-9 and round(steps) >= 1, "camera.frame_rate_hz",
                f"must divide physics_rate_hz ({self.physics_rate_hz} Hz) into whole steps")  # fmt: skip
        require(abs(self.vehicle.dt_s * self.physics_rate_hz - 1.0) < 1e-9, "vehicle.dt_s", "must be 1 / physics_rate_hz")
        loop = self.physics_rate_hz / self.autopilot.rate_hz
        require(abs(loop - round(loop)) < 1e-9 and round(loop) >= 1, "autopilot.rate_hz",
                f"must divide physics_rate_hz ({self.physics_rate_hz} Hz) into whole steps")  # fmt: skip
        for key in ("frame_latency_s", "frame_jitter_s"):
            v = getattr(self, key)
            require(math.isfinite(v) and 0.0 <= v <= 1.0, key, f"must be in [0, 1] s, got {v}")
        for i, fault in enumerate(self.faults):
            cam = self.camera
            shape = (fault.rows or max(1, cam.rows // 2), fault.cols or max(1, cam.cols // 2))
            require(fault.kind is not FaultKind.WRONG_SHAPE or shape != (cam.rows, cam.cols), f"faults[{i}]",
                    f"a wrong-shape frame of {shape[0]} x {shape[1]} pixels is the camera's own size")  # fmt: skip
        v, a = self.vehicle, self.autopilot  # the autopilot flies this vehicle: its physical parameters are the vehicle's
        for key, want in (("mass_kg", v.mass_kg), ("gravity_m_s2", v.gravity_m_s2), ("max_thrust_n", v.max_thrust_n),
                          ("max_moment_roll_n_m", v.max_roll_moment_n_m), ("max_moment_pitch_n_m", v.max_pitch_moment_n_m),
                          ("max_moment_yaw_n_m", v.max_yaw_moment_n_m)):  # fmt: skip
            require(math.isclose(getattr(a, key), want, rel_tol=1e-9), f"autopilot.{key}", f"must match the vehicle's ({want:g})")


@dataclass(frozen=True)
class Seeds:
    """Independent seeds for each seeded part, all derived from the scenario seed."""

    terrain: int
    texture: int
    start: int
    noise: int
    wind: int  # JSBSim's turbulence and the gusts (< 2^31)
    latency: int  # the frames' delivery jitter
    estimator: int  # the autopilot's estimate's errors

    @staticmethod
    def from_seed(seed: int) -> Seeds:
        children = np.random.SeedSequence(seed).spawn(7)  # child i is the same whatever the count: old seeds keep
        ints = [int(c.generate_state(1)[0]) for c in children]
        ints[4] %= 2**31
        return Seeds(*ints)


# read by the companion
COMPANION_KEYS = frozenset({"model", "setpoint_rate_hz", "companion", "controller", "confidence", "supervisor"})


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


def _inherit(data: dict[str, Any]) -> dict[str, Any]:
    """The autopilot flies the scenario's vehicle: its mass, g, maximum thrust and moments
    default to the vehicle's (set, they must agree), and MPC_THR_HOVER to the vehicle's true
    hover thrust (set, it may be mistuned, as on a real drone)."""
    vehicle_data = data.get("vehicle") or {}
    if not isinstance(vehicle_data, dict):
        return data  # build() names the key
    try:
        v = build(MultirotorConfig, vehicle_data)
    except ConfigError as exc:
        raise ConfigError(f"vehicle.{exc}") from None
    ap = dict(data.get("autopilot") or {})
    for key, value in (("mass_kg", v.mass_kg), ("gravity_m_s2", v.gravity_m_s2), ("max_thrust_n", v.max_thrust_n),
                       ("max_moment_roll_n_m", v.max_roll_moment_n_m), ("max_moment_pitch_n_m", v.max_pitch_moment_n_m),
                       ("max_moment_yaw_n_m", v.max_yaw_moment_n_m), ("mpc_thr_hover", v.hover_thrust)):  # fmt: skip
        ap.setdefault(key, value)
    return {**data, "autopilot": ap}


def load_scenario(path: str | Path, seed: int | None = None, duration_s: float | None = None) -> Scenario:
    """Load and check a scenario; ``seed`` and ``duration_s`` override the file's."""
    p = Path(path).resolve()
    data = load_yaml(p)
    if seed is not None:
        data["seed"] = seed
    if duration_s is not None:
        data["duration_s"] = duration_s
    data.setdefault("name", p.stem)
    world = _inherit({k: v for k, v in data.items() if k not in COMPANION_KEYS})
    try:
        config = build(ScenarioConfig, world)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None
    return Scenario(config=config, path=p)
