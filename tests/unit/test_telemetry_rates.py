"""``VehicleTelemetry.mean_rates_rad_s`` (rotation compensation's average of the body rates)
gives the same bits as the per-axis trapezoid sum it was written from: speed work on it must
not move a flight."""

from __future__ import annotations

import itertools
import math
import random

from avdm_uav.telemetry import RateSample, VehicleTelemetry


def _reference(tel: VehicleTelemetry, t0_s: float, t1_s: float) -> tuple[float, float, float] | None:
    """The average as first written: the pairs' trapezoids axis by axis, held at the ends."""
    times = list(tel._times)
    rates = list(tel.rates)
    if not times or t1_s < times[0]:
        return None
    j = sum(1 for t in times if t <= t1_s)
    last = rates[j - 1]
    if t1_s - last.t_s > 0.25:
        return None
    i = max(0, sum(1 for t in times if t < t0_s) - 1)
    pts = rates[i:j]
    if len(pts) == 1 or t1_s <= t0_s:
        return last.p_rad_s, last.q_rad_s, last.r_rad_s
    acc = [0.0, 0.0, 0.0]
    span = 0.0
    for a, b in itertools.pairwise(pts):
        lo, hi = max(a.t_s, t0_s), min(b.t_s, t1_s)
        if hi <= lo:
            continue
        w = hi - lo
        for n, (va, vb) in enumerate(((a.p_rad_s, b.p_rad_s), (a.q_rad_s, b.q_rad_s), (a.r_rad_s, b.r_rad_s))):
            ka = (lo - a.t_s) / (b.t_s - a.t_s)
            kb = (hi - a.t_s) / (b.t_s - a.t_s)
            acc[n] += w * (va + 0.5 * (ka + kb) * (vb - va))
        span += w
    tail = t1_s - max(last.t_s, t0_s)
    if tail > 0:
        acc = [acc[0] + tail * last.p_rad_s, acc[1] + tail * last.q_rad_s, acc[2] + tail * last.r_rad_s]
        span += tail
    if span <= 0:
        return last.p_rad_s, last.q_rad_s, last.r_rad_s
    return acc[0] / span, acc[1] / span, acc[2] / span


def test_that_the_mean_rates_are_the_reference_sums_bit_for_bit() -> None:
    rng = random.Random(3)
    compared = 0
    for _ in range(400):
        tel = VehicleTelemetry()
        t = rng.uniform(0.0, 5.0)
        for _ in range(rng.randint(0, 40)):
            t += rng.choice([0.004, 0.01, rng.uniform(1e-4, 0.05)])
            tel._add(RateSample(t, rng.gauss(0, 1), rng.gauss(0, 1), rng.gauss(0, 1)))
        for _ in range(10):
            t1 = t + rng.uniform(-0.5, 0.3)
            t0 = t1 - rng.choice([0.0, 0.005, 0.055, 0.2, -0.01, rng.uniform(0.0, 3.0)])
            t0 = math.nan if rng.random() < 0.03 else t0
            got, want = tel.mean_rates_rad_s(t0, t1), _reference(tel, t0, t1)
            assert repr(got) == repr(want), (t0, t1)
            compared += want is not None and len(tel.rates) > 2
    assert compared > 1000  # most windows average several samples


def test_that_a_line_of_rates_averages_to_its_midpoint() -> None:
    tel = VehicleTelemetry()
    for k in range(11):
        t = 1.0 + 0.01 * k
        tel._add(RateSample(t, 0.0, 2.0 * t, -1.0))
    rates = tel.mean_rates_rad_s(1.02, 1.08)
    assert rates is not None
    p, q, r = rates
    assert p == 0.0 and r == -1.0
    assert math.isclose(q, 2.0 * 1.05, rel_tol=1e-12)
    assert tel.mean_rates_rad_s(0.5, 0.9) is None  # before the first sample
