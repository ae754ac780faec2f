"""A first confidence for an estimate: is there texture to see along the motion axis, above
the sensor's noise?

The model's own gate is the Michelson contrast of the frame's darkest and brightest pixels,
which sensor noise alone passes (a uniform grey with 1 % noise has a contrast of a few per
cent, and a frame of pure noise one of 100 %); stripes along the track have all the contrast
one could want and no motion to see. So, on the region of interest the model sees (rows along
the motion axis):

- each column's mean along the motion axis is removed: what is left is the texture the motion
  moves past the pixels (stripes along the track leave nothing but noise);
- the *texture energy* is the part of that variance that is correlated, over one pixel along
  the motion axis (in the frame) or over one frame (at the same pixel, or moved by the whole
  rows along the motion axis, up to ``max_shift_px``, that correlate best), whichever is
  larger: white sensor noise correlates with none, so noise alone has a texture energy near
  zero (within a few sampling spreads, ~ 1/sqrt(pixels) of its variance each); a texture
  finer than two pixels decorrelates within a pixel, and at a slow camera (30-60 frames/s)
  also at the same pixel within a frame once it moves a pixel or more a frame, but not at the
  shift it moved by;
- the *noise energy* is the rest of the variance, and never less than the sensor's noise
  floor squared (``noise_floor``, a fraction of full scale: a uniform frame from a camera
  with no noise at all still has its quantisation and read noise);
- the *motion*: texture that does not move past the pixels is no use either. Stripes along
  the track, seen in perspective, curve across the rows and pass the test above, yet the
  forward motion leaves them where they are, and the vehicle's pitching moves them along the
  rows exactly as a translation would. So two frames ``motion_lag_s`` apart are compared:
  the change left once the old frame is moved by the vehicle's own rotation (``rotation_deg_s``
  of the estimate, from the body rates; none without them) against the change left after the
  best translation along the motion axis (whole pixels up to ``max_shift_px``). A texture
  the vehicle flies over is explained far better by a translation; noise, a bare or static
  scene, and stripes along the track are not explained better than by the rotation alone.
  The *motion energy* is that improvement, against two frames' noise. It is smoothed, but
  taken at once when it falls below a quarter of the threshold (clearly nothing moves): a
  frozen sensor, which repeats the very same pixels, noise and all, has no motion at the
  first repeat;
- confident when texture / noise and motion / noise are both >= ``min_snr`` and the
  texture's amplitude is above ``min_texture`` (of full scale). A hover has no motion: no
  estimate is confident there, rightly (v / h is 0 / h).

Both energies are smoothed over ``smoothing_s`` so one frame does not flip the verdict.

The verdict's *level* in [0, 1] (``Texture.level``, which the companion multiplies into the
estimate's ``confidence``) is how far the weakest of the three ratios (texture / noise and
motion / noise against ``min_snr``, the texture's amplitude against ``min_texture``) clears
its threshold, on a log scale: 0 at the threshold (or below: not confident), 1 at
``full_ratio`` times it or more (``log(r) / log(full_ratio)`` between).
This is numpy on the region of interest (30 x 60 pixels), with the shifted correlation
compiled (``avdm_uav.confidence_kernels``).
"""

from __future__ import annotations

import functools
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from avdm_common.configio import require
from avdm_uav.confidence_kernels import best_shift_correlation


@dataclass(frozen=True)
class ConfidenceConfig:
    enabled: bool = True
    min_snr: float = 1.0  # texture energy over noise energy: at least as much texture as noise
    noise_floor: float = 2.0 / 255.0  # the sensor's noise std at least (fraction of full scale): ~2 grey levels
    min_texture: float = 0.01  # texture amplitude (std, fraction of full scale) below this is no texture
    smoothing_s: float = 0.05  # time constant of the energies' smoothing
    motion_lag_s: float = 0.025  # the motion test compares frames this far apart (at least one frame)
    max_shift_px: int = 10  # ... over translations of up to this many pixels along the motion axis
    full_ratio: float = 4.0  # the level reaches 1 when the weakest ratio is this many times its threshold

    def __post_init__(self) -> None:
        require(isinstance(self.enabled, bool), "enabled", f"must be true or false, got {self.enabled!r}")
        require(isinstance(self.max_shift_px, int) and 1 <= self.max_shift_px <= 64, "max_shift_px",
                f"must be a whole number of pixels in [1, 64], got {self.max_shift_px!r}")  # fmt: skip
        for name in ("min_snr", "noise_floor", "min_texture", "smoothing_s", "motion_lag_s"):
            v = getattr(self, name)
            require(isinstance(v, (int, float)) and math.isfinite(v) and v >= 0, name, f"must be a finite number >= 0, got {v!r}")
        require(isinstance(self.full_ratio, (int, float)) and math.isfinite(self.full_ratio) and self.full_ratio > 1,
                "full_ratio", f"must be a finite number > 1, got {self.full_ratio!r}")  # fmt: skip
        require(self.noise_floor <= 0.5 and self.min_texture <= 0.5, "noise_floor",
                "noise_floor and min_texture are fractions of full scale (<= 0.5)")  # fmt: skip


@dataclass(frozen=True, slots=True)
class Texture:
    """One frame's verdict: the smoothed energies (fractions of full scale, squared), their
    ratios and the verdict (both ratios at least ``min_snr``, the texture above ``min_texture``)."""

    texture_energy: float
    noise_energy: float
    snr: float
    confident: bool
    motion_snr: float = math.nan  # the frame-to-frame change's structure over its noise
    level: float = 0.0  # in [0, 1]: how far the weakest ratio clears its threshold (0: not confident)


def clearance(ratio: float, threshold: float, full_ratio: float) -> float:
    """How far ``ratio`` clears ``threshold``, in [0, 1] on a log scale: 0 at or below it (or
    NaN), 1 at ``full_ratio`` times it or more; any ratio clears a threshold of 0."""
    if not ratio >= threshold:
        return 0.0
    if threshold <= 0.0 or math.isinf(ratio):
        return 1.0
    return min(1.0, math.log(ratio / threshold) / math.log(full_ratio))


class TextureConfidence:
    """Texture against noise along the motion axis (axis 0 of the region of interest)."""

    def __init__(self, config: ConfidenceConfig, pixel_pitch_deg: float = 2.0) -> None:
        self.config = config
        self.pixel_pitch_deg = pixel_pitch_deg
        self.reset()

    def reset(self) -> None:
        """Forget the previous frame (a new region of interest, a restarted camera)."""
        self._prev: np.ndarray | None = None
        self._history: deque[tuple[float, np.ndarray]] = deque(maxlen=64)  # (t, frame) for the motion test
        self._t_s = math.nan
        self._tex = math.nan
        self._var = math.nan
        self._motion = math.nan

    def update(self, roi: np.ndarray, t_s: float, rotation_deg_s: float = math.nan) -> Texture:
        """The verdict on one region of interest at ``t_s``; ``rotation_deg_s``: the image motion
        along the motion axis that the vehicle's own rotation makes (NaN: unknown, taken as 0)."""
        c = self.config
        # (the same float32 operations as np.asarray, np.mean..., with fewer numpy calls: this
        # runs on every frame of a flight; tests/unit/test_sim_speed_identity.py checks the bits)
        whole = roi.dtype == np.uint8 or roi.dtype == np.uint16  # integer pixels: always finite
        if roi.dtype == np.uint8:
            x = np.multiply(roi, np.float32(1.0 / 255.0), dtype=np.float32)
        elif roi.dtype == np.uint16:
            x = np.multiply(roi, np.float32(1.0 / 65535.0), dtype=np.float32)
        else:
            x = np.asarray(roi, dtype=np.float32)
        if x.ndim != 2 or x.shape[0] < 2 or not (whole or np.isfinite(x).all()):
            self.reset()
            return Texture(math.nan, math.nan, math.nan, False)
        col = np.add.reduce(x, axis=0, dtype=np.float32)  # x.mean(axis=0, dtype=np.float32), as np.mean divides
        np.true_divide(col, np.intp(x.shape[0]), out=col, casting="unsafe")
        d = x - col  # what moves past the pixels along the motion axis
        var = _mean32(d * d)
        spatial = _mean32(d[1:] * d[:-1])
        temporal = -math.inf
        if self._prev is not None and self._prev.shape == d.shape:  # at the shift the texture moved by
            s_max = self._shift_margin(d.shape[0])
            temporal = best_shift_correlation(d, self._prev, s_max) if d.shape[1] >= 2 else _mean32(d * self._prev)
        self._prev = d
        tex = max(0.0, spatial, temporal)
        motion = self._motion_energy(x, t_s, rotation_deg_s)
        alpha = 1.0
        if math.isfinite(self._t_s) and c.smoothing_s > 0 and t_s > self._t_s:
            alpha = 1.0 - math.exp(-(t_s - self._t_s) / c.smoothing_s)
        if math.isfinite(t_s):
            self._t_s = t_s
        if math.isnan(self._tex):
            self._tex, self._var = tex, var
        else:
            self._tex += alpha * (tex - self._tex)
            self._var += alpha * (var - self._var)
        noise = max(self._var - self._tex, c.noise_floor**2)
        if math.isfinite(motion):
            # quick to distrust what clearly does not move (a quarter of the threshold): a frozen
            # sensor or a scene that stops must not be flown on for the smoothing's time (a
            # descent at the limit, 0.3 m, was); marginal frames are smoothed as the rest
            if math.isnan(self._motion) or (motion < self._motion and motion < 0.25 * c.min_snr * 2.0 * noise):
                self._motion = motion
            else:
                self._motion += alpha * (motion - self._motion)
        snr = self._tex / noise
        motion_snr = self._motion / (2.0 * noise) if math.isfinite(self._motion) else math.nan  # two frames' noise
        confident = (
            snr >= c.min_snr and math.sqrt(self._tex) >= c.min_texture and math.isfinite(motion_snr) and motion_snr >= c.min_snr
        )
        level = 0.0
        if confident:
            level = min(clearance(snr, c.min_snr, c.full_ratio), clearance(motion_snr, c.min_snr, c.full_ratio),
                        clearance(math.sqrt(self._tex), c.min_texture, c.full_ratio))  # fmt: skip
        return Texture(self._tex, noise, snr, confident, motion_snr, level)

    def _shift_margin(self, rows: int) -> int:
        """The whole-row shifts both tests search: up to ``max_shift_px``, and a third of the rows."""
        return min(self.config.max_shift_px, rows // 3)

    def _motion_energy(self, x: np.ndarray, t_s: float, rotation_deg_s: float) -> float:
        """How much better a translation along the motion axis explains the change from the
        frame ``motion_lag_s`` ago than the vehicle's rotation alone (mean squared, >= 0);
        NaN until there is such a frame."""
        c = self.config
        hist = self._history
        if hist and not (math.isfinite(t_s) and t_s > hist[-1][0]):
            hist.clear()  # a time that does not increase: start again
        old = None
        for t_old, frame in reversed(hist):
            if t_s - t_old >= c.motion_lag_s * 0.999:
                old = (t_old, frame)
                break
        hist.append((t_s, x))
        while len(hist) > 1 and t_s - hist[1][0] >= c.motion_lag_s * 0.999:
            hist.popleft()  # the newest frame old enough stays the oldest kept
        if old is None or old[1].shape != x.shape:
            return math.nan
        if len(hist) >= 2 and hist[-2][1].shape == x.shape and bool((hist[-2][1] == x).all()):
            return 0.0  # the very same pixels again, noise and all: a frozen sensor, nothing moved
        t_old, prev = old
        rows = x.shape[0]
        rot = rotation_deg_s if math.isfinite(rotation_deg_s) else 0.0
        rot_px = rot * (t_s - t_old) / self.pixel_pitch_deg
        s_max = self._shift_margin(rows)
        if abs(rot_px) > s_max:
            return math.nan  # rotating faster than the search reaches: no verdict (the last one holds)
        static = _shifted_residual(x, prev, rot_px, s_max)
        best = min(static, _best_whole_shift_residual(x, prev, s_max))
        return max(0.0, static - best)


def _shifted_residual(new: np.ndarray, old: np.ndarray, shift_px: float, margin: int) -> float:
    """Mean squared difference between ``new`` and ``old`` moved ``shift_px`` rows toward
    increasing row index (linear between whole rows), over the rows ``margin`` from either end."""
    rows = new.shape[0]
    i = math.floor(shift_px)
    f = shift_px - i
    r = np.arange(margin, rows - margin)
    src = r - i
    moved = old[src] if f == 0.0 else (1.0 - f) * old[src] + f * old[src - 1]
    diff = new[margin : rows - margin] - moved
    return _mean32(diff * diff)


def _mean32(a: np.ndarray) -> float:
    """``float(np.mean(a))`` of a float32 array, without np.mean's Python layer: the same
    float32 sum, divided as np.mean divides (by an intp count, in float64, rounded to float32)."""
    return float(np.float32(np.add.reduce(a, axis=None) / np.intp(a.size)))


@functools.lru_cache(maxsize=8)
def _shift_rows(rows: int, margin: int) -> np.ndarray:
    """(2 margin + 1, rows - 2 margin): the rows of the old frame each whole shift from
    ``-margin`` to ``margin`` moves onto rows ``margin .. rows - margin - 1`` (read-only)."""
    shifts = np.arange(-margin, margin + 1)
    src = (margin - shifts)[:, None] + np.arange(rows - 2 * margin)[None, :]
    src.setflags(write=False)
    return src


def _best_whole_shift_residual(new: np.ndarray, old: np.ndarray, margin: int) -> float:
    """``min(_shifted_residual(new, old, k, margin) for k in -margin..margin)``, the same bits,
    in one pass: each shift's squares are summed in the same order (one reduction along a
    contiguous axis per shift), and the smallest sum divided as ``_mean32`` divides (rounding
    is monotonic: the smallest mean is the smallest sum's)."""
    rows = new.shape[0]
    src = _shift_rows(rows, margin)
    diff = new[None, margin : rows - margin] - old[src]
    np.multiply(diff, diff, out=diff)
    sums = np.add.reduce(diff.reshape(src.shape[0], -1), axis=1)
    return float(np.float32(sums.min() / np.intp(diff[0].size)))
