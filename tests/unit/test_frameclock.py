"""Which frame times the companion believes (issue 11 items 2-4)."""

from __future__ import annotations

import math

from avdm_uav.frameclock import FrameClock, Stamp

DT = 0.005


def feed(clock: FrameClock, times: list[float], latency_s: float = 0.003) -> list[Stamp]:
    """Frames taken at ``times`` of the camera's own clock, arriving DT apart on ours."""
    return [clock.check(t, 100.0 + k * DT + latency_s) for k, t in enumerate(times)]


def test_that_a_steady_camera_is_believed_whatever_its_epoch() -> None:
    c = FrameClock()
    assert set(feed(c, [1e6 + k * DT for k in range(100)])) == {Stamp.OK}
    assert c.rejected == {}


def test_that_a_nan_or_inf_stamp_is_dropped_and_the_next_frames_go_on() -> None:
    c = FrameClock()
    times = [k * DT for k in range(20)]
    times[10], times[11] = math.nan, math.inf
    out = feed(c, times)
    assert out[10] is Stamp.NON_FINITE and out[11] is Stamp.NON_FINITE
    assert all(v is Stamp.OK for k, v in enumerate(out) if k not in (10, 11))
    assert c.rejected == {"timestamp-not-finite": 2}


def test_that_one_frame_1000_s_ahead_costs_that_frame_only() -> None:
    """Issue 11 item 4: it made every later frame 'not increasing' for the rest of the flight."""
    c = FrameClock()
    times = [k * DT for k in range(40)]
    times[10] += 1000.0
    out = feed(c, times)
    assert out[10] is Stamp.OUT_OF_LINE
    assert all(v is Stamp.OK for k, v in enumerate(out) if k != 10)


def test_that_a_duplicate_or_reordered_frame_is_dropped() -> None:
    c = FrameClock()
    out = feed(c, [0.0, DT, 2 * DT, 2 * DT, 1.5 * DT, 3 * DT])
    assert out == [Stamp.OK, Stamp.OK, Stamp.OK, Stamp.NOT_INCREASING, Stamp.NOT_INCREASING, Stamp.OK]


def test_that_a_clock_that_steps_back_is_adopted_after_five_frames() -> None:
    """Issue 11 item 3: ``t - last_valid`` went negative and the hold never expired."""
    c = FrameClock()
    times = [k * DT for k in range(20)] + [-30.0 + k * DT for k in range(20, 40)]
    out = feed(c, times)
    assert out[20:24] == [Stamp.OUT_OF_LINE] * 4 and out[24] is Stamp.RESTART
    assert set(out[25:]) == {Stamp.OK}
    assert c.last_t_s == times[-1]


def test_that_a_restarted_camera_counting_from_zero_is_adopted() -> None:
    c = FrameClock()
    times = [50.0 + k * DT for k in range(20)] + [k * DT for k in range(20)]
    out = feed(c, times)
    assert out.count(Stamp.RESTART) == 1 and set(out[25:]) == {Stamp.OK}


def test_that_scattered_outliers_never_make_a_restart() -> None:
    c = FrameClock()
    times = [k * DT for k in range(60)]
    for k in (10, 12, 14, 16, 18, 20):  # outliers that do not agree with one another
        times[k] += 1000.0 * k
    out = feed(c, times)
    assert Stamp.RESTART not in out and out.count(Stamp.OUT_OF_LINE) == 6


def test_that_latency_jitter_within_the_tolerance_is_fine() -> None:
    c = FrameClock()
    out = [c.check(k * DT, 10.0 + k * DT + (0.3 if k % 7 == 0 else 0.0)) for k in range(100)]
    assert set(out) == {Stamp.OK}
