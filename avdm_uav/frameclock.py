"""Which frame timestamps the companion believes.

A frame's ``t_s`` is the camera's clock; the loop's clock (``now_s``) is ours. Their
difference, the offset, is the camera's latency plus a constant: it moves by a few
milliseconds of jitter, never by seconds. So a frame is accepted when its time is finite,
later than the last accepted one, and its offset within ``tolerance_s`` of the offset the
accepted frames have shown (followed slowly, so a drifting clock is followed too). Else:

- non-finite time: dropped (a NaN would reach the filter and the controller);
- a time at or before the last one, with the offset in line: dropped (a duplicate, a reorder);
- an offset out of line (one frame stamped 1000 s ahead, a clock that stepped back): dropped,
  unless ``confirm_frames`` frames in a row agree on a new offset among themselves, with
  increasing times: the camera's clock stepped or the camera restarted. The new offset is
  adopted and the caller restarts the model and the filter (their delay lines and state are
  in the old clock).

One frame stamped 1000 s ahead therefore costs that frame only, and a camera restart
``confirm_frames`` frames; every later frame is judged against the clock that is really running.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass


class Stamp(enum.StrEnum):
    OK = "ok"
    NON_FINITE = "timestamp-not-finite"
    NOT_INCREASING = "timestamp-not-increasing"
    OUT_OF_LINE = "timestamp-out-of-line"  # seconds away from the clock the other frames keep
    RESTART = "camera-clock-restart"  # accepted: a new clock; restart the model and the filter


@dataclass
class FrameClock:
    tolerance_s: float = 1.0
    confirm_frames: int = 5
    follow: float = 0.01  # how fast the offset follows the accepted frames' (per frame)

    def __post_init__(self) -> None:
        self.offset_s = math.nan
        self.last_t_s = -math.inf
        self._candidates: list[tuple[float, float]] = []  # (t, offset) of frames out of line
        self.rejected: dict[str, int] = {}

    def check(self, t_s: float, now_s: float) -> Stamp:
        verdict = self._check(t_s, now_s)
        if verdict not in (Stamp.OK, Stamp.RESTART):
            self.rejected[str(verdict)] = self.rejected.get(str(verdict), 0) + 1
        return verdict

    def _check(self, t_s: float, now_s: float) -> Stamp:
        if not (isinstance(t_s, (int, float)) and math.isfinite(t_s)) or not math.isfinite(now_s):
            return Stamp.NON_FINITE
        offset = now_s - t_s
        if math.isnan(self.offset_s):
            self._accept(t_s, offset, first=True)
            return Stamp.OK
        if abs(offset - self.offset_s) <= self.tolerance_s:
            self._candidates.clear()
            if t_s <= self.last_t_s:
                return Stamp.NOT_INCREASING
            self._accept(t_s, offset)
            return Stamp.OK
        cands = self._candidates
        if cands and (t_s <= cands[-1][0] or abs(offset - cands[-1][1]) > self.tolerance_s):
            cands.clear()
        cands.append((t_s, offset))
        if len(cands) >= self.confirm_frames:
            cands.clear()
            self._accept(t_s, offset, first=True)
            return Stamp.RESTART
        return Stamp.OUT_OF_LINE

    def _accept(self, t_s: float, offset: float, first: bool = False) -> None:
        self.offset_s = offset if first else self.offset_s + self.follow * (offset - self.offset_s)
        self.last_t_s = t_s
