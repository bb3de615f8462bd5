"""Fleet replay on Dask: ``smo-can replay LOG... --scheduler tcp://HOST:PORT``.

The client reads every log (so workers need the package, not the files), each log is one
task running :func:`smo_can.can.replay.replay` with a :class:`~smo_can.can.tick.TickProcessor`
exactly as ``smo-can replay`` builds it, and the replay result comes back with the
processor (its counters) and the estimator's findings for the client to check, write and
score as a local replay.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from smo_can.can.config import CanConfig
from smo_can.can.replay import MAX_GAP, ReplayResult, log_filter
from smo_can.can.tick import TickProcessor
from smo_can.errors import ConfigError, SmoCanError
from smo_can.estimation.consistency import Finding
from smo_can.estimation.findings import EstimatorFindings, estimator_findings
from smo_can.estimation.vehicle import VehicleConfig
from smo_can.io.logs import read_log
from smo_can.tuning.engine import Engine, Failure, Progress, describe, open_engine, terminal_progress
from smo_can.tuning.tasks import LOG_RATE, LogDrive, replay_payload


@dataclass(frozen=True)
class ReplayedLog:
    """One log replayed on a worker, or why not (``error``)."""

    log: str
    result: ReplayResult | None
    processor: TickProcessor | None
    """The processor after the replay: decoder and tick counters. Not its estimator nor its
    mapping check (``consistency`` is None): one from a worker of the other build (pure or
    compiled) does not unpickle whole; read ``findings`` and ``mapping_findings``."""
    seconds: float = 0.0
    """The replay's own time on its worker [s]."""
    error: str = ""
    findings: EstimatorFindings = field(default_factory=EstimatorFindings)
    """What the estimator found, read on the worker."""
    mapping_findings: tuple[tuple[object, ...], ...] = ()
    """The processor's mapping findings as plain tuples (a Finding of the other build does
    not unpickle whole either: its attributes came back undefined); ``unpack`` puts them
    back."""

    def unpack(self) -> tuple[ReplayResult, TickProcessor, float]:
        """(result, processor, seconds), as a local replay has them; raises
        :class:`~smo_can.errors.ConfigError` with the reason for a log that failed."""
        if self.result is None or self.processor is None:
            raise ConfigError(self.error)
        if self.mapping_findings:
            self.processor.mapping_findings = [
                Finding(*fields) for fields in self.mapping_findings]  # type: ignore[arg-type]
        return self.result, self.processor, self.seconds


def replay_task(log: LogDrive, vehicle: VehicleConfig, estimator: str, encode_frames: bool
                ) -> tuple[ReplayResult, TickProcessor, float, EstimatorFindings,
                           tuple[tuple[object, ...], ...]]:
    """On a worker: one log through the tick code (its output frames encoded when
    ``encode_frames``); (result, processor, seconds, the estimator's findings, the mapping
    findings as plain tuples, taken off the processor)."""
    start = time.perf_counter()
    result, processor = replay_payload(log, vehicle, estimator, encode_frames=encode_frames)
    mapping = tuple((f.role, f.kind, f.factor, f.evidence, f.alternatives)
                    for f in processor.mapping_findings)
    processor.mapping_findings = []
    processor.consistency = None  # (nor does a MappingConsistency: its moments came back
    # undefined; the summary reads only the findings of it)
    return (result, processor, time.perf_counter() - start,
            estimator_findings(processor.estimator), mapping)


def replay_logs(logs: Sequence[str], *, vehicles: VehicleConfig | Sequence[VehicleConfig],
                can_config: CanConfig, names: Sequence[str] | None = None,
                estimator: str = "smo", rate: float = LOG_RATE, max_gap: float = MAX_GAP,
                encode_frames: bool = True, input_channel: str | None = None,
                scheduler: str | None = None, workers: int | None = None,
                engine: Engine | None = None, progress: Progress | None = None
                ) -> list[ReplayedLog]:
    """Replay every log, one task each, on ``engine`` (default: the cluster at ``scheduler``,
    else a local one of ``workers`` processes); the outcomes in log order. ``vehicles``: one
    for all logs or one per log; ``names``: the replays' drive names (default: the stems).
    ``encode_frames``: the output frames are encoded (counted as a local replay counts
    them: only when it writes them); ``input_channel``: the bus read of a capture of several
    (None: any, one per mapped ID), as ``--input-channel``. A log that cannot be read or
    replayed has its ``error``; the others are unaffected."""
    per_log = [vehicles] * len(logs) if isinstance(vehicles, VehicleConfig) else list(vehicles)
    labels = [Path(log).stem for log in logs] if names is None else list(names)
    if len(per_log) != len(logs) or len(labels) != len(logs):
        raise ValueError(f"{len(logs)} logs, {len(per_log)} vehicles, {len(labels)} names")
    owned = engine is None  # connect first: an unreachable scheduler fails before any read
    active = open_engine(workers=workers, scheduler=scheduler) if engine is None else engine
    try:
        payloads: list[LogDrive | None] = []
        errors: list[str] = []
        for log, label in zip(logs, labels, strict=True):
            try:  # read as smo-can replay reads it (any format read_log takes, also SUFFIX.gz)
                frames = log_filter(can_config, input_channel)
                messages = tuple(read_log(log, frames))
            except (SmoCanError, OSError) as exc:
                payloads.append(None)
                errors.append(describe(exc))
                continue
            payloads.append(LogDrive(label, messages, can_config, rate, max_gap, str(log),
                                     frames))
            errors.append("")
        calls = [(k, (per_log[k], estimator, encode_frames))
                 for k, p in enumerate(payloads) if p is not None]
        if progress is None:
            progress = terminal_progress("replay")
        outcomes = iter(active.map(replay_task, payloads, calls, progress))
    finally:
        if owned:
            active.__exit__(None, None, None)
    replayed = []
    for log, shipped, error in zip(logs, payloads, errors, strict=True):
        if shipped is None:
            replayed.append(ReplayedLog(log, None, None, error=error))
            continue
        outcome = next(outcomes)
        if isinstance(outcome, Failure):
            replayed.append(ReplayedLog(log, None, None, error=outcome.reason))
        else:
            result, processor, seconds, findings, mapping = outcome
            replayed.append(ReplayedLog(log, result, processor, seconds, findings=findings,
                                        mapping_findings=mapping))
    return replayed
