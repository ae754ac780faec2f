"""The vehicle's track as Foxglove's Map and 3D panels show it, from the telemetry the
companion receives: ``foxglove.LocationFix`` from GLOBAL_POSITION_INT and
``foxglove.PoseInFrame`` from LOCAL_POSITION_NED with the latest ATTITUDE.

Units and frames:

- ``location_fix``: GLOBAL_POSITION_INT's ``lat``/``lon`` (degE7) as degrees, ``alt`` (mm above
  mean sea level, as the autopilot reports it: not the WGS84 ellipsoid a GNSS receiver's fix
  would give) as metres, ``hdg`` (cdeg, 65535 unknown) as ``heading`` in radians clockwise from
  north, ``vx``/``vy``/``vz`` (cm/s, NED) as ``velocity`` in m/s East-North-Up. The autopilot
  gives no covariance: ``position_covariance`` nine zeros, ``position_covariance_type`` 0
  (UNKNOWN). No fix (lat = lon = 0, which ArduPilot sends before it has one, or out of range):
  no message.
- ``pose_in_frame``: in the frame ``POSE_FRAME_ID`` ("local_enu"): the autopilot's local origin
  (its EKF origin, usually home) with axes East, North, Up, as Foxglove's 3D panel expects
  (ENU, z up). The pose is the body's: position (x east, y north, z up) from LOCAL_POSITION_NED
  (x north, y east, z down, m), orientation the quaternion of the body frame FLU (forward,
  left, up) in ENU, from ATTITUDE's roll, pitch and yaw (rad, FRD body in NED, the aerospace
  Z-Y-X order): q_enu_flu = q(NED->ENU) * q_ned_frd * q(FLU->FRD). So a level vehicle heading
  north points along the 3D panel's +y axis. Without an ATTITUDE yet, or with a NaN: no pose.

Times: each message's ``timestamp`` is the log time of the MAVLink message it came from (the
recorder's clock, as for the camera frames), not the autopilot's boot time.

Pure functions over the messages' field dicts (``msg.to_dict()``, or what a log holds).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

__all__ = ["FIX_FRAME_ID", "POSE_FRAME_ID", "enu_flu_quaternion", "location_fix", "pose_in_frame", "stamp"]

FIX_FRAME_ID = "vehicle"  # the fix is the vehicle's position (its autopilot's estimate)
POSE_FRAME_ID = "local_enu"  # the autopilot's local origin, axes East-North-Up
_UNKNOWN_HEADING_CDEG = 65535
_HALF_SQRT2 = math.sqrt(0.5)


def stamp(log_time_ns: int) -> dict[str, int]:
    """Foxglove's time: whole seconds and nanoseconds."""
    return {"sec": log_time_ns // 1_000_000_000, "nsec": log_time_ns % 1_000_000_000}


def _number(fields: Mapping[str, Any], name: str) -> float | None:
    value = fields.get(name)
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value) if math.isfinite(value) else None


def location_fix(fields: Mapping[str, Any], log_time_ns: int) -> dict[str, Any] | None:
    """The LocationFix of one GLOBAL_POSITION_INT's fields, or None without a fix."""
    lat_e7, lon_e7, alt_mm = (_number(fields, k) for k in ("lat", "lon", "alt"))
    if lat_e7 is None or lon_e7 is None or alt_mm is None:
        return None
    lat_deg, lon_deg = lat_e7 / 1e7, lon_e7 / 1e7
    if (lat_e7 == 0 and lon_e7 == 0) or abs(lat_deg) > 90.0 or abs(lon_deg) > 180.0:
        return None
    fix: dict[str, Any] = {"timestamp": stamp(log_time_ns), "frame_id": FIX_FRAME_ID, "latitude": lat_deg,
                           "longitude": lon_deg, "altitude": alt_mm / 1000.0, "position_covariance": [0.0] * 9,
                           "position_covariance_type": 0}  # fmt: skip
    hdg_cdeg = _number(fields, "hdg")
    if hdg_cdeg is not None and hdg_cdeg != _UNKNOWN_HEADING_CDEG:
        fix["heading"] = math.radians(hdg_cdeg / 100.0)
    v_cm_s = [_number(fields, k) for k in ("vx", "vy", "vz")]
    if all(v is not None for v in v_cm_s):
        north, east, down = (v / 100.0 for v in v_cm_s)  # type: ignore[operator]
        fix["velocity"] = {"x": east, "y": north, "z": -down}
    return fix


def _product(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    """Hamilton product of quaternions (w, x, y, z)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)  # fmt: skip


_Q_ENU_NED = (0.0, _HALF_SQRT2, _HALF_SQRT2, 0.0)  # 180 deg about (x + y): swaps x and y, flips z
_Q_FRD_FLU = (0.0, 1.0, 0.0, 0.0)  # 180 deg about x: flips y and z


def enu_flu_quaternion(roll_rad: float, pitch_rad: float, yaw_rad: float) -> tuple[float, float, float, float]:
    """The body's orientation (FLU in ENU, (w, x, y, z), w >= 0) from the aerospace Euler
    angles of FRD in NED (Z-Y-X: yaw, then pitch, then roll)."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    q_ned_frd = (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                 cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)  # fmt: skip
    q = _product(_product(_Q_ENU_NED, q_ned_frd), _Q_FRD_FLU)
    return q if q[0] >= 0 else (-q[0], -q[1], -q[2], -q[3])


def pose_in_frame(local: Mapping[str, Any], attitude: Mapping[str, Any] | None, log_time_ns: int) -> dict[str, Any] | None:
    """The PoseInFrame of one LOCAL_POSITION_NED's fields with the latest ATTITUDE's, or None
    if either is missing or not finite."""
    if attitude is None:
        return None
    north, east, down = (_number(local, k) for k in ("x", "y", "z"))
    roll, pitch, yaw = (_number(attitude, k) for k in ("roll", "pitch", "yaw"))
    if north is None or east is None or down is None or roll is None or pitch is None or yaw is None:
        return None
    w, x, y, z = enu_flu_quaternion(roll, pitch, yaw)
    return {"timestamp": stamp(log_time_ns), "frame_id": POSE_FRAME_ID,
            "pose": {"position": {"x": east, "y": north, "z": -down}, "orientation": {"x": x, "y": y, "z": z, "w": w}}}  # fmt: skip
