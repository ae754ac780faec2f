"""The classic MAVSDK-Python API (gRPC, ``mavsdk`` 3.x with its bundled ``mavsdk_server``)
flying its example flows against a real ground-start ``avdm-sim serve``.

It cannot share the project's venv (the same PyPI name is the native 4.x binding there), so
``tools/mavsdk_classic_flows.py`` runs with the Python named by ``AVDM_MAVSDK_CLASSIC_PYTHON``
(``.ci/run`` makes ``.venv-mavsdk-classic`` and sets it). Unset: skipped, saying how to set it
up. Set but broken (no such file, no classic MAVSDK in it): the test fails.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
from pathlib import Path

import numpy as np
import pytest

from sim_bridge.serve import load_truth
from tests.conftest import CONFIGS
from tests.integration.simproc import free_port, serve

pytestmark = pytest.mark.slow

ENV = "AVDM_MAVSDK_CLASSIC_PYTHON"
SCRIPT = Path(__file__).resolve().parents[2] / "tools" / "mavsdk_classic_flows.py"
GROUND_START = CONFIGS / "scenarios" / "ground_start.yaml"


def classic_python() -> str:
    python = os.environ.get(ENV)
    if not python:
        pytest.skip(f"{ENV} is not set: python3 -m venv .venv-mavsdk-classic && .venv-mavsdk-classic/bin/pip install "
                    f"mavsdk==3.17.4, then {ENV}=.venv-mavsdk-classic/bin/python (.ci/run does this)")  # fmt: skip
    probe = subprocess.run([python, "-c", "import warnings; warnings.simplefilter('ignore');"
                            "from importlib.metadata import version; from mavsdk import System; print(version('mavsdk'))"],
                           capture_output=True, text=True, timeout=60)  # fmt: skip  # a missing file raises here: a failure
    assert probe.returncode == 0, f"{ENV}={python} has no classic MAVSDK (mavsdk<4): {probe.stderr.strip()[-400:]}"
    assert probe.stdout.strip().startswith("3."), f"{ENV}={python}: mavsdk {probe.stdout.strip()}, not 3.x"
    return python


def test_that_the_classic_mavsdk_api_flies_the_telemetry_takeoff_and_offboard_flows(tmp_path: Path) -> None:
    python = classic_python()
    with serve(tmp_path, "--ground-start", scenario=GROUND_START, duration=90.0) as sim:
        run = subprocess.run([python, str(SCRIPT), "--connect", f"udpin://127.0.0.1:{sim.udp}",
                              "--grpc-port", str(free_port(socket.SOCK_STREAM))],
                             capture_output=True, text=True, timeout=150)  # fmt: skip
        sim.process.terminate()
        sim.process.wait(timeout=20)
    assert run.returncode == 0, f"{run.stderr.strip()[-2000:]}\n{sim.output()[-2000:]}"
    out = json.loads(run.stdout.strip().splitlines()[-1])
    summary = json.loads((sim.out / "serve_summary.json").read_text())
    truth = load_truth(sim.out / "truth.npz")
    assert not summary["crashed"]
    tel = out["telemetry"]
    assert abs(tel["latitude_deg"] - 47.397742) < 1e-4 and abs(tel["relative_altitude_m"]) < 0.2
    assert tel["fix_type"] == "FIX_3D" and tel["num_satellites"] >= 6
    assert 16.5 < tel["voltage_v"] <= 16.8 and tel["remaining_percent"] >= 99.0  # a full 4S pack at rest
    assert tel["in_air"] is False and tel["flight_mode"] == "HOLD"
    assert out["takeoff_and_land"]["takeoff_alt_m"] > 2.3 and out["takeoff_and_land"]["mode_after_takeoff"] == "HOLD"
    off = out["offboard_velocity_ned"]
    assert off["mode_before_stop"] == "OFFBOARD"
    legs = off["legs"]
    d = {
        k: np.subtract(legs[k]["position_m"], legs[p]["position_m"])
        for p, k in (("start", "up"), ("up", "north"), ("north", "east"))
    }
    assert d["up"][2] < -1.5 and d["north"][0] > 3.5 and d["east"][1] > 3.5 and d["east"][1] > 2 * abs(d["east"][0])
    assert legs["north"]["velocity_m_s"] == pytest.approx([2.0, 0.0, 0.0], abs=0.3)
    assert legs["east"]["velocity_m_s"] == pytest.approx([0.0, 2.0, 0.0], abs=0.3) and abs(legs["east"]["heading_deg"] - 90) < 5
    events = " | ".join(summary["events"])
    assert events.count("airborne") == 2 and events.count("landed: disarmed") == 2 and "offboard rejected" not in events
    assert truth["armed"][-1] == 0 and truth["agl_m"][-1] < 0.1
