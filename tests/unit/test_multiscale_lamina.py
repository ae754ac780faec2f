"""The lamina pass (``kernels._lamina_pass``, eq 3-4) in fewer sweeps (written for the
multiscale decoder's speed: with gain 1 the frame's change and the first four lags in one
sweep, the last one to three lags in one) gives the same bits as the pass it replaced: every
lag added in the same order. The reference below is that pass as it stood, compiled with the
kernels' own flags, on every persistence length from 1 to 12 lags, gains 1 and 1/3 (a
bridged gap), with and without a previous frame, images shorter and longer than a chunk."""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest

from avdm_uav.model import kernels as K


@nb.njit(fastmath=K._FASTMATH, nogil=True)
def _lamina_reference(img, prev, hist, head, coef, has_prev, gain):  # pragma: no cover - compiled
    n = img.size
    lags = hist.shape[0]
    m = coef.shape[0] - 1
    cur = hist[head]
    now = img.reshape(n)
    before = prev.reshape(n)
    g = np.float32(gain)
    for b0 in range(0, n, K._CHUNK):
        e = min(n, b0 + K._CHUNK)
        length = e - b0
        out = cur[b0:e]
        if has_prev:
            a = now[b0:e]
            z = before[b0:e]
            for p in range(length):
                out[p] = (a[p] - z[p]) * g
        else:
            for p in range(length):
                out[p] = 0.0
        i = 1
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
        while i <= m:
            ci = coef[i]
            q = hist[(head - i) % lags, b0:e]
            for p in range(length):
                out[p] += ci * q[p]
            i += 1


@pytest.mark.parametrize(
    "shape", [(9, 7), (64, 60), (31, 70)]
)  # 63, 3840 and 2170 pixels: within one chunk, several, a partial last
def test_that_the_lamina_in_fewer_sweeps_gives_the_same_bits(shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(sum(shape))
    checked = 0
    for m in range(1, 13):
        coef = np.zeros(m + 1, np.float32)
        coef[1:] = 1.0 / (1.0 + np.exp(np.arange(1, m + 1)))  # eq 4, mu = 1
        lags = m + 1
        for gain in (1.0, 1.0 / 3.0):
            for has_prev in (True, False):
                img = rng.random(shape, dtype=np.float32)
                prev = rng.random(shape, dtype=np.float32)
                # lags of every magnitude and both signs, so a changed rounding would show
                hist = (rng.standard_normal((lags, shape[0] * shape[1])) * 10.0 ** rng.uniform(-6, 1, (lags, 1))).astype(
                    np.float32
                )
                head = int(rng.integers(lags))
                want, got = hist.copy(), hist.copy()
                _lamina_reference(img, prev, want, head, coef, has_prev, gain)
                K._lamina_pass(img, prev, got, head, coef, has_prev, gain)
                assert np.array_equal(want.view(np.uint32), got.view(np.uint32)), (m, gain, has_prev)
                checked += 1
    assert checked == 12 * 2 * 2
