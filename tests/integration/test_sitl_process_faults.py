"""Process faults of ``avdm-uav sitl --realtime`` (issue #11, item 10): however its parent
ends (SIGTERM, SIGKILL), no simulator, companion or recorder survives it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.integration.simproc import HILLS

pytestmark = [pytest.mark.slow, pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")]


def descendants(pid: int) -> set[int]:
    """Every live process below ``pid`` (children, grandchildren ...), from /proc."""
    out: set[int] = set()
    todo = [pid]
    while todo:
        p = todo.pop()
        try:
            kids = [int(k) for k in Path(f"/proc/{p}/task/{p}/children").read_text().split()]
        except OSError:
            continue
        out.update(kids)
        todo.extend(kids)
    return out


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"  # a zombie has exited (its parent, init here, reaps it)


def start_sitl(tmp: Path) -> tuple[subprocess.Popen[bytes], set[int]]:
    """``avdm-uav sitl --realtime`` until the vehicle, the companion and its recorder are all up."""
    cmd = [sys.executable, "-m", "avdm_uav.cli", "sitl", str(HILLS), "--realtime", "--duration", "60", "--out", str(tmp)]
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60.0
    while True:
        kids = descendants(p.pid)
        if len(kids) >= 3 and (tmp / "sim.log").is_file() and "avdm-sim:" in (tmp / "sim.log").read_text():
            return p, kids  # sim, fly and fly's recorder (at least)
        assert p.poll() is None, "sitl exited before its children were up"
        assert time.monotonic() < deadline, f"children not up: {kids}"
        time.sleep(0.2)


def assert_all_gone(pids: set[int], within_s: float) -> float:
    t0 = time.monotonic()
    while any(alive(pid) for pid in pids):
        assert time.monotonic() - t0 < within_s, f"still running {within_s:g} s later: {[p for p in pids if alive(p)]}"
        time.sleep(0.1)
    return time.monotonic() - t0


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_that_no_child_outlives_the_sitl_realtime_parent(tmp_path: Path, sig: signal.Signals) -> None:
    parent, kids = start_sitl(tmp_path)
    try:
        os.kill(parent.pid, sig)
        parent.wait(timeout=30)
        took_s = assert_all_gone(kids, within_s=15.0)
    finally:
        for pid in kids:
            if alive(pid):
                os.kill(pid, signal.SIGKILL)
    if sig == signal.SIGTERM:
        assert parent.returncode == 128 + signal.SIGTERM  # it stopped its children, then exited as killed by SIGTERM
    print(f"{sig.name}: {len(kids)} children gone {took_s:.1f} s later")
