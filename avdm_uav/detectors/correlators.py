"""Peer motion detectors from the literature, on the same eye as the AVDM.

All three see the photoreceptor signal through a first-order temporal high-pass (the usual
front end of elementary motion detector models; it removes the mean so a large DC term
does not swamp the correlation), correlate row neighbours along the motion axis, and
average over the field and the model's window:

- ``hr``: Hassenstein-Reichardt 1956, fully opponent, first-order low-pass as the delay:
  ``R = <LP(S_y) S_{y+1} - S_y LP(S_{y+1})>``.
- ``hr-balanced``: Zanker et al. 1999, pure delay tau and partial opponency alpha:
  ``R = <S_y(t - tau) S_{y+1}(t) - alpha S_y(t) S_{y+1}(t - tau)>``.
- ``c-hr``: Cope et al. 2016, the ratio of two HR-balanced detectors with a short and a
  long delay (5 and 15 ms): ``r = R(tau_fast) / R(tau_slow)``.

None of them measures texture, so each turns its response into deg/s with a power law
``omega = a x^b`` fitted on gratings (``avdm-uav fit``); that is as far as these models go.
Their confidence (``certainty.peer_confidence``) compares the speeds of the top and bottom
halves of the rows through the same power law, and the speed a window earlier.
"""

from __future__ import annotations

import math

import numpy as np

from avdm_common.errors import ConfigError
from avdm_uav.detectors.base import PeerDetector, Window
from avdm_uav.detectors.config import CHRConfig, HRBalancedConfig, HRConfig, PowerLaw
from avdm_uav.model import certainty
from avdm_uav.model.config import AVDMConfig
from avdm_uav.model.estimate import Invalid


def _frames(seconds: float, eye: AVDMConfig, key: str) -> int:
    n = round(seconds * eye.frame_rate_hz)
    if n < 1:
        raise ConfigError(f"{key}: {seconds} s is shorter than one frame at {eye.frame_rate_hz} Hz")
    return n


class HighPass:
    """First-order temporal high-pass per pixel: y[n] = k (y[n-1] + x[n] - x[n-1])."""

    def __init__(self, shape: tuple[int, int], tau_s: float, dt_s: float) -> None:
        self.k = np.float32(tau_s / (tau_s + dt_s))
        self.x = np.zeros(shape, np.float32)
        self.y = np.zeros(shape, np.float32)

    def update(self, img: np.ndarray, first: bool) -> np.ndarray:
        if first:
            self.y.fill(0.0)
        else:
            self.y = self.k * (self.y + img - self.x)
        self.x = img
        return self.y


def _balanced_rows(old: np.ndarray, now: np.ndarray, alpha: float) -> np.ndarray:
    """S_y(t - tau) S_{y+1}(t) - alpha S_y(t) S_{y+1}(t - tau) per detector, (rows - 1, cols)."""
    return old[:-1] * now[1:] - alpha * (now[:-1] * old[1:])


def _split(d: np.ndarray) -> tuple[float, float, float, float]:
    """The mean of per-detector responses over the field, its top half, its bottom half, and
    the mean of their magnitudes (noise alone: a mean near 0 against a large magnitude)."""
    mid = d.shape[0] // 2
    top = float(np.mean(d[:mid])) if mid > 0 else math.nan
    return float(np.mean(d)), top, float(np.mean(d[mid:])), float(np.mean(np.abs(d)))


class _Halves:
    """Windowed responses of the top and bottom halves of the rows and the windowed mean
    magnitude of the detectors' responses (for the confidence)."""

    def __init__(self, n: int) -> None:
        self.top = Window(n)
        self.bottom = Window(n)
        self.magnitude = Window(n)
        self.last = (math.nan, math.nan)
        self.last_magnitude = math.nan

    def clear(self) -> None:
        self.top.clear()
        self.bottom.clear()
        self.magnitude.clear()
        self.last = (math.nan, math.nan)
        self.last_magnitude = math.nan

    def push(self, top: float, bottom: float, magnitude: float = math.nan) -> None:
        self.last = (self.top.push(top), self.bottom.push(bottom))
        self.last_magnitude = self.magnitude.push(magnitude)


class _PowerLawPeer(PeerDetector):
    decoder: PowerLaw
    _half: _Halves
    _win: Window

    @property
    def _floor(self) -> float:
        return certainty.evidence_floor(self.shape[0], self.shape[1], self._window)

    def _omega(self, response: float) -> tuple[float, Invalid | None]:
        if not response > 0.0 or not math.isfinite(response):
            return math.nan, Invalid.NON_POSITIVE_RESPONSE
        return self.decoder.a * response**self.decoder.b, None

    def _halves(self) -> tuple[float, float] | None:
        return self._half_omegas(*self._half.last)

    def _own_confidence(self, img: np.ndarray) -> float:
        """Evidence of motion: the windowed mean response against the detectors' mean
        magnitude, above its spread for noise alone (as the AVDM's, ``certainty.py``)."""
        return certainty.coherence_factor(self._coherence(), self._floor)

    def _coherence(self) -> float:
        return self._win.values[: min(self._win.count, self._win.values.size)].mean() / self._half.last_magnitude

    def _half_omegas(self, top: float, bottom: float) -> tuple[float, float] | None:
        """Each half's response through the same power law (NaN where it has none)."""
        if math.isnan(top):
            return None  # too few rows for two halves
        return (self._omega(top)[0] if top > 0.0 else math.nan, self._omega(bottom)[0] if bottom > 0.0 else math.nan)


class HR(_PowerLawPeer):
    name = "hr"

    def __init__(self, eye: AVDMConfig, config: HRConfig, shape: tuple[int, int] | None = None) -> None:
        super().__init__(eye, shape)
        self.decoder = config.decoder
        self._hp = HighPass(self.shape, config.highpass_s, self.dt_s)
        self._k_lp = np.float32(self.dt_s / (config.lowpass_s + self.dt_s))
        self._lp = np.zeros(self.shape, np.float32)
        self._win = Window(self._window)
        self._half = _Halves(self._window)
        self.warm_up_frames = _frames(config.highpass_s + config.lowpass_s, eye, "hr.highpass_s") + self._window

    def _restart(self) -> None:
        self._lp.fill(0.0)
        self._win.clear()
        self._half.clear()

    def _update(self, img: np.ndarray, first: bool) -> float:
        s = self._hp.update(img, first)
        self._lp += self._k_lp * (s - self._lp)
        lp = self._lp
        r, top, bottom, magnitude = _split(lp[:-1] * s[1:] - s[:-1] * lp[1:])
        self._half.push(top, bottom, magnitude)
        return self._win.push(r)


class _DelayLine:
    """The last ``n + 1`` high-passed frames."""

    def __init__(self, shape: tuple[int, int], n: int) -> None:
        self.buf = np.zeros((n + 1, *shape), np.float32)
        self.head = 0

    def clear(self) -> None:
        self.buf.fill(0.0)
        self.head = 0

    def push(self, s: np.ndarray) -> None:
        self.head = (self.head + 1) % self.buf.shape[0]
        self.buf[self.head] = s

    def ago(self, k: int) -> np.ndarray:
        return self.buf[(self.head - k) % self.buf.shape[0]]


class HRBalanced(_PowerLawPeer):
    name = "hr-balanced"

    def __init__(self, eye: AVDMConfig, config: HRBalancedConfig, shape: tuple[int, int] | None = None) -> None:
        super().__init__(eye, shape)
        self.decoder = config.decoder
        self.alpha = config.alpha
        self._d = _frames(config.tau_s, eye, "hr_balanced.tau_s")
        self._hp = HighPass(self.shape, config.highpass_s, self.dt_s)
        self._line = _DelayLine(self.shape, self._d)
        self._win = Window(self._window)
        self._half = _Halves(self._window)
        self.warm_up_frames = _frames(config.highpass_s, eye, "hr_balanced.highpass_s") + self._d + self._window

    def _restart(self) -> None:
        self._line.clear()
        self._win.clear()
        self._half.clear()

    def _update(self, img: np.ndarray, first: bool) -> float:
        self._line.push(self._hp.update(img, first))
        r, top, bottom, magnitude = _split(_balanced_rows(self._line.ago(self._d), self._line.ago(0), self.alpha))
        self._half.push(top, bottom, magnitude)
        return self._win.push(r)


class CHR(_PowerLawPeer):
    name = "c-hr"

    def __init__(self, eye: AVDMConfig, config: CHRConfig, shape: tuple[int, int] | None = None) -> None:
        super().__init__(eye, shape)
        self.decoder = config.decoder
        self.alpha = config.alpha
        self._fast = _frames(config.tau_fast_s, eye, "c_hr.tau_fast_s")
        self._slow = _frames(config.tau_slow_s, eye, "c_hr.tau_slow_s")
        if self._slow <= self._fast:
            raise ConfigError("c_hr.tau_slow_s: must be at least one frame longer than tau_fast_s")
        self._hp = HighPass(self.shape, config.highpass_s, self.dt_s)
        self._line = _DelayLine(self.shape, self._slow)
        self._win_fast = Window(self._window)
        self._win_slow = Window(self._window)
        self._half = _Halves(self._window)  # the ratio of each half
        self._half_fast = _Halves(self._window)
        self._half_slow = _Halves(self._window)
        self.warm_up_frames = _frames(config.highpass_s, eye, "c_hr.highpass_s") + self._slow + self._window

    def _restart(self) -> None:
        self._line.clear()
        self._win_fast.clear()
        self._win_slow.clear()
        self._half.clear()
        self._half_fast.clear()
        self._half_slow.clear()

    def _update(self, img: np.ndarray, first: bool) -> float:
        self._line.push(self._hp.update(img, first))
        now = self._line.ago(0)
        f, f_top, f_bottom, f_magnitude = _split(_balanced_rows(self._line.ago(self._fast), now, self.alpha))
        s, s_top, s_bottom, _ = _split(_balanced_rows(self._line.ago(self._slow), now, self.alpha))
        fast = self._win_fast.push(f)
        slow = self._win_slow.push(s)
        self._half_fast.push(f_top, f_bottom, f_magnitude)
        self._half_slow.push(s_top, s_bottom)
        (ft, fb), (st, sb) = self._half_fast.last, self._half_slow.last
        self._half.last = (ft / st if st > 0.0 else -1.0, fb / sb if sb > 0.0 else -1.0)
        return fast / slow if slow > 0.0 else math.nan

    def _coherence(self) -> float:
        w = self._win_fast
        return w.values[: min(w.count, w.values.size)].mean() / self._half_fast.last_magnitude
