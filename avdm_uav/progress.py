"""The progress bar of long commands, on stderr: tqdm's (the only module importing tqdm).

``Progress(label).update(done, total)`` takes absolute amounts (frames, points, seconds;
``total`` may change between calls), ``close()`` ends the line. On a terminal tqdm redraws
one line, at most every ``min_interval_s``; elsewhere (a log, CI) it writes one line at each
tenth of the way (0 %, 10 %, ... 100 %), the same bar and figures, and never a carriage
return; with ``stream=None`` it says nothing. ``write_line`` prints a line above a bar being
drawn (the compile notice, a warning) without breaking it.

    sitl grating_hills [#########.....................]  30.0%  00:06  eta 00:14
"""

from __future__ import annotations

import os
import sys
import time
from typing import TextIO

from tqdm import tqdm

__all__ = ["BAR_FORMAT", "Progress", "write_line"]

BAR_FORMAT = "{desc} [{bar:30}] {percentage:5.1f}%  {elapsed}  eta {remaining}"
_ASCII = ".#"  # the bar's empty and full cells (a log, an old terminal: plain ASCII)
UNKNOWN_WIDTH = 200  # columns assumed on a terminal that reports none


class Progress:
    def __init__(self, label: str, stream: TextIO | None = sys.stderr, min_interval_s: float = 0.2) -> None:
        self.label = label
        self.stream = stream
        self.min_interval_s = min_interval_s
        self._tty = stream is not None and bool(getattr(stream, "isatty", lambda: False)())
        self._tenth = -1  # the last tenth written (not a terminal)
        self._t0 = time.perf_counter()
        self._bar: tqdm | None = None
        if stream is not None and self._tty:
            self._bar = tqdm(total=1.0, desc=label, file=stream, mininterval=min_interval_s, miniters=0, leave=True,
                             bar_format=BAR_FORMAT, ascii=_ASCII, ncols=_columns(stream))  # fmt: skip

    def update(self, done: float, total: float) -> None:
        if self.stream is None:
            return
        frac = 0.0 if total <= 0 else min(1.0, max(0.0, done / total))
        if self._bar is not None:
            bar = self._bar
            bar.total = total if total > 0 else 1.0
            bar.update(frac * bar.total - bar.n)  # redraws when min_interval_s has passed
            if frac >= 1.0:
                bar.refresh()  # the end is always shown
            return
        tenth = int(frac * 10)
        if tenth == self._tenth:
            return
        self._tenth = tenth
        n, of = (frac, 1.0) if total <= 0 else (min(done, total), total)
        line = tqdm.format_meter(n, of, time.perf_counter() - self._t0, prefix=self.label, bar_format=BAR_FORMAT,
                                 ascii=_ASCII)  # fmt: skip
        self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def _columns(stream: TextIO) -> int:
    """The terminal's width; a terminal that reports none (0 columns: a bare pseudo-terminal,
    some CI runners) gets a wide line rather than tqdm's empty one."""
    try:
        columns = os.get_terminal_size(stream.fileno()).columns
    except (AttributeError, OSError, ValueError):  # not a real file (a test's stand-in)
        columns = 0
    return columns if columns > 0 else UNKNOWN_WIDTH


def write_line(text: str, stream: TextIO | None = None) -> None:
    """``text`` on its own line of ``stream`` (default stderr), above any bar drawn there."""
    tqdm.write(text, file=stream if stream is not None else sys.stderr)
