"""Optical-flow sensor messages as typed values, with their MAVLink codecs beside them.

The companion can act as the autopilot's optical-flow sensor (``avdm_uav.flowsensor`` builds
these values); this module only carries them on the wire, as ``setpoints`` does for the
setpoints: one frozen dataclass per message with the MAVLink field names and units, and
``to_msg`` / ``from_msg``.

Wire format (MAVLink common.xml)
--------------------------------
``OpticalFlowRad`` -- OPTICAL_FLOW_RAD (#106), what PX4 reads (``mavlink_receiver.cpp``
``handle_message_optical_flow_rad``): ``integration_time_us``; ``integrated_x``,
``integrated_y`` the image motion in rad over that interval, "sensor RH rotation about the X
(Y) axis induces a positive flow; sensor linear motion along the positive Y axis induces a
negative integrated_x, along the positive X axis a positive integrated_y"; the gyro integrals
in rad (RH about X, Y, Z); ``temperature`` in cdegC; ``quality`` 0 (no valid flow) to 255;
``time_delta_distance_us`` and ``distance`` in m (negative: unknown).

``OpticalFlow`` -- OPTICAL_FLOW (#100), what ArduPilot's ``AP_OpticalFlow_MAV`` reads
(``FLOW_TYPE`` 5): ``flow_rate_x``, ``flow_rate_y`` in rad/s in the same axes and senses as
OPTICAL_FLOW_RAD (used once either is non-zero; else the dezi-pixel ``flow_x``, ``flow_y``),
``quality`` (averaged); ArduPilot takes its own gyro and ignores ``flow_comp_m_*`` and
``ground_distance``.

``from_msg`` never raises: a message of another type gives None.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from avdm_common.mavwire import MavMessage, mav

INT16_MAX = 32767


@dataclass(frozen=True, slots=True)
class OpticalFlowRad:
    time_usec: int  # the latest frame's exposure on the vehicle's clock (PX4 stamps the arrival anyway)
    integration_time_us: int
    integrated_x: float  # rad
    integrated_y: float  # rad
    integrated_xgyro: float  # rad
    integrated_ygyro: float  # rad
    integrated_zgyro: float  # rad
    quality: int  # 0..255, 0: no valid flow
    temperature: int = 0  # cdegC (no sensor: 0)
    time_delta_distance_us: int = 0
    distance: float = -1.0  # m; negative: unknown
    sensor_id: int = 0


@dataclass(frozen=True, slots=True)
class OpticalFlow:
    time_usec: int
    flow_x: int  # dezi-pixels over the interval, int16
    flow_y: int
    flow_comp_m_x: float  # m/s, rotation removed (0 here: no distance is known; ground_distance says so)
    flow_comp_m_y: float
    quality: int  # 0..255
    ground_distance: float  # m; negative: unknown
    flow_rate_x: float  # rad/s
    flow_rate_y: float  # rad/s
    sensor_id: int = 0


FlowMessage = OpticalFlowRad | OpticalFlow


def _int16(x: float) -> int:
    return int(max(-INT16_MAX, min(INT16_MAX, round(x)))) if math.isfinite(x) else 0


def to_msg(m: FlowMessage) -> MavMessage:
    """The MAVLink message of a flow value."""
    if isinstance(m, OpticalFlowRad):
        return mav.MAVLink_optical_flow_rad_message(
            m.time_usec, m.sensor_id, m.integration_time_us, m.integrated_x, m.integrated_y, m.integrated_xgyro,
            m.integrated_ygyro, m.integrated_zgyro, m.temperature, m.quality, m.time_delta_distance_us, m.distance,
        )  # fmt: skip
    return mav.MAVLink_optical_flow_message(
        m.time_usec, m.sensor_id, _int16(m.flow_x), _int16(m.flow_y), m.flow_comp_m_x, m.flow_comp_m_y, m.quality,
        m.ground_distance, m.flow_rate_x, m.flow_rate_y,
    )  # fmt: skip


def from_msg(msg: MavMessage) -> FlowMessage | None:
    """The flow value of a received OPTICAL_FLOW_RAD or OPTICAL_FLOW; None for any other message."""
    t = msg.get_type()
    if t == "OPTICAL_FLOW_RAD":
        return OpticalFlowRad(int(msg.time_usec), int(msg.integration_time_us), float(msg.integrated_x),
                              float(msg.integrated_y), float(msg.integrated_xgyro), float(msg.integrated_ygyro),
                              float(msg.integrated_zgyro), int(msg.quality), int(msg.temperature),
                              int(msg.time_delta_distance_us), float(msg.distance), int(msg.sensor_id))  # fmt: skip
    if t == "OPTICAL_FLOW":
        return OpticalFlow(int(msg.time_usec), int(msg.flow_x), int(msg.flow_y), float(msg.flow_comp_m_x),
                           float(msg.flow_comp_m_y), int(msg.quality), float(msg.ground_distance),
                           float(msg.flow_rate_x), float(msg.flow_rate_y), int(msg.sensor_id))  # fmt: skip
    return None
