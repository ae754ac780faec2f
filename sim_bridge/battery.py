"""The simulated vehicle's battery: a LiPo pack drained by the rotors' thrust. Pure, no I/O.

Model (the vehicle's autopilot reports it in SYS_STATUS and BATTERY_STATUS):

* Power: the rotors draw ``hover_power_w * (thrust_n / weight_n) ** 1.5`` (momentum theory:
  a rotor's induced power grows as thrust^1.5 at a fixed disc area; ``hover_power_w`` is
  what the pack delivers in a hover, motors, ESCs and propellers' losses included), plus
  ``avionics_power_w`` all the time (armed or not).
* Voltage: each cell is an open-circuit voltage that falls with the state of charge
  (``OCV_TABLE``, a typical LiPo discharge curve: 4.20 V full, 3.30 V empty) behind an
  internal resistance ``cell_resistance_ohm``. The pack (``cells`` in series) delivers the
  power P at the terminal voltage V = E - I R (E = cells x OCV, R = cells x r), so the current
  is the smaller root of R I^2 - E I + P = 0 and the voltage sags as the current rises (a
  climb, a heavy brake) and as the charge runs down. A demand above the pack's maximum power
  E^2 / 4R is capped there (I = E / 2R).
* Charge: counted (coulombs, as PX4's and ArduPilot's current-sensor estimate does), from
  ``start_remaining`` of ``capacity_mah``; the remaining fraction stops at 0 (the voltage is
  then the empty cell's, sagging).

Units: V, A, W, mAh, J, s; ``remaining`` a fraction in [0, 1].
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

from avdm_common.configio import require

__all__ = ["OCV_TABLE", "Battery", "BatteryConfig", "open_circuit_v"]

# (state of charge, open-circuit cell voltage in V): a typical LiPo cell at rest, 25 degC
OCV_TABLE: tuple[tuple[float, float], ...] = (
    (0.00, 3.30), (0.05, 3.50), (0.10, 3.68), (0.20, 3.74), (0.30, 3.77), (0.40, 3.80),
    (0.50, 3.84), (0.60, 3.87), (0.70, 3.92), (0.80, 3.97), (0.90, 4.06), (1.00, 4.20),
)  # fmt: skip
_SOC = [s for s, _ in OCV_TABLE]


def open_circuit_v(soc: float) -> float:
    """A cell's open-circuit voltage (V) at the state of charge ``soc`` (clamped to [0, 1])."""
    soc = min(1.0, max(0.0, soc))
    i = min(len(OCV_TABLE) - 1, max(1, bisect.bisect_left(_SOC, soc)))
    (s0, v0), (s1, v1) = OCV_TABLE[i - 1], OCV_TABLE[i]
    return v0 + (v1 - v0) * (soc - s0) / (s1 - s0)


@dataclass(frozen=True)
class BatteryConfig:
    cells: int = 4  # in series (4S)
    capacity_mah: float = 3000.0
    cell_resistance_ohm: float = 0.01  # internal resistance per cell
    hover_power_w: float = 120.0  # electrical power the rotors draw holding the weight (about 120 W/kg for a small quad)
    avionics_power_w: float = 3.0  # flight controller, receiver, camera: always on
    start_remaining: float = 1.0  # state of charge at the start, 0..1

    def __post_init__(self) -> None:
        c = self.cells
        require(
            isinstance(c, int) and not isinstance(c, bool) and 1 <= c <= 14, "cells", f"must be an integer in 1..14, got {c!r}"
        )
        for key, low_ok in (("capacity_mah", False), ("cell_resistance_ohm", False), ("hover_power_w", False),
                            ("avionics_power_w", True)):  # fmt: skip
            v = getattr(self, key)
            ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and (v >= 0 if low_ok else v > 0)
            require(ok, key, f"must be a finite number {'>= 0' if low_ok else '> 0'}, got {v!r}")
        s = self.start_remaining
        ok = isinstance(s, int | float) and not isinstance(s, bool) and 0.0 <= s <= 1.0
        require(ok, "start_remaining", f"must be a fraction in [0, 1], got {s!r}")


class Battery:
    """The pack's state; ``draw(thrust_n, dt_s)`` drains it over ``dt_s`` seconds."""

    def __init__(self, config: BatteryConfig, weight_n: float) -> None:
        if not (math.isfinite(weight_n) and weight_n > 0):
            raise ValueError(f"weight_n: must be a finite number > 0, got {weight_n!r}")
        self.config = config
        self.weight_n = weight_n
        self.consumed_mah = (1.0 - config.start_remaining) * config.capacity_mah  # since full
        self.drawn_mah = 0.0  # since the start (what an autopilot counts from its boot)
        self.energy_j = 0.0  # drawn since the start
        self.current_a = 0.0
        self.voltage_v = self._terminal(0.0)[1]

    @property
    def remaining(self) -> float:
        """The state of charge, 0..1."""
        return max(0.0, 1.0 - self.consumed_mah / self.config.capacity_mah)

    @property
    def cell_voltage_v(self) -> float:
        return self.voltage_v / self.config.cells

    def power_w(self, thrust_n: float) -> float:
        """The electrical power the pack is asked for at the rotors' collective thrust ``thrust_n``."""
        c = self.config
        ratio = max(0.0, thrust_n) / self.weight_n if math.isfinite(thrust_n) else 0.0
        return c.avionics_power_w + c.hover_power_w * ratio**1.5

    def _terminal(self, power_w: float) -> tuple[float, float]:
        """(current A, terminal voltage V) delivering ``power_w`` now."""
        c = self.config
        emf_v = c.cells * open_circuit_v(self.remaining)
        r_ohm = c.cells * c.cell_resistance_ohm
        disc = emf_v * emf_v - 4.0 * r_ohm * power_w
        current_a = emf_v / (2.0 * r_ohm) if disc <= 0 else (emf_v - math.sqrt(disc)) / (2.0 * r_ohm)
        return current_a, emf_v - current_a * r_ohm

    def draw(self, thrust_n: float, dt_s: float) -> None:
        """Deliver the power for ``thrust_n`` over ``dt_s`` (s, >= 0; a bad value draws nothing)."""
        self.current_a, self.voltage_v = self._terminal(self.power_w(thrust_n))
        if not (math.isfinite(dt_s) and dt_s > 0):
            return
        mah = self.current_a * dt_s / 3.6
        self.consumed_mah = min(self.config.capacity_mah, self.consumed_mah + mah)
        self.drawn_mah += mah
        self.energy_j += self.current_a * self.voltage_v * dt_s

    @property
    def time_remaining_s(self) -> float:
        """At the current draw, until empty (inf while drawing nothing)."""
        left_mah = self.remaining * self.config.capacity_mah
        return left_mah * 3.6 / self.current_a if self.current_a > 0 else math.inf
