"""The estimate CSV formatted a block at a time: the text a csv.writer with repr of every
cell gives (the format the file has always had)."""

from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest

from smo_can.io.estimate_csv import (
    ESTIMATE_COLUMNS,
    EXTRA_ESTIMATE_COLUMNS,
    TRACE_COLUMNS,
    EstimateTrace,
    estimate_header,
    estimate_header_line,
    estimate_rows_text,
)

SPECIAL = [0.0, -0.0, math.nan, math.inf, -math.inf, 1e-300, 5e-324, 1.7976931348623157e308,
           0.1, 1e16, 123456789.125, -2.5e-05]


def _oracle(trace: EstimateTrace, *, all_columns: bool = False,
            reference: dict[str, np.ndarray] | None = None,
            speed: np.ndarray | None = None) -> str:
    """The rows as the csv module writes repr's cells (valid as 1/0, empty where a
    reference or the speed is NaN)."""
    out = io.StringIO(newline="")
    writer = csv.writer(out)
    names = list(ESTIMATE_COLUMNS) + (list(EXTRA_ESTIMATE_COLUMNS) if all_columns else [])
    data = [trace.time] + [trace.valid if n == "valid" else trace.columns[n] for n in names[1:]]
    data += list((reference or {}).values()) + ([] if speed is None else [speed])
    valid = names.index("valid")
    for row in np.column_stack(data).tolist():
        cells = [repr(v) for v in row[:len(names)]]
        cells[valid] = str(int(row[valid]))
        cells += ["" if v != v else repr(v) for v in row[len(names):]]
        writer.writerow(cells)
    return out.getvalue()


def _trace(rows: int, seed: int) -> EstimateTrace:
    rng = np.random.default_rng(seed)
    def column() -> np.ndarray:
        values = rng.normal(size=rows) * 10.0 ** rng.integers(-12, 12, size=rows)
        special = rng.random(rows) < 0.2
        values[special] = rng.choice(SPECIAL, size=int(special.sum()))
        return values
    def held() -> np.ndarray:  # runs of one value, as estimates held over ticks
        values = column()
        return values[np.sort(rng.integers(0, rows, size=rows))]
    time = np.cumsum(rng.random(rows))
    columns = {name: held() if k % 2 else column() for k, name in enumerate(TRACE_COLUMNS)}
    columns["bank_angle"][:20] = np.tile([0.0, -0.0, 0.0, 0.0, -0.0], 4)  # equal, not alike
    return EstimateTrace(time, columns, rng.integers(0, 2, size=rows).astype(np.float64))


@pytest.mark.parametrize("all_columns", [False, True])
@pytest.mark.parametrize("extra", [False, True])
def test_the_rows_are_the_csv_writers_text(all_columns: bool, extra: bool) -> None:
    trace = _trace(500, seed=int(all_columns) + 2 * int(extra))
    reference = ({"rear_slip_angle": trace.columns["bank_angle"],
                  "body_slip_angle": trace.columns["road_friction"]} if extra else None)
    speed = trace.columns["lateral_velocity"] if extra else None
    assert estimate_rows_text(trace, all_columns=all_columns, reference=reference,
                              speed=speed) == _oracle(trace, all_columns=all_columns,
                                                      reference=reference, speed=speed)


def test_blocks_join_to_the_whole_and_an_empty_trace_is_empty() -> None:
    trace = _trace(100, seed=7)
    def part(a: int, b: int) -> EstimateTrace:
        return EstimateTrace(trace.time[a:b], {k: v[a:b] for k, v in trace.columns.items()},
                             trace.valid[a:b])
    assert estimate_rows_text(part(0, 40)) + estimate_rows_text(part(40, 100)) == (
        estimate_rows_text(trace))
    assert estimate_rows_text(part(0, 0)) == ""


def test_the_header_line_is_the_csv_writers() -> None:
    out = io.StringIO(newline="")
    header = estimate_header(all_columns=True, reference=["rear_slip_angle"], speed=True)
    csv.writer(out).writerow(header)
    assert estimate_header_line(all_columns=True, reference=["rear_slip_angle"],
                                speed=True) == out.getvalue()
