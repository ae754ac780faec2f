"""How fast the ground under the vehicle rises, from the vision and the vehicle's altitude.

While the vision is usable it gives the height, ``h = v / omega`` (v the ground speed, omega
the Kalman filter's estimate), and the autopilot gives the altitude; their difference is the
ground's altitude under the vehicle. ``GroundRise`` fits a line to it over the last
``rise_tau_s`` (an exponentially weighted least-squares fit, O(1) a frame): its slope is the
ground's rise in m/s (up positive; ``v`` times the terrain's slope). It also keeps the rise's
typical size over the last ``roughness_tau_s`` (an exponentially weighted RMS): how hilly the
ground has been, and the ground's altitude ``level_m`` at the last estimate (the fitted line
there: where the ground was when the vision last saw it). A bias of the vision by a factor b, constant over the fit (a texture read
10 % slow: b = 1.1), makes the rise ``b g + (1 - b) vz`` (g the true rise, vz the vehicle's
climb): a tenth off, and exact in level flight.

Pure: no clock, no I/O; fed by the supervisor (``avdm_uav.supervisor``), which uses it to
climb while the vision is blind.
"""

from __future__ import annotations

import math


class GroundRise:
    """The ground's rise rate ``rate_m_s`` (m/s, up positive), its recent RMS ``roughness_m_s``
    and its altitude ``level_m`` at ``t_s`` (the last estimate's time); NaN until the usable
    estimates span a fraction of ``rise_tau_s``."""

    def __init__(self, rise_tau_s: float, roughness_tau_s: float) -> None:
        if not (math.isfinite(rise_tau_s) and rise_tau_s > 0 and math.isfinite(roughness_tau_s) and roughness_tau_s > 0):
            raise ValueError(f"time constants must be finite and > 0, got {rise_tau_s!r}, {roughness_tau_s!r}")
        self.rise_tau_s = rise_tau_s
        self.roughness_tau_s = roughness_tau_s
        self.reset()

    def reset(self) -> None:
        self._t_ref = math.nan  # times are taken from here (the sums stay well conditioned)
        self._t_last = math.nan
        self._s = [0.0] * 5  # weighted sums of 1, x, x^2, y, x y
        self._mean_sq = 0.0
        self._weight_sq = 0.0  # the RMS's weight so far (it starts from nothing, not from 0)
        self.rate_m_s = math.nan
        self.roughness_m_s = math.nan
        self.level_m = math.nan
        self.t_s = math.nan

    def update(self, t_s: float, altitude_m: float, height_m: float) -> None:
        """A usable estimate at ``t_s``: the vehicle at ``altitude_m`` (up), ``height_m`` above
        the ground by the vision. Non-finite input, or a time not after the last, is ignored."""
        if not (math.isfinite(t_s) and math.isfinite(altitude_m) and math.isfinite(height_m) and height_m > 0):
            return
        if math.isfinite(self._t_last) and t_s <= self._t_last:
            return
        if not math.isfinite(self._t_ref):
            self._t_ref = t_s
        dt = t_s - self._t_last if math.isfinite(self._t_last) else math.inf
        self._t_last = t_s
        x, y = t_s - self._t_ref, altitude_m - height_m
        d = math.exp(-dt / self.rise_tau_s)
        s = self._s
        for k, v in enumerate((1.0, x, x * x, y, x * y)):
            s[k] = d * s[k] + v
        n = s[0]
        var = s[2] / n - (s[1] / n) ** 2
        if n < 2.0 or var <= (0.25 * self.rise_tau_s) ** 2:  # too short a stretch to fit a slope to
            return
        self.rate_m_s = (s[4] / n - s[1] / n * s[3] / n) / var
        self.level_m = s[3] / n + self.rate_m_s * (x - s[1] / n)  # the fitted line at the last estimate
        self.t_s = t_s
        r = math.exp(-min(dt, 10 * self.roughness_tau_s) / self.roughness_tau_s)
        self._mean_sq = r * self._mean_sq + (1 - r) * self.rate_m_s**2
        self._weight_sq = r * self._weight_sq + (1 - r)
        self.roughness_m_s = math.sqrt(self._mean_sq / self._weight_sq)
