"""How well the model's estimate follows the true v/h, by region of interest.

Flies the camera level (no controller) over a scenario's terrain and, for each number of
central rows fed to the model, reports the gain d(estimate)/d(true v/h), the lag of best
correlation, and the relative variation of both. This is the measurement behind the
companion's default ``roi_rows`` (docs/SITL.md).

    python tools/level_flight_gain.py [--scenario configs/scenarios/grating_hills.yaml] [--rows 66 40 30 16] [--json PATH]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from avdm_uav.model import AVDM
from avdm_uav.settings import load_settings
from sim_bridge.camera import Camera
from sim_bridge.scenario import load_scenario
from sim_bridge.terrain import Terrain
from sim_bridge.textures import GroundTexture

REPO = Path(__file__).resolve().parents[1]


def measure(scenario_path: Path, rows_list: list[int], seconds: float = 12.0, altitude_agl_m: float | None = None) -> list[dict]:
    s = load_scenario(scenario_path)
    loaded = load_settings(scenario_path)
    model_config = loaded.model
    c = s.config
    terrain = Terrain(c.terrain, seed=s.seeds.terrain, base_dir=s.base_dir)
    texture = GroundTexture(c.texture, seed=s.seeds.texture, base_dir=s.base_dir)
    camera = Camera(c.camera, terrain, texture, seed=s.seeds.noise)
    v = loaded.settings.companion.cruise_m_s
    alt = (altitude_agl_m or c.start_agl_m) + float(terrain.height_m(0.0))
    rate = c.camera.frame_rate_hz
    n = round(seconds * rate)
    x0 = c.terrain.lead_in_m + 2.0
    frames = [camera.render(x0 + v * k / rate, 0.0, alt, k) for k in range(n)]
    truth = np.array([v / (alt - float(terrain.height_m(x0 + v * k / rate))) * 180 / math.pi for k in range(n)])
    out = []
    for rows in rows_list:
        r0 = (c.camera.rows - rows) // 2
        model = AVDM(dataclasses.replace(model_config, rows=rows), (rows, c.camera.cols))
        est = np.array(
            [model.step(np.ascontiguousarray(f[r0 : r0 + rows]), (k + 1) / rate).omega_deg_s for k, f in enumerate(frames)]
        )
        keep = slice(100, None)
        e, t = est[keep], truth[keep]
        ok = np.isfinite(e)
        lags = range(-40, 41)
        corr = [np.corrcoef(e[ok][60:-60], np.roll(t[ok], lag)[60:-60])[0, 1] for lag in lags]
        lag = list(lags)[int(np.argmax(corr))]
        gain = float(np.polyfit(np.roll(t[ok], lag)[60:-60], e[ok][60:-60], 1)[0])
        out.append({
            "rows": rows, "field_deg": rows * c.camera.effective_pixel_pitch_deg, "gain": gain, "lag_frames": lag,
            "lag_s": lag / rate, "rel_std_estimate": float(np.std(e[ok]) / np.mean(e[ok])),
            "rel_std_truth": float(np.std(t) / np.mean(t)), "mean_estimate_deg_s": float(np.mean(e[ok])),
            "mean_truth_deg_s": float(np.mean(t)), "valid_fraction": float(np.mean(ok)),
        })  # fmt: skip
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", type=Path, default=REPO / "configs" / "scenarios" / "grating_hills.yaml")
    ap.add_argument("--rows", type=int, nargs="+", default=[66, 48, 40, 30, 20, 16])
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    rows = measure(args.scenario, args.rows)
    print(f"level flight over {args.scenario.name}: the estimate against the true v/h straight down")
    print(f"{'rows':>5} {'field':>7} {'gain':>6} {'lag':>7} {'rel std est':>11} {'rel std true':>12}")
    for r in rows:
        print(
            f"{r['rows']:>5} {r['field_deg']:>5.0f}d {r['gain']:>6.3f} {1000 * r['lag_s']:>5.0f}ms {r['rel_std_estimate']:>11.3f} {r['rel_std_truth']:>12.3f}"
        )
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
