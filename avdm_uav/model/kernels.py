"""Compiled per-frame kernels of the AVDM (with ``certainty.assess``, the only numba code).

One call of :func:`avdm_frame` does all per-pixel work of one frame:

1. the intensity image (float32);
2. its extremes, for the Michelson contrast (eq 2), taken on the float32 bit patterns as
   integers, which also finds any NaN or inf without a per-pixel branch;
3. the texture along the motion axis: boundaries of the midpoint binarisation, and the
   seven-point spatial derivative with the rectified product of neighbouring derivatives
   and their energy (the calibrated decoder's normaliser and sharpness, see ``decoder.py``);
4. the lamina with the persistence term, ``P(t) = I(t) - I(t-1) + sum_i p_i P(t-i)``
   (eq 3-4), into a ring ``hist[L, H*W]`` holding one image per lag;
5. the ON/OFF correlators between row neighbours (eq 5-6), returned as their two arms, with
   what the confidence needs (``certainty.py``): the cross-pathway (ON x OFF) products, the
   ON pathway's share, and the arms and texture over the top and bottom halves of the rows.

Every pass walks the image as one flat array (the pixel below ``p`` is ``p + w``), so the
loops are long and vectorise even for narrow frames.

Every inner loop is written so LLVM vectorises it without any fastmath licence: no
per-element branches, the ON/OFF rectified product ``max(a,0) max(b,0) + min(a,0) min(b,0)``
computed as ``(ab + |ab|) / 2`` (the two are equal), reductions with explicit lane
accumulators, and extremes taken on the integer bit patterns of non-negative float32
values, whose order is the same as the values'. Strict IEEE arithmetic in source order
means the same frames give the same bits whether the kernels were just compiled or loaded
from numba's cache, in any process: the condition for bit-identical replay.

State lives in arrays owned by the caller; on any non-OK status the state is untouched.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_FASTMATH = {"contract"}  # FMA contraction only: no reassociation, so every compilation gives the same bits

# Status codes returned by avdm_frame.
STATUS_OK = 0
STATUS_NONFINITE = 1
STATUS_OUT_OF_RANGE = 2

# Columns of the per-frame statistics row (and of the window aggregate ``out``).
S_IMIN = 0  # lowest intensity in the frame, [0, 1]
S_IMAX = 1  # highest intensity, [0, 1]
S_BOUNDARIES = 2  # binarised boundaries per line along the motion axis
S_CORR_PREF = 3  # mean of P(y,t-d) P(y+1,t) over ON and OFF detectors: preferred arm
S_CORR_NULL = 4  # mean of P(y,t) P(y+1,t-d) over ON and OFF detectors: null arm
S_GRAD = 5  # mean of g(y) g(y+1) over ON and OFF, g the spatial derivative per pixel
S_GRAD_SQ = 6  # mean of g(y)^2
# For the confidence (certainty.py) and the noise gate (avdm.py); same units as the arms:
S_CROSS = 7  # mean |P(y,t-d) P(y+1,t)| + |P(y,t) P(y+1,t-d)| over pairs of opposite sign (ON x OFF), both arms
S_ON = 8  # the ON x ON part of S_CORR_PREF + S_CORR_NULL (the OFF x OFF part is the rest)
S_TOP_PREF = 9  # S_CORR_PREF over the detectors of the top half of the rows
S_TOP_NULL = 10
S_BOT_PREF = 11  # ... and over the bottom half
S_BOT_NULL = 12
S_TOP_GRAD = 13  # S_GRAD over the top half of the rows (0 where the half has no pair)
S_BOT_GRAD = 14  # ... and over the bottom half
N_STATS = 15

# The spatial derivative along the motion axis is the seven-point central difference
# (45 d1 - 9 d2 + d3) / 60 with dk = I(y+k) - I(y-k), exact for polynomials to degree 6.
GRAD_HALF = 3
MIN_ROWS = 2 * GRAD_HALF + 2  # rows needed for one pair of derivatives


_CHUNK = 1024  # float32 partial sums over this many elements, then float64
LANES = 16  # independent float32 accumulators per reduction

# Two notes on the loops.
# 1. Every inner loop runs over 1-D slices indexed from zero
#    (``a = x[b0:e]; for j in range(e - b0): a[j]``): indexing one array at two offsets
#    (``x[p]``, ``x[p + w]``) keeps LLVM from vectorising; slicing first is 3-5x faster.
# 2. No fastmath: floating point follows the source order exactly, so every compilation
#    of these kernels (a fresh JIT, a cached one, another process) gives the same bits,
#    which replay depends on. Reductions still vectorise because they are written with
#    ``LANES`` explicit accumulators (``acc[k] += x[j0 + k]``): a fixed order that the
#    compiler can map onto vector registers without reassociating anything.


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def _lane_sum(acc):  # pragma: no cover - compiled
    t = 0.0
    for k in range(LANES):
        t += acc[k]
    return t


# The lane sums below are ``for j0 in range(0, full, LANES): for k in range(LANES): acc[k] +=
# f(x[j0 + k])`` over a chunk's whole rows of ``LANES`` (then its last ``m % LANES`` elements
# into lane 0), with the lanes' loop innermost and ``_ROWS`` rows at a time: each lane still
# adds its elements one by one in the same order (the same bits), but the lanes' loop
# vectorises, ``_ROWS`` additions a lane in registers between loads and stores of ``acc``.
# Unsigned indices: a signed one is wrapped if negative, which hides from LLVM that the lanes'
# addresses are consecutive (it gathered them one by one, slower than the scalar loop).
_ROWS = 4


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def _square_lanes(g, acc):  # pragma: no cover - compiled
    """acc[k] = the sum of g[j]^2 of lane k (see above), float32."""
    lanes = np.uint64(acc.size)
    m = np.uint64(g.size)
    full = m - m % lanes
    step = np.uint64(_ROWS) * lanes
    acc[:] = 0.0
    o = np.uint64(0)
    while o + step <= full:
        for k in range(lanes):
            s = acc[k]
            for i in range(_ROWS):
                v = g[o + np.uint64(i) * lanes + k]
                s += v * v
            acc[k] = s
        o += step
    while o < full:
        for k in range(lanes):
            v = g[o + k]
            acc[k] += v * v
        o += lanes
    for j in range(full, m):
        v = g[j]
        acc[0] += v * v


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def _pair_lanes(above, below, acc):  # pragma: no cover - compiled
    """acc[k] = the sum of ab + |ab|, ab = above[j] below[j], of lane k (see above), float32."""
    lanes = np.uint64(acc.size)
    m = np.uint64(below.size)
    full = m - m % lanes
    step = np.uint64(_ROWS) * lanes
    acc[:] = 0.0
    o = np.uint64(0)
    while o + step <= full:
        for k in range(lanes):
            s = acc[k]
            for i in range(_ROWS):
                j = o + np.uint64(i) * lanes + k
                ab = above[j] * below[j]
                s += ab + abs(ab)
            acc[k] = s
        o += step
    while o < full:
        for k in range(lanes):
            ab = above[o + k] * below[o + k]
            acc[k] += ab + abs(ab)
        o += lanes
    for j in range(full, m):
        ab = above[j] * below[j]
        acc[0] += ab + abs(ab)


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def _intensity_pass(frame, scale, img):  # pragma: no cover - compiled
    """img = frame * scale as float32."""
    n = frame.size
    src = frame.reshape(n)
    dst = img.reshape(n)
    sc = np.float32(scale)
    for p in range(n):
        dst[p] = np.float32(src[p]) * sc


_FLOAT32_INF_BITS = 0x7F800000


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def _extremes(img):  # pragma: no cover - compiled
    """(finite, min, max) of a float32 image, via the integer order of non-negative floats.

    As int32, non-negative floats order like their values, +inf is 0x7F800000 and +NaN lies
    above it; anything negative (including -0.0, -inf and -NaN) has the sign bit set and
    takes the exact, slower way.
    """
    bits = img.reshape(img.size).view(np.int32)
    lo = np.int32(2**31 - 1)
    hi = np.int32(-(2**31))
    for i in range(bits.size):  # integer min/max: exact and vectorised in any order
        v = bits[i]
        lo = min(lo, v)
        hi = max(hi, v)
    if lo >= 0:
        if hi >= _FLOAT32_INF_BITS:
            return False, np.float32(np.nan), np.float32(np.nan)
        return True, np.int32(lo).view(np.float32), np.int32(hi).view(np.float32)  # the same bits as floats, no array
    flat = img.reshape(img.size)
    a = np.float32(np.inf)
    b = np.float32(-np.inf)
    for i in range(flat.size):
        v = flat[i]
        if not np.isfinite(v):
            return False, np.float32(np.nan), np.float32(np.nan)
        a = min(a, v)
        b = max(b, v)
    return True, a, b


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def _boundary_pass(img, thr, binary, row):  # pragma: no cover - compiled
    """Boundaries of the midpoint binarisation per line along the motion axis.

    The image is walked as one flat array: the pixel below ``p`` is ``p + w``, so the
    boundaries are the pixels whose binarisation ``b[p] = img[p] >= thr`` differs from
    ``b[p - w]``, compared on the fly (an integer count: exact in any order). ``binary``
    (uint8, the image's size) is spare scratch.
    """
    h, w = img.shape
    n = h * w
    f = img.reshape(n)
    count = 0
    for b0 in range(w, n, _CHUNK):
        e = min(n, b0 + _CHUNK)
        below = f[b0:e]
        above = f[b0 - w : e - w]
        k = np.int32(0)
        for j in range(e - b0):  # an integer sum: exact, and it vectorises as it stands
            k += np.int32(below[j] >= thr) ^ np.int32(above[j] >= thr)
        count += k
    row[S_BOUNDARIES] = count / w


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def _grad_pass_float(img, grad, row):  # pragma: no cover - compiled
    """The spatial derivative's neighbour product and energy, in float32 (float frames)."""
    h, w = img.shape
    n = h * w
    f = img.reshape(n)
    lanes = np.zeros((2, LANES), np.float32)  # one allocation for both lane sums
    acc = lanes[0]
    acc2 = lanes[1]
    lo = GRAD_HALF * w
    hi = n - GRAD_HALF * w  # derivative at rows GRAD_HALF .. h-1-GRAD_HALF
    c45 = np.float32(45.0)  # float32 constants: a float64 literal would promote the loop
    c9 = np.float32(9.0)
    energy = 0.0
    for b0 in range(lo, hi, _CHUNK):
        e = min(hi, b0 + _CHUNK)
        p1 = f[b0 + w : e + w]
        m1 = f[b0 - w : e - w]
        p2 = f[b0 + 2 * w : e + 2 * w]
        m2 = f[b0 - 2 * w : e - 2 * w]
        p3 = f[b0 + 3 * w : e + 3 * w]
        m3 = f[b0 - 3 * w : e - 3 * w]
        g = grad[b0:e]
        for j in range(e - b0):
            g[j] = c45 * (p1[j] - m1[j]) - c9 * (p2[j] - m2[j]) + (p3[j] - m3[j])
        _square_lanes(g, acc)
        energy += _lane_sum(acc)
    mid = _grad_mid(h, w)
    top = _float_pair_sum(grad, lo + w, mid, w, acc2)
    bottom = _float_pair_sum(grad, mid, hi, w, acc2)
    # (ab + |ab|) is twice the rectified product; /2 more for the ON and OFF halves; 60^2
    # undoes the stencil's denominator.
    _grad_rows(row, top, bottom, lo, mid, hi, w, 4.0 * 3600.0)
    row[S_GRAD_SQ] = energy / ((hi - lo) * 3600.0)


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def _float_pair_sum(grad, start, stop, w, acc):  # pragma: no cover - compiled
    """The sum of ab + |ab| over the float32 derivatives' neighbour pairs grad[start:stop]
    (b) and the row above (a), chunk by chunk in ``LANES`` lanes (``acc``: scratch)."""
    prod = 0.0
    for b0 in range(start, stop, _CHUNK):
        e = min(stop, b0 + _CHUNK)
        _pair_lanes(grad[b0 - w : e - w], grad[b0:e], acc)
        prod += _lane_sum(acc)
    return prod


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def _grad_pass_u8(frame, grad, row):  # pragma: no cover - compiled
    """The same statistics as ``_grad_pass_float`` from a uint8 frame, in exact integers.

    On 8-bit pixels the stencil ``45 d1 - 9 d2 + d3`` is an integer of at most 55 * 255 in
    size, its square and neighbour products fit int64 sums for any frame up to 10^8 pixels,
    and integer sums are exact in any order: fast (vectorised) and the same in every build.
    """
    h, w = frame.shape
    n = h * w
    f = frame.reshape(n)
    g = grad.view(np.int32)  # the float32 scratch, reused as int32
    lo = GRAD_HALF * w
    hi = n - GRAD_HALF * w
    for b0 in range(lo, hi, _CHUNK):
        e = min(hi, b0 + _CHUNK)
        p1 = f[b0 + w : e + w]
        m1 = f[b0 - w : e - w]
        p2 = f[b0 + 2 * w : e + 2 * w]
        m2 = f[b0 - 2 * w : e - 2 * w]
        p3 = f[b0 + 3 * w : e + 3 * w]
        m3 = f[b0 - 3 * w : e - 3 * w]
        gg = g[b0:e]
        for j in range(e - b0):
            gg[j] = (
                np.int32(45) * (np.int32(p1[j]) - np.int32(m1[j]))
                - np.int32(9) * (np.int32(p2[j]) - np.int32(m2[j]))
                + (np.int32(p3[j]) - np.int32(m3[j]))
            )
    energy = np.int64(0)
    for b0 in range(lo, hi, _CHUNK):
        e = min(hi, b0 + _CHUNK)
        gg = g[b0:e]
        for j in range(e - b0):
            v = np.int64(gg[j])
            energy += v * v
    mid = _grad_mid(h, w)
    top = _u8_pair_sum(g, lo + w, mid, w)
    bottom = _u8_pair_sum(g, mid, hi, w)
    unit = 3600.0 * 255.0 * 255.0  # 60^2 for the stencil, 255^2 for 8-bit intensity
    _grad_rows(row, float(top), float(bottom), lo, mid, hi, w, 2.0 * unit)
    row[S_GRAD_SQ] = energy / ((hi - lo) * unit)


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def _u8_pair_sum(g, start, stop, w):  # pragma: no cover - compiled
    """Exact sum of the rectified neighbour products of the int32 derivatives g[start:stop]."""
    prod = np.int64(0)
    for b0 in range(start, stop, _CHUNK):
        e = min(stop, b0 + _CHUNK)
        below = g[b0:e]
        above = g[b0 - w : e - w]
        for j in range(e - b0):
            ab = np.int64(above[j]) * np.int64(below[j])
            prod += max(ab, np.int64(0))  # the ON and OFF products: both signs equal
    return prod


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def _grad_mid(h, w):  # pragma: no cover - compiled
    """First flat index of the bottom half of the derivative pairs (indexed by their lower pixel)."""
    lo = GRAD_HALF * w
    rows = h - 2 * GRAD_HALF - 1  # rows of pairs: lower pixel at GRAD_HALF + 1 .. h - 1 - GRAD_HALF
    return lo + w + (rows // 2) * w


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def _grad_rows(row, top, bottom, lo, mid, hi, w, unit):  # pragma: no cover - compiled
    """S_GRAD and its halves from the two halves' sums (``unit``: the sums' scale per pair)."""
    n_top = mid - lo - w
    n_bottom = hi - mid
    row[S_GRAD] = (top + bottom) / ((n_top + n_bottom) * unit)
    row[S_TOP_GRAD] = top / (n_top * unit) if n_top > 0 else 0.0
    row[S_BOT_GRAD] = bottom / (n_bottom * unit)


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def _lamina_pass(img, prev, hist, head, coef, has_prev, gain):  # pragma: no cover - compiled
    """hist[head] = gain (img - prev) + sum_i coef[i] * hist[head - i], four lags per sweep.

    ``gain`` is 1 for a frame that follows its predecessor; ``1 / (k + 1)`` for each of the
    k + 1 steps across a filled gap of k frames (see ``avdm_frame``). ``x * 1.0f`` is exact.
    The image is done ``_CHUNK`` pixels at a time, every lag for one chunk before the next,
    so the output chunk stays in L1 while the lags stream past once (each pixel sees the
    same operations in the same order as lag by lag over the whole image: the same bits).
    With ``gain`` 1 the frame's change and the first four lags are one sweep
    (``(a - z) + (c1 q1 + ...)``: ``(a - z) * 1`` is ``a - z``), and the last one to three
    lags are one sweep (``((out + ca qa) + cb qb) + ...``, the additions in the same order):
    two to three sweeps over the chunk instead of five for m = 10, the same bits.
    """
    n = img.size
    lags = hist.shape[0]
    m = coef.shape[0] - 1
    cur = hist[head]
    now = img.reshape(n)
    before = prev.reshape(n)
    g = np.float32(gain)
    merged = has_prev and gain == 1.0 and m >= 4  # the change and lags 1-4 in one sweep
    for b0 in range(0, n, _CHUNK):
        e = min(n, b0 + _CHUNK)
        length = e - b0
        out = cur[b0:e]
        i = 1
        if merged:
            a = now[b0:e]
            z = before[b0:e]
            c1 = coef[1]
            c2 = coef[2]
            c3 = coef[3]
            c4 = coef[4]
            q1 = hist[(head - 1) % lags, b0:e]
            q2 = hist[(head - 2) % lags, b0:e]
            q3 = hist[(head - 3) % lags, b0:e]
            q4 = hist[(head - 4) % lags, b0:e]
            for p in range(length):
                out[p] = (a[p] - z[p]) + (c1 * q1[p] + c2 * q2[p] + c3 * q3[p] + c4 * q4[p])
            i = 5
        elif has_prev:
            a = now[b0:e]
            z = before[b0:e]
            for p in range(length):
                out[p] = (a[p] - z[p]) * g
        else:
            for p in range(length):
                out[p] = 0.0
        while i + 3 <= m:
            c1 = coef[i]
            c2 = coef[i + 1]
            c3 = coef[i + 2]
            c4 = coef[i + 3]
            q1 = hist[(head - i) % lags, b0:e]
            q2 = hist[(head - i - 1) % lags, b0:e]
            q3 = hist[(head - i - 2) % lags, b0:e]
            q4 = hist[(head - i - 3) % lags, b0:e]
            for p in range(length):
                out[p] += c1 * q1[p] + c2 * q2[p] + c3 * q3[p] + c4 * q4[p]
            i += 4
        rest = m - i + 1  # 0 to 3 lags left: one sweep
        if rest == 3:
            c1 = coef[i]
            c2 = coef[i + 1]
            c3 = coef[i + 2]
            q1 = hist[(head - i) % lags, b0:e]
            q2 = hist[(head - i - 1) % lags, b0:e]
            q3 = hist[(head - i - 2) % lags, b0:e]
            for p in range(length):
                out[p] = ((out[p] + c1 * q1[p]) + c2 * q2[p]) + c3 * q3[p]
        elif rest == 2:
            c1 = coef[i]
            c2 = coef[i + 1]
            q1 = hist[(head - i) % lags, b0:e]
            q2 = hist[(head - i - 1) % lags, b0:e]
            for p in range(length):
                out[p] = (out[p] + c1 * q1[p]) + c2 * q2[p]
        elif rest == 1:
            c1 = coef[i]
            q1 = hist[(head - i) % lags, b0:e]
            for p in range(length):
                out[p] += c1 * q1[p]


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def _correlator_pass(hist, head, delay, w, row):  # pragma: no cover - compiled
    """Mean ON+OFF correlations between row neighbours (the two arms of eq 6), their ON
    part, the cross-pathway products, and the arms over the top and bottom halves of the rows."""
    lags = hist.shape[0]
    cur = hist[head]
    old = hist[(head - delay) % lags]
    n = cur.shape[0] - w
    h = cur.shape[0] // w
    mid = ((h - 1) // 2) * w  # detectors are indexed by their upper pixel, rows 0 .. h-2
    sums = np.zeros((2, 4))  # per half: same-sign pref, null; cross-sign (both arms); ON x ON (both arms)
    lanes = np.zeros((4, LANES), np.float32)  # one allocation for the four lane sums
    ps = lanes[0]
    ns = lanes[1]
    xs = lanes[2]
    os_ = lanes[3]
    for half in range(2):
        start = 0 if half == 0 else mid
        stop = mid if half == 0 else n
        for b0 in range(start, stop, _CHUNK):
            e = min(stop, b0 + _CHUNK)
            up_old = old[b0:e]  # P(y, t - tau)
            down = cur[b0 + w : e + w]  # P(y+1, t)
            up = cur[b0:e]  # P(y, t)
            down_old = old[b0 + w : e + w]  # P(y+1, t - tau)
            m = e - b0
            full = m - m % LANES
            ps[:] = 0.0
            ns[:] = 0.0
            xs[:] = 0.0
            os_[:] = 0.0
            for j0 in range(0, full, LANES):
                for k in range(LANES):
                    j = j0 + k
                    a = up_old[j]
                    b = down[j]
                    c = up[j]
                    d = down_old[j]
                    x = a * b
                    z = c * d
                    ax = abs(x)
                    az = abs(z)
                    ps[k] += x + ax
                    ns[k] += z + az
                    xs[k] += (ax - x) + (az - z)
                    os_[k] += (a + abs(a)) * (b + abs(b)) + (c + abs(c)) * (d + abs(d))
            for j in range(full, m):
                a = up_old[j]
                b = down[j]
                c = up[j]
                d = down_old[j]
                x = a * b
                z = c * d
                ps[0] += x + abs(x)
                ns[0] += z + abs(z)
                xs[0] += (abs(x) - x) + (abs(z) - z)
                os_[0] += (a + abs(a)) * (b + abs(b)) + (c + abs(c)) * (d + abs(d))
            sums[half, 0] += _lane_sum(ps)
            sums[half, 1] += _lane_sum(ns)
            sums[half, 2] += _lane_sum(xs)
            sums[half, 3] += _lane_sum(os_)
    # (x + |x|) is twice the ON+OFF product, (|x| - x) twice the ON x OFF one, and
    # (a + |a|)(b + |b|) four times the ON x ON one; an ON and an OFF detector per pair.
    sums[:, 0] /= 4.0
    sums[:, 1] /= 4.0
    sums[:, 2] /= 4.0
    sums[:, 3] /= 8.0
    top = sums[0]
    bottom = sums[1]
    n_top = mid
    n_bottom = n - mid
    row[S_CORR_PREF] = (top[0] + bottom[0]) / n
    row[S_CORR_NULL] = (top[1] + bottom[1]) / n
    row[S_CROSS] = (top[2] + bottom[2]) / n
    row[S_ON] = (top[3] + bottom[3]) / n
    row[S_TOP_PREF] = top[0] / n_top if n_top > 0 else 0.0
    row[S_TOP_NULL] = top[1] / n_top if n_top > 0 else 0.0
    row[S_BOT_PREF] = bottom[0] / n_bottom
    row[S_BOT_NULL] = bottom[1] / n_bottom


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def avdm_frame(
    frame,
    scale,
    check_range,
    integer_texture,
    images,
    slot,
    hist,
    head,
    coef,
    delay,
    has_prev,
    scratch,
    binary,
    ring,
    ring_pos,
    n_ring,
    out,
    fill,
):  # pragma: no cover - compiled
    """Process one frame; returns a status code (``STATUS_*``).

    ``images[slot]`` receives this frame's intensities and ``images[1 - slot]`` must hold
    the previous frame's. On a non-OK status ``hist`` and ``ring`` are untouched and
    ``out[S_IMIN], out[S_IMAX]`` hold the offending extremes where known.
    ``ring[ring_pos]`` receives this frame's statistics (written in place: every early
    return comes before it); ``out`` the means over the first ``n_ring`` rows of the ring.

    ``fill`` > 0 (with ``has_prev``): that many frames were missed before this one. They are
    synthesised as the linear blend between the previous frame and this one and run through
    the lamina into ``hist[head], ..., hist[head + fill - 1]``; this frame goes to
    ``hist[head + fill]`` (the caller advances its head by ``fill + 1``). Each of the
    ``fill + 1`` steps sees the same change, ``(img - prev) / (fill + 1)``. The synthetic
    frames add no row to the ring: the window holds real frames only.
    """
    _intensity_pass(frame, scale, images[slot])
    return avdm_image(
        frame, check_range, integer_texture, images, slot, hist, head, coef, delay, has_prev, scratch, binary, ring,
        ring_pos, n_ring, out, fill,
    )  # fmt: skip


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def avdm_image(
    frame,
    check_range,
    integer_texture,
    images,
    slot,
    hist,
    head,
    coef,
    delay,
    has_prev,
    scratch,
    binary,
    ring,
    ring_pos,
    n_ring,
    out,
    fill,
):  # pragma: no cover - compiled
    """``avdm_frame`` after its intensity pass: ``images[slot]`` already holds this frame's
    intensities (the multiscale decoder pools straight into it); ``frame`` is read only for
    the exact 8-bit texture statistics (``integer_texture``)."""
    w = images.shape[2]
    img = images[slot]
    finite, lo, hi = _extremes(img)
    if not finite:
        return STATUS_NONFINITE
    if check_range and (lo < 0.0 or hi > 1.0):
        out[S_IMIN] = lo
        out[S_IMAX] = hi
        return STATUS_OUT_OF_RANGE
    row = ring[ring_pos]
    row[S_IMIN] = lo
    row[S_IMAX] = hi
    _boundary_pass(img, np.float32(0.5 * (lo + hi)), binary, row)
    if integer_texture:
        _grad_pass_u8(frame, scratch, row)
    else:
        _grad_pass_float(img, scratch, row)
    lags = hist.shape[0]
    steps = fill + 1 if has_prev else 1
    gain = 1.0 / steps
    for i in range(steps):
        _lamina_pass(img, images[1 - slot], hist, (head + i) % lags, coef, has_prev, gain)
    _correlator_pass(hist, (head + steps - 1) % lags, delay, w, row)
    for k in range(N_STATS):
        acc = 0.0
        for j in range(n_ring):
            acc += ring[j, k]
        out[k] = acc / n_ring
    return STATUS_OK


# ---------------------------------------------------------------------------------------
# The calibrated decoder's table lookup (see decoder.py for what the table means).
# ``tab[c, i]`` holds, for texture class c (0 smooth, 1 edges) and period node i:
# [number of speed nodes kept, sharpness, log q at each kept speed node ...].


@nb.njit(cache=True, nogil=True)
def _bracket(nodes, x):  # pragma: no cover - compiled
    n = nodes.shape[0]
    if n == 1 or x <= nodes[0]:
        return 0, 0, 0.0
    if x >= nodes[n - 1]:
        return n - 1, n - 1, 0.0
    i = np.searchsorted(nodes, x, side="right") - 1
    return i, i + 1, (x - nodes[i]) / (nodes[i + 1] - nodes[i])


@nb.njit(cache=True, nogil=True)
def _curve(tab, c, i, log_w, lq):  # pragma: no cover - compiled
    """log omega at log q on one node's monotone curve: proportional below its first node,
    saturating at its last (the fastest speed the fit saw for this period and texture)."""
    length = int(tab[c, i, 0])
    xs = tab[c, i, 2 : 2 + length]
    if lq <= xs[0]:
        return log_w[0] + (lq - xs[0])  # slow-motion regime: omega proportional to q
    if lq >= xs[length - 1]:
        # Beyond the table: where the curve flattens (the response saturates) extrapolating
        # its last slope turns a little excess q into absurd speeds (10^9 deg/s on a texture
        # transient); report the top of the calibrated range, the fastest we can tell apart.
        return log_w[length - 1]
    j = min(np.searchsorted(xs, lq, side="right") - 1, length - 2)
    slope = (log_w[j + 1] - log_w[j]) / (xs[j + 1] - xs[j])
    return log_w[j] + slope * (lq - xs[j])


@nb.njit(cache=True, nogil=True)
def calibrated_omega(lp, lq, sharpness, log_periods, log_w, tab, min_separation):  # pragma: no cover
    """omega from log period, log q and sharpness: both classes, blended by sharpness."""
    i, j, t = _bracket(log_periods, lp)
    ks = (1.0 - t) * tab[0, i, 1] + t * tab[0, j, 1]
    ke = (1.0 - t) * tab[1, i, 1] + t * tab[1, j, 1]
    if abs(ks - ke) < min_separation:
        wgt = 0.5
    else:
        wgt = min(1.0, max(0.0, (sharpness - ke) / (ks - ke)))
    smooth = (1.0 - t) * _curve(tab, 0, i, log_w, lq) + t * _curve(tab, 0, j, log_w, lq)
    edges = (1.0 - t) * _curve(tab, 1, i, log_w, lq) + t * _curve(tab, 1, j, log_w, lq)
    return np.exp(wgt * smooth + (1.0 - wgt) * edges)


# ---------------------------------------------------------------------------------------
# The tables' correction for natural textures (config.SaturationTable), packed flat as
# [n_s, n_k, n_q, sharpness nodes, kappa nodes, log q nodes, log ratio (n_s x n_k x n_q)];
# n_s = 0 (``EMPTY_SATURATION``) is no correction.

EMPTY_SATURATION = np.zeros(3)


def pack_saturation(sharpness_nodes, kappa_nodes, q_nodes_deg_s, log_ratio) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The flat array :func:`saturation_log_ratio` reads, from a ``SaturationTable``'s fields."""
    s = np.asarray(sharpness_nodes, np.float64)
    k = np.asarray(kappa_nodes, np.float64)
    q = np.log(np.asarray(q_nodes_deg_s, np.float64))
    r = np.asarray(log_ratio, np.float64)
    return np.concatenate(([s.size, k.size, q.size], s, k, q, r))


@nb.njit(cache=True, nogil=True)
def saturation_log_ratio(sharpness, kappa, lq, sat):  # pragma: no cover - compiled
    """``log(omega / omega_table)`` at (sharpness, kappa, log q): trilinear between the nodes,
    clamped to them; 0 for the empty correction or a coordinate that is not finite."""
    n_s = int(sat[0])
    if n_s == 0 or not (math.isfinite(sharpness) and math.isfinite(kappa) and math.isfinite(lq)):
        return 0.0
    n_k = int(sat[1])
    n_q = int(sat[2])
    at = 3
    i0, i1, ti = _bracket(sat[at : at + n_s], sharpness)
    at += n_s
    j0, j1, tj = _bracket(sat[at : at + n_k], kappa)
    at += n_k
    l0, l1, tl = _bracket(sat[at : at + n_q], lq)
    at += n_q
    acc = 0.0
    for i, wi in ((i0, 1.0 - ti), (i1, ti)):
        for j, wj in ((j0, 1.0 - tj), (j1, tj)):
            base = at + (i * n_k + j) * n_q
            acc += wi * wj * ((1.0 - tl) * sat[base + l0] + tl * sat[base + l1])
    return acc


@nb.njit(cache=True, nogil=True)
def saturation_factor(pref, null, cross, sharpness, lq, sat):  # pragma: no cover - compiled
    """What the calibrated decoder multiplies its table's omega by: ``exp`` of
    :func:`saturation_log_ratio` at the window's sharpness, its coherence
    ``kappa = (S - X) / (S + X)`` (``S = pref + null``, ``X = cross``) and log q; 1 for the
    empty correction. One function for ``CalibratedDecoder`` and its compiled twin alike."""
    if sat[0] == 0:
        return 1.0
    same = pref + null
    kappa = (same - cross) / (same + cross) if same + cross > 0.0 else math.nan
    return math.exp(saturation_log_ratio(sharpness, kappa, lq, sat))
