"""Camera sources on real files made here: videos, image folders, bad inputs, and open_source."""

from __future__ import annotations

import re
import struct
import time
import zlib
from pathlib import Path

import numpy as np
import pytest

from avdm_common import cv
from avdm_uav import camera_sources
from avdm_uav.camera_sources import (
    IMAGE_SUFFIXES,
    EndOfSource,
    FolderSource,
    FrameSource,
    MalformedFrame,
    SourceError,
    SourceFrame,
    StreamSource,
    VideoSource,
    image_size_px,
    open_source,
)

ROWS, COLS = 66, 60
FPS = 25.0
ABSENT_DEVICE = 63  # no machine that runs these tests has /dev/video63
RNG = np.random.default_rng(5)


def _frame(i: int, rows: int = ROWS, cols: int = COLS) -> np.ndarray:
    """A flat frame whose level identifies it (flat survives MJPG compression)."""
    return np.full((rows, cols), 20 * i + 10, np.uint8)


def _read_all(source: FrameSource, limit: int = 1000) -> list[SourceFrame]:
    frames = []
    with pytest.raises(EndOfSource):
        for _ in range(limit):
            got = source.read(timeout_s=1.0)
            assert got is not None
            frames.append(got)
    return frames


@pytest.fixture
def video(tmp_path: Path) -> Path:
    path = tmp_path / "flight.avi"
    writer = cv.VideoWriter(path, FPS, (COLS, ROWS))
    for i in range(12):
        writer.write(_frame(i))
    writer.close()
    return path


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    d = tmp_path / "frames"
    d.mkdir()
    for i in (2, 0, 3, 1):  # written out of order: name order must win
        cv.write_png(d / f"frame_{i:03d}.png", _frame(i))
    (d / "notes.txt").write_text("not an image")
    (d / "meta.json").write_text("{}")
    (d / "sub.png").mkdir()  # a directory with an image's name is not an image
    return d


def test_that_a_video_file_is_read_back_with_its_frame_count_shape_and_increasing_timestamps(video: Path) -> None:
    with VideoSource(video) as source:
        assert source.shape == (ROWS, COLS) and source.frame_rate_hz == FPS
        assert str(video) in source.description
        frames = _read_all(source)
        with pytest.raises(EndOfSource):  # and stays ended
            source.read()
    assert [f.index for f in frames] == list(range(12))
    assert all(f.frame.shape == (ROWS, COLS) and f.frame.dtype == np.uint8 and f.seq is None for f in frames)
    t_s = np.array([f.t_s for f in frames])
    assert np.all(np.diff(t_s) > 0)
    assert np.allclose(t_s, np.arange(12) / FPS, atol=1e-3)  # the video's own timestamps
    levels = np.array([f.frame.mean() for f in frames])
    assert np.allclose(levels, [_frame(i)[0, 0] for i in range(12)], atol=2.0)


def test_that_a_file_that_is_not_a_video_is_an_error_naming_it(tmp_path: Path) -> None:
    path = tmp_path / "broken.avi"
    path.write_bytes(b"this is not a video" * 10)
    with pytest.raises(SourceError, match=r"broken\.avi.*cannot"):
        VideoSource(path)


def test_that_a_missing_video_file_is_an_error_naming_it(tmp_path: Path) -> None:
    with pytest.raises(SourceError, match=r"gone\.avi: no such video file"):
        VideoSource(tmp_path / "gone.avi")


@pytest.mark.parametrize("device", [ABSENT_DEVICE, f"/dev/video{ABSENT_DEVICE}"])
def test_that_a_camera_device_that_does_not_open_is_an_error_naming_it(device: int | str) -> None:
    with pytest.raises(SourceError, match=rf"camera device (/dev/video)?{ABSENT_DEVICE}: OpenCV could not open it"):
        VideoSource(device)


def test_that_a_folder_is_read_in_name_order_with_t_equal_to_index_over_rate(folder: Path) -> None:
    cv.write_png(folder / "frame_004.PNG", _frame(4))  # the extension's case does not matter
    with FolderSource(folder, frame_rate_hz=30.0) as source:
        assert source.shape == (ROWS, COLS) and source.frame_rate_hz == 30.0
        assert [p.name for p in source.paths] == [f"frame_{i:03d}.png" for i in range(4)] + ["frame_004.PNG"]
        frames = _read_all(source)
    assert [f.index for f in frames] == list(range(5))
    assert [f.t_s for f in frames] == [i / 30.0 for i in range(5)]
    assert all(np.array_equal(f.frame, _frame(i)) for i, f in enumerate(frames))


def test_that_colour_images_in_a_folder_are_read_as_grey(tmp_path: Path) -> None:
    bgr = np.zeros((ROWS, COLS, 3), np.uint8)
    bgr[..., 1] = 200  # pure green: grey = 0.587 * 200
    cv.write_png(tmp_path / "a.png", bgr)
    with FolderSource(tmp_path, frame_rate_hz=10.0) as source:
        got = source.read()
    assert got is not None and got.frame.shape == (ROWS, COLS) and got.frame.dtype == np.uint8
    assert abs(int(got.frame[0, 0]) - round(0.587 * 200)) <= 1


def test_that_a_folder_without_images_is_an_error_naming_it(tmp_path: Path) -> None:
    (tmp_path / "readme.txt").write_text("no images here")
    with pytest.raises(SourceError, match=rf"{re.escape(str(tmp_path))}: the folder has no image files \(.*png"):
        FolderSource(tmp_path, frame_rate_hz=10.0)


def test_that_a_corrupt_image_is_an_error_naming_the_file(folder: Path) -> None:
    (folder / "frame_002.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"garbage" * 20)
    with FolderSource(folder, frame_rate_hz=10.0) as source:
        assert source.read() is not None and source.read() is not None
        with pytest.raises(SourceError, match=r"frame_002\.png: OpenCV cannot decode this image"):
            source.read()


def test_that_a_corrupt_first_image_is_an_error_when_the_folder_opens(folder: Path) -> None:
    (folder / "frame_000.png").write_bytes(b"")
    with pytest.raises(SourceError, match=r"frame_000\.png: OpenCV cannot decode"):
        FolderSource(folder, frame_rate_hz=10.0)


def test_that_an_image_of_another_size_is_an_error_naming_the_file_and_both_sizes(folder: Path) -> None:
    cv.write_png(folder / "frame_001.png", _frame(1, rows=ROWS, cols=COLS + 1))
    with FolderSource(folder, frame_rate_hz=10.0) as source:
        source.read()
        with pytest.raises(SourceError, match=rf"frame_001\.png: {ROWS} x {COLS + 1} .* frame_000\.png is {ROWS} x {COLS}"):
            source.read()


@pytest.mark.parametrize("rate", [0.0, -5.0, float("nan"), float("inf")])
def test_that_a_folder_needs_a_positive_finite_frame_rate(folder: Path, rate: float) -> None:
    with pytest.raises(SourceError, match="frame rate > 0 Hz"):
        FolderSource(folder, frame_rate_hz=rate)


def test_that_every_source_satisfies_the_frame_source_interface(video: Path, folder: Path) -> None:
    sources = [VideoSource(video), FolderSource(folder, 10.0), StreamSource("tcp://127.0.0.1:9")]
    try:
        for source in sources:
            assert isinstance(source, FrameSource)
            assert source.description
    finally:
        for source in sources:
            source.close()


@pytest.mark.parametrize("spec", ["tcp://127.0.0.1:9", "ipc:///tmp/avdm-uav-test-frames"])
def test_that_open_source_gives_a_stream_source_for_a_stream_address(spec: str) -> None:
    source = open_source(spec)
    try:
        assert isinstance(source, StreamSource) and spec in source.description
        assert source.read(timeout_s=0.05) is None  # nobody publishing: a timeout, not an error
    finally:
        source.close()


@pytest.mark.parametrize("spec", [f"device:{ABSENT_DEVICE}", str(ABSENT_DEVICE), f"/dev/video{ABSENT_DEVICE}"])
def test_that_open_source_opens_a_camera_device_for_each_device_form(spec: str) -> None:
    with pytest.raises(SourceError, match=rf"camera device (/dev/video)?{ABSENT_DEVICE}"):
        open_source(spec)


def test_that_open_source_gives_a_folder_source_for_a_directory_with_a_rate(folder: Path) -> None:
    source = open_source(str(folder), frame_rate_hz=50.0)
    try:
        assert isinstance(source, FolderSource) and source.frame_rate_hz == 50.0
    finally:
        source.close()
    with pytest.raises(SourceError, match="needs a frame rate"):
        open_source(str(folder))


def test_that_open_source_gives_a_video_source_for_an_existing_file(video: Path) -> None:
    source = open_source(str(video))
    try:
        assert isinstance(source, VideoSource) and not source.live and source.shape == (ROWS, COLS)
    finally:
        source.close()


@pytest.mark.parametrize("spec", ["nonsense", "", "udp://127.0.0.1:5600", "/no/such/file.avi"])
def test_that_open_source_refuses_anything_else_and_lists_the_accepted_forms(spec: str) -> None:
    with pytest.raises(ValueError, match=r"accepted forms: tcp://HOST:PORT or ipc://PATH .*device:N.*directory.*video file"):
        open_source(spec)


def test_that_open_source_refuses_a_device_that_is_not_a_number() -> None:
    with pytest.raises(SourceError, match=r"'device:abc': a camera device is device:N with N a number"):
        open_source("device:abc")


def _png_header_only(path: Path, cols: int, rows: int) -> None:
    """A PNG whose header claims ``cols`` x ``rows`` pixels, with a token of pixel data: a
    decompression bomb's header, without the bomb."""
    ihdr = struct.pack(">II5B", cols, rows, 8, 0, 0, 0, 0)
    chunk = struct.pack(">I", len(ihdr)) + b"IHDR" + ihdr + struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
    data = zlib.compress(bytes(1000))
    idat = struct.pack(">I", len(data)) + b"IDAT" + data + struct.pack(">I", zlib.crc32(b"IDAT" + data))
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk + idat)


def test_that_an_image_of_absurd_size_is_refused_from_its_header_naming_the_file(folder: Path) -> None:
    _png_header_only(folder / "frame_002.png", 100_000, 100_000)
    with FolderSource(folder, frame_rate_hz=10.0) as source:
        assert source.read() is not None and source.read() is not None
        with pytest.raises(MalformedFrame, match=r"frame_002\.png: 100000 x 100000 pixels \(10000 Mpx\) is more than"):
            source.read()
        assert source.malformed == 1
        got = source.read()  # a flight counts it and goes on with the next image
        assert got is not None and got.index == 3 and np.array_equal(got.frame, _frame(3))


def test_that_an_absurd_first_image_is_an_error_when_the_folder_opens(folder: Path) -> None:
    _png_header_only(folder / "frame_000.png", 30_000, 30_000)
    with pytest.raises(SourceError, match=r"frame_000\.png: 30000 x 30000 pixels"):
        FolderSource(folder, frame_rate_hz=10.0)


def test_that_an_image_file_too_large_to_be_a_frame_is_not_read(folder: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(camera_sources, "MAX_IMAGE_BYTES", 1000)  # the frames here are ~100 bytes
    (folder / "frame_001.png").write_bytes(bytes(2000))
    with FolderSource(folder, frame_rate_hz=10.0) as source:
        source.read()
        with pytest.raises(MalformedFrame, match=r"frame_001\.png: .* MiB is more than an image frame can be"):
            source.read()


def test_that_malformed_images_are_skipped_one_by_one_and_counted(folder: Path) -> None:
    cv.write_png(folder / "frame_001.png", _frame(1, rows=ROWS + 2))
    (folder / "frame_002.png").write_bytes(b"not a png")
    with FolderSource(folder, frame_rate_hz=10.0) as source:
        got, errors = [], []
        with pytest.raises(EndOfSource):
            for _ in range(10):
                try:
                    f = source.read()
                    assert f is not None
                    got.append(f.index)
                except MalformedFrame as exc:
                    errors.append(str(exc))
    assert got == [0, 3] and source.malformed == 2
    assert "frame_001.png" in errors[0] and "same size" in errors[0] and "frame_002.png" in errors[1]


@pytest.mark.parametrize("kind", ["folder", "video"])
def test_that_a_folder_or_video_opened_as_a_camera_is_paced_at_its_frame_rate(kind: str, folder: Path, video: Path) -> None:
    for i in range(4, 10):
        cv.write_png(folder / f"frame_{i:03d}.png", _frame(i))
    rate_hz = 20.0 if kind == "folder" else FPS
    n = 10
    source = open_source(str(folder), frame_rate_hz=rate_hz) if kind == "folder" else open_source(str(video))
    with source:
        t0 = time.monotonic()
        arrivals, stamps, polls = [], [], 0
        while len(stamps) < n:
            f = source.read(timeout_s=0.01)  # as the flight loop polls
            polls += 1
            if f is not None:
                arrivals.append(time.monotonic() - t0)
                stamps.append(f.t_s)
    expected_s = (n - 1) / rate_hz
    assert expected_s - 0.005 <= arrivals[-1] <= expected_s + 0.15  # a camera's pace, not a firehose
    assert np.allclose(np.diff(stamps), 1.0 / rate_hz, atol=2e-3)  # the source's own clock
    arrival_steps = np.diff(arrivals)
    assert arrival_steps.min() >= 1.0 / rate_hz - 0.005  # no burst
    assert polls > 2 * n  # reads between frames time out (None) instead of blocking


def test_that_an_unpaced_folder_is_read_as_fast_as_asked(folder: Path) -> None:
    with open_source(str(folder), frame_rate_hz=1.0, paced=False) as source:
        t0 = time.monotonic()
        frames = _read_all(source)
    assert len(frames) == 4 and time.monotonic() - t0 < 0.5  # 3 s of frames at 1 Hz


def test_that_image_size_is_read_from_the_header_of_every_supported_kind(tmp_path: Path) -> None:
    bgr = RNG.integers(0, 255, (37, 53, 3), dtype=np.uint8)
    for suffix in sorted(IMAGE_SUFFIXES):
        path = tmp_path / f"a{suffix}"
        cv.write_png(path, bgr[..., 0] if suffix == ".pgm" else bgr)  # imwrite: the suffix picks the format
        assert image_size_px(path) == (37, 53), suffix
    (tmp_path / "junk.png").write_bytes(b"junk")
    assert image_size_px(tmp_path / "junk.png") is None
