"""Fitting decoders to ground truth (eq 10), pure numerics.

- :func:`fit_paper_decoder`: (a, b) of eq 9 by alternating iteration: for a fixed b the
  best a is closed form; for a fixed a the best b is a one-dimensional minimisation; the
  two alternate until b stops moving. The error is relative (``(omega - omega_hat)/omega``),
  so slow and fast gratings count alike; the paper does not name its norm.
- :func:`fit_power_law`: ``omega = a x^b`` for the peers (least squares in log-log).
- :func:`build_curves`: one texture class of the calibrated decoder's monotone table.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from avdm_uav.model.config import TextureCurves


@dataclass(frozen=True)
class PaperFit:
    a: float
    b: float
    iterations: int
    rms_relative_error: float


def fit_paper_decoder(
    omega_deg_s: Sequence[float] | np.ndarray,
    period_deg: Sequence[float] | np.ndarray,
    feature: Sequence[float] | np.ndarray,
    b_bounds: tuple[float, float] = (-2.0, 3.0),
    tol: float = 1e-10,
    max_iter: int = 500,
) -> PaperFit:
    """Fit eq 9, ``omega = a * period^b * feature`` with ``feature = (1+C)/(2C) sqrt(R)``."""
    w, lam, x = (np.asarray(v, dtype=np.float64) for v in (omega_deg_s, period_deg, feature))
    ok = np.isfinite(w) & np.isfinite(lam) & np.isfinite(x) & (w > 0) & (lam > 0) & (x > 0)
    w, lam, x = w[ok], lam[ok], x[ok]
    if w.size < 2:
        raise ValueError("fit_paper_decoder: need at least two valid points")
    weight = 1.0 / w**2
    # Alternate on (a', b) with a' = a * lam0^b, lam0 the geometric mean period: the same
    # model, but a' and b are nearly uncorrelated, so the alternation converges in a few
    # rounds instead of zig-zagging along the ridge a ~ lam^-b.
    log_lam = np.log(lam)
    log_lam0 = float(np.mean(log_lam))
    centred = log_lam - log_lam0

    def best_a(b: float) -> float:
        y = np.exp(b * centred) * x
        return float(np.sum(weight * w * y) / np.sum(weight * y * y))

    def cost(b: float, a: float) -> float:
        return float(np.sum(weight * (w - a * np.exp(b * centred) * x) ** 2))

    b = 1.0
    a = best_a(b)
    iterations = 0
    while iterations < max_iter:
        iterations += 1
        res = minimize_scalar(cost, args=(a,), bounds=b_bounds, method="bounded", options={"xatol": tol})
        b_new = float(res.x)
        a = best_a(b_new)
        converged = abs(b_new - b) < tol
        b = b_new
        if converged:
            break
    rms = math.sqrt(cost(b, a) / w.size)
    return PaperFit(a=a * math.exp(-b * log_lam0), b=b, iterations=iterations, rms_relative_error=rms)


def fit_power_law(omega_deg_s: Sequence[float] | np.ndarray, x: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """``omega = a x^b`` by least squares on logs (relative error); returns (a, b)."""
    w, xx = np.asarray(omega_deg_s, dtype=np.float64), np.asarray(x, dtype=np.float64)
    ok = np.isfinite(w) & np.isfinite(xx) & (w > 0) & (xx > 0)
    if ok.sum() < 2:
        raise ValueError("fit_power_law: need at least two positive points")
    b, log_a = np.polyfit(np.log(xx[ok]), np.log(w[ok]), 1)
    return float(math.exp(log_a)), float(b)


def usable_period_rows(mean_q_deg_s: np.ndarray, sharpness: Sequence[float], min_rise: float = 1e-3) -> list[int]:
    """Indices of the period rows :func:`build_curves` can use: a finite positive response at
    the slowest speed that rises at least once, and a sharpness in (0, 1]. (At a coarse scale
    of the multiscale decoder, periods of a few pooled pixels alias and fail this.)"""
    q = np.asarray(mean_q_deg_s, dtype=np.float64)
    out = []
    for i, row in enumerate(q):
        k = float(sharpness[i])
        if not (math.isfinite(k) and 0.0 < k <= 1.0 and math.isfinite(row[0]) and row[0] > 0):
            continue
        if len(row) > 1 and math.isfinite(row[1]) and row[1] > row[0] * (1.0 + min_rise):
            out.append(i)
    return out


def build_curves(
    period_nodes_deg: Sequence[float],
    omega_nodes_deg_s: Sequence[float],
    mean_q_deg_s: np.ndarray,
    sharpness: Sequence[float],
    min_rise: float = 1e-3,
) -> TextureCurves:
    """One texture class's monotone curves from ``mean_q_deg_s[i, j]`` (period i, speed j).

    Each row is cut at the first speed whose response does not rise by at least
    ``min_rise`` (relative) over the previous one: beyond it the response saturates or
    folds back and those speeds cannot be told apart at that period.
    """
    q = np.asarray(mean_q_deg_s, dtype=np.float64)
    if q.shape != (len(period_nodes_deg), len(omega_nodes_deg_s)):
        raise ValueError(f"build_curves: q has shape {q.shape}, expected {(len(period_nodes_deg), len(omega_nodes_deg_s))}")
    rows: list[tuple[float, ...]] = []
    for i, row in enumerate(q):
        kept = [float(row[0])]
        if not (math.isfinite(kept[0]) and kept[0] > 0):
            raise ValueError(f"build_curves: no usable response at the slowest speed for period {period_nodes_deg[i]} deg")
        for v in row[1:]:
            if not (math.isfinite(v) and v > kept[-1] * (1.0 + min_rise)):
                break
            kept.append(float(v))
        if len(kept) < 2:
            raise ValueError(f"build_curves: the response for period {period_nodes_deg[i]} deg does not rise with speed")
        rows.append(tuple(kept))
    return TextureCurves(sharpness=tuple(float(k) for k in sharpness), response_deg_s=tuple(rows))
