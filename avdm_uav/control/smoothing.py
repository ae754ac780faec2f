"""Kalman smoothing of the angular-velocity estimate (the only module importing filterpy)."""

from __future__ import annotations

import math

import numpy as np
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter

from avdm_uav.control.config import KalmanConfig


def _inverse_1x1(s: np.ndarray) -> np.ndarray:
    """The inverse of the 1 x 1 innovation covariance: ``1 / S``, the same bits as
    ``numpy.linalg.inv`` gives (LAPACK's LU of a 1 x 1 matrix divides), at a tenth of its
    cost per frame (it runs 200 times a second)."""
    if s.shape != (1, 1):
        raise ValueError(f"expected a 1 x 1 innovation covariance, got shape {s.shape}")
    return 1.0 / s


class OmegaFilter:
    """Constant-rate Kalman filter on omega: state (omega, d omega/dt), deg/s and deg/s^2.

    ``update`` takes a valid measurement and its confidence in [0, 1]: the measurement noise
    is ``measurement_std_deg_s / max(confidence, confidence_floor)``, so an estimate half as
    sure weighs a quarter as much; ``predict_to`` advances without one (an invalid estimate).
    The filter starts from the first measurement.
    """

    def __init__(self, config: KalmanConfig) -> None:
        self.config = config
        self._kf: KalmanFilter | None = None
        self._t_s = math.nan
        self._dt_s = math.nan
        self._r = np.empty((1, 1))  # each update's measurement noise, in place (filterpy's eye(1) * R, built once)

    def reset(self) -> None:
        self._kf = None
        self._t_s = math.nan

    @property
    def started(self) -> bool:
        return self._kf is not None

    def _start(self, z: float, t_s: float) -> None:
        kf = KalmanFilter(dim_x=2, dim_z=1)
        kf.x = np.array([z, 0.0])
        kf.H = np.array([[1.0, 0.0]])
        kf.R = np.array([[self.config.measurement_std_deg_s**2]])
        kf.P = np.diag([self.config.measurement_std_deg_s**2, (10.0 * self.config.measurement_std_deg_s) ** 2 * 100.0])
        kf.inv = _inverse_1x1  # filterpy's hook for the innovation's inverse: one measurement, a division
        self._kf = kf
        self._t_s = t_s
        self._dt_s = math.nan  # a new filter: its F and Q are set on the first step

    def _advance(self, t_s: float) -> None:
        kf = self._kf
        assert kf is not None
        dt = t_s - self._t_s
        if not (math.isfinite(dt) and dt > 0):  # NaN passes "dt <= 0": it would poison F, Q and the state
            return
        if not math.isclose(dt, self._dt_s, rel_tol=1e-6):  # the matrices depend on dt only: reuse them
            kf.F = np.array([[1.0, dt], [0.0, 1.0]])
            kf.Q = Q_continuous_white_noise(dim=2, dt=dt, spectral_density=self.config.process_noise_deg_s2**2)
            self._dt_s = dt
        kf.predict()
        self._t_s = t_s

    def update(self, omega_deg_s: float, t_s: float, confidence: float = 1.0) -> tuple[float, float]:
        """Fold in a measurement; returns (omega, d omega/dt) at t_s (plus the lead).
        ``confidence`` NaN (a detector that does not measure it) counts as 1."""
        if not (math.isfinite(omega_deg_s) and math.isfinite(t_s)):
            return self.output()
        if self._kf is None:
            self._start(omega_deg_s, t_s)
        else:
            self._advance(t_s)
            sure = min(1.0, max(confidence, self.config.confidence_floor)) if math.isfinite(confidence) else 1.0
            std = self.config.measurement_std_deg_s / sure
            kf = self._kf
            self._r[0, 0] = std * std
            # H given: filterpy takes z as the (1,) vector it is (no reshape_z); R as the 1 x 1 matrix
            # it would build from the scalar: the same arithmetic, without the per-call allocations.
            kf.update(np.array([omega_deg_s]), R=self._r, H=kf.H)
            x, p = kf.x, kf.P
            isfinite = math.isfinite
            if not (isfinite(x[0]) and isfinite(x[1]) and isfinite(p[0, 0]) and isfinite(p[0, 1])
                    and isfinite(p[1, 0]) and isfinite(p[1, 1])):  # fmt: skip
                self._start(omega_deg_s, t_s)  # never carry a broken state on
        return self.output()

    def predict_to(self, t_s: float) -> tuple[float, float]:
        if self._kf is None:
            return math.nan, math.nan
        self._advance(t_s)
        return self.output()

    def output(self) -> tuple[float, float]:
        if self._kf is None:
            return math.nan, math.nan
        omega, rate = float(self._kf.x[0]), float(self._kf.x[1])
        return omega + rate * self.config.predict_ahead_s, rate
