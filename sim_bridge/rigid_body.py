"""The vehicle's state and its actuator command: plain data, standard library only.

A controller imports these without importing JSBSim; ``sim_bridge.jsbsim_vehicle`` (the
module that does) re-exports them.

Frames and units (the conventions every part of the simulator shares):

* World: NED. ``x_m`` north along the track (the terrain's x axis), ``y_m`` east, heights
  up (``altitude_m`` above the terrain datum, ``vz_up_m_s`` up). Both horizontal positions
  are arc lengths along the datum sphere (see ``sim_bridge.jsbsim_vehicle``).
* Body: FRD (x forward, y right, z down). Euler angles ZYX (yaw, then pitch, then roll):
  ``roll_rad``, ``pitch_rad`` (positive nose up), ``yaw_rad`` (0 = north, positive towards
  east, in (-pi, pi]). Body rates ``p_rad_s``, ``q_rad_s``, ``r_rad_s`` about body x, y, z
  (``q_rad_s`` > 0 pitches the nose up).
* SI units throughout: m, m/s, m/s^2, rad, rad/s, N, N m, s.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

__all__ = ["Actuators", "VehicleState", "new_vehicle_state"]

Vector3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Actuators:
    """What a controller commands of a multirotor's rotors, held over one physics step.

    ``thrust_n``: collective thrust along body -z (up in a level hover), N, >= 0.
    ``moments_n_m``: body moments (roll about x, pitch about y, yaw about z), N m; a positive
    pitch moment pitches the nose up.

    These are commands: the vehicle clamps them to its limits and passes them through the
    rotors' first-order lag, so the thrust that acts is ``VehicleState.thrust_n``.
    """

    thrust_n: float
    moments_n_m: Vector3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class VehicleState:
    """The vehicle at time ``t_s`` (s since its start), one per physics step.

    The first eight fields are those of the vertical point mass; the rest are the rigid
    body's and default to a level, still, windless vehicle (which the point mass is).
    """

    t_s: float
    x_m: float  # north position: distance flown north from the start datum
    altitude_m: float  # height of the CG above the terrain datum (z = 0 is the datum)
    vz_up_m_s: float  # up velocity
    vx_m_s: float  # north velocity
    terrain_m: float  # terrain height under the vehicle
    agl_m: float  # altitude_m - terrain_m
    ground_contact: bool  # a skid touches the terrain (within its depth of it)
    y_m: float = 0.0  # east position, arc length along the datum
    vy_m_s: float = 0.0  # east velocity
    roll_rad: float = 0.0
    pitch_rad: float = 0.0  # positive nose up
    yaw_rad: float = 0.0  # 0 = north, in (-pi, pi]
    p_rad_s: float = 0.0  # body roll rate
    q_rad_s: float = 0.0  # body pitch rate, > 0 nose up
    r_rad_s: float = 0.0  # body yaw rate
    # Specific force at the CG in body FRD, m/s^2: what an accelerometer reads, (0, 0, -g)
    # in a level hover, (0, 0, 0) in free fall.
    accel_body_m_s2: Vector3 = (0.0, 0.0, 0.0)
    wind_ned_m_s: Vector3 = (0.0, 0.0, 0.0)  # total wind at the vehicle (steady + gusts + turbulence), NED
    thrust_n: float = 0.0  # the rotors' actual collective thrust (after their lag), along body -z


# A frozen dataclass's __init__ sets each field through object.__setattr__, a Python-level call
# per field: 5-15 us for the 19 fields here, more than JSBSim's whole step. The vehicle makes
# one state per physics step, so it builds them through this mutable twin with the same slots
# (plain attribute stores) and then gives the object its real class: an ordinary VehicleState,
# frozen like any other, made in about a fifth of the time.
_VehicleStateBuilder = dataclasses.make_dataclass(
    "_VehicleStateBuilder",
    [
        (f.name, f.type) if f.default is dataclasses.MISSING else (f.name, f.type, dataclasses.field(default=f.default))
        for f in dataclasses.fields(VehicleState)
    ],
    slots=True,
)


def new_vehicle_state(*args: object) -> VehicleState:
    """``VehicleState(*args)``, made faster (the vehicle's per-step constructor): positional
    arguments in field order."""
    state = _VehicleStateBuilder(*args)
    state.__class__ = VehicleState
    return state  # type: ignore[return-value]
