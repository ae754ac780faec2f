"""JSON-safe copies of the project's data: NaN and inf become null (JSON has none), numpy
scalars and arrays become Python numbers and lists, enums their values, bytes text (or a list
of byte values when they are not text). One helper for flight logs, summaries and replays."""

from __future__ import annotations

import enum
import math
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["finite_or_none", "json_safe"]


def finite_or_none(x: float | None) -> float | None:
    """``x`` as a float, or None where it is None, NaN or infinite."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def json_safe(value: Any) -> Any:
    """A copy of ``value`` that ``json.dumps(..., allow_nan=False)`` writes; floats keep every bit."""
    if value is None or isinstance(value, bool):
        return value
    if isinstance(value, str):
        return str(value)  # a StrEnum becomes its plain value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return finite_or_none(value)
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        return json_safe(value.item())
    if isinstance(value, bytes | bytearray | memoryview):
        raw = bytes(value).rstrip(b"\0")  # MAVLink char[] fields are NUL padded
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError:
            return list(bytes(value))
        return text if text.isprintable() else list(bytes(value))
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple | set | frozenset):
        return [json_safe(v) for v in value]
    if isinstance(value, enum.Enum):
        return json_safe(value.value)
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    return str(value)
