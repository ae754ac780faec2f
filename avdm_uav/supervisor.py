"""The supervisor: what the vehicle is told when the vision, the camera or the data go wrong.

Pure logic, like the controller: given the loop's clock, what each frame gave (or that none
came), the controller's command, the guidance's setpoint and the vehicle's telemetry, it
returns the setpoint that goes out and, when it is time, the reason to hand the vehicle back.
Both flight links (pymavlink, MAVSDK) fly what it returns; the link itself stops streaming
when the autopilot's heartbeat is lost (``avdm_uav.link.session``).

Rules (``SupervisorConfig``):

- **No frame** for ``frame_timeout_s`` (a stalled or frozen camera, a dead stream): brake to a
  hover at the current altitude (a zero velocity setpoint, whatever the law). Still none after
  ``vision_lost_s``: hand the vehicle back (Hold / Loiter) and stop streaming. A frame whose
  timestamp is rejected (``FrameClock``) is no frame.
- **No usable vision** while following (invalid or low-confidence estimates): the altitude is
  held (vz = 0, never the last command: that may be a descent) and the cruise goes on, so a
  short bare patch is crossed (braking would end the motion the vision needs to come back);
  for ``vision_lost_s`` in a row: brake and hand back. **Blind over rising ground**: meanwhile
  it keeps clear of the ground as it may have risen since it was last seen (``blind_climb``):
  the ground's last rise rate (up only) plus ``blind_rise_sigmas`` times its RMS over the last
  ``ground_roughness_tau_s`` (``avdm_uav.control.ground.GroundRise``: altitude minus the
  vision's height v / omega, fitted over ``ground_rise_tau_s``), extrapolated from where the
  ground was last seen. Once that worst-case ground would come nearer than
  ``blind_clearance_heights`` calibration heights it climbs as fast as it rises, at most
  ``blind_climb_max_m_s`` and ``blind_climb_max_heights`` calibration heights per blind
  stretch. A vehicle above its height spends that margin first: a short bare patch costs no
  climb (every blind climb is a height the following must lose again). Over flat ground seen
  flat that is no climb; over hills a climb that covers a rise as steep as the hills have been.
  Never a descent. It is the one owner of the blind climb (the controller's holding is level
  flight).
- **Rising ground while calibrating** (``calibrate_on_rise``): the controller flies level
  until a steady, confident window gives omega_set, which over noisy ground (snow) may take
  seconds. Meanwhile the supervisor keeps the vision's height ``h = v / omega`` over the
  calibration (``RisingGround``: the median of the usable estimates, the reference height once
  they span half a second) and the ground's altitude under the vehicle (a second
  ``GroundRise``). Once the ground has risen ``calibration_rise_heights`` (1/3) reference
  heights, level flight is no longer safe: the controller is calibrated on the reference
  height now (omega_set = cruise / reference, ``OffboardPilot``) and follows from the next frame.
  Blind meanwhile, once there is a reference, the blind climb below applies, with the
  calibration's ground and the reference height for the calibration height.
- **Vision not answering to height**: a climb at the controller's limit that has risen
  ``2 h`` (h = v / omega, the height the vision claimed when it began) should have cut omega to
  a third; if omega has not fallen by even ``unanswered_fall`` (15 %), the vision sees
  something that is not the ground (noise, a smear, a lens flare): brake (hover at this
  altitude), then hand back after ``vision_lost_s``. A real slope as steep as the climb limit
  for 2 h would look the same: braking is what keeps the vehicle off it too.
- **Ceiling**: never above ``max_altitude_above_start_m`` over the altitude where the
  companion took the vehicle over (the ground, for a take-off); null: 3 x the calibration
  height h_cal = v / omega_set above the ground under the calibration (``alt_cal + 2 h_cal``).
  Climbs are cut to ``(ceiling - altitude) / 0.5 s``; a thrust-law climb that would reach it
  within its stopping distance becomes a velocity setpoint.
- **Non-finite anything** (a NaN in the estimate, the filter or the command): never a
  setpoint: the altitude is held and the event counted.
"""

from __future__ import annotations

import bisect
import enum
import math
from dataclasses import dataclass, field

from avdm_common.configio import require
from avdm_common.setpoints import AttitudeSetpoint, Setpoint, VelocityBodySetpoint, VelocityNedSetpoint
from avdm_uav.control import Command, ControlLaw, ControllerConfig, Phase
from avdm_uav.control.ground import GroundRise
from avdm_uav.model import Estimate

CEILING_TIME_S = 0.5  # climbs are cut to the distance left to the ceiling per this time (PX4 stops 1.5 m/s in ~0.3 m)
THRUST_STOP_S = 1.0  # a thrust-law climb is taken over this long before it would reach the ceiling (+ 0.5 m)
CEILING_CALIBRATION_FACTOR = 3.0  # the default ceiling: this many calibration heights above the ground


@dataclass(frozen=True)
class SupervisorConfig:
    frame_timeout_s: float = 0.5  # no frame (or no usable vision) this long: brake to a hover
    vision_lost_s: float = 2.0  # ... this long: hand the vehicle back (Hold / Loiter) and stop streaming
    max_altitude_above_start_m: float | None = None  # null: 3 x the calibration height above the ground
    unanswered_climb_heights: float = 2.0  # a limit climb of this many vision heights ...
    unanswered_fall: float = 0.15  # ... must cut omega by at least this fraction (it should by 2/3)
    limit_fraction: float = 0.8  # a command at this fraction of the law's maximum climb is "at the limit"
    # blind over rising ground (docs/SAFETY.md, "Blind on a slope"): climb as fast as the ground may be rising
    blind_climb: bool = True  # false: while blind, the altitude is only held
    ground_rise_tau_s: float = 0.25  # the ground's rise rate: a line fitted to the ground's altitude over this long
    ground_roughness_tau_s: float = 3.0  # ... and its RMS over this long (how hilly the ground has been)
    blind_rise_sigmas: float = 2.0  # blind: the ground may rise at its last rate plus this many times that RMS
    blind_climb_max_m_s: float = 0.8  # ... climbed at most this fast
    blind_climb_max_heights: float = 1.0  # ... and at most this many calibration heights (v / omega_set) per blind stretch
    blind_clearance_heights: float = 0.5  # ... kept this many calibration heights above that risen ground
    # rising ground while calibrating (docs/SAFETY.md, "Calibrating over rising ground"): calibrate on the level flight so far
    calibrate_on_rise: bool = True  # false: the vehicle flies level until a steady window, whatever it sees
    calibration_rise_heights: float = 0.33  # ... once the ground has risen this many reference heights (omega 1.5x)

    def __post_init__(self) -> None:
        for name in ("frame_timeout_s", "vision_lost_s", "unanswered_climb_heights", "unanswered_fall", "limit_fraction",
                     "ground_rise_tau_s", "ground_roughness_tau_s"):  # fmt: skip
            v = getattr(self, name)
            require(isinstance(v, (int, float)) and math.isfinite(v) and v > 0, name, f"must be a finite number > 0, got {v!r}")
        require(self.vision_lost_s >= self.frame_timeout_s, "vision_lost_s", "must be >= frame_timeout_s")
        require(
            self.unanswered_fall < 1.0 and self.limit_fraction <= 1.0, "unanswered_fall", "must be < 1 (and limit_fraction <= 1)"
        )
        for name in ("blind_climb", "calibrate_on_rise"):
            v = getattr(self, name)
            require(isinstance(v, bool), name, f"must be true or false, got {v!r}")
        v = self.calibration_rise_heights
        require(isinstance(v, (int, float)) and math.isfinite(v) and 0 < v < 1, "calibration_rise_heights",
                f"must be in (0, 1) reference heights, got {v!r}")  # fmt: skip
        for name in ("blind_rise_sigmas", "blind_climb_max_m_s", "blind_climb_max_heights", "blind_clearance_heights"):
            v = getattr(self, name)
            require(isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v <= 10, name, f"must be in [0, 10], got {v!r}")
        m = self.max_altitude_above_start_m
        require(m is None or (isinstance(m, (int, float)) and math.isfinite(m) and m > 0), "max_altitude_above_start_m",
                f"must be a finite height > 0 in metres, or null (3 x the calibration height), got {m!r}")  # fmt: skip


class Guard(enum.StrEnum):
    """What the supervisor is doing (the trace's ``guard`` column, ``GUARD_CODES``)."""

    NOMINAL = "nominal"  # the guidance's setpoint goes out (maybe with its climb cut at the ceiling)
    HOLDING = "holding"  # no usable vision for a moment: the altitude held, the cruise on
    BRAKING = "braking"  # no frame / no vision / vision not answering: a hover at this altitude
    HANDED_BACK = "handed-back"  # the vehicle was handed back; nothing more is streamed


GUARD_CODES = {g: i for i, g in enumerate(Guard)}


@dataclass
class SupervisorStats:
    brakes: int = 0  # times it braked
    stale_periods: int = 0  # periods of frame_timeout_s or more without a frame
    longest_gap_s: float = 0.0  # the longest time without a frame while flying
    vision_gaps: int = 0  # periods of frame_timeout_s or more without usable vision while following
    ceiling_cuts: int = 0  # setpoints whose climb the ceiling cut
    non_finite: int = 0  # setpoints with a NaN / inf that were replaced by a hold
    unanswered_climbs: int = 0
    low_confidence: int = 0  # valid estimates too unsure to fly on (below the controller's min_confidence)
    blind_climbs: int = 0  # blind stretches that climbed (the ground may have been rising)
    blind_climb_max_m: float = 0.0  # the most climbed in one blind stretch
    calibrations_on_rise: int = 0  # calibrations cut short by ground rising under the level flight
    events: list[tuple[float, str]] = field(default_factory=list)


class Supervisor:
    """Owns what goes out when things go wrong; see the module docstring."""

    def __init__(self, config: SupervisorConfig, controller: ControllerConfig) -> None:
        self.config = config
        self.controller = controller
        self.stats = SupervisorStats()
        self.guard = Guard.NOMINAL
        self.hand_back_reason: str | None = None
        self.start_altitude_m = math.nan  # where the companion took over (the ground for a take-off)
        self.ceiling_m = math.nan  # altitude (up, the local frame) it never climbs past; NaN: none yet
        self._last_frame_s = math.nan  # the loop's clock at the last accepted frame
        self._last_vision_s = math.nan  # ... at the last usable estimate while following
        self._stale = False
        self._vision_gap = False
        self._climb: tuple[float, float, float] | None = None  # (altitude, omega, vision height) at a limit climb's start
        self._brake_since_s = math.nan
        self._brake_reason = ""
        self._why = ""
        self._resume = False  # braked for a missing camera: hold the altitude until the cruise is steady again
        self.ground = GroundRise(config.ground_rise_tau_s, config.ground_roughness_tau_s)
        self.h_cal_m = math.nan  # the calibration height v / omega_set
        self._blind_from_m = math.nan  # the altitude where the current blind stretch began (NaN: not blind)
        self._blind_climbed = False
        self._cal_blind_from_m = math.nan  # the same, blind while calibrating
        self.rising = RisingGround(config.ground_rise_tau_s, config.ground_roughness_tau_s)
        self.rise_reference_m = math.nan  # the reference height to calibrate on now (NaN: none); taken by the pilot

    # -- inputs -------------------------------------------------------------------------
    def start(self, now_s: float, altitude_m: float) -> None:
        """The companion has the vehicle (or the loop starts): the frame timers run from now."""
        self._last_frame_s = now_s
        self._last_vision_s = now_s
        self.start_altitude_m = altitude_m
        self.ceiling_m = math.nan
        self.ground.reset()
        self.h_cal_m = math.nan
        self._blind_from_m = math.nan
        self.rising.reset()
        self.rise_reference_m = math.nan
        self._cal_blind_from_m = math.nan
        m = self.config.max_altitude_above_start_m
        if m is not None and math.isfinite(altitude_m):
            self.ceiling_m = altitude_m + m

    def calibrated(self, omega_set_deg_s: float, speed_m_s: float, altitude_m: float) -> None:
        """omega_set is known: the default ceiling is 3 calibration heights above the ground."""
        self.h_cal_m = vision_height_m(speed_m_s, omega_set_deg_s)
        if self.config.max_altitude_above_start_m is not None:
            if not math.isfinite(self.ceiling_m) and math.isfinite(altitude_m):
                self.ceiling_m = altitude_m + self.config.max_altitude_above_start_m
            return
        h_cal = vision_height_m(speed_m_s, omega_set_deg_s)
        if math.isfinite(h_cal) and math.isfinite(altitude_m):
            self.ceiling_m = altitude_m + (CEILING_CALIBRATION_FACTOR - 1.0) * h_cal

    def _event(self, now_s: float, text: str) -> None:
        self.stats.events.append((now_s, text))
        if len(self.stats.events) > 1000:
            del self.stats.events[:500]

    # -- the verbs --------------------------------------------------------------------------
    def on_frame(self, now_s: float, estimate: Estimate, command: Command, setpoint: Setpoint, altitude_m: float,
                 speed_m_s: float, hold: Setpoint, steady: bool = True, climb_m_s: float = 0.0) -> Setpoint:  # fmt: skip
        """A frame was processed at ``now_s``: the setpoint to send. ``setpoint`` is the
        guidance's for ``command``; ``hold`` the guidance's altitude hold with the cruise
        (vz = 0); ``steady``: the cruise is steady (after a brake, the altitude is held until it
        is: omega is regulated at the cruise speed, and the acceleration back to it reads as a
        climb of the ground)."""
        if self.guard is Guard.HANDED_BACK:
            return brake_setpoint(setpoint)
        gap = now_s - self._last_frame_s if math.isfinite(self._last_frame_s) else 0.0
        self.stats.longest_gap_s = max(self.stats.longest_gap_s, gap)
        self._last_frame_s = now_s
        self._stale = False
        following = command.phase in (Phase.FOLLOWING, Phase.HOLDING, Phase.LEVEL)
        sure = not estimate.confidence < self.controller.min_confidence  # NaN: the detector does not say
        if estimate.valid and not sure:
            self.stats.low_confidence += 1
        usable = estimate.valid and sure and math.isfinite(estimate.omega_deg_s) and command.phase is Phase.FOLLOWING
        if usable or not following:
            self._last_vision_s = now_s
            self._vision_gap = False
            self._blind_from_m = math.nan
        if usable:
            self.ground.update(now_s, altitude_m, vision_height_m(speed_m_s, command.omega_deg_s))
        if self.guard is Guard.BRAKING and self._brake_reason == "unanswered":
            return self._braking(now_s, setpoint)
        if following and math.isfinite(self._last_vision_s):
            blind_s = now_s - self._last_vision_s
            if blind_s >= self.config.frame_timeout_s and not self._vision_gap:
                self._vision_gap = True
                self.stats.vision_gaps += 1
                self._event(now_s, f"no usable vision for {blind_s:.2f} s: holding the altitude")
            if blind_s >= self.config.vision_lost_s:
                self._hand_back(now_s, f"vision lost: no usable estimate for {blind_s:.2f} s")
                return brake_setpoint(setpoint)
        if self.guard is Guard.BRAKING:
            self._event(now_s, "frames back: the cruise again, the altitude held until it is steady")
            self._resume = True
        self.guard = Guard.NOMINAL
        out = setpoint
        if self._resume and steady:
            self._resume = False
        if (not usable or self._resume) and following:
            self.guard = Guard.HOLDING
            out = hold if self._resume else self._blind(now_s, hold, altitude_m)
        elif command.phase is Phase.CALIBRATING and self.config.calibrate_on_rise:
            out = self._calibrating(now_s, estimate.valid and sure, command, out, hold, altitude_m, speed_m_s, steady)
        if not setpoint_finite(out):
            self.stats.non_finite += 1
            out = hold if setpoint_finite(hold) else brake_setpoint(setpoint)
        if usable and self._unanswered(now_s, command, estimate, altitude_m, speed_m_s):
            return self._brake(
                now_s, setpoint, "the vision is not answering to height: a limit climb did not lower omega", "unanswered"
            )
        return self._ceiling(out, hold, altitude_m, climb_m_s)

    def tick(self, now_s: float, active: bool, setpoint: Setpoint) -> Setpoint | None:
        """No frame this time round: the setpoint to hold instead, or None (keep the current one)."""
        if not active or self.guard is Guard.HANDED_BACK or not math.isfinite(self._last_frame_s):
            return None
        gap = now_s - self._last_frame_s
        if gap < self.config.frame_timeout_s:
            return None if self.guard is not Guard.BRAKING else self._braking(now_s, setpoint)
        if not self._stale:
            self._stale = True
            self.stats.stale_periods += 1
        self.stats.longest_gap_s = max(self.stats.longest_gap_s, gap)
        return self._brake(now_s, setpoint, f"no frame for {gap:.2f} s", "frame")

    # -- helpers ----------------------------------------------------------------------------
    def _brake(self, now_s: float, setpoint: Setpoint, why: str, kind: str) -> Setpoint:
        if self.guard is not Guard.BRAKING:
            self.guard = Guard.BRAKING
            self.stats.brakes += 1
            self._brake_since_s = now_s
            self._brake_reason = kind
            self._event(now_s, f"brake to a hover: {why}")
        self._why = why
        return self._braking(now_s, setpoint)

    def _braking(self, now_s: float, setpoint: Setpoint) -> Setpoint:
        c = self.config
        if self._brake_reason == "frame":
            lost = now_s - self._last_frame_s >= c.vision_lost_s
        else:  # the vision did not answer: brake, then hand back
            lost = now_s - self._brake_since_s >= c.vision_lost_s - c.frame_timeout_s
        if lost:
            self._hand_back(now_s, f"vision lost: {self._why}")
        return brake_setpoint(setpoint)

    def _hand_back(self, now_s: float, reason: str) -> None:
        self.guard = Guard.HANDED_BACK
        self.hand_back_reason = reason
        self._event(now_s, f"hand back: {reason}")

    def _blind(self, now_s: float, hold: Setpoint, altitude_m: float, ground: GroundRise | None = None,
               h_cal_m: float | None = None, calibrating: bool = False) -> Setpoint:  # fmt: skip
        """Blind while following: the altitude held with the cruise on, kept
        ``blind_clearance_heights`` calibration heights above the ground as it may have risen
        since it was last seen (its last rate, up only, plus ``blind_rise_sigmas`` times its
        recent RMS): the gap to that floor closed over ``CEILING_TIME_S``, then the floor's rise
        followed; at most ``blind_climb_max_m_s`` and ``blind_climb_max_heights`` calibration
        heights over where the blind stretch began. Never a descent: the ground falling away
        under a blind vehicle costs height above it, not the vehicle. Without a calibration
        height (or a ground seen), the climb is the worst-case rise itself. ``calibrating``: the
        same while the controller calibrates, with the calibration's ``ground`` and reference
        height as ``h_cal_m`` (``RisingGround``)."""
        c = self.config
        ground = self.ground if ground is None else ground
        h_cal = self.h_cal_m if h_cal_m is None else h_cal_m
        if calibrating:
            if not math.isfinite(self._cal_blind_from_m):
                self._cal_blind_from_m, self._blind_climbed = altitude_m, False
            blind_from_m = self._cal_blind_from_m
        else:
            if not math.isfinite(self._blind_from_m):
                self._blind_from_m, self._blind_climbed = altitude_m, False
            blind_from_m = self._blind_from_m
        g, rms = ground.rate_m_s, ground.roughness_m_s
        if not (c.blind_climb and isinstance(hold, VelocityNedSetpoint) and math.isfinite(g) and math.isfinite(rms)):
            return hold
        rise = max(0.0, g) + c.blind_rise_sigmas * rms  # the fastest the ground may be rising
        climb = rise
        floor_m = ground.level_m + rise * (now_s - ground.t_s) + c.blind_clearance_heights * h_cal
        if math.isfinite(floor_m) and math.isfinite(altitude_m):
            climb = rise + (floor_m - altitude_m) / CEILING_TIME_S
        climb = min(climb, c.blind_climb_max_m_s, self.controller.max_climb_m_s)
        climbed_m = altitude_m - blind_from_m
        if math.isfinite(h_cal) and math.isfinite(climbed_m):
            climb = min(climb, max(0.0, (c.blind_climb_max_heights * h_cal - climbed_m) / CEILING_TIME_S))
        if not climb > 0.0:
            return hold
        if not self._blind_climbed:
            self._blind_climbed = True
            self.stats.blind_climbs += 1
        if math.isfinite(climbed_m):
            self.stats.blind_climb_max_m = max(self.stats.blind_climb_max_m, climbed_m)
        return _with_down(hold, -climb)

    def _calibrating(self, now_s: float, usable: bool, command: Command, out: Setpoint, hold: Setpoint,
                     altitude_m: float, speed_m_s: float, steady: bool) -> Setpoint:  # fmt: skip
        """Calibrating (level flight): watch the ground under it (``RisingGround``); once it has
        risen ``calibration_rise_heights`` reference heights, ``rise_reference_m`` is the
        reference height to calibrate on now (``OffboardPilot``), and it is said and counted.
        Blind meanwhile (the ground under the level flight unseen), the blind climb of
        following (``_blind``) with the calibration's ground and its reference height; else ``out``."""
        if not steady:  # accelerating, turning or a take-off: what it reads is no reference
            self._cal_blind_from_m = math.nan
            return out
        rising = self.rising
        h = vision_height_m(speed_m_s, command.omega_deg_s) if usable else math.nan
        if rising.update(now_s, altitude_m, h, self.config.calibration_rise_heights):
            self.stats.calibrations_on_rise += 1
            self.rise_reference_m = rising.reference_m
            self._event(now_s, f"calibrating: the ground rose {rising.risen_m:.2f} m under the level flight "
                               f"(reference height {rising.reference_m:.2f} m): calibrate on it now")  # fmt: skip
        if usable:
            self._cal_blind_from_m = math.nan
            return out
        ref = rising.reference_now_m
        if not (self.config.blind_climb and math.isfinite(ref)):
            return out
        self.guard = Guard.HOLDING
        return self._blind(now_s, hold, altitude_m, rising.ground, ref, calibrating=True)

    def _unanswered(self, now_s: float, command: Command, estimate: Estimate, altitude_m: float, speed_m_s: float) -> bool:
        c, k = self.config, self.controller
        if k.law is ControlLaw.CLIMB_RATE:
            at_limit = command.climb_rate_m_s >= c.limit_fraction * k.max_climb_m_s
        else:
            at_limit = command.thrust_norm >= k.hover_thrust + c.limit_fraction * (k.max_thrust - k.hover_thrust)
        omega = command.omega_deg_s
        if not (at_limit and math.isfinite(altitude_m) and math.isfinite(omega) and omega > 0):
            self._climb = None
            return False
        if self._climb is None:
            h = vision_height_m(speed_m_s, omega)
            if math.isfinite(h):
                self._climb = (altitude_m, omega, h)
            return False
        alt0, omega0, h0 = self._climb
        if altitude_m - alt0 < c.unanswered_climb_heights * h0:
            return False
        self._climb = None
        if omega > (1.0 - c.unanswered_fall) * omega0:
            self.stats.unanswered_climbs += 1
            return True
        return False

    def _ceiling(self, out: Setpoint, hold: Setpoint, altitude_m: float, climb_m_s: float = 0.0) -> Setpoint:
        if not (math.isfinite(self.ceiling_m) and math.isfinite(altitude_m)):
            return out
        room_m_s = max(0.0, (self.ceiling_m - altitude_m) / CEILING_TIME_S)
        if isinstance(out, (VelocityNedSetpoint, VelocityBodySetpoint)):
            if -out.down_m_s > room_m_s:
                if -out.down_m_s > room_m_s + 0.05:  # counted when it matters
                    self.stats.ceiling_cuts += 1
                return _with_down(out, -room_m_s)
            return out
        # the thrust law: a climb that would reach the ceiling within CEILING_TIME_S (its stopping
        # distance: a full-thrust climb runs at metres per second) becomes the hold's velocity setpoint
        climb = climb_m_s if math.isfinite(climb_m_s) else 0.0
        if (
            out.thrust_norm > self.controller.hover_thrust
            and self.ceiling_m - altitude_m < 0.5 + max(0.0, climb) * THRUST_STOP_S
            and isinstance(hold, (VelocityNedSetpoint, VelocityBodySetpoint))
        ):
            self.stats.ceiling_cuts += 1
            return _with_down(hold, -min(room_m_s, self.controller.max_climb_m_s))
        return out


class RisingGround:
    """While calibrating: the reference height and the ground's altitude under the level flight
    (pure: fed by the supervisor with the loop's clock, the altitude and the vision's height
    ``v / omega``), and whether the ground has risen ``rise_heights`` reference heights.

    The reference height is the median of the vision's heights, once they span ``REFERENCE_S``
    (the median: a texture boundary's or a noisy patch's estimates move it little); the ground
    is ``GroundRise``'s fitted line (altitude minus height). ``update`` is True on the usable
    estimate at which the height above that ground first falls below ``1 - rise_heights``
    reference heights (then ``reference_m`` and ``risen_m`` say by how much). Unseen ground
    raises no alarm: extrapolated over a blind stretch, a rise fitted to the end of the
    acceleration to the cruise (the estimate catching up reads as the ground rising) did, over
    flat ground (snow_mountain seed 68); blind, the supervisor's blind climb keeps the vehicle
    clear instead."""

    REFERENCE_S = 0.5  # the usable estimates must span this long (calibration.window_s's default) before a reference
    MAX_HEIGHTS = 20_000  # the reference is the median of the first this many (100 s at 200 Hz; calibration.max_s is 5 s)

    def __init__(self, rise_tau_s: float, roughness_tau_s: float) -> None:
        self.ground = GroundRise(rise_tau_s, roughness_tau_s)
        self.reset()

    def reset(self) -> None:
        self.ground.reset()
        self._heights: list[float] = []  # sorted
        self._first_s = math.nan  # the reference's first and last usable estimates (the loop's clock)
        self._last_s = math.nan
        self.risen = False
        self.reference_m = math.nan
        self.risen_m = math.nan  # how far the ground had risen
        self.span_s = (math.nan, math.nan)  # the reference's estimates, first and last (the loop's clock), once risen

    @property
    def reference_now_m(self) -> float:
        """The reference height so far: the median of the heights once they span ``REFERENCE_S`` (else NaN)."""
        if not self._last_s - self._first_s >= self.REFERENCE_S:
            return math.nan
        n = len(self._heights)
        return 0.5 * (self._heights[(n - 1) // 2] + self._heights[n // 2])

    def update(self, now_s: float, altitude_m: float, height_m: float, rise_heights: float) -> bool:
        if self.risen or not math.isfinite(altitude_m):
            return False
        if not (math.isfinite(height_m) and height_m > 0):  # unseen: no alarm (the blind climb's, not this)
            return False
        g = self.ground
        g.update(now_s, altitude_m, height_m)
        if len(self._heights) < self.MAX_HEIGHTS:
            bisect.insort(self._heights, height_m)
            self._first_s = now_s if not math.isfinite(self._first_s) else self._first_s
            self._last_s = now_s
        ref = self.reference_now_m
        if not (math.isfinite(ref) and math.isfinite(g.level_m)):
            return False
        clearance = altitude_m - g.level_m  # the fitted line at this estimate
        if clearance >= (1.0 - rise_heights) * ref:
            return False
        self.risen, self.reference_m, self.risen_m = True, ref, ref - clearance
        self.span_s = (self._first_s, self._last_s)
        return True


def _with_down(sp: VelocityNedSetpoint | VelocityBodySetpoint, down_m_s: float) -> Setpoint:
    if isinstance(sp, VelocityNedSetpoint):
        return VelocityNedSetpoint(sp.north_m_s, sp.east_m_s, down_m_s, sp.yaw_deg, sp.yaw_rate_deg_s)
    return VelocityBodySetpoint(sp.forward_m_s, sp.right_m_s, down_m_s, sp.yaw_deg, sp.yaw_rate_deg_s)


def vision_height_m(speed_m_s: float, omega_deg_s: float) -> float:
    """The height the vision implies: h = v / omega (NaN without a speed or a positive omega)."""
    if not (math.isfinite(speed_m_s) and math.isfinite(omega_deg_s) and omega_deg_s > 0 and speed_m_s > 0):
        return math.nan
    return speed_m_s / math.radians(omega_deg_s)


def brake_setpoint(setpoint: Setpoint) -> VelocityNedSetpoint:
    """A hover at the current altitude: zero velocity, the heading kept if the setpoint had one."""
    yaw = setpoint.yaw_deg if isinstance(setpoint, VelocityNedSetpoint) and setpoint.yaw_deg is not None else None
    return VelocityNedSetpoint(0.0, 0.0, 0.0, yaw_deg=yaw if yaw is not None and math.isfinite(yaw) else None)


def setpoint_finite(sp: Setpoint) -> bool:
    """Every controlled value of ``sp`` finite."""
    if isinstance(sp, AttitudeSetpoint):
        values = [sp.thrust_norm, *(sp.q_wxyz or ()), *(r for r in (sp.body_rates_rad_s or ()) if r is not None)]
    elif isinstance(sp, VelocityNedSetpoint):
        values = [v for v in (sp.north_m_s, sp.east_m_s, sp.down_m_s, sp.yaw_deg, sp.yaw_rate_deg_s) if v is not None]
    else:
        values = [v for v in (sp.forward_m_s, sp.right_m_s, sp.down_m_s, sp.yaw_deg, sp.yaw_rate_deg_s) if v is not None]
    return all(math.isfinite(v) for v in values)
