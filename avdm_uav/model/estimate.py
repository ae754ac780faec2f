"""What every detector returns for a frame."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Any


class Invalid(enum.StrEnum):
    """Why an estimate is not valid (the value is what logs and JSON carry)."""

    WARMING_UP = "warming-up"  # delay lines and the averaging window are still filling
    NON_FINITE = "non-finite-pixels"  # NaN or inf in the frame; the frame was skipped
    BLACK_FRAME = "black-frame"  # Imax + Imin == 0: contrast undefined
    LOW_CONTRAST = "low-contrast"  # contrast below min_contrast (a uniform frame has 0)
    NO_BOUNDARIES = "no-texture-boundaries"  # no binarised edge along the motion axis
    NON_POSITIVE_RESPONSE = "non-positive-response"  # R <= 0: no usable motion signal
    NO_MOTION = "no-motion-above-noise"  # the correlators' evidence of motion is within the spread of noise alone
    OUT_OF_RANGE = "out-of-calibrated-range"  # the response lies beyond the decoder's table
    TIMESTAMP_BACKWARDS = "timestamp-not-increasing"  # frame ignored
    TIMESTAMP_NON_FINITE = "timestamp-not-finite"  # frame ignored
    GAP = "frame-gap"  # frames were missed: delay lines refilled from this frame on
    RATE_MISMATCH = "frame-interval-too-short"  # frames arrive faster than the configured rate
    NO_FLOW = "no-flow"  # an optical-flow peer found nothing to track
    NO_TEXTURE = "no-texture-above-noise"  # the companion's confidence: no texture along the motion axis above the noise
    LOW_CONFIDENCE = "low-confidence"  # valid, but its confidence is below the controller's min_confidence


@dataclass(frozen=True, slots=True)
class Estimate:
    """One frame's estimate of the angular velocity of the image motion.

    ``omega_deg_s`` is NaN whenever ``valid`` is False, and ``reason`` then says why.
    Positive omega is motion in the preferred direction (the scene moving toward
    increasing row index). ``contrast``, ``period_deg`` and ``response`` are the texture
    and motion layers' outputs averaged over the model's window (NaN where undefined).
    ``confidence`` in [0, 1] says how far the value can be trusted, from measurable
    quantities (see ``docs/MODEL.md``, "Confidence"): 0 for every invalid estimate, NaN only
    where a detector measures nothing of the kind.
    ``rotation_deg_s`` is the image motion of the vehicle's own rotation that rotation
    compensation (``avdm_uav.derotation``) removed from ``omega_deg_s`` (NaN: nothing was).
    """

    omega_deg_s: float
    valid: bool
    reason: Invalid | None
    contrast: float
    period_deg: float
    response: float
    t_s: float | None
    frame_index: int
    rotation_deg_s: float = math.nan  # the vehicle's rotation removed from omega (NaN: none was)
    roi_row_offset: int = 0  # rows the region of interest was moved from the image centre (toward the rear > 0)
    confidence: float = math.nan  # in [0, 1]: 0 when invalid; NaN: the detector does not measure it

    @staticmethod
    def invalid(
        reason: Invalid,
        frame_index: int,
        t_s: float | None = None,
        contrast: float = math.nan,
        period_deg: float = math.nan,
        response: float = math.nan,
    ) -> Estimate:
        return quick_estimate(math.nan, False, reason, contrast, period_deg, response, t_s, frame_index, 0.0)


class _Draft:
    """An Estimate's slots (the same names in the same order) on a plain class: assigning them
    is a plain slot store, where the frozen dataclass's ``__init__`` goes through
    ``object.__setattr__`` for each of its eleven fields (about 2.8 us an Estimate on this
    project's machine, against 0.5 us here)."""

    __slots__ = Estimate.__slots__


def quick_estimate(
    omega_deg_s: float,
    valid: bool,
    reason: Invalid | None,
    contrast: float,
    period_deg: float,
    response: float,
    t_s: float | None,
    frame_index: int,
    confidence: float,
) -> Estimate:
    """``Estimate(omega_deg_s, valid, reason, contrast, period_deg, response, t_s,
    frame_index, confidence=confidence)``, the same object (an ``Estimate``, frozen, equal to
    the constructor's), built about five times faster: its fields are stored on a ``_Draft``,
    whose class is then set to ``Estimate`` (the two have the same slots, so Python allows it).
    For the detectors' per-frame path; ``rotation_deg_s`` and ``roi_row_offset`` take their
    defaults."""
    d: Any = _Draft()  # its slots are Estimate's (which mypy does not follow)
    d.omega_deg_s = omega_deg_s
    d.valid = valid
    d.reason = reason
    d.contrast = contrast
    d.period_deg = period_deg
    d.response = response
    d.t_s = t_s
    d.frame_index = frame_index
    d.rotation_deg_s = math.nan
    d.roi_row_offset = 0
    d.confidence = confidence
    d.__class__ = Estimate  # the same slots: a layout-compatible class change
    e: Estimate = d
    return e


if Estimate.__slots__ != (  # quick_estimate sets every field by name: a new field must be set there too
    "omega_deg_s", "valid", "reason", "contrast", "period_deg", "response", "t_s", "frame_index",
    "rotation_deg_s", "roi_row_offset", "confidence",
):  # fmt: skip
    raise RuntimeError("Estimate's fields changed: update estimate.quick_estimate")
