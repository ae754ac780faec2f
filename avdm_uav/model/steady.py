"""The multiscale decoder's steady frame in one compiled call (``MultiscaleAVDM.step``'s fast path).

A frame that follows its predecessor (``Timing.NEXT``) while every scale is past its warm-up
and clear of a bridged gap asks each scale for the same few things: pool the frame into the
scale's image, run the layers (``kernels.avdm_image``), decode the window aggregate
(``decoder.Decoder.decode``), gate it and grade it (``certainty.assess``), and, without
fitted tables, decode by q alone (``multiscale._QDecoder``). :func:`steady_frame` does all of
that for every scale in one call and returns one row of numbers per scale; ``AVDM.advance``
does the same in Python around one kernel call per scale, and stays the path for every other
frame (the first ones, gaps, restarts).

The decode here is ``Decoder.decode`` and ``_QDecoder.by_q`` written out: the same checks in
the same order and the same float operations in the same order, compiled without fastmath
(no contraction): the same bits as the Python code, which ``tests/unit/test_multiscale_steady.py``
checks against it. The per-scale state (slot, head, ring position, the estimate a window ago)
is the AVDM instances' own: the caller reads it into ``ints`` and ``floats`` and writes it back.
"""

from __future__ import annotations

import functools
import hashlib
import math
from pathlib import Path

import numba as nb
import numpy as np

from avdm_uav.model import certainty, pooling
from avdm_uav.model import kernels as K
from avdm_uav.model.avdm import AVDM
from avdm_uav.model.decoder import BlendedTable, CalibratedDecoder, normalised_response_scale
from avdm_uav.model.estimate import Invalid
from avdm_uav.model.frames import NEXT, Timing
from avdm_uav.model.pooling import BLUR_ROWS, pool_level, pool_level_sums

# Decoder kinds (``floats[s, F_KIND]``).
KIND_PAPER = 0.0  # eq 9 (decoder.PaperDecoder)
KIND_CALIBRATED = 1.0  # the fitted table (decoder.CalibratedDecoder)

# ``ints[s, :]``: the scale's pooling factor, the model's constants and its state (``AVDM._slot`` ...).
I_FACTOR, I_DELAY, I_LAGS, I_WINDOW, I_SLOT, I_HEAD, I_SINCE, I_ROWS = range(8)
I_POOL = 8  # how the scale pools a frame of integers (POOL_*)
N_INTS = 9
POOL_FRAME = 0  # pooling.pool_level from the frame
POOL_KEEP_SUMS = 1  # pooling.pool_level_sums from the frame (k = 2), keeping the block sums
POOL_FROM_FINER = 2  # pooling.pool_level_sums from the finer scale's block sums (k twice its factor)
# ``at[s, :]``: the scale's image shape and where its arrays lie in the shared buffers (see ``SteadyScales``).
A_H, A_W, A_IMAGES, A_HIST, A_SCRATCH, A_BINARY, A_POOL, A_COEF, A_N_COEF, A_RING, A_OUT = range(11)
A_PERIODS, A_N_PERIODS, A_SPEEDS, A_N_SPEEDS, A_TAB, A_SUMS, A_SAT, A_N_SAT = range(11, 19)
N_AT = 19
# ``i64[:N_HEADER]``: the number of scales, their window, and where the shared arrays lie in
# the buffers (``i64`` itself, ``f64``, ``f32``): every array the steady call needs is in one
# of four typed regions of one byte buffer (``i64`` first), so a call converts one array
# instead of twenty (each array argument costs about 0.2 us of dispatch).
H_N, H_WINDOW, H_AT, H_INTS, H_FLOATS, H_OMEGAS, H_RESULTS, H_LEVELS, H_MIN_PERIOD, H_SHIFT = range(10)
H_SUMMARY, H_NOISE_PREV, H_NOISE_COL_STEP = range(10, 13)
H_I64_N, H_F64_AT, H_F64_N, H_F32_AT, H_F32_N, H_U8_AT, H_U8_N = range(13, 20)  # the regions: byte offset, length
H_NOISE_COUNTERS, H_NOISE_EVERY = 20, 21  # the noise meter's counters (C_*) and its NoiseMeter.EVERY
N_HEADER = 22
# ``multiscale.NoiseMeter.counters``: frames in its ``prev`` of the current run, frames that
# qualified for a measurement, the slot of ``prev`` the next frame goes into.
C_HAVE, C_SINCE, C_SLOT = range(3)
N_COUNTERS = 3
# ``steady_frame``'s ``meter``: the noise meter's two steps are not taken (the caller took the
# frame into the meter), or taken with the caller's ``slow`` False or True (``meter_step``).
METER_TAKEN, METER_FAST, METER_SLOW = -1, 0, 1
# ``f64[i64[H_SUMMARY]:][:N_SUMMARY]``: what the caller needs of a steady frame, in one place (one
# ``tolist``): the blend (``choose``), the finest scale's code and fields, ``temporal_noise``'s return.
U_VALID_SCALES, U_OMEGA, U_CONFIDENCE, U_CODE, U_CONTRAST, U_PERIOD, U_RESPONSE, U_NOISE = range(8)
N_SUMMARY = 8
# ``floats[s, :]``: the scale's decoder and gate parameters.
F_KIND, F_BY_Q, F_ROWS, F_PITCH, F_ALPHA, F_MIN_CONTRAST, F_A, F_B, F_Q_SCALE, F_DEADBAND, F_MIN_SEP = range(11)
F_FLOOR, F_NOISE_KAPPA = 11, 12
F_NOISE_ARM = 13  # per unit variance of the camera's noise: its response in each correlator arm (multiscale.noise_alone)
F_NOISE_GRAD, F_NOISE_GRAD_SQ = 14, 15  # ... and in the texture's S_GRAD and S_GRAD_SQ
F_NOISE_VAR = 16  # the camera's noise variance this frame (multiscale.NoiseMeter)
N_FLOATS = 17
# ``results[s, :]``: what the scale gave.
R_CODE, R_OMEGA, R_CONF, R_CONTRAST, R_PERIOD, R_RESPONSE, R_RING_OMEGA = range(7)
N_RESULTS = 7

# ``results[s, R_CODE]``: 0 valid, else the reason (CODE_REASONS), or the kernel's status.
CODE_VALID = 0
CODE_REASONS: tuple[Invalid | None, ...] = (
    None,
    Invalid.BLACK_FRAME,
    Invalid.LOW_CONTRAST,
    Invalid.NO_BOUNDARIES,
    Invalid.NON_POSITIVE_RESPONSE,
    Invalid.OUT_OF_RANGE,
    Invalid.NO_MOTION,
)
_BLACK, _LOW_CONTRAST, _NO_BOUNDARIES, _NON_POSITIVE, _OUT_OF_RANGE, _NO_MOTION = 1, 2, 3, 4, 5, 6
CODE_NONFINITE = 100  # the kernel found non-finite pixels: the scale restarts, nothing decoded
CODE_OUT_OF_RANGE = 101  # the kernel found float intensities outside [0, 1] (the caller raises); later scales not run
CODE_NOT_RUN = 102
CODE_MEASURE = 103  # the noise meter measures this frame: nothing done (the caller measures first, then calls again)


@nb.njit(cache=True, nogil=True)
def noise_free_response(pref, null, alpha, noise_arm):  # pragma: no cover - compiled
    """The calibrated response (the stronger arm minus alpha times the weaker) of the arms
    less ``noise_arm``, the response sensor noise alone gives each arm (rectified products
    of independent noise are positive: see ``multiscale._ScaleDecoder``), floored at 0. With
    ``noise_arm`` 0 it is ``max(pref, null) - alpha min(pref, null)`` bit for bit. Compiled;
    the Python decoders call it too (one definition)."""
    a = pref - noise_arm
    b = null - noise_arm
    a = a if a > 0.0 else 0.0
    b = b if b > 0.0 else 0.0
    strong = b if b > a else a  # Python's max / min: the first argument unless the second is larger / smaller
    weak = b if b < a else a
    return strong - alpha * weak


@nb.njit(cache=True, nogil=True)
def temporal_noise(frame, scale, prev, slot, col_step, scratch, measure):  # pragma: no cover - compiled
    """The median of ``|I(t) - 2 I(t-1) + I(t-2)|`` over every ``col_step``-th column of every
    row of the frame (intensities ``frame * scale``) if ``measure`` (else -1, not measured),
    with ``I(t-1)`` in ``prev[1 - slot]`` and ``I(t-2)`` in ``prev[slot]``, which then takes
    ``I(t)`` (float32, those pixels); ``scratch`` holds the values (float32, at least one per
    pixel measured). Columns, not rows, are skipped: the image moves along the rows, and rows
    a grating's period apart would change together. NaN if a pixel is not finite. See
    ``multiscale.NoiseMeter``."""
    h, w = frame.shape
    if not measure:
        keep_samples(frame, scale, prev, slot, col_step)
        for i in range(h):  # what was kept, as it was kept (float32)
            o = prev[slot, i]
            for j in range(0, w, col_step):
                if not np.isfinite(o[j]):
                    return math.nan
        return -1.0
    sc = np.float32(scale)
    two = np.float32(2.0)
    n = 0
    for i in range(h):
        src = frame[i]
        o = prev[slot, i]
        b = prev[1 - slot, i]
        for j in range(0, w, col_step):
            x = np.float32(src[j]) * sc
            scratch[n] = abs(x - two * b[j] + o[j])
            o[j] = x
            n += 1
    values = scratch[:n]
    for j in range(n):
        if not np.isfinite(values[j]):
            return math.nan
    return _median(values)


@nb.njit(cache=True, nogil=True)
def meter_step(frame, scale, prev, counters, col_step, every, slow, integers):  # pragma: no cover - compiled
    """``NoiseMeter.begin``, ``temporal_noise`` and ``NoiseMeter.end`` (``counters``: its
    ``C_*``) for a frame that follows its predecessor, unless the meter measures it: then
    nothing is done and it returns ``CODE_MEASURE``; else what ``temporal_noise`` returned
    (-1, or NaN). The same steps in the same order as the Python methods."""
    have = counters[C_HAVE] + 1 if counters[C_HAVE] < 3 else 3  # begin
    if have >= 3 and slow and counters[C_SINCE] % every == 0:
        return float(CODE_MEASURE)
    slot = counters[C_SLOT]
    if integers:  # finite: only the copy (temporal_noise returns -1 for it)
        keep_samples(frame, scale, prev, slot, col_step)
        m = -1.0
    else:
        m = temporal_noise(frame, scale, prev, slot, col_step, prev[0, 0, :0], False)
    counters[C_SLOT] = 1 - slot  # end, not measuring
    if not math.isfinite(m):
        counters[C_HAVE] = 0
        return m
    counters[C_HAVE] = have
    if have >= 3 and slow:
        counters[C_SINCE] += 1
    return m


@nb.njit(cache=True, nogil=True)
def keep_samples(frame, scale, prev, slot, col_step):  # pragma: no cover - compiled
    """``temporal_noise``'s pixels of the frame into ``prev[slot]`` (float32, ``frame * scale``),
    nothing measured: a frame of integers (uint8, uint16) is finite, so for one this is all
    ``temporal_noise`` does when not measuring (it returns -1 then), without its check."""
    h, w = frame.shape
    sc = np.float32(scale)
    for i in range(h):
        src = frame[i]
        o = prev[slot, i]
        for j in range(0, w, col_step):
            o[j] = np.float32(src[j]) * sc


@nb.njit(cache=True, nogil=True)
def _median(a):  # pragma: no cover - compiled
    """The median of ``a`` (finite float32, reordered in place): the mean of the two middle
    values for an even count; Hoare's selection, deterministic (middle pivot)."""
    n = a.size
    hi_k = n // 2
    upper = _select(a, hi_k)
    if n % 2:
        return np.float64(upper)
    lower = a[0]  # the largest of a[:hi_k], which _select left at or below a[hi_k]
    for j in range(1, hi_k):
        if a[j] > lower:
            lower = a[j]
    return 0.5 * (np.float64(lower) + np.float64(upper))


@nb.njit(cache=True, nogil=True)
def _select(a, k):  # pragma: no cover - compiled
    """The k-th smallest value of ``a``, which is reordered so that a[:k] <= a[k] <= a[k+1:]."""
    lo = 0
    hi = a.size - 1
    while lo < hi:
        pivot = a[(lo + hi) // 2]
        i = lo
        j = hi
        while i <= j:
            while a[i] < pivot:
                i += 1
            while a[j] > pivot:
                j -= 1
            if i <= j:
                t = a[i]
                a[i] = a[j]
                a[j] = t
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            break
    return a[k]


@nb.njit(cache=True, nogil=True)
def decode(o, p, log_periods, log_w, tab, sat):  # pragma: no cover - compiled
    """``Decoder.decode`` of the window aggregate ``o`` with the parameters ``p`` (``F_*``):
    ``(code, omega_deg_s, contrast, period_deg, response)``."""
    lo = o[K.S_IMIN]
    hi = o[K.S_IMAX]
    total = hi + lo
    contrast = (hi - lo) / total if total > 0.0 else math.nan  # decoder.michelson
    b = o[K.S_BOUNDARIES]
    period = 2.0 * (p[F_ROWS] - 1.0) * p[F_PITCH] / b if b > 0.0 else math.nan  # decoder.period_from_boundaries
    pref = o[K.S_CORR_PREF]
    null = o[K.S_CORR_NULL]
    alpha = p[F_ALPHA]
    calibrated = p[F_KIND] == KIND_CALIBRATED
    var = p[F_NOISE_VAR]
    if calibrated:  # multiscale._ScaleDecoder
        response = noise_free_response(pref, null, alpha, p[F_NOISE_ARM] * var)
    else:
        response = pref - alpha * null
    if contrast != contrast:  # decoder.contrast_gate
        return _BLACK, math.nan, contrast, period, response
    if contrast < p[F_MIN_CONTRAST] or contrast <= 0.0:
        return _LOW_CONTRAST, math.nan, contrast, period, response
    if period != period:
        return _NO_BOUNDARIES, math.nan, contrast, period, response
    if not response > 0.0:
        return _NON_POSITIVE, math.nan, contrast, period, response
    if not calibrated:  # decoder.paper_omega
        omega = p[F_A] * period ** p[F_B] * (1.0 + contrast) / (2.0 * contrast) * math.sqrt(response)
        return CODE_VALID, omega, contrast, period, response
    grad = o[K.S_GRAD] - p[F_NOISE_GRAD] * var  # the texture's, less the noise's (multiscale._ScaleDecoder)
    grad_sq = o[K.S_GRAD_SQ] - p[F_NOISE_GRAD_SQ] * var
    if not (grad > 0.0 and grad_sq > 0.0):
        return _NO_BOUNDARIES, math.nan, contrast, period, response
    q = p[F_Q_SCALE] * math.sqrt(response / grad)
    omega = K.calibrated_omega(math.log(period), math.log(q), grad / grad_sq, log_periods, log_w, tab, p[F_MIN_SEP])
    if sat[0] > 0:  # CalibratedDecoder: the correction for natural textures
        omega *= K.saturation_factor(pref, null, o[K.S_CROSS], grad / grad_sq, math.log(q), sat)
    direction_index = (pref - null) / (pref + null)
    return CODE_VALID, (-omega if direction_index < -p[F_DEADBAND] else omega), contrast, period, response


@nb.njit(cache=True, nogil=True)
def _scale(frame, images, hist, coef, scratch, binary, ring, out, tables, state, p, before, res):  # pragma: no cover - compiled
    """One scale of :func:`steady_frame`, its frame pooled into ``images[state[I_SLOT]]``:
    its row of ``res`` (``R_*``) from its arrays, ``state`` (its ``ints`` row) and ``before``
    (its estimate a window ago)."""
    slot = state[I_SLOT]
    window = state[I_WINDOW]
    rows = state[I_ROWS]
    img = images[slot]
    status = K.avdm_image(
        img, True, False, images, slot, hist, state[I_HEAD], coef, state[I_DELAY], True, scratch, binary, ring,
        rows % window, min(rows + 1, window), out, 0,
    )  # fmt: skip
    if status != K.STATUS_OK:  # nothing decoded
        res[:] = math.nan
        res[R_CODE] = CODE_NONFINITE if status == K.STATUS_NONFINITE else CODE_OUT_OF_RANGE
        res[R_CONF] = 0.0
        return
    log_periods, log_w, tab, sat = tables
    code, omega, contrast, period, response = decode(out, p, log_periods, log_w, tab, sat)
    conf = 0.0
    ring_omega = math.nan
    if code == CODE_VALID:  # AVDM.advance's gate (past warm-up, Timing.NEXT)
        conf = certainty.assess(out, p[F_ALPHA], p[F_DEADBAND], p[F_FLOOR], p[F_NOISE_KAPPA], omega, before)
        if conf == certainty.NOISE_ONLY:
            code = _NO_MOTION
            conf = 0.0
        else:
            ring_omega = omega
    if code != CODE_VALID:
        omega = math.nan
    elif p[F_BY_Q] != 0.0:  # _QDecoder.by_q
        pref = out[K.S_CORR_PREF]
        null = out[K.S_CORR_NULL]
        var = p[F_NOISE_VAR]
        r = noise_free_response(pref, null, p[F_ALPHA], p[F_NOISE_ARM] * var)
        grad = out[K.S_GRAD] - p[F_NOISE_GRAD] * var
        if r > 0.0 and grad > 0.0 and out[K.S_GRAD_SQ] - p[F_NOISE_GRAD_SQ] * var > 0.0:
            q = p[F_Q_SCALE] * math.sqrt(r / grad)
        else:
            q = math.nan
        if not math.isfinite(q):
            code = _NON_POSITIVE
            omega = math.nan
            response = math.nan
            conf = 0.0
        else:
            omega = -q if (pref - null) / (pref + null) < -p[F_DEADBAND] else q
    res[R_CODE] = code
    res[R_OMEGA] = omega
    res[R_CONF] = conf
    res[R_CONTRAST] = contrast
    res[R_PERIOD] = period
    res[R_RESPONSE] = response
    res[R_RING_OMEGA] = ring_omega


@nb.njit(cache=True, nogil=True)
def choose(results, levels, min_period_deg, shift_unit, blend):  # pragma: no cover - compiled
    """``MultiscaleAVDM._choose`` (with its ``_allowed``, ``_reference`` and ``_interpolate``) written out over
    the scales' rows: ``blend`` = (valid scales, omega, confidence); the same float
    operations in the same order (no contraction), so the same bits as the Python blend,
    which remains the definition (``tests/unit/test_multiscale_steady.py`` checks one
    against the other)."""
    n = results.shape[0]
    allowed = np.empty(n, np.int64)
    n_valid = 0
    n_allowed = 0
    for i in range(n):  # _allowed: the finest valid scale, then coarser ones while their period allows
        if results[i, R_CODE] != CODE_VALID:
            continue
        n_valid += 1
        if n_allowed == 0:
            allowed[0] = i
            n_allowed = 1
        elif n_allowed == n_valid - 1:
            period = results[i, R_PERIOD]
            if math.isfinite(period) and period >= min_period_deg[i]:
                allowed[n_allowed] = i
                n_allowed += 1
    blend[0] = n_valid
    if n_valid == 0:
        return
    omega = results[allowed[0], R_OMEGA]  # multiscale._reference: coarser scales as far as they are sure
    for k in range(1, n_allowed):
        c = results[allowed[k], R_CONF]
        if not c <= 1.0:  # NaN too
            c = 1.0
        elif not c >= 0.0:
            c = 0.0
        omega = c * results[allowed[k], R_OMEGA] + (1.0 - c) * omega
    lo = allowed[0]
    hi = lo
    w_lo = 1.0
    w_hi = 0.0
    for _ in range(2):
        x = abs(omega) * shift_unit
        level = math.log2(1e-12 if x < 1e-12 else x)  # Python max(x, 1e-12)
        first = levels[allowed[0]]
        last = levels[allowed[n_allowed - 1]]
        if level <= first:  # _interpolate
            lo = hi = allowed[0]
            omega = results[lo, R_OMEGA]
            w_lo, w_hi = 1.0, 0.0
        elif level >= last:
            lo = hi = allowed[n_allowed - 1]
            omega = results[lo, R_OMEGA]
            w_lo, w_hi = 1.0, 0.0
        else:
            j = 0
            while j + 1 < n_allowed and not (level < levels[allowed[j + 1]]):  # bisect_right - 1
                j += 1
            lo = allowed[j]
            hi = allowed[j + 1]
            t = (level - levels[lo]) / (levels[hi] - levels[lo])
            omega = (1.0 - t) * results[lo, R_OMEGA] + t * results[hi, R_OMEGA]
            w_lo, w_hi = 1.0 - t, t
    c_lo = results[lo, R_CONF]
    if lo == hi:
        confidence = 0.0 + w_lo * c_lo if math.isfinite(c_lo) else math.nan
    else:
        c_hi = results[hi, R_CONF]
        confidence = 0.0 + w_lo * c_lo + w_hi * c_hi if math.isfinite(c_lo) and math.isfinite(c_hi) else math.nan
    blend[1] = omega
    blend[2] = confidence


@nb.njit(cache=True, nogil=True)
def steady_frame(frame, scale, raw, meter, integers):  # pragma: no cover - compiled
    """Every scale of one steady frame, finest first: ``results[s]`` (``R_*``) from the
    frame's stored values times ``scale``; returns the largest code (``CODE_*``: at least
    ``CODE_NONFINITE`` if a scale's kernel failed). The arrays are views of the four typed
    regions of the shared byte buffer ``raw`` (``f32``, ``u8``, ``f64``, ``i64``, this one
    first; where: ``i64[H_*]`` and each scale's row of ``at``): scale ``s``'s own (the AVDM
    instance's, its pooling scratch, its table), its
    constants and state ``ints[s]``, its parameters ``floats[s]``. Each scale's state
    (``ints[s, I_SLOT : I_ROWS + 1]`` and its last window's estimates ``omegas[s]``) is advanced as
    ``AVDM.advance`` advances it. A scale whose kernel fails leaves its state untouched (its
    code says why); one that reports out-of-range intensities stops the frame there
    (``CODE_NOT_RUN`` after it), as the exception does in ``AVDM.advance``. Then the blend
    (:func:`choose`) and the finest scale's fields into the summary (``U_*``). First, unless
    ``meter`` is ``METER_TAKEN``, the noise meter's steps (:func:`meter_step`, with its
    ``slow`` from ``meter``; what ``temporal_noise`` returned into the summary's ``U_NOISE``),
    or, if the meter measures this frame, nothing but ``CODE_MEASURE``. A
    frame of ``integers`` (uint8, uint16) is pooled from the finer scales' block sums where it
    can (``I_POOL``; bit for bit the same)."""
    i64 = raw[: 8 * N_HEADER].view(np.int64)
    i64 = raw[: 8 * i64[H_I64_N]].view(np.int64)
    f64 = raw[i64[H_F64_AT] : i64[H_F64_AT] + 8 * i64[H_F64_N]].view(np.float64)
    f32 = raw[i64[H_F32_AT] : i64[H_F32_AT] + 4 * i64[H_F32_N]].view(np.float32)
    u8 = raw[i64[H_U8_AT] : i64[H_U8_AT] + i64[H_U8_N]]
    summary = f64[i64[H_SUMMARY] : i64[H_SUMMARY] + N_SUMMARY]
    n_scales = i64[H_N]
    window = i64[H_WINDOW]
    at = i64[i64[H_AT] : i64[H_AT] + n_scales * N_AT].reshape(n_scales, N_AT)
    ints = i64[i64[H_INTS] : i64[H_INTS] + n_scales * N_INTS].reshape(n_scales, N_INTS)
    floats = f64[i64[H_FLOATS] : i64[H_FLOATS] + n_scales * N_FLOATS].reshape(n_scales, N_FLOATS)
    omegas = f64[i64[H_OMEGAS] : i64[H_OMEGAS] + n_scales * window].reshape(n_scales, window)
    results = f64[i64[H_RESULTS] : i64[H_RESULTS] + n_scales * N_RESULTS].reshape(n_scales, N_RESULTS)
    if meter != METER_TAKEN:
        rows, cols = frame.shape
        prev = f32[i64[H_NOISE_PREV] : i64[H_NOISE_PREV] + 2 * rows * cols].reshape(2, rows, cols)
        counters = i64[i64[H_NOISE_COUNTERS] : i64[H_NOISE_COUNTERS] + N_COUNTERS]
        m = meter_step(frame, scale, prev, counters, i64[H_NOISE_COL_STEP], i64[H_NOISE_EVERY], meter == METER_SLOW, integers)
        if m == CODE_MEASURE:
            return CODE_MEASURE
        summary[U_NOISE] = m
    for s in range(n_scales):
        results[s, R_CODE] = CODE_NOT_RUN
    worst = CODE_VALID
    for s in range(n_scales):
        a = at[s]
        i = ints[s]
        h = a[A_H]
        w = a[A_W]
        n = h * w
        lags = i[I_LAGS]
        images = f32[a[A_IMAGES] : a[A_IMAGES] + 2 * n].reshape(2, h, w)
        hist = f32[a[A_HIST] : a[A_HIST] + lags * n].reshape(lags, n)
        scratch = f32[a[A_SCRATCH] : a[A_SCRATCH] + n]
        binary = u8[a[A_BINARY] : a[A_BINARY] + n]
        pool_rows = f32[a[A_POOL] : a[A_POOL] + (h + BLUR_ROWS) * w].reshape(h + BLUR_ROWS, w)
        coef = f32[a[A_COEF] : a[A_COEF] + a[A_N_COEF]]
        ring = f64[a[A_RING] : a[A_RING] + (window + 1) * K.N_STATS].reshape(window + 1, K.N_STATS)
        out = f64[a[A_OUT] : a[A_OUT] + K.N_STATS]
        n_p = a[A_N_PERIODS]
        n_w = a[A_N_SPEEDS]
        tables = (
            f64[a[A_PERIODS] : a[A_PERIODS] + n_p],
            f64[a[A_SPEEDS] : a[A_SPEEDS] + n_w],
            f64[a[A_TAB] : a[A_TAB] + 2 * n_p * (n_w + 2)].reshape(2, n_p, n_w + 2),
            f64[a[A_SAT] : a[A_SAT] + a[A_N_SAT]],
        )
        mode = i[I_POOL] if integers else POOL_FRAME
        if mode == POOL_FRAME:
            pool_level(frame, i[I_FACTOR], scale, pool_rows, images[i[I_SLOT]])
        else:
            sums = f32[a[A_SUMS] : a[A_SUMS] + (h + BLUR_ROWS) * w].reshape(h + BLUR_ROWS, w)
            if mode == POOL_KEEP_SUMS:
                finer = f32[:0].reshape(0, w)
            else:
                f = at[s - 1]
                finer = f32[f[A_SUMS] : f[A_SUMS] + (f[A_H] + BLUR_ROWS) * f[A_W]].reshape(f[A_H] + BLUR_ROWS, f[A_W])
            pool_level_sums(frame, i[I_FACTOR], scale, pool_rows, images[i[I_SLOT]], sums, finer)
        since = i[I_SINCE] + 1
        res = results[s]
        _scale(frame, images, hist, coef, scratch, binary, ring, out, tables, i, floats[s], omegas[s, since % window], res)
        code = int(res[R_CODE])
        worst = max(worst, code)
        if code == CODE_OUT_OF_RANGE:
            return worst
        if code == CODE_NONFINITE:
            continue
        i[I_SLOT] ^= 1
        i[I_HEAD] = (i[I_HEAD] + 1) % lags
        i[I_SINCE] = since
        i[I_ROWS] = i[I_ROWS] + 1
        omegas[s, since % window] = res[R_RING_OMEGA]
    levels = f64[i64[H_LEVELS] : i64[H_LEVELS] + n_scales]
    min_period_deg = f64[i64[H_MIN_PERIOD] : i64[H_MIN_PERIOD] + n_scales]
    choose(results, levels, min_period_deg, f64[i64[H_SHIFT]], summary)
    first = results[0]
    summary[U_CODE] = first[R_CODE]
    summary[U_CONTRAST] = first[R_CONTRAST]
    summary[U_PERIOD] = first[R_PERIOD]
    summary[U_RESPONSE] = first[R_RESPONSE]
    return worst


def empty_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Placeholders for a scale without a fitted table (every scale's buffers keep one type)."""
    return np.zeros(1), np.zeros(1), np.zeros((2, 1, 3))


ALIGN_BYTES = 64  # where each array of a shared buffer starts (a cache line: the kernels' vector loads stay aligned)


class _Pack:
    """Arrays of one dtype laid one after another in one buffer, each from a multiple of
    ``ALIGN_BYTES`` (``add``, then ``build_buffer`` places every pack in one byte buffer;
    ``view`` gives an array's place in it)."""

    def __init__(self, dtype: type) -> None:
        self.dtype = np.dtype(dtype)
        self._parts: list[tuple[int, np.ndarray]] = []
        self.size = 0
        self.buffer: np.ndarray = np.zeros(0, dtype)

    def add(self, a: np.ndarray) -> int:
        """Where ``a`` (its values, flattened) goes; copied there by ``place``."""
        step = ALIGN_BYTES // self.dtype.itemsize
        at = -(-self.size // step) * step
        part = np.asarray(a).reshape(-1)
        self._parts.append((at, part))
        self.size = at + part.size
        return at

    def place(self, raw: np.ndarray, offset_bytes: int) -> int:
        """Copy the arrays into ``raw`` (uint8) from ``offset_bytes`` (a multiple of
        ``ALIGN_BYTES``), where ``buffer`` then lies; the byte after it."""
        end = offset_bytes + self.size * self.dtype.itemsize
        self.buffer = raw[offset_bytes:end].view(self.dtype)
        for at, part in self._parts:
            self.buffer[at : at + part.size] = part
        return end

    def view(self, at: int, shape: tuple[int, ...]) -> np.ndarray:
        return self.buffer[at : at + math.prod(shape)].reshape(shape)


def buffer_layout(packs: tuple[_Pack, ...]) -> list[int]:
    """Where each pack starts in :func:`build_buffer`'s buffer (bytes; the first at 0, each
    from a multiple of ``ALIGN_BYTES``), and the buffer's length last."""
    at = [0]
    for p in packs:
        at[-1] = -(-at[-1] // ALIGN_BYTES) * ALIGN_BYTES
        at.append(at[-1] + p.size * p.dtype.itemsize)
    return at


def build_buffer(packs: tuple[_Pack, ...]) -> np.ndarray:
    """One byte buffer from an aligned address holding every pack where ``buffer_layout``
    says; each pack's ``buffer`` becomes its view of it."""
    at = buffer_layout(packs)
    base = np.zeros(at[-1] + ALIGN_BYTES, np.uint8)
    skip = -base.ctypes.data % ALIGN_BYTES
    raw = base[skip : skip + at[-1]]
    for p, offset in zip(packs, at, strict=False):
        p.place(raw, offset)
    return raw


def _sources_digest() -> str:
    """A digest of the modules the compiled functions here build on. Numba's cache notices a
    change to this file only; the constants read from those modules (``kernels.S_*`` and
    ``STATUS_*``, ``certainty.NOISE_ONLY``, ``pooling.BLUR_ROWS``) are frozen into the cached
    code, so a change there must flush it (:func:`drop_stale_cache`)."""
    h = hashlib.sha256()
    for module in (K, certainty, pooling):
        h.update(Path(str(module.__file__)).read_bytes())
    return h.hexdigest()[:16]


_SOURCES_DIGEST = _sources_digest()


@nb.njit(cache=True, nogil=True)
def _compiled_against():  # type: ignore[no-untyped-def]  # pragma: no cover - compiled
    return _SOURCES_DIGEST  # a global: frozen into the cached code


@functools.cache
def drop_stale_cache() -> bool:
    """Flush this module's cached compiled code if it was built against other sources of
    ``kernels``, ``certainty`` or ``pooling`` (once per process, before the first steady
    frame); True if it was."""
    if _compiled_against() == _SOURCES_DIGEST:
        return False
    for f in (
        noise_free_response,
        temporal_noise,
        meter_step,
        keep_samples,
        _median,
        _select,
        decode,
        _scale,
        choose,
        steady_frame,
        _compiled_against,
    ):
        f._cache.flush()  # type: ignore[union-attr]  # numba: the dispatcher's on-disk cache
    return True


class SteadyScales:
    """The Python side of :func:`steady_frame` for the AVDM instances of a multiscale decoder.

    At construction each instance's arrays are moved into four buffers shared by all scales,
    one per dtype (``f32``, ``u8``, ``f64``, ``i64``; the noise meter's last frames too): the
    instance keeps views of them (same shapes, same contents), so ``AVDM.advance`` and the
    steady path work on the same state, and the steady call takes four arrays. The instances'
    scalar state (``AVDM._slot``, ``_head``, ``_since``, ``_rows``, ``_omegas``) is held here
    in arrays while the frames are steady (``active``) and handed back when one is not
    (:meth:`release`), so that ``AVDM.advance`` takes over where the steady path left off."""

    def __init__(
        self, models: list[AVDM], factors: tuple[int, ...], by_q: bool, levels: np.ndarray, min_period_deg: list[float],
        shift_unit: float, noise_prev: np.ndarray, noise_col_step: int, noise_counters: np.ndarray, noise_every: int,
    ) -> None:  # fmt: skip
        drop_stale_cache()
        self.models = models
        n = len(models)
        windows = {m._window for m in models}
        if len(windows) != 1 or len({m._coef.size for m in models}) != 1:
            raise ValueError("the steady path needs one window and one persistence for every scale")
        window = windows.pop()
        self.active = False
        f32, u8, f64, i64 = _Pack(np.float32), _Pack(np.uint8), _Pack(np.float64), _Pack(np.int64)
        header = np.zeros(N_HEADER, np.int64)
        i64.add(header)
        at = np.zeros((n, N_AT), np.int64)
        header[H_AT] = i64.add(at)
        header[H_INTS] = i64.add(np.zeros((n, N_INTS)))
        for s, m in enumerate(models):
            d = m.decoder
            t = d.table if isinstance(d, CalibratedDecoder) else None
            periods, speeds, tab = empty_tables() if t is None else (t.log_periods, t.log_w, t.tab)
            h, w = m.shape
            at[s, A_H], at[s, A_W] = h, w
            at[s, A_IMAGES] = f32.add(m._images)
            at[s, A_HIST] = f32.add(m._hist)
            at[s, A_SCRATCH] = f32.add(m._scratch)
            at[s, A_BINARY] = u8.add(m._binary)
            at[s, A_POOL] = f32.add(np.zeros((h + BLUR_ROWS, w), np.float32))
            at[s, A_COEF], at[s, A_N_COEF] = f32.add(m._coef), m._coef.size
            at[s, A_RING] = f64.add(m._ring)
            at[s, A_OUT] = f64.add(m._out)
            at[s, A_PERIODS], at[s, A_N_PERIODS] = f64.add(periods), periods.size
            at[s, A_SPEEDS], at[s, A_N_SPEEDS] = f64.add(speeds), speeds.size
            at[s, A_TAB] = f64.add(tab)
            sat = d.saturation if isinstance(d, CalibratedDecoder) else K.EMPTY_SATURATION
            at[s, A_SAT], at[s, A_N_SAT] = f64.add(sat), sat.size
            at[s, A_SUMS] = f32.add(np.zeros((h + BLUR_ROWS, w), np.float32))
        header[H_N], header[H_WINDOW] = n, window
        header[H_FLOATS] = f64.add(np.zeros((n, N_FLOATS)))
        header[H_OMEGAS] = f64.add(np.zeros((n, window)))
        header[H_RESULTS] = f64.add(np.zeros((n, N_RESULTS)))
        header[H_LEVELS] = f64.add(np.asarray(levels, np.float64))
        header[H_MIN_PERIOD] = f64.add(np.asarray(min_period_deg, np.float64))
        header[H_SHIFT] = f64.add(np.array([shift_unit], np.float64))
        header[H_SUMMARY] = f64.add(np.zeros(N_SUMMARY))
        header[H_NOISE_PREV] = f32.add(noise_prev)
        header[H_NOISE_COL_STEP] = noise_col_step
        header[H_NOISE_COUNTERS] = i64.add(noise_counters)
        header[H_NOISE_EVERY] = noise_every
        header[H_I64_N], header[H_F64_N], header[H_F32_N], header[H_U8_N] = i64.size, f64.size, f32.size, u8.size
        packs = (i64, f64, f32, u8)  # i64 first: the header at byte 0
        _, header[H_F64_AT], header[H_F32_AT], header[H_U8_AT], _ = buffer_layout(packs)
        self._raw = build_buffer(packs)
        for s, m in enumerate(models):  # the instances' arrays become views of the shared buffers
            a = at[s]
            m._images = f32.view(int(a[A_IMAGES]), m._images.shape)
            m._hist = f32.view(int(a[A_HIST]), m._hist.shape)
            m._scratch = f32.view(int(a[A_SCRATCH]), m._scratch.shape)
            m._binary = u8.view(int(a[A_BINARY]), m._binary.shape)
            m._coef = f32.view(int(a[A_COEF]), m._coef.shape)
            m._ring = f64.view(int(a[A_RING]), m._ring.shape)
            m._out = f64.view(int(a[A_OUT]), m._out.shape)
        self.noise_prev = f32.view(int(header[H_NOISE_PREV]), noise_prev.shape)  # the noise meter's, from now on
        self.noise_counters = i64.view(int(header[H_NOISE_COUNTERS]), (N_COUNTERS,))  # ... and its counters
        self._ints = i64.view(int(header[H_INTS]), (n, N_INTS))
        self._floats = f64.view(int(header[H_FLOATS]), (n, N_FLOATS))
        self._omegas = f64.view(int(header[H_OMEGAS]), (n, window))
        self._results = f64.view(int(header[H_RESULTS]), (n, N_RESULTS))
        self._summary = f64.view(int(header[H_SUMMARY]), (N_SUMMARY,))  # the last steady frame's (U_*)
        self._choice = (f64.view(int(header[H_LEVELS]), (n,)), f64.view(int(header[H_MIN_PERIOD]), (n,)), float(shift_unit))
        for s, (m, k) in enumerate(zip(models, factors, strict=True)):
            i = self._ints[s]
            i[I_FACTOR] = k
            i[I_DELAY] = m._delay
            i[I_LAGS] = m._lags
            i[I_WINDOW] = m._window
            if k == 2:
                i[I_POOL] = POOL_KEEP_SUMS
            elif s > 0 and k == 2 * factors[s - 1] and self._ints[s - 1, I_POOL] != POOL_FRAME and k <= 16:
                i[I_POOL] = POOL_FROM_FINER  # integer sums of up to 16 x 16 uint16 pixels stay below 2^24
            d = m.decoder
            p = self._floats[s]
            p[F_KIND] = KIND_CALIBRATED if isinstance(d, CalibratedDecoder) else KIND_PAPER
            p[F_BY_Q] = 1.0 if by_q else 0.0
            p[F_ROWS] = d.rows
            p[F_PITCH] = d.config.pixel_pitch_deg
            p[F_ALPHA] = d.alpha
            p[F_MIN_CONTRAST] = d.min_contrast
            p[F_A] = d.config.decoder.a
            p[F_B] = d.config.decoder.b
            p[F_Q_SCALE] = normalised_response_scale(m.config)
            p[F_MIN_SEP] = BlendedTable.MIN_SEPARATION

    @property
    def nbytes(self) -> int:
        return int(self._raw.nbytes)

    def set_noise(self, per_variance: list[tuple[float, float, float]]) -> None:
        """Each scale's noise response per unit variance (per arm, in S_GRAD, in S_GRAD_SQ;
        ``multiscale.noise_alone``), once."""
        self._floats[:, F_NOISE_ARM : F_NOISE_GRAD_SQ + 1] = per_variance

    def set_noise_variance(self, variance: float) -> None:
        """The camera's noise variance for the next frames (``multiscale.NoiseMeter``)."""
        self._floats[:, F_NOISE_VAR] = variance

    def ready(self, timing: Timing) -> bool:
        """Whether a frame of this timing is steady at every scale (if not, the state is
        handed back to the instances first)."""
        if timing is NEXT and (self.active or all(m._since >= m._warm_up and m._tainted == 0 for m in self.models)):
            return True
        self.release()
        return False

    def _take(self) -> None:
        """Take the instances' state (and their gate's arguments, which the model owns)."""
        for s, m in enumerate(self.models):
            i = self._ints[s]
            i[I_SLOT] = m._slot
            i[I_HEAD] = m._head
            i[I_SINCE] = m._since
            i[I_ROWS] = m._rows
            self._omegas[s] = m._omegas
            p = self._floats[s]
            p[F_DEADBAND] = m._deadband
            p[F_FLOOR] = m._floor
            p[F_NOISE_KAPPA] = m.noise_kappa
        self.active = True

    def release(self) -> None:
        """Hand the state back to the instances (before anything else advances or resets them)."""
        if not self.active:
            return
        for m, (slot, head, since, rows), omegas in zip(
            self.models, self._ints[:, I_SLOT : I_ROWS + 1].tolist(), self._omegas.tolist(), strict=True
        ):
            m._slot, m._head, m._since, m._rows = slot, head, since, rows
            m._omegas[:] = omegas
        self.active = False

    def run(self, frame: np.ndarray, scale: float, meter: int = METER_TAKEN, integers: bool = False) -> list[float] | None:
        """Advance every scale by one steady frame: the summary (``U_*``: the blend, the
        finest scale's code and fields; each scale's row of ``R_*`` values is in ``results``).
        A scale that saw non-finite pixels restarts, as in ``AVDM.advance``.
        Unless ``meter`` is ``METER_TAKEN``, the same call takes the noise meter's steps for
        the frame (``meter_step``; ``METER_SLOW``: its ``slow``), or, if the meter measures
        this frame, does nothing and returns None (the caller measures, then calls again with
        ``METER_TAKEN``). ``integers``: the frame holds integers (uint8, uint16)."""
        if not self.active:
            self._take()
        code = steady_frame(frame, scale, self._raw, meter, integers)
        if code >= CODE_NONFINITE:
            if code == CODE_MEASURE:
                return None
            self._fail(self._results[:, R_CODE].tolist())
        return self._summary.tolist()

    @property
    def results(self) -> np.ndarray:
        """Each scale's row of ``R_*`` values from the last ``run`` (a reused array)."""
        return self._results

    def _fail(self, codes: list[float]) -> None:
        self.release()
        for m, code in zip(self.models, codes, strict=True):
            if code == CODE_NONFINITE:
                m._restart()  # the stream is broken here: refill the delay lines after it
            elif code == CODE_OUT_OF_RANGE:
                lo, hi = m._out[K.S_IMIN], m._out[K.S_IMAX]
                raise ValueError(
                    f"float frames must hold intensities in [0, 1]; this one spans [{lo:.4g}, {hi:.4g}] "
                    "(pass uint8, or scale the frame)"
                )
