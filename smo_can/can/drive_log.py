"""Between drives and logs: a drive CSV as input frames (csv2log), output frames as estimates."""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

import can
import numpy as np
from cantools.database.can import Message

from smo_can.can.codec import available_values_decoder
from smo_can.can.config import CanConfig
from smo_can.can.e2e import frame_checksum
from smo_can.can.input_encoder import InputEncoder, role_values
from smo_can.can.schema import (
    CRC_SIGNAL,
    ESTIMATE_MESSAGE,
    ESTIMATE_SIGNALS,
    ESTIMATE_VALID,
    PARAMETER_SIGNALS,
    PARAMETERS_MESSAGE,
    TRUST_MESSAGE,
    TRUST_SIGNALS,
)
from smo_can.estimation.records import SensorSample
from smo_can.estimation.roles import REFERENCE_ROLES, ROLE_UNITS, SENSOR_ROLES, WHEEL_ROLES
from smo_can.io.drive_csv import Drive, FloatArray
from smo_can.io.estimate_csv import TRACE_COLUMNS, EstimateTrace

MAX_GAP = 10.0
"""A step between two drive rows beyond this [s] is a gap: no frames are sent in it."""


def drive_gaps(drive: Drive, max_gap: float = MAX_GAP) -> list[tuple[int, float, float]]:
    """(row index, time before, time after) of every step between rows beyond ``max_gap``."""
    steps = np.diff(drive.time)
    return [(int(i) + 1, float(drive.time[i]), float(drive.time[i + 1]))
            for i in np.flatnonzero(steps > max_gap)]


def output_extended_ids(config: CanConfig) -> frozenset[int]:
    """The ID numbers of the output messages that are 29-bit (an output frame is an
    (ID, data) pair: this says which to send as 29-bit; an input's ID number is no output's
    business, though it may equal one)."""
    return frozenset(m.frame_id for m in config.output_messages.values() if m.extended)


def reference_roles_to_send(drive: Drive, config: CanConfig) -> list[str]:
    """The mapped reference roles that csv2log can encode for ``drive``: every one when each is
    a column or can be marked not available (:meth:`InputEncoder.can_mark_absent`) and at
    least one is a column; else none."""
    encoder = InputEncoder(config)
    roles = list(config.references)
    present = [role for role in roles if role in drive.reference]
    if not present or not all(role in drive.reference or encoder.can_mark_absent(role)
                              for role in roles):
        return []
    return roles


def _send_rows(times: FloatArray, period: float, max_gap: float) -> Iterator[tuple[float, int]]:
    """(send time, row) of one message: at the rows' own times, one per period on average (a
    row within half a period of its due time is taken), and the latest row repeated at the period
    where rows are further apart than that (never across a gap beyond ``max_gap``)."""
    n = len(times)
    steps = np.diff(times)
    positive = steps[steps > 0.0]
    row_step = float(np.median(positive)) if positive.size else period
    tolerance = 0.5 * min(period, row_step)
    due = float(times[0])
    previous = -1
    for i in range(n):
        t = float(times[i])
        if i + 1 < n and times[i + 1] == t:
            continue  # rows of no duration: the last one of the same time is sent
        if previous >= 0:
            if t - float(times[previous]) > max_gap:
                due = t  # a gap: nothing is sent across it
            else:
                while due < t - tolerance:
                    yield due, previous
                    due += period
        if t >= due - tolerance:
            yield t, i
            # the next due time from this one's, not from the row's: a message of 12.5 ms on
            # rows of 10 ms goes out 10-10-20 ms apart, 12.5 ms on average, not on every row
            due = t + period if t - due > tolerance else due + period
        previous = i


def drive_frames(drive: Drive, config: CanConfig, *, references: bool = True,
                 max_gap: float = MAX_GAP, track_width: float = 0.0
                 ) -> Iterator[tuple[float, int, bytes, bool]]:
    """(time [s], ID, data, 29-bit) of every input (and reference) frame, in time order.
    Mapped wheel speeds are :func:`~smo_can.can.input_encoder.role_values`' with
    ``track_width`` [m] (0: all equal to the speed, a drive CSV having no wheel columns).

    Each message is sent at the rows' own times (the time a row was sampled, jitter
    included), at most once per cycle time (GenMsgCycleTime): a message slower than the
    rows takes every n-th row, and where rows are sparser than a message's cycle the latest
    row is repeated at the cycle time (sample and hold), with alive counters and checksums.
    So a replay at the loop rate steps on the rows the CSV holds. Reference frames carry
    the reference columns present; a mapped reference role that is not a column, or an
    empty (NaN) cell, is sent as the signal's NotAvailable value (see
    :func:`reference_roles_to_send`); a row without any reference value sends no reference
    frame (a dropout). Across a gap between rows longer than ``max_gap`` (see
    :func:`drive_gaps`) no frame is sent: the messages resume at the row after it, so the
    frame count follows the rows, not the times. Frames of different messages at one row are
    0.1 ms apart. Each frame carries its message's format (11/29-bit): a message is its
    frame identity, (ID, 29-bit flag), as the decoder has it.
    """
    encoder = InputEncoder(config)
    roles = reference_roles_to_send(drive, config) if references else []
    keys = encoder.frame_keys(references=bool(roles))
    sensor_keys = set(encoder.frame_keys(references=False))
    periods = encoder.periods()
    times = drive.time
    nan = math.nan
    columns = [drive.steering_wheel_angle.tolist(), drive.yaw_rate.tolist(),
               drive.lateral_acceleration.tolist(), drive.longitudinal_acceleration.tolist(),
               drive.vehicle_speed.tolist()]
    reference_columns = {role: drive.reference[role].tolist() if role in drive.reference else None
                         for role in roles}
    def stream(k: int, key: tuple[int, bool]) -> Iterator[tuple[float, int, tuple[int, bool], int]]:
        for t, row in _send_rows(times, periods[key], max_gap):
            yield t + 0.0001 * k, k, key, row

    streams = [stream(k, key) for k, key in enumerate(keys)]
    for t, _, key, row in heapq.merge(*streams):
        sample = SensorSample(*(column[row] for column in columns))
        reference = None
        if key not in sensor_keys:
            reference = {role: nan if column is None else column[row]
                         for role, column in reference_columns.items()}
            if all(value != value for value in reference.values()):
                continue  # no reference at this row: a dropout, no frame
        elif roles:
            reference = {role: nan if column is None else column[row]
                         for role, column in reference_columns.items()}
        yield t, key[0], encoder.encode(
            key, role_values(sample, reference, track_width=track_width)), key[1]


def frames_from_drive(drive: Drive, config: CanConfig, *, references: bool = True,
                      max_gap: float = MAX_GAP, track_width: float = 0.0
                      ) -> Iterator[tuple[float, int, bytes]]:
    """(time [s], ID, data) of :func:`drive_frames` without the 29-bit flag: for a caller
    that has the format elsewhere (the mapped messages' ID numbers are distinct, which the
    config's loader checks); one writing a log takes the flag of :func:`drive_frames`."""
    for t, frame_id, data, _ in drive_frames(drive, config, references=references,
                                             max_gap=max_gap, track_width=track_width):
        yield t, frame_id, data


@dataclass
class DecodedEstimates:
    """Estimates decoded from SMO_Estimate frames, with the parameters (SMO_Parameters) and
    the bounds and friction (SMO_Trust) of their tick (:func:`estimates_from_frames`)."""

    trace: EstimateTrace
    rejected: int
    """Output frames whose checksum or length was wrong."""


def _trust_decoder(message: Message) -> Callable[[bytes], tuple[float, ...]]:
    """SMO_Trust data -> its values in SI (TRUST_SIGNALS order), NaN where NotAvailable."""
    bus_values = available_values_decoder(message, tuple(s.name for s in TRUST_SIGNALS))
    to_si = tuple(s.to_si for s in TRUST_SIGNALS)

    def decode(data: bytes) -> tuple[float, ...]:
        return tuple(value * factor
                     for value, factor in zip(bus_values(data), to_si, strict=True))

    return decode


_PARAMETERS_AT = 1 + len(ESTIMATE_SIGNALS)
"""Where SMO_Parameters' values start in a row: time, SMO_Estimate's values, SMO_Parameters',
SMO_Trust's, then EstimateValid."""
_TRUST_AT = _PARAMETERS_AT + len(PARAMETER_SIGNALS)
_UNAVAILABLE = (math.nan,) * len(TRUST_SIGNALS)


class _TickRows:
    """A capture's estimate rows, assembled per tick (SI).

    A tick sends SMO_Estimate first, then SMO_Trust and SMO_Parameters when due, so a tick's
    frames are an SMO_Estimate frame and the output frames after it up to the next one (the
    estimate message's cadence; in a replay's log they share one timestamp, on a live bus they
    follow within the tick). Each row has its tick's own SMO_Parameters and SMO_Trust values;
    a tick without one takes the latest SMO_Parameters (NaN before the first) and the latest
    SMO_Trust while it is fresh (``trust_fresh`` [s] old at most; else NaN, as without
    SMO_Trust)."""

    def __init__(self, trust_fresh: float) -> None:
        self.rows: list[list[float]] = []
        self._parameters: tuple[float, ...] = (math.nan,) * len(PARAMETER_SIGNALS)
        self._trust = _UNAVAILABLE
        self._trust_time = -math.inf
        self._trust_fresh = trust_fresh
        self._own: set[str] = {PARAMETERS_MESSAGE, TRUST_MESSAGE}
        """The messages the latest row has its tick's frame of (all of them before a row)."""

    def estimate(self, time: float, values: Iterable[float], valid: float) -> None:
        """An SMO_Estimate frame: a new row (a new tick)."""
        fresh = time - self._trust_time <= self._trust_fresh
        self.rows.append([time, *values, *self._parameters,
                          *(self._trust if fresh else _UNAVAILABLE), valid])
        self._own = set()

    def parameters(self, values: tuple[float, ...]) -> None:
        """An SMO_Parameters frame: the latest values, and its tick's row's."""
        self._parameters = values
        self._fill(PARAMETERS_MESSAGE, _PARAMETERS_AT, values)

    def trust(self, time: float, values: tuple[float, ...]) -> None:
        """An SMO_Trust frame at ``time`` [s]: the latest values, and its tick's row's."""
        self._trust, self._trust_time = values, time
        self._fill(TRUST_MESSAGE, _TRUST_AT, values)

    def _fill(self, message: str, at: int, values: tuple[float, ...]) -> None:
        """The first frame of ``message`` after the latest row's SMO_Estimate is its tick's."""
        if message not in self._own:
            self.rows[-1][at:at + len(values)] = values
            self._own.add(message)


def estimates_from_frames(messages: Iterable[can.Message], config: CanConfig) -> DecodedEstimates:
    """Decode the observer's output frames of a capture into estimate rows (SI).

    Each SMO_Estimate frame is a row, with the SMO_Parameters and SMO_Trust values of its
    tick: the frames of those that follow it before the next SMO_Estimate frame (the tick
    sends them right after it). A row without its own SMO_Parameters (the message is slower)
    takes the latest one's values (NaN before the first); without its own SMO_Trust, the
    latest one's while it is fresh (``stale_periods`` x its period), else NaN
    (:class:`_TickRows`). No SMO_Trust (a log recorded before it existed, an output DBC
    without it): those columns are NaN; NotAvailable is NaN.
    """
    database = config.output_database
    estimate = config.output_messages[ESTIMATE_MESSAGE]
    parameters = config.output_messages[PARAMETERS_MESSAGE]
    trust = config.output_messages.get(TRUST_MESSAGE)
    estimate_message = database.get_message_by_name(estimate.name)
    parameters_message = database.get_message_by_name(parameters.name)
    estimate_crc = estimate_message.get_signal_by_name(CRC_SIGNAL).start // 8
    parameters_crc = parameters_message.get_signal_by_name(CRC_SIGNAL).start // 8
    trust_fresh = 0.0
    if trust is not None:
        trust_message = database.get_message_by_name(trust.name)
        trust_crc = trust_message.get_signal_by_name(CRC_SIGNAL).start // 8
        decode_trust = _trust_decoder(trust_message)
        trust_fresh = trust.known_period * config.stale_periods
    ticks = _TickRows(trust_fresh)
    rejected = 0

    def intact(data: bytes, length: int, data_id: int, crc_byte: int) -> bool:
        return len(data) == length and frame_checksum(data_id, data, crc_byte) == data[crc_byte]

    for message in messages:
        if message.is_error_frame or message.is_remote_frame:
            continue
        data = bytes(message.data)
        extended = message.is_extended_id
        if message.arbitration_id == parameters.frame_id and extended == parameters.extended:
            if not intact(data, parameters_message.length, parameters.data_id, parameters_crc):
                rejected += 1
                continue
            p = parameters_message.decode_simple(data, decode_choices=False)
            ticks.parameters(tuple(float(p[s.name]) * s.to_si  # type: ignore[arg-type]
                                   for s in PARAMETER_SIGNALS))
        elif message.arbitration_id == estimate.frame_id and extended == estimate.extended:
            if not intact(data, estimate_message.length, estimate.data_id, estimate_crc):
                rejected += 1
                continue
            e = estimate_message.decode_simple(data, decode_choices=False)
            ticks.estimate(message.timestamp,
                           (float(e[s.name]) * s.to_si for s in ESTIMATE_SIGNALS),  # type: ignore[arg-type]
                           float(e[ESTIMATE_VALID]))  # type: ignore[arg-type]
        elif (trust is not None and message.arbitration_id == trust.frame_id
              and extended == trust.extended):
            if not intact(data, trust_message.length, trust.data_id, trust_crc):
                rejected += 1
                continue
            ticks.trust(message.timestamp, decode_trust(data))
    rows = ticks.rows
    carried = (*ESTIMATE_SIGNALS, *PARAMETER_SIGNALS, *TRUST_SIGNALS)
    table = np.asarray(rows, dtype=np.float64).reshape(len(rows), len(carried) + 2)
    nan = np.full(len(rows), np.nan)
    on_the_bus = {s.quantity: table[:, 1 + i] for i, s in enumerate(carried)}
    columns = {name: on_the_bus.get(name, nan) for name in TRACE_COLUMNS}
    return DecodedEstimates(EstimateTrace(table[:, 0], columns, table[:, -1]), rejected)


def score_capture(messages: Iterable[can.Message], config: CanConfig
                  ) -> tuple[Drive, EstimateTrace]:
    """A capture of inputs, references and outputs (e.g. ``candump -L``) as drive + estimates.

    Every SMO_Estimate frame is one row; the sensor and reference columns hold
    the latest accepted input and reference frames before it (a reference older than
    ``stale_periods`` x its period is a gap, NaN), so the result scores like an offline
    replay (:func:`smo_can.scoring.evaluate.score_trace`).
    """
    from smo_can.can.decoder import InputDecoder

    decoder = InputDecoder(config)
    output_ids = {(m.frame_id, m.extended) for m in config.output_messages.values()}
    estimate = config.output_messages[ESTIMATE_MESSAGE]
    outputs: list[can.Message] = []
    rows: list[tuple[float, ...]] = []
    references = [role for role in REFERENCE_ROLES if role in decoder.roles]
    for message in messages:
        identity = (message.arbitration_id, message.is_extended_id)
        if identity in output_ids and not message.is_error_frame:
            outputs.append(message)
            if identity == (estimate.frame_id, estimate.extended):
                s = decoder.sample()
                rows.append((s.steering_wheel_angle, s.yaw_rate, s.lateral_acceleration,
                             s.longitudinal_acceleration, s.vehicle_speed,
                             *(decoder.reference_value(role, message.timestamp)
                               for role in references)))
        elif not message.is_error_frame and not message.is_remote_frame:
            decoder.decode(message.arbitration_id, message.data, message.timestamp,
                           message.is_extended_id)
    estimates = estimates_from_frames(outputs, config).trace
    table = np.asarray(rows, dtype=np.float64).reshape(len(rows), 5 + len(references))
    drive = Drive(
        estimates.time, table[:, 0], table[:, 1], table[:, 2], table[:, 3],
        np.nan_to_num(table[:, 4], nan=0.0),
        reference={role: table[:, 5 + i] for i, role in enumerate(references)
                   if not np.all(np.isnan(table[:, 5 + i]))},
        name="capture",
    )
    return drive, estimates


def uncarried_inputs(drive: Drive, truth: CanConfig, track_width: float = 0.0) -> list[str]:
    """The inputs of ``drive`` that frames in ``truth``'s layout cannot carry, each with
    how many values are written clamped (a yaw rate whose sign bit the mapping lacks is 0 in
    every right turn: the log is not the drive then, and a writer says so); mapped wheel
    speeds as :func:`drive_frames` writes them with ``track_width`` [m]."""
    encoder = InputEncoder(truth)
    warnings = []
    ranges = {role: encoder.carried(role) for role in (*SENSOR_ROLES, *WHEEL_ROLES)}
    written = wheel_speeds(drive, [r for r in WHEEL_ROLES if ranges[r] is not None], track_width)
    for role, carried in ranges.items():
        if carried is None:
            continue
        values = written[role] if role in written else drive.column(role)
        outside = int(np.count_nonzero((values < carried[0]) | (values > carried[1])))
        if outside:
            mapping = truth.inputs[role]
            unit = ROLE_UNITS[role]
            low, high = (f"{round(v, 9) + 0.0:.4g}" for v in carried)  # (not -1.7e-11)
            if carried[0] >= -1e-9 and np.nanmin(values) < 0.0:
                why = "it carries no negative value: a sign bit the mapping lacks?"
            elif carried[1] <= 1e-9 and np.nanmax(values) > 0.0:  # (a negative scale)
                why = "it carries no positive value: a sign bit the mapping lacks?"
            else:
                why = ("the drive goes beyond the signal's range, and its sender clips there "
                       "too (inspect notes an input held on its range end)")
            warnings.append(
                f"{role}: {outside} of {values.size} values ({np.nanmin(values):.4g} .. "
                f"{np.nanmax(values):.4g} {unit}) outside what {mapping.message}.{mapping.signal} "
                f"carries through the mapping ({low} .. {high} {unit}): written clamped; {why}")
    return warnings


def wheel_speeds(drive: Drive, roles: Iterable[str], track_width: float
                 ) -> dict[str, FloatArray]:
    """The values [m/s] of the wheel-speed ``roles`` a drive's frames carry: what
    :func:`role_values` gives row by row (the speed -+ the yaw rate times half
    ``track_width``, never below 0, NaN kept), for the whole drive at once."""
    half = 0.5 * track_width * drive.yaw_rate
    speeds = {}
    for role in roles:
        speed = drive.vehicle_speed + (half if role.endswith("_right") else -half)
        speeds[role] = np.where(speed < 0.0, 0.0, speed)
    return speeds
