"""What keeps a flight log from stopping or swamping the flight: a per-second budget for the
recorded telemetry (a flood of MAVLink packets must not grow a log without bound), and the
one-line description of a write that failed (the log stops, the flight goes on).

Used by the tlog writer (``mavwire.TlogWriter``) and the MCAP recorder
(``avdm_uav.flightlog_process``) for the MAVLink they record; the flight's own records
(frames, estimates, commands, events) never pass through it. Pure: the caller gives the
record's time, so a lockstep simulation is capped per second of its own clock, a real flight
per wall second.

Two limits per whole second of record time (a fixed window: a burst across a second's edge
may get up to twice the budget, never more): at most ``per_type_per_s`` records of one type
(a message name, or a message id and sender), and at most ``bytes_per_s`` bytes over all
types. What is over either is dropped and counted by type; the count keeps at most
``MAX_DROPPED_TYPES`` types by name (a flood of random message ids lands in ``"other"``).
"""

from __future__ import annotations

import errno
import math
from collections.abc import Hashable
from pathlib import Path

__all__ = ["MAX_DROPPED_TYPES", "PER_TYPE_PER_S", "RateCap", "write_error"]

PER_TYPE_PER_S = 500  # records of one type per second: above any real stream (ATTITUDE at 250 Hz, setpoints at 200 Hz)
MAX_DROPPED_TYPES = 64  # types counted by name in ``dropped``; beyond: "other"


class RateCap:
    """``allow(key, nbytes, t_s)`` says whether a record may be written, and counts it if not."""

    def __init__(self, per_type_per_s: int = PER_TYPE_PER_S, bytes_per_s: int = 256 * 1024) -> None:
        if not (isinstance(per_type_per_s, int) and per_type_per_s >= 1):
            raise ValueError(f"per_type_per_s must be an integer >= 1, got {per_type_per_s!r}")
        if not (isinstance(bytes_per_s, int) and bytes_per_s >= 1):
            raise ValueError(f"bytes_per_s must be an integer >= 1, got {bytes_per_s!r}")
        self.per_type_per_s = per_type_per_s
        self.bytes_per_s = bytes_per_s
        self.dropped: dict[str, int] = {}  # records not written, by type
        self.dropped_bytes = 0
        self._second: int | None = None
        self._counts: dict[Hashable, int] = {}  # this second's records by type (bounded: bytes_per_s / 1)
        self._bytes = 0

    @property
    def dropped_total(self) -> int:
        return sum(self.dropped.values())

    def allow(self, key: Hashable, nbytes: int, t_s: float, name: str | None = None) -> bool:
        """True: write it. ``name``: how ``dropped`` calls the type (default ``str(key)``).
        A time that is not finite counts in the current second (it cannot open a new one)."""
        if math.isfinite(t_s):
            second = math.floor(t_s)
            if second != self._second:
                self._second = second
                self._counts.clear()
                self._bytes = 0
        n = self._counts.get(key, 0)
        if n >= self.per_type_per_s or self._bytes + nbytes > self.bytes_per_s:
            label = str(key) if name is None else name
            if label not in self.dropped and len(self.dropped) >= MAX_DROPPED_TYPES:
                label = "other"
            self.dropped[label] = self.dropped.get(label, 0) + 1
            self.dropped_bytes += nbytes
            return False
        self._counts[key] = n + 1
        self._bytes += nbytes
        return True


def write_error(path: str | Path, exc: BaseException) -> str:
    """One line for a failed write: the file, the errno's name and text, e.g.
    ``flight.tlog: ENOSPC (No space left on device)``."""
    if isinstance(exc, OSError) and exc.errno is not None:
        code = errno.errorcode.get(exc.errno, f"errno {exc.errno}")
        return f"{path}: {code} ({exc.strerror or exc})"
    return f"{path}: {type(exc).__name__}: {exc}"
