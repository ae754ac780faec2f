"""How often the companion's texture test (``avdm_uav/confidence.py``) finds texture, by frame rate.

    PYTHONPATH=. python tools/texture_test_rates.py [--out runs/texture_test_rates.json]

The test counts as texture the part of the region's variance that correlates over one pixel
along the motion axis, or over one frame at the shift the texture moved by (whole pixels, up to
``max_shift_px``). Until the shift was searched (the same pixel only), a texture finer than
about two pixels that moves more than about a pixel per frame correlated over neither, so at a
slow camera it read as noise and the companion marked the estimate invalid
(``no-texture-above-noise``): at 30 frames/s gravel from 100 deg/s and dots at 50, at 60
frames/s gravel from 220. This runs the test on the companion's 30 x 60 region (box pixels, 1 %
noise) over the generated textures (seed 101, 6 deg features) at 50-400 deg/s and 30, 60 and
200 frames/s, and prints the share of frames found textured after the first third (the
smoothing's start-up).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

from avdm_uav.confidence import ConfidenceConfig, TextureConfidence
from avdm_uav.stimuli import Eye, Imaging, Texture, TextureKind, texture_frames

KINDS = ("pink", "dots", "grass", "gravel")
SPEEDS_DEG_S = (50.0, 100.0, 220.0, 400.0)
RATES_HZ = (30.0, 60.0, 200.0)


def textured_share(kind: str, omega_deg_s: float, rate_hz: float, seconds: float = 0.6) -> float:
    eye = dataclasses.replace(Eye(30, 60, 2.0, rate_hz), imaging=Imaging.BOX)
    frames = texture_frames(Texture(TextureKind(kind), omega_deg_s, seed=101), eye, int(rate_hz * seconds))
    noisy = np.clip(frames + 0.01 * np.random.default_rng(1).standard_normal(frames.shape), 0.0, 1.0).astype(np.float32)
    test = TextureConfidence(ConfidenceConfig(), eye.pixel_pitch_deg)
    found = [test.update(f, i / rate_hz).confident for i, f in enumerate(noisy)]
    return float(np.mean(found[len(found) // 3 :]))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("runs/texture_test_rates.json"))
    a = ap.parse_args(argv)
    table = {f"{r:g}": {k: {f"{w:g}": textured_share(k, w, r) for w in SPEEDS_DEG_S} for k in KINDS} for r in RATES_HZ}
    print("share of frames the texture test finds textured (kind @ deg/s)")
    for rate, by_kind in table.items():
        print(f"  {rate:>3s} Hz  " + "  ".join(f"{k}@{w}: {v:.2f}" for k, row in by_kind.items() for w, v in row.items()))
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(table, indent=1) + "\n")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
