"""Drives as shipped to a worker, and the task that scores one drive with one tuning.

The client reads every drive (a logged-drive CSV into a :class:`~smo_can.io.drive_csv.Drive`, a
CAN log into its frames with the CAN configuration that decodes them), so a worker
needs the package and nothing else. The task is pure: the same drive and tuning give
the same floats in any process, so a cluster's results equal a serial run's bit for bit.
"""

from __future__ import annotations

import csv
import gzip
import io
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import can

from smo_can.can.config import CanConfig
from smo_can.can.replay import MAX_GAP, ReplayResult, log_filter, replay
from smo_can.can.tick import TickProcessor
from smo_can.errors import ConfigError
from smo_can.estimation.registry import make_estimator
from smo_can.estimation.vehicle import VehicleConfig
from smo_can.io.drive_csv import SENSOR_COLUMNS, Drive, read_drive_csv
from smo_can.io.logs import READ_SUFFIXES, FrameFilter, log_format, read_log
from smo_can.scoring.evaluate import DriveScore, run_estimator, score_trace

SCORED_QUANTITIES = ("rear_slip_angle", "body_slip_angle")
"""The quantities a drive is scored on (RMS and peak error in degrees)."""
STATISTICS = ("rms", "peak")
SCORE_COLUMNS = tuple(f"{q}_{s}" for q in SCORED_QUANTITIES for s in STATISTICS)
"""``rear_slip_angle_rms``, ``rear_slip_angle_peak``, ``body_slip_angle_rms``, ..."""
LOG_RATE = 100.0
"""Loop rate [Hz] a CAN log is replayed at (``smo-can replay``'s default)."""


@dataclass(frozen=True)
class LogDrive:
    """A CAN log as the client read it: its frames and how to decode and replay them."""

    name: str
    messages: tuple[can.Message, ...]
    can_config: CanConfig
    rate: float = LOG_RATE
    max_gap: float = MAX_GAP
    source: str = ""
    """The log's path on the client (for messages)."""
    frames: FrameFilter | None = None
    """What the client's reader left out (IDs no role uses, other channels)."""


Payload = Drive | LogDrive


def _csv_header(path: Path) -> list[str]:
    """The first row of a CSV (gzip-compressed as ``.csv.gz``), stripped; [] where it cannot
    be read."""
    try:
        with (gzip.open(path, "rt", encoding="utf-8-sig", newline="") if log_format(path)[1]
              else path.open(encoding="utf-8-sig", newline="")) as handle:
            return [cell.strip() for cell in next(csv.reader(io.StringIO(handle.readline())), [])]
    except (OSError, EOFError, UnicodeDecodeError, zlib.error):
        return []


def _python_can_csv(path: Path) -> bool:
    """True for a python-can CSV log (header ``timestamp,arbitration_id,...``)."""
    return _csv_header(path)[:2] == ["timestamp", "arbitration_id"]


def is_drive_file(path: Path) -> bool:
    """Whether a file found in a directory is a drive: a CAN log by its suffix (also
    ``SUFFIX.gz``), or a CSV whose header has the sensor columns (a drive) or python-can's
    columns (a log)."""
    suffix, compressed = log_format(path)
    if suffix != ".csv":
        return suffix in READ_SUFFIXES
    if _python_can_csv(path):
        return True
    return not compressed and set(SENSOR_COLUMNS) <= set(_csv_header(path))


def expand_drives(arguments: Sequence[str]) -> tuple[list[Path], list[Path]]:
    """The drive files named on the command line, a directory meaning every drive in it
    (sorted); also the files of those directories that were passed over."""
    drives: list[Path] = []
    skipped: list[Path] = []
    for argument in arguments:
        path = Path(argument)
        if path.is_dir():
            found = [p for p in sorted(path.iterdir()) if p.is_file()]
            chosen = [p for p in found if is_drive_file(p)]
            skipped += [p for p in found if p not in chosen and p.suffix.lower() != ".toml"]
            if not chosen:
                raise ConfigError(f"{path}: no drive in this directory (a logged-drive CSV or a "
                                  f"CAN log: {', '.join(READ_SUFFIXES)})")
            drives += chosen
        elif path.exists():
            drives.append(path)
        else:
            raise ConfigError(f"{path}: drive not found")
    seen: set[Path] = set()
    unique = []
    for path in drives:
        key = path.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(path)
    return unique, skipped


def is_log(path: Path) -> bool:
    """A CAN log, also ``SUFFIX.gz`` (else a logged-drive CSV)."""
    suffix, _ = log_format(path)
    return suffix in READ_SUFFIXES and (suffix != ".csv" or _python_can_csv(path))


def read_payload(path: Path, can_config: CanConfig | None, *, rate: float = LOG_RATE,
                 max_gap: float = MAX_GAP) -> Payload:
    """Read a drive on the client (raises :class:`~smo_can.errors.SmoCanError` naming the
    file for a bad one)."""
    if not is_log(path):
        if path.suffix.lower() != ".csv":
            raise ConfigError(f"{path}: not a drive: expected a logged-drive CSV or a CAN log "
                              f"({', '.join(READ_SUFFIXES)})")
        return read_drive_csv(path)
    if can_config is None:
        raise ConfigError(f"{path}: a CAN log needs a CAN configuration")
    frames = log_filter(can_config)
    return LogDrive(path.stem, tuple(read_log(path, frames)), can_config, rate, max_gap,
                    str(path), frames)


def replay_payload(log: LogDrive, config: VehicleConfig, estimator: str, *,
                   encode_frames: bool = True) -> tuple[ReplayResult, TickProcessor]:
    """Replay a log through the tick code exactly as ``smo-can replay`` does (without its
    output frames when not ``encode_frames``: a score needs only the estimates)."""
    processor = TickProcessor(log.can_config, make_estimator(estimator, config), rate=log.rate,
                              minimum_speed=config.observer.minimum_speed,
                              encode_frames=encode_frames)
    result = replay(iter(log.messages), processor, name=log.name, max_gap=log.max_gap)
    result.log_frames = log.frames
    return result, processor


def _check_replay(log: LogDrive, result: ReplayResult, processor: TickProcessor) -> None:
    d = processor.decoder.counters
    if d.accepted == 0:
        rejects = "; ".join(d.describe_rejects(limit=3)) or "none"
        ignored = d.ignored + (log.frames.other_ids if log.frames is not None else 0)
        raise ConfigError(f"{log.source or log.name}: no usable frame: {result.frames_in_log} "
                          f"frames read, 0 accepted (rejected: {rejects}; ignored {ignored}); "
                          "is it a log of this car's bus?")
    if processor.counters.estimator_steps == 0:
        raise ConfigError(f"{log.source or log.name}: no tick had every input role ({d.accepted} frames "
                          "accepted); nothing was estimated")


def score_payload(payload: Payload, config: VehicleConfig, estimator: str = "smo") -> DriveScore:
    """Run the estimator tuned by ``config`` over one drive and score it: what
    ``smo-can estimate`` (a drive CSV) or ``smo-can replay`` (a CAN log) score."""
    if isinstance(payload, Drive):
        trace = run_estimator(make_estimator(estimator, config), payload)
        return score_trace(payload, trace, estimator)
    result, processor = replay_payload(payload, config, estimator, encode_frames=False)
    _check_replay(payload, result, processor)
    return score_trace(result.drive, result.trace, estimator)


def score_values(score: DriveScore) -> dict[str, float]:
    """A score as the results table's columns (:data:`SCORE_COLUMNS`, degrees)."""
    return {
        "rear_slip_angle_rms": score.rear_slip_rms_deg,
        "rear_slip_angle_peak": score.rear_slip_peak_deg,
        "body_slip_angle_rms": score.body_slip_rms_deg,
        "body_slip_angle_peak": score.body_slip_peak_deg,
    }


def run_task(payload: Payload, config: VehicleConfig, estimator: str) -> dict[str, float]:
    """One task of a sweep: one drive, one tuning; the score columns."""
    return score_values(score_payload(payload, config, estimator))

