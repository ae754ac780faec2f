"""A camera frame as it reaches the companion, and the interface of everything that gives them.

The simulator's lockstep camera, the frame stream, a live camera, a video and a folder of
images all give ``SourceFrame``s through the same ``FrameSource`` verbs: ``read`` returns a
frame, or ``None`` on a timeout, and raises ``EndOfSource`` at the end (and on every read
after it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["EndOfSource", "FrameSource", "SourceFrame"]


class EndOfSource(Exception):  # an end, not an error: no "Error" suffix
    """The source has no more frames."""


@dataclass(frozen=True, slots=True)
class SourceFrame:
    frame: np.ndarray  # uint8 grey (rows, cols)
    t_s: float  # stream: simulation time; file: the video's timestamps; folder: index / rate; device: monotonic since open
    index: int  # 0, 1, 2 ... in the order read
    seq: int | None = None  # the stream's sequence number, where there is one


@runtime_checkable
class FrameSource(Protocol):
    frame_rate_hz: float | None  # nominal rate, None where unknown
    shape: tuple[int, int] | None  # (rows, cols), None until known
    description: str

    def read(self, timeout_s: float = 1.0) -> SourceFrame | None: ...

    def close(self) -> None: ...
