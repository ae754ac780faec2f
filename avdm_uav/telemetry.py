"""What the companion hears of the vehicle's motion: velocity, attitude and body rates.

Fed with every MAVLink message the flight link receives (``on_message``, either backend);
keeps the latest NED velocity (LOCAL_POSITION_NED), attitude (ATTITUDE) and a short history
of the body rates on the vehicle's clock (ATTITUDE's ``time_boot_ms``, or HIGHRES_IMU's
``time_usec`` gyro when the vehicle streams it), for rotation compensation and for the
cruise guidance. Pure: messages in, numbers out.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections import deque
from dataclasses import dataclass
from typing import Any, Protocol

RAD_TO_DEG = 180.0 / math.pi
HISTORY_S = 2.0  # body rates kept this long (vehicle clock)


class Message(Protocol):
    """What the telemetry reads of a message: its name and its fields (a wire message, or a
    logged one in replay)."""

    def get_type(self) -> str: ...
    def __getattr__(self, name: str) -> Any: ...


@dataclass(frozen=True, slots=True)
class RateSample:
    t_s: float  # the vehicle's clock (time since boot)
    p_rad_s: float  # roll rate (body x)
    q_rad_s: float  # pitch rate (body y, nose up positive)
    r_rad_s: float  # yaw rate (body z)


class VehicleTelemetry:
    """The vehicle's motion as its telemetry tells it (NaN until heard)."""

    def __init__(self, history_s: float = HISTORY_S) -> None:
        self.history_s = history_s
        self.velocity_ned_m_s = (math.nan, math.nan, math.nan)
        self.roll_rad = self.pitch_rad = self.yaw_rad = math.nan
        self.rates: deque[RateSample] = deque()
        self._times: deque[float] = deque()  # the samples' times, for bisection
        self.velocity_at_s = math.nan  # the companion's clock when the velocity was heard
        self.position_ned_m = (math.nan, math.nan, math.nan)  # LOCAL_POSITION_NED x, y, z (z down)
        self.messages = 0
        self._gyro_from_imu = False

    # -- input ----------------------------------------------------------------------------
    def on_message(self, msg: Message, now_s: float) -> None:
        t = msg.get_type()
        if t == "ATTITUDE":
            self.roll_rad, self.pitch_rad, self.yaw_rad = float(msg.roll), float(msg.pitch), float(msg.yaw)
            if not self._gyro_from_imu:
                self._add(RateSample(msg.time_boot_ms / 1000.0, float(msg.rollspeed), float(msg.pitchspeed), float(msg.yawspeed)))
        elif t == "HIGHRES_IMU":
            self._gyro_from_imu = True  # microsecond stamps and the raw gyro: better than ATTITUDE's
            self._add(RateSample(msg.time_usec / 1e6, float(msg.xgyro), float(msg.ygyro), float(msg.zgyro)))
        elif t == "LOCAL_POSITION_NED":
            v = (float(msg.vx), float(msg.vy), float(msg.vz))
            if not all(math.isfinite(c) for c in v):
                return  # a broken message never reaches the cruise or the supervisor
            self.velocity_ned_m_s = v
            self.velocity_at_s = now_s
            x = (float(getattr(msg, "x", math.nan)), float(getattr(msg, "y", math.nan)), float(getattr(msg, "z", math.nan)))
            if all(math.isfinite(c) for c in x):
                self.position_ned_m = x
        else:
            return
        self.messages += 1

    def _add(self, s: RateSample) -> None:
        if not all(math.isfinite(v) for v in (s.t_s, s.p_rad_s, s.q_rad_s, s.r_rad_s)):
            return  # a broken sample never reaches an estimate
        if self._times and s.t_s <= self._times[-1]:
            if s.t_s < self._times[-1] - 1.0:  # the vehicle's clock stepped back (a reboot): start again
                self.rates.clear()
                self._times.clear()
            else:
                return  # a duplicate or out-of-order sample
        self.rates.append(s)
        self._times.append(s.t_s)
        while self._times and self._times[0] < s.t_s - self.history_s:
            self.rates.popleft()
            self._times.popleft()

    # -- queries ----------------------------------------------------------------------------
    @property
    def altitude_m(self) -> float:
        """Height above the local frame's origin (up positive, from LOCAL_POSITION_NED z); NaN until heard."""
        return -self.position_ned_m[2]

    @property
    def ground_speed_m_s(self) -> float:
        """Horizontal speed over the ground; NaN until heard."""
        vn, ve, _ = self.velocity_ned_m_s
        return math.hypot(vn, ve)

    @property
    def heading_deg(self) -> float:
        """The vehicle's heading (yaw), degrees from north in [0, 360); NaN until heard."""
        return math.degrees(self.yaw_rad) % 360.0 if math.isfinite(self.yaw_rad) else math.nan

    def mean_rates_rad_s(self, t0_s: float, t1_s: float) -> tuple[float, float, float] | None:
        """The body rates averaged over [t0, t1] of the vehicle's clock (trapezoids between the
        samples, held at the ends), from the samples up to ``t1`` only; None without one in
        reach (no sample at or before ``t1`` within the history)."""
        times = self._times
        if not times or t1_s < times[0]:
            return None
        j = bisect.bisect_right(times, t1_s)  # samples [0, j) are at or before t1
        last = self.rates[j - 1]
        if t1_s - last.t_s > 0.25:  # the telemetry stopped: no rates to trust
            return None
        i = max(0, bisect.bisect_left(times, t0_s) - 1)  # the sample at or before t0 (held before it)
        if j - i == 1 or t1_s <= t0_s:
            return last.p_rad_s, last.q_rad_s, last.r_rad_s
        # One pass over the pairs of samples in [i, j), each pair's weights computed once (the
        # same operations in the same order as per axis: the bits do not depend on the form).
        acc_p = acc_q = acc_r = 0.0
        span = 0.0
        it = itertools.islice(self.rates, i, j)
        a = next(it, last)  # (none: the loop does not run)
        for b in it:
            a_t, b_t = a.t_s, b.t_s
            lo = t0_s if t0_s > a_t else a_t  # max(a_t, t0_s)
            hi = t1_s if t1_s < b_t else b_t  # min(b_t, t1_s)
            if hi > lo:
                w = hi - lo
                d_t = b_t - a_t
                half = 0.5 * ((lo - a_t) / d_t + (hi - a_t) / d_t)  # the mean of the line over [lo, hi], as a fraction
                va = a.p_rad_s
                acc_p += w * (va + half * (b.p_rad_s - va))
                va = a.q_rad_s
                acc_q += w * (va + half * (b.q_rad_s - va))
                va = a.r_rad_s
                acc_r += w * (va + half * (b.r_rad_s - va))
                span += w
            a = b
        tail = t1_s - (t0_s if t0_s > last.t_s else last.t_s)  # after the last sample: held
        if tail > 0:
            acc_p, acc_q, acc_r = acc_p + tail * last.p_rad_s, acc_q + tail * last.q_rad_s, acc_r + tail * last.r_rad_s
            span += tail
        if span <= 0:
            return last.p_rad_s, last.q_rad_s, last.r_rad_s
        return acc_p / span, acc_q / span, acc_r / span
