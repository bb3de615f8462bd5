"""Between drives and logs: a drive CSV as input frames (csv2log), output frames as estimates."""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import can
import numpy as np

from smo_can.can.codec import InputEncoder, role_values
from smo_can.can.config import CanConfig
from smo_can.can.e2e import frame_checksum
from smo_can.drive import Drive
from smo_can.estimate import SensorSample
from smo_can.evaluate import EstimateTrace

_RADIANS = math.pi / 180.0
MAX_GAP = 10.0
"""A step between two drive rows beyond this [s] is a gap: no frames are sent in it."""


def drive_gaps(drive: Drive, max_gap: float = MAX_GAP) -> list[tuple[int, float, float]]:
    """(row index, time before, time after) of every step between rows beyond ``max_gap``."""
    steps = np.diff(drive.time)
    return [(int(i) + 1, float(drive.time[i]), float(drive.time[i + 1]))
            for i in np.flatnonzero(steps > max_gap)]


def extended_ids(config: CanConfig) -> set[int]:
    """The ID numbers of the input, reference and output messages that are 29-bit."""
    return {m.frame_id for m in [*config.messages.values(), *config.output_messages.values()]
            if m.extended}


def frames_from_drive(drive: Drive, config: CanConfig, *, references: bool = True,
                      max_gap: float = MAX_GAP) -> Iterator[tuple[float, int, bytes]]:
    """(time [s], ID, data) of every input (and reference) frame, in time order.

    Each message is sent at its own cycle time from the drive's first row on,
    with the latest row at or before the send time (sample and hold), alive
    counters and checksums. Reference frames need every mapped reference role
    among the drive's columns. Across a gap between rows longer than
    ``max_gap`` (see :func:`drive_gaps`) no frame is sent: the messages resume
    at the row after it, so the frame count follows the rows, not the times.
    The ID's format (11/29-bit) is the message's (:func:`extended_ids`).
    """
    encoder = InputEncoder(config)
    with_references = references and all(role in drive.reference for role in config.references)
    ids = encoder.message_ids(references=with_references)
    periods = encoder.periods()
    start, end = float(drive.time[0]), float(drive.time[-1])
    heap = [(start + 0.0001 * k, k, frame_id) for k, frame_id in enumerate(ids)]
    heapq.heapify(heap)
    times = drive.time
    while heap:
        t, k, frame_id = heapq.heappop(heap)
        if t > end:
            continue
        row = int(np.searchsorted(times, t, side="right")) - 1
        if row + 1 < len(times) and times[row + 1] - times[row] > max_gap and t > times[row]:
            heapq.heappush(heap, (float(times[row + 1]) + 0.0001 * k, k, frame_id))
            continue
        sample = SensorSample(
            float(drive.steering_wheel_angle[row]), float(drive.yaw_rate[row]),
            float(drive.lateral_acceleration[row]), float(drive.longitudinal_acceleration[row]),
            float(drive.vehicle_speed[row]),
        )
        reference = (
            {role: float(drive.reference[role][row]) for role in config.references}
            if with_references else None
        )
        yield t, frame_id, encoder.encode(frame_id, role_values(sample, reference))
        heapq.heappush(heap, (t + periods[frame_id], k, frame_id))


@dataclass
class DecodedEstimates:
    """Estimates decoded from SMO_Estimate frames (parameters from the latest SMO_Parameters)."""

    trace: EstimateTrace
    rejected: int
    """Output frames whose checksum or length was wrong."""


def estimates_from_frames(messages: Iterable[can.Message], config: CanConfig) -> DecodedEstimates:
    """Decode the observer's output frames of a capture into estimate rows (SI)."""
    database = config.output_database
    estimate = config.output_messages["SMO_Estimate"]
    parameters = config.output_messages["SMO_Parameters"]
    estimate_message = database.get_message_by_name(estimate.name)
    parameters_message = database.get_message_by_name(parameters.name)
    estimate_crc = estimate_message.get_signal_by_name("Checksum").start // 8
    parameters_crc = parameters_message.get_signal_by_name("Checksum").start // 8
    rows: list[tuple[float, ...]] = []
    latest = (math.nan, math.nan, math.nan, math.nan)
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
            latest = (float(p["FrontCorneringStiffness"]), float(p["RearCorneringStiffness"]),  # type: ignore[arg-type]
                      float(p["LateralAccelerationBias"]), float(p["BankAngle"]) * _RADIANS)  # type: ignore[arg-type]
        elif message.arbitration_id == estimate.frame_id and extended == estimate.extended:
            if not intact(data, estimate_message.length, estimate.data_id, estimate_crc):
                rejected += 1
                continue
            e = estimate_message.decode_simple(data, decode_choices=False)
            rows.append((message.timestamp, float(e["LateralVelocity"]),  # type: ignore[arg-type]
                         float(e["BodySlipAngle"]) * _RADIANS,  # type: ignore[arg-type]
                         float(e["RearSlipAngle"]) * _RADIANS, *latest,  # type: ignore[arg-type]
                         float(e["EstimateValid"])))  # type: ignore[arg-type]
    table = np.asarray(rows, dtype=np.float64).reshape(len(rows), 9)
    nan = np.full(len(rows), np.nan)
    columns = {
        "lateral_velocity": table[:, 1],
        "body_slip_angle": table[:, 2],
        "rear_slip_angle": table[:, 3],
        "front_slip_angle": nan,
        "front_cornering_stiffness": table[:, 4],
        "rear_cornering_stiffness": table[:, 5],
        "virtual_lateral_velocity": nan,
        "lateral_acceleration_bias": table[:, 6],
        "bank_angle": table[:, 7],
    }
    return DecodedEstimates(EstimateTrace(table[:, 0], columns, table[:, 8]), rejected)



def score_capture(messages: Iterable[can.Message], config: CanConfig
                  ) -> tuple[Drive, EstimateTrace]:
    """A capture of inputs, references and outputs (e.g. ``candump -L``) as drive + estimates.

    Every SMO_Estimate frame is one row; the sensor and reference columns hold
    the latest accepted input and reference frames before it, so the result
    scores like an offline replay (:func:`smo_can.evaluate.score_trace`).
    """
    from smo_can.can.codec import InputDecoder

    decoder = InputDecoder(config)
    output_ids = {(m.frame_id, m.extended) for m in config.output_messages.values()}
    estimate = config.output_messages["SMO_Estimate"]
    outputs: list[can.Message] = []
    rows: list[tuple[float, ...]] = []
    references = [role for role in ("lateral_velocity", "body_slip_angle", "rear_slip_angle",
                                    "bank_angle") if role in decoder.roles]
    for message in messages:
        identity = (message.arbitration_id, message.is_extended_id)
        if identity in output_ids and not message.is_error_frame:
            outputs.append(message)
            if identity == (estimate.frame_id, estimate.extended):
                s = decoder.sample()
                rows.append((s.steering_wheel_angle, s.yaw_rate, s.lateral_acceleration,
                             s.longitudinal_acceleration, s.vehicle_speed,
                             *(decoder.value(role) for role in references)))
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
