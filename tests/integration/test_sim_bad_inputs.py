"""Bad simulator inputs and a packet flood, through the real command lines (issue #11, items 10 and 12).

Each bad input ends ``avdm-sim serve`` (and ``avdm-uav sitl``) with exit code 2 and one line
naming the key or the file, never a traceback and never a huge allocation; a vehicle with no
companion says so and exits; a flood of packets leaves the vehicle's events and tlog bounded.
"""

from __future__ import annotations

import collections
import json
import math
import struct
import subprocess
import sys
import time
import zlib
from pathlib import Path

import pytest
from pymavlink import mavutil

from avdm_common.jitnotice import NOTICE
from avdm_common.mavwire import read_tlog
from tests.integration.simproc import FLAT, HILLS, serve

pytestmark = pytest.mark.slow


def run_cli(*args: str, module: str = "sim_bridge.cli", timeout_s: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=timeout_s)


def assert_one_line_error(p: subprocess.CompletedProcess[str], *names: str) -> str:
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    assert "Traceback" not in p.stderr + p.stdout
    lines = [line for line in p.stderr.strip().splitlines() if line != NOTICE]  # said on a cold numba cache only
    assert len(lines) == 1, p.stderr
    for name in names:
        assert name in lines[0], lines[0]
    return lines[0]


def scenario_with(tmp: Path, old: str, new: str, base: Path = HILLS) -> Path:
    text = base.read_text()
    assert old in text
    path = tmp / "bad.yaml"
    path.write_text(text.replace(old, new).replace("model: ../avdm.yaml", f"model: {base.parent.parent / 'avdm.yaml'}"))
    return path


def png_header(path: Path, width: int, height: int) -> None:
    """A PNG that says it is ``width`` x ``height`` (its IHDR; the pixel data is cut short):
    the simulator must refuse it from the header, before decoding a pixel."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)  # 8-bit grey
    idat = zlib.compress(b"\x00" * (width + 1))  # one row of the many it claims
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat) + chunk(b"IEND", b""))


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ("duration_s: 60.0", "duration_s: 1.0e+9", "duration_s"),  # 23 TiB of truth table before
        ("start_agl_m: 0.75", "start_agl_m: 1.0e+7", "start_agl_m"),
        ("start_agl_m: 0.75", "start_landed: maybe\nstart_agl_m: 0.75", "start_landed"),
        ("amplitude_m: 0.2", "amplitude_m: 1.0e+300", "amplitude_m"),
    ],
)
@pytest.mark.parametrize("command", ["avdm-sim serve", "avdm-uav sitl"])
def test_that_a_bad_scenario_value_is_one_line_naming_the_key(tmp_path: Path, old: str, new: str, key: str, command: str) -> None:
    path = scenario_with(tmp_path, old, new)
    if command == "avdm-sim serve":
        p = run_cli("serve", str(path))
    else:
        p = run_cli("sitl", str(path), "--out", str(tmp_path / "out"), module="avdm_uav.cli")
    assert_one_line_error(p, key, str(path))


def test_that_serve_duration_is_checked_before_anything_is_allocated() -> None:
    t0 = time.monotonic()
    line = assert_one_line_error(run_cli("serve", str(FLAT), "--duration", "1e9"), "duration_s")
    assert "3600" in line and time.monotonic() - t0 < 30.0
    assert_one_line_error(run_cli("serve", str(FLAT), "--duration", "nan"), "duration_s")
    assert_one_line_error(run_cli("serve", str(FLAT), "--wait-for-companion", "inf"), "wait_for_companion_s")
    assert_one_line_error(run_cli("serve", str(FLAT), "--speed", "nan"), "speed")


@pytest.mark.parametrize(("height", "what"), [("1e308", "height_m must be within"), ("nan", "height_m must be finite")])
def test_that_a_terrain_csv_height_out_of_range_is_one_line_naming_the_file_and_line(
    tmp_path: Path, height: str, what: str
) -> None:
    csv = tmp_path / "profile.csv"
    csv.write_text(f"distance_m,height_m\n0,0\n10,{height}\n400,0\n")
    terrain = "terrain:\n  kind: file\n  file: profile.csv\n  lead_in_m: 12.0\n  length_m: 400.0\n"
    text = HILLS.read_text()
    start, end = text.index("terrain:"), text.index("texture:")
    path = tmp_path / "csv.yaml"
    path.write_text(
        text[:start].replace("model: ../avdm.yaml", f"model: {HILLS.parent.parent / 'avdm.yaml'}") + terrain + "\n" + text[end:]
    )
    line = assert_one_line_error(run_cli("serve", str(path), "--duration", "1"), str(csv), "line 3", what)
    assert "avdm-sim serve: error:" in line


def test_that_a_30000_by_30000_texture_is_refused_from_its_header(tmp_path: Path) -> None:
    png_header(tmp_path / "huge.png", 30000, 30000)
    text = HILLS.read_text()
    start, end = text.index("texture:"), text.index("camera:")
    texture = "texture:\n  kind: image\n  file: huge.png\n  size_m: [100.0, 100.0]\n"
    path = tmp_path / "huge.yaml"
    path.write_text(
        text[:start].replace("model: ../avdm.yaml", f"model: {HILLS.parent.parent / 'avdm.yaml'}") + texture + "\n" + text[end:]
    )
    t0 = time.monotonic()
    line = assert_one_line_error(run_cli("serve", str(path), "--duration", "1"), "huge.png", "30000 x 30000")
    assert "16,777,216" in line and time.monotonic() - t0 < 30.0


def test_that_serve_with_no_companion_says_so_and_exits(tmp_path: Path) -> None:
    t0 = time.monotonic()
    p = run_cli("serve", str(FLAT), "--duration", "2", "--wait-for-companion", "1.5", "--mavlink", "udpout:127.0.0.1:9")
    line = assert_one_line_error(p, "no companion heartbeat", "udpout:127.0.0.1:9", "1.5 s")
    assert line.startswith("avdm-sim serve: error:") and time.monotonic() - t0 < 30.0


def test_that_a_packet_flood_leaves_the_vehicles_events_and_tlog_bounded(tmp_path: Path) -> None:
    tlog = tmp_path / "vehicle.tlog"
    with serve(tmp_path, "--tlog", str(tlog), scenario=FLAT, duration=6.0) as sim:
        gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{sim.udp}", source_system=245, source_component=190)
        assert gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=20) is not None
        gcs.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        t0 = time.monotonic()
        for k in range(20_000):  # each a PARAM_SET the vehicle rejects (an event) and echoes (a PARAM_VALUE)
            gcs.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", -1.0 - k, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
            if k % 200 == 0:
                time.sleep(0.002)  # let the vehicle's socket buffer drain a little
                while gcs.recv_match(blocking=False) is not None:
                    pass
        flood_s = time.monotonic() - t0
        sim.process.wait(timeout=60)
    served = json.loads((sim.out / "serve_summary.json").read_text())
    assert not served["crashed"]
    rejected = [e for e in served["events"] if "param COM_OF_LOSS_T rejected" in e]
    assert len(served["events"]) <= 1000 and served["events_dropped"] > 1000  # thousands arrived, 1000 kept
    assert len(rejected) + served["events_dropped"] > 5000
    records = read_tlog(tlog)
    per_second = collections.Counter(math.floor(t) for t, m in records if m.get_type() == "PARAM_SET")
    assert max(per_second.values()) <= 500 and served["tlog_capped"] > 0  # logguard.PER_TYPE_PER_S
    assert sum(m.get_type() == "HEARTBEAT" for _, m in records) >= 5  # the vehicle's own traffic is still there
    print(f"flood: {len(records)} tlog records, {served['tlog_capped']} capped, {served['events_dropped']} events dropped, "
          f"{flood_s:.1f} s")  # fmt: skip
