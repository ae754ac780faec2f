"""A real ``avdm-sim serve`` started on the ground, flown by a ground station's pymavlink on loopback UDP.

Issue #11, item 11: arm in OFFBOARD (setpoints streaming), climb by vz < 0, LAND, landed and
disarmed, a mode change (no false crash), re-arm and climb again.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil

from avdm_common.mavwire import PX4_MAIN_AUTO, PX4_MAIN_OFFBOARD, PX4_SUB_AUTO_LOITER
from tests.conftest import CONFIGS
from tests.integration.simproc import serve

pytestmark = pytest.mark.slow

GROUND_START = CONFIGS / "scenarios" / "ground_start.yaml"


class Station:
    """A ground station: heartbeats and velocity setpoints at 20 Hz, the vehicle's state as reported."""

    def __init__(self, port: int) -> None:
        self.mav = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=245, source_component=190)
        self.landed_state = -1
        self.armed = False
        self.custom_mode = -1
        self.rel_alt_m = float("nan")
        self.acks: list[tuple[int, int]] = []
        self._hb = 0.0

    def pump(self, seconds: float, vz_down_m_s: float | None = None) -> None:
        end = time.monotonic() + seconds
        next_sp = 0.0
        while (now := time.monotonic()) < end:
            if now - self._hb >= 0.5:
                self.mav.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                self._hb = now
            if vz_down_m_s is not None and now >= next_sp:
                self.mav.mav.set_position_target_local_ned_send(0, 1, 1, mavutil.mavlink.MAV_FRAME_LOCAL_NED, 2503,
                                                                0, 0, 0, 0, 0, vz_down_m_s, 0, 0, 0, 0, 0)  # fmt: skip
                next_sp = now + 0.05
            m = self.mav.recv_match(blocking=True, timeout=0.01)
            while m is not None:
                self._seen(m)
                m = self.mav.recv_match(blocking=False)

    def _seen(self, m: Any) -> None:
        kind = m.get_type()
        if kind == "EXTENDED_SYS_STATE":
            self.landed_state = m.landed_state
        elif kind == "HEARTBEAT" and m.get_srcSystem() == 1:
            self.armed = bool(m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self.custom_mode = m.custom_mode
        elif kind == "GLOBAL_POSITION_INT":
            self.rel_alt_m = m.relative_alt / 1000.0
        elif kind == "COMMAND_ACK":
            self.acks.append((m.command, m.result))

    def command(self, command: int, *params: float, vz_down_m_s: float | None = None) -> int:
        p = [*params, *([0.0] * (7 - len(params)))]
        n = len(self.acks)
        self.mav.mav.command_long_send(1, 1, command, 0, *p)
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            self.pump(0.05, vz_down_m_s)
            for c, r in self.acks[n:]:
                if c == command:
                    return r
        raise AssertionError(f"no COMMAND_ACK for {command}")

    def wait(self, what: Any, timeout_s: float, vz_down_m_s: float | None = None) -> None:
        deadline = time.monotonic() + timeout_s
        while not what():
            assert time.monotonic() < deadline, f"timed out: landed_state {self.landed_state}, armed {self.armed}"
            self.pump(0.05, vz_down_m_s)

    def take_off(self) -> None:
        A = mavutil.mavlink
        self.pump(1.2, 0.0)
        assert self.command(A.MAV_CMD_DO_SET_MODE, 1, PX4_MAIN_OFFBOARD, 0, vz_down_m_s=0.0) == A.MAV_RESULT_ACCEPTED
        assert self.command(A.MAV_CMD_COMPONENT_ARM_DISARM, 1, vz_down_m_s=0.0) == A.MAV_RESULT_ACCEPTED
        self.pump(1.0, 0.0)
        assert self.armed and self.landed_state == A.MAV_LANDED_STATE_ON_GROUND  # armed, vz = 0: idles on the ground
        self.wait(lambda: self.rel_alt_m > 1.5, 6.0, vz_down_m_s=-1.0)
        assert self.landed_state == A.MAV_LANDED_STATE_IN_AIR


def test_that_a_served_ground_start_takes_off_lands_disarms_changes_mode_and_takes_off_again(tmp_path: Path) -> None:
    A = mavutil.mavlink
    with serve(tmp_path, scenario=GROUND_START, duration=40.0) as sim:
        gcs = Station(sim.udp)
        gcs.wait(lambda: gcs.landed_state >= 0, 20.0)  # the vehicle is on the air (after its wait for us)
        assert gcs.landed_state == A.MAV_LANDED_STATE_ON_GROUND and not gcs.armed
        gcs.take_off()
        assert gcs.command(A.MAV_CMD_NAV_LAND) == A.MAV_RESULT_ACCEPTED
        gcs.wait(lambda: not gcs.armed, 12.0)  # touchdown, 1 s land detector, COM_DISARM_LAND 2 s
        assert gcs.landed_state == A.MAV_LANDED_STATE_ON_GROUND and gcs.rel_alt_m < 0.1
        hold = mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert gcs.command(A.MAV_CMD_DO_SET_MODE, hold, PX4_MAIN_AUTO, PX4_SUB_AUTO_LOITER) == A.MAV_RESULT_ACCEPTED
        gcs.pump(1.0)
        assert sim.process.poll() is None  # no false crash ended the run
        gcs.take_off()  # re-armed after the landing, and up again
        sim.process.terminate()
        sim.process.wait(timeout=20)
    served = json.loads((sim.out / "serve_summary.json").read_text())
    assert not served["crashed"] and served["armed_at_end"] and not served["landed_at_end"]
    events = " | ".join(served["events"])
    assert events.count("airborne") == 2 and "landed: disarmed (COM_DISARM_LAND 2 s)" in events
