"""The recorder process: what the flight loop hands it comes back exactly from the MCAP;
problems with the output are errors before the flight; a stalled recorder makes a lockstep
flight wait and a real-time flight drop (and count) records; a dead recorder, Ctrl-C or
SIGTERM never stop the flight or lose what was already recorded."""

from __future__ import annotations

import contextlib
import math
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from avdm_common.errors import FrameError
from avdm_uav.control.config import ControlLaw
from avdm_uav.control.follower import Command, Phase
from avdm_uav.flightlog import COMMAND_TOPIC, ESTIMATE_TOPIC, EVENT_TOPIC, FRAME_TOPIC, FlightLogError, read_flight
from avdm_uav.flightlog_process import BATCH_BYTES, PIPE_BYTES, RecorderProcess
from avdm_uav.model.estimate import Estimate, Invalid

CONFIG = {"model": {"tau_s": 0.005}, "scenario": "recorder-process", "seed": 3}
ATTACHMENTS = {"avdm.yaml": b"tau_s: 0.005  # s\n"}
pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGSTOP"), reason="needs POSIX signals")


def frame_for(seq: int, shape: tuple[int, int] = (60, 66)) -> np.ndarray:
    return np.random.default_rng(seq).integers(0, 256, shape, dtype=np.uint8)


def estimate_for(seq: int) -> Estimate:
    if seq % 5 == 4:
        return Estimate.invalid(Invalid.LOW_CONTRAST, seq, seq * 0.005, contrast=0.01)
    return Estimate(200.0 + seq / 3, True, None, 0.5, 19.0, 1e-3 * seq, seq * 0.005, seq)


def command_for(seq: int) -> Command:
    return Command(seq * 0.005, ControlLaw.CLIMB_RATE, 0.01 * seq, math.nan, Phase.FOLLOWING, 200.0 + seq / 3, 210.0,
                   seq / 3 - 10.0, None)  # fmt: skip


def send_frames(rec: RecorderProcess, seqs: range) -> None:
    for seq in seqs:
        rec.frame(seq, seq * 0.005, frame_for(seq), estimate_for(seq), command_for(seq), seq % 4 == 0, 1_000_000 + seq)


def test_that_everything_sent_to_the_recorder_process_reads_back_exactly(tmp_path: Path) -> None:
    path = tmp_path / "flight.mcap"
    with RecorderProcess(path, CONFIG, ATTACHMENTS, start_log_time_ns=5) as rec:
        rec.event(0.0, "offboard active", 999_000)
        send_frames(rec, range(400))
        rec.mavlink("HEARTBEAT", {"type": 2, "custom_mode": 393216, "vx": math.nan}, 2_000_000)
        rec.frame(400, 2.0, frame_for(400, (240, 320)), estimate_for(400), command_for(400), True, 2_000_001)
    assert rec.error is None and rec.dropped == 0
    log = read_flight(path)
    assert not log.recovered and log.config == CONFIG and log.attachments == ATTACHMENTS
    assert rec.counts == log.counts == {FRAME_TOPIC: 401, ESTIMATE_TOPIC: 401, COMMAND_TOPIC: 401, EVENT_TOPIC: 1,
                                        "/mavlink/HEARTBEAT": 1}  # fmt: skip
    assert [f.seq for f in log.frames] == list(range(401))
    for f in log.frames:
        want = frame_for(f.seq, (240, 320) if f.seq == 400 else (60, 66))
        assert f.frame.shape == want.shape and f.frame.tobytes() == want.tobytes()
        assert f.log_time_ns == (1_000_000 + f.seq if f.seq < 400 else 2_000_001) and f.t_s == f.seq * 0.005
    for got in log.estimates:
        want = estimate_for(got["seq"])
        assert got["valid"] is want.valid and got["frame_index"] == want.frame_index
        assert got["omega_deg_s"] == (want.omega_deg_s if want.valid else None)
        assert got["reason"] == (None if want.reason is None else want.reason.value)
    for got in log.commands:
        want = command_for(got["seq"])
        assert got["law"] == "climb-rate" and got["phase"] == want.phase.value and got["sent"] is (got["seq"] % 4 == 0)
        assert got["climb_rate_m_s"] == want.climb_rate_m_s and got["thrust_norm"] is None
    assert [(e["text"], e["log_time_ns"]) for e in log.events] == [("offboard active", 999_000)]
    assert log.mavlink["HEARTBEAT"][0]["custom_mode"] == 393216 and log.mavlink["HEARTBEAT"][0]["vx"] is None


def test_that_a_log_that_cannot_be_written_is_an_error_before_the_flight(tmp_path: Path) -> None:
    (tmp_path / "flight.mcap").write_bytes(b"an older flight")
    with pytest.raises(FlightLogError, match=r"flight\.mcap.*exists"):
        RecorderProcess(tmp_path / "flight.mcap", CONFIG)
    (tmp_path / "plain-file").write_text("")
    with pytest.raises(FlightLogError, match="plain-file is not a directory"):
        RecorderProcess(tmp_path / "plain-file" / "flight.mcap", CONFIG)
    assert (tmp_path / "flight.mcap").read_bytes() == b"an older flight"


def test_that_bad_records_are_programming_errors_in_the_flight_s_process(tmp_path: Path) -> None:
    with RecorderProcess(tmp_path / "f.mcap", CONFIG) as rec:
        with pytest.raises(FrameError, match="2-D uint8"):
            rec.frame(0, 0.0, np.zeros((60, 66)), estimate_for(0), command_for(0), True, 0)
        with pytest.raises(ValueError, match="MAVLink message name"):
            rec.mavlink("", {}, 0)
        for bad in (-1, 2**64, 1.5, None):  # raised here: in the recorder's process it would only be noted
            with pytest.raises(ValueError, match="log_time_ns"):
                rec.event(0.0, "bad time", bad)  # type: ignore[arg-type]
            with pytest.raises(ValueError, match="log_time_ns"):
                rec.frame(0, 0.0, frame_for(0), estimate_for(0), command_for(0), True, bad)  # type: ignore[arg-type]
        send_frames(rec, range(3))
    assert rec.error is None and rec.counts[FRAME_TOPIC] == 3


def send_while_stopped(rec: RecorderProcess, seqs: range, timeout_s: float) -> tuple[threading.Thread, bool]:
    """Sends ``seqs`` from a thread while the recorder process is stopped (SIGSTOP, as by a
    stalled disk) for up to ``timeout_s``; the thread, and whether it was still sending then."""
    os.kill(rec.pid, signal.SIGSTOP)
    try:
        sender = threading.Thread(target=send_frames, args=(rec, seqs), daemon=True)
        sender.start()
        sender.join(timeout=timeout_s)
        return sender, sender.is_alive()
    finally:
        os.kill(rec.pid, signal.SIGCONT)


def test_that_a_lockstep_flight_waits_for_a_stalled_recorder_and_loses_nothing(tmp_path: Path) -> None:
    n = 3 * PIPE_BYTES // 4000  # three pipes' worth of 66 x 60 frames
    with RecorderProcess(tmp_path / "f.mcap", CONFIG, drop_when_behind=False) as rec:
        sender, waited = send_while_stopped(rec, range(n), 2.0)
        assert waited, "the flight did not wait for the stalled recorder"
        sender.join(timeout=60.0)
        assert not sender.is_alive()
    assert rec.dropped == 0 and rec.error is None and rec.counts[FRAME_TOPIC] == n
    assert [f.seq for f in read_flight(tmp_path / "f.mcap").frames] == list(range(n))


def test_that_a_realtime_flight_rides_out_a_stalled_recorder_in_its_backlog(tmp_path: Path) -> None:
    n = 3 * PIPE_BYTES // 4000  # a stall three pipes long: the backlog (64 MiB) holds it
    with RecorderProcess(tmp_path / "f.mcap", CONFIG, drop_when_behind=True) as rec:
        _, waited = send_while_stopped(rec, range(n), 30.0)
        assert not waited, "the real-time flight stalled on the recorder"
    assert rec.dropped == 0 and rec.error is None and rec.counts[FRAME_TOPIC] == n
    assert [f.seq for f in read_flight(tmp_path / "f.mcap").frames] == list(range(n))


def test_that_a_realtime_flight_drops_and_counts_records_beyond_its_backlog(tmp_path: Path) -> None:
    n = 3 * PIPE_BYTES // 4000
    with RecorderProcess(tmp_path / "f.mcap", CONFIG, drop_when_behind=True, backlog_bytes=256 * 1024) as rec:
        _, waited = send_while_stopped(rec, range(n), 30.0)
        assert not waited, "the real-time flight stalled on the recorder"
        time.sleep(1.0)  # the recorder drains the pipe (1 MiB) in a few tens of milliseconds
        send_frames(rec, range(n, n + 10))  # caught up again: recorded
    assert rec.dropped > 0 and f"{rec.dropped} records dropped" in (rec.error or "")
    seqs = [f.seq for f in read_flight(tmp_path / "f.mcap").frames]
    assert rec.counts[FRAME_TOPIC] == len(seqs) == n + 10 - rec.dropped
    assert seqs == sorted(seqs) and seqs[-10:] == list(range(n, n + 10))
    # what the pipe (1 MiB) and the backlog (256 KiB) held when the stall began went through
    held = (PIPE_BYTES + 256 * 1024) // 4500  # a frame record is about 4.2 kB
    assert seqs[:held] == list(range(held))


def test_that_a_realtime_flight_records_frames_bigger_than_its_backlog_while_the_recorder_keeps_up(tmp_path: Path) -> None:
    shape = (480, 640)  # a 307 kB record: a VGA camera with a small backlog must not lose its frames
    with RecorderProcess(tmp_path / "f.mcap", CONFIG, drop_when_behind=True, backlog_bytes=0) as rec:
        for seq in range(20):
            rec.frame(seq, seq * 0.005, frame_for(seq, shape), estimate_for(seq), command_for(seq), True, 1_000_000 + seq)
            time.sleep(0.05)  # the recorder keeps up (a few ms per frame)
    assert rec.dropped == 0 and rec.error is None and rec.counts[FRAME_TOPIC] == 20
    frames = read_flight(tmp_path / "f.mcap").frames
    assert [f.seq for f in frames] == list(range(20))
    assert all(f.frame.tobytes() == frame_for(f.seq, shape).tobytes() for f in frames)


def test_that_a_dead_recorder_never_stops_the_flight_and_its_file_is_recovered(tmp_path: Path) -> None:
    path = tmp_path / "f.mcap"
    rec = RecorderProcess(path, CONFIG, flush_interval_s=0.05)
    send_frames(rec, range(200))
    deadline = time.monotonic() + 30.0
    while len(read_flight(path).frames) < 150:  # flushed by the recorder
        assert time.monotonic() < deadline
        time.sleep(0.05)
    os.kill(rec.pid, signal.SIGKILL)
    rec._proc.wait(timeout=10)  # gone before the flight sends on
    send_frames(rec, range(200, 2000))  # the pipe breaks: the flight goes on
    rec.close()
    assert rec.error is not None and "recorder process" in rec.error
    log = read_flight(path)
    assert log.recovered and len(log.frames) >= 150
    assert [f.seq for f in log.frames] == list(range(len(log.frames)))


def test_that_ctrl_c_and_sigterm_do_not_end_the_recording(tmp_path: Path) -> None:
    with RecorderProcess(tmp_path / "f.mcap", CONFIG) as rec:
        send_frames(rec, range(50))
        os.kill(rec.pid, signal.SIGINT)  # what Ctrl-C sends to the whole process group
        os.kill(rec.pid, signal.SIGTERM)
        time.sleep(0.2)
        send_frames(rec, range(50, 100))
    assert rec.error is None and rec.counts[FRAME_TOPIC] == 100
    log = read_flight(tmp_path / "f.mcap")
    assert not log.recovered and len(log.frames) == 100


def test_that_the_recorder_yields_the_cpu_to_the_flight(tmp_path: Path) -> None:
    """Niced, so that a frame's setpoint never waits behind the recorder's compression."""
    from avdm_uav.flightlog_process import RECORDER_NICE

    with RecorderProcess(tmp_path / "f.mcap", CONFIG) as rec:
        assert os.getpriority(os.PRIO_PROCESS, rec.pid) == min(19, os.getpriority(os.PRIO_PROCESS, 0) + RECORDER_NICE)
        send_frames(rec, range(5))
    assert rec.counts[FRAME_TOPIC] == 5


_PARENT = """
import subprocess, sys, time
from pathlib import Path
from avdm_uav.flightlog_process import RecorderProcess
from tests.integration.test_recorder_process import CONFIG, send_frames
rec = RecorderProcess(Path(sys.argv[1]), CONFIG, drop_when_behind=True)
send_frames(rec, range(100))
later = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"], start_new_session=True)
print(rec.pid, later.pid, flush=True)
time.sleep(60)
"""


def test_that_the_recorder_finishes_its_file_and_exits_when_its_parent_is_killed(tmp_path: Path) -> None:
    """The recorder's end is the end of its stdin: a parent killed with SIGKILL (nothing of it
    runs any more) closes it, also while a process the parent started after the recorder
    (MAVSDK's server, a simulator) lives on: the pipe is not inherited."""
    import subprocess
    import sys

    repo = Path(__file__).resolve().parents[2]
    path = tmp_path / "f.mcap"
    parent = subprocess.Popen([sys.executable, "-c", _PARENT, str(path)], cwd=repo, stdout=subprocess.PIPE, text=True)
    later = None
    try:
        assert parent.stdout is not None
        recorder, later = (int(x) for x in parent.stdout.readline().split())
        time.sleep(0.3)
        parent.kill()
        assert parent.wait(timeout=10) == -signal.SIGKILL
        deadline = time.monotonic() + 20.0
        while _alive(recorder):
            assert time.monotonic() < deadline, "the recorder outlived its parent"
            time.sleep(0.02)
        assert _alive(later)  # what kept running did not keep the recorder alive
    finally:
        if parent.poll() is None:
            parent.kill()
        if later is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(later, signal.SIGKILL)
    log = read_flight(path)
    assert not log.recovered and log.problem is None  # a whole file: summary and footer
    seqs = [f.seq for f in log.frames]  # all but the last batch, still in the parent's memory when it died
    assert seqs == list(range(len(seqs))) and len(seqs) >= 100 - BATCH_BYTES // len(frame_for(0).tobytes()) - 1


def _alive(pid: int) -> bool:
    """True while ``pid`` runs (a zombie, dead but not yet reaped by its new parent, is not)."""
    try:
        return not Path(f"/proc/{pid}/stat").read_text().split(") ")[-1].startswith("Z")
    except FileNotFoundError:
        return False
