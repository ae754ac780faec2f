"""The software-in-the-loop vehicle: JSBSim flight dynamics, terrain, a rendered downward
camera and a MAVLink vehicle endpoint, composed by a small runner."""

from avdm_common import numba_target  # noqa: F401  (first: one numba compile target on every CPU model)
