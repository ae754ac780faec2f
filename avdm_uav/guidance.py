"""Guidance: the whole setpoint the autopilot is sent, the cruise around the controller's vertical command.

A real autopilot obeys every axis of a velocity setpoint: a vertical command alone, with
north and east left at 0, brakes the vehicle to a hover, v/h falls to 0 and the controller
descends into the ground. So the companion commands the cruise itself:

- climb-rate law: ``VelocityNedSetpoint`` of the cruise speed along the course (north,
  east), the law's climb rate (down = -climb), and the course as the yaw (the camera's image
  top then looks along the track);
- thrust law (the paper's lift law): ``AttitudeSetpoint`` whose pitch and roll hold the
  cruise against the autopilot's velocity telemetry (a PI loop on the speed along the
  course and a P loop across it), yawed to the course, with the collective thrust that gives
  the law's lift vertically (``thrust / (cos roll cos pitch)``).

The course is the configured one, or (``course_deg: null``) the heading the vehicle had when
the companion took over. Before that, and whenever it flies no cruise, the neutral setpoint
is a hover: zero velocity (climb-rate law) or level at hover thrust (thrust law).

``SteadyFlight`` says when the flight is steady enough to calibrate on: the speed within a
tolerance of the cruise and the body rates small, for a while. omega_set must never come
from the acceleration out of a hover. It also gives the speed along the course as a share of
the cruise (``speed_ratio``): within the tolerance the vehicle may still be a few per cent
short of the cruise, and omega = v / h is that much short of what the cruise will see.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from avdm_common.configio import require
from avdm_common.errors import ConfigError
from avdm_common.setpoints import AttitudeSetpoint, Setpoint, VelocityNedSetpoint
from avdm_uav.control import Command, ControlLaw
from avdm_uav.telemetry import RAD_TO_DEG, VehicleTelemetry

DEG_TO_RAD = math.pi / 180.0


@dataclass(frozen=True)
class CruiseConfig:
    speed_m_s: float  # the cruise speed over the ground along the course
    course_deg: float | None  # degrees from north; None: the heading at take-over
    steps: tuple[tuple[float, float], ...] = ()  # (seconds after take-over, new speed m/s): a speed programme
    pitch_per_m_s_deg: float = 4.0  # thrust law: pitch per m/s of speed error along the course
    pitch_integral_deg_per_m: float = 2.0  # ... and per m of its integral
    roll_per_m_s_deg: float = 4.0  # thrust law: roll per m/s of velocity across the course
    max_tilt_deg: float = 20.0  # thrust law: the largest pitch and roll it asks for
    crab_deg: float = 0.0  # the heading flown minus the course (climb-rate law only): 0 keeps the image top along the track


def quaternion_from_euler(roll_rad: float, pitch_rad: float, yaw_rad: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) of the ZYX Euler angles (yaw, then pitch, then roll), NED / FRD."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


class Guidance:
    """The controller's vertical command and the cruise, as the setpoint for the autopilot."""

    def __init__(self, cruise: CruiseConfig, law: ControlLaw, hover_thrust: float) -> None:
        if cruise.crab_deg != 0.0 and law is not ControlLaw.CLIMB_RATE:
            raise ConfigError("crab_deg: flying crabwise needs the climb-rate law (the thrust law's attitude holds the course)")
        self.cruise = cruise
        self.law = law
        self.hover_thrust = hover_thrust
        self.course_deg = math.nan  # fixed at take-over
        self.taken_over_s = math.nan
        self.speed_m_s = cruise.speed_m_s  # the cruise speed now (the programme's steps change it)
        self._integral_m = 0.0
        self._last_t_s = math.nan

    def neutral(self) -> Setpoint:
        """A hover: what is streamed before the companion has the vehicle."""
        if self.law is ControlLaw.CLIMB_RATE:
            return VelocityNedSetpoint(0.0, 0.0, 0.0)
        return AttitudeSetpoint((1.0, 0.0, 0.0, 0.0), self.hover_thrust)

    def take_over(self, heading_deg: float, t_s: float = math.nan) -> None:
        """The companion has the vehicle (at ``t_s``): the course is fixed now (the configured
        one, or the vehicle's heading; north if that is unknown), the speed programme starts."""
        c = self.cruise.course_deg
        self.course_deg = (c if c is not None else (heading_deg if math.isfinite(heading_deg) else 0.0)) % 360.0
        self.taken_over_s = t_s
        self.speed_m_s = self.cruise.speed_m_s
        self._integral_m = 0.0
        self._last_t_s = math.nan

    @property
    def heading_deg(self) -> float:
        """The yaw asked for: the course, turned by ``crab_deg`` (NaN before the take-over)."""
        return (self.course_deg + self.cruise.crab_deg) % 360.0

    @property
    def cruise_ne_m_s(self) -> tuple[float, float]:
        c = self.course_deg * DEG_TO_RAD if math.isfinite(self.course_deg) else 0.0
        return self.speed_m_s * math.cos(c), self.speed_m_s * math.sin(c)

    def _programme(self, t_s: float) -> None:
        if self.cruise.steps and math.isfinite(self.taken_over_s):
            since = t_s - self.taken_over_s
            self.speed_m_s = next((v for at, v in reversed(self.cruise.steps) if since >= at), self.cruise.speed_m_s)

    def setpoint(self, command: Command, telemetry: VehicleTelemetry, t_s: float) -> Setpoint:
        """The setpoint for ``command`` at ``t_s`` with the cruise around it."""
        if not math.isfinite(self.course_deg):
            self.take_over(telemetry.heading_deg, t_s)
        self._programme(t_s)
        north_m_s, east_m_s = self.cruise_ne_m_s
        if command.law is ControlLaw.CLIMB_RATE:
            return VelocityNedSetpoint(north_m_s, east_m_s, -command.climb_rate_m_s, yaw_deg=self.heading_deg)
        return self._attitude(command, telemetry, t_s)

    def hold(self, t_s: float) -> VelocityNedSetpoint:
        """The altitude held (vz = 0) with the cruise on, whatever the law: what goes out when
        the vision has nothing to say (the thrust law's lift = weight holds no altitude)."""
        self._programme(t_s)
        north_m_s, east_m_s = self.cruise_ne_m_s
        yaw = self.heading_deg if math.isfinite(self.course_deg) else None
        return VelocityNedSetpoint(north_m_s, east_m_s, 0.0, yaw_deg=yaw)

    def shift_clock(self, delta_s: float) -> None:
        """The camera's clock restarted ``delta_s`` seconds from where it was: the times kept move with it."""
        if math.isfinite(self.taken_over_s):
            self.taken_over_s += delta_s
        self._last_t_s = math.nan

    def _attitude(self, command: Command, telemetry: VehicleTelemetry, t_s: float) -> AttitudeSetpoint:
        c = self.cruise
        course = self.course_deg * DEG_TO_RAD
        vn, ve, _ = telemetry.velocity_ned_m_s
        pitch_deg = roll_deg = 0.0
        if math.isfinite(vn) and math.isfinite(ve):
            along = vn * math.cos(course) + ve * math.sin(course)
            across = -vn * math.sin(course) + ve * math.cos(course)  # to the right of the course
            error = self.speed_m_s - along
            dt = t_s - self._last_t_s if math.isfinite(self._last_t_s) else 0.0
            if 0.0 < dt < 0.5:
                limit_m = c.max_tilt_deg / max(c.pitch_integral_deg_per_m, 1e-9)
                self._integral_m = min(limit_m, max(-limit_m, self._integral_m + error * dt))
            self._last_t_s = t_s
            # nose down (negative pitch) to speed up; right wing down (positive roll) to go right
            pitch_deg = -(c.pitch_per_m_s_deg * error + c.pitch_integral_deg_per_m * self._integral_m)
            roll_deg = -c.roll_per_m_s_deg * across
        pitch_deg = min(c.max_tilt_deg, max(-c.max_tilt_deg, pitch_deg))
        roll_deg = min(c.max_tilt_deg, max(-c.max_tilt_deg, roll_deg))
        roll, pitch = roll_deg * DEG_TO_RAD, pitch_deg * DEG_TO_RAD
        thrust = min(1.0, command.thrust_norm / (math.cos(roll) * math.cos(pitch)))  # the law's lift, vertically
        return AttitudeSetpoint(quaternion_from_euler(roll, pitch, course), thrust)


@dataclass(frozen=True)
class SteadyConfig:
    speed_tolerance: float = 0.1  # |speed along the course / cruise - 1| below this ...
    max_rate_deg_s: float = 15.0  # ... and every body rate below this ...
    hold_s: float = 0.3  # ... for this long: steady
    leave_tolerance: float = 0.2  # once steady, it stays so while the speed is within this of the cruise

    def __post_init__(self) -> None:
        require(0 < self.speed_tolerance <= self.leave_tolerance < 1, "leave_tolerance",
                f"must be in [speed_tolerance, 1), got {self.leave_tolerance!r} (speed_tolerance {self.speed_tolerance!r})")  # fmt: skip


class SteadyFlight:
    """Steady enough to calibrate on: at the cruise speed, not rotating, for ``hold_s``.

    A hysteresis on the speed: steady is entered within ``speed_tolerance`` of the cruise (the
    acceleration out of a hover kept out) and left beyond ``leave_tolerance`` (a gust's
    excursion is no transient: each calibration estimate is read at the cruise anyway, times
    ``1 / speed_ratio``). Without it, in gusts with an EKF's velocity wander every steady
    stretch was shorter than the calibration's settle and window (docs/SITL.md). The rates
    have no hysteresis: a rotating camera is not measuring v / h.

    Without velocity telemetry (a vehicle that does not send LOCAL_POSITION_NED) the speed
    is not checked; without rates, the rates are not."""

    def __init__(self, config: SteadyConfig, guidance: Guidance) -> None:
        self.config = config
        self.guidance = guidance
        self._since_s = math.nan
        self._steady = False
        self.speed_ratio = math.nan  # the speed along the course / the cruise at the last update; NaN: not known

    def update(self, telemetry: VehicleTelemetry, t_s: float) -> bool:
        c, g = self.config, self.guidance
        ok = True
        self.speed_ratio = math.nan
        vn, ve, _ = telemetry.velocity_ned_m_s
        speed = g.speed_m_s
        if math.isfinite(vn) and math.isfinite(ve) and speed > 0 and math.isfinite(g.course_deg):
            course = g.course_deg * DEG_TO_RAD
            along = vn * math.cos(course) + ve * math.sin(course)
            self.speed_ratio = along / speed
            ok = abs(self.speed_ratio - 1.0) <= (c.leave_tolerance if self._steady else c.speed_tolerance)
        if ok and telemetry.rates:
            last = telemetry.rates[-1]
            ok = max(abs(last.p_rad_s), abs(last.q_rad_s), abs(last.r_rad_s)) * RAD_TO_DEG <= c.max_rate_deg_s
        if not ok:
            self._since_s = math.nan
            self._steady = False
            return False
        if not math.isfinite(self._since_s):
            self._since_s = t_s
        self._steady = t_s - self._since_s >= c.hold_s
        return self._steady

    def reset(self) -> None:
        self._since_s = math.nan
        self._steady = False
        self.speed_ratio = math.nan
