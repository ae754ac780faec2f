"""Everything this project asks of OpenCV (the only module that imports cv2).

Dense optical flow for the Farneback peer, and reading video files, capture devices and
image files for the camera sources and replay.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

cv2.setNumThreads(1)  # single-threaded: benchmarks compare one core with one core


def farneback_flow(
    prev: np.ndarray,
    cur: np.ndarray,
    pyr_scale: float,
    levels: int,
    winsize: int,
    iterations: int,
    poly_n: int,
    poly_sigma: float,
) -> np.ndarray:
    """Dense flow (H, W, 2) in pixels per frame from two uint8 grey frames; [..., 1] is rows."""
    return cv2.calcOpticalFlowFarneback(prev, cur, None, pyr_scale, levels, winsize, iterations, poly_n, poly_sigma, 0)


def to_grey_u8(image: np.ndarray) -> np.ndarray:
    """A grey uint8 frame from a grey or BGR(A) image of uint8 or uint16."""
    if image.ndim == 3:
        code = cv2.COLOR_BGRA2GRAY if image.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        image = cv2.cvtColor(image, code)
    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)
    return np.ascontiguousarray(image)


def resize_area(frame: np.ndarray, size_wh: tuple[int, int]) -> np.ndarray:
    """Resample by area averaging (each output pixel the mean of the input pixels it covers)."""
    return cv2.resize(frame, size_wh, interpolation=cv2.INTER_AREA)


def read_image(path: Path) -> np.ndarray | None:
    """An image file as grey uint8, or None if OpenCV cannot decode it."""
    data = np.fromfile(str(path), dtype=np.uint8)
    if data.size == 0:
        return None
    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    return None if image is None else to_grey_u8(image)


def write_png(path: Path, frame: np.ndarray) -> None:
    if not cv2.imwrite(str(path), frame):
        raise OSError(f"{path}: OpenCV could not write the image")


def encode_png(frame: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", frame)
    if not ok:
        raise ValueError("OpenCV could not encode the frame as PNG")
    return buf.tobytes()


def decode_png(data: bytes) -> np.ndarray | None:
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    return None if image is None else to_grey_u8(image)


class VideoReader:
    """Frames of a video file or capture device, grey uint8; ``None`` at the end."""

    def __init__(self, source: str | int) -> None:
        self.source = source
        self._cap = cv2.VideoCapture(source)
        self.opened = bool(self._cap.isOpened())

    @property
    def fps(self) -> float:
        return float(self._cap.get(cv2.CAP_PROP_FPS) or 0.0)

    @property
    def frame_count(self) -> int:
        return int(self._cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)

    @property
    def position_s(self) -> float:
        return float(self._cap.get(cv2.CAP_PROP_POS_MSEC) or 0.0) / 1000.0

    def read(self) -> np.ndarray | None:
        ok, image = self._cap.read()
        if not ok or image is None:
            return None
        return to_grey_u8(image)

    def close(self) -> None:
        self._cap.release()


class VideoWriter:
    """A lossless-enough grey video for tests and exports (MJPG in AVI, or FFV1)."""

    def __init__(self, path: Path, fps: float, size_wh: tuple[int, int], fourcc: str = "MJPG") -> None:
        self._w = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*fourcc), fps, size_wh, isColor=False)
        if not self._w.isOpened():
            raise OSError(f"{path}: OpenCV could not open a {fourcc} video writer")

    def write(self, frame: np.ndarray) -> None:
        self._w.write(frame)

    def close(self) -> None:
        self._w.release()
