"""smo-can replay: run the daemon's tick code over CAN logs as fast as the CPU allows.

Ticks run at the loop rate on each log's own timestamps (the first tick half a
period after the first frame). Writes the estimate CSV (--csv, '-' for stdout
with one log) and/or the output frames (-o, any format python-can writes); when
the log carries reference frames, prints the RMS/peak error summary (a
reference that is absent or stale is a gap, not scored). The vehicle is
--vehicle for every log, else the TOML beside each log (LOG.toml: drive.log and
drive.log.gz -> drive.toml), else the embedded sedan; the summary names the one used.
With the smo, the summary also gives the linear-range cornering stiffness the
observer learned, as factors on the TOML's, over how many dry corners; with one
log, --learned-toml writes the vehicle TOML with those stiffnesses (docs/accuracy.md,
"A TOML corrected by a replay").
Several logs are processed in parallel processes; then --csv and -o name
directories that get one file per log, named after the log (its stem, or its
whole name when two logs share a stem). With --scheduler the replays run on that
Dask cluster (smo-can[cluster]), one task per log: the logs are read here and
shipped, the outputs are written here, identical to a local replay.

A silence of a log (no frame for up to ``--max-gap``, 10 s by default, 60 s at
most) is replayed as input-fault ticks, as the daemon would run them; a longer
jump of its clock, or one back in time (a clock reset), is reported with the
frame and the jump and bridged: no tick is run for it, the later frames continue
from the time before it, the inputs are re-received and the estimator holds its
state. A jump is taken only when the next frame goes on from it: a single frame
stamped ahead or behind the frames around it, or stamped NaN or +-inf, is
dropped and counted by reason, the others replayed as if it were not there.
A log without one usable frame is an error (exit 3). Outputs
are written as the ticks run (memory stays bounded whatever a log spans), to
temporary files renamed when complete; an output that is an input is refused
before any work.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING, Any

from smo_can.can.config import CanConfig
from smo_can.can.drive_log import output_extended_ids
from smo_can.can.replay import MAX_GAP, ReplayBlock, ReplayRun, ReplaySink, emit, replay_log_into
from smo_can.can.replay_sinks import ScoreSink, estimate_csv_sink, frame_log_sink
from smo_can.can.tick import TickCounters, TickProcessor
from smo_can.cli.common import (
    STDOUT,
    add_can_arguments,
    add_input_channel_argument,
    add_verb,
    atomic_output,
    check_csv_output,
    check_outputs,
    config_files,
    decoding_lines,
    frames_summary,
    gap_type,
    jobs_type,
    load_can,
    load_vehicle,
    output_file,
    rate_type,
    score_table,
)
from smo_can.cli.progress import progress_bar
from smo_can.daemon.loop import DaemonSettings
from smo_can.errors import ConfigError
from smo_can.estimation.findings import EstimatorFindings, estimator_findings
from smo_can.estimation.registry import ESTIMATORS, make_estimator
from smo_can.estimation.vehicle import VehicleConfig
from smo_can.io.files import written_through
from smo_can.io.logs import check_log_writable
from smo_can.io.toml_files import read_toml
from smo_can.io.vehicle_toml import load_vehicle_config, vehicle_beside
from smo_can.scoring.evaluate import DriveScore, RunningScore
from smo_can.tuning.learned import (
    CornerCounter,
    LearnedStiffness,
    corners_text,
    describe,
    learned_stiffness,
    learned_vehicle_toml,
    verdict,
)

if TYPE_CHECKING:
    from smo_can.tuning.fleet import ReplayedLog


def _progress(path: str) -> Any:
    """A progress bar over the log's time on a terminal's stderr (a silent one elsewhere)."""
    return progress_bar(desc=Path(path).name, unit=" s of log",
                        bar_format="{desc}: {n:.1f}{unit} [{elapsed}, {rate_fmt}]")


def log_labels(logs: list[str]) -> list[str]:
    """A distinct name per log for output files and table rows: the stem, or the whole file
    name where two logs share a stem (a.asc, a.blf), numbered where even that repeats."""
    stems = [Path(log).stem for log in logs]
    labels = [Path(log).name if stems.count(stem) > 1 else stem
              for log, stem in zip(logs, stems, strict=True)]
    seen: dict[str, int] = {}
    unique = []
    for label in labels:
        seen[label] = seen.get(label, 0) + 1
        unique.append(label if labels.count(label) == 1 else f"{label}-{seen[label]}")
    return unique


def no_usable_frame(log: str, result: ReplayRun, processor: TickProcessor) -> ConfigError:
    """The error for a log of which no frame was accepted (garbage, or another car's bus)."""
    rejects = "; ".join(processor.decoder.counters.describe_rejects(limit=3))
    return ConfigError(
        f"{log}: no usable frame: {result.frames_in_log} frames read, 0 accepted "
        f"({frames_summary(result, processor)})"
        + (f"; rejected {rejects}" if rejects else "")
        + f"; is it a log of this car's bus (input IDs "
        f"{', '.join(f'{i:#x}' for i in processor.decoder.input_ids)})?"
    )


def _replay_here(log: str, args: argparse.Namespace, processor: TickProcessor,
                 label: str | None, sinks: list[ReplaySink]) -> tuple[ReplayRun, float]:
    """Replay one log in this process into ``sinks``; (run, seconds)."""
    bar = _progress(log) if len(args.logs) == 1 and sys.stderr.isatty() else None
    progress = None
    if bar is not None:
        first: list[float] = []

        def progress(log_time: float) -> None:
            if not first:
                first.append(log_time)
            bar.update(log_time - first[0] - bar.n)

    start = time.perf_counter()
    try:
        run = replay_log_into(log, processor, sinks, name=label or Path(log).stem,
                              progress=progress, max_gap=args.max_gap,
                              input_channel=args.input_channel)
    finally:
        if bar is not None:
            bar.close()
    return run, time.perf_counter() - start


def _sinks(outputs: contextlib.ExitStack, config: CanConfig, args: argparse.Namespace,
           csv_path: str | None, log_path: str | None) -> list[ReplaySink]:
    """The streaming sinks of the outputs asked for, each writing a temporary file that
    ``outputs`` renames when it closes without an error (and removes after one)."""
    sinks: list[ReplaySink] = []
    if csv_path is not None:
        sinks.append(outputs.enter_context(estimate_csv_sink(
            outputs.enter_context(output_file(csv_path)))))
    if log_path is not None:
        sinks.append(outputs.enter_context(frame_log_sink(
            outputs.enter_context(output_file(log_path, ".log")), args.channel,
            output_extended_ids(config))))
    return sinks


class _CornerSink:
    """The dry-road corners of the valid ticks, counted as the blocks come."""

    def __init__(self) -> None:
        self.counter = CornerCounter()

    def block(self, block: ReplayBlock) -> None:
        """Count the block's corners."""
        self.counter.add(block.drive.time, block.drive.lateral_acceleration,
                         block.trace.valid)


def _other_format(run: ReplayRun, config: CanConfig, missing: list[str]) -> str:
    """``; WHL_SPD11 (0x386) came as a 29-bit ID ...`` for each message of a ``missing``
    role whose ID the log had in the other 11/29-bit format."""
    frames = run.log_frames
    if frames is None or not frames.lookalike_ids:
        return ""
    names = dict.fromkeys(config.inputs[role].message for role in missing)
    wrong = [(name, config.messages[name]) for name in names
             if (config.messages[name].frame_id, not config.messages[name].extended)
             in frames.lookalike_ids]
    return "".join(
        f"; {name} (0x{settings.frame_id:X}) came as a "
        f"{'11' if settings.extended else '29'}-bit ID: check its extended flag in the DBC"
        for name, settings in wrong)


def _check_replayed(log: str, run: ReplayRun, processor: TickProcessor) -> None:
    """Raise :class:`ConfigError` for a log of which no frame was usable or no tick had
    every input role."""
    d = processor.decoder.counters
    if d.accepted == 0:
        raise no_usable_frame(log, run, processor)
    if processor.counters.estimator_steps == 0:
        decoder = processor.decoder
        missing = [role for role in decoder.input_roles if math.isnan(decoder.value(role))]
        raise ConfigError(
            f"{log}: no tick had every input role ({d.accepted} frames accepted; never or not "
            f"usably received: {', '.join(missing) or 'none, but never all fresh together'}; "
            f"rejected: {'; '.join(d.describe_rejects(limit=3)) or 'none'}"
            + (f"; no period measured for {', '.join(processor.decoder.unmeasured_roles())}"
               if processor.decoder.unmeasured_roles() else "")
            + _other_format(run, processor.config, missing)
            + (f"; held on an end of its signal's range, so lost: "
               f"{', '.join(f'{role} ({n} ticks)' for role, n in processor.counters.clipped.items())}"
               if processor.counters.clipped else "")
            + "); nothing was estimated" + (
                f"; the log's clock jumps {len(run.discontinuities)} times (first at frame "
                f"{run.discontinuities[0].frame}), each making every input be received again"
                if run.discontinuities else "")
        )


def replay_one(log: str, args: argparse.Namespace, csv_path: str | None,
               log_path: str | None, label: str | None = None,
               remote: ReplayedLog | None = None) -> tuple[str, DriveScore | None, int, float]:
    """Replay one log; (summary lines, score or None, ticks, seconds). The outputs are
    streamed to their files as the ticks run (memory bounded whatever the log spans) and
    scored on the way. ``remote``: the log already replayed on a Dask worker
    (:func:`smo_can.tuning.fleet.replay_logs`), checked, written and scored here exactly as
    a local replay."""
    config = load_can(args.config, warn=False)  # (warned once, in _run)
    vehicle_path = vehicle_beside(log, args.vehicle)
    vehicle = load_vehicle(vehicle_path)
    learned_toml = getattr(args, "learned_toml", None)
    explicit = (read_toml(vehicle_path, "vehicle file")
                if learned_toml is not None and vehicle_path is not None else {})
    scoring = RunningScore(label or Path(log).stem, args.estimator)
    corners = _CornerSink()
    # the learned TOML's temporary file first: an unwritable path fails before the replay
    with contextlib.ExitStack() as learned_output:
        learned_file = (learned_output.enter_context(atomic_output(learned_toml))
                        if learned_toml is not None else None)
        with contextlib.ExitStack() as outputs:
            sinks = [*_sinks(outputs, config, args, csv_path, log_path), ScoreSink(scoring),
                     corners]
            if remote is None:
                estimator = make_estimator(args.estimator, vehicle)
                processor = TickProcessor(config, estimator, rate=args.rate,
                                          minimum_speed=vehicle.observer.minimum_speed,
                                          encode_frames=log_path is not None)
                run, seconds = _replay_here(log, args, processor, label, sinks)
            else:
                result, processor, seconds = remote.unpack()
                emit(result, sinks)
                run = result
            _check_replayed(log, run, processor)  # (an error discards the outputs)
        findings = (estimator_findings(processor.estimator) if remote is None
                    else remote.findings)
        learned = learned_stiffness(vehicle, findings.stiffness_factors, corners.counter)
        if learned_file is not None:  # (an error discards this file only)
            learned_file.write_text(_learned_text(log, vehicle_path, vehicle, explicit, learned),
                                    encoding="utf-8")
    ticks = processor.counters.ticks
    lost = _findings(findings, processor.counters.clipped)
    lines = [*decoding_lines(log, run, processor), (
        f"{log}: vehicle {vehicle_path or '<embedded default>'} ({vehicle.name}); {ticks} ticks "
        f"in {seconds:.2f} s ({ticks / max(seconds, 1e-9):,.0f} ticks/s), "
        f"{frames_summary(run, processor)}, out {processor.counters.frames_out}, "
        f"input-fault ticks {processor.counters.input_fault_ticks}{lost}, "
        f"valid ticks {scoring.valid_rows}")]
    if ticks and not scoring.valid_rows:
        why = _why_none_valid(findings, processor.counters, processor.config)
        lines.append(f"{log}: no tick valid: {why}")
    if learned is not None:
        faults = processor.counters.mapping_fault_ticks
        lines.append(f"{log}: {describe(learned, learned_toml is not None)}" + (
            f" (but the inputs contradicted each other on {faults} ticks: fix the mapping "
            "first, smo-can inspect; what a wrong mapping teaches is not the car's stiffness)"
            if faults else ""))
    if learned_toml is not None:
        load_vehicle_config(learned_toml)  # reads back (checked in learned_vehicle_toml too)
        lines.append(f"{log}: wrote {learned_toml} " + _written(learned))
    score = scoring.score() if "rear_slip_angle" in scoring.received else None
    return "\n".join(lines), score, ticks, seconds


def _check_learned_toml(path: str, logs: list[str], estimator: str,
                        vehicle: VehicleConfig, vehicle_path: str | None) -> None:
    """Before any work: --learned-toml names a regular file, takes one log and an estimator
    that learns the linear-range stiffness."""
    if path == STDOUT or written_through(Path(path)):
        raise ConfigError(f"--learned-toml {path}: names a regular file, read back once written "
                          "(not standard output, a FIFO or a device; the summary gives the "
                          "learned factors without it)")
    if len(logs) > 1:
        raise ConfigError(f"--learned-toml {path}: takes one log, not {len(logs)} (the "
                          "stiffness one drive learned)")
    if estimator != "smo":
        raise ConfigError(f"--learned-toml {path}: the {estimator} estimator learns no "
                          "linear-range stiffness (the smo does)")
    if not vehicle.observer.saturating_tires:
        raise ConfigError(f"--learned-toml {path}: {vehicle_path or 'the vehicle'} sets "
                          "[observer] saturating_tires = false: the paper's free secant "
                          "stiffnesses have no linear-range stiffness to learn")


def _learned_text(log: str, vehicle_path: str | None, vehicle: VehicleConfig,
                  explicit: dict[str, Any], learned: LearnedStiffness | None) -> str:
    """The vehicle TOML with the learned stiffnesses, its header saying where they come from
    and what the summary made of them; unless the summary says to correct the TOML (too few
    corners to tell, or within the band: "keep"), the TOML's own stiffnesses
    (:attr:`~smo_can.tuning.learned.LearnedStiffness.applies`)."""
    if learned is None:  # (refused before the replay: _check_learned_toml)
        raise ConfigError("--learned-toml: this estimator learns no linear-range stiffness")
    kept = not learned.applies
    header = [f"{vehicle_path or 'the embedded default vehicle'} " + (
              f"as given (its cornering stiffnesses): smo-can replay {log} learned" if kept
              else f"with the cornering stiffnesses learned by smo-can replay {log}:"),
              f"front x{learned.front_factor:.3f}, rear x{learned.rear_factor:.3f} over "
              f"{corners_text(learned)}: {verdict(learned)}"
              + ("; the stiffnesses written are the TOML's." if kept else "."),
              "Only the keys smo-can reads are written (no comments, no other tools' keys)."]
    if kept:
        learned = dataclasses.replace(
            learned, front_cornering_stiffness=vehicle.vehicle.front_cornering_stiffness,
            rear_cornering_stiffness=vehicle.vehicle.rear_cornering_stiffness)
    try:
        return learned_vehicle_toml(vehicle, explicit, learned, header)
    except ConfigError as exc:  # (a learned stiffness outside its physical range)
        raise ConfigError(f"--learned-toml: not written: {exc}") from None


def _written(learned: LearnedStiffness | None) -> str:
    """What the summary says of the TOML ``--learned-toml`` wrote (:func:`_learned_text`)."""
    if learned is None or learned.applies:
        return "(the vehicle with the learned stiffnesses)"
    if not learned.settled:
        return "(the vehicle as given: too few corners to learn its stiffnesses from)"
    return "(the vehicle as given: what the replay learned is within the band of its stiffnesses)"


def _why_none_valid(findings: EstimatorFindings, counters: TickCounters,
                    config: CanConfig) -> str:
    """The likeliest reason a replay flagged every tick invalid, with what to run: an input
    implausible on most ticks (a scale or an offset), inputs that contradict each other (a
    sign), inputs lost (rejects, staleness), else the driving itself."""
    ticks = counters.ticks
    worst = max(findings.implausible, key=lambda item: item[1], default=None)
    if worst is not None and worst[1] > ticks / 2:
        tables = ("[signals.wheel_speed_rear_left] / [signals.wheel_speed_rear_right]"
                  if worst[0] == "vehicle_speed" and "vehicle_speed" not in config.inputs
                  else f"[signals.{worst[0]}]")  # (a speed made of the rear wheels)
        return (f"{worst[0]} implausible on {worst[1]} of {ticks} ticks, values no car makes: "
                f"its scale or offset in {tables} (smo-can inspect on this log names the "
                "fix)")
    if counters.mapping_fault_ticks > ticks / 2:
        return (f"the inputs contradict each other on {counters.mapping_fault_ticks} of {ticks} "
                "ticks: a sign or a scale (smo-can inspect on this log names the fix)")
    if counters.input_fault_ticks > ticks / 2:
        return (f"inputs lost on {counters.input_fault_ticks} of {ticks} ticks (the rejects and "
                "periods above say which; smo-can inspect on this log)")
    return ("the observer never had the driving it needs to converge (above its minimum speed, "
            "some straight or steady driving); smo-can inspect on this log checks the inputs")


def _findings(findings: EstimatorFindings, clipped: dict[str, int]) -> str:
    """`` (stuck: yaw_rate 120)`` when an input's value stayed while the car moved, ``clipped:
    lateral_acceleration N`` when it sat on its signal's range end, ``implausible:
    lateral_acceleration N`` for values no car makes (``inconsistent: a_y / u r N`` ticks),
    ``drifting: yaw_rate N`` when the yaw rate walked away from steering and a_y."""
    parts = [f"stuck: {', '.join(f'{k} {v}' for k, v in findings.stuck)}"] if findings.stuck else []
    if findings.implausible:
        parts.append(f"implausible: {', '.join(f'{k} {v}' for k, v in findings.implausible)}")
    if findings.inconsistent_ticks:
        parts.append(f"inconsistent: a_y / u r {findings.inconsistent_ticks}")
    if clipped:
        parts.append(f"clipped: {', '.join(f'{k} {v}' for k, v in clipped.items())}")
    if findings.drifting_ticks:
        parts.append(f"drifting: yaw_rate {findings.drifting_ticks}")
    return f" ({'; '.join(parts)})" if parts else ""


def _outputs(logs: list[str], target: str | None, suffix: str, option: str) -> list[str | None]:
    if target is None:
        return [None] * len(logs)
    if len(logs) == 1:
        return [target]
    if target == STDOUT:
        raise ConfigError(f"{option} -: standard output takes one log, not {len(logs)}; name a "
                          "directory for one file per log")
    path = Path(target)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{option} {target}: with {len(logs)} logs {option} names a directory "
                          "(one file per log), but this is an existing file")
    if not path.parent.is_dir():
        raise ConfigError(f"{option} {target}: directory {path.parent} does not exist")
    return [str(path / (label + suffix)) for label in log_labels(logs)]


def _run(args: argparse.Namespace) -> int:
    logs: list[str] = args.logs
    config = load_can(args.config)  # fail fast on a bad config, before any process starts
    vehicles = [vehicle_beside(log, args.vehicle) for log in logs]
    loaded = {path: load_vehicle(path) for path in dict.fromkeys(vehicles)}
    if args.learned_toml is not None:
        _check_learned_toml(args.learned_toml, logs, args.estimator, loaded[vehicles[0]],
                            vehicles[0])
    if args.csv == STDOUT and args.output == STDOUT:
        raise ConfigError("--csv - and -o -: only one output can go to standard output")
    if len(logs) == 1:  # (with several, --csv names a directory)
        check_csv_output(args.csv, "--csv")
    csvs = _outputs(logs, args.csv, ".csv", "--csv")
    outs = _outputs(logs, args.output, ".log", "-o")
    for target in (args.csv, args.output):
        if target is not None and len(logs) > 1:
            os.makedirs(target, exist_ok=True)  # its parent exists (checked above)
    check_outputs([*csvs, *outs, args.learned_toml],
                  [*logs, args.config, *vehicles, *config_files(config)])
    for out in outs:
        if out is not None and out != STDOUT:
            check_log_writable(out)  # on the user's path, not the temporary file's
    labels = log_labels(logs)
    if args.scheduler is not None:
        from smo_can.tuning.fleet import replay_logs

        remote = replay_logs(logs, vehicles=[loaded[path] for path in vehicles], names=labels,
                             can_config=config, estimator=args.estimator, rate=args.rate,
                             max_gap=args.max_gap, encode_frames=args.output is not None,
                             input_channel=args.input_channel, scheduler=args.scheduler)
        results = [replay_one(log, args, c, o, label, r)
                   for log, c, o, label, r in zip(logs, csvs, outs, labels, remote, strict=True)]
    elif len(logs) == 1:
        results = [replay_one(logs[0], args, csvs[0], outs[0], labels[0])]
    else:
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            results = list(pool.map(replay_one, logs, [args] * len(logs), csvs, outs, labels))
    report = sys.stderr if STDOUT in (args.csv, args.output) else sys.stdout
    for line, _, _, _ in results:
        print(line, file=report)
    scores = [score for _, score, _, _ in results if score is not None]
    if scores:
        print(score_table(scores), file=report)
    return 0


def add_subparser(subparsers: Any) -> None:
    """Register ``replay``."""
    parser = add_verb(subparsers, "replay", "replay CAN logs through the daemon's tick code",
                      __doc__)
    defaults = DaemonSettings()
    parser.add_argument("logs", nargs="+", metavar="LOG",
                        help="CAN log(s), any format python-can reads")
    parser.add_argument("--vehicle", help="vehicle TOML for every log (default: LOG.toml beside "
                                          "each log, else the embedded sedan)")
    add_can_arguments(parser)
    parser.add_argument("--estimator", default=defaults.estimator, choices=list(ESTIMATORS),
                        help="estimator to run")
    parser.add_argument("--rate", type=rate_type, default=defaults.rate,
                        help="loop rate [Hz], 1 to 1000")
    parser.add_argument("--max-gap", type=gap_type, default=MAX_GAP,
                        help="a longer silence of a log's clock [s] is bridged (no ticks "
                             "for it); at most 60")
    add_input_channel_argument(parser)
    parser.add_argument("--csv", help="estimate CSV ('-': stdout; a directory with several logs)")
    parser.add_argument("-o", "--output",
                        help="output frames log, any format python-can writes ('-': candump -L "
                             "on stdout; a directory with several logs)")
    parser.add_argument("--learned-toml", metavar="TOML",
                        help="with one log: write the vehicle TOML with the linear-range "
                             "cornering stiffnesses the smo learned on it")
    parser.add_argument("--channel", default=defaults.channel,
                        help="channel name of written frames")
    parser.add_argument("--jobs", type=jobs_type, default=min(os.cpu_count() or 1, 256),
                        help="parallel processes for several logs (default: one per core)")
    parser.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                        help="replay on the Dask cluster of this scheduler (smo-can[cluster]), "
                             "one task per log; the logs are read and the outputs written here")
    parser.set_defaults(func=_run)
