"""Starting ``avdm-sim serve`` as a real subprocess on loopback, for integration tests."""

from __future__ import annotations

import contextlib
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from tests.conftest import CONFIGS

HILLS = CONFIGS / "scenarios" / "grating_hills.yaml"
FLAT = CONFIGS / "scenarios" / "flat.yaml"


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Sim:
    process: subprocess.Popen
    udp: int
    frames: str
    out: Path
    log: Path

    def output(self) -> str:
        return self.log.read_text()

    def wait_ready(self, timeout_s: float = 30.0) -> None:
        """Until the vehicle is on the air (its start-up line printed)."""
        deadline = time.monotonic() + timeout_s
        while "avdm-sim:" not in self.output():
            assert self.process.poll() is None, f"avdm-sim exited:\n{self.output()}"
            assert time.monotonic() < deadline, f"avdm-sim not up within {timeout_s:g} s"
            time.sleep(0.02)


@contextlib.contextmanager
def serve(tmp: Path, *extra: str, scenario: Path = HILLS, duration: float = 8.0, vehicle_listens: bool = False,
          wait: float = 20.0) -> Iterator[Sim]:  # fmt: skip
    """``avdm-sim serve`` on free ports. The vehicle sends to the companion's udpin (PX4 SITL
    style), or with ``vehicle_listens`` listens itself (udpin) for a companion's udpout."""
    udp = free_port()
    frames = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    url = f"udpin:127.0.0.1:{udp}" if vehicle_listens else f"udpout:127.0.0.1:{udp}"
    out = tmp / "sim"
    log = tmp / "sim.log"
    cmd = [sys.executable, "-m", "sim_bridge.cli", "serve", str(scenario), "--mavlink", url, "--frames", frames,
           "--duration", str(duration), "--out", str(out), *extra]  # fmt: skip
    if wait > 0:
        cmd += ["--wait-for-companion", str(wait)]
    with log.open("w") as fh:
        p = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT)
    try:
        yield Sim(p, udp, frames, out, log)
    finally:
        if p.poll() is None:
            p.terminate()
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
