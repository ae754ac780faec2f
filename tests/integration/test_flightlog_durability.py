"""A recorder killed with SIGKILL mid-flight leaves a file ``read_flight`` recovers: every frame
older than one second before the kill is there, byte for byte.

The recording process is this module run as a script (``python -m
tests.integration.test_flightlog_durability OUT.mcap``): it records 200 frames/s with the
default flush interval and prints ``seq wall_time`` after each ``frame()`` returns.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from avdm_uav.flightlog import FlightRecorder, read_flight

REPO = Path(__file__).resolve().parents[2]
RATE_HZ = 200.0
RUN_FOR_S = 2.0  # before the kill
MAX_RUN_S = 30.0  # the recorder exits by itself after this, should the kill never come
CONFIG = {"scenario": "durability", "rate_hz": RATE_HZ}


def frame_for(seq: int) -> np.ndarray:
    """The frame recorded with sequence number ``seq``: both processes compute it."""
    return np.random.default_rng(seq).integers(0, 256, (60, 66), dtype=np.uint8)


def record_until_killed(path: Path) -> None:
    with FlightRecorder(path, CONFIG) as rec:
        print("READY", flush=True)
        rec.event(0.0, "recording")
        t0 = time.perf_counter()
        seq = 0
        while time.perf_counter() - t0 < MAX_RUN_S:
            rec.frame(seq, seq / RATE_HZ, frame_for(seq))
            print(seq, f"{time.time():.6f}", flush=True)
            seq += 1
            time.sleep(max(0.0, t0 + seq / RATE_HZ - time.perf_counter()))


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs POSIX SIGKILL")
def test_that_a_recorder_killed_with_sigkill_leaves_every_frame_older_than_a_second(tmp_path: Path) -> None:
    out, stdout = tmp_path / "killed.mcap", tmp_path / "stdout.txt"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    with stdout.open("w") as fh:
        proc = subprocess.Popen([sys.executable, "-m", "tests.integration.test_flightlog_durability", str(out)],
                                cwd=REPO, env=env, stdout=fh, stderr=subprocess.STDOUT)  # fmt: skip
    try:
        deadline = time.monotonic() + 30.0
        while "READY" not in stdout.read_text():
            assert proc.poll() is None, f"the recorder exited early:\n{stdout.read_text()}"
            assert time.monotonic() < deadline, "the recorder did not start within 30 s"
            time.sleep(0.02)
        time.sleep(RUN_FOR_S)
        kill_time = time.time()
        proc.send_signal(signal.SIGKILL)
        assert proc.wait(timeout=10) == -signal.SIGKILL
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)

    written = {}
    for line in stdout.read_text().splitlines()[1:]:
        parts = line.split()
        if len(parts) == 2:  # the last line may be cut by the kill
            written[int(parts[0])] = float(parts[1])
    must_survive = sorted(seq for seq, wall in written.items() if wall < kill_time - 1.0)
    assert len(must_survive) >= 50, f"the recorder wrote too slowly: {len(written)} frames in {RUN_FOR_S} s"

    log = read_flight(out)
    assert log.recovered and "did not finish" in (log.problem or "")
    assert log.config == CONFIG and [e["text"] for e in log.events] == ["recording"]
    seqs = [f.seq for f in log.frames]
    assert seqs == list(range(len(seqs))), "recovered frames are a gap-free prefix"
    assert set(must_survive) <= set(seqs)
    for f in log.frames:
        assert f.frame.tobytes() == frame_for(f.seq).tobytes() and f.t_s == f.seq / RATE_HZ
    lost_s = kill_time - written[seqs[-1]]
    assert lost_s < 1.0, f"the last recovered frame was written {lost_s:.3f} s before the kill"


def _children(pid: int) -> list[int]:
    """The child processes of ``pid`` (Linux /proc), e.g. a companion's recorder process."""
    kids: list[int] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        kids += [int(k) for k in (task / "children").read_text().split()]
    return kids


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return not Path(f"/proc/{pid}/stat").read_text().split(") ")[-1].startswith("Z")


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs SIGKILL and Linux /proc")
@pytest.mark.parametrize("killed", ["companion", "companion-and-recorder"])
def test_that_avdm_uav_fly_killed_mid_flight_leaves_a_log_that_replay_reads(tmp_path: Path, killed: str) -> None:
    """The real launcher flying the simulated vehicle over loopback, SIGKILLed mid-flight.

    Killed alone, the companion's recorder process finishes the file: a complete log with
    every frame the companion processed. Killed with its recorder (its whole process group,
    as an out-of-memory kill or a power-cut-like crash would), the file is recovered up to
    about one flush interval before the kill.
    """
    from avdm_uav.cli import main
    from tests.integration.simproc import serve

    comp = tmp_path / "companion"
    mcap = comp / "flight.mcap"
    with serve(tmp_path, duration=90.0) as sim:  # long enough for a fresh clone's first compile and the flight
        sim.wait_ready(timeout_s=180.0)  # in a fresh clone the vehicle first compiles its render kernels
        cmd = [sys.executable, "-m", "avdm_uav.cli", "fly", "--connect", f"udpin:127.0.0.1:{sim.udp}", "--camera", sim.frames,
               "--config", str(REPO / "configs" / "scenarios" / "grating_hills.yaml"), "--out", str(comp), "--duration", "60"]  # fmt: skip
        with (tmp_path / "fly.log").open("w") as fh:
            fly = subprocess.Popen(cmd, cwd=REPO, stdout=fh, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            deadline = time.monotonic() + 120.0
            while not mcap.is_file() or mcap.stat().st_size == 0:  # the header and configuration, before any frame
                assert fly.poll() is None, (tmp_path / "fly.log").read_text()
                assert time.monotonic() < deadline, "fly did not start recording"
                time.sleep(0.01)
            # Frames are flowing once the flushed part holds a second of them: the companion has
            # compiled its kernels (a fresh clone's first frames wait for numba) and keeps up. The
            # file's size says nothing: the telemetry alone (ATTITUDE at 100 Hz) fills chunks.
            while _frames_logged(mcap) < 200:
                assert fly.poll() is None, (tmp_path / "fly.log").read_text()
                assert time.monotonic() < deadline, "no frames reached the log"
                time.sleep(0.05)
            frames_seen = time.monotonic()  # no earlier than the first frame's arrival
            time.sleep(3.0)
            kids = _children(fly.pid)
            assert len(kids) == 1, (kids, fly.poll(), (tmp_path / "fly.log").read_text())
            (recorder,) = kids
            flying_s = time.monotonic() - frames_seen
            if killed == "companion":
                fly.send_signal(signal.SIGKILL)
            else:
                os.killpg(fly.pid, signal.SIGKILL)
            assert fly.wait(timeout=10) == -signal.SIGKILL
            deadline = time.monotonic() + 30.0
            while _alive(recorder):  # alone, it finishes the file; killed too, it is gone at once
                assert time.monotonic() < deadline, "the recorder process did not end after the companion was killed"
                time.sleep(0.01)
        finally:
            if fly.poll() is None:
                os.killpg(fly.pid, signal.SIGKILL)
                fly.wait(timeout=10)
    assert not (comp / "fly_summary.json").exists()  # it really died mid-flight
    out = tmp_path / "replay"
    assert main(["replay", str(mcap), "--out", str(out)]) == 0
    doc = json.loads((out / "replay.json").read_text())
    if killed == "companion":
        assert doc["recovered"] is False and doc["problem"] is None
    else:
        assert doc["recovered"] is True and "did not finish" in doc["problem"]
    assert doc["comparison"]["identical"] is True and doc["comparison"]["missing_frames"] == 0
    t = [e["t_s"] for e in doc["estimates"]]
    # Frames arrive in real time: with the recorder alive nothing older than its last batch
    # (20 ms) is lost, without it nothing older than a flush interval (0.5 s) and a margin.
    lost_s = 0.1 if killed == "companion" else 1.0
    assert t[-1] - t[0] >= flying_s - lost_s - 0.25, f"only {t[-1] - t[0]:.2f} s of a {flying_s:.2f} s flight recovered"


def _frames_logged(mcap: Path) -> int:
    """How many camera frames the flushed part of a flight log being written holds."""
    from avdm_uav.flightlog import read_flight

    try:
        return len(read_flight(mcap).frames)
    except Exception:  # not one whole chunk yet
        return 0


if __name__ == "__main__":
    record_until_killed(Path(sys.argv[1]))
