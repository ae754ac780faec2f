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
not open, a corrupt image, an image of absurd size) raises ``SourceError`` naming it and
what is wrong.

One bad frame in a source that goes on (a stream frame of the wrong size, a malformed
stream message, a folder image of another size) raises ``MalformedFrame``, a ``SourceError``:
the frame is skipped and counted in the source's ``malformed``, and the next ``read`` goes on
with the frames after it. A caller that flies counts it and reads on; one that does not
stops with a one-line error.

Pacing: a folder or a video opened by ``open_source`` plays as a live camera would
(``paced=True``, the default): frame k is given no earlier than the wall time of the first
read plus ``t_k - t_0``, its own time (index / rate for a folder, the video's timestamps),
so the flight sees frames at the camera's rate. ``read`` waits at most ``timeout_s`` for the
next one and returns ``None`` if it is not due by then. A reader that falls behind gets the
frames it missed at once (none is dropped). Replay opens them with ``paced=False``.
"""

from __future__ import annotations

import math
import re
import struct
import time
from pathlib import Path
from types import TracebackType
from typing import BinaryIO, Self

import numpy as np

from avdm_common import cv
from avdm_common.errors import AVDMError
from avdm_common.frames import EndOfSource, FrameSource, SourceFrame
from avdm_common.framestream import EndOfStream, FrameSubscriber, MalformedMessage

__all__ = [
    "ACCEPTED_FORMS",
    "IMAGE_SUFFIXES",
    "MAX_IMAGE_BYTES",
    "MAX_IMAGE_PIXELS",
    "EndOfSource",
    "FolderSource",
    "FrameSource",
    "MalformedFrame",
    "SourceError",
    "SourceFrame",
    "StreamSource",
    "VideoSource",
    "image_size_px",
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
MAX_IMAGE_PIXELS = 40_000_000  # a frame larger than this is refused (8K UHD, 33 Mpx, fits)
MAX_IMAGE_BYTES = 256 * 1024 * 1024  # an image file larger than this is not read (40 Mpx of 16-bit RGB is 240 MB)


class SourceError(AVDMError, ValueError):
    """A frame source cannot be opened or read; the message names it and what is wrong."""


class MalformedFrame(SourceError):
    """One frame could not be used and was skipped (the message says which and why); the
    source goes on, and counts it in its ``malformed``."""


class _Closing:
    """Context manager support for the sources."""

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self.close()


class _Pacer:
    """Gives frames at the pace of their own times on the wall clock, from the first one."""

    def __init__(self) -> None:
        self._anchor: tuple[float, float] | None = None  # (wall monotonic s, the first frame's t_s)

    def due(self, t_s: float, timeout_s: float) -> bool:
        """Waits until the frame stamped ``t_s`` is due and says True, or waits ``timeout_s``
        and says False if it is not due by then."""
        now_s = time.monotonic()
        if self._anchor is None:
            self._anchor = (now_s, t_s)
        wait_s = self._anchor[0] + (t_s - self._anchor[1]) - now_s
        if wait_s > max(0.0, timeout_s):
            time.sleep(max(0.0, timeout_s))
            return False
        if wait_s > 0:
            time.sleep(wait_s)
        return True


def _check_size(what: str, rows: int, cols: int) -> None:
    if rows * cols > MAX_IMAGE_PIXELS:
        raise SourceError(
            f"{what}: {rows} x {cols} pixels ({rows * cols / 1e6:.0f} Mpx) is more than a camera frame can be "
            f"(at most {MAX_IMAGE_PIXELS / 1e6:.0f} Mpx); scale it down first"
        )


class _PacedSource(_Closing):
    """A file source played as a camera: the next frame is handed over when the pacer says it
    is due on the wall clock (at once without a pacer); ``_next`` reads it."""

    _pending: SourceFrame | None
    _pacer: _Pacer | None

    def _next(self) -> SourceFrame:
        raise NotImplementedError

    def read(self, timeout_s: float = 1.0) -> SourceFrame | None:
        if self._pending is None:
            self._pending = self._next()
        if self._pacer is not None and not self._pacer.due(self._pending.t_s, timeout_s):
            return None
        f, self._pending = self._pending, None
        return f


class StreamSource(_Closing):
    """Frames from the simulator's frame stream; ``EndOfSource`` when the publisher closes.

    ``shape`` (rows, cols) is the camera's; without it the first frame fixes it (the model
    is built for one shape). A frame of another shape is skipped and counted in
    ``wrong_shape``, a malformed message in the subscriber's ``malformed``; either raises
    ``MalformedFrame`` once, and the next ``read`` goes on. ``malformed`` is their sum.
    ``subscriber`` holds the stream's counters (``received``, ``missing``, ``malformed``).
    """

    def __init__(self, address: str, frame_rate_hz: float | None = None, connect_timeout_s: float = 0.0,
                 shape: tuple[int, int] | None = None) -> None:  # fmt: skip
        self.subscriber = FrameSubscriber(address, connect_timeout_s=connect_timeout_s, report_malformed=True)
        self.frame_rate_hz = frame_rate_hz
        self.shape: tuple[int, int] | None = None if shape is None else (int(shape[0]), int(shape[1]))
        self.description = f"frame stream {address}"
        self.wrong_shape = 0
        self._index = 0

    @property
    def malformed(self) -> int:
        """Frames skipped: of the wrong shape, or messages that were not frames."""
        return self.wrong_shape + self.subscriber.malformed

    def read(self, timeout_s: float = 1.0) -> SourceFrame | None:
        try:
            msg = self.subscriber.receive(timeout_s)
        except EndOfStream:
            raise EndOfSource(f"{self.description}: the publisher closed the stream") from None
        except MalformedMessage as exc:
            raise MalformedFrame(f"{self.description}: {exc}") from None
        if msg is None:
            return None
        shape = (int(msg.frame.shape[0]), int(msg.frame.shape[1]))
        if self.shape is None:
            self.shape = shape
        if shape != self.shape:
            self.wrong_shape += 1
            raise MalformedFrame(
                f"{self.description}: frame seq {msg.seq} is {shape[0]} x {shape[1]} pixels, the camera's are "
                f"{self.shape[0]} x {self.shape[1]}; skipped"
            )
        self._index += 1
        return SourceFrame(msg.frame, msg.t_s, self._index - 1, msg.seq)

    def close(self) -> None:
        self.subscriber.close()


class VideoSource(_PacedSource):
    """A video file (its own timestamps) or a live capture device (monotonic clock since open).

    ``source`` is a file path, a device index, or a ``/dev/videoN`` path. For a file, t_s is
    the video's ``CAP_PROP_POS_MSEC`` of each frame; where the video gives none (or a time that
    does not increase), index / rate, with the rate from the video or ``frame_rate_hz``.
    Reads block until OpenCV returns: ``timeout_s`` is not enforced, except by the wait of a
    ``paced`` file (see the module docstring; a device is live already). Colour is made grey.
    """

    def __init__(self, source: str | int | Path, frame_rate_hz: float | None = None, paced: bool = False) -> None:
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
        self._pending: SourceFrame | None = None  # a paced frame read but not yet due
        self._pacer = _Pacer() if paced and not self.live else None
        self.malformed = 0  # a video's frames all come from one decoder: none is skipped
        self.shape: tuple[int, int] | None = None
        if not self.live:  # read one frame now, so an unreadable file fails here and shape is known
            self._first = self._reader.read()
            if self._first is None:
                self._reader.close()
                raise SourceError(f"{path}: OpenCV opened the video but cannot decode any frame of it")
            self.shape = (int(self._first.shape[0]), int(self._first.shape[1]))
            try:
                _check_size(str(path), *self.shape)
            except SourceError:
                self._reader.close()
                raise

    def _next(self) -> SourceFrame:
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


class FolderSource(_PacedSource):
    """Images in a folder, sorted by file name, at a given frame rate; t_s = index / rate.

    Only files named like images (``IMAGE_SUFFIXES``, any case) are read, one at a time; name
    them with zero-padded numbers so that name order is frame order. Every image must decode
    and have the first image's size: one that does not (or whose header gives more than
    ``MAX_IMAGE_PIXELS``, checked before decoding, or whose file is over ``MAX_IMAGE_BYTES``)
    raises ``MalformedFrame`` naming the file, is counted in ``malformed``, and the next
    ``read`` goes on after it. The first image must be good: ``SourceError`` at opening.
    ``paced``: see the module docstring.
    """

    def __init__(self, folder: str | Path, frame_rate_hz: float, paced: bool = False) -> None:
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
        self.malformed = 0
        self._pending: SourceFrame | None = None
        self._pacer = _Pacer() if paced else None
        self.shape: tuple[int, int] | None = None
        try:
            self._first = self._load(self.paths[0])
        except MalformedFrame as exc:
            raise SourceError(str(exc)) from None
        self.shape = (int(self._first.shape[0]), int(self._first.shape[1]))

    def _load(self, path: Path) -> np.ndarray:
        """The image, grey; ``MalformedFrame`` naming the file if it is not a usable frame."""
        try:
            n_bytes = path.stat().st_size
        except OSError as exc:
            raise MalformedFrame(f"{path}: cannot read ({exc.strerror})") from None
        if n_bytes > MAX_IMAGE_BYTES:
            raise MalformedFrame(f"{path}: {n_bytes / 2**20:.0f} MiB is more than an image frame can be "
                                 f"(at most {MAX_IMAGE_BYTES / 2**20:.0f} MiB)")  # fmt: skip
        size = image_size_px(path)
        if size is not None:  # a header we can read: an absurd size is refused before decoding
            try:
                _check_size(str(path), *size)
            except SourceError as exc:
                raise MalformedFrame(str(exc)) from None
        try:
            frame = cv.read_image(path)
        except OSError as exc:
            raise MalformedFrame(f"{path}: cannot read ({exc.strerror})") from None
        if frame is None:
            raise MalformedFrame(f"{path}: OpenCV cannot decode this image (corrupt, empty or not an image)")
        if frame.ndim != 2 or frame.dtype != np.uint8:
            raise MalformedFrame(f"{path}: not an 8- or 16-bit grey or colour image ({frame.dtype}, shape {frame.shape})")
        try:
            _check_size(str(path), int(frame.shape[0]), int(frame.shape[1]))
        except SourceError as exc:
            raise MalformedFrame(str(exc)) from None
        if self.shape is not None and frame.shape != self.shape:
            raise MalformedFrame(
                f"{path}: {frame.shape[0]} x {frame.shape[1]} pixels, but the first image "
                f"{self.paths[0].name} is {self.shape[0]} x {self.shape[1]}: every image must have the same size"
            )
        return frame

    def _next(self) -> SourceFrame:
        i = self._index
        if i >= len(self.paths):
            raise EndOfSource(f"{self.description}: no more images")
        self._index += 1  # past a malformed image too: the next read goes on after it
        try:
            frame = self._first if i == 0 else self._load(self.paths[i])
        except MalformedFrame:
            self.malformed += 1
            raise
        return SourceFrame(frame, i / self._rate_hz, i)

    def close(self) -> None:
        self._index = len(self.paths)


def open_source(
    spec: str, frame_rate_hz: float | None = None, *, paced: bool = True, shape: tuple[int, int] | None = None
) -> FrameSource:
    """The frame source a string names (see the module docstring); ``SourceError`` otherwise.

    ``paced``: a folder or a video file plays at its own pace on the wall clock, as the
    camera it stands in for (False: as fast as it is read, for replay). ``shape`` (rows,
    cols): the camera's, which stream frames must have (each other one is a ``MalformedFrame``).
    """
    text = str(spec).strip()
    if text.startswith(("tcp://", "ipc://")):
        return StreamSource(text, frame_rate_hz=frame_rate_hz, shape=shape)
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
        return FolderSource(path, frame_rate_hz, paced=paced)
    if text and path.is_file():
        return VideoSource(path, frame_rate_hz=frame_rate_hz, paced=paced)
    forms = "; ".join(ACCEPTED_FORMS)
    raise SourceError(f"{spec!r} is not a frame source; accepted forms: {forms}")


def image_size_px(path: Path) -> tuple[int, int] | None:
    """(rows, cols) from an image file's header, without decoding it: PNG, JPEG, BMP, TIFF
    and PGM/PPM/PBM; ``None`` for a header this does not read (the decoder then decides)."""
    try:
        with open(path, "rb") as f:
            head = f.read(32)
            if head.startswith(b"\x89PNG\r\n\x1a\n") and head[12:16] == b"IHDR":
                cols, rows = struct.unpack(">II", head[16:24])
                return rows, cols
            if head.startswith(b"BM") and len(head) >= 26:
                (dib,) = struct.unpack("<I", head[14:18])
                if dib == 12:
                    cols, rows = struct.unpack("<HH", head[18:22])
                    return rows, cols
                cols_i, rows_i = struct.unpack("<ii", head[18:26])
                return abs(rows_i), abs(cols_i)
            if head[:2] in (b"II", b"MM") and head[2:4] in (b"*\x00", b"\x00*"):
                return _tiff_size(f, "<" if head[:2] == b"II" else ">")
            if head.startswith(b"\xff\xd8"):
                return _jpeg_size(f)
            if head[:1] == b"P" and head[1:2] in b"123456":
                return _pnm_size(head + f.read(1024))
    except (OSError, struct.error):
        return None
    return None


_JPEG_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}  # start-of-frame markers (not DHT, JPG, DAC)


def _jpeg_size(f: BinaryIO) -> tuple[int, int] | None:
    f.seek(2)
    for _ in range(10_000):  # segments before the frame header: a bound, not a real limit
        byte = f.read(1)
        while byte == b"\xff":  # fill bytes
            byte = f.read(1)
        if not byte:
            return None
        marker = byte[0]
        if marker in (0x01, *range(0xD0, 0xD9)):  # standalone markers carry no length
            continue
        length_b = f.read(2)
        if len(length_b) != 2:
            return None
        (length,) = struct.unpack(">H", length_b)
        if marker in _JPEG_SOF:
            data = f.read(5)
            if len(data) != 5:
                return None
            rows, cols = struct.unpack(">HH", data[1:5])
            return rows, cols
        if marker == 0xDA or length < 2:  # the scan began without a frame header
            return None
        f.seek(length - 2, 1)
        if f.read(1) != b"\xff":
            return None
    return None


def _tiff_size(f: BinaryIO, order: str) -> tuple[int, int] | None:
    f.seek(4)
    (ifd,) = struct.unpack(order + "I", f.read(4))
    f.seek(ifd)
    (n,) = struct.unpack(order + "H", f.read(2))
    size: dict[int, int] = {}
    for _ in range(min(n, 4096)):
        tag, kind, _count, value = struct.unpack(order + "HHI4s", f.read(12))
        if tag in (256, 257) and kind in (3, 4):  # ImageWidth, ImageLength as SHORT or LONG
            size[tag] = struct.unpack(order + ("H" if kind == 3 else "I"), value[: 2 if kind == 3 else 4])[0]
    return (size[257], size[256]) if 256 in size and 257 in size else None


def _pnm_size(head: bytes) -> tuple[int, int] | None:
    fields: list[int] = []
    for line in head[2:].split(b"\n"):
        for token in line.split(b"#", 1)[0].split():
            if not token.isdigit():
                return None
            fields.append(int(token))
            if len(fields) == 2:
                return fields[1], fields[0]
    return None
