"""The flight log under faults, with real processes and real OS errors: a full disk (``/dev/full``),
a file-size limit hit mid-flight (``RLIMIT_FSIZE`` set on the running recorder: EFBIG), a
recorder that dies (EPIPE), a parent that dies, and a MAVLink flood. The recording stops or
caps itself and says what it lost; the flight goes on."""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from avdm_common.logguard import PER_TYPE_PER_S
from avdm_common.mavwire import Wire, heartbeat
from avdm_uav.flightlog import FRAME_TOPIC, MAVLINK_TOPIC_PREFIX, read_flight
from avdm_uav.flightlog_process import RecorderProcess
from avdm_uav.recording import FlightRecording
from tests.integration.test_recorder_process import CONFIG, command_for, estimate_for, frame_for, send_frames

REPO = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.skipif(
    not (os.path.exists("/dev/full") and Path("/proc/self/task").is_dir() and hasattr(resource, "prlimit")),
    reason="needs Linux /dev/full, /proc and prlimit",
)


def limit_file_size(pid: int, path: Path, extra_bytes: int) -> None:
    """From now on ``pid`` cannot grow a file beyond ``path``'s size plus ``extra_bytes``: its
    writes fail with EFBIG (Python ignores SIGXFSZ), as on a disk that fills up."""
    resource.prlimit(pid, resource.RLIMIT_FSIZE, (path.stat().st_size + extra_bytes, resource.RLIM_INFINITY))


def wait_for(cond, timeout_s: float = 30.0) -> bool:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


def test_that_a_disk_filling_mid_flight_stops_the_mcap_and_status_says_exactly_what_is_missing(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    rec = RecorderProcess(path, CONFIG, flush_interval_s=0.05, drop_when_behind=True)
    send_frames(rec, range(300))
    assert wait_for(lambda: len(read_flight(path).frames) >= 250)
    limit_file_size(rec.pid, path, 20_000)  # a few frames more, then the disk is "full"
    for seq in range(300, 2000):
        rec.frame(seq, seq * 0.005, frame_for(seq), estimate_for(seq), command_for(seq), True, 1_000_000 + seq)
        rec.event(seq * 0.005, "still flying", 1_000_000 + seq)
        time.sleep(0.0005)
    mid = rec.status()  # the flight hears of it while flying, not at the end
    assert mid["ok"] is False and "EFBIG" in mid["error"] and str(path) in mid["error"]
    assert mid["frames_not_recorded"] > 1000
    rec.close()
    s = rec.status()
    log = read_flight(path)
    assert log.recovered and 250 <= len(log.frames) < 2000
    assert [f.seq for f in log.frames] == list(range(len(log.frames)))
    assert s["frames_not_recorded"] == 2000 - len(log.frames)  # exact: what the file holds for sure
    assert s["messages_not_recorded"] >= 2 * s["frames_not_recorded"] + 1000  # estimates, commands, the events
    assert 0.0 < s["stopped_at_s"] < 0.02  # log time: 1 ms steps from 1_000_000 ns
    assert rec.counts[FRAME_TOPIC] >= len(log.frames)


def test_that_a_recorder_that_dies_mid_flight_is_reported_with_what_is_unknown(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    rec = RecorderProcess(path, CONFIG, flush_interval_s=0.05, drop_when_behind=True)
    send_frames(rec, range(100))
    assert wait_for(lambda: len(read_flight(path).frames) >= 50)
    os.kill(rec.pid, signal.SIGKILL)
    rec._proc.wait(timeout=10)
    send_frames(rec, range(100, 1000))  # EPIPE: must not raise
    rec.close()
    s = rec.status()
    assert s["ok"] is False and "recorder process is gone" in s["error"] and "BrokenPipeError" in s["error"]
    assert s["frames_not_recorded"] is None  # nobody can say what the dead recorder had written


def test_that_a_tlog_on_a_full_disk_and_an_mcap_that_fills_up_never_raise_and_are_reported(tmp_path: Path) -> None:
    out = tmp_path / "flight"
    out.mkdir()
    (out / "flight.tlog").symlink_to("/dev/full")
    rec = FlightRecording(out, CONFIG, realtime=True)
    wire = Wire(system_id=1, component_id=1)
    packet = wire.pack(heartbeat(2, 12, 0, 0, 4))
    for seq in range(200):
        rec.frame(seq, seq * 0.005, frame_for(seq), estimate_for(seq), command_for(seq), True, True, True)
        for _ in range(5):
            rec.tlog.write(packet)  # ENOSPC once the first 8 KiB go out: must not raise
        time.sleep(0.002)
    assert wait_for(lambda: len(read_flight(out / "flight.mcap").frames) >= 150)
    limit_file_size(rec.recorder_pid, out / "flight.mcap", 10_000)
    for seq in range(200, 600):
        rec.frame(seq, seq * 0.005, frame_for(seq), estimate_for(seq), command_for(seq), True, True, True)
        rec.tlog.write(packet)
        time.sleep(0.002)
    summary = rec.close()
    assert summary["ok"] is False
    assert f"{out / 'flight.tlog'}: ENOSPC (No space left on device)" in summary["error"]
    assert f"{out / 'flight.mcap'}: EFBIG (File too large)" in summary["error"]
    assert summary["tlog_records"] == 0  # not one record reached /dev/full
    capped = summary["tlog_capped"].get("HEARTBEAT", 0)  # 2500 heartbeats/s at first: over the cap
    assert summary["tlog_records_lost"] + capped == 200 * 5 + 400 and summary["tlog_records_lost"] >= 500
    frames = len(read_flight(out / "flight.mcap").frames)
    assert summary["frames_not_recorded"] == 600 - frames > 0
    assert summary["stopped_at_s"] is not None and 0.0 <= summary["stopped_at_s"] < 10.0


def _record_flight(path: Path, flood_hz: int, seconds: int = 5) -> RecorderProcess:
    """``seconds`` of a 200 Hz flight (log time), the vehicle's heartbeat at 1 Hz, and
    ``flood_hz`` more HEARTBEAT messages a second (real pymavlink messages, parsed)."""
    vehicle, companion = Wire(system_id=1, component_id=1), Wire(system_id=255, component_id=190)
    (msg,) = companion.parse(vehicle.pack(heartbeat(2, 12, 0, 0, 4)), datagram=True)
    rec = RecorderProcess(path, CONFIG)
    per_frame = flood_hz // 200
    for seq in range(200 * seconds):
        t_ns = 1_000_000_000 + seq * 5_000_000
        rec.frame(seq, seq * 0.005, frame_for(seq), estimate_for(seq), command_for(seq), True, t_ns)
        if seq % 200 == 0:
            rec.event(seq * 0.005, "a second", t_ns)
        for k in range(per_frame if seq % 200 else per_frame + 1):
            rec.mavlink_message(msg, t_ns + k)
    rec.close()
    return rec


def test_that_a_heartbeat_flood_grows_the_mcap_by_a_bounded_amount_and_every_frame_is_kept(tmp_path: Path) -> None:
    quiet = _record_flight(tmp_path / "quiet.mcap", 0)
    flooded = _record_flight(tmp_path / "flood.mcap", 20_000)
    growth = (tmp_path / "flood.mcap").stat().st_size - (tmp_path / "quiet.mcap").stat().st_size
    per_s = growth / 5
    print(f"a 20,000/s HEARTBEAT flood grew the MCAP by {per_s / 1000:.1f} kB/s")
    assert per_s < 25_000  # uncapped: ~1 MB/s (the issue measured 1.4 MB/s over both logs)
    log = read_flight(tmp_path / "flood.mcap")
    assert [f.seq for f in log.frames] == list(range(1000)) and len(log.estimates) == len(log.commands) == 1000
    assert len(log.events) == 5
    assert len(log.mavlink["HEARTBEAT"]) == 5 * PER_TYPE_PER_S
    capped = 5 * (20_000 + 1 - PER_TYPE_PER_S)
    assert log.recording["mavlink_capped"] == {"HEARTBEAT": capped}  # the file says what it left out
    assert flooded.status()["mavlink_capped"] == {"HEARTBEAT": capped} and flooded.status()["ok"] is True
    assert quiet.status()["mavlink_capped"] == {} and quiet.counts[MAVLINK_TOPIC_PREFIX + "HEARTBEAT"] == 5


def _children(pid: int) -> list[int]:
    kids: list[int] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        kids += [int(k) for k in (task / "children").read_text().split()]
    return kids


@pytest.mark.slow
def test_that_avdm_uav_fly_on_a_full_disk_completes_the_flight_hands_back_and_says_the_log_was_lost(
    tmp_path: Path,
) -> None:
    """The real launcher flying the simulated vehicle over loopback: its tlog goes to
    ``/dev/full`` from the start (the first 8 KiB fail with ENOSPC, mid-flight), and its MCAP
    recorder hits a file-size limit a second into the cruise (EFBIG). The flight goes on to its
    end, hands the vehicle back, and ``fly_summary.json`` says what was lost."""
    from tests.integration.simproc import serve

    comp = tmp_path / "companion"
    comp.mkdir()
    (comp / "flight.tlog").symlink_to("/dev/full")
    mcap = comp / "flight.mcap"
    with serve(tmp_path, duration=30.0) as sim:  # the vehicle outlives the flight: it sees the hand-back
        sim.wait_ready(timeout_s=180.0)
        cmd = [sys.executable, "-m", "avdm_uav.cli", "fly", "--connect", f"udpin:127.0.0.1:{sim.udp}", "--camera", sim.frames,
               "--config", str(REPO / "configs" / "scenarios" / "grating_hills.yaml"), "--out", str(comp), "--duration", "12"]  # fmt: skip
        log = tmp_path / "fly.log"
        with log.open("w") as fh:
            fly = subprocess.Popen(cmd, cwd=REPO, stdout=fh, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            assert wait_for(lambda: fly.poll() is not None or len(_logged_frames(mcap)) >= 200, 120.0), log.read_text()
            assert fly.poll() is None, log.read_text()
            (recorder,) = _children(fly.pid)
            limit_file_size(recorder, mcap, 50_000)
            limited_at = time.monotonic()
            rc = fly.wait(timeout=60)
        finally:
            if fly.poll() is None:
                os.killpg(fly.pid, signal.SIGKILL)
                fly.wait(timeout=10)
    out = log.read_text()
    assert rc == 0, out
    assert time.monotonic() - limited_at > 3.0  # it flew on for seconds after the MCAP stopped
    summary = json.loads((comp / "fly_summary.json").read_text())
    rec = summary["recording"]
    assert rec["ok"] is False
    assert f"{comp / 'flight.tlog'}: ENOSPC (No space left on device)" in rec["error"]
    assert f"{mcap}: EFBIG (File too large)" in rec["error"]
    assert rec["tlog_records"] == 0 and rec["tlog_records_lost"] > 500
    recorded = len(read_flight(mcap).frames)
    assert rec["frames_not_recorded"] == summary["frames"] - recorded > 400  # seconds of frames, counted exactly
    assert rec["stopped_at_s"] is not None
    assert rec["mavlink_capped"] == {} and rec["tlog_capped"] == {}  # a real vehicle's stream is never capped
    assert "ENOSPC" in out and "EFBIG" in out  # said on the terminal too
    assert summary["end"] == "duration reached" and summary["offboard_at_s"] is not None, summary["events"]
    assert summary["link_state"] == "done", summary["events"]  # the vehicle's heartbeat showed it out of OFFBOARD
    assert any("active -> leaving" in e for e in summary["events"])  # the Hold request, after the flight's end


def _logged_frames(mcap: Path) -> list:
    try:
        return read_flight(mcap).frames
    except Exception:  # not one whole chunk yet
        return []
