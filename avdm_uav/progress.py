"""A small text progress bar for long commands (on stderr).

On a terminal it redraws one line; elsewhere (logs, CI) it prints a line per 10 %.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    def __init__(self, label: str, stream: TextIO | None = sys.stderr, min_interval_s: float = 0.2) -> None:
        self.label = label
        self.stream = stream
        self.min_interval_s = min_interval_s
        self._tty = bool(getattr(stream, "isatty", lambda: False)())
        self._last = 0.0
        self._decile = -1
        self._t0 = time.perf_counter()

    def update(self, done: float, total: float) -> None:
        if self.stream is None:
            return
        now = time.perf_counter()
        frac = 0.0 if total <= 0 else min(1.0, done / total)
        if self._tty:
            if frac < 1.0 and now - self._last < self.min_interval_s:
                return
        elif int(frac * 10) == self._decile:
            return
        self._last = now
        self._decile = int(frac * 10)
        elapsed = now - self._t0
        eta = elapsed / frac - elapsed if frac > 0 else 0.0
        fill = round(frac * 30)
        line = f"{self.label} [{'#' * fill}{'.' * (30 - fill)}] {100 * frac:5.1f}%  {elapsed:6.1f} s  eta {eta:5.1f} s"
        self.stream.write(("\r" + line) if self._tty else (line + "\n"))
        self.stream.flush()

    def close(self) -> None:
        if self.stream is not None and self._tty and self._last:
            self.stream.write("\n")
            self.stream.flush()
