"""What the vehicle's side (``sim_bridge``) and the companion's side (``avdm_uav``) share.

It imports neither side: the MAVLink wire (framing, signing, codecs, mode numbers), the
typed setpoints and their codecs, the camera frame stream, the OpenCV adapter, config
loading and the project's errors. Either process loads only this and its own side.
"""

from avdm_common import numba_target  # noqa: F401  (first: one numba compile target on every CPU model)
