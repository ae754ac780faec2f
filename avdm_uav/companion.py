"""The companion's per-frame pipeline: frame -> region of interest -> detector -> controller.

The same object serves the lockstep SITL, the real-time launcher and replay; only where
frames come from and where commands go differ.

Why a region of interest: the authors' eye spans 132 x 120 degrees. Seen in perspective,
rows far from the nadir look at ground a metre or more ahead and behind (at 0.75 m, 66
degrees off the nadir is 1.7 m away), where the texture is compressed toward the pixel
pitch and aliases; averaged over the whole field, the estimate moves only about 40 % as
much as the true v/h when the height changes. The central rows see the ground under the
vehicle: with the central 30 rows the estimate follows v/h with a gain of 0.95
(measured in level flight over hills, see docs/SITL.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from avdm_common.configio import require
from avdm_common.errors import FrameError
from avdm_uav.control import Command, ControllerConfig, TerrainFollower
from avdm_uav.detectors import Detector, get_detector
from avdm_uav.link.flight import FlightLink
from avdm_uav.model import AVDMConfig, Estimate


@dataclass(frozen=True)
class CompanionConfig:
    detector: str = "avdm-cal"  # registry name (avdm-cal, avdm, hr, ...)
    roi_rows: int | None = 30  # central rows fed to the model (along the motion axis); null: all
    roi_cols: int | None = None  # central columns; null: all

    def __post_init__(self) -> None:
        require(self.roi_rows is None or self.roi_rows >= 8, "roi_rows", "must be >= 8 (or null for all rows)")
        require(self.roi_cols is None or self.roi_cols >= 1, "roi_cols", "must be >= 1 (or null for all columns)")

    def roi_shape(self, rows: int, cols: int) -> tuple[int, int]:
        r = rows if self.roi_rows is None else self.roi_rows
        c = cols if self.roi_cols is None else self.roi_cols
        require(r <= rows, "roi_rows", f"{r} is more than the camera's {rows} rows")
        require(c <= cols, "roi_cols", f"{c} is more than the camera's {cols} columns")
        return r, c


class CentreCrop:
    """The central ``rows x cols`` of a frame (a view, no copy, when already contiguous rows)."""

    def __init__(self, frame_shape: tuple[int, int], roi_shape: tuple[int, int]) -> None:
        h, w = frame_shape
        r, c = roi_shape
        r0, c0 = (h - r) // 2, (w - c) // 2
        self.frame_shape = frame_shape
        self.rows = slice(r0, r0 + r)
        self.cols = slice(c0, c0 + c)
        self.full = (r, c) == (h, w)

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        if getattr(frame, "shape", None) != self.frame_shape:
            raise FrameError(f"frame shape {getattr(frame, 'shape', None)} is not the camera's {self.frame_shape}")
        if self.full:
            return frame
        return np.ascontiguousarray(frame[self.rows, self.cols])


class Companion:
    """Frames in, commands out: the crop, the detector and the controller."""

    def __init__(self, detector: Detector, follower: TerrainFollower, crop: CentreCrop | None = None) -> None:
        self.detector = detector
        self.follower = follower
        self.crop = crop

    @classmethod
    def build(cls, model: AVDMConfig, companion: CompanionConfig, controller: ControllerConfig,
              camera_shape: tuple[int, int]) -> Companion:  # fmt: skip
        """The companion a flight flies with: ``model`` is the model config for the region of
        interest (``load_settings`` gives it so); the detector by its registry name."""
        roi = companion.roi_shape(*camera_shape)
        return cls(get_detector(companion.detector, model, shape=roi), TerrainFollower(controller), CentreCrop(camera_shape, roi))

    def on_frame(self, frame: np.ndarray, t_s: float) -> tuple[Estimate, Command]:
        if self.crop is not None:
            frame = self.crop(frame)
        est = self.detector.step(frame, t_s)
        return est, self.follower.update(est, t_s)


FOLLOWER_RESET = "follower reset: calibration starts"  # the event logged when the controller is reset


class OffboardPilot:
    """The companion flying through a flight link (pymavlink or MAVSDK, real or in memory).

    Until the link has the vehicle in OFFBOARD / GUIDED it streams a neutral (level)
    setpoint; from then on the controller's commands, starting with its calibration.
    """

    def __init__(self, companion: Companion, link: FlightLink, neutral: Command,
                 on_event: Callable[[float, str], None] | None = None) -> None:  # fmt: skip
        self.companion = companion
        self.link = link
        self.neutral = neutral
        self.following = False
        self.on_event = on_event
        self._link_state = str(link.state)

    def _event(self, t_s: float, text: str) -> None:
        if self.on_event is not None:
            self.on_event(t_s, text)

    def on_frame(self, frame: np.ndarray, t_s: float, now_s: float) -> tuple[Estimate, Command, bool, bool]:
        """Process a frame; returns its estimate, the command, whether a setpoint went out, and
        whether the command is the controller's (the vehicle was ours; else the neutral one)."""
        link = self.link
        if str(link.state) != self._link_state:
            self._event(t_s, f"link {self._link_state} -> {link.state}" + (f": {link.reason}" if link.reason else ""))
            self._link_state = str(link.state)
        active = link.active  # read once: MAVSDK's handshake thread may change it meanwhile
        if active and not self.following:
            self.companion.follower.reset()  # calibration starts once the vehicle is ours
            self.following = True
            self._event(t_s, FOLLOWER_RESET)
        est, cmd = self.companion.on_frame(frame, t_s)
        if not active:
            cmd = self.neutral
        link.set_command(cmd)
        before = link.setpoints_sent
        link.service(now_s)
        return est, cmd, link.setpoints_sent > before, active

    def idle(self, now_s: float) -> None:
        self.link.service(now_s)
