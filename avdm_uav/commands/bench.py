"""``avdm-uav bench``: AVDM.step and the multiscale detector ``avdm-ms`` against OpenCV
Farneback on the same frames, one core.

Each round times the three in turn on the same frames, by the wall clock and by the thread's
own CPU time (``time.thread_time``: what the machine's other work does not inflate, the
figure to compare on a shared machine); the medians over the rounds are reported. OpenCV
runs single-threaded (``avdm_common.cv``), so its CPU time is all its work."""

from __future__ import annotations

import json
import math
import statistics
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from avdm_common import cv
from avdm_common.errors import ConfigError
from avdm_uav.detectors import get_detector
from avdm_uav.detectors.config import FarnebackConfig
from avdm_uav.model import AVDM, AVDMConfig

MAX_PIXELS = 1920 * 1080  # 200 frames of this are ~400 MB (the command line holds the same limit)


@dataclass(frozen=True)
class BenchRow:
    rows: int
    cols: int
    avdm_fps: float
    farneback_fps: float
    ratio: float
    avdm_us_per_frame: float
    farneback_us_per_frame: float
    avdm_memory_bytes: int
    ms_fps: float  # avdm-ms (get_detector("avdm-ms", config)): every scale, pooling and blend
    ms_ratio: float  # Farneback's time per frame over avdm-ms's
    ms_us_per_frame: float
    ms_memory_bytes: int
    cpu_ratio: float  # Farneback's CPU time per frame over AVDM.step's (thread CPU time, medians of the rounds)
    ms_cpu_ratio: float  # ... over avdm-ms's
    avdm_cpu_us_per_frame: float
    ms_cpu_us_per_frame: float
    farneback_cpu_us_per_frame: float


def texture_frames(shape: tuple[int, int], n: int, seed: int = 0, speed_px: float = 0.75) -> np.ndarray:
    """A seeded blurred-noise texture drifting down the rows, as uint8 frames (n, H, W)."""
    rng = np.random.default_rng(seed)
    h, w = shape
    tall = h + math.ceil(speed_px * n) + 8
    base = rng.random((tall, w))
    # Smooth with a separable 5-tap binomial so the texture has structure at a few pixels.
    k = np.array([1, 4, 6, 4, 1], float) / 16.0
    for axis in (0, 1):
        base = np.apply_along_axis(lambda v: np.convolve(v, k, mode="same"), axis, base)
    base = (base - base.min()) / (base.max() - base.min())
    rows = np.arange(h, dtype=float)
    frames = np.empty((n, h, w), np.uint8)
    for i in range(n):
        y = rows + (tall - h - 4) - speed_px * i  # scene moves toward increasing row index
        y0 = np.floor(y).astype(int)
        f = (y - y0)[:, None]
        img = (1 - f) * base[y0] + f * base[y0 + 1]
        frames[i] = np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)
    return frames


def _time(fn, frames: np.ndarray, min_s: float) -> tuple[float, float]:
    """(wall seconds, thread CPU seconds) per frame, looping over ``frames`` for at least ``min_s``."""
    n = 0
    t0 = time.perf_counter()
    c0 = time.thread_time()
    while True:
        for i in range(1, frames.shape[0]):
            fn(i)
        n += frames.shape[0] - 1
        dt = time.perf_counter() - t0
        if dt >= min_s:
            return dt / n, (time.thread_time() - c0) / n


def bench_size(shape: tuple[int, int], config: AVDMConfig, seconds: float = 1.0, rounds: int = 5) -> BenchRow:
    frames = texture_frames(shape, 200)
    model = AVDM(config, shape)
    ms = get_detector("avdm-ms", config, None, shape)
    fb = FarnebackConfig()

    def avdm_step(i: int) -> None:
        model.step(frames[i])

    def ms_step(i: int) -> None:
        ms.step(frames[i])

    def farneback_step(i: int) -> None:
        cv.farneback_flow(frames[i - 1], frames[i], fb.pyr_scale, fb.levels, fb.winsize, fb.iterations, fb.poly_n, fb.poly_sigma)

    avdm_step(1)
    ms_step(1)
    farneback_step(1)  # warm all three (JIT compile, OpenCV buffers)
    times: dict[str, list[tuple[float, float]]] = {"avdm": [], "ms": [], "farneback": []}
    for _ in range(rounds):  # interleaved rounds; the median resists a busy neighbour
        times["avdm"].append(_time(avdm_step, frames, seconds / rounds))
        times["ms"].append(_time(ms_step, frames, seconds / rounds))
        times["farneback"].append(_time(farneback_step, frames, seconds / rounds))
    wall = {k: statistics.median(t for t, _ in v) for k, v in times.items()}
    cpu = {k: statistics.median(c for _, c in v) for k, v in times.items()}
    a, m, f = wall["avdm"], wall["ms"], wall["farneback"]
    return BenchRow(
        shape[0], shape[1], 1.0 / a, 1.0 / f, f / a, a * 1e6, f * 1e6, model.memory_bytes,
        1.0 / m, f / m, m * 1e6, int(getattr(ms, "memory_bytes", 0)),
        cpu["farneback"] / cpu["avdm"], cpu["farneback"] / cpu["ms"],
        cpu["avdm"] * 1e6, cpu["ms"] * 1e6, cpu["farneback"] * 1e6,
    )  # fmt: skip


def run(
    sizes: tuple[tuple[int, int], ...] = ((66, 60), (240, 320)),
    config: AVDMConfig | None = None,
    seconds: float = 4.0,
    json_path: Path | None = None,
) -> list[BenchRow]:
    if not (math.isfinite(seconds) and seconds > 0):  # NaN never ends the timing loop
        raise ConfigError(f"bench: seconds must be a finite number > 0, got {seconds!r}")
    for n_rows, n_cols in sizes:
        if not (n_rows >= 8 and n_cols >= 1 and n_rows * n_cols <= MAX_PIXELS):
            raise ConfigError(f"bench: size {n_cols}x{n_rows} is out of range (at least 8 rows, at most {MAX_PIXELS} pixels)")
    config = config if config is not None else AVDMConfig()
    rows = [bench_size(s, config, seconds) for s in sizes]
    print("AVDM.step and avdm-ms vs OpenCV Farneback, same frames, single thread (median of 5 interleaved rounds)")
    print(
        f"{'size':>9}  {'AVDM fps':>10}  {'ratio':>6}  {'AVDM us':>8}  {'avdm-ms fps':>11}  {'ratio':>6}  {'ms us':>8}"
        f"  {'Farneback fps':>13}  {'state KiB':>9}  {'ms KiB':>8}  {'CPU-time ratios AVDM / ms':>25}"
    )
    for r in rows:
        print(
            f"{r.cols:>4}x{r.rows:<4}  {r.avdm_fps:>10.0f}  {r.ratio:>5.1f}x  {r.avdm_us_per_frame:>8.1f}"
            f"  {r.ms_fps:>11.0f}  {r.ms_ratio:>5.1f}x  {r.ms_us_per_frame:>8.1f}  {r.farneback_fps:>13.0f}"
            f"  {r.avdm_memory_bytes / 1024:>9.1f}  {r.ms_memory_bytes / 1024:>8.1f}  {r.cpu_ratio:>15.1f}x / {r.ms_cpu_ratio:.1f}x"
        )
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps([asdict(r) for r in rows], indent=2) + "\n")
    return rows
