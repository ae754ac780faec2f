"""The camera's geometry as both sides see it: what the companion must know of its camera.

The simulator's camera (``sim_bridge.camera.CameraConfig``) has more to it (projection
details, acceptance, noise); the companion needs only the image size, the degrees between
neighbouring pixels along the rows and the frame rate, from which the model takes its pixel
pitch and its one-frame delay. A scenario's ``camera:`` section and a companion file's are
read into the same ``CameraGeometry`` by ``geometry_from_section``, so the companion never
imports the simulator to read a scenario.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from avdm_common.configio import require
from avdm_common.errors import ConfigError

EQUIANGULAR = "equiangular"  # constant degrees per pixel (an insect eye)
PINHOLE = "pinhole"  # square pixels over a field of view
PROJECTIONS = (EQUIANGULAR, PINHOLE)
BODY, GIMBAL = "body", "gimbal"  # how the camera is mounted: fixed to the body (rotates with it), or on a levelling gimbal
MOUNTS = (BODY, GIMBAL)
DEFAULT_ROWS, DEFAULT_COLS = 66, 60  # the authors' ventral eye
DEFAULT_PIXEL_PITCH_DEG = 2.0
DEFAULT_FOV_DEG = 100.0
DEFAULT_FRAME_RATE_HZ = 200.0


def effective_pixel_pitch_deg(projection: str, pixel_pitch_deg: float, fov_deg: float, rows: int) -> float:
    """Degrees per pixel along the rows: the pitch (equiangular), or the pinhole's mean fov / rows."""
    if projection == PINHOLE:
        return fov_deg / rows
    return float(pixel_pitch_deg)


@dataclass(frozen=True)
class CameraGeometry:
    """What the companion must know of its camera: the model's pitch and rate come from here."""

    rows: int = DEFAULT_ROWS  # image rows (along the flight direction; the image top looks forward)
    cols: int = DEFAULT_COLS
    pixel_pitch_deg: float = DEFAULT_PIXEL_PITCH_DEG  # degrees between neighbouring pixels
    frame_rate_hz: float = DEFAULT_FRAME_RATE_HZ
    mount: str = BODY  # body: fixed to the body, it rotates with the vehicle; gimbal: held level
    tilt_deg: float = 0.0  # optical axis tilted forward from straight down (in the body's x-z plane)

    def __post_init__(self) -> None:
        require(self.rows >= 8 and self.cols >= 1, "rows", "need at least 8 x 1 pixels")
        require(self.pixel_pitch_deg > 0, "pixel_pitch_deg", "must be > 0")
        require(self.frame_rate_hz > 0, "frame_rate_hz", "must be > 0")
        require(self.mount in MOUNTS, "mount", f"must be one of {list(MOUNTS)}, got {self.mount!r}")
        require(
            math.isfinite(self.tilt_deg) and -90 < self.tilt_deg < 90, "tilt_deg", f"must be in (-90, 90), got {self.tilt_deg}"
        )

    @property
    def shape(self) -> tuple[int, int]:
        return (self.rows, self.cols)


def geometry_from_section(section: Mapping[str, Any] | None) -> CameraGeometry:
    """The geometry of a scenario's ``camera:`` section (the simulator's keys; the others,
    such as noise and acceptance, are the simulator's business and are checked there)."""
    c = dict(section or {})
    projection = str(c.get("projection", EQUIANGULAR))
    if projection not in PROJECTIONS:
        raise ConfigError(f"camera.projection: must be one of {list(PROJECTIONS)}, got {projection!r}")
    rows, cols = c.get("rows", DEFAULT_ROWS), c.get("cols", DEFAULT_COLS)
    for key, value in (("rows", rows), ("cols", cols)):
        require(isinstance(value, int) and not isinstance(value, bool), f"camera.{key}", f"must be a whole number, got {value!r}")
    numbers = {}
    for key, default in (("pixel_pitch_deg", DEFAULT_PIXEL_PITCH_DEG), ("fov_deg", DEFAULT_FOV_DEG),
                         ("frame_rate_hz", DEFAULT_FRAME_RATE_HZ)):  # fmt: skip
        value = c.get(key, default)
        ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value) and value > 0
        require(ok, f"camera.{key}", f"must be a finite number > 0, got {value!r}")
        numbers[key] = float(value)
    pitch = effective_pixel_pitch_deg(projection, numbers["pixel_pitch_deg"], numbers["fov_deg"], rows)
    mount, tilt = c.get("mount", BODY), c.get("tilt_deg", 0.0)
    require(isinstance(tilt, int | float) and not isinstance(tilt, bool), "camera.tilt_deg", f"must be a number, got {tilt!r}")
    try:
        return CameraGeometry(rows, cols, pitch, numbers["frame_rate_hz"], str(mount), float(tilt))
    except ConfigError as exc:
        raise ConfigError(f"camera.{exc}") from None
