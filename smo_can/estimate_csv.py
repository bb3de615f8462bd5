"""The estimate CSV: what ``smo-can estimate`` and ``smo-can replay`` write (SI units)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from smo_can.evaluate import EstimateTrace

ESTIMATE_COLUMNS = (
    "time",
    "lateral_velocity",
    "body_slip_angle",
    "rear_slip_angle",
    "front_cornering_stiffness",
    "rear_cornering_stiffness",
    "lateral_acceleration_bias",
    "valid",
)
"""Columns in order: s, m/s, rad, rad, N/rad, N/rad, m/s^2, 0/1."""

EXTRA_ESTIMATE_COLUMNS = ("front_slip_angle", "virtual_lateral_velocity", "bank_angle")
"""Further columns with ``all_columns``: rad, m/s, rad."""


def write_estimate_csv(trace: EstimateTrace, path: str | Path, *, all_columns: bool = False) -> None:
    """Write a trace as the estimate CSV."""
    names = list(ESTIMATE_COLUMNS) + (list(EXTRA_ESTIMATE_COLUMNS) if all_columns else [])
    data = [trace.time] + [
        trace.valid if name == "valid" else trace.columns[name] for name in names[1:]
    ]
    table = np.column_stack(data)
    with Path(path).open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(names)
        for row in table.tolist():
            cells = [repr(value) for value in row]
            cells[ESTIMATE_COLUMNS.index("valid")] = str(int(row[ESTIMATE_COLUMNS.index("valid")]))
            writer.writerow(cells)
