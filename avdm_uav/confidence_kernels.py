"""The compiled part of the companion's texture test (``avdm_uav.confidence``): the frame-to-
frame correlation along the motion axis at the whole-row shift that correlates best.

Strict IEEE arithmetic in source order (no fastmath), sums in float64: the same frames give
the same bits in any process, whether just compiled or loaded from numba's cache."""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True)
def best_shift_correlation(new: np.ndarray, old: np.ndarray, margin: int) -> float:
    """The mean product of ``new`` and ``old`` (float32, (rows, cols), cols >= 2) moved ``k``
    whole rows toward increasing row index (``old[r - k]`` onto row ``r``), over the rows where
    they overlap, at the ``k`` in ``-margin .. margin`` that correlates best: chosen on the even
    columns and read on the odd ones, and the other way round, the two averaged (the choice
    adds no bias: white noise reads 0 within its sampling spread)."""
    rows, cols = new.shape
    n_shift = 2 * margin + 1
    acc = np.zeros((n_shift, cols))  # per shift and column: the sum over the overlapping rows
    for j in range(n_shift):
        k = j - margin
        row = acc[j]
        for r in range(max(0, k), min(rows, rows + k)):
            a = new[r]
            b = old[r - k]
            for c in range(cols):  # contiguous: vectorises
                row[c] += float(a[c]) * float(b[c])
    even = np.empty(n_shift)
    odd = np.empty(n_shift)
    n_even = (cols + 1) // 2
    n_odd = cols // 2
    for j in range(n_shift):
        se = 0.0
        so = 0.0
        for c in range(0, cols, 2):
            se += acc[j, c]
        for c in range(1, cols, 2):
            so += acc[j, c]
        n = max(rows - abs(j - margin), 1)
        even[j] = se / (n * n_even)
        odd[j] = so / (n * n_odd)
    return 0.5 * (odd[np.argmax(even)] + even[np.argmax(odd)])
