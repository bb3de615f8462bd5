"""The logged-drive CSV: the exchange format between simulator, CAN tools and scoring.

Header row, SI units, ISO 8855 signs. Required sensor columns:
``time`` [s], ``steering_wheel_angle`` [rad], ``yaw_rate`` [rad/s],
``lateral_acceleration`` [m/s^2], ``longitudinal_acceleration`` [m/s^2],
``vehicle_speed`` [m/s]. Optional reference columns: ``lateral_velocity``
[m/s], ``body_slip_angle`` [rad], ``rear_slip_angle`` [rad], ``bank_angle``
[rad]. Any other column is kept in :attr:`Drive.extra` and otherwise ignored.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from smo_can.errors import DriveFormatError
from smo_can.estimate import SensorSample

FloatArray = npt.NDArray[np.float64]

SENSOR_COLUMNS = (
    "time",
    "steering_wheel_angle",
    "yaw_rate",
    "lateral_acceleration",
    "longitudinal_acceleration",
    "vehicle_speed",
)
REFERENCE_COLUMNS = ("lateral_velocity", "body_slip_angle", "rear_slip_angle", "bank_angle")
COLUMN_UNITS = {
    "time": "s",
    "steering_wheel_angle": "rad",
    "yaw_rate": "rad/s",
    "lateral_acceleration": "m/s^2",
    "longitudinal_acceleration": "m/s^2",
    "vehicle_speed": "m/s",
    "lateral_velocity": "m/s",
    "body_slip_angle": "rad",
    "rear_slip_angle": "rad",
    "bank_angle": "rad",
}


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

    def rows(self, selection: slice | npt.NDArray[np.bool_]) -> Drive:
        """The drive's rows picked by a slice or boolean mask, every column alike."""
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


def read_drive_csv(path: str | Path) -> Drive:
    """Read a logged-drive CSV, naming row and column of any bad cell."""
    path = Path(path)
    try:
        handle = path.open(newline="", encoding="utf-8")
    except FileNotFoundError:
        raise DriveFormatError(f"{path}: drive file not found") from None
    except OSError as exc:
        raise DriveFormatError(f"{path}: cannot read drive file: {exc.strerror}") from None
    with handle:
        reader = csv.reader(handle)
        try:
            header = [name.strip() for name in next(reader)]
        except StopIteration:
            raise DriveFormatError(f"{path}: empty file, expected a header row") from None
        missing = [name for name in SENSOR_COLUMNS if name not in header]
        if missing:
            raise DriveFormatError(
                f"{path}: missing required column(s) {', '.join(missing)}; "
                f"header has: {', '.join(header)}"
            )
        rows: list[list[float]] = []
        for line_number, row in enumerate(reader, start=2):
            if not row or all(not cell.strip() for cell in row):
                continue
            if len(row) != len(header):
                raise DriveFormatError(
                    f"{path}: row {line_number}: {len(row)} cells, header has {len(header)}"
                )
            values = []
            for name, cell in zip(header, row, strict=True):
                try:
                    value = float(cell)
                except ValueError:
                    if name not in SENSOR_COLUMNS and (
                        name not in REFERENCE_COLUMNS or not cell.strip()
                    ):
                        # a gap in a reference (no reference here) or any cell of a
                        # column smo-can does not read (a label, a status text)
                        values.append(math.nan)
                        continue
                    raise DriveFormatError(
                        f"{path}: row {line_number}, column {name}: {cell!r} is not a number "
                        f"(expected {COLUMN_UNITS.get(name, 'a number')})"
                    ) from None
                if math.isnan(value) and name in SENSOR_COLUMNS:
                    raise DriveFormatError(
                        f"{path}: row {line_number}, column {name}: NaN is not a sensor value"
                    )
                values.append(value)
            rows.append(values)
    if not rows:
        raise DriveFormatError(f"{path}: no data rows after the header")
    data = np.asarray(rows, dtype=np.float64)
    columns = {name: data[:, i] for i, name in enumerate(header)}
    time = columns["time"]
    steps = np.diff(time)
    if steps.size and not np.all(steps >= 0.0):  # a repeated time is a row of no duration
        bad = int(np.argmax(steps < 0.0))
        raise DriveFormatError(
            f"{path}: row {bad + 3}, column time: {float(time[bad + 1])!r} s goes back in time "
            f"(previous row has {float(time[bad])!r} s)"
        )
    if not np.all(np.isfinite(time)):
        bad = int(np.argmax(~np.isfinite(time)))
        raise DriveFormatError(f"{path}: row {bad + 2}, column time: {float(time[bad])!r} is not "
                               f"a finite time in s")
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
    """Write a drive as CSV (sensor columns, then reference, then extra columns)."""
    names = list(SENSOR_COLUMNS) + list(drive.reference)
    if include_extra:
        names += list(drive.extra)
    data = np.column_stack([drive.column(name) for name in names])
    with Path(path).open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(names)
        for row in data.tolist():
            writer.writerow([repr(value) for value in row])
