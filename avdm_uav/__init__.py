"""avdm-uav: visually guided terrain following with the Angular Velocity Decoding Model.

The package is a flight-control companion: frames from a downward camera go through the
AVDM (``avdm_uav.model``), which estimates the ventral angular velocity omega = v / h, and
a controller (``avdm_uav.control``) regulates omega to a constant by sending setpoints to
an autopilot over MAVLink.
"""

from __future__ import annotations

from avdm_common import numba_target  # noqa: F401  (first: one numba compile target on every CPU model)

__version__ = "0.1.0"
