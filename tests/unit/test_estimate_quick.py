"""``estimate.quick_estimate`` (the detectors' fast way to build an Estimate) gives the very
Estimate the dataclass constructor gives: the same class, the same fields bit for bit, frozen,
equal and hashed alike, and usable by ``dataclasses.replace`` / ``asdict``."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from avdm_uav.model.estimate import Estimate, Invalid, quick_estimate

CASES = [
    (212.5, True, None, 0.61, 23.9, 0.0012, 1.25, 17, 0.83),
    (math.nan, False, Invalid.LOW_CONTRAST, 0.004, math.nan, -0.0, None, 0, 0.0),
    (-0.0, True, None, math.inf, 1e-300, 5e-324, -3.5, 2**40, math.nan),
]


def _bits(e: Estimate) -> list[object]:
    return [np.float64(v).view(np.uint64) if isinstance(v, float) else v for v in dataclasses.astuple(e)]


@pytest.mark.parametrize("args", CASES)
def test_that_a_quick_estimate_is_the_constructors_estimate(args: tuple) -> None:  # type: ignore[type-arg]
    quick = quick_estimate(*args)
    slow = Estimate(*args[:8], confidence=args[8])
    assert type(quick) is Estimate
    assert _bits(quick) == _bits(slow)
    assert [f.name for f in dataclasses.fields(quick)] == [f.name for f in dataclasses.fields(slow)]
    if all(v == v for v in dataclasses.astuple(slow)):  # NaN is not equal to itself
        assert quick == slow and hash(quick) == hash(slow)
    with pytest.raises(dataclasses.FrozenInstanceError):
        quick.valid = not quick.valid  # type: ignore[misc]
    moved = dataclasses.replace(quick, roi_row_offset=3)
    assert moved.roi_row_offset == 3 and _bits(dataclasses.replace(moved, roi_row_offset=0)) == _bits(slow)
    assert dataclasses.asdict(quick).keys() == dataclasses.asdict(slow).keys()


def test_that_estimate_invalid_is_built_the_same_way() -> None:
    e = Estimate.invalid(Invalid.GAP, 9, 0.5, contrast=0.3)
    want = Estimate(math.nan, False, Invalid.GAP, 0.3, math.nan, math.nan, 0.5, 9, confidence=0.0)
    assert type(e) is Estimate and _bits(e) == _bits(want)
