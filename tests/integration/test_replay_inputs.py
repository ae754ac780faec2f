"""``avdm-uav replay`` over sources that are too big: frames streamed one at a time, absurd
images refused from their headers, resampling that would explode refused (issue #11 item 12)."""

from __future__ import annotations

import json
import struct
import tracemalloc
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from avdm_uav.cli import main
from avdm_uav.commands import replay as replay_cmd

RATE_HZ = 200
ROWS, COLS = 660, 600  # 0.2 deg/px: 132 deg across the rows, resampled to the model's 66 x 60 at 2 deg
N_IMAGES = 60


def _grating(k: int, rows: int = ROWS, cols: int = COLS, pitch_deg: float = 0.2) -> np.ndarray:
    y_deg = np.arange(rows)[:, None] * pitch_deg - 150.0 * k / RATE_HZ
    img = np.repeat(127.0 + 100.0 * np.sin(2 * np.pi * y_deg / 30.0), cols, axis=1).astype(np.uint8)
    return img + np.random.default_rng(k).integers(0, 3, img.shape).astype(np.uint8)  # no tiny PNGs


def _bomb_png(path: Path, cols: int, rows: int) -> None:
    """A PNG whose header claims ``cols`` x ``rows`` pixels (a decompression bomb's header)."""
    ihdr = struct.pack(">II5B", cols, rows, 8, 0, 0, 0, 0)
    data = zlib.compress(bytes(4096))
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n"
        + struct.pack(">I", 13) + b"IHDR" + ihdr + struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
        + struct.pack(">I", len(data)) + b"IDAT" + data + struct.pack(">I", zlib.crc32(b"IDAT" + data))
    )  # fmt: skip


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("big") / "frames"
    d.mkdir()
    for k in range(N_IMAGES):
        cv2.imwrite(str(d / f"img_{k:04d}.png"), _grating(k))
    return d


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    rc = main(argv)
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return rc, err


def test_that_replay_holds_one_frame_at_a_time_not_the_whole_folder(folder: Path, tmp_path: Path) -> None:
    replay_cmd.run(folder, tmp_path / "warm", rate_hz=RATE_HZ, fov_deg=132.0, quiet=True)  # compile, caches
    tracemalloc.start()
    try:
        doc = replay_cmd.run(folder, tmp_path / "r", rate_hz=RATE_HZ, fov_deg=132.0, quiet=True)
        peak_b = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    all_frames_b = N_IMAGES * ROWS * COLS  # what holding every decoded frame would take: 24 MB
    assert doc["summary"]["frames"] == N_IMAGES and (doc["model"]["rows"], doc["model"]["cols"]) == (66, 60)
    assert doc["summary"]["omega_median_deg_s"] == pytest.approx(150.0, rel=0.05)
    assert peak_b < all_frames_b / 3, f"peak {peak_b / 1e6:.1f} MB"  # measured: 1.7 MB


def test_that_a_folder_whose_first_image_is_absurdly_large_exits_2_naming_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    d = tmp_path / "frames"
    d.mkdir()
    _bomb_png(d / "img_0000.png", 100_000, 100_000)
    cv2.imwrite(str(d / "img_0001.png"), _grating(1, 66, 60, 2.0))
    rc, err = _run(["replay", str(d), "--out", str(tmp_path / "r"), "--rate", "200"], capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert err.startswith("avdm-uav replay: error: ") and "img_0000.png: 100000 x 100000 pixels" in err
    assert not (tmp_path / "r" / "replay.json").exists()


def test_that_an_absurd_image_later_in_a_folder_stops_the_replay_there_and_names_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    d = tmp_path / "frames"
    d.mkdir()
    for k in range(30):
        cv2.imwrite(str(d / f"img_{k:04d}.png"), _grating(k, 66, 60, 2.0))
    _bomb_png(d / "img_0020.png", 30_000, 30_000)
    rc, err = _run(["replay", str(d), "--out", str(tmp_path / "r"), "--rate", "200"], capsys)
    doc = json.loads((tmp_path / "r" / "replay.json").read_text())
    assert rc == 0 and doc["summary"]["frames"] == 20
    assert "img_0020.png: 30000 x 30000 pixels" in doc["problem"] and "img_0020.png" in err


@pytest.mark.parametrize(
    ("args", "option"), [(["--pixel-pitch-deg", "30"], "--pixel-pitch-deg"), (["--fov-deg", "0.5"], "--fov-deg")]
)
def test_that_a_field_of_view_that_would_resample_to_an_absurd_frame_exits_2_naming_the_option(
    folder: Path, tmp_path: Path, args: list[str], option: str, capsys: pytest.CaptureFixture[str]
) -> None:
    rc, err = _run(["replay", str(folder), "--out", str(tmp_path / "r"), "--rate", "200", *args], capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert f"error: {option}: " in err and f"{ROWS} x {COLS} pixels at the model's pitch would be" in err
