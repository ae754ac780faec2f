"""The companion's settings for a flight: the camera it looks through, the model, the
region of interest, the controller and the setpoint rate.

Loaded from a companion file (``configs/companion.yaml``) or from a SITL scenario file, whose
camera, ``companion``, ``controller`` and ``setpoint_rate_hz`` sections are the same thing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from avdm_common.configio import build, load_yaml, require
from avdm_common.errors import ConfigError
from avdm_uav.companion import CompanionConfig
from avdm_uav.control import ControllerConfig
from avdm_uav.model import AVDM, AVDMConfig

SCENARIO_KEYS = {"vehicle", "terrain", "texture", "autopilot", "physics_rate_hz", "start_agl_m"}


@dataclass(frozen=True)
class CameraGeometry:
    """What the companion must know of its camera: the model's pitch and rate come from here."""

    rows: int = 66  # image rows (along the flight direction; the image top looks forward)
    cols: int = 60
    pixel_pitch_deg: float = 2.0  # degrees between neighbouring pixels
    frame_rate_hz: float = 200.0

    def __post_init__(self) -> None:
        require(self.rows >= 8 and self.cols >= 1, "rows", "need at least 8 x 1 pixels")
        require(self.pixel_pitch_deg > 0, "pixel_pitch_deg", "must be > 0")
        require(self.frame_rate_hz > 0, "frame_rate_hz", "must be > 0")


@dataclass(frozen=True)
class CompanionSettings:
    model: Path = Path("avdm.yaml")  # the AVDM config, relative to this file
    camera: CameraGeometry = field(default_factory=CameraGeometry)
    companion: CompanionConfig = field(default_factory=CompanionConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    setpoint_rate_hz: float = 20.0  # at most one setpoint per frame

    def __post_init__(self) -> None:
        require(self.setpoint_rate_hz > 0, "setpoint_rate_hz", "must be > 0")
        self.companion.roi_shape(self.camera.rows, self.camera.cols)


@dataclass(frozen=True)
class Loaded:
    settings: CompanionSettings
    model: AVDMConfig  # with the camera's (ROI's) pitch, rate and shape
    path: Path

    @property
    def setpoint_rate_hz(self) -> float:
        """The configured rate, at most one per frame."""
        return min(self.settings.setpoint_rate_hz, self.settings.camera.frame_rate_hz)


def load_settings(path: str | Path) -> Loaded:
    p = Path(path).resolve()
    data = load_yaml(p)
    if SCENARIO_KEYS & set(data):
        from sim_bridge.scenario import load_scenario  # a scenario file: take its companion side

        s = load_scenario(p)
        cam = s.config.camera
        settings = CompanionSettings(
            model=s.config.model,
            camera=CameraGeometry(cam.rows, cam.cols, cam.effective_pixel_pitch_deg, cam.frame_rate_hz),
            companion=s.config.companion,
            controller=s.config.controller,
            setpoint_rate_hz=s.config.setpoint_rate_hz,
        )
        return Loaded(settings, s.model, p)
    try:
        settings = build(CompanionSettings, data)
        model_path = settings.model if settings.model.is_absolute() else p.parent / settings.model
        if not model_path.is_file():
            raise ConfigError(f"model: file not found: {model_path}")
        cam = settings.camera
        rows, cols = settings.companion.roi_shape(cam.rows, cam.cols)
        model = AVDMConfig.from_yaml(model_path).with_camera(cam.pixel_pitch_deg, cam.frame_rate_hz, rows, cols)
        AVDM(model)  # a decoder fitted for another camera stops here, with the command to refit
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None
    return Loaded(settings, model, p)
