"""The multiscale decoder: the AVDM at several pitches, blended per frame by image speed.

A neighbour correlator with a one-frame delay measures motion well only while the image
moves a fraction of a pixel per frame: beyond about half a pixel the delayed signal samples
the texture's autocorrelation far from its peak, the persistence filter rolls the temporal
frequency off, and beyond a pixel it aliases. The remedy is the correlator at a larger
separation: the frame box-pooled ``k x k`` (:mod:`avdm_uav.model.pooling`) is what an eye
of pitch ``k phi`` with square pixels sees, and the model runs on it unchanged
(``AVDMConfig.with_camera``), with the calibrated decoder and a table fitted for that scale
on pooled frames (``avdm-uav fit``; without a fit, each scale is decoded by q alone). Each scale's normalised response ``q = s sqrt(R / G)``
tends to omega for any texture when the displacement per frame at that scale is small; the
table only corrects what remains.

Per frame, from the scales' estimates (finest first):

1. a reference speed ``w`` from the allowed scales (step 2), coarse to fine: the coarsest
   (the one least likely to be saturated) as far as its confidence goes, the finer ones for
   the rest (:func:`_reference`; a scale at confidence 0 adds nothing), refined once from the
   blend below;
2. the ideal scale level ``L = log2(w dt / (phi max_shift_px))``, the level (``log2 k``) at
   which the image moves ``max_shift_px`` of that scale's pixels per frame; clamped to the
   finest scale below and, above, to the coarsest scale with at least ``min_period_px`` of its
   pixels per texture period (the period from the finest valid scale: a texture finer than
   that aliases in the coarse scale's pooled pixels);
3. omega blended linearly between the two scales bracketing ``L`` (only valid ones).

Each scale decodes its window statistics less what the camera's noise puts in them
(:class:`_ScaleDecoder`): rectified products of independent noise are positive, so noise adds
to both correlator arms and to the texture's gradient energy, which at slow speed over faint
ground read fast (1/f ground, 1 % noise, 50 deg/s: +29 to +40 %). What white noise gives a scale
per unit variance is measured once (:func:`noise_alone`), the camera's noise variance from the
frames (:class:`NoiseMeter`).

The estimate is invalid when no scale is valid (with the finest scale's reason). Its
``contrast``, ``period_deg`` and ``response`` are the finest scale's; its confidence is the
blend's (where the scales give one).

Limits (see docs/MODEL.md): the coarsest scale must keep ``min_rows`` rows, so the speed at
which the coarsest scale still moves less than a pixel per frame is
``k_max phi rate``; beyond that, and for gratings whose temporal frequency exceeds half the
frame rate (any detector: temporal aliasing), the estimate saturates.
"""

from __future__ import annotations

import bisect
import dataclasses
import functools
import math

import numpy as np

from avdm_uav.model import certainty
from avdm_uav.model import kernels as K
from avdm_uav.model.avdm import AVDM, as_estimate
from avdm_uav.model.config import AVDMConfig, DecoderConfig, DecoderKind, MultiscaleConfig
from avdm_uav.model.decoder import CalibratedDecoder, Decoded, normalised_response_scale
from avdm_uav.model.estimate import Estimate, Invalid, quick_estimate
from avdm_uav.model.frames import IGNORE, NEXT, FrameClock, Timing, check_frame
from avdm_uav.model.pooling import Pyramids, pooled_shape
from avdm_uav.model.steady import (
    C_HAVE,
    C_SINCE,
    C_SLOT,
    CODE_NONFINITE,
    CODE_REASONS,
    METER_FAST,
    METER_SLOW,
    METER_TAKEN,
    N_COUNTERS,
    N_SUMMARY,
    U_CODE,
    U_CONFIDENCE,
    U_CONTRAST,
    U_NOISE,
    U_OMEGA,
    U_PERIOD,
    U_RESPONSE,
    U_VALID_SCALES,
    SteadyScales,
    noise_free_response,
    temporal_noise,
)


def scale_config(config: AVDMConfig, factor: int, shape: tuple[int, int], table_index: int) -> AVDMConfig:
    """The model config of one scale: the eye at ``factor`` times the pitch, the calibrated
    decoder with that scale's table (or, unfitted, the paper decoder for its layers only)."""
    ms = config.decoder.multiscale
    rows, cols = pooled_shape(shape, factor)
    eye = config.with_camera(config.pixel_pitch_deg * factor, config.frame_rate_hz, rows, cols)
    if ms is None or not ms.tables:
        return dataclasses.replace(eye, decoder=DecoderConfig())
    d = config.decoder
    decoder = DecoderConfig(
        kind=DecoderKind.CALIBRATED,
        table=ms.tables[table_index],
        saturation=ms.saturation[table_index] if ms.saturation else None,
        direction_deadband=d.direction_deadband,
        fitted_pixel_pitch_deg=None if d.fitted_pixel_pitch_deg is None else d.fitted_pixel_pitch_deg * factor,
        fitted_frame_rate_hz=d.fitted_frame_rate_hz,
        fitted_tau_s=d.fitted_tau_s,
        fitted_by=d.fitted_by,
    )
    return dataclasses.replace(eye, decoder=decoder)


def usable_factors(ms: MultiscaleConfig, shape: tuple[int, int]) -> tuple[int, ...]:
    """The pooling factors a frame of ``shape`` allows (at least ``min_rows`` pooled rows; the
    finest scale always)."""
    return tuple(k for i, k in enumerate(ms.factors) if i == 0 or (shape[0] // k >= ms.min_rows and shape[1] // k >= 1))


NOISE_COHERENCE_SHAPE = (34, 64)  # the eye noise_coherence measures on (pooled to 32 x 64)
NOISE_COHERENCE_WINDOWS = 16  # independent windows averaged


NOISE_STD = 0.05  # the white noise noise_alone measures with (kappa and the arms per variance do not depend on it)


@functools.lru_cache(maxsize=8)
def noise_alone(config: AVDMConfig) -> tuple[float, tuple[float, float, float]]:
    """What the model at one of this decoder's scales measures when its input is white noise
    alone: ``(kappa, per_variance)``, the coherence (see ``noise_coherence``) and, per unit
    variance of the input's noise, the mean response of a correlator arm and the texture
    layer's ``S_GRAD`` and ``S_GRAD_SQ`` (see ``_ScaleDecoder``).
    Measured, not fitted: the model advanced over seeded white noise through the same pooling
    (temporally independent, as sensor noise is), the means over ``NOISE_COHERENCE_WINDOWS``
    independent windows. At factor 1; box pooling by ``k`` leaves the noise white with
    ``1 / k^2`` of its variance."""
    eye = scale_config(config, 1, NOISE_COHERENCE_SHAPE, 0)
    shape = pooled_shape(NOISE_COHERENCE_SHAPE, 1)
    model = AVDM(eye, shape)  # noise_kappa 0: what is measured here is the raw coherence
    pyramid = Pyramids(NOISE_COHERENCE_SHAPE, (1,))
    rng = np.random.default_rng(20261216)
    window = eye.window_frames
    start = eye.warm_up_frames + window
    kappas = []
    stats = []
    for n in range(start + NOISE_COHERENCE_WINDOWS * window):
        frame = (0.5 + NOISE_STD * rng.standard_normal(NOISE_COHERENCE_SHAPE)).astype(np.float32)
        (level,) = pyramid.pool(frame, 1.0)
        model.advance(level, 1.0, True, False, Timing.NEXT, None, 0)
        if n >= start and (n - start) % window == window - 1:
            o = model.window_aggregate()
            kappas.append(certainty.coherence(o))
            stats.append((0.5 * (o[K.S_CORR_PREF] + o[K.S_CORR_NULL]), o[K.S_GRAD], o[K.S_GRAD_SQ]))
    arm, grad, grad_sq = (float(v) / NOISE_STD**2 for v in np.mean(stats, axis=0))
    return float(np.mean(kappas)), (arm, grad, grad_sq)


def noise_coherence(config: AVDMConfig) -> float:
    """The coherence ``kappa`` of the model at one of this decoder's scales when its input is
    noise alone (see ``certainty.relative_coherence``): the scales' pixels are blurred
    [1, 2, 1] along the motion axis, so neighbours share their noise and a static scene's
    noise reads about -0.43 instead of 0, which cleared the noise gate (a static scene with
    1 % noise read up to 49 deg/s, valid). Measured by :func:`noise_alone` (of any noise
    level: kappa is a ratio, and a static texture adds nothing the lamina passes). The same
    at every scale (pooled noise is white again), so measured once per config."""
    return noise_alone(config)[0]


MEDIAN_ABS_NORMAL = 0.6744897501960817  # the median of |x| for a standard normal x


class NoiseMeter:
    """The sensor noise's variance, measured from the frames themselves: the temporal second
    difference ``d = I(t) - 2 I(t-1) + I(t-2)`` of each pixel holds ``6 sigma^2`` of
    temporally independent noise, and of a smoothly moving texture only its change of slope
    over two frames (``(v dt)^2 I''``: a hundredth of a pixel's worth of texture at an eighth of
    a pixel per frame, where the noise matters). Sharp edges (square waves, point-sampled
    pixels) change ``d`` a lot, but only at the few pixels an edge crosses, so the estimate is
    the median: ``sigma^2 = (median |d| / 0.674)^2 / 6`` for Gaussian noise (a mean of
    ``|d|`` read noise-free point-sampled gratings as noisy), the mean of the last ``window``
    frames' values (the correlators' window). Only frames that follow their predecessor
    (``Timing.NEXT``) and on which the caller's ``slow`` holds count; anything else starts the
    differences again, and so does a frame with non-finite pixels. 0 until a value exists."""

    SAMPLES = 600  # pixels measured (every row, columns spread over the frame)
    EVERY = 5  # frames: one measurement in this many that qualify (a median costs a few microseconds)

    def __init__(self, shape: tuple[int, int], window: int) -> None:
        rows, cols = shape
        self.col_step = max(1, cols // max(1, -(-self.SAMPLES // rows)))  # a 30 x 60 frame: every third column
        self._prev = np.zeros((2, *shape), np.float32)
        self._scratch = np.zeros(rows * -(-cols // self.col_step), np.float32)
        self._values = [0.0] * window
        # the counters (C_*), in an array: the multiscale decoder's steady call keeps them itself
        # (steady.meter_step) on the frames it does not measure
        self.counters = np.zeros(N_COUNTERS, np.int64)
        self.reset()

    def reset(self) -> None:
        c = self.counters
        c[C_HAVE] = 0  # frames in _prev of the current run of consecutive frames
        c[C_SINCE] = 0  # frames that qualified (one in EVERY is measured, the first at once)
        self._count = 0  # values measured (the mean is over min(count, window) of them)
        self._values[:] = [0.0] * len(self._values)
        self.variance = 0.0

    def update(self, frame: np.ndarray, scale: float, timing: Timing, slow: bool = True) -> float:
        """Take one frame (checked, as the model takes it) and return the variance estimate;
        its value counts only if ``slow`` (the image known to move slowly enough that the
        texture's second difference is small beside the noise's)."""
        slot, have, measure = self.begin(timing, slow)
        m = temporal_noise(frame, scale, self._prev, slot, self.col_step, self._scratch, measure)
        return self.end(m, have, slow, measure)

    def begin(self, timing: Timing, slow: bool) -> tuple[int, int, bool]:
        """``update`` before its compiled call: ``(slot, have, measure)``, the slot of
        ``_prev`` the frame goes into and whether its pixels are measured; ``end`` takes the
        compiled call's value (``steady.meter_step`` is the same two steps for a frame not measured)."""
        c = self.counters
        if timing is not NEXT:
            c[C_HAVE] = 0
        have = int(c[C_HAVE]) + 1 if c[C_HAVE] < 3 else 3  # min(have + 1, 3)
        return int(c[C_SLOT]), have, have >= 3 and slow and bool(c[C_SINCE] % self.EVERY == 0)

    def end(self, m: float, have: int, slow: bool, measure: bool) -> float:
        """``update`` after its compiled call (``m``: what ``temporal_noise`` returned): the variance."""
        c = self.counters
        c[C_SLOT] = 1 - c[C_SLOT]
        if not math.isfinite(m):
            c[C_HAVE] = 0
            return self.variance
        c[C_HAVE] = have
        if have >= 3 and slow:
            c[C_SINCE] += 1
        if measure:
            n = len(self._values)
            self._values[self._count % n] = (m / MEDIAN_ABS_NORMAL) ** 2 / 6.0
            self._count += 1
            self.variance = math.fsum(self._values) / min(self._count, n)
        return self.variance


class MultiscaleAVDM:
    """``step(frame, t_s) -> Estimate`` over AVDM instances at several pitches.

    The frame is checked and its timestamp classified once (one clock for every scale: they
    see the same stream), every scale is pooled in one compiled call
    (:class:`~avdm_uav.model.pooling.Pyramids`) and advanced with ``AVDM.advance``, and only
    the blended estimate is built: the same estimates as stepping each scale's ``AVDM.step``
    on its pooled frame, without their per-call checks."""

    name = "avdm-ms"

    def __init__(self, config: AVDMConfig, shape: tuple[int, int] | None = None) -> None:
        ms = config.decoder.multiscale
        if ms is None:  # unfitted: the default scales, each decoded by q alone
            ms = MultiscaleConfig()
            config = dataclasses.replace(config, decoder=dataclasses.replace(config.decoder, multiscale=ms))
        self.fitted = bool(ms.tables)
        self.config = config
        self.settings = ms
        self.shape = shape if shape is not None else (config.rows, config.cols)
        self.factors = usable_factors(ms, self.shape)
        kappa0, per_variance = noise_alone(config)  # their inputs are blurred: see noise_coherence
        self.models = [
            AVDM(scale_config(config, k, self.shape, i), pooled_shape(self.shape, k), noise_kappa=kappa0)
            for i, k in enumerate(self.factors)
        ]
        for m in self.models:
            if isinstance(m.decoder, CalibratedDecoder):
                m.decoder = _ScaleDecoder(m.config, m.shape[0])
        # the noise's response (per arm, S_GRAD, S_GRAD_SQ) at each scale per unit variance of the camera's noise
        arm, grad, grad_sq = per_variance
        self._per_variance = [(arm / (k * k), grad / (k * k), grad_sq / (k * k)) for k in self.factors]
        self._noise = NoiseMeter(self.shape, config.window_frames)
        self._pyramids = Pyramids(self.shape, self.factors)
        self._levels = np.log2(np.asarray(self.factors, np.float64))
        self._level_list = self._levels.tolist()
        self._shift_unit = config.frame_interval_s / (config.pixel_pitch_deg * ms.max_shift_px)
        phi = config.pixel_pitch_deg * ms.min_period_px
        self._min_period_deg = [phi * k for k in self.factors]  # the coarse scales' period limits
        self._clock = FrameClock(config.frame_interval_s, config.timestamp_tolerance)
        self._frame_index = -1
        self._last_omega = math.nan  # the last estimate (NaN: invalid), for the noise meter
        self._q = [_QDecoder(m) for m in self.models]
        self._steady = SteadyScales(
            self.models, self.factors, not self.fitted, self._levels, self._min_period_deg, self._shift_unit,
            self._noise._prev, self._noise.col_step, self._noise.counters, NoiseMeter.EVERY,
        )  # fmt: skip
        self._noise._prev = self._steady.noise_prev  # the same values, in the steady call's buffer
        self._noise.counters = self._steady.noise_counters  # ... and the counters
        self._steady.set_noise(self._per_variance)
        self._steady_variance = 0.0  # the variance the steady call's parameters hold

    def reset(self) -> None:
        self._clock.reset()
        self._noise.reset()
        self._last_omega = math.nan
        self._steady.release()
        for m in self.models:
            m.reset()

    @property
    def memory_bytes(self) -> int:
        """Bytes of state arrays: the steady call's buffers (which hold the scales' own arrays
        and the noise meter's last frames), the pyramid of the other frames, the meter's scratch."""
        return self._steady.nbytes + self._pyramids.nbytes + self._noise._scratch.nbytes

    def step(self, frame: np.ndarray, t_s: float | None = None) -> Estimate:
        """Process one frame at every scale and return the blended estimate."""
        checked, scale, check_range = check_frame(frame, self.shape)
        if check_range and checked.size and np.isfinite(checked).all() and not (checked.min() >= 0.0 and checked.max() <= 1.0):
            lo, hi = float(checked.min()), float(checked.max())
            raise ValueError(f"float frames must hold intensities in [0, 1]; this one spans [{lo:.4g}, {hi:.4g}]")
        self._frame_index += 1
        index = self._frame_index
        timing, reason, missed = self._clock.classify(t_s)
        if timing is IGNORE:  # every scale ignores it, state untouched
            return Estimate.invalid(reason or Invalid.TIMESTAMP_BACKWARDS, index, t_s)
        # the noise is measured while the last estimate says the finest scale moves at most max_shift_px a frame
        slow = abs(self._last_omega) * self._shift_unit <= 1.0  # False for NaN (no estimate)
        noise = self._noise
        steady = self._steady
        if (timing is NEXT and steady.active) or steady.ready(timing):  # the common frame: every scale in one compiled call ...
            variance = noise.variance
            if variance != self._steady_variance:  # _set_noise(variance, True)
                self._set_noise(variance, True)
            meter = METER_SLOW if slow else METER_FAST
            summary = steady.run(checked, scale, meter, not check_range)  # the meter's steps too (steady.meter_step) ...
            if summary is None:  # ... unless it measures this frame (one in NoiseMeter.EVERY): its own call first
                slot, have, _ = noise.begin(timing, slow)
                m = temporal_noise(checked, scale, noise._prev, slot, noise.col_step, noise._scratch, True)
                self._set_noise(noise.end(m, have, slow, True), True)
                summary = steady.run(checked, scale, METER_TAKEN, not check_range)
                assert summary is not None  # METER_TAKEN always advances the scales
            n_valid, omega, conf, code, contrast, period, response, _ = summary  # in the order of steady.U_*
            if n_valid:  # _blend from the summary: the same Estimate
                est = quick_estimate(omega, True, None, contrast, period, response, t_s, index, conf)
            else:
                est = self._no_valid_scale(code, contrast, period, response, t_s, index)
            self._last_omega = omega if n_valid else math.nan
            return est
        else:
            self._set_noise(noise.update(checked, scale, timing, slow), False)
            pooled = self._pyramids.pool(checked, scale)
            results = [
                model.advance(level, 1.0, True, False, timing, reason, missed)
                for model, level in zip(self.models, pooled, strict=True)
            ]
            if not self.fitted:
                results = [q.by_q(r) for q, r in zip(self._q, results, strict=True)]
            est = self._blend(results, t_s, index)
        self._last_omega = est.omega_deg_s if est.valid else math.nan
        return est

    def _set_noise(self, variance: float, steady: bool) -> None:
        """Each scale's noise response for this frame (``_ScaleDecoder.noise``): in the steady
        call's parameters, or in the Python decoders' (``steady`` False)."""
        if steady:
            if variance != self._steady_variance:
                self._steady.set_noise_variance(variance)
                self._steady_variance = variance
            return
        for m, q, (a, g, g2) in zip(self.models, self._q, self._per_variance, strict=True):
            n = (a * variance, g * variance, g2 * variance)
            if isinstance(m.decoder, _ScaleDecoder):
                m.decoder.noise = n
            q.noise = n

    def blend(self, estimates: list[Estimate]) -> Estimate:
        """The per-frame choice of scales (see the module docstring), from each scale's Estimate."""
        first = estimates[0]
        valid = [i for i, e in enumerate(estimates) if e.valid]
        if not valid:
            return first
        omega, confidence = self._choose(
            [e.omega_deg_s for e in estimates], [e.period_deg for e in estimates], [e.confidence for e in estimates], valid
        )
        return Estimate(
            omega, True, None, first.contrast, first.period_deg, first.response, first.t_s, first.frame_index,
            confidence=confidence,
        )  # fmt: skip

    def _blend(self, results: list[Result], t_s: float | None, index: int) -> Estimate:
        """``blend`` over ``AVDM.advance`` results: only the blended Estimate is built."""
        valid = [i for i, r in enumerate(results) if r[0] is None]
        first = results[0]
        if not valid:
            return as_estimate(*first, t_s, index)
        nan = math.nan
        periods = [nan if r[2] is None else r[2].period_deg for r in results]
        omega, confidence = self._choose([r[1] for r in results], periods, [r[3] for r in results], valid)
        d = first[2]
        if d is None:  # the finest scale saw non-finite pixels outside the coarser scales' blocks
            return quick_estimate(omega, True, None, nan, nan, nan, t_s, index, confidence)
        return quick_estimate(omega, True, None, d.contrast, d.period_deg, d.response, t_s, index, confidence)

    @staticmethod
    def _no_valid_scale(
        code: float, contrast: float, period_deg: float, response: float, t_s: float | None, index: int
    ) -> Estimate:
        """``_blend``'s Estimate of a steady frame on which no scale is valid, from the finest
        scale's code and fields (``SteadyScales.run``'s summary)."""
        if code == CODE_NONFINITE:
            return Estimate.invalid(Invalid.NON_FINITE, index, t_s)
        return quick_estimate(math.nan, False, CODE_REASONS[int(code)], contrast, period_deg, response, t_s, index, 0.0)

    def _choose(self, omegas: list[float], periods: list[float], confs: list[float], valid: list[int]) -> tuple[float, float]:
        """(omega, confidence) of the blend from the scales' omegas, periods and confidences."""
        allowed = self._allowed(periods, valid)
        omega = _reference(omegas, confs, allowed)
        for _ in range(2):
            level = math.log2(max(abs(omega) * self._shift_unit, 1e-12))
            omega, weights = self._interpolate(omegas, allowed, level)
        conf = [confs[i] for i, _ in weights]
        confidence = (
            sum(w * c for (_, w), c in zip(weights, conf, strict=True)) if all(math.isfinite(c) for c in conf) else math.nan
        )
        return omega, confidence

    def _allowed(self, periods: list[float], valid: list[int]) -> list[int]:
        """The valid scales whose pixels are fine enough for the texture: the finest valid
        scale always; a coarser one if its own period estimate spans ``min_period_px`` of its
        pixels and every finer valid scale's does too (a texture that aliases at one scale
        aliases at every coarser one, where its boundary count can look coarse again)."""
        out = valid[:1]
        for i in valid[1:]:
            period = periods[i]
            if not (math.isfinite(period) and period >= self._min_period_deg[i]):
                break
            out.append(i)
        return out

    def _interpolate(self, omegas: list[float], allowed: list[int], level: float) -> tuple[float, list[tuple[int, float]]]:
        levels = [self._level_list[i] for i in allowed]
        if level <= levels[0]:
            return omegas[allowed[0]], [(allowed[0], 1.0)]
        if level >= levels[-1]:
            return omegas[allowed[-1]], [(allowed[-1], 1.0)]
        j = bisect.bisect_right(levels, level) - 1
        lo, hi = allowed[j], allowed[j + 1]
        t = (level - levels[j]) / (levels[j + 1] - levels[j])
        omega = (1.0 - t) * omegas[lo] + t * omegas[hi]
        return omega, [(lo, 1.0 - t), (hi, t)]


Result = tuple[Invalid | None, float, Decoded | None, float]  # AVDM.advance's

# MultiscaleAVDM.step unpacks the steady call's summary in this order
if tuple(range(N_SUMMARY)) != (U_VALID_SCALES, U_OMEGA, U_CONFIDENCE, U_CODE, U_CONTRAST, U_PERIOD, U_RESPONSE, U_NOISE):
    raise RuntimeError("steady.U_* changed: update MultiscaleAVDM.step's unpacking of the summary")


def _reference(omegas: list[float], confs: list[float], allowed: list[int]) -> float:
    """The blend's reference speed: the allowed scales' omegas from the finest to the
    coarsest, each coarser one taken in proportion to its confidence, ``w = c omega + (1 - c)
    w_finer``. A coarser scale is the one least likely to be saturated, so its speed
    prevails as far as it is sure; its confidence is about the share of its response that
    is motion rather than noise (``certainty``), and a confidence of 0 (no motion above the
    noise, or its halves, pathways or last window contradicting it) is no measurement: such a
    scale adds nothing and the finer scales' speed stands. A confidence that is not a number
    counts as 1 (the coarser scale's speed, as when confidences did not exist)."""
    w = omegas[allowed[0]]
    for i in allowed[1:]:
        c = confs[i]
        if not c <= 1.0:  # NaN too
            c = 1.0
        elif not c >= 0.0:
            c = 0.0
        w = c * omegas[i] + (1.0 - c) * w
    return w


class _QDecoder:
    """Without fitted tables a scale's omega is its normalised response q (which tends to
    omega while the image moves a small part of a pixel per frame), signed by the
    direction index as the calibrated decoder does."""

    def __init__(self, model: AVDM) -> None:
        self.model = model
        self.config = model.config
        self.deadband = model.config.decoder.direction_deadband
        self.q_scale = normalised_response_scale(model.config)
        self.noise = (0.0, 0.0, 0.0)  # see _ScaleDecoder

    def by_q(self, result: Result) -> Result:
        why, _, decoded, conf = result
        if why is not None or decoded is None:
            return result
        out = self.model._out  # the window aggregate, read in place
        pref, null = float(out[K.S_CORR_PREF]), float(out[K.S_CORR_NULL])
        arm, noise_grad, noise_grad_sq = self.noise
        r = noise_free_response(pref, null, self.config.alpha, arm)
        grad = float(out[K.S_GRAD]) - noise_grad
        ok = r > 0.0 and grad > 0.0 and float(out[K.S_GRAD_SQ]) - noise_grad_sq > 0.0
        q = self.q_scale * math.sqrt(r / grad) if ok else math.nan
        if not math.isfinite(q):
            d = decoded
            return Invalid.NON_POSITIVE_RESPONSE, math.nan, Decoded(math.nan, None, d.contrast, d.period_deg, math.nan), 0.0
        sign = -1.0 if (pref - null) / (pref + null) < -self.deadband else 1.0
        return None, sign * q, decoded, conf


class _ScaleDecoder(CalibratedDecoder):
    """The calibrated decoder of one scale, on the window's statistics less what the camera's
    noise alone puts in them: ``noise`` = (per correlator arm, in ``S_GRAD``, in ``S_GRAD_SQ``),
    set every frame by the multiscale decoder from the measured noise (``NoiseMeter``) and
    what white noise gives the scale (``noise_alone``). Rectified products of independent
    noise are positive, so noise adds to each arm and to the texture's gradient energy; at
    slow speed the arms' share is larger than the texture's response (1 % noise made 1/f
    ground read +29 to +40 % at 50 deg/s). The direction index, the gate and the confidence
    still read the statistics as they are. With ``noise`` 0 it is ``CalibratedDecoder``."""

    noise = (0.0, 0.0, 0.0)

    def _response(self, pref: float, null: float) -> float:
        return float(noise_free_response(pref, null, self.alpha, self.noise[0]))

    def _gradients(self, o: list[float]) -> tuple[float, float]:
        return o[K.S_GRAD] - self.noise[1], o[K.S_GRAD_SQ] - self.noise[2]
