"""Trace tables as CSV: ``fly_trace.csv`` (the companion's columns) and the SITL ``trace.csv``
(the vehicle's truth joined with them), written and read by one pair of functions.

A table is a dict of equal-length float arrays by column name. In the file, non-finite
values are empty cells; ``phase`` and ``reason`` (codes in the arrays) are written as their
names; ``seq``, ``valid``, ``active``, ``sent`` and ``armed`` as whole numbers. ``read_csv``
gives back the arrays ``write_csv`` was given.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from avdm_uav.flightloop import PHASE_CODES, PHASES, REASON_CODES, REASONS

INTEGER_COLUMNS = frozenset({"seq", "valid", "active", "sent", "armed"})
PHASE_BY_NAME = {str(p): code for p, code in PHASE_CODES.items()}


def _cell(name: str, v: float) -> str | int:
    if not math.isfinite(v):
        return ""
    if name == "phase":
        return str(PHASES.get(int(v), ""))
    if name == "reason":
        return REASONS.get(int(v)) or ""
    if name in INTEGER_COLUMNS:
        return int(v)
    return f"{v:.9g}"


def _value(name: str, text: str) -> float:
    if name == "phase":
        return float(PHASE_BY_NAME[text]) if text else math.nan
    if name == "reason":
        return float(REASON_CODES.get(text or None, 0))
    return float(text) if text != "" else math.nan


def write_csv(path: Path, table: dict[str, np.ndarray]) -> None:
    names = list(table)
    cols = [table[k] for k in names]
    n = len(cols[0]) if cols else 0
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for i in range(n):
            w.writerow([_cell(name, float(col[i])) for name, col in zip(names, cols, strict=True)])


def read_csv(path: Path) -> dict[str, np.ndarray]:
    with path.open(newline="") as fh:
        reader = csv.reader(fh)
        names = next(reader, [])
        rows = list(reader)
    return {name: np.array([_value(name, r[j]) for r in rows], dtype=np.float64) for j, name in enumerate(names)}
