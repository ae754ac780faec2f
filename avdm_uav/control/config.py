"""Configuration of the terrain-following controller (a scenario's or the launcher's
``controller:`` section)."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

from avdm_common.configio import require


class ControlLaw(enum.StrEnum):
    CLIMB_RATE = "climb-rate"  # climb rate = K (eps + T_d d eps/dt), clamped: what a PX4/ArduPilot velocity loop takes
    THRUST = "thrust"  # the paper's: lift = weight + rho eps, as a normalised collective thrust


@dataclass(frozen=True)
class CalibrationConfig:
    """The paper's initial phase: level flight (lift = weight) while the estimate settles,
    then omega_set = the mean estimate over a short window."""

    settle_s: float = 0.4  # level flight before averaging starts
    window_s: float = 0.5  # omega_set is the mean valid estimate over this window
    min_valid_fraction: float = 0.5  # of the window's frames; else the window slides on
    max_s: float = 5.0  # give up (no flight) if no window qualified this long after the flight became steady
    max_unsteady_s: float = 15.0  # give up if the flight is not steady (at the cruise, not rotating) by then
    max_drift: float = 0.1  # a window whose halves' means differ by more than this fraction is a transient: slide on
    max_spread: float = 0.2  # ... and one whose estimates spread (std / mean) more than this

    def __post_init__(self) -> None:
        require(0 <= self.settle_s <= 60, "settle_s", f"must be in [0, 60] s, got {self.settle_s}")
        require(0 < self.window_s <= 60, "window_s", f"must be in (0, 60] s, got {self.window_s}")
        require(0 < self.min_valid_fraction <= 1, "min_valid_fraction", "must be in (0, 1]")
        require(self.max_s >= self.settle_s + self.window_s, "max_s", "must be at least settle_s + window_s")
        require(self.max_s <= 600, "max_s", f"must be <= 600 s, got {self.max_s}")
        require(0 < self.max_drift <= 1, "max_drift", f"must be in (0, 1], got {self.max_drift}")
        require(0 < self.max_spread <= 1, "max_spread", f"must be in (0, 1], got {self.max_spread}")
        require(0 < self.max_unsteady_s <= 600, "max_unsteady_s", f"must be in (0, 600] s, got {self.max_unsteady_s}")


@dataclass(frozen=True)
class KalmanConfig:
    """Smoothing of the estimate with filterpy's Kalman filter: state (omega, d omega/dt),
    a constant-rate model driven by white noise in the rate's derivative."""

    enabled: bool = True
    process_noise_deg_s2: float = 3000.0  # spectral density of d2 omega/dt2 (deg/s^2 per sqrt(Hz))
    measurement_std_deg_s: float = 8.0  # per-frame estimate noise
    predict_ahead_s: float = 0.0  # report omega this far ahead (compensates known latency)
    confidence_floor: float = 0.2  # the measurement noise is std / max(confidence, floor): at most 5x the std

    def __post_init__(self) -> None:
        require(
            0 < self.process_noise_deg_s2 <= 1e7, "process_noise_deg_s2", f"must be in (0, 1e7], got {self.process_noise_deg_s2}"
        )
        require(
            0 < self.measurement_std_deg_s <= 1e4,
            "measurement_std_deg_s",
            f"must be in (0, 1e4] deg/s, got {self.measurement_std_deg_s}",
        )
        require(0 <= self.predict_ahead_s <= 1, "predict_ahead_s", f"must be in [0, 1] s, got {self.predict_ahead_s}")
        require(0 < self.confidence_floor <= 1, "confidence_floor", f"must be in (0, 1], got {self.confidence_floor}")


@dataclass(frozen=True)
class ControllerConfig:
    law: ControlLaw = ControlLaw.CLIMB_RATE
    # climb-rate law
    climb_gain_m_s_per_deg_s: float = 0.01  # K: climb rate per deg/s of error
    derivative_time_s: float = 0.0  # T_d: phase lead from the filtered error's rate
    max_climb_m_s: float = 1.5  # clamp up
    max_descent_m_s: float = 1.5  # clamp down; = the climb's: unequal limits turn the estimate's noise into a bias up
    # thrust law (paper, eq 11-12): lift = m g + rho * eps
    rho_n_per_deg_s: float = 0.04  # Table 1 rho: newtons of extra lift per deg/s of error
    thrust_derivative_n_per_deg_s2: float = 0.0  # optional damping from d eps/dt (0: the paper's law)
    mass_kg: float = 1.0  # the vehicle's mass (for the weight)
    gravity_m_s2: float = 9.81
    hover_thrust: float = 0.5  # normalised thrust that holds the weight (PX4 MPC_THR_HOVER)
    min_thrust: float = 0.05
    max_thrust: float = 1.0
    # invalid estimates
    hold_s: float = 0.5  # invalid estimates: the altitude held, phase 'holding' this long, then 'level'
    min_confidence: float = 0.1  # a valid estimate less sure than this is not a measurement (held as invalid)
    calibration: CalibrationConfig = field(default_factory=CalibrationConfig)
    kalman: KalmanConfig = field(default_factory=KalmanConfig)

    def __post_init__(self) -> None:
        require(
            _finite(self.climb_gain_m_s_per_deg_s) and 0 < self.climb_gain_m_s_per_deg_s <= 1,
            "climb_gain_m_s_per_deg_s",
            f"must be in (0, 1] m/s per deg/s, got {self.climb_gain_m_s_per_deg_s}",
        )
        require(
            _finite(self.derivative_time_s) and 0 <= self.derivative_time_s <= 10, "derivative_time_s", "must be in [0, 10] s"
        )
        require(0 < self.max_climb_m_s <= 10, "max_climb_m_s", f"must be in (0, 10] m/s, got {self.max_climb_m_s}")
        require(0 < self.max_descent_m_s <= 10, "max_descent_m_s", f"must be in (0, 10] m/s, got {self.max_descent_m_s}")
        require(
            _finite(self.rho_n_per_deg_s) and 0 < self.rho_n_per_deg_s <= 100,
            "rho_n_per_deg_s",
            "must be in (0, 100] N per deg/s",
        )
        require(0 <= self.thrust_derivative_n_per_deg_s2 <= 100, "thrust_derivative_n_per_deg_s2", "must be in [0, 100]")
        require(0 < self.mass_kg <= 1000, "mass_kg", f"must be in (0, 1000] kg, got {self.mass_kg}")
        require(0 < self.gravity_m_s2 <= 100, "gravity_m_s2", f"must be in (0, 100] m/s^2, got {self.gravity_m_s2}")
        require(0 < self.hover_thrust < 1, "hover_thrust", "must be in (0, 1)")
        require(
            0 <= self.min_thrust < self.hover_thrust < self.max_thrust <= 1,
            "max_thrust",
            "need 0 <= min_thrust < hover_thrust < max_thrust <= 1",
        )
        require(0 <= self.hold_s <= 10, "hold_s", f"must be in [0, 10] s, got {self.hold_s}")
        require(0 <= self.min_confidence < 1, "min_confidence", f"must be in [0, 1), got {self.min_confidence}")

    @property
    def max_lift_n(self) -> float:
        """The lift at full thrust, from the hover thrust: m g / hover_thrust."""
        return self.mass_kg * self.gravity_m_s2 / self.hover_thrust


def _finite(x: float) -> bool:
    return math.isfinite(x)
