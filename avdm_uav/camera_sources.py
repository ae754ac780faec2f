"""Where frames come from: one ``FrameSource`` interface for the stream, videos, devices and folders.

Every source yields ``SourceFrame``s of uint8 grey pixels with a time and an index, returns
``None`` from ``read`` on a timeout and raises ``EndOfSource`` at the end (and on every read
after it). ``open_source(spec)`` picks the source from a string:

    tcp://HOST:PORT, ipc://PATH    the simulator's frame stream (``StreamSource``)
    device:N, N, /dev/videoN        a live camera (``VideoSource``, monotonic clock since open)
    an existing directory           images sorted by name (``FolderSource``, needs a frame rate)
    an existing file                a video file (``VideoSource``, the video's own timestamps)

OpenCV goes through ``avdm_common.cv`` and ZeroMQ through ``avdm_common.framestream``; this module
imports neither library. A source that cannot be used (a missing file, a device that does
not open, a corrupt or odd-sized image) raises ``SourceError`` naming it and what is wrong.
"""

from __future__ import annotations

import math
import re
import time
from pathlib import Path
from types import TracebackType
from typing import Self

import numpy as np

from avdm_common import cv
from avdm_common.errors import AVDMError
from avdm_common.frames import EndOfSource, FrameSource, SourceFrame
from avdm_common.framestream import EndOfStream, FrameSubscriber

__all__ = [
    "ACCEPTED_FORMS",
    "IMAGE_SUFFIXES",
    "EndOfSource",
    "FolderSource",
    "FrameSource",
    "SourceError",
    "SourceFrame",
    "StreamSource",
    "VideoSource",
    "open_source",
]

IMAGE_SUFFIXES = frozenset({".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm"})
ACCEPTED_FORMS = (
    "tcp://HOST:PORT or ipc://PATH (the frame stream)",
    "device:N, a bare integer N or /dev/videoN (a live camera)",
    "an existing directory of images (needs frame_rate_hz)",
    "an existing video file",
)
_DEVICE_PATH = re.compile(r"/dev/video\d+")


class SourceError(AVDMError, ValueError):
    """A frame source cannot be opened or read; the message names it and what is wrong."""


class _Closing:
    """Context manager support for the sources."""

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self.close()


class StreamSource(_Closing):
    """Frames from the simulator's frame stream; ``EndOfSource`` when the publisher closes.

    The first frame fixes ``shape``; a later frame of another shape is skipped and counted
    in ``wrong_shape`` (the model is built for one shape). ``subscriber`` holds the stream's
    counters (``received``, ``missing``, ``malformed``).
    """

    def __init__(self, address: str, frame_rate_hz: float | None = None, connect_timeout_s: float = 0.0) -> None:
        self.subscriber = FrameSubscriber(address, connect_timeout_s=connect_timeout_s)
        self.frame_rate_hz = frame_rate_hz
        self.shape: tuple[int, int] | None = None
        self.description = f"frame stream {address}"
        self.wrong_shape = 0
        self._index = 0

    def read(self, timeout_s: float = 1.0) -> SourceFrame | None:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                msg = self.subscriber.receive(max(0.0, deadline - time.monotonic()))
            except EndOfStream:
                raise EndOfSource(f"{self.description}: the publisher closed the stream") from None
            if msg is None:
                return None
            shape = (int(msg.frame.shape[0]), int(msg.frame.shape[1]))
            if self.shape is None:
                self.shape = shape
            if shape == self.shape:
                self._index += 1
                return SourceFrame(msg.frame, msg.t_s, self._index - 1, msg.seq)
            self.wrong_shape += 1

    def close(self) -> None:
        self.subscriber.close()


class VideoSource(_Closing):
    """A video file (its own timestamps) or a live capture device (monotonic clock since open).

    ``source`` is a file path, a device index, or a ``/dev/videoN`` path. For a file, t_s is
    the video's ``CAP_PROP_POS_MSEC`` of each frame; where the video gives none (or a time that
    does not increase), index / rate, with the rate from the video or ``frame_rate_hz``.
    Reads block until OpenCV returns: ``timeout_s`` is not enforced. Colour is made grey.
    """

    def __init__(self, source: str | int | Path, frame_rate_hz: float | None = None) -> None:
        self.live = isinstance(source, int) or bool(_DEVICE_PATH.fullmatch(str(source)))
        if self.live:
            name = f"camera device {source}"
            self._reader = cv.VideoReader(source if isinstance(source, int) else str(source))
            if not self._reader.opened:
                self._reader.close()
                raise SourceError(f"{name}: OpenCV could not open it (is it connected, and not in use?)")
        else:
            path = Path(str(source))
            name = f"video file {path}"
            if not path.is_file():
                raise SourceError(f"{path}: no such video file")
            self._reader = cv.VideoReader(str(path))
            if not self._reader.opened:
                self._reader.close()
                raise SourceError(f"{path}: OpenCV cannot open this file as a video")
        fps = self._reader.fps
        self.frame_rate_hz: float | None = frame_rate_hz or (fps if math.isfinite(fps) and fps > 0 else None)
        self.description = name
        self._t0 = time.monotonic()
        self._index = 0
        self._last_t_s = -math.inf
        self._use_video_times = True
        self._ended = False
        self._first: np.ndarray | None = None
        self.shape: tuple[int, int] | None = None
        if not self.live:  # read one frame now, so an unreadable file fails here and shape is known
            self._first = self._reader.read()
            if self._first is None:
                self._reader.close()
                raise SourceError(f"{path}: OpenCV opened the video but cannot decode any frame of it")
            self.shape = (int(self._first.shape[0]), int(self._first.shape[1]))

    def read(self, timeout_s: float = 1.0) -> SourceFrame | None:
        if self._ended:
            raise EndOfSource(f"{self.description}: no more frames")
        frame = self._first if self._first is not None else self._reader.read()
        self._first = None
        if frame is None:
            self._ended = True
            raise EndOfSource(f"{self.description}: no more frames")
        t_s = time.monotonic() - self._t0 if self.live else self._file_time_s()
        if self.shape is None:
            self.shape = (int(frame.shape[0]), int(frame.shape[1]))
        self._index += 1
        self._last_t_s = t_s
        return SourceFrame(frame, t_s, self._index - 1)

    def _file_time_s(self) -> float:
        t_s = self._reader.position_s
        if self._use_video_times and math.isfinite(t_s) and t_s > self._last_t_s:
            return t_s
        self._use_video_times = False  # once the video's times fail, index / rate from here on
        if self.frame_rate_hz is None:
            raise SourceError(f"{self.description}: the video has neither timestamps nor a frame rate; pass frame_rate_hz")
        return self._index / self.frame_rate_hz

    def close(self) -> None:
        self._reader.close()


class FolderSource(_Closing):
    """Images in a folder, sorted by file name, at a given frame rate; t_s = index / rate.

    Only files named like images (``IMAGE_SUFFIXES``, any case) are read; name them with
    zero-padded numbers so that name order is frame order. Every image must decode and have
    the first image's size, or ``read`` raises ``SourceError`` naming the file.
    """

    def __init__(self, folder: str | Path, frame_rate_hz: float) -> None:
        self.folder = Path(folder)
        if not (isinstance(frame_rate_hz, int | float) and math.isfinite(frame_rate_hz) and frame_rate_hz > 0):
            raise SourceError(f"{self.folder}: an image folder needs a frame rate > 0 Hz, got {frame_rate_hz!r}")
        if not self.folder.is_dir():
            raise SourceError(f"{self.folder}: no such folder")
        self.paths = sorted(
            (p for p in self.folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file()), key=lambda p: p.name
        )
        if not self.paths:
            kinds = ", ".join(sorted(s[1:] for s in IMAGE_SUFFIXES))
            raise SourceError(f"{self.folder}: the folder has no image files ({kinds})")
        self._rate_hz = float(frame_rate_hz)
        self.frame_rate_hz: float | None = self._rate_hz
        self.description = f"image folder {self.folder} ({len(self.paths)} images at {frame_rate_hz:g} Hz)"
        self._index = 0
        self.shape: tuple[int, int] | None = None
        self._first = self._load(self.paths[0])
        self.shape = (int(self._first.shape[0]), int(self._first.shape[1]))

    def _load(self, path: Path) -> np.ndarray:
        frame = cv.read_image(path)
        if frame is None:
            raise SourceError(f"{path}: OpenCV cannot decode this image (corrupt, empty or not an image)")
        if frame.ndim != 2 or frame.dtype != np.uint8:
            raise SourceError(f"{path}: not an 8- or 16-bit grey or colour image ({frame.dtype}, shape {frame.shape})")
        if self.shape is not None and frame.shape != self.shape:
            raise SourceError(
                f"{path}: {frame.shape[0]} x {frame.shape[1]} pixels, but the first image "
                f"{self.paths[0].name} is {self.shape[0]} x {self.shape[1]}: every image must have the same size"
            )
        return frame

    def read(self, timeout_s: float = 1.0) -> SourceFrame | None:
        i = self._index
        if i >= len(self.paths):
            raise EndOfSource(f"{self.description}: no more images")
        frame = self._first if i == 0 else self._load(self.paths[i])
        self._index += 1
        return SourceFrame(frame, i / self._rate_hz, i)

    def close(self) -> None:
        self._index = len(self.paths)


def open_source(spec: str, frame_rate_hz: float | None = None) -> FrameSource:
    """The frame source a string names (see the module docstring); ``SourceError`` otherwise."""
    text = str(spec).strip()
    if text.startswith(("tcp://", "ipc://")):
        return StreamSource(text, frame_rate_hz=frame_rate_hz)
    if text.startswith("device:"):
        number = text.removeprefix("device:")
        if not number.isdigit():
            raise SourceError(f"{spec!r}: a camera device is device:N with N a number, e.g. device:0")
        return VideoSource(int(number), frame_rate_hz=frame_rate_hz)
    if text.isdigit():
        return VideoSource(int(text), frame_rate_hz=frame_rate_hz)
    if _DEVICE_PATH.fullmatch(text):
        return VideoSource(text, frame_rate_hz=frame_rate_hz)
    path = Path(text)
    if text and path.is_dir():
        if frame_rate_hz is None:
            raise SourceError(f"{path}: an image folder needs a frame rate (its images carry no times; replay takes --rate HZ)")
        return FolderSource(path, frame_rate_hz)
    if text and path.is_file():
        return VideoSource(path, frame_rate_hz=frame_rate_hz)
    forms = "; ".join(ACCEPTED_FORMS)
    raise SourceError(f"{spec!r} is not a frame source; accepted forms: {forms}")
