"""Rotation compensation: the image motion the vehicle's own rotation makes, removed from the estimate.

A camera fixed to the body sees the ground move when the vehicle pitches, as when it flies:
for a camera looking down (tilted forward by ``tilt_deg``, image top forward), a rotation
about the body's y axis (the pitch rate q, nose up positive) moves every image point along
the track at q, in the same direction as forward flight does (the view sweeps forward, the
scene moves toward the image bottom: positive omega). The along-track axis of a camera
tilted in the body's x-z plane stays perpendicular to body y, so the along-track
rotational image motion is q whatever the tilt; roll and yaw rates move the image across
the track (``p cos tilt - r sin tilt``), which the along-track model does not decode.

So the estimate is derotated as ``omega - q`` (deg/s), with q averaged over the interval
the model's estimate is made of: its averaging window plus the one-frame correlation
delay, ending at the frame's exposure time on the vehicle's clock (the frame's time minus
the configured camera latency). Only rate samples at or before the exposure time are used,
so a flight and its replay (fed the logged telemetry) remove the same rotation. A gimbal
holds the camera level: nothing to remove. Every optic-flow sensor PX4 and ArduPilot fuse
does the same with its gyro.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from avdm_common.camera import BODY, GIMBAL
from avdm_uav.model import Estimate
from avdm_uav.telemetry import RAD_TO_DEG, VehicleTelemetry


class Derotator:
    """Removes the rotational part of each estimate (``apply``); a NaN rotation (no rates
    heard) leaves the estimate as it is and says so in ``missing``."""

    def __init__(self, telemetry: VehicleTelemetry, mount: str, window_s: float, frame_interval_s: float,
                 latency_s: float = 0.0, enabled: bool = True) -> None:  # fmt: skip
        if mount not in (BODY, GIMBAL):
            raise ValueError(f"camera mount must be {BODY!r} or {GIMBAL!r}, got {mount!r}")
        self.telemetry = telemetry
        self.mount = mount
        self.span_s = window_s + frame_interval_s  # the interval one estimate's motion spans
        self.latency_s = latency_s
        self.enabled = enabled and mount == BODY
        self.missing = 0  # frames with no rates to remove (counted, left as they are)

    def rotation_deg_s(self, t_s: float, span_s: float | None = None) -> float:
        """The along-track image motion of the body's rotation for a frame taken at ``t_s``
        (the frame's time on the vehicle's clock), averaged over the ``span_s`` before it (the
        interval one estimate spans by default); 0 with a gimbal or when switched off; NaN
        when no rate is known."""
        if not self.enabled:
            return 0.0
        t_exp = t_s - self.latency_s
        rates = self.telemetry.mean_rates_rad_s(t_exp - (self.span_s if span_s is None else span_s), t_exp)
        if rates is None:
            return math.nan
        return rates[1] * RAD_TO_DEG  # q: along the track, the sense of forward flight

    def apply(self, est: Estimate, t_s: float) -> Estimate:
        """The estimate with the rotation removed (``rotation_deg_s`` says how much)."""
        return dataclasses.replace(est, **self.changes(est, t_s))

    def changes(self, est: Estimate, t_s: float) -> dict[str, Any]:
        """The fields ``apply`` gives the estimate, for a caller that changes others too (one
        ``dataclasses.replace`` a frame)."""
        rot = self.rotation_deg_s(t_s)
        if not math.isfinite(rot):
            self.missing += self.enabled
            return {"rotation_deg_s": math.nan}
        if not est.valid:
            return {"rotation_deg_s": rot}
        return {"omega_deg_s": est.omega_deg_s - rot, "rotation_deg_s": rot}
