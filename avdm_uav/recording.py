"""Recording a flight: ``flight.mcap`` (frames, estimates, commands, events, telemetry, the
effective configuration) and ``flight.tlog`` (the MAVLink traffic in both directions).

The same object serves ``avdm-uav fly`` (wall-clock log times) and the SITL (the
simulation's clock on a wall-clock base). Everything is set up, and every problem with the
output directory reported, before the flight starts; afterwards nothing here can stop a
flight: a write that fails (a full disk) stops that file, and ``status()`` says what was lost
(see ``flightlog_process`` and ``mavwire.TlogWriter``). A MAVLink flood is capped in both
files; the frames, estimates, commands and events never are.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from avdm_common.camera import CameraGeometry
from avdm_common.configio import to_mapping
from avdm_common.mavwire import TlogWriter
from avdm_uav import __version__
from avdm_uav.control import Command
from avdm_uav.flightlog import FlightLogError
from avdm_uav.flightlog_process import RecorderProcess
from avdm_uav.model import Estimate

MCAP_NAME = "flight.mcap"
TLOG_NAME = "flight.tlog"


def flight_config(
    model: Any, companion: Any, controller: Any, camera: dict[str, Any], extra: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The effective configuration of a flight, as plain data (what replay needs)."""
    doc = {
        "model": to_mapping(model),
        "companion": to_mapping(companion),
        "controller": to_mapping(controller),
        "camera": camera,
        "software": {"avdm-uav": __version__},
    }
    doc.update(extra or {})
    return doc


class FlightRecording:
    """One flight's MCAP (written by a recorder process) and tlog, with the hooks the flight
    loops call. ``realtime``: drop records rather than wait when the recorder falls behind
    (a real flight must not stall; a lockstep flight waits and loses nothing)."""

    def __init__(self, out_dir: Path, config: dict[str, Any], attachments: dict[str, bytes] | None = None,
                 clock_s: Callable[[], float] | None = None, realtime: bool = False) -> None:  # fmt: skip
        try:
            out_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise FlightLogError(f"cannot record the flight in {out_dir}: {exc.strerror or exc}") from None
        self.clock_s = clock_s if clock_s is not None else time.time
        self.mcap = RecorderProcess(out_dir / MCAP_NAME, config, attachments, start_log_time_ns=self._now_ns(),
                                    drop_when_behind=realtime)  # fmt: skip
        try:
            self.tlog = TlogWriter(out_dir / TLOG_NAME, clock=self.clock_s)
        except OSError as exc:
            self.mcap.close()
            raise FlightLogError(f"cannot record the flight's MAVLink to {out_dir / TLOG_NAME}: {exc.strerror or exc}") from None
        self.out_dir = out_dir

    @property
    def recorder_pid(self) -> int:
        """The recorder process (for its CPU time)."""
        return self.mcap.pid

    def _now_ns(self) -> int:
        return int(self.clock_s() * 1e9)

    def frame(self, seq: int, t_s: float, frame: np.ndarray, est: Estimate, cmd: Command, sent: bool, active: bool,
              steady: bool, speed_ratio: float = math.nan) -> None:  # fmt: skip
        """One frame as the companion saw it: the pixels, the estimate, the command; ``sent``:
        a setpoint went out; ``active``: the vehicle was the companion's (the command is the
        controller's, not the neutral setpoint); ``steady``: what the controller was told of
        the flight's steadiness (from the telemetry; replay gives it back), and ``speed_ratio``
        its speed over the cruise."""
        self.mcap.frame(seq, t_s, frame, est, cmd, sent, self._now_ns(), active, steady, speed_ratio)

    def message(self, msg: Any, _now_s: float | None = None) -> None:
        """A MAVLink message the companion received (the tlog gets its bytes from the link)."""
        self.mcap.mavlink_message(msg, self._now_ns())

    def event(self, t_s: float, text: str) -> None:
        self.mcap.event(t_s, text, self._now_ns())

    def status(self) -> dict[str, Any]:
        """What the recording lost so far (callable mid-flight; final after ``close()``):

        ``ok``: nothing was lost (the flood cap's drops aside: they are the budget's choice);
        ``error``: one line per file that stopped, which file and errno (None: none did);
        ``stopped_at_s``: seconds of the flight's clock after the recording started when the
        first file stopped; ``frames_not_recorded`` and ``messages_not_recorded`` (estimates,
        commands, events, telemetry) missing from the MCAP (None: not known, its recorder died
        before it could say); ``tlog_records_lost``; ``mavlink_capped`` and ``tlog_capped``:
        what the flood cap left out, by message type."""
        m, t = self.mcap.status(), self.tlog.status()
        tlog_stopped = None if t["stopped_at_s"] is None else round(t["stopped_at_s"] - self.mcap.start_log_time_ns / 1e9, 3)
        stops = [s for s in (m["stopped_at_s"], tlog_stopped) if s is not None]
        errors = [e for e in (m["error"], t["error"]) if e]
        return {"ok": bool(m["ok"] and t["ok"]), "error": "; ".join(errors) or None,
                "stopped_at_s": min(stops) if stops else None, "frames_not_recorded": m["frames_not_recorded"],
                "messages_not_recorded": m["messages_not_recorded"], "tlog_records_lost": t["lost"],
                "mavlink_capped": m["mavlink_capped"], "tlog_capped": t["capped"]}  # fmt: skip

    def close(self) -> dict[str, Any]:
        """Ends both files; the files, the counts and ``status()``."""
        counts = self.mcap.close()
        self.tlog.close()
        return {"mcap": str(self.out_dir / MCAP_NAME), "tlog": str(self.out_dir / TLOG_NAME), "counts": counts,
                "tlog_records": self.tlog.records, "dropped": self.mcap.dropped, **self.status()}  # fmt: skip


def attachments_for(*paths: Path | None) -> dict[str, bytes]:
    out = {}
    for p in paths:
        if p is not None and p.is_file():
            out[p.name] = p.read_bytes()
    return out


def camera_doc(camera: CameraGeometry) -> dict[str, Any]:
    """The camera as the companion knows it (size, pitch, rate, mounting), as plain data."""
    return to_mapping(camera)
