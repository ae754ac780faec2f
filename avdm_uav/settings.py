"""The companion's settings for a flight: the camera it looks through, the model, the
region of interest, the controller and the setpoint rate.

Loaded from a companion file (``configs/companion.yaml``) or from a SITL scenario file, whose
``model``, ``setpoint_rate_hz``, ``companion`` and ``controller`` sections are the same thing
and whose ``camera`` section gives the geometry. A scenario is read here without the
simulator (no ``sim_bridge``, no JSBSim): its vehicle's sections are the simulator's to check;
only the mass, gravity and hover thrust the controller must agree with are read from them.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from avdm_common.camera import CameraGeometry, geometry_from_section
from avdm_common.configio import build, load_yaml, require
from avdm_common.errors import ConfigError
from avdm_uav.camera_sources import MAX_IMAGE_PIXELS
from avdm_uav.companion import CompanionConfig
from avdm_uav.confidence import ConfidenceConfig
from avdm_uav.control import ControllerConfig
from avdm_uav.model import AVDM, AVDMConfig
from avdm_uav.supervisor import SupervisorConfig

__all__ = ["SCENARIO_KEYS", "CameraGeometry", "CompanionSettings", "Loaded", "load_settings", "replace_controller"]

SCENARIO_KEYS = {"vehicle", "terrain", "texture", "autopilot", "physics_rate_hz", "start_agl_m"}
COMPANION_KEYS = (
    "model",
    "setpoint_rate_hz",
    "companion",
    "controller",
    "confidence",
    "supervisor",
)  # what a scenario holds for the companion
SCENARIO_MODEL = Path("../avdm.yaml")  # a scenario's default model, relative to the scenario file
MAX_SETPOINT_RATE_HZ = 1000.0  # more than any autopilot takes (PX4 offboard wants >= 2 Hz; 50 Hz is plenty)
MAX_FRAME_RATE_HZ = 10_000.0  # a faster camera would be a typo: the model's arrays scale with frames per window


@dataclass(frozen=True)
class CompanionSettings:
    model: Path = Path("avdm.yaml")  # the AVDM config, relative to this file
    camera: CameraGeometry = field(default_factory=CameraGeometry)
    companion: CompanionConfig = field(default_factory=CompanionConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    setpoint_rate_hz: float = 20.0  # at most one setpoint per frame
    confidence: ConfidenceConfig = field(default_factory=ConfidenceConfig)  # texture above the sensor's noise
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)  # frame timeouts, vision lost, the ceiling

    def __post_init__(self) -> None:
        require(
            math.isfinite(self.setpoint_rate_hz) and 0 < self.setpoint_rate_hz <= MAX_SETPOINT_RATE_HZ,
            "setpoint_rate_hz",
            f"must be in (0, {MAX_SETPOINT_RATE_HZ:g}] Hz, got {self.setpoint_rate_hz}",
        )
        cam = self.camera
        require(
            cam.rows * cam.cols <= MAX_IMAGE_PIXELS,
            "camera.rows",
            f"{cam.rows} x {cam.cols} pixels is more than a camera frame can be (at most {MAX_IMAGE_PIXELS / 1e6:.0f} Mpx)",
        )
        require(
            cam.frame_rate_hz <= MAX_FRAME_RATE_HZ,
            "camera.frame_rate_hz",
            f"must be at most {MAX_FRAME_RATE_HZ:g} Hz, got {cam.frame_rate_hz:g}",
        )
        self.companion.roi_shape(self.camera.rows, self.camera.cols)
        require(
            self.companion.optical_flow == "off" or cam.tilt_deg == 0.0,
            "companion.optical_flow",
            f"needs a camera looking straight down (camera.tilt_deg 0, got {cam.tilt_deg:g}): PX4 and ArduPilot "
            "take the flow sensor's axes as the body's",
        )


@dataclass(frozen=True)
class Loaded:
    settings: CompanionSettings
    model: AVDMConfig  # with the camera's (ROI's) pitch, rate and shape
    path: Path

    @property
    def setpoint_rate_hz(self) -> float:
        """The configured rate, at most one per frame."""
        return min(self.settings.setpoint_rate_hz, self.settings.camera.frame_rate_hz)

    @property
    def model_path(self) -> Path:
        m = self.settings.model
        return m if m.is_absolute() else self.path.parent / m


def _controller_of_scenario(data: dict[str, Any]) -> dict[str, Any]:
    """The controller knows the vehicle it flies: mass, g and hover thrust default to the
    scenario's vehicle's and autopilot's; set explicitly, they must agree."""
    ctrl = dict(data.get("controller") or {})
    vehicle, autopilot = data.get("vehicle") or {}, data.get("autopilot") or {}
    default = ControllerConfig()  # the simulator's vehicle defaults are the same (tested)
    hover = autopilot.get("mpc_thr_hover", vehicle.get("hover_thrust", default.hover_thrust))  # what the autopilot assumes
    vehicle_side = {
        "mass_kg": ("vehicle.mass_kg", vehicle.get("mass_kg", default.mass_kg)),
        "gravity_m_s2": ("vehicle.gravity_m_s2", vehicle.get("gravity_m_s2", default.gravity_m_s2)),
        "hover_thrust": ("autopilot.mpc_thr_hover (or vehicle.hover_thrust)", hover),
    }
    for key, (where, value) in vehicle_side.items():
        if key in ctrl:
            require(ctrl[key] == value, f"controller.{key}", f"must match {where} ({value}), got {ctrl[key]}")
        ctrl[key] = value
    return ctrl


def _scenario_settings(data: dict[str, Any]) -> CompanionSettings:
    sections: dict[str, Any] = {k: data[k] for k in COMPANION_KEYS if k in data}
    sections.setdefault("model", str(SCENARIO_MODEL))
    sections["controller"] = _controller_of_scenario(data)
    settings = build(CompanionSettings, sections)
    return dataclasses.replace(settings, camera=geometry_from_section(data.get("camera")))


MODEL_BOUNDS = {"tau_s": 10.0, "window_s": 60.0, "persistence_mu": 100.0}  # upper bounds: past them the model's
# history (frames = seconds x frame rate) or its exp(mu i) overflows


def _check_model_bounds(model_path: Path) -> None:
    """The model file's values whose size the model's arrays and exponentials follow; its own
    checks (``AVDMConfig``) are only for sign, so 1e308 overflowed there without naming the key."""
    data = load_yaml(model_path)
    for key, most in MODEL_BOUNDS.items():
        value = data.get(key)
        if isinstance(value, int | float) and not isinstance(value, bool) and not value <= most:
            raise ConfigError(f"model: {model_path}: {key}: must be at most {most:g}, got {value!r}")


def load_settings(path: str | Path, detector: str | None = None) -> Loaded:
    """The companion's settings from a companion file or a scenario file; ``detector``
    overrides the configured one."""
    p = Path(path).resolve()
    data = load_yaml(p)
    try:
        settings = _scenario_settings(data) if SCENARIO_KEYS & set(data) else build(CompanionSettings, data)
        if detector is not None:
            settings = dataclasses.replace(settings, companion=dataclasses.replace(settings.companion, detector=detector))
        model_path = settings.model if settings.model.is_absolute() else p.parent / settings.model
        if not model_path.is_file():
            raise ConfigError(f"model: file not found: {model_path}")
        cam = settings.camera
        rows, cols = settings.companion.roi_shape(cam.rows, cam.cols)
        _check_model_bounds(model_path)
        try:
            model = AVDMConfig.from_yaml(model_path).with_camera(cam.pixel_pitch_deg, cam.frame_rate_hz, rows, cols)
            AVDM(model)  # a decoder fitted for another camera stops here, with the command to refit
        except (OverflowError, MemoryError) as exc:  # a value no check above foresaw: still one line, naming the file
            raise ConfigError(f"model: {model_path}: a value is out of range ({exc or type(exc).__name__})") from None
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None
    return Loaded(settings, model, p)


def replace_controller(loaded: Loaded, **changes: Any) -> Loaded:
    """The same settings with some controller settings changed (for sweeps and tests)."""
    s = loaded.settings
    return dataclasses.replace(loaded, settings=dataclasses.replace(s, controller=dataclasses.replace(s.controller, **changes)))
