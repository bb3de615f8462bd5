"""The logged-drive CSV: the exchange format between simulator, CAN tools and scoring.

Header row, SI units, ISO 8855 signs. Required sensor columns:
``time`` [s], ``steering_wheel_angle`` [rad], ``yaw_rate`` [rad/s],
``lateral_acceleration`` [m/s^2], ``longitudinal_acceleration`` [m/s^2],
``vehicle_speed`` [m/s]. Optional reference columns: ``lateral_velocity``
[m/s], ``body_slip_angle`` [rad], ``rear_slip_angle`` [rad], ``bank_angle``
[rad]. Any other column is kept in :attr:`Drive.extra` and otherwise ignored.

The file must be UTF-8 (a byte order mark is accepted); every column name must
be unique; the sensor and reference cells must be plain numbers (``1_000`` is
refused) within the physical ranges of :data:`COLUMN_RANGES`.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from smo_can.errors import DriveFormatError
from smo_can.estimation.records import SensorSample
from smo_can.estimation.roles import REFERENCE_ROLES, ROLE_UNITS, SENSOR_ROLES
from smo_can.io.files import output_path

FloatArray = npt.NDArray[np.float64]

SENSOR_COLUMNS = ("time", *SENSOR_ROLES)
REFERENCE_COLUMNS = REFERENCE_ROLES
COLUMN_UNITS = {"time": "s", **{name: ROLE_UNITS[name] for name in SENSOR_ROLES + REFERENCE_ROLES}}
TIME_LIMIT = 1e10
"""Largest |time| [s] of a drive row or a log frame (Unix time is about 1.7e9 s)."""
COLUMN_RANGES = {
    "time": (-TIME_LIMIT, TIME_LIMIT),
    "steering_wheel_angle": (-25.0, 25.0),      # 4 turns of the wheel
    "yaw_rate": (-10.0, 10.0),                  # 573 deg/s: a spin
    "lateral_acceleration": (-50.0, 50.0),      # 5 g
    "longitudinal_acceleration": (-50.0, 50.0),
    "vehicle_speed": (-150.0, 150.0),           # 540 km/h (negative: reversing)
    "lateral_velocity": (-50.0, 50.0),
    "body_slip_angle": (-math.pi, math.pi),
    "rear_slip_angle": (-math.pi, math.pi),
    "bank_angle": (-0.5 * math.pi, 0.5 * math.pi),
}
"""Physical range (inclusive, SI) of each sensor and reference column; outside it a cell
is refused (it is a unit mix-up or a corrupt file, not a measurement)."""


@dataclass
class Drive:
    """A logged drive: sensor columns, optional reference and extra columns."""

    time: FloatArray
    steering_wheel_angle: FloatArray
    yaw_rate: FloatArray
    lateral_acceleration: FloatArray
    longitudinal_acceleration: FloatArray
    vehicle_speed: FloatArray
    reference: dict[str, FloatArray] = field(default_factory=dict)
    """Reference columns present in the drive (a subset of REFERENCE_COLUMNS)."""
    extra: dict[str, FloatArray] = field(default_factory=dict)
    """Any further numeric columns (e.g. simulator ground truth)."""
    name: str = "drive"

    def __len__(self) -> int:
        return len(self.time)

    def samples(self) -> Iterator[tuple[float, SensorSample]]:
        """Yield (time [s], sample) per row."""
        columns = zip(
            self.time.tolist(),
            self.steering_wheel_angle.tolist(),
            self.yaw_rate.tolist(),
            self.lateral_acceleration.tolist(),
            self.longitudinal_acceleration.tolist(),
            self.vehicle_speed.tolist(),
            strict=True,
        )
        for t, swa, r, ay, ax, u in columns:
            yield t, SensorSample(swa, r, ay, ax, u)

    def rows(self, selection: slice | npt.NDArray[np.bool_] | npt.NDArray[np.intp]) -> Drive:
        """The drive's rows picked by a slice, a boolean mask or row indices, every column
        alike."""
        return Drive(
            self.time[selection], self.steering_wheel_angle[selection], self.yaw_rate[selection],
            self.lateral_acceleration[selection], self.longitudinal_acceleration[selection],
            self.vehicle_speed[selection],
            reference={k: v[selection] for k, v in self.reference.items()},
            extra={k: v[selection] for k, v in self.extra.items()}, name=self.name,
        )

    def column(self, name: str) -> FloatArray:
        """Any column by name (sensor, reference or extra)."""
        if name in SENSOR_COLUMNS:
            value: FloatArray = getattr(self, name)
            return value
        if name in self.reference:
            return self.reference[name]
        if name in self.extra:
            return self.extra[name]
        raise KeyError(name)


def _text(path: Path) -> str:
    """The file as text: UTF-8, with or without a byte order mark."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise DriveFormatError(f"{path}: drive file not found") from None
    except OSError as exc:
        raise DriveFormatError(f"{path}: cannot read drive file: {exc.strerror}") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        column = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise DriveFormatError(
            f"{path}: line {line}, character {column}: byte {data[exc.start]:#04x} is not "
            "UTF-8; a drive CSV must be UTF-8 text"
        ) from None


def _header(path: Path, reader: Iterator[list[str]]) -> list[str]:
    """The header row's column names, each unique, the sensor columns among them."""
    try:
        header = [name.strip() for name in next(reader)]
    except StopIteration:
        raise DriveFormatError(f"{path}: empty file, expected a header row") from None
    except csv.Error as exc:
        raise DriveFormatError(f"{path}: row 1: not CSV: {exc}") from None
    seen: dict[str, int] = {}
    for position, name in enumerate(header, start=1):
        if name in seen:
            raise DriveFormatError(
                f"{path}: column {name!r} is given twice (columns {seen[name]} and {position}); "
                "every column name must be unique"
            )
        seen[name] = position
    missing = [name for name in SENSOR_COLUMNS if name not in header]
    if missing:
        raise DriveFormatError(
            f"{path}: missing required column(s) {', '.join(missing)}; "
            f"header has: {', '.join(header)}"
        )
    return header


def _cell(path: Path, line_number: int, name: str, cell: str) -> float:
    """One cell's value: a sensor cell must be a plain number, not NaN (the ranges come later);
    a reference gap (empty) and any cell of a column smo-can does not read may be text: NaN."""
    try:
        value = float(cell)
        if "_" in cell:
            raise ValueError(cell)
    except ValueError:
        if name not in SENSOR_COLUMNS and (name not in REFERENCE_COLUMNS or not cell.strip()):
            # a gap in a reference (no reference here) or any cell of a
            # column smo-can does not read (a label, a status text)
            return math.nan
        raise DriveFormatError(
            f"{path}: row {line_number}, column {name}: {cell!r} is not a number "
            f"(expected a plain decimal number in "
            f"{COLUMN_UNITS.get(name, 'any unit')})"
        ) from None
    if math.isnan(value) and name in SENSOR_COLUMNS:
        raise DriveFormatError(
            f"{path}: row {line_number}, column {name}: NaN is not a sensor value"
        )
    return value


def _rows(path: Path, reader: Iterator[list[str]],
          header: list[str]) -> tuple[list[list[float]], list[int]]:
    """The data rows' values and their line numbers (blank rows skipped)."""
    rows: list[list[float]] = []
    lines: list[int] = []
    line_number = 1
    try:
        for line_number, row in enumerate(reader, start=2):
            if not row or all(not cell.strip() for cell in row):
                continue
            if len(row) != len(header):
                raise DriveFormatError(
                    f"{path}: row {line_number}: {len(row)} cells, header has {len(header)}"
                )
            rows.append([_cell(path, line_number, name, cell)
                         for name, cell in zip(header, row, strict=True)])
            lines.append(line_number)
    except csv.Error as exc:
        raise DriveFormatError(f"{path}: row {line_number + 1}: not CSV: {exc}") from None
    if not rows:
        raise DriveFormatError(f"{path}: no data rows after the header")
    return rows, lines


def _check_columns(path: Path, columns: dict[str, FloatArray], lines: list[int]) -> None:
    """Time finite and never going back; every ranged column within its physical range."""
    time = columns["time"]
    steps = np.diff(time)
    if steps.size and not np.all(steps >= 0.0):  # a repeated time is a row of no duration
        bad = int(np.argmax(steps < 0.0))
        raise DriveFormatError(
            f"{path}: row {lines[bad + 1]}, column time: {float(time[bad + 1])!r} s goes back "
            f"in time (previous row has {float(time[bad])!r} s)"
        )
    if not np.all(np.isfinite(time)):
        bad = int(np.argmax(~np.isfinite(time)))
        raise DriveFormatError(f"{path}: row {lines[bad]}, column time: {float(time[bad])!r} is "
                               f"not a finite time in s")
    for name, (low, high) in COLUMN_RANGES.items():
        if name not in columns:
            continue
        column = columns[name]
        outside = (column < low) | (column > high)  # NaN (a reference gap) is neither
        if outside.any():
            bad = int(np.argmax(outside))
            raise DriveFormatError(
                f"{path}: row {lines[bad]}, column {name}: {float(column[bad])!r} is outside the "
                f"physical range {low:g} to {high:g} {COLUMN_UNITS[name]}"
            )


def read_drive_csv(path: str | Path) -> Drive:
    """Read a logged-drive CSV, naming row and column of any bad cell."""
    path = Path(path)
    reader = csv.reader(io.StringIO(_text(path), newline=""))
    header = _header(path, reader)
    rows, lines = _rows(path, reader, header)
    data = np.asarray(rows, dtype=np.float64)
    columns = {name: data[:, i] for i, name in enumerate(header)}
    _check_columns(path, columns, lines)
    return Drive(
        time=columns["time"],
        steering_wheel_angle=columns["steering_wheel_angle"],
        yaw_rate=columns["yaw_rate"],
        lateral_acceleration=columns["lateral_acceleration"],
        longitudinal_acceleration=columns["longitudinal_acceleration"],
        vehicle_speed=columns["vehicle_speed"],
        reference={name: columns[name] for name in REFERENCE_COLUMNS if name in columns},
        extra={
            name: values
            for name, values in columns.items()
            if name not in SENSOR_COLUMNS and name not in REFERENCE_COLUMNS
        },
        name=path.stem,
    )


def write_drive_csv(drive: Drive, path: str | Path, *, include_extra: bool = True) -> None:
    """Write a drive as CSV (sensor columns, then reference, then extra columns), atomically
    (a temporary file beside it, then renamed; a FIFO or a device written through:
    :func:`smo_can.io.files.output_path`). A NaN reference or extra cell is written
    empty (a gap: not scored, read back as NaN)."""
    names = list(SENSOR_COLUMNS) + list(drive.reference)
    if include_extra:
        names += list(drive.extra)
    data = np.column_stack([drive.column(name) for name in names])
    with output_path(path) as temporary, temporary.open("w", newline="",
                                                        encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(names)
        sensors = len(SENSOR_COLUMNS)
        for row in data.tolist():
            writer.writerow([repr(value) for value in row[:sensors]]
                            + ["" if value != value else repr(value) for value in row[sensors:]])
