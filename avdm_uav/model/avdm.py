"""The Angular Velocity Decoding Model as one object with one verb: ``step``."""

from __future__ import annotations

import math

import numpy as np

from avdm_common.errors import ConfigError
from avdm_uav.model import certainty
from avdm_uav.model import kernels as K
from avdm_uav.model.config import AVDMConfig
from avdm_uav.model.decoder import Decoded, make_decoder
from avdm_uav.model.estimate import Estimate, Invalid, quick_estimate
from avdm_uav.model.frames import FrameClock, Timing, check_frame

# Frame gaps of up to ``config.gap_fill_max_frames`` missed frames are bridged: the missed
# frames are synthesised as the blend of the frames either side and run through the lamina
# (no estimate for them), so the stream goes on; the next ``config.gap_taint_frames`` frames are
# left out of the window; longer gaps restart the delay lines and the warm-up. Limit: see
# docs/MODEL.md, "Frame gaps".


class AVDM:
    """Texture, motion and decoding layers over a stream of frames.

    ``AVDM(config, shape=(rows, cols))``; ``step(frame, t_s=None) -> Estimate``;
    ``reset()``. Frames are 2-D, uint8 (or uint16) or float in [0, 1]. Without timestamps
    frames are taken as consecutive at ``config.frame_rate_hz``; with them, a frame that
    goes backwards is ignored, a gap of up to ``config.gap_fill_max_frames`` missed frames is
    bridged (the stream goes on) and a longer one refills the delay lines. Every valid
    estimate carries a confidence (``certainty.assess``); a window whose correlators show
    nothing above the spread of noise alone is invalid (``no-motion-above-noise``).
    """

    name = "avdm"

    def __init__(self, config: AVDMConfig | None = None, shape: tuple[int, int] | None = None, noise_kappa: float = 0.0) -> None:
        self.config = config = config if config is not None else AVDMConfig()
        rows, cols = shape if shape is not None else (config.rows, config.cols)
        if not (isinstance(rows, (int, np.integer)) and isinstance(cols, (int, np.integer))):
            raise ConfigError(f"shape: must be two whole numbers (rows, cols), got {shape!r}")
        if rows < K.MIN_ROWS or cols < 1:
            raise ConfigError(f"shape: need at least {K.MIN_ROWS} rows x 1 column, got {rows} x {cols}")
        self.shape = (int(rows), int(cols))
        self.decoder = make_decoder(config, self.shape[0])
        self._delay = config.delay_frames
        self._window = config.window_frames
        self._warm_up = config.warm_up_frames
        self._gap_fill_max = config.gap_fill_max_frames
        self._gap_taint = config.gap_taint_frames
        lags = max(config.persistence_steps, self._delay) + 1
        n = self.shape[0] * self.shape[1]
        self._coef = np.zeros(config.persistence_steps + 1, np.float32)
        self._coef[1:] = config.persistence_coefficients
        self._images = np.zeros((2, *self.shape), np.float32)
        self._scratch = np.zeros(n, np.float32)
        self._binary = np.zeros(n, np.uint8)
        self._hist = np.zeros((lags, n), np.float32)
        self._lags = lags
        self._ring = np.zeros((self._window + 1, K.N_STATS), np.float64)  # the last row: scratch, never averaged
        self._out = np.zeros(K.N_STATS, np.float64)
        self._clock = FrameClock(config.frame_interval_s, config.timestamp_tolerance)
        self._floor = certainty.evidence_floor(self.shape[0], self.shape[1], self._window)
        # the coherence of noise alone in this model's input (certainty.relative_coherence): 0 for
        # a camera's own pixels; the multiscale decoder passes its blurred scales' (multiscale.noise_coherence)
        self.noise_kappa = float(noise_kappa)
        self._deadband = config.decoder.direction_deadband
        self._alpha = config.alpha
        self._omegas = [math.nan] * self._window  # the last window's estimates (NaN: invalid), for f_time
        self._frame_index = -1
        self.reset()

    @property
    def memory_bytes(self) -> int:
        """Bytes of per-instance state arrays."""
        return sum(a.nbytes for a in (self._images, self._scratch, self._binary, self._hist, self._ring, self._out, self._coef))

    def reset(self) -> None:
        """Forget all motion history (the next frame starts a new stream)."""
        self._clock.reset()
        self._restart()

    def _restart(self) -> None:
        self._hist.fill(0.0)
        self._ring.fill(0.0)
        self._slot = 0
        self._head = 0
        self._since = 0  # frames processed since the delay lines were last emptied
        self._rows = 0  # rows written into the window's ring since then
        self._tainted = 0  # frames still to leave out of the window after a bridged gap
        self._omegas[:] = [math.nan] * self._window

    def step(self, frame: np.ndarray, t_s: float | None = None) -> Estimate:
        """Process one frame and return the estimate for it."""
        frame, scale, check_range = check_frame(frame, self.shape)
        self._frame_index += 1
        timing, reason, missed = self._clock.classify(t_s)
        why, omega, decoded, conf = self.advance(frame, scale, check_range, frame.dtype == np.uint8, timing, reason, missed)
        return as_estimate(why, omega, decoded, conf, t_s, self._frame_index)

    def advance(
        self,
        frame: np.ndarray,
        scale: float,
        check_range: bool,
        integer_texture: bool,
        timing: Timing,
        reason: Invalid | None,
        missed: int,
    ) -> tuple[Invalid | None, float, Decoded | None, float]:
        """One checked frame, already classified by a clock (``step`` without the checks and
        without the Estimate): ``(reason, omega_deg_s, decoded, confidence)``, reason None
        when valid, decoded None when the frame was not processed. For ``step`` and for
        composites that run several instances on one stream (``MultiscaleAVDM``, which holds
        the clock); ``as_estimate`` turns the result into the Estimate ``step`` returns."""
        if timing is Timing.IGNORE:
            return reason or Invalid.TIMESTAMP_BACKWARDS, math.nan, None, 0.0
        fill = 0
        if timing is Timing.GAP:
            if self._since > 0 and missed <= self._gap_fill_max:
                fill = missed  # bridged: the stream goes on (see kernels.avdm_frame)
                timing, reason = Timing.NEXT, None
            else:
                self._restart()
        if fill:
            self._tainted = self._gap_taint
        # A frame whose motion layer still holds the synthetic frames writes the scratch row.
        window = self._window
        rows = self._rows
        ring_pos = window if self._tainted > 0 else rows % window
        status = K.avdm_frame(
            frame, scale, check_range, integer_texture, self._images, self._slot, self._hist, self._head,
            self._coef, self._delay, self._since > 0, self._scratch, self._binary, self._ring, ring_pos,
            max(1, min(rows + (ring_pos < window), window)), self._out, fill,
        )  # fmt: skip
        if status != K.STATUS_OK:
            if status == K.STATUS_NONFINITE:
                self._restart()  # the stream is broken here: refill the delay lines after it
                return Invalid.NON_FINITE, math.nan, None, 0.0
            lo, hi = self._out[K.S_IMIN], self._out[K.S_IMAX]
            raise ValueError(
                f"float frames must hold intensities in [0, 1]; this one spans [{lo:.4g}, {hi:.4g}] "
                "(pass uint8, or scale the frame)"
            )
        self._slot ^= 1
        self._head = (self._head + 1 + fill) % self._lags
        self._since = since = self._since + 1
        if ring_pos < window:
            self._rows = rows + 1
        else:
            self._tainted -= 1
        decoded: Decoded = self.decoder.decode(self._out)
        slot = since % window  # the estimate one window ago is in this slot
        omegas = self._omegas
        before = omegas[slot]
        omegas[slot] = math.nan
        why = decoded.reason
        if since <= self._warm_up:
            why = reason if timing is Timing.GAP else Invalid.WARMING_UP
        elif timing is Timing.FAST:
            why = Invalid.RATE_MISMATCH
        elif why is None:
            omega = decoded.omega_deg_s
            conf = certainty.assess(self._out, self._alpha, self._deadband, self._floor, self.noise_kappa, omega, before)
            if conf == certainty.NOISE_ONLY:
                why = Invalid.NO_MOTION  # nothing above the spread of noise alone: see certainty.py
            else:
                omegas[slot] = omega
                return None, omega, decoded, conf
        return why, math.nan, decoded, 0.0

    def window_aggregate(self) -> np.ndarray:
        """A copy of the last window means (see ``kernels.S_*``); for fitting and tests."""
        return self._out.copy()


def as_estimate(
    why: Invalid | None, omega_deg_s: float, decoded: Decoded | None, confidence: float, t_s: float | None, index: int
) -> Estimate:
    """The Estimate of ``AVDM.advance``'s result for frame ``index`` at ``t_s``."""
    if decoded is None:
        return Estimate.invalid(why or Invalid.NON_FINITE, index, t_s)
    d = decoded
    if why is None:
        return quick_estimate(omega_deg_s, True, None, d.contrast, d.period_deg, d.response, t_s, index, confidence)
    return quick_estimate(math.nan, False, why, d.contrast, d.period_deg, d.response, t_s, index, 0.0)
