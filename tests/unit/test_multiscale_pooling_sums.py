"""Pooling a frame of integers from the finer level's block sums (``pooling.pool_level_sums``,
the multiscale decoder's steady path) gives the bits of pooling it from the frame
(``pooling.pool_level``): uint8 and uint16 frames, shapes whose last rows and columns fall
outside the coarser blocks, random pixels and every pixel at the dtype's maximum (the largest
sums: 16 x 65535 for a 4 x 4 block, still exact in float32)."""

from __future__ import annotations

import numpy as np
import pytest

from avdm_uav.model.pooling import BLUR_ROWS, _blur, pool_level, pool_level_sums, pooled_shape


def _pooled(frame: np.ndarray, k: int, scale: float) -> tuple[np.ndarray, np.ndarray]:
    h, w = pooled_shape(frame.shape, k)
    rows, out = np.zeros((h + BLUR_ROWS, w), np.float32), np.zeros((h, w), np.float32)
    pool_level(frame, k, scale, rows, out)
    return rows, out


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("shape", [(66, 60), (66, 61), (67, 63), (240, 320), (40, 8)])
def test_that_levels_pooled_from_the_finer_sums_have_the_bits_of_levels_pooled_from_the_frame(
    dtype: type, shape: tuple[int, int]
) -> None:
    top = np.iinfo(dtype).max
    scale = 1.0 / top
    rng = np.random.default_rng(shape[0] * shape[1])
    for frame in (rng.integers(0, top + 1, shape).astype(dtype), np.full(shape, top, dtype)):
        finer = np.zeros((0, 1), np.float32)
        for k in (2, 4, 8):
            h, w = pooled_shape(shape, k)
            if h < 1 or w < 1:
                break
            rows, out, sums = (
                np.zeros((h + BLUR_ROWS, w), np.float32),
                np.zeros((h, w), np.float32),
                np.zeros((h + BLUR_ROWS, w), np.float32),
            )
            pool_level_sums(frame, k, scale, rows, out, sums, finer if k > 2 else np.zeros((0, w), np.float32))
            want_rows, want_out = _pooled(frame, k, scale)
            assert rows.view(np.int32).tolist() == want_rows.view(np.int32).tolist(), (k, shape)
            assert out.view(np.int32).tolist() == want_out.view(np.int32).tolist(), (k, shape)
            block = frame[: (h + BLUR_ROWS) * k, : w * k].reshape(h + BLUR_ROWS, k, w, k).sum(axis=(1, 3))
            assert (sums == block).all()  # the exact integer sums of the blocks
            finer = sums


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32, np.float64])
def test_that_the_finest_level_blurred_straight_from_the_frame_has_the_bits_of_the_two_passes(dtype: type) -> None:
    """k = 1 blurs the pixels times ``scale`` in one pass: the same bits as the pixels times
    ``scale`` into float32 rows, then ``pooling._blur`` (the pass it replaced), for every dtype
    and for a frame that is a strided view."""
    rng = np.random.default_rng(7)
    integer = np.issubdtype(dtype, np.integer)
    top = np.iinfo(dtype).max if integer else 1.0
    scale = 1.0 / top if integer else 1.0
    whole = rng.integers(0, top + 1, (66, 122)).astype(dtype) if integer else rng.random((66, 122)).astype(dtype)
    for frame in (whole[:, :61], whole[:, ::2]):  # contiguous rows, and every second column
        h, w = pooled_shape(frame.shape, 1)
        rows, out = _pooled(frame, 1, scale)
        want_rows = (frame.astype(np.float32) * np.float32(scale)).astype(np.float32)
        want = np.zeros((h, w), np.float32)
        _blur(want_rows, want)
        assert out.view(np.int32).tolist() == want.view(np.int32).tolist()
        assert not rows.any()  # the rows are not written for k = 1
