"""The vehicle's flight dynamics in JSBSim: the only module in the project that imports jsbsim.

``JSBSimMultirotor`` flies ``configs/aircraft/quad/quad.xml``, a rigid-body quadrotor: a
6-DoF body with mass m and diagonal inertia J = diag(Ixx, Iyy, Izz), moved by

    m dv/dt = R_bn (0, 0, -T) + R_bn D v_air_b + m g
    J dw/dt = (L, M, N) - c_w w + k_f (-v_air, u_air, 0) - w x J w

T the rotors' collective thrust along body -z, (L, M, N) their roll, pitch and yaw moments,
D = -diag(c_h, c_h, c_v) the linear rotor drag on the air-relative velocity in body axes
(so the wind acts through it, and only through it), c_w an optional angular damping and
k_f an optional rotor-flapping (blowback) moment: nose up when the air comes from ahead.
There is no propulsion or aerodynamics section: thrust, drag and moments are external
reactions in the BODY frame at the CG. The vehicle takes ``Actuators`` and returns
``VehicleState`` (both from ``sim_bridge.rigid_body``, re-exported here), one fixed step of
``dt_s`` (1 ms by default) per ``step``.

Conventions:

* Units: SI outside (m, m/s, m/s^2, rad, rad/s, kg, kg m^2, N, N m, s); JSBSim works in
  ft, lbf and slugs, and the conversions live here and in the XML force functions.
* Frames: see ``sim_bridge.rigid_body``. NED world, FRD body, Euler angles ZYX, yaw in
  (-pi, pi]. Positions come from JSBSim's own position (not a second integration here) as
  arc lengths along the datum sphere: ``x_m = R lat``, ``y_m = R lon`` (R = 6378137 m;
  within 2e-9 of the arc along the parallel for the latitudes flown). So
  ``dx/dt = vx R / (R + h)``: 1.6e-7 short of ``vx`` per metre of height. The Euler angles
  are relative to the local level, which turns under a vehicle by 1.6e-7 rad per metre it
  moves (x / R): a vehicle holding its attitude in space pitches up by 6e-5 rad
  (0.004 deg) over 400 m north. Not corrected.
* Integration: translation (position and velocity) and the body rates with explicit Euler,
  the attitude quaternion with Buss' first-order exponential (``BUSS1``): it turns the
  attitude by exactly the rate at the step's start times dt, as Euler would, but stays a
  unit quaternion without renormalisation (rectangular Euler on a quaternion leaves the
  unit sphere and JSBSim renormalises: 2 atan(q dt / 2) instead of q dt). Multistep
  methods (Adams-Bashforth, JSBSim's defaults) keep a history that a reset or a change of
  dt would have to rebuild. So for pure pitch ``theta[n+1] = theta[n] + dt q[n]`` and for a
  constant moment ``q[n+1] = q[n] + dt M / Iyy``.
* Rotors: a first-order lag of time constant tau on the clamped thrust and each moment,
  computed here at the physics step in its exact discrete form,
  ``r[n+1] = a r[n] + (1 - a) u[n]`` with ``a = exp(-dt / tau)`` (deterministic, no JSBSim
  filter). ``thrust_n`` in the state is the lag's output.
* Timing: JSBSim integrates first and evaluates the forces afterwards, so what is written
  before ``run()`` number n acts over step n+1. ``step(u[n])`` writes the rotors' value
  r[n+1] (which the lag computes from u[n] already) before the run: JSBSim integrates step n
  with r[n], written in the step before, and evaluates the forces of step n+1 at the new
  state with r[n+1]. So the command moves the rotors within its own step and nothing waits a
  step more than the lag makes it, with one ``run()`` per step however often the command
  changes (a command acting on the forces at once, with no lag, would need a second,
  integration-free run to re-evaluate them on every step it changed). The gusts are written
  likewise, for the time of the new state. ``reset`` runs once with integration suspended
  (dt = 0, which moves nothing) to evaluate the starting forces with the wind, which
  ``run_ic`` overwrites with its own.
* The state returned by ``step`` is the one at the end of the step: position, velocities,
  Euler angles and body rates integrated by JSBSim, and, evaluated at that state, the
  specific force (the sum of every force but gravity over the mass: thrust, drag and the
  skids' contact forces; (0, 0, -g) in a level hover and on the ground, 0 in free fall),
  the wind at the vehicle (``atmosphere/total-wind-*``: steady + gust + turbulence) and the
  rotors' thrust.
* Terrain: the elevation under the new position, ``terrain_height_m(x_m)``, is written after
  every step (``position/terrain-elevation-asl-ft``: a level ground at that height under
  the whole vehicle), so JSBSim's ``h-agl`` follows at once and the next step's ground
  contacts use it. The contact forces evaluated in a step's run (in the specific force of
  the state it returns, and acting over the following step) therefore see the terrain under
  the position one step earlier: at 3 m/s, 3 mm back.
* Mass and inertia: JSBSim's inertia tensor is read-only, but its point masses' weights and
  locations are writable and it recomputes the CG and the tensor from them every step, so
  ``quad.xml`` carries the whole body in seven point masses that this module places for the
  config's m, Ixx, Iyy, Izz. JSBSim turns weight into mass with its constant
  32.174049 lb/slug, not with g; the mass and the tensor read back are checked against the
  config.
* Gravity: the XML's planet is a non-rotating sphere (R = 6378137 m, J2 = 0) with
  g = 9.81 m/s^2 at the datum; its 1/r^2 fall-off (3.1e-7 of g per metre) is cancelled by a
  "uniform-gravity" force in the XML computed from GM / r^2 at the new position, so the
  vehicle feels g = 9.81 to rounding at every height, climbing or falling. In forward
  flight the sphere curves away under the vehicle: an apparent upward acceleration of
  vx^2 / R (1.4e-6 m/s^2 at 3 m/s, 1.4e-7 g). Not corrected.
* Ground: four STRUCTURE skids 0.05 m below the CG at (+-0.15, +-0.15) m, each a spring of
  1000 N/m with a damper of 40 N/(m/s) (stable for 1 kg at 1 kHz), with static friction 0.8
  (JSBSim holds a skid that does not slide with a constraint up to that fraction of its
  load, so a landed vehicle does not creep; measured: it holds in a 4.5 m/s wind and only
  leans on its springs) and dynamic friction 0.6. ``ground_contact``: the lowest skid (from
  the attitude) is at or below the terrain; JSBSim reports no crash, so this is the
  project's own check. At rest the four springs carry the weight with the CG
  ``rest_agl_m`` = 0.05 m - m g / 4000 N/m above the terrain (2.5 mm of compression for
  1 kg): ``reset_landed`` starts the vehicle there, rotors off, so its first state is on the
  ground and without thrust it stays there (it checks that JSBSim's contacts carry the
  weight). A landed vehicle tips over a pair of skids once its moment beats what its weight
  less its thrust holds (0.3 N m at 9 N of thrust does, the largest 0.5 N m at 2 N does
  not). Only the skids touch: a vehicle on its back sinks its body into the terrain, as a
  crash.
* Wind: ``WindConfig``. The steady wind is JSBSim's ``atmosphere/wind-*-fps``; the
  turbulence JSBSim's MIL-F-8785C Dryden model (``atmosphere/turb-type`` 3, seeded by
  ``simulation/randomseed`` before the model loads); the 1-cosine gusts are made here from
  the seed and written into ``atmosphere/gust-*-fps``. JSBSim 1.3.3's Dryden follows
  MIL-F-8785C's low-altitude model: the intensities follow the wind at 20 ft, vertical
  sigma_w = 0.1 W20 and horizontal sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4,
  with h the height above sea level in ft taken as at least 10 ft, so near the ground
  sigma_u = 1.96 sigma_w and the scale lengths are L_w = 3 m, L_u = 23 m (measured here over
  300 s at 3 m/s with W20 = 5 m/s: 0.50 m/s vertical, 1.0-1.1 m/s north and east). Its
  filters' time constants are L / V, V the airspeed relative to the mean wind: at 3 m/s the
  horizontal turbulence wanders over ~8 s, the vertical one changes in ~0.5 s, and with no
  airspeed (a hover in still air) there is none. W20 scales it all linearly; no other scale
  is applied (the near-ground vertical gusts, the violent part, barely move this vehicle:
  its vertical drag is 0.1 N/(m/s)). Severity only matters above 1000 ft (but must be >= 1).
  Reset builds a new FGFDMExec (3 ms), so a run repeats exactly.
"""

from __future__ import annotations

import enum
import math
import random
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass
from math import cos, isfinite, pi, sin
from pathlib import Path

import jsbsim

from avdm_common.configio import require
from avdm_common.errors import ConfigError
from sim_bridge.rigid_body import Actuators, VehicleState, new_vehicle_state

# Actuators and VehicleState live in sim_bridge.rigid_body (no jsbsim import, so a controller
# can use them); re-exported here beside the vehicles that take and return them.
__all__ = [
    "Actuators",
    "JSBSimMultirotor",
    "MultirotorConfig",
    "Turbulence",
    "VehicleState",
    "WindConfig",
]

CONFIGS_DIR = Path(__file__).resolve().parents[1] / "configs"  # JSBSim root: aircraft/quad/quad.xml
MODEL_NAME = "quad"
MODEL_FILE = CONFIGS_DIR / "aircraft" / MODEL_NAME / f"{MODEL_NAME}.xml"

M_PER_FT = 0.3048
N_PER_LBF = 4.4482216152605  # 1 N = 0.224808943 lbf
KG_PER_SLUG = N_PER_LBF / M_PER_FT  # 14.5939 kg
KG_M2_PER_SLUG_FT2 = KG_PER_SLUG * M_PER_FT**2
LBS_PER_SLUG = 32.174049  # JSBSim's weight -> mass factor (its constant slugtolb)
M_PER_IN = 0.0254
TWO_PI = 2.0 * pi
EULER = 1.0  # JSBSim integrator id of rectangular (explicit) Euler
BUSS1 = 6.0  # JSBSim integrator id of Buss' first-order quaternion exponential
MAX_DT_S = 0.01  # the ground contacts are stable up to about 1/120 s (SIM-NOTES)
# The quad's point masses (quad.xml): [0] the centre, then symmetric pairs on the x, y, z axes.
CENTRE, X_PAIR, Y_PAIR, Z_PAIR = 0, (1, 2), (3, 4), (5, 6)


class Turbulence(enum.StrEnum):
    """Continuous turbulence in ``WindConfig``."""

    NONE = "none"
    DRYDEN = "dryden"  # JSBSim's MIL-F-8785C Dryden model (atmosphere/turb-type 3)


@dataclass(frozen=True)
class MultirotorConfig:
    """A quadrotor's physical parameters (defaults: the project's small quadrotor)."""

    mass_kg: float = 1.0
    ixx_kg_m2: float = 0.01  # roll inertia about body x
    iyy_kg_m2: float = 0.01  # pitch inertia about body y
    izz_kg_m2: float = 0.02  # yaw inertia about body z
    hover_thrust: float = 0.5  # normalised collective thrust that holds the weight: max thrust = m g / hover_thrust
    rotor_time_constant_s: float = 0.02  # first-order lag of thrust and moments
    max_roll_moment_n_m: float = 0.5
    max_pitch_moment_n_m: float = 0.5
    max_yaw_moment_n_m: float = 0.1
    drag_horizontal_n_per_m_s: float = 0.3  # linear drag on the air-relative body x and y velocity
    drag_vertical_n_per_m_s: float = 0.1  # linear drag on the air-relative body z velocity (paper's k)
    angular_drag_n_m_per_rad_s: float = 0.0  # damping on the body rates (rotor drag), every axis
    flapping_n_m_per_m_s: float = 0.0  # rotor blowback: pitch-up moment per m/s of air from ahead
    gravity_m_s2: float = 9.81  # uniform g; must match what the model applies
    dt_s: float = 0.001  # fixed physics step (1 kHz)

    def __post_init__(self) -> None:
        for key, value in vars(self).items():
            require(
                not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(value),
                key,
                f"must be a finite number, got {value!r}",
            )
        for key in ("mass_kg", "ixx_kg_m2", "iyy_kg_m2", "izz_kg_m2", "gravity_m_s2", "dt_s"):
            require(getattr(self, key) > 0, key, f"must be > 0, got {getattr(self, key)!r}")
        for key in ("max_roll_moment_n_m", "max_pitch_moment_n_m", "max_yaw_moment_n_m"):
            require(getattr(self, key) > 0, key, f"must be > 0, got {getattr(self, key)!r}")
        for key in (
            "drag_horizontal_n_per_m_s",
            "drag_vertical_n_per_m_s",
            "angular_drag_n_m_per_rad_s",
            "flapping_n_m_per_m_s",
        ):
            require(getattr(self, key) >= 0, key, f"must be >= 0, got {getattr(self, key)!r}")
        require(0 < self.hover_thrust <= 1, "hover_thrust", f"must be in (0, 1], got {self.hover_thrust!r}")
        require(self.dt_s <= MAX_DT_S, "dt_s", f"must be <= {MAX_DT_S} (ground-contact stability), got {self.dt_s!r}")
        require(
            self.rotor_time_constant_s >= self.dt_s,
            "rotor_time_constant_s",
            f"must be >= dt_s ({self.dt_s}): the lag is integrated at the physics step, got {self.rotor_time_constant_s!r}",
        )
        # A rigid body's principal inertias obey the triangle inequality (each is a sum of two
        # of the three second moments of its mass); the point masses need it too.
        ixx, iyy, izz = self.ixx_kg_m2, self.iyy_kg_m2, self.izz_kg_m2
        for key, inertia, others in (("ixx_kg_m2", ixx, iyy + izz), ("iyy_kg_m2", iyy, ixx + izz), ("izz_kg_m2", izz, ixx + iyy)):
            require(inertia <= others, key, f"must be <= the sum of the other two inertias ({others}), got {inertia!r}")

    @property
    def hover_thrust_n(self) -> float:
        """m g, N."""
        return self.mass_kg * self.gravity_m_s2

    @property
    def max_thrust_n(self) -> float:
        """The rotors' largest collective thrust, N: m g / hover_thrust."""
        return self.hover_thrust_n / self.hover_thrust


@dataclass(frozen=True)
class WindConfig:
    """The air at the vehicle: a steady wind, optional Dryden turbulence, optional gusts.

    Speeds are m/s in NED: the velocity of the air (``north_m_s`` = 3 blows towards the
    north, pushing the vehicle north). Turbulence and gusts are seeded by the vehicle's seed.
    """

    north_m_s: float = 0.0
    east_m_s: float = 0.0
    down_m_s: float = 0.0
    turbulence: Turbulence = Turbulence.NONE
    # Dryden below 1000 ft (MIL-F-8785C): the intensities follow the wind at 20 ft, vertical
    # sigma_w = 0.1 W20, horizontal sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4
    # (1.96 sigma_w near the ground; JSBSim takes h >= 10 ft above sea level).
    windspeed_at_20ft_m_s: float = 0.0
    severity: int = 3  # MIL-F-8785C probability-of-exceedance index 1-7 (above 1000 ft; must be >= 1 to turn it on)
    # Discrete 1-cosine gusts, horizontal: each rises and falls over gust_duration_s to a peak
    # between half and all of gust_amplitude_m_s, blowing towards gust_azimuth_deg (from north,
    # clockwise; 180 = from ahead of a northbound vehicle) give or take up to gust_spread_deg
    # (180: any direction); one starts every gust_interval_s on average (0.5 to 1.5 of it
    # apart). Amplitude 0: none.
    gust_amplitude_m_s: float = 0.0
    gust_duration_s: float = 1.0
    gust_interval_s: float = 3.0
    gust_azimuth_deg: float = 0.0
    gust_spread_deg: float = 180.0

    def __post_init__(self) -> None:
        for key in (
            "north_m_s",
            "east_m_s",
            "down_m_s",
            "windspeed_at_20ft_m_s",
            "gust_amplitude_m_s",
            "gust_duration_s",
            "gust_interval_s",
            "gust_azimuth_deg",
            "gust_spread_deg",
        ):
            value = getattr(self, key)
            require(
                not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(value),
                key,
                f"must be a finite number, got {value!r}",
            )
        require(
            isinstance(self.turbulence, Turbulence),
            "turbulence",
            f"must be one of {[t.value for t in Turbulence]}, got {self.turbulence!r}",
        )
        require(
            isinstance(self.severity, int) and not isinstance(self.severity, bool) and 1 <= self.severity <= 7,
            "severity",
            f"must be a whole number 1-7, got {self.severity!r}",
        )
        for key in ("windspeed_at_20ft_m_s", "gust_amplitude_m_s"):
            require(getattr(self, key) >= 0, key, f"must be >= 0, got {getattr(self, key)!r}")
        for key in ("gust_duration_s", "gust_interval_s"):
            require(getattr(self, key) > 0, key, f"must be > 0, got {getattr(self, key)!r}")
        require(0 <= self.gust_spread_deg <= 180, "gust_spread_deg", f"must be in [0, 180], got {self.gust_spread_deg!r}")


class _Gusts:
    """Seeded 1-cosine gusts: the gust wind (m/s, NED) at any time, asked in increasing time."""

    def __init__(self, config: WindConfig, seed: int) -> None:
        self._rng = random.Random(seed)
        self._amplitude_m_s = config.gust_amplitude_m_s
        self._duration_s = config.gust_duration_s
        self._interval_s = config.gust_interval_s
        self._azimuth_rad = math.radians(config.gust_azimuth_deg)
        self._spread_rad = math.radians(config.gust_spread_deg)
        self._active: list[tuple[float, float, float]] = []  # (start s, peak north, peak east)
        self._next_start_s = self._interval_s * (0.5 + self._rng.random())

    def at(self, t_s: float) -> tuple[float, float]:
        """(north, east) gust wind at ``t_s``, m/s."""
        while t_s >= self._next_start_s:
            rng = self._rng
            peak_m_s = self._amplitude_m_s * (0.5 + 0.5 * rng.random())
            azimuth_rad = self._azimuth_rad + self._spread_rad * (2.0 * rng.random() - 1.0)
            self._active.append((self._next_start_s, peak_m_s * math.cos(azimuth_rad), peak_m_s * math.sin(azimuth_rad)))
            self._next_start_s += self._interval_s * (0.5 + rng.random())
        north = east = 0.0
        duration_s = self._duration_s
        keep = []
        for gust in self._active:
            age_s = t_s - gust[0]
            if age_s < duration_s:
                keep.append(gust)
                shape = 0.5 * (1.0 - math.cos(2.0 * math.pi * age_s / duration_s))
                north += shape * gust[1]
                east += shape * gust[2]
        self._active = keep
        return north, east


class JSBSimMultirotor:
    """The rigid-body quadrotor in JSBSim, one fixed step per ``step``; the caller ends a run."""

    def __init__(
        self,
        config: MultirotorConfig,
        terrain_height_m: Callable[[float], float],
        *,
        wind: WindConfig | None = None,
        seed: int = 0,
        x0_m: float = 0.0,
        altitude0_m: float = 1.0,
        landed: bool = False,
    ) -> None:
        """``terrain_height_m(x_m)``: the ground height under north position ``x_m`` (the
        terrain is a profile along x). ``seed`` seeds the turbulence and the gusts. The
        vehicle starts level, facing north, in a hover at ``altitude0_m`` (rotors at the
        hover thrust) or, ``landed``, at rest on its skids at ``x0_m`` (see ``reset``,
        ``reset_landed`` for other starts)."""
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**31:
            raise ValueError(f"seed: must be a whole number in [0, 2^31), got {seed!r}")
        self.config = config
        self.wind = WindConfig() if wind is None else wind
        self.seed = seed
        self._terrain_height_m = terrain_height_m
        dt_s, tau_s = config.dt_s, config.rotor_time_constant_s
        self._dt_s = dt_s
        self._lag_keep = math.exp(-dt_s / tau_s)  # the exact discrete first-order lag over one step
        self._lag_take = 1.0 - self._lag_keep
        self._limits = (
            config.max_thrust_n,
            config.max_roll_moment_n_m,
            config.max_pitch_moment_n_m,
            config.max_yaw_moment_n_m,
        )
        self._build()  # loads the model once to read its geometry
        node = self._node
        n_gear = round(node("gear/num-units").get_double_value())
        skids_body_m = [
            # structural (x aft, y right, z up, inches) -> body FRD (m), relative to the CG at the origin
            (
                -node(f"contact/unit[{i}]/x-position").get_double_value() * M_PER_IN,
                node(f"contact/unit[{i}]/y-position").get_double_value() * M_PER_IN,
                -node(f"contact/unit[{i}]/z-position").get_double_value() * M_PER_IN,
            )
            for i in range(n_gear)
        ]
        # The ground-contact test below needs the four skids at (+-a, +-b, c) about the CG.
        a_m, b_m, c_m = (abs(v) for v in skids_body_m[0])
        corners = {(sx * a_m, sy * b_m, c_m) for sx in (-1, 1) for sy in (-1, 1)}
        if (
            n_gear != 4
            or c_m <= 0
            or {tuple(round(v, 12) for v in s) for s in skids_body_m} != {tuple(round(v, 12) for v in s) for s in corners}
        ):
            raise RuntimeError(f"{MODEL_FILE}: want four skids at (+-a, +-b) below the CG, got {skids_body_m}")
        self._skid_x_m, self._skid_y_m = a_m, b_m
        self.skid_depth_m = c_m  # below the CG when level
        springs_n_per_m = _contact_springs_n_per_m(MODEL_FILE)
        if len(springs_n_per_m) != n_gear:
            raise RuntimeError(f"{MODEL_FILE} has {len(springs_n_per_m)} contacts, JSBSim loaded {n_gear}")
        self.skid_spring_n_per_m = sum(springs_n_per_m)
        self.rest_agl_m = self.skid_depth_m - config.hover_thrust_n / self.skid_spring_n_per_m
        if landed:
            self.reset_landed(x0_m)
        else:
            self.reset(x0_m, altitude0_m)

    # -- public API ---------------------------------------------------------------------

    def reset(
        self,
        x0_m: float = 0.0,
        altitude0_m: float = 1.0,
        *,
        y0_m: float = 0.0,
        velocity0_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0),
        roll0_rad: float = 0.0,
        pitch0_rad: float = 0.0,
        yaw0_rad: float = 0.0,
        thrust0_n: float | None = None,
    ) -> VehicleState:
        """Start again from these initial conditions (a fresh JSBSim with the same seed, so
        the turbulence and gusts repeat). The rotors start at ``thrust0_n`` (default: the
        thrust that holds the height at the initial attitude, m g / (cos roll cos pitch),
        within the limit) and no moments; the body rates are zero."""
        values = {"x0_m": x0_m, "altitude0_m": altitude0_m, "y0_m": y0_m, "roll0_rad": roll0_rad}
        values |= {"pitch0_rad": pitch0_rad, "yaw0_rad": yaw0_rad}
        values |= {f"velocity0_ned_m_s[{i}]": v for i, v in enumerate(velocity0_ned_m_s)}
        for name, value in values.items():
            if not math.isfinite(value):
                raise ValueError(f"{name}: must be finite, got {value!r}")
        if len(velocity0_ned_m_s) != 3:
            raise ValueError(f"velocity0_ned_m_s: must be (north, east, down), got {velocity0_ned_m_s!r}")
        if abs(roll0_rad) >= math.pi / 2 or abs(pitch0_rad) >= math.pi / 2:
            raise ValueError(f"roll0_rad, pitch0_rad: must be within +-90 deg, got {roll0_rad!r}, {pitch0_rad!r}")
        terrain0_m = self._terrain_at(x0_m)
        if altitude0_m < terrain0_m:
            raise ValueError(f"altitude0_m: {altitude0_m} m is below the terrain ({terrain0_m} m) at x0_m = {x0_m}")
        cfg = self.config
        if thrust0_n is None:
            thrust0_n = min(cfg.hover_thrust_n / (math.cos(roll0_rad) * math.cos(pitch0_rad)), cfg.max_thrust_n)
        if not math.isfinite(thrust0_n) or not 0 <= thrust0_n <= cfg.max_thrust_n:
            raise ValueError(f"thrust0_n: must be in [0, {cfg.max_thrust_n}] N, got {thrust0_n!r}")
        self._build()
        set_ = self._set
        self._fdm.set_dt(cfg.dt_s)
        set_("simulation/integrator/rate/translational", EULER)
        set_("simulation/integrator/position/translational", EULER)
        set_("simulation/integrator/rate/rotational", EULER)
        set_("simulation/integrator/position/rotational", BUSS1)
        self._set_mass_and_inertia()
        for name, value in (
            ("fcs/drag-horizontal-n-per-m-s", cfg.drag_horizontal_n_per_m_s),
            ("fcs/drag-vertical-n-per-m-s", cfg.drag_vertical_n_per_m_s),
            ("fcs/angular-drag-n-m-per-rad-s", cfg.angular_drag_n_m_per_rad_s),
            ("fcs/flapping-n-m-per-m-s", cfg.flapping_n_m_per_m_s),
        ):
            set_(name, value)
        self._rotors = (float(thrust0_n), 0.0, 0.0, 0.0)  # the lagged thrust (N) and moments (N m)
        self._write_rotors()
        set_("ic/lat-gc-rad", x0_m / self._radius_m)
        set_("ic/long-gc-rad", y0_m / self._radius_m)
        set_("ic/terrain-elevation-ft", terrain0_m / M_PER_FT)
        set_("ic/h-sl-ft", altitude0_m / M_PER_FT)
        set_("ic/phi-rad", roll0_rad)
        set_("ic/theta-rad", pitch0_rad)
        set_("ic/psi-true-rad", yaw0_rad % (2.0 * math.pi))
        for axis in ("p", "q", "r"):
            set_(f"ic/{axis}-rad_sec", 0.0)
        set_("ic/vn-fps", velocity0_ned_m_s[0] / M_PER_FT)
        set_("ic/ve-fps", velocity0_ned_m_s[1] / M_PER_FT)
        set_("ic/vd-fps", velocity0_ned_m_s[2] / M_PER_FT)
        if not self._fdm.run_ic():
            raise RuntimeError("JSBSim run_ic failed")  # it also evaluates the forces at the start
        # run_ic sets the wind from its own (horizontal-only) initial conditions, so the wind
        # is written afterwards and the forces at the start evaluated again with it, without
        # moving the state (integration suspended: dt = 0).
        self._set_wind()
        self._fdm.suspend_integration()
        self._fdm.run()
        self._fdm.resume_integration()
        self._steps = 0
        self._check_model()
        self._state = self._read_state()
        return self._state

    def reset_landed(self, x0_m: float = 0.0, *, y0_m: float = 0.0, yaw0_rad: float = 0.0) -> VehicleState:
        """Start again at rest on the skids at ``x0_m``, level, rotors off: not moving, the
        springs compressed by the weight (``rest_agl_m``), so the first state is already on
        the ground and, without thrust, it stays there (the skids' friction holds it)."""
        terrain0_m = self._terrain_at(x0_m)
        state = self.reset(x0_m, terrain0_m + self.rest_agl_m, y0_m=y0_m, yaw0_rad=yaw0_rad, thrust0_n=0.0)
        # run_ic evaluated the contact forces there: they must carry the weight.
        gear_n = -self._node("forces/fbz-gear-lbs").get_double_value() * N_PER_LBF
        if not math.isclose(gear_n, self.config.hover_thrust_n, rel_tol=1e-5):
            raise RuntimeError(
                f"at rest on the skids JSBSim's contacts carry {gear_n} N, not the weight {self.config.hover_thrust_n} N "
                f"(spring constants read from {MODEL_FILE}: {self.skid_spring_n_per_m} N/m in all)"
            )
        return state

    def step(self, actuators: Actuators) -> VehicleState:
        """Pass ``actuators`` through the rotors' lag, advance one step of dt, return the new state.

        The command is clamped (thrust to [0, max_thrust_n], each moment to +-its maximum) and
        moves the rotors' first-order lag from its value r[n] at the start of the step to
        r[n+1] = r[n] e^(-dt/tau) + (1 - e^(-dt/tau)) u[n]. The step integrates with r[n]
        (explicit Euler: the forces at the start of the step) and the new state carries
        r[n+1] (``thrust_n``, and the specific force it makes).
        """
        self._step_physics(actuators)
        self._state = self._read_state()
        return self._state

    def _step_physics(self, actuators: Actuators) -> None:
        """The rotors' lag, the gusts and one JSBSim step (the state is not read)."""
        thrust_n = actuators.thrust_n
        roll_n_m, pitch_n_m, yaw_n_m = actuators.moments_n_m
        if not (isfinite(thrust_n) and isfinite(roll_n_m) and isfinite(pitch_n_m) and isfinite(yaw_n_m)):
            raise ValueError(f"actuators: must be finite, got {actuators!r}")
        max_thrust_n, max_roll_n_m, max_pitch_n_m, max_yaw_n_m = self._limits
        keep, take = self._lag_keep, self._lag_take
        old = self._rotors
        new = (
            keep * old[0] + take * min(max(thrust_n, 0.0), max_thrust_n),
            keep * old[1] + take * min(max(roll_n_m, -max_roll_n_m), max_roll_n_m),
            keep * old[2] + take * min(max(pitch_n_m, -max_pitch_n_m), max_pitch_n_m),
            keep * old[3] + take * min(max(yaw_n_m, -max_yaw_n_m), max_yaw_n_m),
        )
        if new != old:
            for write, value, before in zip(self._rotor_writes, new, old, strict=True):
                if value != before:
                    write(value)
            self._rotors = new
        self._steps += 1
        if self._gusts is not None:
            north_m_s, east_m_s = self._gusts.at(self._steps * self.config.dt_s)  # the wind of the new state
            self._gust_north_fps.set_double_value(north_m_s / M_PER_FT)
            self._gust_east_fps.set_double_value(east_m_s / M_PER_FT)
        self._run()

    def step_unread(self, actuators: Actuators) -> None:
        """``step`` without building the new state (the physics is the same: JSBSim is told the
        ground under the vehicle after every step as ``step`` tells it); ``state`` reads it when
        asked. For a caller that needs the state only every few steps (the world loop: at the
        autopilot's loop and at the camera's frames)."""
        self._step_physics(actuators)
        get_lat = self._getters[0]
        self._write_terrain_ft(self._terrain_at(get_lat() * self._radius_m) / M_PER_FT)
        self._stale = True

    def advance(self, actuators: Actuators, steps: int) -> VehicleState:
        """Hold ``actuators`` for ``steps`` steps (>= 1) and return the last state."""
        if steps < 1:
            raise ValueError(f"steps: must be >= 1, got {steps!r}")
        for _ in range(steps):
            state = self.step(actuators)
        return state

    @property
    def state(self) -> VehicleState:
        if self._stale:  # after step_unread
            self._state = self._read_state()
        return self._state

    @property
    def hover_thrust_n(self) -> float:
        """m g: the thrust that holds height in a level hover (JSBSim applies exactly this weight)."""
        return self.config.hover_thrust_n

    # -- internals ----------------------------------------------------------------------

    def _build(self) -> None:
        """A fresh FGFDMExec with the quad loaded; the seed must be set before load_model."""
        jsbsim.set_logger(jsbsim.DefaultLogger(jsbsim.LogLevel.WARN))
        self._fdm = jsbsim.FGFDMExec(str(CONFIGS_DIR))
        self._fdm.set_debug_level(0)  # also silences the mass report of run_ic
        self._fdm.set_property_value("simulation/randomseed", float(self.seed))
        if not self._fdm.load_model(MODEL_NAME):
            raise RuntimeError(f"JSBSim could not load {MODEL_FILE}")
        node = self._node
        self._rotor_writes = tuple(
            node(name).set_double_value
            for name in ("fcs/thrust-n", "fcs/roll-moment-n-m", "fcs/pitch-moment-n-m", "fcs/yaw-moment-n-m")
        )
        self._write_terrain_ft = node("position/terrain-elevation-asl-ft").set_double_value
        self._run = self._fdm.run
        self._gust_north_fps = node("atmosphere/gust-north-fps")
        self._gust_east_fps = node("atmosphere/gust-east-fps")
        self._radius_m = node("inertial/sea-level-radius_ft").get_double_value() * M_PER_FT
        self._getters = tuple(
            node(name).get_double_value
            for name in (
                "position/lat-gc-rad",
                "position/long-gc-rad",
                "position/h-sl-ft",
                "velocities/v-north-fps",
                "velocities/v-east-fps",
                "velocities/v-down-fps",
                "attitude/phi-rad",
                "attitude/theta-rad",
                "attitude/psi-rad",
                "velocities/p-rad_sec",
                "velocities/q-rad_sec",
                "velocities/r-rad_sec",
                "forces/fbx-total-lbs",
                "forces/fby-total-lbs",
                "forces/fbz-total-lbs",
                "accelerations/gravity-ft_sec2",
                "atmosphere/total-wind-north-fps",
                "atmosphere/total-wind-east-fps",
                "atmosphere/total-wind-down-fps",
            )
        )
        self._gusts = _Gusts(self.wind, self.seed) if self.wind.gust_amplitude_m_s > 0 else None

    def _node(self, name: str) -> jsbsim.FGPropertyNode:
        # get_node without create: an unknown name is an error, never a new property.
        node = self._fdm.get_property_manager().get_node(name)
        if node is None:
            raise RuntimeError(f"JSBSim property {name!r} does not exist in model {MODEL_NAME!r}")
        return node

    def _set(self, name: str, value: float) -> None:
        if not self._node(name).set_double_value(value):
            raise RuntimeError(f"JSBSim property {name!r} is not writable")

    def _write_rotors(self) -> None:
        for write, value in zip(self._rotor_writes, self._rotors, strict=True):
            write(value)

    def _set_mass_and_inertia(self) -> None:
        """Weights and locations of quad.xml's seven point masses for the config's mass and
        diagonal inertia: m/4 at the CG and a pair of m/8 at +-a, +-b, +-c on the x, y, z axes,
        so Ixx = m/4 (b^2 + c^2), Iyy = m/4 (a^2 + c^2), Izz = m/4 (a^2 + b^2)."""
        cfg = self.config
        ixx, iyy, izz, quarter_kg = cfg.ixx_kg_m2, cfg.iyy_kg_m2, cfg.izz_kg_m2, cfg.mass_kg / 4.0
        half_m = {  # distance of each pair from the CG, m
            X_PAIR: math.sqrt(max(0.0, (iyy + izz - ixx) / 2.0) / quarter_kg),
            Y_PAIR: math.sqrt(max(0.0, (ixx + izz - iyy) / 2.0) / quarter_kg),
            Z_PAIR: math.sqrt(max(0.0, (ixx + iyy - izz) / 2.0) / quarter_kg),
        }
        quarter_lbs = quarter_kg / KG_PER_SLUG * LBS_PER_SLUG
        self._set(f"inertia/pointmass-weight-lbs[{CENTRE}]", quarter_lbs)
        for axis, (pair, distance_m) in zip("XYZ", half_m.items(), strict=True):
            for index, sign in zip(pair, (1.0, -1.0), strict=True):
                self._set(f"inertia/pointmass-weight-lbs[{index}]", quarter_lbs / 2.0)
                for other in "XYZ":
                    inches = sign * distance_m / M_PER_IN if other == axis else 0.0
                    self._set(f"inertia/pointmass-location-{other}-inches[{index}]", inches)
        for other in "XYZ":
            self._set(f"inertia/pointmass-location-{other}-inches[{CENTRE}]", 0.0)

    def _set_wind(self) -> None:
        wind, set_ = self.wind, self._set
        set_("atmosphere/wind-north-fps", wind.north_m_s / M_PER_FT)
        set_("atmosphere/wind-east-fps", wind.east_m_s / M_PER_FT)
        set_("atmosphere/wind-down-fps", wind.down_m_s / M_PER_FT)
        if wind.turbulence is Turbulence.DRYDEN:
            set_("atmosphere/turb-type", 3.0)  # ttMilspec: MIL-F-8785C Dryden, first-order filters
            set_("atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps", wind.windspeed_at_20ft_m_s / M_PER_FT)
            set_("atmosphere/turbulence/milspec/severity", float(wind.severity))
        else:
            set_("atmosphere/turb-type", 0.0)
        if self._gusts is not None:
            north_m_s, east_m_s = self._gusts.at(0.0)
            set_("atmosphere/gust-north-fps", north_m_s / M_PER_FT)
            set_("atmosphere/gust-east-fps", east_m_s / M_PER_FT)

    def _terrain_at(self, x_m: float) -> float:
        terrain_m = float(self._terrain_height_m(x_m))
        if not math.isfinite(terrain_m):
            raise ValueError(f"terrain_height_m({x_m}) is not finite: {terrain_m!r}")
        return terrain_m

    def _read_state(self) -> VehicleState:
        self._stale = False
        (
            get_lat,
            get_lon,
            get_h_sl,
            get_v_north,
            get_v_east,
            get_v_down,
            get_phi,
            get_theta,
            get_psi,
            get_p,
            get_q,
            get_r,
            get_fx,
            get_fy,
            get_fz,
            get_planet_g,
            get_wind_north,
            get_wind_east,
            get_wind_down,
        ) = self._getters
        x_m = get_lat() * self._radius_m
        terrain_m = self._terrain_at(x_m)
        self._write_terrain_ft(terrain_m / M_PER_FT)
        altitude_m = get_h_sl() * M_PER_FT
        agl_m = altitude_m - terrain_m
        roll_rad, pitch_rad, psi_rad = get_phi(), get_theta(), get_psi()
        sin_roll, cos_roll = sin(roll_rad), cos(roll_rad)
        sin_pitch, cos_pitch = sin(pitch_rad), cos(pitch_rad)
        # Specific force: every force but gravity over the mass. The XML's uniform-gravity term
        # is gravity (m (g - g_planet) down, turned into body axes here), so it is taken out.
        gravity_fix_lbs = self._mass_slugs * (self._uniform_g_ft_s2 - get_planet_g())
        to_m_s2 = self._m_s2_per_lbs
        # The lowest skid, below the CG: the skids are at (+-a, +-b, c) in body axes.
        skid_below_m = (
            self._skid_x_m * abs(sin_pitch)
            + self._skid_y_m * abs(sin_roll * cos_pitch)
            + self.skid_depth_m * cos_roll * cos_pitch
        )
        return new_vehicle_state(  # VehicleState's fields, in order
            self._steps * self._dt_s,  # t_s
            x_m,
            altitude_m,
            -get_v_down() * M_PER_FT,  # vz_up_m_s
            get_v_north() * M_PER_FT,  # vx_m_s
            terrain_m,
            agl_m,
            agl_m <= skid_below_m,  # ground_contact
            get_lon() * self._radius_m,  # y_m
            get_v_east() * M_PER_FT,  # vy_m_s
            roll_rad,
            pitch_rad,
            psi_rad - TWO_PI if psi_rad > pi else psi_rad,  # yaw_rad in (-pi, pi]
            get_p(),
            get_q(),
            get_r(),
            (  # accel_body_m_s2
                (get_fx() + gravity_fix_lbs * sin_pitch) * to_m_s2,
                (get_fy() - gravity_fix_lbs * sin_roll * cos_pitch) * to_m_s2,
                (get_fz() - gravity_fix_lbs * cos_roll * cos_pitch) * to_m_s2,
            ),
            (get_wind_north() * M_PER_FT, get_wind_east() * M_PER_FT, get_wind_down() * M_PER_FT),  # wind_ned_m_s
            self._rotors[0],  # thrust_n
        )

    def _check_model(self) -> None:
        """Read back what JSBSim will apply; a mismatch with the config is an error."""
        cfg, get = self.config, (lambda name: self._node(name).get_double_value())
        self._mass_slugs = get("inertia/mass-slugs")
        mass_kg = self._mass_slugs * KG_PER_SLUG
        if not math.isclose(mass_kg, cfg.mass_kg, rel_tol=1e-12):
            raise RuntimeError(f"JSBSim mass is {mass_kg} kg, config mass_kg {cfg.mass_kg}")
        for axes in ("xx", "yy", "zz"):
            inertia_kg_m2 = get(f"inertia/i{axes}-slugs_ft2") * KG_M2_PER_SLUG_FT2
            want = getattr(cfg, f"i{axes}_kg_m2")
            if not math.isclose(inertia_kg_m2, want, rel_tol=1e-9):
                raise RuntimeError(f"JSBSim I{axes} is {inertia_kg_m2} kg m^2, config i{axes}_kg_m2 {want}")
        for name in (
            "inertia/ixy-slugs_ft2",
            "inertia/ixz-slugs_ft2",
            "inertia/iyz-slugs_ft2",
            "inertia/cg-x-in",
            "inertia/cg-y-in",
            "inertia/cg-z-in",
        ):
            if abs(get(name)) > 1e-12:
                raise RuntimeError(f"JSBSim {name} is {get(name)}, want 0")
        model_g = get("fcs/uniform-gravity-m-s2")
        if not math.isclose(model_g, cfg.gravity_m_s2, rel_tol=1e-12):
            raise ConfigError(f"gravity_m_s2: must match the g of {MODEL_NAME}.xml ({model_g}), got {cfg.gravity_m_s2!r}")
        self._uniform_g_ft_s2 = model_g / M_PER_FT
        self._m_s2_per_lbs = M_PER_FT / self._mass_slugs
        radius_ratio = get("position/radius-to-vehicle-ft") * M_PER_FT / self._radius_m
        planet_g = get("accelerations/gravity-ft_sec2") * M_PER_FT * radius_ratio**2
        if not math.isclose(planet_g, model_g, rel_tol=1e-9):
            raise RuntimeError(f"{MODEL_NAME}.xml planet gives g = {planet_g} at the datum, not {model_g}")
        for name, want in (
            ("fcs/drag-horizontal-n-per-m-s", cfg.drag_horizontal_n_per_m_s),
            ("fcs/drag-vertical-n-per-m-s", cfg.drag_vertical_n_per_m_s),
            ("fcs/angular-drag-n-m-per-rad-s", cfg.angular_drag_n_m_per_rad_s),
            ("fcs/flapping-n-m-per-m-s", cfg.flapping_n_m_per_m_s),
            ("simulation/integrator/rate/translational", EULER),
            ("simulation/integrator/position/translational", EULER),
            ("simulation/integrator/rate/rotational", EULER),
            ("simulation/integrator/position/rotational", BUSS1),
        ):
            if get(name) != want:
                raise RuntimeError(f"JSBSim {name} is {get(name)}, want {want}")
        if self._fdm.get_delta_t() != cfg.dt_s:
            raise RuntimeError(f"JSBSim dt is {self._fdm.get_delta_t()} s, config dt_s {cfg.dt_s}")


SPRING_UNITS_N_PER_M = {"N/M": 1.0, "LBS/FT": N_PER_LBF / M_PER_FT}


def _contact_springs_n_per_m(model_file: Path) -> list[float]:
    """The spring constant of each ground contact in the model file, N/m, in file order
    (JSBSim does not expose them as properties)."""
    springs = []
    for contact in ET.parse(model_file).getroot().iterfind("ground_reactions/contact"):
        coeff = contact.find("spring_coeff")
        if coeff is None or coeff.text is None:
            raise RuntimeError(f"{model_file}: contact {contact.get('name')!r} has no spring_coeff")
        unit = coeff.get("unit", "LBS/FT")  # JSBSim's default
        if unit not in SPRING_UNITS_N_PER_M:
            raise RuntimeError(f"{model_file}: contact {contact.get('name')!r}: spring_coeff unit {unit!r} not handled")
        springs.append(float(coeff.text) * SPRING_UNITS_N_PER_M[unit])
    return springs
