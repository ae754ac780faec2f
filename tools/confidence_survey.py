"""The texture confidence over rendered ground, textured and bare, at several camera rates.

Renders the camera along a level pass (3 m/s, 0.75 m above the ground, with a pitch and roll
wobble that the rotation compensation is told about, as the body rates would), feeds the
region of interest the companion uses to ``TextureConfidence`` and prints, per ground and
rate, the texture and motion ratios (1st percentile and median) and the share of frames found
confident. The threshold (ratio 1: as much texture as noise) is physical, not fitted here.

    python tools/confidence_survey.py --out runs/confidence      # confidence.json
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from avdm_uav.confidence import ConfidenceConfig, TextureConfidence
from sim_bridge.scenario import load_scenario
from sim_bridge.world import SimWorld

CONFIGS = Path(__file__).resolve().parent.parent / "configs" / "scenarios"
GROUNDS = ("grating_hills", "mountain", "snow_mountain", "bare_stripes_along", "bare_uniform", "bare_noise")
BARE_FROM_M = 40.0  # the bare scenarios' pictures are textured for the first 30 m


def survey(name: str, rate_hz: float, seconds: float, seed: int) -> dict[str, float]:
    sc = load_scenario(CONFIGS / f"{name}.yaml", seed=seed)
    world = SimWorld(sc)
    cam, height = world.camera, world.terrain.height_m
    r0 = (cam.config.rows - 30) // 2
    tc = TextureConfidence(ConfidenceConfig(), cam.config.pixel_pitch_deg)
    x0 = BARE_FROM_M if name.startswith("bare") else 0.0
    tex, motion, confident = [], [], []
    for i in range(int(seconds * rate_hz)):
        t = i / rate_hz
        x = x0 + 3.0 * t
        pitch = -0.087 + 0.05 * math.sin(7 * t)
        roll = 0.05 * math.sin(5 * t + 1)
        q_deg_s = math.degrees(0.35 * math.cos(7 * t))  # d pitch / dt: what the body rates would say
        frame = cam.render(x, 0.05 * math.sin(2 * t), float(height(x)) + 0.75, i, pitch, roll)
        v = tc.update(frame[r0 : r0 + 30], t, q_deg_s)
        tex.append(v.snr)
        motion.append(v.motion_snr)
        confident.append(v.confident)
    a, b = np.array(tex[10:]), np.array(motion[10:])
    return {
        "texture_p1": float(np.percentile(a, 1)),
        "texture_median": float(np.median(a)),
        "motion_p1": float(np.nanpercentile(b, 1)),
        "motion_median": float(np.nanmedian(b)),
        "motion_max": float(np.nanmax(b)),
        "confident": float(np.mean(confident[10:])),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("runs/confidence"))
    ap.add_argument("--seconds", type=float, default=12.0)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--rates", default="200,60,30")
    args = ap.parse_args()
    rows = []
    for name in GROUNDS:
        for rate in (float(r) for r in args.rates.split(",")):
            r = {"ground": name, "rate_hz": rate, **survey(name, rate, args.seconds, args.seed)}
            rows.append(r)
            print(f"{name:20s} {rate:5g} Hz  texture p1 {r['texture_p1']:7.2f} median {r['texture_median']:7.2f}  "
                  f"motion p1 {r['motion_p1']:7.3f} median {r['motion_median']:7.3f} max {r['motion_max']:7.3f}  "
                  f"confident {100 * r['confident']:5.1f} %", flush=True)  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "confidence.json").write_text(json.dumps(rows, indent=2) + "\n")
    print(f"wrote {args.out / 'confidence.json'}")


if __name__ == "__main__":
    main()
