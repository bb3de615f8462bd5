"""The estimate CSV: what ``smo-can estimate``, ``replay`` and ``log2csv --estimates`` write
(SI units), and what ``smo-can score`` reads back."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from smo_can.errors import DriveFormatError
from smo_can.estimation.roles import ESTIMATE_ROLES
from smo_can.io.drive_csv import REFERENCE_COLUMNS, FloatArray

TRACE_COLUMNS = ESTIMATE_ROLES
"""The trace's columns: every estimated quantity (:data:`~smo_can.estimation.roles.ESTIMATE_ROLES`)."""


@dataclass
class EstimateTrace:
    """Estimator outputs per drive row: columns as in :data:`TRACE_COLUMNS`, plus validity."""

    time: FloatArray
    columns: dict[str, FloatArray]
    valid: FloatArray
    probed: dict[str, FloatArray] = field(default_factory=dict)
    """What :func:`~smo_can.scoring.evaluate.run_estimator`'s ``probes`` read after each step,
    by their names (an estimator's internal state for a diagnosis; never written to a CSV)."""


ESTIMATE_COLUMNS = (
    "time",
    "lateral_velocity",
    "body_slip_angle",
    "rear_slip_angle",
    "front_cornering_stiffness",
    "rear_cornering_stiffness",
    "lateral_acceleration_bias",
    "valid",
    "rear_slip_angle_bound",
    "body_slip_angle_bound",
    "road_friction",
    "friction_utilization",
)
"""Columns in order: s, m/s, rad, rad, N/rad, N/rad, m/s^2, 0/1, then rad, rad, -, - (the
95% bounds of rear and body slip, road friction, friction utilization; after ``valid`` so
that the earlier columns keep their places). A NaN estimate is written ``nan`` (as every
estimate column; empty cells are the reference's gaps), e.g. road_friction whenever it is not
identifiable; both read back as NaN."""

EXTRA_ESTIMATE_COLUMNS = ("front_slip_angle", "virtual_lateral_velocity", "bank_angle")
"""Further columns with ``all_columns``: rad, m/s, rad."""

REFERENCE_PREFIX = "reference_"
"""Reference columns in an estimate CSV (``log2csv --estimates``) are named
``reference_<role>`` (``reference_rear_slip_angle`` ...): SI, empty where absent or stale."""


SPEED_COLUMN = "vehicle_speed"
"""The measured speed [m/s] beside the reference columns (so that ``smo-can score`` leaves
out the rows below the scoring speed, as estimate and replay do)."""


CSV_LINE_END = "\r\n"
"""The estimate CSV's line ending (that of :func:`csv.writer`, which wrote it first)."""


def estimate_header(*, all_columns: bool = False, reference: Iterable[str] = (),
                    speed: bool = False) -> list[str]:
    """The estimate CSV's header: :data:`ESTIMATE_COLUMNS` (with ``all_columns`` also
    :data:`EXTRA_ESTIMATE_COLUMNS`), ``reference_<role>`` per reference role, then with
    ``speed`` :data:`SPEED_COLUMN`."""
    names = list(ESTIMATE_COLUMNS) + (list(EXTRA_ESTIMATE_COLUMNS) if all_columns else [])
    return (names + [REFERENCE_PREFIX + role for role in reference]
            + ([SPEED_COLUMN] if speed else []))


def estimate_header_line(*, all_columns: bool = False, reference: Iterable[str] = (),
                         speed: bool = False) -> str:
    """:func:`estimate_header` as the CSV's first line (its names need no quoting)."""
    return ",".join(estimate_header(all_columns=all_columns, reference=reference,
                                    speed=speed)) + CSV_LINE_END


def _cells(column: FloatArray, text: Callable[[float], str]) -> list[str]:
    """``text`` of each value of ``column``; a value with the bits of the one before it
    takes its text (estimates held over ticks are formatted once)."""
    values = np.ascontiguousarray(column, dtype=np.float64)
    if not len(values):
        return []
    bits = values.view(np.uint64)
    starts = np.flatnonzero(np.concatenate(([True], bits[1:] != bits[:-1])))
    texts = list(map(text, values[starts].tolist()))
    if len(starts) == len(values):
        return texts
    return list(np.repeat(np.array(texts, dtype=object), np.diff(starts, append=len(values))))


def _valid_text(value: float) -> str:
    return str(int(value))


def _gap_text(value: float) -> str:
    return "" if value != value else repr(value)


CHUNK_ROWS = 512
"""Rows formatted at a time (what the formatting holds besides its text)."""


def estimate_row_chunks(trace: EstimateTrace, *, all_columns: bool = False,
                        reference: dict[str, FloatArray] | None = None,
                        speed: FloatArray | None = None) -> Iterator[str]:
    """A trace's rows (no header) as CSV text, :data:`CHUNK_ROWS` rows a piece, in the
    columns of :func:`estimate_header` with the same options: ``repr`` of each estimate
    (``nan`` when NaN), ``valid`` as 1/0, empty reference and speed cells where NaN; each
    line ends in :data:`CSV_LINE_END`; no cell needs quoting. A trace formatted in
    consecutive blocks gives the text of the whole trace. Formatted a column at a time: a
    value repeated from the row before is formatted once."""
    names = list(ESTIMATE_COLUMNS) + (list(EXTRA_ESTIMATE_COLUMNS) if all_columns else [])
    data = [(trace.time, repr)] + [
        (trace.valid, _valid_text) if name == "valid" else (trace.columns[name], repr)
        for name in names[1:]
    ] + [(column, _gap_text)
         for column in [*(reference or {}).values(), *([] if speed is None else [speed])]]
    for start in range(0, len(trace.time), CHUNK_ROWS):
        columns = [_cells(column[start:start + CHUNK_ROWS], text) for column, text in data]
        yield CSV_LINE_END.join(map(",".join, zip(*columns, strict=True))) + CSV_LINE_END


def estimate_rows_text(trace: EstimateTrace, *, all_columns: bool = False,
                       reference: dict[str, FloatArray] | None = None,
                       speed: FloatArray | None = None) -> str:
    """:func:`estimate_row_chunks` as one text."""
    return "".join(estimate_row_chunks(trace, all_columns=all_columns, reference=reference,
                                       speed=speed))


def write_estimate_csv(trace: EstimateTrace, path: str | Path, *, all_columns: bool = False,
                       reference: dict[str, FloatArray] | None = None,
                       speed: FloatArray | None = None) -> None:
    """Write a trace as the estimate CSV (with ``reference``: its columns after the estimates,
    as ``reference_<role>``, empty cells where NaN; with ``speed``: ``vehicle_speed``)."""
    reference = dict(reference or {})
    with Path(path).open("w", newline="", encoding="utf-8") as handle:
        handle.write(estimate_header_line(all_columns=all_columns, reference=reference,
                                          speed=speed is not None))
        handle.writelines(estimate_row_chunks(trace, all_columns=all_columns,
                                              reference=reference, speed=speed))


def read_estimate_csv(path: str | Path
                      ) -> tuple[EstimateTrace, dict[str, FloatArray], FloatArray | None]:
    """An estimate CSV as (trace, reference columns by role, vehicle_speed or None); estimate
    columns it lacks are NaN.

    Needs ``time``, ``rear_slip_angle`` or ``body_slip_angle``, and ``valid`` (1/0); an
    error names row and column of a bad cell."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise DriveFormatError(f"{path}: estimate file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DriveFormatError(f"{path}: cannot read estimate CSV: {exc}") from None
    rows = list(csv.reader(io.StringIO(text, newline="")))
    if not rows:
        raise DriveFormatError(f"{path}: empty file, expected a header row")
    header = [name.strip() for name in rows[0]]
    missing = [name for name in ("time", "valid") if name not in header]
    if missing or not {"rear_slip_angle", "body_slip_angle"} & set(header):
        raise DriveFormatError(
            f"{path}: not an estimate CSV: needs time, valid and rear_slip_angle or "
            f"body_slip_angle; header has: {', '.join(header)}")
    values: list[list[float]] = []
    for number, row in enumerate(rows[1:], start=2):
        if not row or all(not cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise DriveFormatError(f"{path}: row {number}: {len(row)} cells, header has "
                                   f"{len(header)}")
        parsed = []
        for name, cell in zip(header, row, strict=True):
            try:
                parsed.append(float(cell) if cell.strip() else math.nan)
            except ValueError:
                raise DriveFormatError(f"{path}: row {number}, column {name}: {cell!r} is not "
                                       "a number") from None
        values.append(parsed)
    if not values:
        raise DriveFormatError(f"{path}: no data rows after the header")
    table = np.asarray(values, dtype=np.float64)
    column = {name: table[:, i] for i, name in enumerate(header)}
    time = column["time"]
    if not np.all(np.isfinite(time)) or np.any(np.diff(time) < 0.0):
        raise DriveFormatError(f"{path}: column time must be finite and never go back")
    nan = np.full(len(time), np.nan)
    trace = EstimateTrace(time, {name: column.get(name, nan) for name in TRACE_COLUMNS},
                          np.nan_to_num(column["valid"], nan=0.0))
    reference = {role: column[REFERENCE_PREFIX + role] for role in REFERENCE_COLUMNS
                 if REFERENCE_PREFIX + role in column}
    return trace, reference, column.get(SPEED_COLUMN)
