"""Speed work on a flight's hot paths must not change a single bit: the simulator's rendered
frames and the companion's texture confidence give what ``data/sim_speed_identity.npz``
recorded.

The fixture was recorded from the code before the lockstep speed-up (commit 8409af7) by
running this module as a script from the repository's root
(``python -m tests.unit.test_sim_speed_identity``), which rewrites it; do that only for a
change that is *meant* to change frames or verdicts, and say so. Re-recorded since: the
verdicts, when the texture test's frame-to-frame correlation was taken at the shift the
texture moved by (fine ground at 30-60 frames/s; the frames' digests unchanged).

Frames: the cameras of ``snow_mountain`` (snow-rock, the 2-D texture path), ``mountain`` and
``grating_hills`` (gratings: one value per row) over their terrains and seeds, level, pitched,
rolled, and rolled far enough to lift rays above the horizon, each frame's SHA-256 (uint8,
noise included) and the noise-free intensity's. Confidence: ``TextureConfidence.update`` on
seeded moving textures as uint8, uint16, float32 and float64 regions of interest, with a
non-finite frame, a narrower frame, a frozen (repeated) frame, repeated and backward times and
rotations; every field of every verdict.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np

from avdm_uav.confidence import ConfidenceConfig, TextureConfidence
from sim_bridge.camera import Camera
from sim_bridge.scenario import load_scenario
from sim_bridge.terrain import Terrain
from sim_bridge.textures import GroundTexture

FIXTURE = Path(__file__).parent / "data" / "sim_speed_identity.npz"
SCENARIOS = Path(__file__).resolve().parents[2] / "configs" / "scenarios"
CAMERAS = ("snow_mountain", "mountain", "grating_hills")
N_FRAMES = 48
VERDICT_FIELDS = ("texture_energy", "noise_energy", "snr", "confident", "motion_snr", "level")


def _digest(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


def _frame_digests(name: str) -> list[str]:
    """Frames and intensities of ``name``'s camera along a seeded path (about 1 s of flight)."""
    sc = load_scenario(SCENARIOS / f"{name}.yaml")
    c, seeds = sc.config, sc.seeds
    terrain = Terrain(c.terrain, seed=seeds.terrain, base_dir=sc.base_dir)
    camera = Camera(c.camera, terrain, GroundTexture(c.texture, seed=seeds.texture, base_dir=sc.base_dir), seed=seeds.noise)
    rng = np.random.default_rng(11)
    out = []
    for k in range(N_FRAMES):
        x_m = 14.0 + 0.015 * k
        altitude_m = float(terrain.height_m(x_m)) + 0.6 + 0.5 * math.sin(k / 9.0)
        pitch = 0.0 if k % 3 == 0 else float(rng.normal(0.0, 0.12))
        roll = 0.0 if k % 4 == 0 else float(rng.normal(0.0, 0.06))
        if k % 16 == 5:
            roll = 0.6  # rays above the horizon at the side
        y_m = float(rng.normal(0.0, 0.4))
        out.append(_digest(camera.render(x_m, y_m, altitude_m, k, pitch, roll)))
        if k % 4 == 0:
            out.append(_digest(camera.render_intensity(x_m, y_m, altitude_m, pitch, roll)))
    return out


def _roi(base: np.ndarray, k: int, rows: int, kind: int, rng: np.random.Generator) -> np.ndarray:
    frame = base[k : k + rows] + rng.normal(0.0, 0.02, (rows, base.shape[1]))
    if kind == 0:
        return np.clip(np.rint(frame * 255.0), 0, 255).astype(np.uint8)
    if kind == 1:
        return np.clip(np.rint(frame * 65535.0), 0, 65535).astype(np.uint16)
    return frame.astype(np.float32) if kind == 2 else frame


def _verdicts() -> np.ndarray:
    """(updates, fields) float64: every verdict of the seeded streams."""
    rng = np.random.default_rng(5)
    rows_out = []
    for stream in range(8):
        rows, cols = (30, 60) if stream < 4 else (int(rng.integers(6, 40)), int(rng.integers(3, 70)))
        kind = stream % 4
        conf = TextureConfidence(ConfidenceConfig(max_shift_px=int(rng.integers(1, 11))), 2.0)
        base = rng.random((rows + 60, cols))
        t_s = 0.0
        prev = None
        for k in range(60):
            t_s += float(rng.choice([0.005, 0.005, 0.005, 0.01, 0.0, -0.005]))
            roi = _roi(base, k // 2, rows, kind, rng)
            if k == 21 and kind >= 2:
                roi[1, 0] = np.nan
            if k == 33:
                roi = roi[:, : max(1, cols - 2)]
            if k == 40 and prev is not None:
                roi = prev  # a frozen sensor: the very same pixels
            prev = roi
            rotation_deg_s = float(rng.normal(0.0, 250.0)) if k % 3 else math.nan
            v = conf.update(roi, t_s, rotation_deg_s)
            rows_out.append([float(getattr(v, f)) for f in VERDICT_FIELDS])
    return np.array(rows_out, dtype=np.float64)


def _record() -> dict[str, np.ndarray]:
    out = {f"frames_{name}": np.array(_frame_digests(name)) for name in CAMERAS}
    out["verdicts"] = _verdicts()
    return out


def test_that_the_rendered_frames_are_those_recorded_before_the_speed_up() -> None:
    ref = np.load(FIXTURE)
    for name in CAMERAS:
        got = _frame_digests(name)
        want = [str(d) for d in ref[f"frames_{name}"]]
        bad = [k for k, (a, b) in enumerate(zip(got, want, strict=True)) if a != b]
        assert not bad, f"{name}: {len(bad)} of {len(want)} frames differ (first at {bad[0]})"


def test_that_the_texture_confidence_gives_the_verdicts_recorded_before_the_speed_up() -> None:
    want = np.load(FIXTURE)["verdicts"]
    got = _verdicts()
    assert got.shape == want.shape
    assert np.isfinite(want[:, 4]).sum() > 100  # the motion test really ran
    assert got.tobytes() == want.tobytes(), (
        f"{int((~((got == want) | (np.isnan(got) & np.isnan(want)))).any(axis=1).sum())} verdicts differ"
    )


if __name__ == "__main__":
    np.savez_compressed(FIXTURE, **_record())
    print(f"wrote {FIXTURE}")
