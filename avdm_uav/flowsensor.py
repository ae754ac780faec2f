"""The companion as the autopilot's optical-flow sensor: pure message building.

Axes and senses (docs/FLOW-SENSOR.md). The flow sensor's axes are the body's (FRD: X forward,
Y right, Z down): a camera fixed to the body, looking straight down, image top forward. The
image's rows run toward the rear (the model's preferred direction, positive omega, is the
scene moving toward increasing row index), its columns toward the right. MAVLink's
OPTICAL_FLOW_RAD (and ArduPilot's OPTICAL_FLOW flow rates) count flow as a right-handed
rotation about the sensor axis:

- ``flow_y`` (about Y) = the image motion toward increasing row index: forward flight at v
  over height h gives +v/h, a nose-up pitch rate q gives +q (so in pure rotation flow_y is
  ygyro);
- ``flow_x`` (about X) = the image motion toward increasing column index: flying to the
  right (+Y) gives -vy/h, a right-side-down roll rate p gives +p (pure rotation: xgyro).

The flow sent is the RAW image motion of a body-fixed camera, rotation included, with the
gyro integrals beside it: PX4 (``VehicleOpticalFlow``, EKF2) and ArduPilot (EKF3) subtract
the rotation themselves. The companion's estimate has the rotation removed already
(``derotation``): it is added back as the same body rate it removed; a gimbal camera's image
has no rotation in it, and it is added so that the autopilot's subtraction leaves the
translation. The gyro integrals are the body rates the companion heard (ATTITUDE or
HIGHRES_IMU), averaged over the interval the estimate is made of (the model's window plus
one frame, ending at the frame's exposure), so flow and gyro describe the same interval.

Both axes come from the cross-track decode (``avdm_uav.model.crosstrack``: a second AVDM on
the transposed region of interest; the companion runs it with optical flow on): its
along-track and cross-track components, raw image motion, while the companion's estimate is
valid. Quality: 255 times the lower of the estimate's confidence and the decode's, 0 when
either axis is not measured (the decode unknown: no texture across the track, a hover) -- a
lateral flow of 0 is never reported as a measurement when it was not made.

Integration: each frame's flow and rates stand for the frame interval; a message sums the
frames since the previous message (every frame, or at ``rate_hz``): flow and gyro over the
frames whose along-track flow was measured only (so the autopilot's ``(flow - gyro) / time``
is the mean translation of those frames), quality the mean over all of them (frames not
fully measured count 0). With the lateral axis unknown the along-track flow is still sent,
for the logs, beside ``integrated_x`` 0 and quality 0. Nothing non-finite is ever sent: an
interval with nothing measured has flow 0 and quality 0.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from avdm_common.camera import GIMBAL
from avdm_common.errors import ConfigError
from avdm_common.flowmsgs import FlowMessage, OpticalFlow, OpticalFlowRad
from avdm_uav.model import Estimate
from avdm_uav.model.crosstrack import CrossTrackAVDM
from avdm_uav.telemetry import VehicleTelemetry

DEG = math.pi / 180.0


class FlowOutput(enum.StrEnum):
    OFF = "off"
    PX4 = "px4"  # OPTICAL_FLOW_RAD (#106)
    ARDUPILOT = "ardupilot"  # OPTICAL_FLOW (#100) flow rates, FLOW_TYPE 5


def flow_output(value: object) -> FlowOutput:
    """The option's value (YAML reads a bare ``off`` as false)."""
    if value is False or value is None:
        return FlowOutput.OFF
    try:
        return FlowOutput(str(value))
    except ValueError:
        raise ConfigError(f"optical_flow: must be px4, ardupilot or off, got {value!r}") from None


@dataclass(frozen=True, slots=True)
class FlowFrame:
    """One frame's flow in the sensor's axes (see the module docstring), rad/s."""

    t_s: float  # exposure time on the vehicle's clock
    dt_s: float  # the interval the frame stands for
    flow_x_rad_s: float  # about X: image motion toward increasing column (NaN: not measured)
    flow_y_rad_s: float  # about Y: image motion toward increasing row (NaN: not measured)
    gyro_rad_s: tuple[float, float, float]  # body rates p, q, r over the estimate's interval (NaN: unknown)
    quality: float  # [0, 1]; 0 unless both axes are measured
    measured: bool = False  # the along-track flow (and the gyro, where needed) is known: integrated

    @property
    def valid(self) -> bool:
        return self.quality > 0.0


def _confidence(est: Estimate) -> float:
    c = est.confidence
    return min(1.0, max(0.0, c)) if math.isfinite(c) else 1.0


def raw_along_deg_s(est: Estimate) -> float:
    """The image motion along the track as the camera saw it (the rotation that derotation
    removed put back); NaN when invalid."""
    if not est.valid or not math.isfinite(est.omega_deg_s):
        return math.nan
    rot = est.rotation_deg_s
    return est.omega_deg_s + (rot if math.isfinite(rot) else 0.0)


def flow_frame(along: Estimate, cross_deg_s: float, cross_confidence: float, rates_rad_s: tuple[float, float, float] | None,
               mount: str, t_s: float, dt_s: float, need_gyro: bool = True,
               along_raw_deg_s: float = math.nan) -> FlowFrame:  # fmt: skip
    """One frame's flow: ``along`` the companion's estimate (derotated or not), ``cross_deg_s``
    the cross-track image motion toward increasing column, raw (NaN: not measured), with its
    confidence; ``rates_rad_s`` the body rates over the estimate's interval (None: unknown);
    ``along_raw_deg_s`` the cross-track decode's along-track component, raw (used with its
    ``cross_deg_s`` while ``along`` is valid: one AVDM reads the magnitude of 2-D motion, the
    decode its component; NaN: the estimate's, its rotation put back).

    A body-fixed camera sends what it saw; a gimbal camera adds the body rates (its image has
    no rotation, the autopilot subtracts them). Without the rates a gimbal camera's flow is
    unknown, and so are the gyro integrals (``need_gyro``: PX4's message carries them;
    ArduPilot takes its own): not measured. The lateral axis not measured: the along-track
    flow is still integrated (a log shows it), with quality 0."""
    gyro = rates_rad_s if rates_rad_s is not None and all(math.isfinite(r) for r in rates_rad_s) else None
    y = raw_along_deg_s(along) * DEG
    x = cross_deg_s * DEG if math.isfinite(cross_deg_s) else math.nan
    if math.isfinite(y) and math.isfinite(x) and math.isfinite(along_raw_deg_s):
        y = along_raw_deg_s * DEG
    if mount == GIMBAL:
        x, y = (x + gyro[0], y + gyro[1]) if gyro is not None else (math.nan, math.nan)
    measured = math.isfinite(y) and (gyro is not None or not need_gyro)
    q = 0.0
    if measured and math.isfinite(x):
        q = min(_confidence(along), min(1.0, max(0.0, cross_confidence)) if math.isfinite(cross_confidence) else 1.0)
    nan3 = (math.nan, math.nan, math.nan)
    return FlowFrame(t_s, dt_s, x, y, gyro if gyro is not None else nan3, q, measured)


@dataclass(frozen=True, slots=True)
class FlowInterval:
    """The frames since the last message, summed (see the module docstring)."""

    t_s: float  # the last frame's exposure time
    integration_s: float  # the measured frames' intervals (all frames' when none was)
    integrated_x_rad: float  # 0 where the lateral flow was not measured
    integrated_y_rad: float
    gyro_rad: tuple[float, float, float]
    quality: int  # 0..255
    frames: int


class FlowIntegrator:
    """Frames in, an interval out every frame or every ``1 / rate_hz`` seconds of frames."""

    def __init__(self, rate_hz: float | None = None) -> None:
        if rate_hz is not None and not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ConfigError(f"optical_flow_rate_hz: must be > 0 Hz or null (every frame), got {rate_hz!r}")
        self.period_s = 0.0 if rate_hz is None else 1.0 / rate_hz
        self._reset()

    def _reset(self) -> None:
        self._n = 0
        self._span_s = 0.0
        self._measured_s = 0.0
        self._fx = self._fy = 0.0
        self._g = [0.0, 0.0, 0.0]
        self._g_all = [0.0, 0.0, 0.0]
        self._g_all_known = True
        self._q = 0.0

    def add(self, f: FlowFrame) -> FlowInterval | None:
        dt = f.dt_s if math.isfinite(f.dt_s) and f.dt_s > 0 else 0.0
        self._n += 1
        self._span_s += dt
        self._q += f.quality if math.isfinite(f.quality) else 0.0
        known = all(math.isfinite(g) for g in f.gyro_rad_s)
        if known:
            for k in range(3):
                self._g_all[k] += f.gyro_rad_s[k] * dt
        else:
            self._g_all_known = False
        if f.measured and dt > 0:
            self._measured_s += dt
            self._fy += f.flow_y_rad_s * dt
            self._fx += f.flow_x_rad_s * dt if math.isfinite(f.flow_x_rad_s) else 0.0
            if known:  # (measured without them: ArduPilot, which takes its own)
                for k in range(3):
                    self._g[k] += f.gyro_rad_s[k] * dt
        if self._span_s < self.period_s - 1e-9:
            return None
        quality = _quality(self._q / self._n)
        if self._measured_s > 0:
            out = FlowInterval(f.t_s, self._measured_s, self._fx, self._fy, (self._g[0], self._g[1], self._g[2]), quality,
                               self._n)  # fmt: skip
        else:  # nothing measured: no flow, quality 0, the rates if every frame had them
            g = tuple(self._g_all) if self._g_all_known else (0.0, 0.0, 0.0)
            out = FlowInterval(f.t_s, self._span_s, 0.0, 0.0, (g[0], g[1], g[2]), 0, self._n)
        self._reset()
        return out


def _quality(q: float) -> int:
    return int(max(0, min(255, round(255.0 * q)))) if math.isfinite(q) else 0


def _usec(t_s: float) -> int:
    return max(0, round(t_s * 1e6)) if math.isfinite(t_s) else 0


def optical_flow_rad(iv: FlowInterval) -> OpticalFlowRad:
    """PX4's message (OPTICAL_FLOW_RAD) for an interval; distance unknown (-1)."""
    return OpticalFlowRad(_usec(iv.t_s), max(0, round(iv.integration_s * 1e6)), iv.integrated_x_rad, iv.integrated_y_rad,
                          *iv.gyro_rad, quality=iv.quality)  # fmt: skip


def optical_flow(iv: FlowInterval, pixel_pitch_deg: float) -> OpticalFlow:
    """ArduPilot's message (OPTICAL_FLOW) for an interval: the flow rates in rad/s, the same
    motion in dezi-pixels of the camera over the interval, no distance (so no metric flow: 0)."""
    t = iv.integration_s
    rx, ry = (iv.integrated_x_rad / t, iv.integrated_y_rad / t) if t > 0 else (0.0, 0.0)
    px = 10.0 / (pixel_pitch_deg * DEG)
    return OpticalFlow(_usec(iv.t_s), round(iv.integrated_x_rad * px), round(iv.integrated_y_rad * px), 0.0, 0.0,
                       iv.quality, -1.0, rx, ry)  # fmt: skip


class FlowSensor:
    """The per-frame hook: an estimate (and the cross-track one) in, messages out.

    ``span_s``: the interval one estimate spans (the model's window plus one frame), over which
    the body rates are averaged; ``latency_s``: a frame's time minus its exposure."""

    def __init__(self, output: FlowOutput, telemetry: VehicleTelemetry, mount: str, span_s: float, frame_interval_s: float,
                 pixel_pitch_deg: float, rate_hz: float | None = None, latency_s: float = 0.0) -> None:  # fmt: skip
        if output is FlowOutput.OFF:
            raise ValueError("FlowSensor: optical_flow is off")
        self.output = output
        self.telemetry = telemetry
        self.mount = mount
        self.span_s = span_s
        self.frame_interval_s = frame_interval_s
        self.pixel_pitch_deg = pixel_pitch_deg
        self.latency_s = latency_s
        self.integrator = FlowIntegrator(rate_hz)
        self._last_t_s = math.nan
        self.sent = 0
        self.sent_valid = 0
        self.last: FlowFrame | None = None
        self.crosstrack: CrossTrackAVDM | None = None  # the companion's cross-track decode (set by Companion.build)

    def on_frame(self, along: Estimate, t_vehicle_s: float, cross_deg_s: float = math.nan,
                 cross_confidence: float = math.nan, along_raw_deg_s: float = math.nan) -> list[FlowMessage]:  # fmt: skip
        t_exp = t_vehicle_s - self.latency_s
        dt = t_exp - self._last_t_s
        if not (math.isfinite(dt) and 0 < dt <= 4 * self.frame_interval_s):
            dt = self.frame_interval_s  # the first frame, or after a gap: one frame's worth
        self._last_t_s = t_exp
        rates = self.telemetry.mean_rates_rad_s(t_exp - self.span_s, t_exp)
        need_gyro = self.output is FlowOutput.PX4 or self.mount == GIMBAL
        f = flow_frame(along, cross_deg_s, cross_confidence, rates, self.mount, t_exp, dt, need_gyro, along_raw_deg_s)
        self.last = f
        iv = self.integrator.add(f)
        if iv is None:
            return []
        self.sent += 1
        self.sent_valid += iv.quality > 0
        if self.output is FlowOutput.PX4:
            return [optical_flow_rad(iv)]
        return [optical_flow(iv, self.pixel_pitch_deg)]
