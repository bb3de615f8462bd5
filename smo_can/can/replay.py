"""Offline replay: a log through the tick code, as fast as the CPU allows.

Ticks run at the loop rate on the log's own timestamps: before a frame is
received, every tick whose time has come is run. What the decoder saw at
each tick is kept as a drive (sensor and reference columns), so a replay is
scored like any drive.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import can
import numpy as np

from smo_can.can.tick import TickProcessor
from smo_can.drive import REFERENCE_COLUMNS, Drive
from smo_can.evaluate import TRACE_COLUMNS, EstimateTrace


@dataclass
class ReplayResult:
    """Per tick: the decoded inputs (as a drive), the estimates, and every output frame."""

    drive: Drive
    trace: EstimateTrace
    output_frames: list[tuple[float, int, bytes]]
    """(tick time [s], arbitration ID, data) of every frame the ticks produced."""


def replay(
    messages: Iterable[can.Message],
    processor: TickProcessor,
    *,
    name: str = "replay",
    progress: Callable[[float], None] | None = None,
) -> ReplayResult:
    """Run ``processor`` over ``messages`` (in timestamp order) and collect the results."""
    period = processor.period
    decoder = processor.decoder
    times: list[float] = []
    sensors: list[tuple[float, float, float, float, float]] = []
    references: list[tuple[float, ...]] = []
    rows: list[tuple[float, ...]] = []
    valid: list[float] = []
    frames: list[tuple[float, int, bytes]] = []
    reference_roles = [role for role in REFERENCE_COLUMNS if role in decoder.roles]
    reference_indices = [decoder.roles.index(role) for role in reference_roles]
    cache = decoder.values
    decode = decoder.decode
    next_tick: float | None = None

    def run_tick(now: float) -> None:
        output = processor.tick(now)
        e = output.estimate
        s = decoder.sample() if output.input_fault else output.sample
        times.append(now)
        sensors.append((s.steering_wheel_angle, s.yaw_rate, s.lateral_acceleration,
                        s.longitudinal_acceleration, s.vehicle_speed))
        references.append(tuple([cache[i] for i in reference_indices]))
        rows.append((e.lateral_velocity, e.body_slip_angle, e.rear_slip_angle,
                     e.front_slip_angle, e.front_cornering_stiffness, e.rear_cornering_stiffness,
                     e.virtual_lateral_velocity, e.lateral_acceleration_bias, e.bank_angle))
        valid.append(1.0 if output.valid else 0.0)
        for arbitration_id, data in output.frames:
            frames.append((now, arbitration_id, data))

    for count, message in enumerate(messages, start=1):
        t = message.timestamp
        if next_tick is None:
            next_tick = t + period
        while next_tick <= t:
            run_tick(next_tick)
            next_tick += period
        if message.is_error_frame or message.is_remote_frame:
            processor.receive(message.arbitration_id, message.data, t,
                              is_error_frame=message.is_error_frame,
                              is_remote_frame=message.is_remote_frame)
        else:  # what receive() does for a data frame, without the call
            decode(message.arbitration_id, message.data, t)
        if progress is not None and count % 20000 == 0:
            progress(t)
    if next_tick is not None:
        run_tick(next_tick)
    n = len(times)
    sensor_array = np.asarray(sensors, dtype=np.float64).reshape(n, 5)
    reference_array = np.asarray(references, dtype=np.float64).reshape(n, len(reference_roles))
    row_array = np.asarray(rows, dtype=np.float64).reshape(n, len(TRACE_COLUMNS))
    time = np.asarray(times, dtype=np.float64)
    drive = Drive(
        time=time,
        steering_wheel_angle=sensor_array[:, 0],
        yaw_rate=sensor_array[:, 1],
        lateral_acceleration=sensor_array[:, 2],
        longitudinal_acceleration=sensor_array[:, 3],
        vehicle_speed=np.nan_to_num(sensor_array[:, 4], nan=0.0),
        reference={role: reference_array[:, i] for i, role in enumerate(reference_roles)
                   if not np.all(np.isnan(reference_array[:, i]))},
        name=name,
    )
    trace = EstimateTrace(
        time, {column: row_array[:, i] for i, column in enumerate(TRACE_COLUMNS)},
        np.asarray(valid, dtype=np.float64),
    )
    return ReplayResult(drive, trace, frames)


def first_complete_row(drive: Drive) -> int:
    """Index of the first row where every sensor column is finite (len(drive) if none)."""
    finite = (
        np.isfinite(drive.steering_wheel_angle) & np.isfinite(drive.yaw_rate)
        & np.isfinite(drive.lateral_acceleration) & np.isfinite(drive.longitudinal_acceleration)
    )
    indices = np.flatnonzero(finite)
    return int(indices[0]) if indices.size else len(drive)


