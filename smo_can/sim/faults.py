"""Input faults injected into a drive: spikes, frozen, drifting and late sensors, dropped frames.

Pure functions: each returns a new :class:`~smo_can.io.drive_csv.Drive` (every column copied)
and never changes its input. Units are SI like the drive's: times and durations in s,
values in the column's unit (rad, rad/s, m/s^2, m/s; see ``smo_can.io.drive_csv.COLUMN_UNITS``).
A fault covers the rows from the one nearest ``start`` on, as many as ``duration`` spans
at the drive's row period (see :func:`fault_window`); a start outside the drive is an
error (a fault that does nothing is a mistake in the test).
Reference and extra columns are left as they were: the truth does not spike.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from smo_can.io.drive_csv import SENSOR_COLUMNS, Drive

SPIKE_COLUMNS = tuple(name for name in SENSOR_COLUMNS if name != "time")
"""Sensor columns a spike or a frozen value can hit."""


def copy_drive(drive: Drive) -> Drive:
    """A deep copy of a drive (every column its own array)."""
    return Drive(
        time=np.array(drive.time, dtype=np.float64),
        steering_wheel_angle=np.array(drive.steering_wheel_angle, dtype=np.float64),
        yaw_rate=np.array(drive.yaw_rate, dtype=np.float64),
        lateral_acceleration=np.array(drive.lateral_acceleration, dtype=np.float64),
        longitudinal_acceleration=np.array(drive.longitudinal_acceleration, dtype=np.float64),
        vehicle_speed=np.array(drive.vehicle_speed, dtype=np.float64),
        reference={k: np.array(v, dtype=np.float64) for k, v in drive.reference.items()},
        extra={k: np.array(v, dtype=np.float64) for k, v in drive.extra.items()},
        name=drive.name,
    )


def fault_window(drive: Drive, start: float, duration: float) -> npt.NDArray[np.bool_]:
    """The rows of a fault: from the row nearest ``start`` [s] on, as many as ``duration``
    [s] spans at the drive's median row period (at least one): 30 ms is 3 rows at 100 Hz
    whatever the timestamps' jitter. ValueError if ``start`` lies outside the drive."""
    if not duration > 0.0:
        raise ValueError(f"fault duration must be > 0 s, got {duration!r}")
    time = drive.time
    period = float(np.median(np.diff(time))) if len(time) > 1 else 0.0
    first = int(np.searchsorted(time, start - 0.5 * period))
    if len(time) == 0 or first >= len(time) or start < float(time[0]) - period:
        raise ValueError(f"no row of drive {drive.name!r} at the fault's start {start:g} s")
    rows = max(1, round(duration / period)) if period > 0.0 else 1
    window = np.zeros(len(time), dtype=bool)
    window[first:first + rows] = True
    return window


def _check_column(column: str) -> None:
    if column not in SPIKE_COLUMNS:
        raise ValueError(f"unknown sensor column {column!r}; expected one of: "
                         f"{', '.join(SPIKE_COLUMNS)}")


def with_spike(drive: Drive, column: str, start: float, duration: float, value: float) -> Drive:
    """The drive with sensor ``column`` reading ``value`` (its unit) from ``start`` [s] for
    ``duration`` [s]: e.g. ``vehicle_speed`` 110 m/s for 0.03 s (3 rows at 100 Hz), as a
    corrupted frame with a valid checksum would deliver."""
    _check_column(column)
    window = fault_window(drive, start, duration)
    out = copy_drive(drive)
    getattr(out, column)[window] = value
    return out


def with_frozen(drive: Drive, column: str, start: float, duration: float) -> Drive:
    """The drive with sensor ``column`` holding the value of the last row before ``start``
    [s] (the first row's if there is none) for ``duration`` [s]: a sensor whose frames
    keep coming with a stale value."""
    _check_column(column)
    window = fault_window(drive, start, duration)
    out = copy_drive(drive)
    values = getattr(out, column)
    first = int(np.argmax(window))
    values[window] = values[max(0, first - 1)]
    return out


def with_drift(drive: Drive, column: str, start: float, duration: float, offset: float) -> Drive:
    """The drive with sensor ``column`` drifting: an offset growing linearly from 0 at
    ``start`` [s] to ``offset`` [the column's unit] ``duration`` [s] later, held after (a
    yaw-rate sensor whose zero walks with its temperature)."""
    _check_column(column)
    window = fault_window(drive, start, duration)
    out = copy_drive(drive)
    first = int(np.argmax(window))
    time = drive.time
    share = np.clip((time - time[first]) / duration, 0.0, 1.0)
    share[:first] = 0.0
    setattr(out, column, getattr(drive, column) + offset * share)
    return out


def with_delay(drive: Drive, column: str, delay: float) -> Drive:
    """The drive with sensor ``column`` reading ``delay`` [s] late, linearly interpolated
    between rows (its first value before the drive's start + delay): a sensor behind the
    others, as a second cluster or frames of another phase deliver. ValueError unless
    0 < delay < the drive's length."""
    _check_column(column)
    time = drive.time
    if not 0.0 < delay < float(time[-1] - time[0]):
        raise ValueError(f"sensor delay must be > 0 s and shorter than drive {drive.name!r}, "
                         f"got {delay!r}")
    out = copy_drive(drive)
    setattr(out, column, np.interp(time - delay, time, getattr(drive, column)))
    return out


def with_dropout(drive: Drive, start: float, duration: float) -> Drive:
    """The drive without its rows from ``start`` [s] for ``duration`` [s]: a gap in time,
    as a logger or a bus losing frames (every column, reference and extra too)."""
    window = fault_window(drive, start, duration)
    return copy_drive(drive.rows(~window))
