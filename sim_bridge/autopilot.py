"""The simulated vehicle's own controller, like an autopilot's inner loops.

It takes what PX4 offboard takes: a climb-rate setpoint, tracked by a velocity loop (PI on
the vertical speed with the weight as feed-forward), or a normalised collective thrust
(0..1, full thrust = weight / hover thrust). Without setpoints it holds its altitude (PX4's
Hold, ArduPilot's Loiter). It returns the lift in newtons for the dynamics.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from avdm_common.configio import require


class AutopilotMode(enum.StrEnum):
    HOLD = "hold"  # hold the altitude where the mode was entered
    CLIMB_RATE = "climb-rate"  # track a vertical speed setpoint
    THRUST = "thrust"  # apply a normalised collective thrust


@dataclass(frozen=True)
class AutopilotConfig:
    hover_thrust: float = 0.5  # normalised thrust that holds the weight (PX4 MPC_THR_HOVER)
    velocity_p_per_s: float = 8.0  # velocity loop: acceleration per m/s of error
    velocity_i_per_s2: float = 2.0  # velocity loop integral gain
    altitude_p_per_s: float = 1.5  # hold: climb rate per m of altitude error
    max_climb_m_s: float = 3.0  # setpoints are clamped to these
    max_descent_m_s: float = 2.0
    rate_hz: float = 250.0  # how often the inner loop runs (PX4 runs its velocity loop near this)

    def __post_init__(self) -> None:
        require(0 < self.hover_thrust < 1, "hover_thrust", f"must be in (0, 1), got {self.hover_thrust}")
        require(self.velocity_p_per_s > 0, "velocity_p_per_s", "must be > 0")
        require(self.velocity_i_per_s2 >= 0, "velocity_i_per_s2", "must be >= 0")
        require(self.altitude_p_per_s > 0, "altitude_p_per_s", "must be > 0")
        require(self.max_climb_m_s > 0, "max_climb_m_s", "must be > 0")
        require(self.max_descent_m_s > 0, "max_descent_m_s", "must be > 0")
        require(self.rate_hz > 0, "rate_hz", "must be > 0")


class InnerController:
    """Vertical loops of a multicopter autopilot for a vehicle of known mass."""

    def __init__(self, config: AutopilotConfig, mass_kg: float, gravity_m_s2: float) -> None:
        self.config = config
        self.weight_n = mass_kg * gravity_m_s2
        self.mass_kg = mass_kg
        self.max_lift_n = self.weight_n / config.hover_thrust
        self.mode = AutopilotMode.HOLD
        self._climb_sp = 0.0
        self._thrust_sp = config.hover_thrust
        self._hold_alt = math.nan
        self._integral = 0.0
        self._lift = self.weight_n

    def hold(self, altitude_m: float) -> None:
        """Hold ``altitude_m`` (entering Hold, or losing offboard setpoints)."""
        if self.mode is not AutopilotMode.HOLD or math.isnan(self._hold_alt):
            self._hold_alt = altitude_m
        self.mode = AutopilotMode.HOLD

    def set_climb_rate(self, climb_rate_m_s: float) -> None:
        if not math.isfinite(climb_rate_m_s):
            raise ValueError(f"climb rate must be finite, got {climb_rate_m_s}")
        c = self.config
        self._climb_sp = min(c.max_climb_m_s, max(-c.max_descent_m_s, climb_rate_m_s))
        if self.mode is not AutopilotMode.CLIMB_RATE:
            self._integral = 0.0
        self.mode = AutopilotMode.CLIMB_RATE

    def set_thrust(self, thrust_norm: float) -> None:
        if not math.isfinite(thrust_norm):
            raise ValueError(f"thrust must be finite, got {thrust_norm}")
        self._thrust_sp = min(1.0, max(0.0, thrust_norm))
        self.mode = AutopilotMode.THRUST

    @property
    def climb_rate_setpoint_m_s(self) -> float:
        return self._climb_sp

    @property
    def thrust_setpoint(self) -> float:
        return self._thrust_sp

    def lift_n(self, altitude_m: float, vz_up_m_s: float, dt_s: float) -> float:
        """Advance the loops by ``dt_s`` and return the lift to apply."""
        c = self.config
        if self.mode is AutopilotMode.THRUST:
            self._lift = self._thrust_sp * self.max_lift_n
            return self._lift
        if self.mode is AutopilotMode.HOLD:
            target = c.altitude_p_per_s * (self._hold_alt - altitude_m)
            target = min(c.max_climb_m_s, max(-c.max_descent_m_s, target))
        else:
            target = self._climb_sp
        err = target - vz_up_m_s
        accel = c.velocity_p_per_s * err + c.velocity_i_per_s2 * self._integral
        lift = self.weight_n + self.mass_kg * accel
        if 0.0 < lift < self.max_lift_n:  # anti-windup: integrate only when not saturated
            self._integral += err * dt_s
        self._lift = min(self.max_lift_n, max(0.0, lift))
        return self._lift
