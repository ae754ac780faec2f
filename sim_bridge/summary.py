"""What a flight is worth: the summary of a trace.

It leads with what cannot be fooled by a flight that flew away: ``agl_dev_p95``, the 95th
percentile after calibration of ``|AGL / h_ref - 1|`` where ``h_ref = v / omega_set`` is the
height the regulated angular velocity implies at the speed flown (``v`` the speed along the
track; at a constant speed, the calibration height); ``agl_max_ratio``, the largest
``AGL / h_ref``; and ``flew_away``, true if the vehicle was ever more than 3 ``h_ref`` above
the ground after calibration (or never calibrated and climbed past 3 start heights).
``vision_lost`` and ``handed_back``: the companion's supervisor handed the vehicle back to its
autopilot (the following is judged up to then; the crash and fly-away tests to the end).
``agl_cal_dev_p95``: the same percentile of ``|AGL / AGL at calibration - 1|`` (the issue-12
snow target's metric: it does not forgive a calibration that read the speed wrong).
``confidence_median`` and ``unsure_fraction``: the estimates' confidence while following, and
the share of frames with none (invalid) or too little to fly on (below the companion's
``controller.min_confidence``, which the flight reports in ``FlightResult.min_confidence``).

``agl_rel_rms`` is the standard deviation of the height above ground divided by its mean,
after calibration: how much the height above ground varies, whatever height omega_set
settled on. ``level_agl_rel_rms`` is the same metric for a level flight at the altitude held
during calibration along the same path (what not following at all would score), and
``following_ratio`` their ratio: 0 is perfect following, 1 no better than flying level.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sim_bridge.scenario import Scenario


@dataclass
class FlightResult:
    """A SITL flight, lockstep or real time: the vehicle's truth joined with the companion's
    trace frame by frame (``trace``: columns by name), and what became of it."""

    scenario: Scenario
    detector: str
    trace: dict[str, np.ndarray]
    reasons: list[str | None]  # per frame: why the estimate was invalid (None: valid)
    crashed: bool
    setpoints: int
    setpoint_rate_hz: float  # the companion's configured rate
    omega_set_deg_s: float
    calibrated_at_s: float
    wall_s: float
    aborted: str | None = None
    handed_back: str | None = None  # why the companion's supervisor handed the vehicle back (the vision lost ...)
    handed_back_at_s: float = math.nan  # when (the trace's clock); the flight goes on under the autopilot
    extra: dict[str, Any] = field(default_factory=dict)
    min_confidence: float = math.nan  # the companion's controller.min_confidence; NaN: not known (no unsure share)
    # calibrated on rising ground (docs/SAFETY.md): the times (first, last) of the level flight omega_set came from
    calibration_reference_s: tuple[float, float] | None = None

    @property
    def frames(self) -> int:
        return len(self.trace["t_s"])


def _rel_rms(agl: np.ndarray) -> float:
    if agl.size < 2:
        return math.nan
    mean = float(np.mean(agl))
    return float(np.std(agl)) / mean if mean > 0 else math.nan


def _calibration_agl(tr: dict[str, np.ndarray], after: np.ndarray, cal: float,
                     reference_s: tuple[float, float] | None) -> float:  # fmt: skip
    """The true height the calibration meant: the AGL at its first judged frame; for a
    calibration on rising ground (omega_set from the level flight before the rise), the median
    AGL over that level flight's frames (at the alarm the ground had already risen a third)."""
    if not (math.isfinite(cal) and after.any()):
        return math.nan
    if reference_s is not None:
        first, last = reference_s
        span = (tr["t_s"] >= first) & (tr["t_s"] <= last)
        if span.any():
            return float(np.median(tr["agl_m"][span]))
    return float(tr["agl_m"][np.argmax(after)])


def summarise(result: FlightResult) -> dict[str, Any]:
    tr = result.trace
    t = tr["t_s"]
    frames = result.frames
    duration = float(t[-1]) if frames else 0.0
    cal = result.calibrated_at_s
    after_cal = t >= cal if math.isfinite(cal) else np.zeros_like(t, dtype=bool)
    # the following is judged while the companion flew; after a hand-back the autopilot holds
    # the vehicle (still judged: a crash or a fly-away there counts like any other)
    handed_at = result.handed_back_at_s
    after = after_cal & (t < handed_at) if math.isfinite(handed_at) else after_cal
    after = after & _cruising(tr, after_cal, cal)
    agl = tr["agl_m"][after]
    if math.isfinite(cal) and after.any():
        alt_cal = float(tr["altitude_m"][np.argmax(after)])
        level = alt_cal - tr["terrain_m"][after]
    else:
        alt_cal = math.nan
        level = np.array([])
    rel = _rel_rms(agl)
    level_rel = _rel_rms(level)
    agl_cal = _calibration_agl(tr, after, cal, result.calibration_reference_s)
    cal_dev = float(np.percentile(np.abs(agl / agl_cal - 1.0), 95)) if agl.size and agl_cal > 0 else math.nan
    ratio = rel / level_rel if math.isfinite(rel) and math.isfinite(level_rel) and level_rel > 1e-9 else math.nan
    valid = tr["valid"][after] if after.any() else tr["valid"]
    reasons = Counter(r for r, a in zip(result.reasons, after, strict=True) if r is not None and a)
    err = tr["omega_est_deg_s"][after] - tr["omega_true_deg_s"][after]
    wall = result.wall_s
    c = result.scenario.config
    following = _against_h_ref(tr, after, after_cal, result.omega_set_deg_s, c.start_agl_m)
    rotation = _rotation_error(tr, after)
    vision_lost = result.handed_back is not None and result.handed_back.startswith("vision lost")
    return {
        "scenario": c.name,
        "detector": result.detector,
        "seed": c.seed,
        "crashed": bool(result.crashed),
        **following,
        "agl_cal_dev_p95": cal_dev,
        **_confidence(tr, after, result.min_confidence),
        "vision_lost": bool(vision_lost),
        "handed_back": result.handed_back,
        "handed_back_at_s": handed_at,
        "aborted": result.aborted,
        "agl_max_m": float(np.max(tr["agl_m"])) if frames else math.nan,
        "duration_s": round(duration, 6),
        "agl_min_m": float(np.min(tr["agl_m"])) if frames else math.nan,
        "agl_mean_m": float(np.mean(agl)) if agl.size else math.nan,
        "agl_rel_rms": rel,
        "level_agl_rel_rms": level_rel,
        "following_ratio": ratio,
        **rotation,
        "level_would_crash": bool(level.size and float(np.min(level)) <= c.crash_agl_m),
        "omega_set_deg_s": result.omega_set_deg_s,
        "calibrated_at_s": cal,
        "calibrated_on_rise": result.calibration_reference_s is not None,
        "calibration_altitude_m": alt_cal,
        "camera_rate_hz": c.camera.frame_rate_hz,
        "frames": frames,
        "setpoints": result.setpoints,
        "setpoint_rate_hz": result.setpoint_rate_hz,
        "valid_fraction": float(np.mean(valid)) if valid.size else math.nan,
        "invalid_reasons": dict(reasons.most_common()),
        "omega_bias_deg_s": float(np.nanmean(err)) if err.size and np.isfinite(err).any() else math.nan,
        "wall_s": round(wall, 4),
        "realtime_factor": round(duration / wall, 2) if wall > 0 else math.nan,
        **result.extra,
    }


def one_paragraph(s: dict[str, Any]) -> str:
    """The summary as a sentence or three, for the terminal."""
    name = f"{s['scenario']} (seed {s['seed']}, {s['detector']})"
    if s["aborted"]:
        fate = "CRASHED after the companion let go" if s["crashed"] else "no crash"
        return f"{name}: ABORTED after {s['duration_s']:.1f} s: {s['aborted']} ({fate})."
    fate = "CRASHED" if s["crashed"] else ("FLEW AWAY" if s["flew_away"] else "completed without crashing")
    if s.get("vision_lost") and not s["crashed"] and not s["flew_away"]:
        fate = (f"VISION LOST, handed back to the autopilot at {s['handed_back_at_s']:.1f} s ({s['handed_back']}); "
                f"no crash, at most {s['agl_max_m']:.2f} m above the ground,")  # fmt: skip
    elif s.get("handed_back"):
        fate += f" (handed back at {s['handed_back_at_s']:.1f} s: {s['handed_back']})"
    ratio = s["following_ratio"]
    ratio_text = (
        f"following ratio {ratio:.3f} (0 is perfect, 1 is no better than flying level)"
        if math.isfinite(ratio)
        else "following ratio n/a (level flight would not vary)"
    )
    following = " while the companion flew" if s.get("handed_back") else ""
    return (
        f"{name}: {fate} in {s['duration_s']:.1f} s of flight. "
        f"Height above ground{following} against the height omega_set implies (h_ref = v / omega_set): within "
        f"{100 * s['agl_dev_p95']:.1f}% in 95% of the flight, at most {s['agl_max_ratio']:.2f} h_ref. "
        f"omega_set {s['omega_set_deg_s']:.1f} deg/s after calibration at {s['calibrated_at_s']:.2f} s; height above ground "
        f"{s['agl_mean_m']:.3f} m on average (min {s['agl_min_m']:.3f} m), varying {100 * s['agl_rel_rms']:.1f}% "
        f"against {100 * s['level_agl_rel_rms']:.1f}% for level flight: {ratio_text}. "
        f"{s['frames']} frames at {s['camera_rate_hz']:g} Hz, {s['setpoints']} setpoints, {100 * s['valid_fraction']:.1f}% valid estimates; "
        f"{s['wall_s']:.2f} s wall time ({s['realtime_factor']:.1f}x real time)."
    )


def _confidence(tr: dict[str, np.ndarray], after: np.ndarray, min_confidence: float) -> dict[str, float]:
    """The estimates' confidence while following: its median over the frames that have one, and
    the share of frames with none at all (invalid, 0) or too little to fly on (below the
    companion's ``min_confidence``); NaN where the trace has no such column (and the share NaN
    where the threshold is not known)."""
    conf = tr.get("confidence")
    if conf is None or not after.any():
        return {"confidence_median": math.nan, "unsure_fraction": math.nan}
    c = conf[after]
    known = np.isfinite(c)
    unsure = float(np.mean(known & (c < min_confidence))) if math.isfinite(min_confidence) else math.nan
    return {"confidence_median": float(np.median(c[known])) if known.any() else math.nan, "unsure_fraction": unsure}


BRAKING_CODE = 2  # the trace's guard column: the supervisor's Guard.BRAKING (avdm_uav.supervisor.GUARD_CODES)


def _cruising(tr: dict[str, np.ndarray], after_cal: np.ndarray, cal: float) -> np.ndarray:
    """The frames the companion was following on: those it processed (a stalled camera's were
    never seen), not while its supervisor braked the vehicle to a hover, and not below half the
    speed flown at calibration (h_ref = v / omega_set means nothing at a standstill: a hover at
    the right height would read as a fly-away). A stall, a brake and whatever followed are
    judged by the crash and fly-away tests over the whole flight instead."""
    ok = np.ones_like(after_cal, dtype=bool)
    if "guard" in tr and np.isfinite(tr["guard"]).any():
        guard = tr["guard"]
        ok &= np.isfinite(guard) & (guard != BRAKING_CODE)  # frames the companion flew on (a stalled camera's: none)
    if math.isfinite(cal) and after_cal.any():
        v_cal = float(tr["vx_m_s"][np.argmax(after_cal)])
        if v_cal > 0:
            ok &= tr["vx_m_s"] >= 0.5 * v_cal
    return ok


def _against_h_ref(tr: dict[str, np.ndarray], after: np.ndarray, after_cal: np.ndarray, omega_set_deg_s: float,
                   start_agl_m: float) -> dict[str, Any]:  # fmt: skip
    """The height above ground against ``h_ref = v / omega_set`` while following (``after``),
    and whether the vehicle flew away: above 3 h_ref while following, or above 3 times the
    largest h_ref of the following at any time after calibration (a hand-back included: a
    vehicle that climbs on after the companion let go flew away too)."""
    agl = tr["agl_m"]
    if not (math.isfinite(omega_set_deg_s) and omega_set_deg_s > 0 and after.any()):
        away = bool(agl.size and np.nanmax(agl) > 3.0 * start_agl_m)
        return {"agl_dev_p95": math.nan, "agl_max_ratio": math.nan, "flew_away": away}
    h_ref = tr["vx_m_s"][after] / math.radians(omega_set_deg_s)
    ok = np.isfinite(h_ref) & (h_ref > 1e-3)
    ratio = agl[after][ok] / h_ref[ok]
    if not ratio.size:
        away = bool(np.nanmax(agl[after_cal]) > 3.0 * start_agl_m)
        return {"agl_dev_p95": math.nan, "agl_max_ratio": math.nan, "flew_away": away}
    h_top = float(np.max(h_ref[ok]))
    return {
        "agl_dev_p95": float(np.percentile(np.abs(ratio - 1.0), 95)),
        "agl_max_ratio": float(np.max(ratio)),
        "flew_away": bool(np.any(ratio > 3.0) or np.nanmax(agl[after_cal]) > 3.0 * h_top),
    }


MIN_PITCH_RATE_STD_DEG_S = 1.0  # below this pitch-rate spread the rotational share is not measured (n/a)


def _slope(x: np.ndarray, y: np.ndarray) -> float:
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 10 or np.std(x[ok]) < 1e-9:
        return math.nan
    return float(np.polyfit(x[ok], y[ok], 1)[0])


def _rotation_error(tr: dict[str, np.ndarray], after: np.ndarray) -> dict[str, Any]:
    """How much of the pitch rate reaches the estimate, with and without the rotation removed.

    ``rotation_slope`` is the slope of the estimate's error (estimate - true v/h) against the
    true pitch rate, ``raw_rotation_slope`` that of the estimate before derotation (the
    estimate plus the rotation removed); ``rotation_removed`` = 1 - their ratio, the share of
    the rotational error the compensation removed (the issue's measure, with magnitudes: removing too
    much is an error too)."""
    q = tr["pitch_rate_deg_s"][after] if "pitch_rate_deg_s" in tr else np.array([])
    if not q.size:
        return {}
    est, true = tr["omega_est_deg_s"][after], tr["omega_true_deg_s"][after]
    removed = tr["rotation_deg_s"][after] if "rotation_deg_s" in tr else np.zeros_like(est)
    raw = est + np.where(np.isfinite(removed), removed, 0.0)
    slope, raw_slope = _slope(q, est - true), _slope(q, raw - true)
    q_std = float(np.nanstd(q)) if np.isfinite(q).any() else math.nan
    # A flight that hardly pitches says nothing of the rotation's share (its slopes are noise)
    ok = math.isfinite(slope) and math.isfinite(raw_slope) and abs(raw_slope) > 1e-6 and q_std >= MIN_PITCH_RATE_STD_DEG_S
    share = 1.0 - abs(slope) / abs(raw_slope) if ok else math.nan  # over-compensation counts as error too
    return {
        "pitch_rate_std_deg_s": q_std,
        "rotation_slope": slope,
        "raw_rotation_slope": raw_slope,
        "rotation_removed": share,
    }
