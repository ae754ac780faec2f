"""The vehicle's flight dynamics in JSBSim: the only module in the project that imports jsbsim.

The model is ``configs/aircraft/hover/hover.xml``: a point mass moved by commanded lift, a
linear vertical drag, a forward-speed hold and a uniform gravity, which JSBSim integrates
with explicit Euler at a fixed step. Vertically that is the paper's

    m dvz/dt = T - k vz - m g,

discretised as ``v[n+1] = v[n] + dt (T[n] - k v[n] - m g) / m`` and
``z[n+1] = z[n] + dt v[n]``; forward, ``vx`` relaxes to the setpoint with time constant
``T_hold``.

Conventions:

* SI units outside; JSBSim works in ft, lbf and slugs and the conversions live here and
  in the XML force functions.
* ``x_m`` is the arc length flown north along the datum sphere, ``R * latitude``, from
  JSBSim's own position (not a second integration here). JSBSim's planet is a sphere of
  R = 6378137 m, so ``dx/dt = vx R / (R + h)``: 1.6e-7 short of ``vx`` per metre of height.
* Timing: JSBSim integrates the state first and evaluates the forces afterwards, so a lift
  written before ``run()`` would act only in the *next* step (a one-step delay). ``step``
  removes that delay: when the lift changes it re-evaluates the forces at the current
  state with integration suspended (dt = 0, which moves nothing) before the real step.
  So ``step(T)`` holds ``T`` over exactly that step. That costs a second ``run()`` on the
  steps where the lift changes.
* The terrain elevation under the vehicle is written after every step, so JSBSim's
  ``h-agl`` and the next step's ground contacts use the terrain under the new position.
  (If the lift is unchanged the contact forces of the next step were evaluated one step
  earlier, with the terrain under the previous position: at 3 m/s that is 3 mm back.)
* Gravity: the XML's planet is a non-rotating sphere (R = 6378137 m, J2 = 0) with
  g = 9.81 m/s^2 at the datum; its 1/r^2 fall-off (3.1e-7 of g per metre) is cancelled by
  a "uniform-gravity" force in the XML, so the vehicle feels the paper's constant g at
  every height (measured: 9.81 within 1e-9). The mass is the XML point mass, whose weight
  is written here; JSBSim turns weight into mass with its constant 32.174049 lb/slug, not
  with g, and the mass read back is checked against the config.
* In forward flight the sphere curves away under the vehicle: an apparent upward
  acceleration of vx^2 / R (1.4e-6 m/s^2 at 3 m/s, 1.4e-7 g). It is not corrected.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import jsbsim

from avdm_common.errors import ConfigError
from sim_bridge.rigid_body import Actuators, VehicleState

# Actuators and VehicleState live in sim_bridge.rigid_body (no jsbsim import, so a controller
# can use them); re-exported here beside the vehicles that take and return them.
__all__ = ["Actuators", "JSBSimVehicle", "VehicleConfig", "VehicleState"]

CONFIGS_DIR = Path(__file__).resolve().parents[1] / "configs"  # JSBSim root: aircraft/hover/hover.xml
MODEL_NAME = "hover"
MODEL_FILE = CONFIGS_DIR / "aircraft" / MODEL_NAME / f"{MODEL_NAME}.xml"

M_PER_FT = 0.3048
N_PER_LBF = 4.4482216152605  # 1 N = 0.224808943 lbf
KG_PER_SLUG = N_PER_LBF / M_PER_FT  # 14.5939 kg
LBS_PER_SLUG = 32.174049  # JSBSim's weight -> mass factor (its constant slugtolb)
M_PER_IN = 0.0254
EULER = 1.0  # JSBSim integrator id of rectangular (explicit) Euler
MAX_DT_S = 0.01  # the ground contacts are stable up to about 1/120 s (SIM-NOTES)


@dataclass(frozen=True)
class VehicleConfig:
    mass_kg: float = 1.0
    drag_k_n_per_m_s: float = 0.1  # linear vertical drag k (paper Table 1); 0 = no drag
    gravity_m_s2: float = 9.81  # g (paper Table 1); must match what JSBSim applies
    forward_speed_m_s: float = 3.0  # setpoint of the forward-speed hold; 0 = hover in place
    speed_hold_time_constant_s: float = 0.3  # forward force = m (v_set - v) / T
    dt_s: float = 0.001  # fixed integration step (1 kHz)

    def __post_init__(self) -> None:
        for key, value in vars(self).items():
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ConfigError(f"{key}: must be a finite number, got {value!r}")
        for key in ("mass_kg", "gravity_m_s2", "speed_hold_time_constant_s", "dt_s"):
            if getattr(self, key) <= 0:
                raise ConfigError(f"{key}: must be > 0, got {getattr(self, key)!r}")
        for key in ("drag_k_n_per_m_s", "forward_speed_m_s"):
            if getattr(self, key) < 0:
                raise ConfigError(f"{key}: must be >= 0, got {getattr(self, key)!r}")
        if self.dt_s > MAX_DT_S:
            raise ConfigError(f"dt_s: must be <= {MAX_DT_S} (ground-contact stability), got {self.dt_s!r}")
        if self.dt_s > self.speed_hold_time_constant_s:
            raise ConfigError(
                f"speed_hold_time_constant_s: must be >= dt_s ({self.dt_s}) for a stable hold, "
                f"got {self.speed_hold_time_constant_s!r}"
            )


class JSBSimVehicle:
    """The hover vehicle in JSBSim, one fixed step per ``step``; the caller ends a run."""

    def __init__(
        self,
        config: VehicleConfig,
        terrain_height_m: Callable[[float], float],
        x0_m: float = 0.0,
        altitude0_m: float = 1.0,
        vx0_m_s: float | None = None,
        vz0_m_s: float = 0.0,
        *,
        landed: bool = False,
    ) -> None:
        """``landed``: start at rest on the skids at ``x0_m`` (see ``reset_landed``); the
        altitude and speeds given are then not used."""
        self.config = config
        self._terrain_height_m = terrain_height_m
        jsbsim.set_logger(jsbsim.DefaultLogger(jsbsim.LogLevel.WARN))
        self._fdm = jsbsim.FGFDMExec(str(CONFIGS_DIR))
        self._fdm.set_debug_level(0)  # also silences the mass report of run_ic
        if not self._fdm.load_model(MODEL_NAME):
            raise RuntimeError(f"JSBSim could not load {CONFIGS_DIR / 'aircraft' / MODEL_NAME}")
        node = self._node
        self._lift = node("fcs/lift-cmd-n")
        self._terrain_ft = node("position/terrain-elevation-asl-ft")
        self._h_sl_ft = node("position/h-sl-ft")
        self._lat_rad = node("position/lat-geod-rad")
        self._v_down_fps = node("velocities/v-down-fps")
        self._v_north_fps = node("velocities/v-north-fps")
        self._radius_m = node("inertial/sea-level-radius_ft").get_double_value() * M_PER_FT
        # The skids touch the terrain when the CG is this high above it (level attitude).
        cg_z_in = node("inertia/cg-z-in").get_double_value()
        n_gear = round(node("gear/num-units").get_double_value())
        skid_z_in = min(node(f"gear/unit[{i}]/z-position").get_double_value() for i in range(n_gear))
        self.skid_depth_m = (cg_z_in - skid_z_in) * M_PER_IN
        # Resting on them, the skids' springs carry the weight: the CG is this high.
        skids = [node(f"gear/unit[{i}]/z-position").get_double_value() == skid_z_in for i in range(n_gear)]
        springs_n_per_m = _contact_springs_n_per_m(MODEL_FILE)
        if len(springs_n_per_m) != n_gear:
            raise RuntimeError(f"{MODEL_FILE} has {len(springs_n_per_m)} contacts, JSBSim loaded {n_gear}")
        self.skid_spring_n_per_m = sum(k for k, skid in zip(springs_n_per_m, skids, strict=True) if skid)
        self.rest_agl_m = self.skid_depth_m - config.mass_kg * config.gravity_m_s2 / self.skid_spring_n_per_m
        if landed:
            self.reset_landed(x0_m)
        else:
            self.reset(x0_m, altitude0_m, vx0_m_s, vz0_m_s)

    # -- public API ---------------------------------------------------------------------

    def reset(
        self, x0_m: float = 0.0, altitude0_m: float = 1.0, vx0_m_s: float | None = None, vz0_m_s: float = 0.0
    ) -> VehicleState:
        """Start again from these initial conditions (the same model and config)."""
        cfg = self.config
        vx0 = cfg.forward_speed_m_s if vx0_m_s is None else vx0_m_s
        for name, value in (("x0_m", x0_m), ("altitude0_m", altitude0_m), ("vx0_m_s", vx0), ("vz0_m_s", vz0_m_s)):
            if not math.isfinite(value):
                raise ValueError(f"{name}: must be finite, got {value!r}")
        terrain0_m = self._terrain_at(x0_m)
        if altitude0_m < terrain0_m:
            raise ValueError(f"altitude0_m: {altitude0_m} m is below the terrain ({terrain0_m} m) at x0_m = {x0_m}")
        set_ = self._set
        self._fdm.set_dt(cfg.dt_s)
        for axis in ("rate/translational", "position/translational", "rate/rotational", "position/rotational"):
            set_(f"simulation/integrator/{axis}", EULER)
        set_("inertia/pointmass-weight-lbs[0]", cfg.mass_kg / KG_PER_SLUG * LBS_PER_SLUG)
        set_("fcs/drag-k-n-per-m-s", cfg.drag_k_n_per_m_s)
        set_("fcs/forward-speed-cmd-m-s", cfg.forward_speed_m_s)
        self._forward_speed_cmd_m_s = cfg.forward_speed_m_s
        set_("fcs/speed-hold-gain-n-per-m-s", cfg.mass_kg / cfg.speed_hold_time_constant_s)
        set_("fcs/lift-cmd-n", 0.0)
        self._lift_n = 0.0
        set_("ic/lat-geod-rad", x0_m / self._radius_m)
        set_("ic/long-gc-rad", 0.0)
        set_("ic/terrain-elevation-ft", terrain0_m / M_PER_FT)
        set_("ic/h-sl-ft", altitude0_m / M_PER_FT)
        for angle in ("phi", "theta", "psi-true"):
            set_(f"ic/{angle}-rad", 0.0)
        set_("ic/vn-fps", vx0 / M_PER_FT)
        set_("ic/ve-fps", 0.0)
        set_("ic/vd-fps", -vz0_m_s / M_PER_FT)
        if not self._fdm.run_ic():
            raise RuntimeError("JSBSim run_ic failed")  # it also evaluates the forces at the start
        self._steps = 0
        self._check_model()
        self._state = self._read_state()
        return self._state

    def reset_landed(self, x0_m: float = 0.0) -> VehicleState:
        """Start again at rest on the skids at ``x0_m``: not moving, the springs compressed
        by the weight (``rest_agl_m``), so the first state is already on the ground and,
        without lift, it stays at that height."""
        state = self.reset(x0_m, self._terrain_at(x0_m) + self.rest_agl_m, 0.0, 0.0)
        self.set_forward_speed_m_s(0.0)  # on the ground the hold stands in for friction: it stays put
        # run_ic evaluated the contact forces there: they must carry the weight.
        gear_n = -self._node("forces/fbz-gear-lbs").get_double_value() * N_PER_LBF
        if not math.isclose(gear_n, self.hover_lift_n, rel_tol=1e-5):
            raise RuntimeError(
                f"at rest on the skids JSBSim's contacts carry {gear_n} N, not the weight {self.hover_lift_n} N "
                f"(spring constants read from {MODEL_FILE}: {self.skid_spring_n_per_m} N/m in all)"
            )
        return state

    def set_forward_speed_m_s(self, v_m_s: float) -> None:
        """The forward-speed hold's setpoint, m/s north (0: brake to a stop); a no-op if unchanged."""
        if not math.isfinite(v_m_s):
            raise ValueError(f"v_m_s: must be finite, got {v_m_s!r}")
        if v_m_s != self._forward_speed_cmd_m_s:
            self._set("fcs/forward-speed-cmd-m-s", float(v_m_s))
            self._forward_speed_cmd_m_s = float(v_m_s)
            self._reevaluate_forces()

    def step(self, lift_n: float) -> VehicleState:
        """Hold ``lift_n`` (N, up, clamped >= 0) over one step of dt and return the new state."""
        if not math.isfinite(lift_n):
            raise ValueError(f"lift_n: must be finite, got {lift_n!r}")
        lift_n = max(0.0, float(lift_n))
        if lift_n != self._lift_n:
            self._lift.set_double_value(lift_n)
            self._lift_n = lift_n
            self._reevaluate_forces()
        self._fdm.run()
        self._steps += 1
        self._state = self._read_state()
        return self._state

    def advance(self, lift_n: float, steps: int) -> VehicleState:
        """Hold ``lift_n`` for ``steps`` steps (>= 1) and return the last state."""
        if steps < 1:
            raise ValueError(f"steps: must be >= 1, got {steps!r}")
        for _ in range(steps):
            state = self.step(lift_n)
        return state

    @property
    def state(self) -> VehicleState:
        return self._state

    @property
    def hover_lift_n(self) -> float:
        """m g: the lift that holds height (JSBSim applies exactly this weight)."""
        return self.config.mass_kg * self.config.gravity_m_s2

    # -- internals ----------------------------------------------------------------------

    def _node(self, name: str) -> jsbsim.FGPropertyNode:
        # get_node without create: an unknown name is an error, never a new property.
        node = self._fdm.get_property_manager().get_node(name)
        if node is None:
            raise RuntimeError(f"JSBSim property {name!r} does not exist in model {MODEL_NAME!r}")
        return node

    def _set(self, name: str, value: float) -> None:
        if not self._node(name).set_double_value(value):
            raise RuntimeError(f"JSBSim property {name!r} is not writable")

    def _reevaluate_forces(self) -> None:
        """Evaluate the forces at the current state without moving it (dt = 0)."""
        self._fdm.suspend_integration()
        self._fdm.run()
        self._fdm.resume_integration()

    def _terrain_at(self, x_m: float) -> float:
        terrain_m = float(self._terrain_height_m(x_m))
        if not math.isfinite(terrain_m):
            raise ValueError(f"terrain_height_m({x_m}) is not finite: {terrain_m!r}")
        return terrain_m

    def _read_state(self) -> VehicleState:
        x_m = self._lat_rad.get_double_value() * self._radius_m
        terrain_m = self._terrain_at(x_m)
        self._terrain_ft.set_double_value(terrain_m / M_PER_FT)
        altitude_m = self._h_sl_ft.get_double_value() * M_PER_FT
        agl_m = altitude_m - terrain_m
        return VehicleState(
            t_s=self._steps * self.config.dt_s,
            x_m=x_m,
            altitude_m=altitude_m,
            vz_up_m_s=-self._v_down_fps.get_double_value() * M_PER_FT,
            vx_m_s=self._v_north_fps.get_double_value() * M_PER_FT,
            terrain_m=terrain_m,
            agl_m=agl_m,
            ground_contact=agl_m <= self.skid_depth_m,
            thrust_n=self._lift_n,
        )

    def _check_model(self) -> None:
        """Read back what JSBSim will apply; a mismatch with the config is an error."""
        cfg, get = self.config, (lambda name: self._node(name).get_double_value())
        mass_kg = get("inertia/mass-slugs") * KG_PER_SLUG
        if not math.isclose(mass_kg, cfg.mass_kg, rel_tol=1e-12):
            raise RuntimeError(f"JSBSim mass is {mass_kg} kg, config mass_kg {cfg.mass_kg}")
        model_g = get("fcs/uniform-gravity-m-s2")
        if not math.isclose(model_g, cfg.gravity_m_s2, rel_tol=1e-12):
            raise ConfigError(f"gravity_m_s2: must match the g of {MODEL_NAME}.xml ({model_g}), got {cfg.gravity_m_s2!r}")
        # The planet's own gravity at the datum should be that g too (the XML's uniform
        # gravity term then only cancels its fall-off with height).
        radius_ratio = get("position/radius-to-vehicle-ft") * M_PER_FT / self._radius_m
        planet_g = get("accelerations/gravity-ft_sec2") * M_PER_FT * radius_ratio**2
        if not math.isclose(planet_g, model_g, rel_tol=1e-9):
            raise RuntimeError(f"{MODEL_NAME}.xml planet gives g = {planet_g} at the datum, not {model_g}")
        for name, want in (
            ("fcs/drag-k-n-per-m-s", cfg.drag_k_n_per_m_s),
            ("simulation/integrator/rate/translational", EULER),
            ("simulation/integrator/position/translational", EULER),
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
