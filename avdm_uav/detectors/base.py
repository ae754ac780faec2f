"""The detector interface and the frame handling every peer shares."""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np

from avdm_uav.model import certainty
from avdm_uav.model.config import AVDMConfig
from avdm_uav.model.decoder import contrast_gate, michelson
from avdm_uav.model.estimate import Estimate, Invalid
from avdm_uav.model.frames import FrameClock, Timing, check_frame


@runtime_checkable
class Detector(Protocol):
    """What every registered detector offers (the AVDM included)."""

    name: str
    shape: tuple[int, int]

    def step(self, frame: np.ndarray, t_s: float | None = None) -> Estimate: ...

    def reset(self) -> None: ...


class PeerDetector:
    """Frame checks, timing, warm-up and the contrast gate, as the AVDM does them.

    Subclasses implement ``_restart`` (empty their state), ``_update(img)`` (advance one
    frame, return the windowed response) and ``_omega(response)`` (deg/s or NaN + reason),
    and may implement ``_halves()`` (the speeds of the top and bottom halves of the rows, for
    the confidence: ``certainty.peer_confidence``).
    """

    name = "peer"
    warm_up_frames = 1

    def __init__(self, eye: AVDMConfig, shape: tuple[int, int] | None = None) -> None:
        self.eye = eye
        self.shape = shape if shape is not None else (eye.rows, eye.cols)
        self.dt_s = eye.frame_interval_s
        self._window = eye.window_frames
        self._clock = FrameClock(eye.frame_interval_s, eye.timestamp_tolerance)
        self._frame_index = -1
        self._since = 0
        self._omegas = [math.nan] * self._window  # the last window's estimates (NaN: invalid)

    def reset(self) -> None:
        self._clock.reset()
        self._since = 0
        self._omegas[:] = [math.nan] * self._window
        self._restart()

    def step(self, frame: np.ndarray, t_s: float | None = None) -> Estimate:
        frame, scale, check_range = check_frame(frame, self.shape)
        self._frame_index += 1
        index = self._frame_index
        timing, reason, _ = self._clock.classify(t_s)
        if timing is Timing.IGNORE:
            return Estimate.invalid(reason or Invalid.TIMESTAMP_BACKWARDS, index, t_s)
        if timing is Timing.GAP:
            self._since = 0
            self._restart()
        img = frame.astype(np.float32)  # a new array: scaled in place, the caller's frame untouched
        if scale != 1.0:
            img *= np.float32(scale)
        if frame.dtype.kind != "u" and not np.isfinite(img).all():  # integer pixels are always finite
            self._since = 0
            self._restart()
            return Estimate.invalid(Invalid.NON_FINITE, index, t_s)
        lo, hi = float(img.min()), float(img.max())
        if check_range and (lo < 0.0 or hi > 1.0):
            raise ValueError(f"float frames must hold intensities in [0, 1]; this one spans [{lo:.4g}, {hi:.4g}]")
        contrast = michelson(lo, hi)
        response = self._update(img, first=self._since == 0)
        self._since += 1
        if self._since <= self.warm_up_frames:
            return Estimate.invalid(Invalid.GAP if timing is Timing.GAP else Invalid.WARMING_UP, index, t_s, contrast)
        if timing is Timing.FAST:
            return Estimate.invalid(Invalid.RATE_MISMATCH, index, t_s, contrast, response=response)
        gate = contrast_gate(contrast, self.eye.min_contrast)
        if gate is not None:
            return Estimate.invalid(gate, index, t_s, contrast, response=response)
        omega, why = self._omega(response)
        slot = self._since % self._window
        before, self._omegas[slot] = self._omegas[slot], math.nan
        if why is not None:
            return Estimate.invalid(why, index, t_s, contrast, response=response)
        self._omegas[slot] = omega
        rows_diff = img[1:] - img[:-1]
        texture = float(np.mean(rows_diff * rows_diff))
        confidence = certainty.peer_confidence(texture, self._halves(), omega, before) * self._own_confidence(img)
        return Estimate(omega, True, None, contrast, math.nan, response, t_s, index, confidence=confidence)

    def _halves(self) -> tuple[float, float] | None:
        """The speeds (deg/s) of the top and bottom halves of the rows; None: not measured."""
        return None

    def _own_confidence(self, img: np.ndarray) -> float:
        """A factor of the confidence that only this kind of detector needs (1: none)."""
        return 1.0

    def _restart(self) -> None:
        raise NotImplementedError

    def _update(self, img: np.ndarray, first: bool) -> float:
        raise NotImplementedError

    def _omega(self, response: float) -> tuple[float, Invalid | None]:
        raise NotImplementedError


class Window:
    """Running mean of the last ``n`` values."""

    def __init__(self, n: int) -> None:
        self.values = np.zeros(n)
        self.count = 0

    def clear(self) -> None:
        self.values.fill(0.0)
        self.count = 0

    def push(self, x: float) -> float:
        n = self.values.size
        self.values[self.count % n] = x
        self.count += 1
        return float(self.values[: min(self.count, n)].mean())
