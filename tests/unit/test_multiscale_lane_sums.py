"""The vectorised lane sums of the texture layer (``kernels._square_lanes``, ``_pair_lanes``,
written for the multiscale decoder's speed) give the same bits as the loop they replaced: lane
``k`` of a chunk adds ``f(x[j0 + k])`` for ``j0 = 0, LANES, 2 LANES, ...`` in order, then the
last ``m % LANES`` elements go to lane 0. The reference below is that loop as it stood,
compiled with the kernels' own flags, on chunks of every length class (shorter than a row,
whole groups of ``_ROWS`` rows, leftover rows, leftover elements) and values across many
magnitudes, signs included."""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest

from avdm_uav.model import kernels as K


@nb.njit(fastmath=K._FASTMATH, nogil=True)
def _square_reference(g, acc):  # pragma: no cover - compiled
    m = g.size
    full = m - m % K.LANES
    acc[:] = 0.0
    for j0 in range(0, full, K.LANES):
        for k in range(K.LANES):
            v = g[j0 + k]
            acc[k] += v * v
    for j in range(full, m):
        v = g[j]
        acc[0] += v * v


@nb.njit(fastmath=K._FASTMATH, nogil=True)
def _pair_reference(above, below, acc):  # pragma: no cover - compiled
    m = below.size
    full = m - m % K.LANES
    acc[:] = 0.0
    for j0 in range(0, full, K.LANES):
        for k in range(K.LANES):
            ab = above[j0 + k] * below[j0 + k]
            acc[k] += ab + abs(ab)
    for j in range(full, m):
        ab = above[j] * below[j]
        acc[0] += ab + abs(ab)


LENGTHS = (0, 1, 15, 16, 17, 63, 64, 65, 100, 1023, 1024)  # up to one chunk (kernels._CHUNK)


def _values(rng: np.random.Generator, n: int) -> np.ndarray:
    return (rng.standard_normal(n) * 10.0 ** rng.uniform(-6, 3, n)).astype(np.float32)


@pytest.mark.parametrize("n", LENGTHS)
def test_that_the_vectorised_lane_sums_give_the_bits_of_the_loop_they_replaced(n: int) -> None:
    rng = np.random.default_rng(n)
    for _ in range(5):
        g, h = _values(rng, n), _values(rng, n)
        got, want = np.full(K.LANES, np.nan, np.float32), np.full(K.LANES, np.nan, np.float32)
        K._square_lanes(g, got)
        _square_reference(g, want)
        assert got.view(np.int32).tolist() == want.view(np.int32).tolist()
        assert np.any(got != 0.0) or n == 0  # something was summed: the check is not of zeros
        K._pair_lanes(g, h, got)
        _pair_reference(g, h, want)
        assert got.view(np.int32).tolist() == want.view(np.int32).tolist()


def test_that_the_texture_pass_sums_its_energy_by_the_reference_lanes() -> None:
    """The float texture pass's S_GRAD_SQ on one frame: its chunks' reference lane sums."""
    rng = np.random.default_rng(7)
    img = np.clip(0.5 + 0.2 * rng.standard_normal((64, 61)), 0.0, 1.0).astype(np.float32)
    h, w = img.shape
    row = np.zeros(K.N_STATS)
    g = np.zeros(h * w, np.float32)
    K._grad_pass_float(img, g, row)  # leaves the derivative in g
    lo, hi = K.GRAD_HALF * w, h * w - K.GRAD_HALF * w
    acc = np.zeros(K.LANES, np.float32)
    energy = 0.0
    for b0 in range(lo, hi, K._CHUNK):
        _square_reference(g[b0 : min(hi, b0 + K._CHUNK)], acc)
        energy += float(K._lane_sum(acc))
    assert hi - lo > K._CHUNK  # more than one chunk
    assert row[K.S_GRAD_SQ] == energy / ((hi - lo) * 3600.0)
