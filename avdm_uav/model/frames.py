"""Frame checks and frame timing shared by every detector.

``check_frame`` separates programming errors (raised: not an array, wrong shape, wrong
dtype) from bad data, which the detectors turn into invalid estimates. ``FrameClock``
judges timestamps: a frame that goes backwards is ignored, a gap is reported with the
number of frames missed (the AVDM bridges a short one, see ``AVDMConfig.gap_fill_max_frames``;
the peers and longer gaps refill the delay lines instead of correlating frames that are
not one delay apart), and frames arriving faster than the configured rate are flagged.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from avdm_common.errors import FrameError
from avdm_uav.model.estimate import Invalid

_SCALES = {np.dtype(np.uint8): 1.0 / 255.0, np.dtype(np.uint16): 1.0 / 65535.0}
_FLOATS = (np.dtype(np.float32), np.dtype(np.float64))


def check_frame(frame: object, shape: tuple[int, int]) -> tuple[np.ndarray, float, bool]:
    """Return ``(frame, scale, check_range)`` for a usable frame, else raise FrameError.

    ``scale`` maps stored values to intensity in [0, 1] (1/255 for uint8); float frames
    must already be in [0, 1], which the kernels check (``check_range``).
    """
    if not isinstance(frame, np.ndarray):
        raise FrameError(f"a frame must be a numpy array, got {type(frame).__name__}")
    if frame.ndim != 2:
        raise FrameError(
            f"a frame must be 2-D (rows, cols) grey, got {frame.ndim}-D shape {frame.shape}"
            + (" (convert colour to grey first)" if frame.ndim == 3 else "")
        )
    if frame.shape != shape:
        raise FrameError(f"frame shape {frame.shape} does not match the model's {shape}")
    dtype = frame.dtype
    scale = _SCALES.get(dtype)
    if scale is not None:
        return frame, scale, False
    if dtype in _FLOATS:
        return frame, 1.0, True
    raise FrameError(f"frame dtype {dtype} is not supported: use uint8, uint16, or float in [0, 1]")


class Timing(enum.Enum):
    NEXT = "next"  # the next frame of the stream
    FIRST = "first"  # the first frame (or the first after reset)
    GAP = "gap"  # frames were missed before this one
    FAST = "fast"  # arrived sooner than one frame interval
    IGNORE = "ignore"  # not usable at all: skip it, keep the state


# The members as module globals, for the per-frame paths: on Python 3.11 reading a member off
# its class (``Timing.NEXT``) costs about 0.17 us, a global about 0.02 us; the same objects.
NEXT, FIRST, GAP, FAST, IGNORE = Timing.NEXT, Timing.FIRST, Timing.GAP, Timing.FAST, Timing.IGNORE


@dataclass
class FrameClock:
    """Classifies each frame's timestamp against the configured frame interval.

    Frames without timestamps (``t_s=None``) are taken as consecutive.
    """

    frame_interval_s: float
    tolerance: float = 0.5  # fraction of an interval a timestamp may be off
    started: bool = False
    last_t_s: float | None = None

    def reset(self) -> None:
        self.started = False
        self.last_t_s = None

    def classify(self, t_s: float | None) -> tuple[Timing, Invalid | None, int]:
        """Return the timing class, a reason for non-NEXT classes, and missed frames."""
        if t_s is not None and not math.isfinite(t_s):
            return IGNORE, Invalid.TIMESTAMP_NON_FINITE, 0
        first = not self.started
        self.started = True
        last = self.last_t_s
        if t_s is None or last is None:
            if t_s is not None:
                self.last_t_s = t_s
            return (FIRST if first else NEXT), None, 0
        dt = t_s - last
        if dt <= 0.0:
            return IGNORE, Invalid.TIMESTAMP_BACKWARDS, 0
        self.last_t_s = t_s
        ratio = dt / self.frame_interval_s
        if ratio > 1.0 + self.tolerance:
            return GAP, Invalid.GAP, max(1, round(ratio) - 1)
        if ratio < 1.0 - self.tolerance:
            return FAST, Invalid.RATE_MISMATCH, 0
        return NEXT, None, 0
