"""Compiled per-frame kernels of the AVDM (the only module that imports numba).

One call of :func:`avdm_frame` does all per-pixel work of one frame:

1. the intensity image (float32) with its sum and sum of squares; a NaN or inf anywhere
   makes the sum non-finite, which is how bad pixels are caught without a per-pixel branch;
2. its extremes, for the Michelson contrast (eq 2);
3. the texture along the motion axis: boundaries of the midpoint binarisation, and the
   seven-point spatial derivative with the rectified product of neighbouring derivatives
   and their energy (the calibrated decoder's normaliser and sharpness, see ``decoder.py``);
4. the lamina with the persistence term, ``P(t) = I(t) - I(t-1) + sum_i p_i P(t-i)``
   (eq 3-4), into a ring ``hist[L, H*W]`` holding one image per lag;
5. the ON/OFF correlators between row neighbours (eq 5-6), returned as their two arms.

Every pass walks the image as one flat array (the pixel below ``p`` is ``p + w``), so the
loops are long and vectorise even for narrow frames.

Every inner loop is written so LLVM vectorises it: no per-element branches, the ON/OFF
rectified product ``max(a,0) max(b,0) + min(a,0) min(b,0)`` computed as
``(ab + |ab|) / 2`` (the two are equal), and extremes taken on the integer bit patterns
of non-negative float32 values, whose order is the same as the values'. ``fastmath``
allows reassociation and contraction only (never ``nnan``); results are identical from run
to run on one machine.

State lives in arrays owned by the caller; on any non-OK status the state is untouched.
"""

from __future__ import annotations

import numba as nb
import numpy as np

_FASTMATH = {"reassoc", "contract", "nsz"}

# Status codes returned by avdm_frame.
STATUS_OK = 0
STATUS_NONFINITE = 1
STATUS_OUT_OF_RANGE = 2

# Columns of the per-frame statistics row (and of the window aggregate ``out``).
S_IMIN = 0  # lowest intensity in the frame, [0, 1]
S_IMAX = 1  # highest intensity, [0, 1]
S_MEAN = 2  # mean intensity
S_STD = 3  # standard deviation of intensity
S_BOUNDARIES = 4  # binarised boundaries per line along the motion axis
S_CORR_PREF = 5  # mean of P(y,t-d) P(y+1,t) over ON and OFF detectors: preferred arm
S_CORR_NULL = 6  # mean of P(y,t) P(y+1,t-d) over ON and OFF detectors: null arm
S_GRAD = 7  # mean of g(y) g(y+1) over ON and OFF, g the spatial derivative per pixel
S_GRAD_SQ = 8  # mean of g(y)^2
N_STATS = 9

# Extra columns of ``out`` beyond the window means of the statistics.
O_WIN_IMIN = N_STATS  # lowest intensity over the window
O_WIN_IMAX = N_STATS + 1  # highest intensity over the window
N_OUT = N_STATS + 2

# The spatial derivative along the motion axis is the seven-point central difference
# (45 d1 - 9 d2 + d3) / 60 with dk = I(y+k) - I(y-k), exact for polynomials to degree 6.
GRAD_HALF = 3
MIN_ROWS = 2 * GRAD_HALF + 2  # rows needed for one pair of derivatives


_CHUNK = 1024  # float32 partial sums over this many elements, then float64

# A note on the loops: every inner loop runs over 1-D slices indexed from zero
# (``a = x[b0:e]; for j in range(e - b0): a[j]``). Indexing one array at two offsets
# (``x[p]``, ``x[p + w]``) or looping from a non-zero start keeps LLVM from vectorising;
# slicing first makes the same arithmetic three to five times faster.


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def _intensity_pass(frame, scale, img):  # pragma: no cover - compiled
    """img = frame * scale as float32; returns (sum, sum of squares) in float64."""
    n = frame.size
    src = frame.reshape(n)
    dst = img.reshape(n)
    sc = np.float32(scale)
    total = 0.0
    total_sq = 0.0
    for b0 in range(0, n, _CHUNK):
        e = min(n, b0 + _CHUNK)
        a = src[b0:e]
        o = dst[b0:e]
        s = np.float32(0.0)
        ss = np.float32(0.0)
        for j in range(e - b0):
            v = np.float32(a[j]) * sc
            o[j] = v
            s += v
            ss += v * v
        total += s
        total_sq += ss
    return total, total_sq


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def _extremes(img):  # pragma: no cover - compiled
    """(min, max) of a finite float32 image, via the integer order of non-negative floats."""
    bits = img.reshape(img.size).view(np.int32)
    lo = np.int32(2**31 - 1)
    hi = np.int32(-(2**31))
    for i in range(bits.size):
        v = bits[i]
        lo = min(lo, v)
        hi = max(hi, v)
    if lo >= 0:
        pair = np.empty(2, np.int32)
        pair[0] = lo
        pair[1] = hi
        f = pair.view(np.float32)
        return f[0], f[1]
    flat = img.reshape(img.size)  # a negative value somewhere: the slow, exact way
    a = np.float32(np.inf)
    b = np.float32(-np.inf)
    for i in range(flat.size):
        a = min(a, flat[i])
        b = max(b, flat[i])
    return a, b


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def _texture_pass(img, thr, grad, row):  # pragma: no cover - compiled
    """Boundaries per line, and the spatial derivative's neighbour product and energy.

    The image is walked as one flat array: the pixel below ``p`` is ``p + w``, so the
    boundaries are ``b[p] != b[p - w]`` and the derivative is a stencil at offsets ``k w``.
    ``grad`` is scratch of the image's size.
    """
    h, w = img.shape
    n = h * w
    f = img.reshape(n)
    one = np.float32(1.0)
    zero = np.float32(0.0)
    count = 0.0
    for b0 in range(w, n, _CHUNK):
        e = min(n, b0 + _CHUNK)
        below = f[b0:e]
        above = f[b0 - w : e - w]
        k = np.float32(0.0)  # exact: a whole number below 2^24
        for j in range(e - b0):
            a = one if below[j] >= thr else zero
            b = one if above[j] >= thr else zero
            k += abs(a - b)
        count += k
    row[S_BOUNDARIES] = count / w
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
        acc = np.float32(0.0)
        for j in range(e - b0):
            v = c45 * (p1[j] - m1[j]) - c9 * (p2[j] - m2[j]) + (p3[j] - m3[j])
            g[j] = v
            acc += v * v
        energy += acc
    prod = 0.0
    for b0 in range(lo + w, hi, _CHUNK):
        e = min(hi, b0 + _CHUNK)
        below = grad[b0:e]
        above = grad[b0 - w : e - w]
        acc = np.float32(0.0)
        for j in range(e - b0):
            ab = above[j] * below[j]
            acc += ab + abs(ab)
        prod += acc
    pairs = hi - lo - w
    # (ab + |ab|) is twice the rectified product; /2 more for the ON and OFF halves; 60^2
    # undoes the stencil's denominator.
    row[S_GRAD] = prod / (4.0 * pairs * 3600.0)
    row[S_GRAD_SQ] = energy / ((hi - lo) * 3600.0)


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def _lamina_pass(img, prev, hist, head, coef, has_prev):  # pragma: no cover - compiled
    """hist[head] = img - prev + sum_i coef[i] * hist[head - i], four lags per sweep."""
    n = img.size
    lags = hist.shape[0]
    m = coef.shape[0] - 1
    cur = hist[head]
    now = img.reshape(n)
    before = prev.reshape(n)
    if has_prev:
        for p in range(n):
            cur[p] = now[p] - before[p]
    else:
        for p in range(n):
            cur[p] = 0.0
    i = 1
    while i + 3 <= m:
        c1 = coef[i]
        c2 = coef[i + 1]
        c3 = coef[i + 2]
        c4 = coef[i + 3]
        q1 = hist[(head - i) % lags]
        q2 = hist[(head - i - 1) % lags]
        q3 = hist[(head - i - 2) % lags]
        q4 = hist[(head - i - 3) % lags]
        for p in range(n):
            cur[p] += c1 * q1[p] + c2 * q2[p] + c3 * q3[p] + c4 * q4[p]
        i += 4
    while i <= m:
        ci = coef[i]
        q = hist[(head - i) % lags]
        for p in range(n):
            cur[p] += ci * q[p]
        i += 1


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def _correlator_pass(hist, head, delay, w, row):  # pragma: no cover - compiled
    """Mean ON+OFF correlations between row neighbours: the two arms of eq 6."""
    lags = hist.shape[0]
    cur = hist[head]
    old = hist[(head - delay) % lags]
    n = cur.shape[0] - w
    pref = 0.0
    null = 0.0
    for b0 in range(0, n, _CHUNK):
        e = min(n, b0 + _CHUNK)
        up_old = old[b0:e]  # P(y, t - tau)
        down = cur[b0 + w : e + w]  # P(y+1, t)
        up = cur[b0:e]  # P(y, t)
        down_old = old[b0 + w : e + w]  # P(y+1, t - tau)
        ps = np.float32(0.0)
        ns = np.float32(0.0)
        for j in range(e - b0):
            x = up_old[j] * down[j]
            z = up[j] * down_old[j]
            ps += x + abs(x)
            ns += z + abs(z)
        pref += ps
        null += ns
    # (x + |x|) is twice the ON+OFF product; an ON and an OFF detector per pair.
    detectors = 2.0 * n
    row[S_CORR_PREF] = pref / (2.0 * detectors)
    row[S_CORR_NULL] = null / (2.0 * detectors)


@nb.njit(cache=True, fastmath=_FASTMATH, nogil=True)
def avdm_frame(
    frame, scale, check_range, images, slot, hist, head, coef, delay, has_prev, scratch, ring, ring_pos, n_ring, out
):  # pragma: no cover - compiled
    """Process one frame; returns a status code (``STATUS_*``).

    ``images[slot]`` receives this frame's intensities and ``images[1 - slot]`` must hold
    the previous frame's. On a non-OK status ``hist`` and ``ring`` are untouched and
    ``out[S_IMIN], out[S_IMAX]`` hold the offending extremes where known.
    ``ring[ring_pos]`` receives this frame's statistics; ``out`` the means over the first
    ``n_ring`` rows of the ring plus the window's intensity extremes.
    """
    h, w = frame.shape
    img = images[slot]
    total, total_sq = _intensity_pass(frame, scale, img)
    if not np.isfinite(total) or not np.isfinite(total_sq):
        return STATUS_NONFINITE
    lo, hi = _extremes(img)
    if check_range and (lo < 0.0 or hi > 1.0):
        out[S_IMIN] = lo
        out[S_IMAX] = hi
        return STATUS_OUT_OF_RANGE
    tmp = np.empty(N_STATS)
    n = h * w
    mean = total / n
    var = total_sq / n - mean * mean
    tmp[S_IMIN] = lo
    tmp[S_IMAX] = hi
    tmp[S_MEAN] = mean
    tmp[S_STD] = np.sqrt(var) if var > 0.0 else 0.0
    _texture_pass(img, np.float32(0.5 * (lo + hi)), scratch, tmp)
    _lamina_pass(img, images[1 - slot], hist, head, coef, has_prev)
    _correlator_pass(hist, head, delay, w, tmp)
    row = ring[ring_pos]
    for k in range(N_STATS):
        row[k] = tmp[k]
    for k in range(N_STATS):
        acc = 0.0
        for j in range(n_ring):
            acc += ring[j, k]
        out[k] = acc / n_ring
    wlo = np.inf
    whi = -np.inf
    for j in range(n_ring):
        wlo = min(wlo, ring[j, S_IMIN])
        whi = max(whi, ring[j, S_IMAX])
    out[O_WIN_IMIN] = wlo
    out[O_WIN_IMAX] = whi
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
    """log omega at log q on one node's monotone curve; linear in log-log beyond its ends."""
    length = int(tab[c, i, 0])
    xs = tab[c, i, 2 : 2 + length]
    if lq <= xs[0]:
        return log_w[0] + (lq - xs[0])  # slow-motion regime: omega proportional to q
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
