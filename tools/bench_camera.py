"""Frames per second of ``Camera.render`` on one core: the default camera, level and rotating, on four worlds.

    .venv/bin/python tools/bench_camera.py [--seconds 2] [--json runs/bench_camera.json]

The camera flies at 2 m/s, 1 m above the ground, one frame per 1/200 s, over flat ground
(and, for snow-rock, the default mountain too), body-fixed, either level (pitch = roll = 0,
the renderer's old arithmetic) or rotating as a multirotor in gusts: pitch
``-5 + 8 sin(2 pi 0.5 t)`` deg (nose down to accelerate, -13..+3) and roll
``5 sin(2 pi 0.7 t + 1)`` deg, so every frame is pitched and rolled. Rendering is timed
alone (median of five rounds per case), world construction is not. 320 x 240 uses a
0.4 deg pitch (2 deg would not fit).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from sim_bridge.camera import Camera, CameraConfig
from sim_bridge.terrain import Terrain, TerrainConfig, TerrainKind
from sim_bridge.textures import GroundTexture, TextureConfig, TextureKind

SIZES = ((66, 60, 2.0), (240, 320, 0.4))  # (rows, cols, pixel pitch in degrees): 132 x 120 and 96 x 128 deg
SPEED_M_S = 2.0
AGL_M = 1.0
ATTITUDES = ("level", "rotating")


@dataclass(frozen=True)
class CameraBenchRow:
    rows: int
    cols: int
    texture: str
    terrain: str
    attitude: str  # level (pitch = roll = 0) or rotating (see the module docstring)
    fps: float
    us_per_frame: float


def _pin_to_one_core() -> None:
    if hasattr(os, "sched_setaffinity"):
        cpus = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpus[-1]})


def attitude_path(frames: int, frame_rate_hz: float, attitude: str) -> tuple[np.ndarray, np.ndarray]:
    """(pitch_rad, roll_rad) per frame: zeros (level) or the rotating case's wobble."""
    if attitude == "level":
        return np.zeros(frames), np.zeros(frames)
    t_s = np.arange(frames) / frame_rate_hz
    pitch_rad = np.radians(-5.0 + 8.0 * np.sin(2 * np.pi * 0.5 * t_s))
    roll_rad = np.radians(5.0 * np.sin(2 * np.pi * 0.7 * t_s + 1.0))
    return pitch_rad, roll_rad


def bench_case(
    camera: Camera, terrain: Terrain, seconds: float, attitude: str = "level", rounds: int = 5, frames: int = 2000
) -> float:
    """Seconds per rendered frame (median over rounds) along a straight flight."""
    x_m = np.arange(frames) * (SPEED_M_S / camera.config.frame_rate_hz)
    alt_m = np.asarray(terrain.height_m(x_m)) + AGL_M
    pitch_rad, roll_rad = attitude_path(frames, camera.config.frame_rate_hz, attitude)
    path = list(zip(x_m.tolist(), alt_m.tolist(), strict=True))
    poses = list(zip(x_m.tolist(), alt_m.tolist(), pitch_rad.tolist(), roll_rad.tolist(), strict=True))
    camera.render(0.0, 0.0, path[0][1], 0, 0.01, 0.01)  # compile or load the kernels
    per_round: list[float] = []
    for _ in range(rounds):
        n = 0
        t0 = time.perf_counter()
        while True:
            if attitude == "level":  # today's call, as every caller made it before the camera rotated
                for k, (x, alt) in enumerate(path):
                    camera.render(x, 0.0, alt, k)
            else:
                for k, (x, alt, pitch, roll) in enumerate(poses):
                    camera.render(x, 0.0, alt, k, pitch, roll)
            n += frames
            elapsed = time.perf_counter() - t0
            if elapsed >= seconds / rounds:
                break
        per_round.append(elapsed / n)
    return statistics.median(per_round)


def bench_camera(seconds: float = 2.0, json_path: Path | None = None, pin: bool = True) -> list[CameraBenchRow]:
    """Time Camera.render for each size over the benchmark's worlds, level and rotating; print a table."""
    if pin:
        _pin_to_one_core()
    flat = Terrain(TerrainConfig())
    mountain = Terrain(TerrainConfig(kind=TerrainKind.MOUNTAIN))
    grating = GroundTexture(TextureConfig(kind=TextureKind.SINE))
    checkerboard = GroundTexture(TextureConfig(kind=TextureKind.CHECKERBOARD))
    snow = GroundTexture(TextureConfig(kind=TextureKind.SNOW_ROCK))
    worlds = (
        ("sine", "flat", flat, grating),
        ("checker", "flat", flat, checkerboard),
        ("snow-rock", "flat", flat, snow),
        ("snow-rock", "mountain", mountain, snow),
    )
    results = []
    for rows, cols, pitch_deg in SIZES:
        config = CameraConfig(rows=rows, cols=cols, pixel_pitch_deg=pitch_deg)
        for texture_name, terrain_name, terrain, texture in worlds:
            camera = Camera(config, terrain, texture)
            for attitude in ATTITUDES:
                s = bench_case(camera, terrain, seconds, attitude)
                results.append(CameraBenchRow(rows, cols, texture_name, terrain_name, attitude, 1.0 / s, s * 1e6))
    print("Camera.render, default camera (supersample 3, acceptance = pitch, noise, body mount), one core, 1 m above ground")
    print(f"{'size':>9}  {'texture':>10}  {'terrain':>9}  {'attitude':>9}  {'frames/s':>9}  {'us/frame':>9}")
    for r in results:
        print(f"{r.cols:>4}x{r.rows:<4}  {r.texture:>10}  {r.terrain:>9}  {r.attitude:>9}  {r.fps:>9.0f}  {r.us_per_frame:>9.1f}")
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps([asdict(r) for r in results], indent=2) + "\n")
    return results


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="timing per case (default 2)")
    parser.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = parser.parse_args(argv)
    bench_camera(args.seconds, args.json)


if __name__ == "__main__":
    main()
