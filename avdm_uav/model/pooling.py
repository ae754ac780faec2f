"""The multiscale decoder's pyramid: box pooling and a binomial blur along the motion axis
(compiled).

``pool(frame, k, scale, out)`` averages each ``k x k`` block of pixels into one (what an eye
of ``k`` times the pitch with square pixels sees), then blurs the pooled image along the
motion axis with the binomial kernel ``[1, 2, 1] / 4`` ("valid": two rows fewer), so that
neighbouring pixels' receptive fields overlap whatever the camera's imaging model: with
square pixels (or point sampling) a sharp edge changes one pixel at a time and a neighbour
correlator, which needs both neighbours to change together, hardly sees it. Output float32
in [0, 1]. Sums run in float32 in a fixed order (exact for 8-bit pixels up to 16 x 16 blocks): the same
frame gives the same bits.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numpy.typing import NDArray

BLUR_ROWS = 2  # rows the blur's "valid" convolution takes off


@nb.njit(cache=True, nogil=True)
def pool_level(frame, k, scale, rows, out):  # pragma: no cover - compiled
    """rows[i] = the k x k block means of pooled row i (float32); out = rows blurred [1, 2, 1] / 4.
    For k = 1 the blur reads the pixels times ``scale`` straight from the frame as one flat
    loop (``rows`` is not written: one pass instead of two, the same bits; a frame that is not
    C-contiguous is copied first).

    A block's sum is its rows' column sums (each from zero, row by row), then those sums
    from zero, column by column, times ``scale / k^2``; for k = 2 and 4 that order is
    written out in one pass, for other k through a row of column sums."""
    h, w = out.shape
    zero = np.float32(0.0)
    if k == 1:  # the blur straight from the pixels: the same operations, without rows (left untouched)
        n = h * w
        flat = np.ascontiguousarray(frame).reshape((h + BLUR_ROWS) * w)  # a C-contiguous frame itself (a copy otherwise)
        a = flat[:n]
        b = flat[w : w + n]
        c = flat[2 * w : 2 * w + n]
        o = out.reshape(n)
        sc = np.float32(scale)
        q = np.float32(0.25)
        hf = np.float32(0.5)
        for p in range(n):  # one flat loop over the image (the rows three apart in the frame are w apart here)
            o[p] = q * (np.float32(a[p]) * sc) + hf * (np.float32(b[p]) * sc) + q * (np.float32(c[p]) * sc)
        return
    if k == 2:
        inv = np.float32(scale / 4)
        for i in range(h + BLUR_ROWS):
            a = frame[2 * i]
            b = frame[2 * i + 1]
            r = rows[i]
            for j in range(w):
                c0 = (zero + np.float32(a[2 * j])) + np.float32(b[2 * j])
                c1 = (zero + np.float32(a[2 * j + 1])) + np.float32(b[2 * j + 1])
                r[j] = ((zero + c0) + c1) * inv
    elif k == 4:
        inv = np.float32(scale / 16)
        for i in range(h + BLUR_ROWS):
            a = frame[4 * i]
            b = frame[4 * i + 1]
            c = frame[4 * i + 2]
            d = frame[4 * i + 3]
            r = rows[i]
            for j in range(w):
                acc = zero
                for m in range(4 * j, 4 * j + 4):
                    acc += (((zero + np.float32(a[m])) + np.float32(b[m])) + np.float32(c[m])) + np.float32(d[m])
                r[j] = acc * inv
    else:
        inv = np.float32(scale / (k * k))
        wk = w * k
        wide = np.zeros(wk, np.float32)
        for i in range(h + BLUR_ROWS):
            for j in range(wk):
                wide[j] = 0.0
            for a_row in range(i * k, i * k + k):
                src = frame[a_row]
                for j in range(wk):  # contiguous: vectorises
                    wide[j] += np.float32(src[j])
            r = rows[i]
            for j in range(w):
                acc = zero
                for m in range(k):
                    acc += wide[j * k + m]
                r[j] = acc * inv
    _blur(rows, out)


@nb.njit(cache=True, nogil=True)
def _blur(rows, out):  # pragma: no cover - compiled
    """out = rows blurred [1, 2, 1] / 4 along the motion axis ("valid": two rows fewer)."""
    h, w = out.shape
    q = np.float32(0.25)
    hf = np.float32(0.5)
    n = h * w
    flat = rows.reshape((h + BLUR_ROWS) * w)
    r0 = flat[:n]
    r1 = flat[w : w + n]
    r2 = flat[2 * w : 2 * w + n]
    o = out.reshape(n)
    for p in range(n):  # the blur over the whole image as one flat loop (rows and out are contiguous)
        o[p] = q * r0[p] + hf * r1[p] + q * r2[p]


@nb.njit(cache=True, nogil=True)
def pool_level_sums(frame, k, scale, rows, out, sums, finer):  # pragma: no cover - compiled
    """``pool_level`` that also leaves each block's sum of stored values (before ``scale``)
    in ``sums`` (float32, the shape of ``rows``), for k = 2 from the frame, or for any k from
    ``finer``, the sums of level ``k / 2`` (a block's sum: its four sub-blocks' sums).
    For frames of integers only (uint8, uint16, blocks up to 16 x 16): every partial sum is
    then an integer below 2^24, exact in float32 in any order, so the block sums and the
    pooled rows ``sum * (scale / k^2)`` are those of ``pool_level``, bit for bit, at a
    quarter of the reads (a level from the finer level's sums instead of the frame)."""
    h, w = out.shape
    zero = np.float32(0.0)
    inv = np.float32(scale / (k * k))
    if finer.shape[0] == 0:  # k = 2, from the frame: pool_level's sums in its order
        for i in range(h + BLUR_ROWS):
            a = frame[2 * i]
            b = frame[2 * i + 1]
            r = rows[i]
            t = sums[i]
            for j in range(w):
                c0 = (zero + np.float32(a[2 * j])) + np.float32(b[2 * j])
                c1 = (zero + np.float32(a[2 * j + 1])) + np.float32(b[2 * j + 1])
                v = (zero + c0) + c1
                t[j] = v
                r[j] = v * inv
    else:
        for i in range(h + BLUR_ROWS):
            a = finer[2 * i]
            b = finer[2 * i + 1]
            r = rows[i]
            t = sums[i]
            for j in range(w):
                v = (a[2 * j] + a[2 * j + 1]) + (b[2 * j] + b[2 * j + 1])
                t[j] = v
                r[j] = v * inv
    _blur(rows, out)


@nb.njit(cache=True, nogil=True)
def _pool_levels(frame, factors, scale, rows_flat, out_flat, shapes, rows_at, out_at):  # pragma: no cover - compiled
    """``pool_level`` for every level in one call: level i is ``factors[i]``, its buffers the
    slices ``rows_flat[rows_at[i]:]`` and ``out_flat[out_at[i]:]`` of shape ``shapes[i]``."""
    for i in range(factors.shape[0]):
        h = shapes[i, 0]
        w = shapes[i, 1]
        rows = rows_flat[rows_at[i] : rows_at[i] + (h + BLUR_ROWS) * w].reshape(h + BLUR_ROWS, w)
        out = out_flat[out_at[i] : out_at[i] + h * w].reshape(h, w)
        pool_level(frame, factors[i], scale, rows, out)


def pooled_shape(shape: tuple[int, int], k: int) -> tuple[int, int]:
    """The shape of a frame of ``shape`` pooled by ``k`` (whole blocks only) and blurred."""
    return shape[0] // k - BLUR_ROWS, shape[1] // k


class Pyramid:
    """One level: ``level.pool(frame, scale)`` -> the pooled, blurred frame (a reused buffer)."""

    def __init__(self, shape: tuple[int, int], k: int) -> None:
        self.k = k
        self.shape = pooled_shape(shape, k)
        self._rows = np.zeros((self.shape[0] + BLUR_ROWS, self.shape[1]), np.float32)
        self._out = np.zeros(self.shape, np.float32)

    @property
    def nbytes(self) -> int:
        return self._rows.nbytes + self._out.nbytes

    def pool(self, frame: NDArray, scale: float) -> NDArray[np.float32]:
        """``frame`` (rows, cols) of stored values times ``scale`` -> intensities in [0, 1]."""
        pool_level(frame, self.k, scale, self._rows, self._out)
        return self._out


class Pyramids:
    """Every level at once: ``levels.pool(frame, scale)`` -> the pooled, blurred frames of
    ``factors`` (reused buffers, the same bits as ``Pyramid.pool`` level by level), in one
    compiled call."""

    def __init__(self, shape: tuple[int, int], factors: tuple[int, ...]) -> None:
        self.factors = tuple(factors)
        self.shapes = [pooled_shape(shape, k) for k in self.factors]
        sizes_out = [h * w for h, w in self.shapes]
        sizes_rows = [(h + BLUR_ROWS) * w for h, w in self.shapes]
        self._factors = np.asarray(self.factors, np.int64)
        self._shapes = np.asarray(self.shapes, np.int64).reshape(len(self.factors), 2)
        self._out_at = np.concatenate(([0], np.cumsum(sizes_out)[:-1])).astype(np.int64)
        self._rows_at = np.concatenate(([0], np.cumsum(sizes_rows)[:-1])).astype(np.int64)
        self._rows = np.zeros(sum(sizes_rows), np.float32)
        self._out = np.zeros(sum(sizes_out), np.float32)
        self.outputs = [
            self._out[a : a + n].reshape(s) for a, n, s in zip(self._out_at.tolist(), sizes_out, self.shapes, strict=True)
        ]
        self.rows = [  # each level's pooled rows before the blur (scratch for pool_level)
            self._rows[a : a + n].reshape(h + BLUR_ROWS, w)
            for a, n, (h, w) in zip(self._rows_at.tolist(), sizes_rows, self.shapes, strict=True)
        ]

    @property
    def nbytes(self) -> int:
        return self._rows.nbytes + self._out.nbytes

    def pool(self, frame: NDArray, scale: float) -> list[NDArray[np.float32]]:
        """``frame`` (rows, cols) of stored values times ``scale`` -> each level's intensities in [0, 1]."""
        _pool_levels(frame, self._factors, scale, self._rows, self._out, self._shapes, self._rows_at, self._out_at)
        return self.outputs
