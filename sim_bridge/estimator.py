"""The autopilot's state estimate: the truth plus the errors a real EKF's output carries.

A real autopilot never knows its state; it flies, and reports, its estimator's. PX4's EKF2 or
ArduPilot's EKF3 over a barometer (and GPS) gives a smooth height that wanders by tens of
centimetres over tens of seconds (weather, temperature, the rotors' wash over the port, the
ground's effect below a metre or so) and velocities off by a few centimetres per second. The
companion reads that estimate (LOCAL_POSITION_NED, GLOBAL_POSITION_INT) for the supervisor's
ground line, blind climb and ceiling and for the cruise's speed, and the autopilot's own loops
fly it: a height hold holds the estimate's height, not the true one.

Each error is a first-order Gauss-Markov process (the standard model for a slowly wandering
sensor error: an exponentially correlated random walk with a steady-state RMS ``sigma`` and a
correlation time ``tau``), updated exactly over each step (``x <- x e^{-dt/tau} + sigma
sqrt(1 - e^{-2 dt/tau}) n``) and seeded, so a flight is the same for the same seed whatever the
rates it is read at:

- the height: a drift (``altitude_drift_m`` RMS, ``altitude_drift_tau_s``) plus a faster
  wander (``altitude_noise_m``, ``altitude_noise_tau_s``: an EKF's output is smooth, so this is
  no white noise either);
- each velocity component (north, east, up): ``velocity_noise_m_s`` RMS, ``velocity_noise_tau_s``.

All zero (the default): the estimate is the truth, bit for bit. The rangefinder
(DISTANCE_SENSOR), the attitude and the body rates stay the truth: they are other sensors.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from avdm_common.configio import require
from sim_bridge.rigid_body import VehicleState

__all__ = ["Estimator", "EstimatorConfig"]


@dataclass(frozen=True)
class EstimatorConfig:
    altitude_drift_m: float = 0.0  # RMS of the slow height error (0: none)
    altitude_drift_tau_s: float = 30.0  # its correlation time
    altitude_noise_m: float = 0.0  # RMS of the fast height error
    altitude_noise_tau_s: float = 0.5
    velocity_noise_m_s: float = 0.0  # RMS of each velocity component's error
    velocity_noise_tau_s: float = 1.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            require(ok, f.name, f"must be a finite number, got {v!r}")
            if f.name.endswith("_tau_s"):
                require(v > 0, f.name, f"must be > 0 s, got {v!r}")
            else:
                require(0 <= v <= 10, f.name, f"must be in [0, 10], got {v!r}")

    @property
    def truth(self) -> bool:
        return self.altitude_drift_m == 0 and self.altitude_noise_m == 0 and self.velocity_noise_m_s == 0


class Estimator:
    """``update(state)`` once per control step (the errors advance to ``state.t_s``) returns the
    estimated state; ``observe(state)`` applies the current errors to a state (the telemetry's)."""

    def __init__(self, config: EstimatorConfig, seed: int) -> None:
        self.config = config
        self._rng = np.random.default_rng(seed)
        c = config
        self._sigma = np.array([c.altitude_drift_m, c.altitude_noise_m, *(3 * [c.velocity_noise_m_s])])
        self._tau = np.array([c.altitude_drift_tau_s, c.altitude_noise_tau_s, *(3 * [c.velocity_noise_tau_s])])
        self.errors = self._sigma * self._rng.standard_normal(5)  # start in the steady state
        self._t_s = math.nan
        self._dt = math.nan  # the last step's dt and its (decay, innovation scale): steps repeat at the control rate
        self._step = (np.ones(5), np.zeros(5))

    def update(self, state: VehicleState) -> VehicleState:
        if self.config.truth:
            return state
        dt = state.t_s - self._t_s
        if dt > 0:
            if dt != self._dt:
                decay = np.exp(-dt / self._tau)
                self._dt, self._step = dt, (decay, self._sigma * np.sqrt(1.0 - decay * decay))
            decay, scale = self._step
            self.errors = self.errors * decay + scale * self._rng.standard_normal(5)
        if not dt <= 0:  # the first call, or time moved on (never back: a repeated time keeps the errors)
            self._t_s = state.t_s
        return self.observe(state)

    def observe(self, state: VehicleState) -> VehicleState:
        if self.config.truth:
            return state
        drift, fast, vn, ve, vu = (float(x) for x in self.errors)
        return dataclasses.replace(
            state,
            altitude_m=state.altitude_m + drift + fast,
            vx_m_s=state.vx_m_s + vn,
            vy_m_s=state.vy_m_s + ve,
            vz_up_m_s=state.vz_up_m_s + vu,
        )
