"""The simulated LiPo pack (``sim_bridge.battery``) against hand-worked values."""

from __future__ import annotations

import math

import pytest

from avdm_common.errors import ConfigError
from sim_bridge.battery import Battery, BatteryConfig, open_circuit_v

WEIGHT_N = 9.81


def test_that_the_open_circuit_voltage_runs_from_4_2_v_full_to_3_3_v_empty_and_interpolates() -> None:
    assert open_circuit_v(1.0) == pytest.approx(4.20) and open_circuit_v(0.0) == pytest.approx(3.30)
    assert open_circuit_v(0.55) == pytest.approx((3.84 + 3.87) / 2)
    assert open_circuit_v(1.5) == open_circuit_v(1.0) and open_circuit_v(-1.0) == open_circuit_v(0.0)


def test_that_the_current_delivers_the_power_at_the_sagged_terminal_voltage() -> None:
    b = Battery(BatteryConfig(), WEIGHT_N)
    b.draw(WEIGHT_N, 0.0)  # a hover: 120 W of rotors + 3 W
    assert b.voltage_v * b.current_a == pytest.approx(123.0)
    assert b.voltage_v == pytest.approx(16.8 - b.current_a * 0.04)  # E - I R, R = 4 x 10 mOhm
    b.draw(2 * WEIGHT_N, 0.0)
    assert b.voltage_v * b.current_a == pytest.approx(3.0 + 120.0 * 2**1.5)


def test_that_the_charge_is_counted_and_stops_at_empty() -> None:
    b = Battery(BatteryConfig(capacity_mah=1000.0, start_remaining=0.5), WEIGHT_N)
    b.draw(WEIGHT_N, 60.0)
    assert b.drawn_mah == pytest.approx(b.current_a * 60.0 / 3.6)
    assert b.remaining == pytest.approx(0.5 - b.drawn_mah / 1000.0)
    for _ in range(100):
        b.draw(WEIGHT_N, 60.0)
    assert b.remaining == 0.0 and b.voltage_v < 4 * 3.3  # empty, still sagging
    b.draw(math.nan, math.nan)  # bad input: the avionics' draw, nothing counted
    assert math.isfinite(b.voltage_v) and b.remaining == 0.0


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [({"cells": 0}, "cells"), ({"capacity_mah": -1.0}, "capacity_mah"), ({"hover_power_w": math.inf}, "hover_power_w"),
     ({"start_remaining": 1.2}, "start_remaining"), ({"cell_resistance_ohm": 0.0}, "cell_resistance_ohm")],
)  # fmt: skip
def test_that_a_bad_battery_config_names_the_key(kwargs: dict[str, float], key: str) -> None:
    with pytest.raises(ConfigError, match=rf"^{key}:"):
        BatteryConfig(**kwargs)  # type: ignore[arg-type]
