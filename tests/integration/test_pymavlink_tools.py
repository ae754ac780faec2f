"""pymavlink's own log tools on a SITL flight's ``flight.tlog``, as subprocesses.

A short lockstep ``avdm-uav sitl`` flight (the companion takes the hovering vehicle into
OFFBOARD and cruises at 3 m/s); its tlog holds what the companion received, GPS_RAW_INT and
VFR_HUD among it. ``mavflighttime.py`` (time "in air": above ``--groundspeed``, 3 m/s by
default, so below the cruise here), ``mavsummarize.py`` and ``mavtogpx.py`` must find the
flight the trace recorded: its time above that speed, its distance, its track.

``mavgraph.py`` with matplotlib >= 3.11 fails on its date axis (``Axes.plot_date``, removed
in 3.11; deprecated since 3.9); pymavlink 2.4.50 is the latest release and still calls it.
The workaround, tested here: give an x axis (``--xaxis VFR_HUD._timestamp``), which takes the
``Axes.plot`` path.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from avdm_common.mavwire import read_tlog
from avdm_uav.commands import sitl
from avdm_uav.tracefile import read_csv
from tests.conftest import CONFIGS

pytestmark = pytest.mark.slow

HILLS = CONFIGS / "scenarios" / "grating_hills.yaml"
TOOLS = Path(sys.executable).parent  # pymavlink installs its scripts beside the venv's python
GROUNDSPEED_M_S = 1.0  # mavflighttime's threshold: below the 3 m/s cruise
EARTH_RADIUS_M = 6378137.0


def tool(name: str, *args: str, cwd: Path) -> str:
    script = TOOLS / name
    assert script.exists(), f"{script}: pymavlink's tool is not installed"
    run = subprocess.run([sys.executable, str(script), *args], capture_output=True, text=True, timeout=120, cwd=cwd,
                         env={"MPLBACKEND": "Agg", "PATH": "/usr/bin:/bin"})  # fmt: skip
    assert run.returncode == 0, f"{name} failed:\n{run.stdout[-1500:]}\n{run.stderr[-1500:]}"
    return run.stdout


def mm_ss(text: str, label: str) -> float:
    """Seconds from a tool's ``label ... M:SS`` line."""
    m = re.search(rf"{re.escape(label)}\s*:?\s*(\d+):(\d+)", text)
    assert m, f"no {label!r} in:\n{text}"
    return 60.0 * int(m.group(1)) + int(m.group(2))


def number(text: str, pattern: str) -> float:
    m = re.search(pattern, text)
    assert m, f"no {pattern!r} in:\n{text}"
    return float(m.group(1))


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sitl")
    summary = sitl.run(HILLS, out, duration_s=10.0, quiet=True)
    assert not summary["crashed"] and summary["aborted"] is None
    return out


def test_that_mavflighttime_and_mavsummarize_find_the_flights_time_and_distance(flight: Path) -> None:
    tr = read_csv(flight / "trace.csv")
    t_s, speed_m_s = tr["t_s"], np.hypot(tr["vx_m_s"], tr["vy_m_s"])
    dt_s = float(np.median(np.diff(t_s)))
    above_s = float(np.count_nonzero(speed_m_s > GROUNDSPEED_M_S)) * dt_s  # the trace's time above the threshold
    path_m = float(np.sum(np.hypot(np.diff(tr["x_m"]), np.diff(tr["y_m"]))))  # the trace's distance flown
    assert above_s > 5.0 and path_m > 15.0  # it did cruise

    out = tool("mavflighttime.py", "--groundspeed", str(GROUNDSPEED_M_S), "flight.tlog", cwd=flight)
    assert mm_ss(out, "Total time in air") == pytest.approx(above_s, abs=1.5)  # the tool counts whole seconds
    assert number(out, r"Total distance travelled: ([\d.]+) meters") == pytest.approx(path_m, rel=0.03, abs=0.3)

    out = tool("mavsummarize.py", "flight.tlog", cwd=flight)
    assert number(out, r"Total distance : ([\d.]+)m") == pytest.approx(path_m, rel=0.03, abs=0.3)
    assert mm_ss(out, "Total time (mm:ss)") == pytest.approx(t_s[-1], abs=1.5)
    # OFFBOARD and Hold are PX4 auto modes (base_mode AUTO|GUIDED): autonomous throughout. (The
    # count of sections is not: the tool counts the companion's own heartbeats, base_mode 0.)
    assert mm_ss(out, "Autonomous time (mm:ss)") == pytest.approx(t_s[-1], abs=1.5)


def test_that_mavtogpx_writes_every_position_fix_as_a_track_point_along_the_flight(flight: Path) -> None:
    out = tool("mavtogpx.py", "flight.tlog", cwd=flight)
    kinds = [m.get_type() for _, m in read_tlog(flight / "flight.tlog")]
    kinds = kinds[kinds.index("GPS_RAW_INT") :]  # the tool takes positions once a GPS_RAW_INT says 3D fix
    fixes = kinds.count("GPS_RAW_INT") + kinds.count("GLOBAL_POSITION_INT")
    assert fixes > 100 and f"with {fixes} points" in out
    ns = {"g": "http://www.topografix.com/GPX/1/0"}
    points = ET.parse(flight / "flight.tlog.gpx").getroot().findall(".//g:trkpt", ns)
    assert len(points) == fixes
    lat = np.array([float(p.get("lat", "nan")) for p in points])
    ele = np.array([float(p.findtext("g:ele", "nan", ns)) for p in points])
    tr = read_csv(flight / "trace.csv")
    north_m = math.radians(lat[-1] - lat[0]) * EARTH_RADIUS_M
    assert north_m == pytest.approx(tr["x_m"][-1] - tr["x_m"][0], abs=0.5)  # the track ends where the flight did
    assert np.all(np.diff(lat) >= -1e-7)  # northwards all along (the cruise)
    assert np.all((ele > 488.0) & (ele < 491.0))  # AMSL: home 488 m, the vehicle within 3 m of its ground


def test_that_mavgraph_draws_the_log_with_an_x_axis_given(flight: Path) -> None:
    """The workaround for matplotlib >= 3.11 (no ``Axes.plot_date``): an explicit x axis."""
    tool("mavgraph.py", "--xaxis", "VFR_HUD._timestamp", "--output", "hud.png", "flight.tlog", "VFR_HUD.groundspeed",
         "VFR_HUD.climb", cwd=flight)  # fmt: skip
    assert (flight / "hud.png").stat().st_size > 10_000
