"""OpenCV Farneback dense optical flow as an angular-velocity detector (a CV baseline).

The mean flow along the motion axis over the field (borders excluded), in pixels per frame,
times the pixel pitch and the frame rate, is omega in deg/s. Signed: motion against the
preferred direction is negative. Needs no fitting. Its confidence compares the mean flow of
the top and bottom halves of the field (``certainty.peer_confidence``) and is 0 for 1-D
texture, whose motion along its gradient the flow cannot see (the aperture problem).
"""

from __future__ import annotations

import math

import numpy as np

from avdm_common import cv
from avdm_uav.detectors.base import PeerDetector
from avdm_uav.detectors.config import FarnebackConfig
from avdm_uav.model import certainty
from avdm_uav.model.config import AVDMConfig
from avdm_uav.model.estimate import Invalid


class Farneback(PeerDetector):
    name = "farneback"

    def __init__(self, eye: AVDMConfig, config: FarnebackConfig, shape: tuple[int, int] | None = None) -> None:
        super().__init__(eye, shape)
        self.config = config
        self._prev: np.ndarray | None = None
        self._half_flow: tuple[float, float] | None = None  # mean flow of the top and bottom halves, px/frame
        self._deg_s_per_px = eye.pixel_pitch_deg * eye.frame_rate_hz
        self.warm_up_frames = 1
        b = min(config.border_px, (self.shape[0] - 1) // 2, (self.shape[1] - 1) // 2)
        self._inner = (slice(b, self.shape[0] - b), slice(b, self.shape[1] - b))

    def _restart(self) -> None:
        self._prev = None
        self._half_flow = None

    def _update(self, img: np.ndarray, first: bool) -> float:
        cur = np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)
        prev, self._prev = self._prev, cur
        if prev is None or first:
            return math.nan
        c = self.config
        flow = cv.farneback_flow(prev, cur, c.pyr_scale, c.levels, c.winsize, c.iterations, c.poly_n, c.poly_sigma)
        along = flow[self._inner][..., 1]
        mid = along.shape[0] // 2
        self._half_flow = (float(np.mean(along[:mid])), float(np.mean(along[mid:]))) if mid > 0 else None
        return float(np.mean(along))

    def _own_confidence(self, img: np.ndarray) -> float:
        """Blind to 1-D texture (the aperture problem): the structure tensor's isotropy."""
        gy = img[1:, :-1] - img[:-1, :-1]
        gx = img[:-1, 1:] - img[:-1, :-1]
        return certainty.two_dimensional_factor(float(np.mean(gx * gx)), float(np.mean(gy * gy)), float(np.mean(gx * gy)))

    def _halves(self) -> tuple[float, float] | None:
        h = self._half_flow
        return None if h is None else (h[0] * self._deg_s_per_px, h[1] * self._deg_s_per_px)

    def _omega(self, response: float) -> tuple[float, Invalid | None]:
        if not math.isfinite(response):
            return math.nan, Invalid.NO_FLOW
        return response * self._deg_s_per_px, None
