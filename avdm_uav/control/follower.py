"""The terrain-following controller: Estimate and time in, vertical command out.

It knows nothing of JSBSim or sockets. Phases:

- ``calibrating``: level flight (climb rate 0, or lift = weight in the thrust law) while the
  estimate settles; then ``omega_set`` = the mean valid estimate over a short window that is
  steady: its halves agree within ``max_drift`` and its spread is within ``max_spread`` (a
  transient, the acceleration out of a hover or a texture boundary, slides the window on; at
  ``max_s`` the steadiest window seen is taken, and only with none at all does it abort).
- ``following``: the error ``eps = omega - omega_set`` (omega smoothed by a Kalman filter
  when configured) drives the law; positive eps (the ground is closer) climbs.
- ``holding``: the estimate is invalid (no texture, too little contrast, ...): the altitude
  is held (climb rate 0, or lift = weight), never the last command (it may be a descent: an
  estimate that is not there must never drive one), never a NaN (the supervisor may climb
  meanwhile: the ground under a bare patch may be rising). A valid estimate whose
  ``confidence`` is below ``min_confidence`` counts as invalid (``low-confidence``); above it,
  the confidence scales the Kalman filter's measurement noise (``OmegaFilter.update``).
- ``level``: invalid for longer than ``hold_s``: the same level flight, labelled so (the
  companion's supervisor hands the vehicle back after ``vision_lost_s`` of it).

A frame whose time is not finite is not a measurement: the filter is not touched and the
command is level flight. A law whose output is not finite (a NaN that got in anyway) gives
level flight and restarts the filter.
- ``aborted``: calibration found no valid window within ``calibration.max_s``.

``calibrate_on`` ends the calibration early with a given omega_set: the companion's pilot
does so when the ground rises under the level flight before a steady window came
(docs/SAFETY.md, "Calibrating over rising ground").
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections import Counter
from dataclasses import dataclass

from avdm_uav.control.config import ControlLaw, ControllerConfig
from avdm_uav.control.smoothing import OmegaFilter
from avdm_uav.model.estimate import Estimate, Invalid


class Phase(enum.StrEnum):
    CALIBRATING = "calibrating"
    FOLLOWING = "following"
    HOLDING = "holding"
    LEVEL = "level"
    ABORTED = "aborted"


@dataclass(frozen=True, slots=True)
class Command:
    """A vertical setpoint: a climb rate (up positive) or a normalised collective thrust."""

    t_s: float
    law: ControlLaw
    climb_rate_m_s: float  # NaN under the thrust law
    thrust_norm: float  # NaN under the climb-rate law
    phase: Phase
    omega_deg_s: float  # the (smoothed) estimate the command came from; NaN if none
    omega_set_deg_s: float  # NaN until calibrated
    error_deg_s: float  # omega - omega_set; NaN when not following
    reason: str | None  # why the estimate was invalid, when holding or level


def level_command(law: ControlLaw, hover_thrust: float, t_s: float = 0.0, phase: Phase = Phase.CALIBRATING,
                  omega_deg_s: float = math.nan, omega_set_deg_s: float = math.nan, reason: str | None = None) -> Command:  # fmt: skip
    """Level flight (climb rate 0, or lift = weight): what goes out before the controller is in
    charge, and whenever it flies level (calibrating, aborted, invalid for too long)."""
    if law is ControlLaw.CLIMB_RATE:
        return Command(t_s, law, 0.0, math.nan, phase, omega_deg_s, omega_set_deg_s, math.nan, reason)
    return Command(t_s, law, math.nan, hover_thrust, phase, omega_deg_s, omega_set_deg_s, math.nan, reason)


class TerrainFollower:
    def __init__(self, config: ControllerConfig) -> None:
        self.config = config  # in force: the configured one, its clamps lowered to the autopilot's (limit_vertical)
        self.configured = config
        self._filter = OmegaFilter(config.kalman) if config.kalman.enabled else None
        self.invalid_reasons: Counter[str] = Counter()
        self.reset()

    def reset(self) -> None:
        self.phase = Phase.CALIBRATING
        self.omega_set_deg_s = math.nan
        self.calibrated_at_s = math.nan
        self._t0: float | None = None
        self._steady_t0: float | None = None  # when the flight last became steady
        self._window_start: float | None = None
        self._window: list[float] = []
        self._window_frames = 0
        self._best: tuple[float, float] | None = None  # (unsteadiness, mean) of the steadiest window refused so far
        self._last_valid_s = -math.inf
        self._last_command: Command | None = None
        self._last_rate = 0.0
        if self._filter is not None:
            self._filter.reset()
        self.invalid_reasons.clear()

    def limit_vertical(self, climb_m_s: float, descent_m_s: float) -> ControllerConfig:
        """Fly within the autopilot's own vertical velocity limits (PX4 clips every setpoint
        to them, so a command beyond them is not what is flown, and the log would not say what
        was): ``config``'s clamps become the lower of the configured ones and these. Kept
        across ``reset`` (they are the vehicle's); a later call starts from the configured
        clamps again. Returns the config now in force."""
        if not (math.isfinite(climb_m_s) and climb_m_s > 0 and math.isfinite(descent_m_s) and descent_m_s > 0):
            raise ValueError(f"vertical limits must be positive m/s, got {climb_m_s!r} / {descent_m_s!r}")
        c = self.configured
        self.config = dataclasses.replace(c, max_climb_m_s=min(c.max_climb_m_s, climb_m_s),
                                          max_descent_m_s=min(c.max_descent_m_s, descent_m_s))  # fmt: skip
        return self.config

    # -- commands ------------------------------------------------------------------
    def _level(self, t_s: float, phase: Phase, omega: float, reason: str | None) -> Command:
        return level_command(self.config.law, self.config.hover_thrust, t_s, phase, omega, self.omega_set_deg_s, reason)

    def _law(self, t_s: float, omega: float, rate: float) -> Command:
        c = self.config
        eps = omega - self.omega_set_deg_s
        if c.law is ControlLaw.CLIMB_RATE:
            climb = c.climb_gain_m_s_per_deg_s * (eps + c.derivative_time_s * rate)
            climb = min(c.max_climb_m_s, max(-c.max_descent_m_s, climb))
            return Command(t_s, c.law, climb, math.nan, Phase.FOLLOWING, omega, self.omega_set_deg_s, eps, None)
        lift = c.mass_kg * c.gravity_m_s2 + c.rho_n_per_deg_s * eps + c.thrust_derivative_n_per_deg_s2 * rate
        thrust = min(c.max_thrust, max(c.min_thrust, lift / c.max_lift_n))
        return Command(t_s, c.law, math.nan, thrust, Phase.FOLLOWING, omega, self.omega_set_deg_s, eps, None)

    # -- the one verb ----------------------------------------------------------------
    def update(self, estimate: Estimate, t_s: float, steady: bool = True, speed_ratio: float = math.nan) -> Command:
        """The command for time ``t_s`` given this frame's estimate; ``steady``: the flight is
        steady enough to calibrate on (at the cruise, not rotating; see ``guidance``);
        ``speed_ratio``: the speed along the course over the cruise speed (NaN: not known).
        Calibration reads each estimate at the cruise: over level ground omega = v / h, so an
        estimate taken at 0.96 of the cruise is 0.96 of what the cruise will give."""
        if not math.isfinite(t_s):  # not a measurement: the filter and the timers never see it
            self.invalid_reasons["timestamp-not-finite"] += 1
            phase = self.phase if self.phase is not Phase.FOLLOWING else Phase.HOLDING
            return self._level(t_s, phase, math.nan, "timestamp-not-finite")
        if self._t0 is None:
            self._t0 = t_s
        valid = estimate.valid and math.isfinite(estimate.omega_deg_s)
        confidence = estimate.confidence if math.isfinite(estimate.confidence) else 1.0
        if valid and confidence < self.config.min_confidence:  # valid, but too unsure to fly on
            valid = False
            estimate = dataclasses.replace(estimate, valid=False, omega_deg_s=math.nan, reason=Invalid.LOW_CONFIDENCE)
        if valid:
            self._last_valid_s = t_s
        else:
            self.invalid_reasons[str(estimate.reason)] += 1
        omega, rate = self._smooth(estimate.omega_deg_s if valid else math.nan, t_s, confidence)
        if self.phase is Phase.ABORTED:
            return self._level(t_s, Phase.ABORTED, omega, "calibration-failed")
        if self.phase is Phase.CALIBRATING:
            return self._calibrate(estimate, valid, t_s, omega, steady, speed_ratio)
        if valid and math.isfinite(omega):
            cmd = self._law(t_s, omega, rate if math.isfinite(rate) else 0.0)
            if math.isfinite(cmd.climb_rate_m_s if cmd.law is ControlLaw.CLIMB_RATE else cmd.thrust_norm):
                self._last_command = cmd
                self.phase = Phase.FOLLOWING
                return cmd
            if self._filter is not None:
                self._filter.reset()
            valid = False
        reason = str(estimate.reason)
        if t_s - self._last_valid_s <= self.config.hold_s:
            self.phase = Phase.HOLDING
            return self._hold(t_s, omega, reason)
        self.phase = Phase.LEVEL
        return self._level(t_s, Phase.LEVEL, omega, reason)

    def _hold(self, t_s: float, omega: float, reason: str) -> Command:
        """Holding: level flight (climb rate 0, or lift = weight), never the last command and
        never a prediction's. Whether to climb while blind (the ground under a bare patch may
        be rising) is the supervisor's: it knows the altitude and the speed, so the ground's
        rise (``avdm_uav.control.ground``)."""
        return self._level(t_s, Phase.HOLDING, omega, reason)

    def _calibrated(self, t_s: float, omega: float, omega_set: float) -> Command:
        self.omega_set_deg_s = omega_set
        self.calibrated_at_s = t_s
        self.phase = Phase.FOLLOWING
        self._last_command = self._level(t_s, Phase.FOLLOWING, omega, None)
        return self._last_command

    def calibrate_on(self, t_s: float, omega_set_deg_s: float) -> bool:
        """Calibrated now on ``omega_set_deg_s`` (the ground rose under the level flight before a
        steady window came: ``Supervisor``, ``RisingGround``), following from the next update.
        False (nothing done) unless calibrating and the value is a finite omega > 0."""
        if self.phase is not Phase.CALIBRATING or not (math.isfinite(omega_set_deg_s) and omega_set_deg_s > 0):
            return False
        self._calibrated(t_s, math.nan, omega_set_deg_s)
        return True

    def rebase(self) -> None:
        """The camera's clock restarted: the timers and the filter were in the old one.
        omega_set stays (the same ground, the same speed); calibration, if under way, starts again."""
        self._t0 = None
        self._steady_t0 = None
        self._window_start, self._window, self._window_frames = None, [], 0
        self._best = None
        self._last_valid_s = -math.inf
        if self._filter is not None:
            self._filter.reset()

    def _smooth(self, z: float, t_s: float, confidence: float = 1.0) -> tuple[float, float]:
        if self._filter is None:
            return z, 0.0
        if math.isfinite(z):
            return self._filter.update(z, t_s, confidence)
        return self._filter.predict_to(t_s)

    def _calibrate(self, estimate: Estimate, valid: bool, t_s: float, omega: float, steady: bool,
                   speed_ratio: float) -> Command:  # fmt: skip
        """Level flight; once steady for ``settle_s``, omega_set from a window of valid
        estimates, each scaled to the cruise speed (``speed_ratio``, when known). Unsteady
        (accelerating, turning, pitching) restarts the settling and the window: omega_set never
        comes from a transient."""
        cal = self.config.calibration
        assert self._t0 is not None
        if not steady:
            self._steady_t0 = None
            self._window_start, self._window, self._window_frames = None, [], 0
            if t_s - self._t0 > cal.max_unsteady_s:
                self.phase = Phase.ABORTED
                return self._level(t_s, Phase.ABORTED, omega, "never-steady")
            return self._level(t_s, Phase.CALIBRATING, omega, None if valid else str(estimate.reason))
        if self._steady_t0 is None:
            self._steady_t0 = t_s
        elapsed = t_s - self._steady_t0
        if elapsed > cal.max_s:
            if self._best is not None:  # windows there were, none steady enough: the steadiest of them
                return self._calibrated(t_s, omega, self._best[1])
            self.phase = Phase.ABORTED
            return self._level(t_s, Phase.ABORTED, omega, "calibration-failed")
        if elapsed >= cal.settle_s:
            if self._window_start is None:
                self._window_start = t_s
            self._window_frames += 1
            if valid:
                at_cruise = 1.0 / speed_ratio if math.isfinite(speed_ratio) and speed_ratio > 0 else 1.0
                self._window.append(estimate.omega_deg_s * at_cruise)
            if t_s - self._window_start >= cal.window_s:
                w = self._window
                if w and len(w) >= cal.min_valid_fraction * self._window_frames:
                    mean = sum(w) / len(w)
                    unsteady = _unsteadiness(w, mean, cal.max_drift, cal.max_spread)
                    if unsteady <= 1.0:
                        return self._calibrated(t_s, omega, mean)
                    if self._best is None or unsteady < self._best[0]:
                        self._best = (unsteady, mean)
                self._window_start, self._window, self._window_frames = t_s, [], 0  # slide on
        return self._level(t_s, Phase.CALIBRATING, omega, None if valid else str(estimate.reason))


def _unsteadiness(window: list[float], mean: float, max_drift: float, max_spread: float) -> float:
    """How far a calibration window is from steady, as a multiple of the limits (<= 1: steady):
    the larger of its halves' drift over ``max_drift`` and its spread (std / mean) over
    ``max_spread``. A transient (the acceleration out of a hover, a texture boundary, a gust)
    shows as a drift; omega_set must not come from one."""
    if mean <= 0 or len(window) < 4:
        return math.inf
    h = len(window) // 2
    first, second = sum(window[:h]) / h, sum(window[h:]) / (len(window) - h)
    spread = math.sqrt(sum((v - mean) ** 2 for v in window) / len(window)) / mean
    return max(abs(second - first) / mean / max_drift, spread / max_spread)
