"""How much of the vehicle's rotation reaches the estimate, and how much rotation compensation removes.

    .venv/bin/python tools/derotation_response.py [--scenario configs/scenarios/flat.yaml] [--json runs/derotation.json]

A controlled experiment on the project's camera and model: the camera flies level over the
scenario's ground at its cruise speed and start height while pitching sinusoidally (3 deg at
0.5, 1, 2 and 4 Hz, so pitch rates up to 75 deg/s); the body rates reach the companion as
ATTITUDE messages at 100 Hz (millisecond stamps, as a real autopilot sends them). For each
frequency it prints the slope of the estimate's error (estimate - true v/h) against the pitch
rate without and with derotation (``avdm_uav.derotation``, the same object a flight uses),
the lag at which the raw error best follows the rate, and the share of the rotational error
removed, 1 - |slope with| / |slope without| (the issue's measure; target >= 80 %). In flight
the same slopes are confounded by the gusts' translational effects (``summary.json``'s
``rotation_removed``); here rotation is the only thing that varies.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from avdm_uav.companion import Companion
from avdm_uav.settings import load_settings
from avdm_uav.telemetry import VehicleTelemetry
from sim_bridge.scenario import load_scenario
from sim_bridge.world import SimWorld

REPO = Path(__file__).resolve().parents[1]
AMPLITUDE_DEG = 3.0
FREQUENCIES_HZ = (0.5, 1.0, 2.0, 4.0)
ATTITUDE_HZ = 100.0


class _Attitude:
    def __init__(self, t_s: float, q_rad_s: float) -> None:
        self.time_boot_ms, self.pitchspeed = round(t_s * 1000), q_rad_s
        self.roll = self.pitch = self.yaw = self.rollspeed = self.yawspeed = 0.0

    def get_type(self) -> str:
        return "ATTITUDE"


def _slope(x: np.ndarray, y: np.ndarray) -> float:
    ok = np.isfinite(x) & np.isfinite(y)
    return float(np.polyfit(x[ok], y[ok], 1)[0])


def measure(scenario_path: Path, seconds: float = 10.0) -> list[dict[str, float]]:
    world = SimWorld(load_scenario(scenario_path))
    loaded = load_settings(scenario_path)
    s = loaded.settings
    rate = s.camera.frame_rate_hz
    speed, alt = s.companion.cruise_m_s, world.state.altitude_m
    x0 = world.scenario.config.terrain.lead_in_m / 2
    rows = []
    for f_hz in FREQUENCIES_HZ:
        telemetry = VehicleTelemetry()
        derotated = Companion.build(loaded.model, s.companion, s.controller, s.camera, telemetry)
        n = round(seconds * rate)
        t = np.arange(1, n + 1) / rate
        amp = math.radians(AMPLITUDE_DEG)
        pitch = amp * np.sin(2 * math.pi * f_hz * t)
        q = amp * 2 * math.pi * f_hz * np.cos(2 * math.pi * f_hz * t)
        next_att = 0.0
        raw, out, true = [], [], []
        for k in range(n):
            while next_att <= t[k] + 1e-9:  # the autopilot's ATTITUDE stream, ahead of the frame
                telemetry.on_message(_Attitude(next_att, amp * 2 * math.pi * f_hz * math.cos(2 * math.pi * f_hz * next_att)), 0.0)
                next_att += 1.0 / ATTITUDE_HZ
            x = x0 + speed * t[k]
            frame = world.camera.render(x, 0.0, alt, k, float(pitch[k]), 0.0)
            est, _ = derotated.on_frame(frame, float(t[k]))
            out.append(est.omega_deg_s)
            raw.append(est.omega_deg_s + est.rotation_deg_s)
            true.append(speed / (alt - world.terrain.height_m(x)) * 180 / math.pi)
        keep = slice(round(rate), None)  # after the warm-up
        q_deg = np.degrees(q)[keep]
        err_raw = (np.array(raw) - np.array(true))[keep]
        err_out = (np.array(out) - np.array(true))[keep]
        without, with_ = _slope(q_deg, err_raw), _slope(q_deg, err_out)
        lags = range(0, 30)
        ok = np.isfinite(err_raw)
        lag = max(lags, key=lambda j: np.corrcoef(err_raw[ok][30:], np.roll(q_deg[ok], j)[30:])[0, 1])
        rows.append({"frequency_hz": f_hz, "pitch_rate_amplitude_deg_s": math.degrees(amp * 2 * math.pi * f_hz),
                     "slope_without": without, "slope_with": with_, "removed": 1.0 - abs(with_) / abs(without),
                     "raw_lag_ms": 1000.0 * lag / rate})  # fmt: skip
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", type=Path, default=REPO / "configs" / "scenarios" / "flat.yaml")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    rows = measure(args.scenario)
    print(f"pure pitching ({AMPLITUDE_DEG:g} deg) over {args.scenario.name}: d(estimate error) / d(pitch rate)")
    print(f"{'freq':>6} {'q amp':>8} {'without':>8} {'with':>8} {'removed':>8} {'lag':>7}")
    for r in rows:
        print(f"{r['frequency_hz']:>5.1f}Hz {r['pitch_rate_amplitude_deg_s']:>6.1f}/s {r['slope_without']:>8.3f} "
              f"{r['slope_with']:>8.3f} {100 * r['removed']:>7.1f}% {r['raw_lag_ms']:>5.0f}ms")  # fmt: skip
    print("target: >= 80 % removed")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
