"""The simulated multirotor's autopilot: PX4's multicopter cascade, in pure Python.

One verb, :meth:`FlightController.control`, takes the vehicle's state and the time step and
returns the :class:`~sim_bridge.rigid_body.Actuators` to hold over it. The setpoint methods
(``set_velocity``, ``set_attitude``, ``hold``, ``set_climb_rate``, ``arm``/``disarm``) are
what the MAVLink personality calls; nothing here reads a clock, a file or a socket.

The cascade, each stage as PX4 has it (PX4-Autopilot ``src/modules/mc_pos_control``,
``mc_att_control``, ``mc_rate_control``):

1. **Position -> velocity** (``PositionControl::_positionControl``): P on the position error
   (``MPC_XY_P``, ``MPC_Z_P``) added to the velocity feed-forward; the horizontal velocity
   setpoint limited to ``MPC_XY_VEL_MAX`` (the position part first, ``ControlMath::constrainXY``),
   the vertical one to ``-MPC_Z_VEL_MAX_UP .. MPC_Z_VEL_MAX_DN``.
2. **Velocity -> acceleration** (``_velocityControl``): PID, ``MPC_XY_VEL_{P,I,D}_ACC`` and
   ``MPC_Z_VEL_{P,I,D}_ACC``, in m/s^2 per m/s; the D term acts on the velocity's
   derivative low-passed at ``MPC_VELD_LP``; the vertical integral is kept within g.
3. **Acceleration -> thrust vector** (``_accelerationControl``): the thrust direction is
   ``(-a_n, -a_e, g)`` tilted at most ``MPC_TILTMAX_AIR`` (``ControlMath::limitTilt``), the
   collective thrust ``(a_d - g) * MPC_THR_HOVER / g`` projected on it, at least
   ``MPC_THR_MIN``; then the vertical thrust is prioritised within ``MPC_THR_MAX`` keeping
   ``MPC_THR_XY_MARG`` for the horizontal, and the integrators have PX4's anti-windup
   (vertical: stop integrating into the saturation; horizontal: tracking anti-windup with
   gain ``2 / MPC_XY_VEL_P_ACC``).
4. **Thrust vector -> attitude setpoint** (``ControlMath::thrustToAttitude`` /
   ``bodyzToAttitude``): body z along minus the thrust, body x towards the yaw setpoint;
   collective thrust = the vector's length (normalised, 0..1 of ``max_thrust_n``).
5. **Attitude -> body rates** (``AttitudeControl::update``, PX4 v1.14-v1.16): quaternion P
   control (``MC_ROLL_P``, ``MC_PITCH_P``, ``MC_YAW_P``) of the reduced attitude, with yaw
   de-prioritised by ``MC_YAW_WEIGHT``, the yaw-rate feed-forward added about the world
   z axis, each rate limited to ``MC_*RATE_MAX``.
6. **Body rates -> normalised torques** (``RateControl::update``): PID with feed-forward,
   ``MC_{ROLL,PITCH,YAW}RATE_{P,I,D,FF,K}`` (K scales P, I and D, as
   ``MulticopterRateControl`` does), the integral limited to ``MC_RR_INT_LIM``,
   ``MC_PR_INT_LIM``, ``MC_YR_INT_LIM``, reduced for large errors (PX4's i_factor) and
   frozen in the direction of a saturated output; the D term on the angular acceleration
   (the rates' difference low-passed at ``IMU_DGYRO_CUTOFF``).
7. **Torques -> moments**: ``torque_norm`` (clamped to -1..1, PX4's mixer range) times the
   vehicle's ``max_moment_*_n_m``; thrust in N = ``thrust_norm * max_thrust_n``.

Modes (:class:`Mode`) and their PX4 / ArduPilot meaning:

* ``HOLD`` (PX4 Hold, ArduPilot Loiter; entered by :meth:`~FlightController.hold` and at
  start): brake with a zero velocity setpoint, and on each axis group (horizontal,
  vertical) latch the position where the speed first falls below ``hold_latch_xy_m_s`` /
  ``hold_latch_z_m_s``; from then on hold it (steps 1-7). Yaw: held.
* ``CLIMB_RATE`` (:meth:`~FlightController.set_climb_rate`, for take-off and landing): the
  horizontal hold as in ``HOLD`` with a vertical velocity setpoint.
* ``VELOCITY`` (:meth:`~FlightController.set_velocity`, PX4 offboard velocity, ArduPilot
  GUIDED): the NED velocity setpoint on all three axes; 0 is 0 (vx = vy = 0 brakes to a
  stop and then keeps zero velocity, with no position latch: PX4 offboard has none). An axis
  left out makes the setpoint invalid, as in PX4 (see ``set_velocity``).
* ``ATTITUDE`` (:meth:`~FlightController.set_attitude`, SET_ATTITUDE_TARGET): the quaternion
  and normalised thrust flown as commanded (steps 5-7 only); no tilt limit, as in PX4.

Timing: ``control(state, dt_s)`` runs every stage once over ``dt_s`` (the personality calls
it at ``rate_hz``, 250 Hz by default; PX4 runs its rate loop at the gyro rate and its
position loop at the estimator's, here all run together). The controller's own clock is the
sum of the ``dt_s`` it was given; it measures setpoint age with it.

Frames: NED world, FRD body, quaternions ``(w, x, y, z)`` rotating body to world (PX4's
convention), angles and rates as in :mod:`sim_bridge.rigid_body`.

Deviations from PX4, and why:

* **Rate gains scaled with ``MC_*RATE_K``.** PX4's rate PID outputs a normalised torque for
  its mixer, sized for its reference airframes; here torque = ``torque_norm * max_moment``.
  With PX4's defaults (K = 1) this vehicle (0.5 N m over 0.01 kg m^2 in roll and pitch,
  0.1 N m over 0.02 kg m^2 in yaw) has a roll-rate loop of about 6.5 rad/s
  (``K P M / (J + K D M)``), no faster than the 6.5 rad/s attitude loop around it, and a
  yaw-rate loop of 1 rad/s: on the unit tests' plant a 5 deg pitch step overshot by 26 %
  and a 90 deg yaw step by 52 %. K (PX4's own "controller gain" that scales P, I and D
  together, range 0.01..5) is raised to ``MC_ROLLRATE_K = MC_PITCHRATE_K = 4`` (a
  roll-rate loop near 19 rad/s; the pitch step then settles in 0.4 s without overshoot)
  and ``MC_YAWRATE_K = 5`` (5 rad/s, the most PX4's range allows; 3 % yaw overshoot).
  Every P, I, D and FF keeps PX4's value.
* **``MC_ROLL_P`` / ``MC_PITCH_P`` = 6.5**, PX4's published default in releases v1.12-v1.16
  (no attitude reference model). PX4 main has since lowered them to 4.0 and added a
  reference model (``MC_REF_W_N``); that is not modelled.
* **Acceleration limits.** PX4 applies ``MPC_ACC_HOR``, ``MPC_ACC_UP_MAX`` and
  ``MPC_ACC_DOWN_MAX`` in its trajectory generators (Position mode, Auto, Hold's stopping
  point), not in ``PositionControl``; an offboard velocity step there reaches the PID
  unsmoothed, limited only by the tilt and the thrust. Here the PID's acceleration setpoint
  itself is limited: horizontally to ``MPC_ACC_HOR`` in norm, vertically to
  ``MPC_ACC_UP_MAX`` up and ``MPC_ACC_DOWN_MAX`` down, with the horizontal tracking
  anti-windup seeing the limited value. So an offboard step and a Hold brake accelerate at
  most as PX4's smoothed modes do (3 m/s^2, about 17 deg of tilt, by default).
* **Hold** brakes through the velocity loop and latches the position where it stopped
  (ArduPilot Loiter's semantics) instead of PX4 navigator's predicted stopping point flown
  by a jerk-limited trajectory; ``hold_latch_*`` are this module's keys, not PX4's.
* **Yaw hold.** With neither yaw nor yaw rate in the setpoint PX4 sets the yaw setpoint to
  the current yaw each cycle (the heading is not corrected, only its rate held at zero);
  here the heading is latched when such a setpoint starts and held. A yaw rate without a
  yaw is flown as PX4 does: yaw setpoint = current yaw, the rate fed forward.
* **Gravity** is the vehicle's ``gravity_m_s2`` (the project's 9.81), not PX4's
  CONSTANTS_ONE_G (9.80665). The state is noise-free, so PX4's gyro low-pass
  (``IMU_GYRO_CUTOFF``), velocity low-pass and notch (``MPC_VEL_LP``, ``MPC_VEL_NF_*``, off
  by default) and yaw-torque low-pass are not modelled; nor are PX4's hover-thrust
  estimator, takeoff ramp, land detector and airmode. On ground contact the integrators are
  held at zero and the hold position follows the vehicle (PX4 resets its integrators until
  it has taken off and does not integrate its rate loop while landed).
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Protocol

from avdm_common.configio import require
from avdm_common.errors import ConfigError
from sim_bridge.rigid_body import Actuators

__all__ = [
    "SETPOINT_TIMEOUT_S",
    "Actuators",
    "ControlStatus",
    "FlightController",
    "Mode",
    "MulticopterConfig",
    "RigidBodyState",
    "euler_from_quaternion",
    "quaternion_from_euler",
]

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]  # (w, x, y, z), body to world

# PX4 flies the last valid trajectory setpoint for this long after its position controller
# rejects a setpoint, then a failsafe setpoint (MulticopterPositionControl::Run, "200_ms").
SETPOINT_TIMEOUT_S = 0.2

_PX4_PREFIXES = ("mpc_", "mc_", "imu_")
_UNIT_SUFFIXES = ("_m_s2", "_m_s", "_deg_s", "_deg", "_hz")


class RigidBodyState(Protocol):
    """The fields of ``sim_bridge.rigid_body.VehicleState`` the controller reads."""

    @property
    def x_m(self) -> float: ...  # north
    @property
    def y_m(self) -> float: ...  # east
    @property
    def altitude_m(self) -> float: ...  # up, above the datum
    @property
    def vx_m_s(self) -> float: ...  # north
    @property
    def vy_m_s(self) -> float: ...  # east
    @property
    def vz_up_m_s(self) -> float: ...  # up
    @property
    def roll_rad(self) -> float: ...
    @property
    def pitch_rad(self) -> float: ...
    @property
    def yaw_rad(self) -> float: ...
    @property
    def p_rad_s(self) -> float: ...
    @property
    def q_rad_s(self) -> float: ...
    @property
    def r_rad_s(self) -> float: ...
    @property
    def ground_contact(self) -> bool: ...


class Mode(enum.StrEnum):
    HOLD = "hold"  # brake, then hold the position and altitude where it stopped
    CLIMB_RATE = "climb-rate"  # horizontal hold, vertical velocity setpoint
    VELOCITY = "velocity"  # NED velocity setpoint (offboard / GUIDED)
    ATTITUDE = "attitude"  # quaternion + normalised thrust, flown as commanded


@dataclass(frozen=True)
class MulticopterConfig:
    """The autopilot's parameters and the vehicle's physical ones it needs.

    Keys: PX4's parameter names in lower case, with a unit suffix where PX4's parameter has
    a unit (``_m_s``, ``_m_s2``, ``_deg``, ``_deg_s``, ``_hz``); values in PX4's units
    (degrees where PX4 uses degrees). :attr:`params` maps them back to PX4's names
    (``mpc_tiltmax_air_deg`` -> ``MPC_TILTMAX_AIR``). Defaults are PX4's published ones
    (PX4-Autopilot ``*_params.yaml``: mc_pos_control's gain, limits, position-control and
    autonomous files, mc_att_control, mc_rate_control; ``IMU_DGYRO_CUTOFF`` from sensors'
    imu_gyro_parameters.c) except the three ``mc_*rate_k`` (see the module docstring).
    The keys without a PX4 prefix are the vehicle's and this module's own.
    """

    # -- position and velocity control (mc_pos_control) --
    mpc_xy_p: float = 0.95  # m/s per m of horizontal position error
    mpc_z_p: float = 1.0  # m/s per m of vertical position error
    mpc_xy_vel_p_acc: float = 1.8  # m/s^2 per m/s of horizontal velocity error
    mpc_xy_vel_i_acc: float = 0.4  # m/s^2 per m of integrated horizontal velocity error
    mpc_xy_vel_d_acc: float = 0.2  # m/s^2 per m/s^2 of horizontal acceleration
    mpc_z_vel_p_acc: float = 4.0  # m/s^2 per m/s of vertical velocity error
    mpc_z_vel_i_acc: float = 2.0  # m/s^2 per m of integrated vertical velocity error
    mpc_z_vel_d_acc: float = 0.0  # m/s^2 per m/s^2 of vertical acceleration
    mpc_veld_lp_hz: float = 5.0  # low-pass cutoff of the velocity derivative (D term); 0 = unfiltered
    mpc_xy_vel_max_m_s: float = 12.0  # horizontal velocity setpoint limit
    mpc_z_vel_max_up_m_s: float = 3.0  # climb rate limit
    mpc_z_vel_max_dn_m_s: float = 1.5  # descent rate limit
    mpc_acc_hor_m_s2: float = 3.0  # horizontal acceleration setpoint limit (a deviation: see above)
    mpc_acc_up_max_m_s2: float = 4.0  # upward acceleration setpoint limit
    mpc_acc_down_max_m_s2: float = 3.0  # downward acceleration setpoint limit
    mpc_tiltmax_air_deg: float = 45.0  # tilt limit of the velocity-controlled modes
    mpc_thr_hover: float = 0.5  # normalised thrust the controller assumes holds the weight
    mpc_thr_min: float = 0.12  # minimum normalised collective thrust in flight
    mpc_thr_max: float = 1.0  # maximum normalised collective thrust
    mpc_thr_xy_marg: float = 0.3  # normalised thrust kept for horizontal control at full vertical demand
    # -- attitude control (mc_att_control) --
    mc_roll_p: float = 6.5  # rad/s per rad of roll error
    mc_pitch_p: float = 6.5  # rad/s per rad of pitch error
    mc_yaw_p: float = 2.8  # rad/s per rad of yaw error
    mc_yaw_weight: float = 0.4  # 0..1, how much yaw counts against roll and pitch
    mc_rollrate_max_deg_s: float = 220.0
    mc_pitchrate_max_deg_s: float = 220.0
    mc_yawrate_max_deg_s: float = 200.0
    # -- rate control (mc_rate_control): torque_norm per rad/s, per rad, per rad/s^2 --
    mc_rollrate_p: float = 0.15
    mc_rollrate_i: float = 0.2
    mc_rollrate_d: float = 0.003
    mc_rollrate_ff: float = 0.0
    mc_rollrate_k: float = 4.0  # PX4 1.0: scaled for this vehicle
    mc_rr_int_lim: float = 0.3
    mc_pitchrate_p: float = 0.15
    mc_pitchrate_i: float = 0.2
    mc_pitchrate_d: float = 0.003
    mc_pitchrate_ff: float = 0.0
    mc_pitchrate_k: float = 4.0  # PX4 1.0: scaled for this vehicle
    mc_pr_int_lim: float = 0.3
    mc_yawrate_p: float = 0.2
    mc_yawrate_i: float = 0.1
    mc_yawrate_d: float = 0.0
    mc_yawrate_ff: float = 0.0
    mc_yawrate_k: float = 5.0  # PX4 1.0: scaled for this vehicle
    mc_yr_int_lim: float = 0.3
    imu_dgyro_cutoff_hz: float = 20.0  # low-pass cutoff of the angular acceleration (D term); 0 = unfiltered
    # -- the vehicle (sim_bridge's default quadrotor) --
    mass_kg: float = 1.0
    gravity_m_s2: float = 9.81
    max_thrust_n: float = 19.62  # collective thrust at thrust_norm 1 (m g / 0.5)
    max_moment_roll_n_m: float = 0.5  # moment at torque_norm 1
    max_moment_pitch_n_m: float = 0.5
    max_moment_yaw_n_m: float = 0.1
    # -- this module --
    hold_latch_xy_m_s: float = 0.1  # HOLD latches the horizontal position below this ground speed
    hold_latch_z_m_s: float = 0.1  # ... and the altitude below this vertical speed
    rate_hz: float = 250.0  # the rate the personality calls control() at (PX4's default rate loop runs near it)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            ok = not isinstance(v, bool) and isinstance(v, int | float) and math.isfinite(v)
            require(ok, f.name, f"must be a finite number, got {v!r}")
        positive = (
            "mpc_xy_vel_p_acc", "mpc_z_vel_p_acc", "mpc_xy_vel_max_m_s", "mpc_z_vel_max_up_m_s",
            "mpc_z_vel_max_dn_m_s", "mpc_acc_hor_m_s2", "mpc_acc_up_max_m_s2", "mpc_acc_down_max_m_s2",
            "mc_rollrate_max_deg_s", "mc_pitchrate_max_deg_s", "mc_yawrate_max_deg_s",
            "mc_rollrate_k", "mc_pitchrate_k", "mc_yawrate_k", "mass_kg", "gravity_m_s2", "max_thrust_n",
            "max_moment_roll_n_m", "max_moment_pitch_n_m", "max_moment_yaw_n_m",
            "hold_latch_xy_m_s", "hold_latch_z_m_s", "rate_hz",
        )  # fmt: skip
        for key in positive:
            require(getattr(self, key) > 0, key, f"must be > 0, got {getattr(self, key)!r}")
        for f in dataclasses.fields(self):
            if f.name not in positive and f.name != "mpc_tiltmax_air_deg":
                require(getattr(self, f.name) >= 0, f.name, f"must be >= 0, got {getattr(self, f.name)!r}")
        t = self.mpc_tiltmax_air_deg
        require(0 < t < 90, "mpc_tiltmax_air_deg", f"must be in (0, 90), got {t!r}")
        require(self.mc_yaw_weight <= 1, "mc_yaw_weight", f"must be in [0, 1], got {self.mc_yaw_weight!r}")
        require(self.mpc_thr_max <= 1, "mpc_thr_max", f"must be in (0, 1], got {self.mpc_thr_max!r}")
        require(
            self.mpc_thr_min < self.mpc_thr_hover < self.mpc_thr_max,
            "mpc_thr_hover",
            f"must be between mpc_thr_min ({self.mpc_thr_min}) and mpc_thr_max ({self.mpc_thr_max}), got {self.mpc_thr_hover!r}",
        )
        weight_n = self.mass_kg * self.gravity_m_s2
        require(
            weight_n < self.mpc_thr_max * self.max_thrust_n,
            "max_thrust_n",
            f"mpc_thr_max * max_thrust_n must exceed the weight ({weight_n:.3f} N) to fly, got {self.max_thrust_n!r}",
        )

    @property
    def params(self) -> Mapping[str, float]:
        """PX4 parameter name -> value (PX4's units), for PARAM_VALUE; read-only."""
        return MappingProxyType({_px4_name(f.name): getattr(self, f.name) for f in dataclasses.fields(self) if _is_px4(f.name)})

    def with_params(self, values: Mapping[str, float]) -> MulticopterConfig:
        """A copy with some PX4 parameters changed (PARAM_SET), checked like any config;
        an unknown name raises ``ConfigError``."""
        fields = {_px4_name(f.name): f.name for f in dataclasses.fields(self) if _is_px4(f.name)}
        changes = {}
        for name, value in values.items():
            if name not in fields:
                raise ConfigError(f"{name}: not a parameter of this autopilot (known: {', '.join(sorted(fields))})")
            changes[fields[name]] = value
        return dataclasses.replace(self, **changes)


def _is_px4(field_name: str) -> bool:
    return field_name.startswith(_PX4_PREFIXES)


def _px4_name(field_name: str) -> str:
    for suffix in _UNIT_SUFFIXES:
        if field_name.endswith(suffix):
            return field_name[: -len(suffix)].upper()
    return field_name.upper()


@dataclass(frozen=True, slots=True)
class ControlStatus:
    """What the last ``control`` step computed (for telemetry and tests). NED, FRD, SI;
    the position and velocity fields are None in ``ATTITUDE`` mode or when disarmed."""

    mode: Mode
    armed: bool
    setpoint_valid: bool  # False while a rejected velocity setpoint is replaced (PX4's fallback/failsafe)
    position_setpoint_ned_m: Vec3 | None  # NaN on axes without one
    velocity_setpoint_ned_m_s: Vec3 | None  # after the position loop and the limits
    acceleration_setpoint_ned_m_s2: Vec3 | None  # after the limits
    attitude_setpoint_q_wxyz: Quat
    thrust_norm: float  # collective, 0..1 of max_thrust_n
    rate_setpoint_rad_s: Vec3  # body p, q, r
    torque_norm: Vec3  # -1..1 of the max moments


@dataclass(frozen=True, slots=True)
class _Trajectory:
    """A trajectory setpoint as PX4's position controller takes it: NaN = not commanded."""

    position_ned_m: Vec3
    velocity_ned_m_s: Vec3
    yaw_rad: float  # NaN: hold the heading (or follow the current yaw with a yaw rate)
    yawspeed_rad_s: float  # NaN: none


_NAN3: Vec3 = (math.nan, math.nan, math.nan)


class FlightController:
    """PX4's multicopter cascade for one vehicle; see the module docstring.

    Starts disarmed (zero output) in ``HOLD``; ``armed=True`` starts it flying (a vehicle
    that starts in a hover). Not thread-safe; deterministic: the same calls give the same
    outputs.
    """

    def __init__(self, config: MulticopterConfig | None = None, *, armed: bool = False) -> None:
        self._config = config or MulticopterConfig()
        self._apply_config()
        self._t_s = 0.0
        self._armed = False
        self._mode = Mode.HOLD
        self._velocity_sp: _Trajectory | None = None  # the latest set_velocity, None when invalid
        self._last_valid: _Trajectory | None = None
        self._last_valid_t_s = -math.inf
        self._climb_up_m_s = 0.0
        self._attitude_sp: Quat = (1.0, 0.0, 0.0, 0.0)
        self._attitude_thrust = 0.0
        self._attitude_yawspeed = 0.0
        self._reset_state()
        if armed:
            self.arm()

    # -- configuration ------------------------------------------------------------------

    @property
    def config(self) -> MulticopterConfig:
        return self._config

    @property
    def params(self) -> Mapping[str, float]:
        """PX4 parameter name -> value (see ``MulticopterConfig.params``)."""
        return self._config.params

    def set_config(self, config: MulticopterConfig) -> None:
        """New parameters from the next step on (PARAM_SET); the loops' state is kept."""
        self._config = config
        self._apply_config()

    def _apply_config(self) -> None:
        c = self._config
        self._g = c.gravity_m_s2
        self._tilt_max_rad = math.radians(c.mpc_tiltmax_air_deg)
        self._vel_p = (c.mpc_xy_vel_p_acc, c.mpc_xy_vel_p_acc, c.mpc_z_vel_p_acc)
        self._vel_i = (c.mpc_xy_vel_i_acc, c.mpc_xy_vel_i_acc, c.mpc_z_vel_i_acc)
        self._vel_d = (c.mpc_xy_vel_d_acc, c.mpc_xy_vel_d_acc, c.mpc_z_vel_d_acc)
        self._pos_p = (c.mpc_xy_p, c.mpc_xy_p, c.mpc_z_p)
        # AttitudeControl::setProportionalGain: the yaw gain is divided by the yaw weight,
        # which then scales the yaw error back (so MC_YAW_P is the yaw gain).
        yaw_w = c.mc_yaw_weight
        self._att_p = (c.mc_roll_p, c.mc_pitch_p, c.mc_yaw_p / yaw_w if yaw_w > 1e-4 else c.mc_yaw_p)
        self._rate_max = tuple(
            math.radians(v) for v in (c.mc_rollrate_max_deg_s, c.mc_pitchrate_max_deg_s, c.mc_yawrate_max_deg_s)
        )
        k = (c.mc_rollrate_k, c.mc_pitchrate_k, c.mc_yawrate_k)
        self._rate_p = _mul((c.mc_rollrate_p, c.mc_pitchrate_p, c.mc_yawrate_p), k)
        self._rate_i = _mul((c.mc_rollrate_i, c.mc_pitchrate_i, c.mc_yawrate_i), k)
        self._rate_d = _mul((c.mc_rollrate_d, c.mc_pitchrate_d, c.mc_yawrate_d), k)
        self._rate_ff = (c.mc_rollrate_ff, c.mc_pitchrate_ff, c.mc_yawrate_ff)
        self._rate_int_lim = (c.mc_rr_int_lim, c.mc_pr_int_lim, c.mc_yr_int_lim)
        self._max_moment = (c.max_moment_roll_n_m, c.max_moment_pitch_n_m, c.max_moment_yaw_n_m)

    def _reset_state(self) -> None:
        """Integrators, filters, latches: what arming starts afresh."""
        self._vel_int: list[float] = [0.0, 0.0, 0.0]
        self._rate_int: list[float] = [0.0, 0.0, 0.0]
        self._vel_prev: Vec3 | None = None
        self._vel_dot: Vec3 = (0.0, 0.0, 0.0)
        self._rate_prev: Vec3 | None = None
        self._ang_acc: Vec3 = (0.0, 0.0, 0.0)
        self._sat_pos = [False, False, False]
        self._sat_neg = [False, False, False]
        self._hold_xy: tuple[float, float] | None = None
        self._hold_z: float | None = None
        self._yaw_hold = math.nan
        # the last step's ControlStatus fields; the dataclass is made when asked for (it costs
        # microseconds a step otherwise)
        self._status_fields: tuple[object, ...] = (
            self._mode, False, True, None, None, None, (1.0, 0.0, 0.0, 0.0), 0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        )  # fmt: skip

    # -- arming and setpoints -----------------------------------------------------------

    @property
    def armed(self) -> bool:
        return self._armed

    @property
    def mode(self) -> Mode:
        return self._mode

    @property
    def status(self) -> ControlStatus:
        """What the last ``control`` step computed."""
        return ControlStatus(*self._status_fields)  # type: ignore[arg-type]

    @property
    def velocity_setpoint(self) -> Vec3 | None:
        """The NED velocity (north, east, down; m/s) of the latest ``set_velocity``, as given
        (before the limits), while in ``VELOCITY`` mode; None in another mode or when that
        setpoint left an axis out (invalid: see ``set_velocity``). Read-only, no side effect."""
        if self._mode is not Mode.VELOCITY or self._velocity_sp is None:
            return None
        return self._velocity_sp.velocity_ned_m_s

    @property
    def climb_rate_setpoint_m_s(self) -> float | None:
        """The vertical velocity of the latest ``set_climb_rate`` (up positive, m/s, before the
        limits) while in ``CLIMB_RATE`` mode; None in another mode. Read-only."""
        return self._climb_up_m_s if self._mode is Mode.CLIMB_RATE else None

    @property
    def attitude_setpoint(self) -> tuple[Quat, float] | None:
        """The latest ``set_attitude`` as flown: (the normalised quaternion (w, x, y, z), body to
        NED; the collective thrust, 0..1 of ``max_thrust_n``) while in ``ATTITUDE`` mode; None in
        another mode. Read-only."""
        return (self._attitude_sp, self._attitude_thrust) if self._mode is Mode.ATTITUDE else None

    def arm(self) -> None:
        """Arm: integrators and filters start from zero, the hold latches from the next state."""
        if not self._armed:
            self._reset_state()
            self._armed = True

    def disarm(self) -> None:
        """Disarm: zero thrust and moments from the next step on."""
        self._armed = False

    def hold(self, altitude_m: float | None = None) -> None:
        """Position hold from here (PX4 Hold, ArduPilot Loiter): brake, then hold the
        position and altitude where the vehicle stopped. Calling it again while holding
        keeps the latched position. ``altitude_m`` (up, m): hold that altitude instead of the
        one where it stops (the end of a takeoff: PX4 and ArduPilot hold the takeoff height)."""
        target_d = None if altitude_m is None else -_finite(altitude_m, "altitude_m")
        if self._mode is not Mode.HOLD:
            if self._mode is not Mode.CLIMB_RATE:  # from a climb the horizontal hold and heading go on
                self._hold_xy = None
                self._yaw_hold = math.nan
            self._hold_z = None
            self._mode = Mode.HOLD
        if target_d is not None:
            self._hold_z = target_d

    def set_climb_rate(self, up_m_s: float) -> None:
        """Vertical velocity setpoint (up positive, m/s; limited to MPC_Z_VEL_MAX_UP/DN)
        with the horizontal position held as in ``hold`` (take-off and landing)."""
        up = _finite(up_m_s, "up_m_s")
        if self._mode not in (Mode.HOLD, Mode.CLIMB_RATE):
            self._hold_xy = None
            self._yaw_hold = math.nan
        self._hold_z = None
        self._climb_up_m_s = up
        self._mode = Mode.CLIMB_RATE

    def set_velocity(
        self,
        north_m_s: float | None,
        east_m_s: float | None,
        down_m_s: float | None,
        yaw_rad: float | None = None,
        yaw_rate_rad_s: float | None = None,
    ) -> None:
        """NED velocity setpoint (PX4 offboard SET_POSITION_TARGET_LOCAL_NED velocity,
        ArduPilot GUIDED), m/s, limited by MPC_XY_VEL_MAX and MPC_Z_VEL_MAX_UP/DN as it is
        flown. 0 means 0: vx = vy = 0 brakes to a stop.

        Yaw: ``yaw_rad`` (0 = north) is flown with ``yaw_rate_rad_s`` (if given) as
        feed-forward; a yaw rate alone turns at that rate (PX4: yaw setpoint = current yaw,
        rate fed forward); neither holds the heading the setpoint started with.

        An axis given as None is not commanded (PX4 receives NaN for a type_mask-ignored
        axis, mavlink_receiver.cpp ``handle_message_set_position_target_local_ned``). PX4
        does not hold such an axis: its ``PositionControl::update`` rejects the whole
        setpoint when an axis has neither position, velocity nor acceleration (no finite
        acceleration setpoint on it, ``_updateSuccessful``) or when north and east do not
        come in pairs; ``MulticopterPositionControl::Run`` then flies the last valid
        setpoint for 200 ms (``SETPOINT_TIMEOUT_S``) and after that
        ``generateFailsafeSetpoint``: zero velocity on all three axes ("Failsafe: stop and
        wait"), with no position hold. This controller does the same, and
        ``status.setpoint_valid`` is False meanwhile. Non-finite values raise ValueError
        (the personality maps "ignored" to None).
        """
        v = tuple(
            None if a is None else _finite(a, n)
            for a, n in ((north_m_s, "north_m_s"), (east_m_s, "east_m_s"), (down_m_s, "down_m_s"))
        )
        yaw = math.nan if yaw_rad is None else _wrap_pi(_finite(yaw_rad, "yaw_rad"))
        yawspeed = math.nan if yaw_rate_rad_s is None else _finite(yaw_rate_rad_s, "yaw_rate_rad_s")
        if self._mode is not Mode.VELOCITY:
            self._yaw_hold = math.nan
        self._mode = Mode.VELOCITY
        self._hold_xy = None
        self._hold_z = None
        if any(a is None for a in v):
            self._velocity_sp = None  # PX4: invalid; the last valid one, then the failsafe
            return
        n, e, d = (float(a) for a in v if a is not None)
        self._velocity_sp = _Trajectory(_NAN3, (n, e, d), yaw, yawspeed)
        self._last_valid = self._velocity_sp
        self._last_valid_t_s = self._t_s

    def set_attitude(self, q_wxyz: Sequence[float], thrust_norm: float, body_rates_rad_s: Sequence[float] | None = None) -> None:
        """Attitude setpoint (SET_ATTITUDE_TARGET), flown as commanded: ``q_wxyz`` the body
        to NED rotation (normalised here, as PX4 does; a zero quaternion raises ValueError),
        ``thrust_norm`` the collective thrust, 0..1 of ``max_thrust_n`` (outside raises).
        ``body_rates_rad_s`` (p, q, r): as in PX4, with an attitude given only the yaw rate
        is used, as a yaw feed-forward (PX4's ``yaw_sp_move_rate``); p and q are checked
        but not flown."""
        if len(q_wxyz) != 4:
            raise ValueError(f"q_wxyz: must have 4 components (w, x, y, z), got {len(q_wxyz)}")
        w, x, y, z = (_finite(c, "q_wxyz") for c in q_wxyz)
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        if norm < 1e-6:
            raise ValueError(f"q_wxyz: must not be zero, got {tuple(q_wxyz)!r}")
        thrust = _finite(thrust_norm, "thrust_norm")
        if not 0.0 <= thrust <= 1.0:
            raise ValueError(f"thrust_norm: must be in [0, 1], got {thrust!r}")
        yawspeed = 0.0
        if body_rates_rad_s is not None:
            if len(body_rates_rad_s) != 3:
                raise ValueError(f"body_rates_rad_s: must have 3 components (p, q, r), got {len(body_rates_rad_s)}")
            yawspeed = [_finite(r, "body_rates_rad_s") for r in body_rates_rad_s][2]
        self._attitude_sp = (w / norm, x / norm, y / norm, z / norm)
        self._attitude_thrust = thrust
        self._attitude_yawspeed = yawspeed
        self._mode = Mode.ATTITUDE

    # -- the loop -----------------------------------------------------------------------

    def control(self, state: RigidBodyState, dt_s: float) -> Actuators:
        """Advance every loop by ``dt_s`` seconds from ``state`` and return the actuator
        command to hold until the next call (zero when disarmed)."""
        if dt_s.__class__ is float and 0.0 < dt_s < math.inf:  # the world's steady step: nothing to check further
            dt = dt_s
        else:
            dt = _finite(dt_s, "dt_s")
            if dt <= 0:
                raise ValueError(f"dt_s: must be > 0, got {dt_s!r}")
        pos: Vec3 = (state.x_m, state.y_m, -state.altitude_m)
        vel: Vec3 = (state.vx_m_s, state.vy_m_s, -state.vz_up_m_s)
        rates: Vec3 = (state.p_rad_s, state.q_rad_s, state.r_rad_s)
        euler = (state.roll_rad, state.pitch_rad, state.yaw_rad)
        if not math.isfinite(sum(pos) + sum(vel) + sum(rates) + sum(euler)):  # any NaN or inf: find which
            for name, values in (("position", pos), ("velocity", vel), ("body rates", rates), ("attitude", euler)):
                if not all(math.isfinite(v) for v in values):
                    raise ValueError(f"state: the {name} must be finite, got {values!r}")
        self._t_s += dt
        if not self._armed:
            f = self._status_fields
            self._status_fields = (self._mode, False, *f[2:7], 0.0, f[8], (0.0, 0.0, 0.0))
            return Actuators(0.0, (0.0, 0.0, 0.0))
        c = self._config
        q = quaternion_from_euler(*euler)
        self._update_filters(vel, rates, dt)
        if state.ground_contact:  # not flying: no integration (PX4 resets until it has taken off)
            self._vel_int = [0.0, 0.0, 0.0]
            self._rate_int = [0.0, 0.0, 0.0]
            if self._mode in (Mode.HOLD, Mode.CLIMB_RATE):
                self._hold_xy = None
                if self._mode is Mode.HOLD:
                    self._hold_z = None

        pos_sp = vel_sp = acc_sp = None
        valid = True
        if self._mode is Mode.ATTITUDE:
            self._vel_int = [0.0, 0.0, 0.0]  # PX4: position control off, integrators reset
            q_sp, thrust, yawspeed = self._attitude_sp, self._attitude_thrust, self._attitude_yawspeed
        else:
            traj, valid = self._trajectory(pos, vel, state.yaw_rad)
            pos_sp = traj.position_ned_m
            thr, vel_sp, acc_sp = self._position_velocity_control(traj, pos, vel, dt)
            yaw_sp, yawspeed = self._yaw_setpoint(traj, state.yaw_rad)
            q_sp = _body_z_to_attitude((-thr[0], -thr[1], -thr[2]), yaw_sp)
            thrust = _norm(thr)
        rate_sp = self._attitude_control(q, q_sp, yawspeed)
        torque = self._rate_control(rates, rate_sp, dt, state.ground_contact)
        thrust = min(max(thrust, 0.0), 1.0)
        self._status_fields = (self._mode, True, valid, pos_sp, vel_sp, acc_sp, q_sp, thrust, rate_sp, torque)
        return Actuators(
            thrust * c.max_thrust_n,
            (torque[0] * self._max_moment[0], torque[1] * self._max_moment[1], torque[2] * self._max_moment[2]),
        )

    def _update_filters(self, vel: Vec3, rates: Vec3, dt: float) -> None:
        """The velocity derivative (MPC_VELD_LP) and the angular acceleration (IMU_DGYRO_CUTOFF):
        differences low-passed with PX4's first-order AlphaFilter; zero on the first step."""
        c, vp, rp = self._config, self._vel_prev, self._rate_prev
        if vp is not None:
            raw = ((vel[0] - vp[0]) / dt, (vel[1] - vp[1]) / dt, (vel[2] - vp[2]) / dt)
            self._vel_dot = _lowpass(self._vel_dot, raw, c.mpc_veld_lp_hz, dt)
        if rp is not None:
            raw = ((rates[0] - rp[0]) / dt, (rates[1] - rp[1]) / dt, (rates[2] - rp[2]) / dt)
            self._ang_acc = _lowpass(self._ang_acc, raw, c.imu_dgyro_cutoff_hz, dt)
        self._vel_prev, self._rate_prev = vel, rates

    def _trajectory(self, pos: Vec3, vel: Vec3, yaw: float) -> tuple[_Trajectory, bool]:
        """This step's trajectory setpoint and whether it is the commanded one."""
        c = self._config
        if self._mode is Mode.VELOCITY:
            if self._velocity_sp is not None:
                return self._velocity_sp, True
            if self._last_valid is not None and self._t_s < self._last_valid_t_s + SETPOINT_TIMEOUT_S:
                return self._last_valid, False
            return _Trajectory(_NAN3, (0.0, 0.0, 0.0), math.nan, math.nan), False  # stop and wait
        # HOLD and CLIMB_RATE: brake, then latch where the speed fell below the threshold.
        if self._hold_xy is None and math.hypot(vel[0], vel[1]) < c.hold_latch_xy_m_s:
            self._hold_xy = (pos[0], pos[1])
        if self._mode is Mode.HOLD and self._hold_z is None and abs(vel[2]) < c.hold_latch_z_m_s:
            self._hold_z = pos[2]
        p_n, p_e = self._hold_xy if self._hold_xy is not None else (math.nan, math.nan)
        v_xy = 0.0 if self._hold_xy is None else math.nan
        if self._mode is Mode.CLIMB_RATE:
            p_d, v_d = math.nan, -self._climb_up_m_s
        else:
            p_d = self._hold_z if self._hold_z is not None else math.nan
            v_d = 0.0 if self._hold_z is None else math.nan
        traj = _Trajectory((p_n, p_e, p_d), (v_xy, v_xy, v_d), math.nan, math.nan)
        self._last_valid, self._last_valid_t_s = traj, self._t_s
        return traj, True

    def _yaw_setpoint(self, traj: _Trajectory, yaw: float) -> tuple[float, float]:
        """(yaw setpoint, yaw-rate feed-forward) for a trajectory setpoint."""
        if not math.isnan(traj.yaw_rad):
            self._yaw_hold = math.nan
            return traj.yaw_rad, 0.0 if math.isnan(traj.yawspeed_rad_s) else traj.yawspeed_rad_s
        if not math.isnan(traj.yawspeed_rad_s):
            self._yaw_hold = math.nan
            return yaw, traj.yawspeed_rad_s  # PX4: the current yaw, the rate fed forward
        if math.isnan(self._yaw_hold):
            self._yaw_hold = yaw
        return self._yaw_hold, 0.0

    def _position_velocity_control(self, traj: _Trajectory, pos: Vec3, vel: Vec3, dt: float) -> tuple[Vec3, Vec3, Vec3]:
        """PX4's PositionControl: (thrust vector, NED, normalised; velocity setpoint;
        acceleration setpoint), updating the velocity integrators. Written out per axis
        (n, e, d): it runs every step."""
        c, g, hover = self._config, self._g, self._config.mpc_thr_hover
        # _positionControl: P on position added to the velocity feed-forward, NaN = absent.
        (sn, se, sd), (fn, fe, fd) = traj.position_ned_m, traj.velocity_ned_m_s
        k_xy, k_z = self._pos_p[0], self._pos_p[2]
        pn = (sn - pos[0]) * k_xy if math.isfinite(sn) else math.nan
        pe = (se - pos[1]) * k_xy if math.isfinite(se) else math.nan
        pd = (sd - pos[2]) * k_z if math.isfinite(sd) else math.nan
        vn, ve, vd = _add_if_not_nan(fn, pn), _add_if_not_nan(fe, pe), _add_if_not_nan(fd, pd)
        pn, pe = (0.0 if math.isnan(pn) else pn), (0.0 if math.isnan(pe) else pe)
        vn, ve = _constrain_xy((pn, pe), (vn - pn, ve - pe), c.mpc_xy_vel_max_m_s)
        vd = min(max(vd, -c.mpc_z_vel_max_up_m_s), c.mpc_z_vel_max_dn_m_s)
        # _velocityControl: PID -> acceleration setpoint.
        en, ee, ed = vn - vel[0], ve - vel[1], vd - vel[2]
        (kp_xy, _, kp_z), (kd_xy, _, kd_z), vi, vdot = self._vel_p, self._vel_d, self._vel_int, self._vel_dot
        an = en * kp_xy + vi[0] - vdot[0] * kd_xy
        ae = ee * kp_xy + vi[1] - vdot[1] * kd_xy
        ad = ed * kp_z + vi[2] - vdot[2] * kd_z
        # The acceleration limits (a deviation from PX4: see the module docstring).
        ln, le = an, ae
        a_h = math.hypot(an, ae)
        if a_h > c.mpc_acc_hor_m_s2:
            ln, le = an * c.mpc_acc_hor_m_s2 / a_h, ae * c.mpc_acc_hor_m_s2 / a_h
        ld = min(max(ad, -c.mpc_acc_up_max_m_s2), c.mpc_acc_down_max_m_s2)
        # _accelerationControl: thrust direction with the tilt limit, collective thrust.
        bz_n, bz_e, bz_d = _limit_tilt(_unit((-ln, -le, g)), self._tilt_max_rad)
        collective = (ld * hover / g - hover) / bz_d
        collective = min(collective, -c.mpc_thr_min)
        tn, te, td = bz_n * collective, bz_e * collective, bz_d * collective
        # Vertical anti-windup: no integration further into a thrust limit...
        if (td >= -c.mpc_thr_min and ed >= 0.0) or (td <= -c.mpc_thr_max and ed <= 0.0):
            ed = 0.0
        # ... nor into the vertical acceleration limit (ours, so its anti-windup is ours too).
        if (ad > ld and ed > 0.0) or (ad < ld and ed < 0.0):
            ed = 0.0
        # Vertical priority within MPC_THR_MAX, keeping MPC_THR_XY_MARG for the horizontal.
        thr_xy = math.hypot(tn, te)
        thr_max_sq = c.mpc_thr_max * c.mpc_thr_max
        allocated_xy = min(thr_xy, c.mpc_thr_xy_marg)
        td = max(td, -math.sqrt(thr_max_sq - allocated_xy * allocated_xy))
        thr_xy_max = math.sqrt(max(thr_max_sq - td * td, 0.0))
        if thr_xy > thr_xy_max:
            tn, te = tn / thr_xy * thr_xy_max, te / thr_xy * thr_xy_max
        # Horizontal tracking anti-windup (Rundqwist): the integrator unwinds the saturation.
        arw = 2.0 / kp_xy
        en -= arw * (an - tn * g / hover)
        ee -= arw * (ae - te * g / hover)
        ki_xy, ki_z = self._vel_i[0], self._vel_i[2]
        vi[0] += en * ki_xy * dt
        vi[1] += ee * ki_xy * dt
        vi[2] = min(max(vi[2] + ed * ki_z * dt, -g), g)
        return (tn, te, td), (vn, ve, vd), (ln, le, ld)

    def _attitude_control(self, q: Quat, qd: Quat, yawspeed: float) -> Vec3:
        """PX4's AttitudeControl::update (v1.14-v1.16): body-rate setpoint, rad/s."""
        e_z, e_z_d = _dcm_z(q), _dcm_z(qd)
        qd_red = _quat_between(e_z, e_z_d)
        if abs(qd_red[1]) > 1.0 - 1e-5 or abs(qd_red[2]) > 1.0 - 1e-5:
            qd_red = qd  # thrust exactly opposite: full attitude control
        else:
            qd_red = _qmul(qd_red, q)
        q_mix = _canonical(_qmul(_qconj(qd_red), qd))
        yaw_w = self._config.mc_yaw_weight
        mix_w, mix_z = min(max(q_mix[0], -1.0), 1.0), min(max(q_mix[3], -1.0), 1.0)
        qd = _qmul(qd_red, (math.cos(yaw_w * math.acos(mix_w)), 0.0, 0.0, math.sin(yaw_w * math.asin(mix_z))))
        qe = _canonical(_qmul(_qconj(q), qd))
        k_p, r_max = self._att_p, self._rate_max
        # Yaw-rate feed-forward about the world z axis, expressed in the body frame.
        w, x, y, z = q
        return (
            min(max(2.0 * qe[1] * k_p[0] + 2 * (x * z - w * y) * yawspeed, -r_max[0]), r_max[0]),
            min(max(2.0 * qe[2] * k_p[1] + 2 * (y * z + w * x) * yawspeed, -r_max[1]), r_max[1]),
            min(max(2.0 * qe[3] * k_p[2] + (w * w - x * x - y * y + z * z) * yawspeed, -r_max[2]), r_max[2]),
        )

    def _rate_control(self, rates: Vec3, rate_sp: Vec3, dt: float, landed: bool) -> Vec3:
        """PX4's RateControl::update: normalised torques, -1..1 (the mixer's range)."""
        torque = [0.0, 0.0, 0.0]
        k_p, k_i, k_d, k_ff, lims = self._rate_p, self._rate_i, self._rate_d, self._rate_ff, self._rate_int_lim
        integ, ang_acc, sat_pos, sat_neg = self._rate_int, self._ang_acc, self._sat_pos, self._sat_neg
        for i in range(3):
            err = rate_sp[i] - rates[i]
            u = k_p[i] * err + integ[i] - k_d[i] * ang_acc[i] + k_ff[i] * rate_sp[i]
            if not landed:  # updateIntegral
                if sat_pos[i]:
                    err = min(err, 0.0)
                if sat_neg[i]:
                    err = max(err, 0.0)
                i_factor = err / _RATE_400_RAD_S
                i_factor = max(0.0, 1.0 - i_factor * i_factor)
                lim = lims[i]
                integ[i] = min(max(integ[i] + i_factor * k_i[i] * err * dt, -lim), lim)
            sat_pos[i], sat_neg[i] = u > 1.0, u < -1.0  # the mixer's saturation, seen next step
            torque[i] = min(max(u, -1.0), 1.0)
        return (torque[0], torque[1], torque[2])


_RATE_400_RAD_S = math.radians(400.0)  # the rate error at which PX4's integrator stops growing


# -- maths (PX4's matrix / ControlMath, on tuples) ------------------------------------------


def quaternion_from_euler(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Quat:
    """(w, x, y, z) of the ZYX Euler angles (body to world)."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def euler_from_quaternion(q: Sequence[float]) -> Vec3:
    """ZYX Euler angles (roll, pitch, yaw), rad, of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(min(max(2 * (w * y - z * x), -1.0), 1.0))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return (roll, pitch, yaw)


def _finite(value: float, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{name}: must be a finite number, got {value!r}")
    return float(value)


def _wrap_pi(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def _mul(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] * b[0], a[1] * b[1], a[2] * b[2])


def _norm(v: Sequence[float]) -> float:
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def _unit(v: Vec3) -> Vec3:
    n = _norm(v)
    return (v[0] / n, v[1] / n, v[2] / n)


def _cross(a: Vec3, b: Vec3) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _lowpass(state: Vec3, raw: Sequence[float], cutoff_hz: float, dt: float) -> Vec3:
    """PX4's AlphaFilter (first order) at ``cutoff_hz``; 0 = no filter."""
    if cutoff_hz <= 0:
        return (raw[0], raw[1], raw[2])
    tau = 1.0 / (2.0 * math.pi * cutoff_hz)
    a = dt / (dt + tau)
    return (state[0] + a * (raw[0] - state[0]), state[1] + a * (raw[1] - state[1]), state[2] + a * (raw[2] - state[2]))


def _add_if_not_nan(setpoint: float, addition: float) -> float:
    """ControlMath::addIfNotNan."""
    if math.isfinite(setpoint) and math.isfinite(addition):
        return setpoint + addition
    if not math.isfinite(setpoint):
        return addition
    return setpoint


def _constrain_xy(v0: tuple[float, float], v1: tuple[float, float], max_norm: float) -> tuple[float, float]:
    """ControlMath::constrainXY: v0 + v1 limited to ``max_norm``, v0 having priority."""
    s0, s1 = (v0[0] + v1[0], v0[1] + v1[1]), v0
    if math.hypot(*s0) <= max_norm:
        return s0
    n0 = math.hypot(*s1)
    if n0 >= max_norm:
        return (v0[0] / n0 * max_norm, v0[1] / n0 * max_norm)
    if math.hypot(v1[0] - v0[0], v1[1] - v0[1]) < 0.001:
        return (v0[0] / n0 * max_norm, v0[1] / n0 * max_norm)
    n1 = math.hypot(*v1)
    u1 = (v1[0] / n1, v1[1] / n1)
    if n0 < 0.001:
        return (u1[0] * max_norm, u1[1] * max_norm)
    m = u1[0] * v0[0] + u1[1] * v0[1]
    c = v0[0] * v0[0] + v0[1] * v0[1] - max_norm * max_norm
    s = -m + math.sqrt(m * m - c)
    return (v0[0] + u1[0] * s, v0[1] + u1[1] * s)


def _limit_tilt(body_z: Vec3, max_angle_rad: float) -> Vec3:
    """ControlMath::limitTilt about the world z axis (a unit ``body_z``)."""
    dot = min(max(body_z[2], -1.0), 1.0)
    angle = min(math.acos(dot), max_angle_rad)
    rej = (body_z[0], body_z[1], 0.0)
    if rej[0] * rej[0] + rej[1] * rej[1] < 1.1920929e-07:  # FLT_EPSILON
        rej = (1.0, 0.0, 0.0)
    r = _unit(rej)
    s, c = math.sin(angle), math.cos(angle)
    return (s * r[0], s * r[1], c)


def _body_z_to_attitude(body_z: Vec3, yaw_sp: float) -> Quat:
    """ControlMath::bodyzToAttitude: the attitude whose body z is ``body_z`` (any length),
    body x towards ``yaw_sp``."""
    if body_z[0] ** 2 + body_z[1] ** 2 + body_z[2] ** 2 < 1.1920929e-07:
        body_z = (0.0, 0.0, 1.0)
    bz = _unit(body_z)
    y_c = (-math.sin(yaw_sp), math.cos(yaw_sp), 0.0)
    bx = _cross(y_c, bz)
    if bz[2] < 0.0:
        bx = (-bx[0], -bx[1], -bx[2])
    if abs(bz[2]) < 1e-6:
        bx = (0.0, 0.0, 1.0)
    bx = _unit(bx)
    by = _cross(bz, bx)
    return _quat_from_columns(bx, by, bz)


def _quat_from_columns(bx: Vec3, by: Vec3, bz: Vec3) -> Quat:
    """Quaternion of the rotation matrix with columns bx, by, bz (PX4's Quaternion(Dcm))."""
    r00, r10, r20 = bx
    r01, r11, r21 = by
    r02, r12, r22 = bz
    tr = r00 + r11 + r22
    if tr > 0.0:
        s = math.sqrt(tr + 1.0)
        w = 0.5 * s
        s = 0.5 / s
        return (w, (r21 - r12) * s, (r02 - r20) * s, (r10 - r01) * s)
    if r00 >= r11 and r00 >= r22:
        s = math.sqrt(1.0 + r00 - r11 - r22)
        x = 0.5 * s
        s = 0.5 / s
        return ((r21 - r12) * s, x, (r01 + r10) * s, (r02 + r20) * s)
    if r11 > r22:
        s = math.sqrt(1.0 + r11 - r00 - r22)
        y = 0.5 * s
        s = 0.5 / s
        return ((r02 - r20) * s, (r01 + r10) * s, y, (r12 + r21) * s)
    s = math.sqrt(1.0 + r22 - r00 - r11)
    z = 0.5 * s
    s = 0.5 / s
    return ((r10 - r01) * s, (r02 + r20) * s, (r12 + r21) * s, z)


def _qmul(a: Quat, b: Quat) -> Quat:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def _qconj(q: Quat) -> Quat:
    return (q[0], -q[1], -q[2], -q[3])


def _canonical(q: Quat) -> Quat:
    return q if q[0] >= 0.0 else (-q[0], -q[1], -q[2], -q[3])


def _dcm_z(q: Quat) -> Vec3:
    """The body z axis in world coordinates (third column of the rotation matrix)."""
    w, x, y, z = q
    return (2 * (w * y + x * z), 2 * (y * z - w * x), w * w - x * x - y * y + z * z)


def _quat_between(src: Vec3, dst: Vec3) -> Quat:
    """PX4's Quaternion(src, dst): the shortest rotation taking ``src`` to ``dst``."""
    cr = _cross(src, dst)
    dt = src[0] * dst[0] + src[1] * dst[1] + src[2] * dst[2]
    if _norm(cr) < 1e-5 and dt < 0:  # opposite: any perpendicular axis
        a = (abs(src[0]), abs(src[1]), abs(src[2]))
        if a[0] < a[1]:
            axis = (1.0, 0.0, 0.0) if a[0] < a[2] else (0.0, 0.0, 1.0)
        else:
            axis = (0.0, 1.0, 0.0) if a[1] < a[2] else (0.0, 0.0, 1.0)
        cr = _cross(src, axis)
        w = 0.0
    else:
        w = dt + math.sqrt((src[0] ** 2 + src[1] ** 2 + src[2] ** 2) * (dst[0] ** 2 + dst[1] ** 2 + dst[2] ** 2))
    n = math.sqrt(w * w + cr[0] ** 2 + cr[1] ** 2 + cr[2] ** 2)
    return (w / n, cr[0] / n, cr[1] / n, cr[2] / n)
