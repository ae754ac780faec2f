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

import dataclasses
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from avdm_common.camera import BODY, CameraGeometry
from avdm_common.configio import require
from avdm_common.errors import ConfigError, FrameError
from avdm_common.flowmsgs import FlowMessage, to_msg
from avdm_common.setpoints import Setpoint, VelocityNedSetpoint
from avdm_uav.confidence import ConfidenceConfig, Texture, TextureConfidence
from avdm_uav.control import Command, ControlLaw, ControllerConfig, TerrainFollower, level_command
from avdm_uav.derotation import Derotator
from avdm_uav.detectors import Detector, get_detector
from avdm_uav.flowsensor import FlowOutput, FlowSensor, flow_output
from avdm_uav.frameclock import FrameClock, Stamp
from avdm_uav.guidance import CruiseConfig, Guidance, SteadyConfig, SteadyFlight
from avdm_uav.link.flight import FlightLink
from avdm_uav.model import AVDM, AVDMConfig, Estimate, Invalid
from avdm_uav.model.crosstrack import CrossTrackAVDM
from avdm_uav.supervisor import Guard, Supervisor, SupervisorConfig
from avdm_uav.telemetry import VehicleTelemetry


@dataclass(frozen=True)
class CompanionConfig:
    detector: str = "avdm-cal"  # registry name (avdm-cal, avdm, hr, ...)
    roi_rows: int | None = 30  # central rows fed to the model (along the motion axis); null: all
    roi_cols: int | None = None  # central columns; null: all
    cruise_m_s: float = 3.0  # ground speed commanded along the course (a real autopilot stops without it)
    course_deg: float | None = None  # course over the ground, degrees from north; null: the heading at take-over
    crab_deg: float = 0.0  # heading minus course (climb-rate law): 0 looks along the track; else it flies crabwise
    derotation: bool = True  # remove the vehicle's own rotation (body rates over MAVLink) from the estimate
    camera_latency_s: float = 0.0  # a frame's timestamp minus its exposure time (0: it carries its exposure time)
    cruise_steps: tuple[tuple[float, float], ...] = ()  # [[seconds after take-over, speed m/s], ...]: a speed programme
    takeoff_height_m: float = 0.75  # a vehicle taken over on the ground climbs this high, hovers, then cruises
    takeoff_climb_m_s: float = 0.5  # ... at this rate
    optical_flow: Any = FlowOutput.OFF  # (a FlowOutput; Any as YAML reads a bare off as false) px4 (OPTICAL_FLOW_RAD) | ardupilot (OPTICAL_FLOW) | off: the companion as the EKF's flow sensor
    optical_flow_rate_hz: float | None = None  # flow messages per second (null: one per frame)

    def __post_init__(self) -> None:
        require(self.roi_rows is None or self.roi_rows >= 8, "roi_rows", "must be >= 8 (or null for all rows)")
        require(self.roi_cols is None or self.roi_cols >= 1, "roi_cols", "must be >= 1 (or null for all columns)")
        require(
            math.isfinite(self.cruise_m_s) and 0.0 <= self.cruise_m_s <= 20.0,
            "cruise_m_s",
            f"must be in [0, 20] m/s, got {self.cruise_m_s}",
        )
        require(self.course_deg is None or math.isfinite(self.course_deg), "course_deg", "must be a finite angle or null (auto)")
        require(math.isfinite(self.crab_deg) and -90.0 <= self.crab_deg <= 90.0, "crab_deg",
                f"must be in [-90, 90] deg, got {self.crab_deg}")  # fmt: skip
        require(isinstance(self.derotation, bool), "derotation", f"must be true or false, got {self.derotation!r}")
        require(math.isfinite(self.camera_latency_s) and 0.0 <= self.camera_latency_s <= 1.0, "camera_latency_s",
                f"must be in [0, 1] s, got {self.camera_latency_s}")  # fmt: skip
        try:
            steps = tuple((float(at), float(v)) for at, v in self.cruise_steps)
        except (TypeError, ValueError):
            raise ConfigError(
                f"cruise_steps: a list of [seconds after take-over, speed m/s], got {self.cruise_steps!r}"
            ) from None
        for at_s, speed in steps:
            require(math.isfinite(at_s) and at_s >= 0 and math.isfinite(speed) and 0 <= speed <= 20, "cruise_steps",
                    f"each step is [seconds after take-over >= 0, speed in [0, 20] m/s], got {[at_s, speed]}")  # fmt: skip
        require(list(steps) == sorted(steps), "cruise_steps", "must be in time order")
        require(math.isfinite(self.takeoff_height_m) and 0.2 <= self.takeoff_height_m <= 100.0, "takeoff_height_m",
                f"must be in [0.2, 100] m, got {self.takeoff_height_m}")  # fmt: skip
        require(math.isfinite(self.takeoff_climb_m_s) and 0.1 <= self.takeoff_climb_m_s <= 3.0, "takeoff_climb_m_s",
                f"must be in [0.1, 3] m/s, got {self.takeoff_climb_m_s}")  # fmt: skip
        object.__setattr__(self, "cruise_steps", steps)
        object.__setattr__(self, "optical_flow", flow_output(self.optical_flow))
        r = self.optical_flow_rate_hz
        ok = r is None or (isinstance(r, int | float) and not isinstance(r, bool) and math.isfinite(r) and 0 < r <= 1000)
        require(ok, "optical_flow_rate_hz", f"must be in (0, 1000] Hz or null (one message per frame), got {r!r}")

    @property
    def cruise(self) -> CruiseConfig:
        return CruiseConfig(self.cruise_m_s, self.course_deg, self.cruise_steps, crab_deg=self.crab_deg)

    def roi_shape(self, rows: int, cols: int) -> tuple[int, int]:
        r = rows if self.roi_rows is None else self.roi_rows
        c = cols if self.roi_cols is None else self.roi_cols
        require(r <= rows, "roi_rows", f"{r} is more than the camera's {rows} rows")
        require(c <= cols, "roi_cols", f"{c} is more than the camera's {cols} columns")
        return r, c


class CentreCrop:
    """The central ``rows x cols`` of a frame, moved ``row_offset`` rows down (toward the
    image bottom, the rear) and kept inside the frame."""

    def __init__(self, frame_shape: tuple[int, int], roi_shape: tuple[int, int], row_offset: int = 0) -> None:
        h, w = frame_shape
        r, c = roi_shape
        r0, c0 = (h - r) // 2, (w - c) // 2
        r0 = min(h - r, max(0, r0 + row_offset))
        self.frame_shape = frame_shape
        self.row_offset = r0 - (h - r) // 2
        self.rows = slice(r0, r0 + r)
        self.cols = slice(c0, c0 + c)
        self.full = (r, c) == (h, w)

    def __call__(self, frame: np.ndarray) -> np.ndarray:
        if getattr(frame, "shape", None) != self.frame_shape:
            raise FrameError(f"frame shape {getattr(frame, 'shape', None)} is not the camera's {self.frame_shape}")
        if self.full:
            return frame
        return np.ascontiguousarray(frame[self.rows, self.cols])


class NadirRows:
    """Which rows of the camera look straight down, for a region of interest centred on the
    nadir: ``v / h`` is defined there, and a region that looks ahead or behind the vehicle
    reads the slope of the terrain as a change of height (a multirotor cruising at 3 m/s
    pitches 5 deg nose down, so a body-fixed camera looks 5 deg behind it).

    A row ``n`` rows toward the image bottom looks ``n`` pixel pitches further back; the
    optical axis looks ``tilt_deg`` forward of the body's z axis, and with a body-fixed camera
    the body's pitch (nose up > 0) turns it forward too. The nadir is at
    ``(pitch + tilt) / pixel_pitch`` rows below the centre; a gimbal holds the pitch at 0."""

    def __init__(self, camera: CameraGeometry) -> None:
        self.camera = camera

    def offset_rows(self, pitch_rad: float) -> int:
        c = self.camera
        pitch_deg = math.degrees(pitch_rad) if c.mount == BODY and math.isfinite(pitch_rad) else 0.0
        return round((pitch_deg + c.tilt_deg) / c.pixel_pitch_deg)


class Companion:
    """Frames in, commands out: the crop, the detector, rotation compensation and the controller."""

    def __init__(self, detector: Detector, follower: TerrainFollower, crop: CentreCrop | None = None,
                 derotator: Derotator | None = None, confidence: TextureConfidence | None = None,
                 flow: FlowSensor | None = None) -> None:  # fmt: skip
        self.detector = detector
        self.flow = flow  # the autopilot's optical-flow sensor (optical_flow: px4 | ardupilot), or None
        self.flow_out: list[FlowMessage] = []  # the flow messages the last frame made, for the link
        self.follower = follower
        self.crop = crop
        self.derotator = derotator
        self.confidence = confidence
        self.texture: Texture | None = None  # the last frame's texture verdict
        self.clock_shift_s = 0.0  # the camera's clock restarts so far: add to a frame's time for the vehicle's clock

    def _reset_vision(self) -> None:
        """The model, the cross-track decode's transposed instance and the confidence start again."""
        self.detector.reset()
        if self.flow is not None and self.flow.crosstrack is not None:
            self.flow.crosstrack.reset()
        if self.confidence is not None:
            self.confidence.reset()

    def restart_vision(self, clock_shift_s: float = 0.0) -> None:
        """The camera's clock restarted, ``clock_shift_s`` from where it was (add it to a new
        time for the old clock's): the model, the confidence and the filter start again (their
        state is in the old clock); omega_set stays; rotation compensation keeps matching
        frames with the vehicle's rates through the shift."""
        if math.isfinite(clock_shift_s):
            self.clock_shift_s += clock_shift_s
        self._reset_vision()
        self.follower.rebase()

    @property
    def roi_row_offset(self) -> int:
        return self.crop.row_offset if self.crop is not None else 0

    def recentre(self, row_offset: int) -> bool:
        """Move the region of interest ``row_offset`` rows from the image centre (toward the
        rear for > 0); the model starts again on the new rows (its delay lines hold the old
        ones' pixels). True if it moved."""
        crop = self.crop
        if crop is None or crop.full or row_offset == crop.row_offset:
            return False
        moved = CentreCrop(crop.frame_shape, (crop.rows.stop - crop.rows.start, crop.cols.stop - crop.cols.start), row_offset)
        if moved.row_offset == crop.row_offset:
            return False
        self.crop = moved
        self._reset_vision()
        return True

    @classmethod
    def build(cls, model: AVDMConfig, companion: CompanionConfig, controller: ControllerConfig, camera: CameraGeometry,
              telemetry: VehicleTelemetry | None = None, confidence: ConfidenceConfig | None = None) -> Companion:  # fmt: skip
        """The companion a flight flies with: ``model`` is the model config for the region of
        interest (``load_settings`` gives it so); the detector by its registry name; rotation
        compensation from ``telemetry``'s body rates and the camera's mounting (none without
        telemetry or with ``derotation: false``)."""
        roi = companion.roi_shape(*camera.shape)
        derotator = None
        if telemetry is not None and companion.derotation:
            derotator = Derotator(telemetry, camera.mount, model.window_s, 1.0 / camera.frame_rate_hz, companion.camera_latency_s)
        detector = get_detector(companion.detector, model, shape=roi)
        crop = CentreCrop(camera.shape, roi, NadirRows(camera).offset_rows(0.0))
        conf = confidence if confidence is not None else ConfidenceConfig()
        texture = TextureConfidence(conf, camera.pixel_pitch_deg) if conf.enabled else None
        flow = None
        if telemetry is not None and companion.optical_flow is not FlowOutput.OFF:
            frame_s = 1.0 / camera.frame_rate_hz
            flow = FlowSensor(companion.optical_flow, telemetry, camera.mount, model.window_s + frame_s, frame_s,
                              camera.pixel_pitch_deg, companion.optical_flow_rate_hz, companion.camera_latency_s)  # fmt: skip
            # the cross-track decode: the detector's own window when it is an AVDM, else its own along-track instance
            flow.crosstrack = CrossTrackAVDM(model, roi, along=detector if isinstance(detector, AVDM) else None)
        return cls(detector, TerrainFollower(controller), crop, derotator, texture, flow)

    def on_frame(self, frame: np.ndarray, t_s: float, steady: bool = True,
                 speed_ratio: float = math.nan) -> tuple[Estimate, Command]:  # fmt: skip
        """A frame taken at ``t_s`` (the vehicle's clock); ``steady``: the flight is steady
        enough to calibrate on; ``speed_ratio``: its speed along the course over the cruise
        (NaN: not known; the calibration reads the estimates at the cruise)."""
        if self.crop is not None:
            frame = self.crop(frame)
        est = self.detector.step(frame, t_s)
        flow2d = self.flow.crosstrack.step(frame, t_s, est) if self.flow is not None and self.flow.crosstrack else None
        t_vehicle_s = t_s + self.clock_shift_s  # the frame's time on the clock the body rates carry
        # What this frame changes in the estimate, made in one replace (``valid`` and
        # ``confidence``, read below, are the detector's: derotation changes neither).
        changes: dict[str, Any] = {} if self.derotator is None else self.derotator.changes(est, t_vehicle_s)
        if self.confidence is not None:
            rot = math.nan
            if self.derotator is not None:  # the rotation over the confidence's own lag, not the model's window
                rot = self.derotator.rotation_deg_s(t_vehicle_s, self.confidence.config.motion_lag_s)
            self.texture = tex = self.confidence.update(frame, t_s, rot)
            if est.valid and not tex.confident:  # noise alone, a uniform grey, stripes along the track
                changes.update(omega_deg_s=math.nan, valid=False, reason=Invalid.NO_TEXTURE, confidence=0.0)
            elif est.valid:  # the model's own confidence (1 if it has none) times the texture's level
                own = est.confidence if math.isfinite(est.confidence) else 1.0
                changes["confidence"] = own * tex.level
        if self.crop is not None and self.crop.row_offset:
            changes["roi_row_offset"] = self.crop.row_offset
        if changes:
            est = dataclasses.replace(est, **changes)
        if self.flow is not None:
            if flow2d is not None and flow2d.valid:
                self.flow_out = self.flow.on_frame(est, t_vehicle_s, flow2d.cross_deg_s, flow2d.confidence, flow2d.along_deg_s)
            else:
                self.flow_out = self.flow.on_frame(est, t_vehicle_s)
        return est, self.follower.update(est, t_s, steady, speed_ratio)


class Takeoff:
    """From the ground to a steady hover at ``height_m``, by velocity setpoints (PX4's offboard
    take-off: a climb asked of a landed, armed vehicle), before any cruise or calibration: a
    vehicle on the ground sees no motion, and calibrating there reads the decoder's ceiling.

    Climb at ``climb_m_s`` until the altitude is ``height_m`` above where it started (slowing
    over the last 0.3 m), then hover until it is steady (speed under 0.2 m/s, climb under
    0.1 m/s, body rates under 10 deg/s) for ``SETTLE_S``. Not off the ground (``in_air`` and
    0.1 m up) within ``TIMEOUT_S``: failed (a disarmed vehicle, a broken motor)."""

    SETTLE_S = 1.0
    TIMEOUT_S = 20.0

    def __init__(self, height_m: float, climb_m_s: float, ground_altitude_m: float, now_s: float) -> None:
        self.height_m = height_m
        self.climb_m_s = climb_m_s
        self.ground_altitude_m = ground_altitude_m
        self.started_s = now_s
        self.airborne = False
        self._steady_since_s = math.nan
        self.done = False
        self.failed: str | None = None

    def setpoint(self, telemetry: VehicleTelemetry, in_air: bool | None, now_s: float) -> Setpoint:
        alt = telemetry.altitude_m
        if not math.isfinite(self.ground_altitude_m) and math.isfinite(alt):
            self.ground_altitude_m = alt
        up_m = alt - self.ground_altitude_m if math.isfinite(alt) and math.isfinite(self.ground_altitude_m) else math.nan
        if not self.airborne and in_air is not False and math.isfinite(up_m) and up_m > 0.1:
            self.airborne = True
        if not self.airborne and now_s - self.started_s > self.TIMEOUT_S:
            self.failed = f"the vehicle did not take off within {self.TIMEOUT_S:g} s (armed? in OFFBOARD?)"
        left_m = self.height_m - up_m if math.isfinite(up_m) else self.height_m
        climb = min(self.climb_m_s, max(0.0, left_m / 0.3 * self.climb_m_s)) if left_m > 0.02 else 0.0
        if not self.airborne:
            climb = self.climb_m_s  # off the ground first
        vn, ve, vd = telemetry.velocity_ned_m_s
        rates = telemetry.rates[-1] if telemetry.rates else None
        calm = (
            self.airborne
            and left_m <= 0.05
            and math.isfinite(vn)
            and math.hypot(vn, ve) < 0.2
            and abs(vd) < 0.1
            and (rates is None or max(abs(rates.p_rad_s), abs(rates.q_rad_s), abs(rates.r_rad_s)) < math.radians(10.0))
        )
        if not calm:
            self._steady_since_s = math.nan
        elif not math.isfinite(self._steady_since_s):
            self._steady_since_s = now_s
        elif now_s - self._steady_since_s >= self.SETTLE_S:
            self.done = True
        return VelocityNedSetpoint(0.0, 0.0, -climb)


FOLLOWER_RESET = "follower reset: calibration starts"  # the event logged when the controller is reset
VERTICAL_LIMITS = "the autopilot limits vertical velocity to"  # the event logged when the law keeps to them
_LIMITS_TEXT = re.compile(re.escape(VERTICAL_LIMITS) + r" (\S+) m/s up, (\S+) m/s down")


def vertical_limits_text(limits: tuple[float, float]) -> str:
    """The event's text: the values exact (``repr``), so a replay applies what the flight did."""
    return f"{VERTICAL_LIMITS} {limits[0]!r} m/s up, {limits[1]!r} m/s down"


CALIBRATED_ON_RISE = "the ground rose under the calibration: calibrated on the level flight so far, omega_set"
_RISE_TEXT = re.compile(re.escape(CALIBRATED_ON_RISE) + r" (\S+) deg/s")


def _numbers_of(pattern: re.Pattern[str], text: str) -> tuple[float, ...] | None:
    """The numbers ``pattern``'s groups hold at the start of ``text``; None if it does not match
    or a group is no number."""
    m = pattern.match(text)
    if m is None:
        return None
    try:
        return tuple(float(g) for g in m.groups())
    except ValueError:
        return None


def calibrated_on_rise_of(text: str) -> float | None:
    """The omega_set of a ``CALIBRATED_ON_RISE`` event (exact); None for any other text."""
    found = _numbers_of(_RISE_TEXT, text)
    return None if found is None else found[0]


def vertical_limits_of(text: str) -> tuple[float, float] | None:
    """The limits of a ``vertical_limits_text`` event; None for any other text."""
    found = _numbers_of(_LIMITS_TEXT, text)
    return None if found is None else (found[0], found[1])


class PilotStep(NamedTuple):
    """What one frame did: its estimate, the controller's command (the neutral one before the
    vehicle was ours), whether a setpoint went out, whether the command is the controller's,
    and the setpoint the link holds now (the supervisor's say included)."""

    estimate: Estimate
    command: Command
    sent: bool
    active: bool
    setpoint: Setpoint
    steady: bool  # what the controller was told: the flight is steady enough to calibrate on
    guard: Guard = Guard.NOMINAL  # what the supervisor did with the command
    speed_ratio: float = math.nan  # ... and its speed along the course over the cruise (NaN: not known)


class OffboardPilot:
    """The companion flying through a flight link (pymavlink or MAVSDK, real or in memory).

    Until the link has the vehicle in OFFBOARD / GUIDED it streams the neutral setpoint (a
    hover); from then on the guidance's: the cruise along the course with the controller's
    vertical command, starting with its calibration, which waits for a steady cruise. The
    ``Supervisor`` has the last word on every setpoint (frames that stop, vision that goes,
    the ceiling) and says when to hand the vehicle back; the ``FrameClock`` keeps frames with
    a broken time from the model and the controller.
    """

    def __init__(self, companion: Companion, link: FlightLink, guidance: Guidance, telemetry: VehicleTelemetry,
                 on_event: Callable[[float, str], None] | None = None, steady: SteadyConfig | None = None,
                 camera: CameraGeometry | None = None, supervisor: SupervisorConfig | None = None,
                 land: bool = False, takeoff: CompanionConfig | None = None) -> None:  # fmt: skip
        self.companion = companion
        self.link = link
        self.guidance = guidance
        self.telemetry = telemetry
        self.steady = SteadyFlight(steady if steady is not None else SteadyConfig(), guidance)
        c = companion.follower.config
        self.neutral = level_command(c.law, c.hover_thrust)  # the command logged while the neutral setpoint streams
        self.supervisor = Supervisor(supervisor if supervisor is not None else SupervisorConfig(), c)
        self.frame_clock = FrameClock()
        self.land = land  # hand back by landing, not Hold / Loiter
        self.companion_config = takeoff if takeoff is not None else CompanionConfig()
        self.following = False
        self.on_event = on_event
        self._link_state = str(link.state)
        self.nadir = NadirRows(camera) if camera is not None else None
        self._centred = False  # the region of interest was put on the nadir in this cruise
        self._off_since_s = math.nan  # since when the nadir has been 2 rows or more from the region
        self._setpoint: Setpoint = guidance.neutral()
        self._calibrated = False
        self._handed_back = False
        self._events_seen = 0
        self._rejected_logged: dict[str, int] = {}
        self._timers_started = False
        self.takeoff: Takeoff | None = None  # under way while not None and not done
        self.took_off = False
        self.vertical_limits_m_s: tuple[float, float] | None = None  # the autopilot's, once flown within
        # calibrated on rising ground: the frames' times (first, last) of the level flight omega_set came from
        self.calibration_reference_s: tuple[float, float] | None = None

    @property
    def hand_back_reason(self) -> str | None:
        """Why the supervisor handed the vehicle back (None: it has not)."""
        return self.supervisor.hand_back_reason

    def _event(self, t_s: float, text: str) -> None:
        if self.on_event is not None:
            self.on_event(t_s, text)

    def _poll_link(self, now_s: float, t_s: float) -> bool:
        """Handle what has arrived; True if the vehicle is ours (read once: MAVSDK's handshake
        thread may change it meanwhile)."""
        link = self.link
        link.receive(now_s)
        if str(link.state) != self._link_state:
            self._event(t_s, f"link {self._link_state} -> {link.state}" + (f": {link.reason}" if link.reason else ""))
            self._link_state = str(link.state)
        active = link.active
        limits = link.vertical_limits_m_s
        if limits is not None and limits != self.vertical_limits_m_s:
            self._limit_vertical(t_s, limits)
        if not active and self.following:  # lost (the link, a mode change): calibrate again when it is back
            self.following = False
            self.takeoff = None
        return active

    def _limit_vertical(self, t_s: float, limits: tuple[float, float]) -> None:
        """Fly within the autopilot's vertical velocity limits (``TerrainFollower.limit_vertical``;
        the supervisor's climbs too), and say so, and say when they leave the law's clamps
        unequal: over a noisy estimate unequal clamps turn the noise into a climb (docs/SITL.md)."""
        self.vertical_limits_m_s = limits
        f = self.companion.follower
        own = f.configured
        c = f.limit_vertical(*limits)
        self.supervisor.controller = c
        text = vertical_limits_text(limits)
        if (c.max_climb_m_s, c.max_descent_m_s) != (own.max_climb_m_s, own.max_descent_m_s):
            text += (f": the controller's clamps {own.max_climb_m_s:g} / {own.max_descent_m_s:g} m/s become "
                     f"{c.max_climb_m_s:g} / {c.max_descent_m_s:g}")  # fmt: skip
        if c.law is ControlLaw.CLIMB_RATE and not math.isclose(c.max_climb_m_s, c.max_descent_m_s):
            text += " (unequal: the estimate's noise averages to a climb; equal limits fly truer)"
        self._event(t_s, text)

    def _take_over(self, t_s: float, now_s: float) -> None:
        if self.link.vehicle.in_air is False and not self.took_off:  # on the ground: take off first
            c = self.companion_config
            self.takeoff = Takeoff(c.takeoff_height_m, c.takeoff_climb_m_s, self.telemetry.altitude_m, now_s)
            self.supervisor.start(now_s, self.telemetry.altitude_m)  # the start is the ground
            self.following = True
            self._event(t_s, f"on the ground: take off to {c.takeoff_height_m:g} m, hover, then cruise")
            return
        self._start_cruise(t_s, now_s, self.telemetry.altitude_m)

    def _start_cruise(self, t_s: float, now_s: float, start_altitude_m: float) -> None:
        self.companion.follower.reset()  # calibration starts once the vehicle is ours
        self.guidance.take_over(self.telemetry.heading_deg, t_s)
        self.steady.reset()
        self.supervisor.start(now_s, start_altitude_m)
        self._centred = False
        self._calibrated = False
        self.calibration_reference_s = None
        self.following = True
        self._event(t_s, FOLLOWER_RESET)
        self._event(t_s, f"cruise {self.guidance.cruise.speed_m_s:g} m/s on course {self.guidance.course_deg:.1f} deg")

    def on_frame(self, frame: np.ndarray, t_s: float, now_s: float) -> PilotStep | None:
        """Process a frame taken at ``t_s`` (the vehicle's clock), at ``now_s`` (the loop's);
        None if its time was not believed (``FrameClock``): it never reaches the model.

        What has arrived is handled first, so the frame meets every body rate sent before it
        was handed over (rotation compensation uses those up to its exposure only: its
        replay, from the logged rates, removes the same)."""
        link = self.link
        active = self._poll_link(now_s, t_s)
        if active and not self.following:
            self._take_over(t_s, now_s)
        old_offset = self.frame_clock.offset_s
        stamp = self.frame_clock.check(t_s, now_s)
        if stamp not in (Stamp.OK, Stamp.RESTART):
            n = self._rejected_logged.get(str(stamp), 0)
            if n < 10 or n % 1000 == 0:  # bounded: a camera that stamps every frame NaN logs no flood
                self._event(now_s, f"frame {stamp}: t = {t_s!r} s ignored" + (" (further ones counted)" if n == 9 else ""))
            self._rejected_logged[str(stamp)] = n + 1
            self._supervise_idle(now_s)
            link.service(now_s)
            return None
        if stamp is Stamp.RESTART:
            self.companion.restart_vision(self.frame_clock.offset_s - old_offset)
            self.guidance.shift_clock(old_offset - self.frame_clock.offset_s)
            self.steady.reset()
            self._event(now_s, f"the camera's clock restarted (now t = {t_s:.3f} s): the model and the filter start again")
        steady = active and self.steady.update(self.telemetry, t_s)
        if steady:
            self._follow_nadir(t_s)
        speed_ratio = self.steady.speed_ratio if active else math.nan
        est, cmd = self.companion.on_frame(frame, t_s, steady, speed_ratio)
        for m in self.companion.flow_out:  # the optical flow, whether the vehicle is ours or not
            link.send_sensor(to_msg(m), now_s)
        self.companion.flow_out = []
        sup = self.supervisor
        if active and self.takeoff is not None:
            to = self.takeoff
            setpoint = to.setpoint(self.telemetry, self.link.vehicle.in_air, now_s)
            if to.failed is not None and sup.hand_back_reason is None:
                sup.hand_back_reason = f"take-off failed: {to.failed}"
            if to.done:
                self.takeoff, self.took_off = None, True
                self._event(
                    t_s, f"airborne and steady at {self.telemetry.altitude_m - to.ground_altitude_m:.2f} m: the cruise starts"
                )
                self._start_cruise(t_s, now_s, to.ground_altitude_m)
            cmd = self.neutral
            setpoint = sup.on_frame(now_s, est, cmd, setpoint, self.telemetry.altitude_m, 0.0, setpoint, False)
        elif active:
            tel = self.telemetry
            altitude_m = tel.altitude_m
            speed = tel.ground_speed_m_s if math.isfinite(tel.ground_speed_m_s) else self.guidance.speed_m_s
            if not self._calibrated and math.isfinite(cmd.omega_set_deg_s):
                self._calibrated = True
                sup.calibrated(cmd.omega_set_deg_s, self.guidance.speed_m_s, altitude_m)
                if math.isfinite(sup.ceiling_m):
                    self._event(t_s, f"ceiling {sup.ceiling_m - sup.start_altitude_m:.2f} m above the start")
            setpoint = self.guidance.setpoint(cmd, tel, t_s)
            climb = -tel.velocity_ned_m_s[2]
            setpoint = sup.on_frame(now_s, est, cmd, setpoint, altitude_m, speed, self.guidance.hold(t_s), steady, climb)
            if math.isfinite(sup.rise_reference_m):  # the ground rose under the calibration's level flight
                first, last = sup.rising.span_s
                self.calibration_reference_s = (first - now_s + t_s, last - now_s + t_s)  # on the frames' clock
                self._calibrate_on_rise(t_s, sup.rise_reference_m)
                sup.rise_reference_m = math.nan
        else:
            cmd, setpoint = self.neutral, self.guidance.neutral()
        self._send(setpoint, now_s)
        before = link.setpoints_sent
        link.service(now_s)
        return PilotStep(est, cmd, link.setpoints_sent > before, active, setpoint, steady, sup.guard, speed_ratio)

    def _calibrate_on_rise(self, t_s: float, reference_m: float) -> None:
        """The ground has risen a third of the reference height under the calibration's level
        flight (``Supervisor``, ``RisingGround``): omega_set from the reference height at the
        cruise now, so the law follows from the next frame. Said in an event that replay reads
        (``CALIBRATED_ON_RISE``, omega_set exactly)."""
        omega_set = math.degrees(self.guidance.speed_m_s / reference_m)
        if self.companion.follower.calibrate_on(t_s, omega_set):
            self._event(t_s, f"{CALIBRATED_ON_RISE} {omega_set!r} deg/s (reference height {reference_m:.3f} m)")

    def _send(self, setpoint: Setpoint, now_s: float) -> None:
        self._setpoint = setpoint
        self.link.set_setpoint(setpoint)
        self._flush_events()
        if self.supervisor.hand_back_reason is not None and not self._handed_back:
            self._handed_back = True
            if self.land:
                self.link.leave(now_s, land=True)
            else:
                self.link.leave(now_s)

    def _flush_events(self) -> None:
        events = self.supervisor.stats.events
        if len(events) < self._events_seen:
            self._events_seen = 0
        for t, text in events[self._events_seen :]:
            self._event(t, text)
        self._events_seen = len(events)

    def _supervise_idle(self, now_s: float) -> None:
        held = self.supervisor.tick(now_s, self.link.active, self._setpoint)
        if held is not None:
            self._send(held, now_s)
        else:
            self._flush_events()

    def _follow_nadir(self, t_s: float) -> None:
        """Put the region of interest on the nadir once the cruise is steady (before the
        calibration window), and again if the cruise's pitch moves it 2 rows or more for 1 s
        (a new speed): rarely, as each move restarts the model."""
        if self.nadir is None:
            return
        want = self.nadir.offset_rows(self.telemetry.pitch_rad)
        have = self.companion.roi_row_offset
        if not self._centred:
            self._centred = True
            if self.companion.recentre(want):
                self._event(t_s, f"region of interest on the nadir: {want:+d} rows")
            return
        if abs(want - have) < 2:
            self._off_since_s = math.nan
            return
        if not math.isfinite(self._off_since_s):
            self._off_since_s = t_s
        elif t_s - self._off_since_s >= 1.0 and self.companion.recentre(want):
            self._event(t_s, f"region of interest on the nadir: {want:+d} rows")
            self._off_since_s = math.nan

    def idle(self, now_s: float) -> None:
        """No frame this time round: the supervisor's timers run, the link is serviced."""
        active = self._poll_link(now_s, now_s)
        if active and not self.following:  # the timers start when the vehicle is ours, frames or not
            offset = self.frame_clock.offset_s
            if math.isfinite(offset):
                self._take_over(now_s - offset, now_s)  # in the camera's clock
            elif not math.isfinite(self.supervisor.start_altitude_m) and not self._timers_started:
                self._timers_started = True
                self.supervisor.start(now_s, self.telemetry.altitude_m)
        self._supervise_idle(now_s)
        self.link.service(now_s)
