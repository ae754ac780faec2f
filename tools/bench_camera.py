"""Frames per second of ``Camera.render`` on one core: default camera, grating and snow-rock.

    .venv/bin/python tools/bench_camera.py [--seconds 2] [--json runs/bench_camera.json]

The camera flies at 2 m/s, 1 m above the ground, one frame per 1/200 s, over flat ground
(and, for snow-rock, the default mountain too); rendering is timed alone (median of five
rounds per case), world construction is not. 320 x 240 uses a 0.4 deg pitch (2 deg would not fit).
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


@dataclass(frozen=True)
class CameraBenchRow:
    rows: int
    cols: int
    texture: str
    terrain: str
    fps: float
    us_per_frame: float


def _pin_to_one_core() -> None:
    if hasattr(os, "sched_setaffinity"):
        cpus = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpus[-1]})


def bench_case(camera: Camera, terrain: Terrain, seconds: float, rounds: int = 5, frames: int = 2000) -> float:
    """Seconds per rendered frame (median over rounds) along a straight flight."""
    x_m = np.arange(frames) * (SPEED_M_S / camera.config.frame_rate_hz)
    alt_m = np.asarray(terrain.height_m(x_m)) + AGL_M
    path = list(zip(x_m.tolist(), alt_m.tolist(), strict=True))
    camera.render(0.0, 0.0, path[0][1], 0)  # compile or load the kernels
    per_round: list[float] = []
    for _ in range(rounds):
        n = 0
        t0 = time.perf_counter()
        while True:
            for k, (x, alt) in enumerate(path):
                camera.render(x, 0.0, alt, k)
            n += frames
            elapsed = time.perf_counter() - t0
            if elapsed >= seconds / rounds:
                break
        per_round.append(elapsed / n)
    return statistics.median(per_round)


def bench_camera(seconds: float = 2.0, json_path: Path | None = None, pin: bool = True) -> list[CameraBenchRow]:
    """Time Camera.render for each size over the benchmark's worlds; print a table."""
    if pin:
        _pin_to_one_core()
    flat = Terrain(TerrainConfig())
    mountain = Terrain(TerrainConfig(kind=TerrainKind.MOUNTAIN))
    grating = GroundTexture(TextureConfig(kind=TextureKind.SINE))
    snow = GroundTexture(TextureConfig(kind=TextureKind.SNOW_ROCK))
    worlds = (("sine", "flat", flat, grating), ("snow-rock", "flat", flat, snow), ("snow-rock", "mountain", mountain, snow))
    results = []
    for rows, cols, pitch_deg in SIZES:
        config = CameraConfig(rows=rows, cols=cols, pixel_pitch_deg=pitch_deg)
        for texture_name, terrain_name, terrain, texture in worlds:
            s = bench_case(Camera(config, terrain, texture), terrain, seconds)
            results.append(CameraBenchRow(rows, cols, texture_name, terrain_name, 1.0 / s, s * 1e6))
    print("Camera.render, default camera (supersample 3, acceptance = pitch, noise), one core, 1 m above ground")
    print(f"{'size':>9}  {'texture':>10}  {'terrain':>9}  {'frames/s':>9}  {'us/frame':>9}")
    for r in results:
        print(f"{r.cols:>4}x{r.rows:<4}  {r.texture:>10}  {r.terrain:>9}  {r.fps:>9.0f}  {r.us_per_frame:>9.1f}")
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
