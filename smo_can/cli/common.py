"""Helpers shared by the sub-commands (formatting, common arguments)."""

from __future__ import annotations

import argparse
import math
import re
import shutil
import sys
import tempfile
from collections.abc import Callable, Collection, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from smo_can.can import config as can_config
from smo_can.can.config import CanConfig
from smo_can.can.inspect import OTHER_TWO, unit_factor, wheels_settle
from smo_can.can.periods import by_message
from smo_can.can.replay import MAX_GAP_LIMIT, ReplayRun, describe_discontinuities
from smo_can.can.tick import TickProcessor
from smo_can.errors import ConfigError
from smo_can.estimation.consistency import Finding
from smo_can.exit_codes import (
    COMMON_EXITS,
    DAEMON_STOPPED,
    EXIT_BUS,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    MEANINGS,
)
from smo_can.io.drive_csv import TIME_LIMIT
from smo_can.io.files import output_path, same_file
from smo_can.io.vehicle_toml import load_vehicle
from smo_can.scoring.evaluate import DriveScore

MAX_RATE = 1000.0
"""Highest loop / sampling rate [Hz] the CLI accepts (1 ms ticks)."""
MIN_RATE = 1.0
MAX_JOBS = 256
STDOUT = "-"
"""An output path of '-' means standard output."""


def exit_meaning(code: int, codes: Collection[int]) -> str:
    """What ``code`` means in the help of a verb that returns ``codes``
    (:data:`smo_can.exit_codes.MEANINGS`; 0 of a verb that can return EXIT_BUS, i.e. runs
    the daemon: :data:`~smo_can.exit_codes.DAEMON_STOPPED`)."""
    if code == EXIT_OK and EXIT_BUS in codes:
        return DAEMON_STOPPED
    return MEANINGS[code]


def exit_codes_epilog(codes: Collection[int]) -> str:
    """The "exit codes:" list that ends a verb's --help: ``codes`` in increasing order, each
    with its meaning (:func:`exit_meaning`)."""
    return "\n".join(["exit codes:", *(f"  {code}  {exit_meaning(code, codes)}"
                                       for code in sorted(codes))])


def every_exit_code(returned_by: Mapping[int, Sequence[str]], verbs: Sequence[str]) -> str:
    """The "exit codes:" list of the top-level --help: every code of
    :data:`smo_can.exit_codes.MEANINGS` with the ``verbs`` that return it (``returned_by``)
    where they are not all."""
    lines = ["exit codes:"]
    for code, meaning in sorted(MEANINGS.items()):
        names = [verb for verb in verbs if verb in returned_by.get(code, ())]
        others = [verb for verb in verbs if verb not in names]
        note = ("" if not others else f" ({', '.join(names)})" if len(names) <= len(others)
                else f" (all verbs but {', '.join(others)})")
        lines.append(f"  {code}  {meaning}{note}")
    return "\n".join(lines)


class HelpFormatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """The description as written, every option's default appended (taken from the parser, so
    never typed twice; no default shown for flags and options without one)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        if ("%(default)" in text or default is None or default is False
                or default is argparse.SUPPRESS or isinstance(default, list)
                or not action.option_strings):
            return text
        return text + " (default: %(default)s)"


def _cell(value: float) -> str:
    return "-" if math.isnan(value) else f"{value:.2f}"


def score_table(scores: Iterable[DriveScore], *, markdown: bool = False) -> str:
    """A table of scores: rear and body slip RMS/peak [deg], bias RMS [m/s^2]."""
    header: Sequence[str] = (
        "drive", "estimator", "rear slip RMS [deg]", "rear slip peak [deg]",
        "body slip RMS [deg]", "body slip peak [deg]", "bias RMS [m/s^2]", "scored",
    )
    rows = [
        (
            s.drive, s.estimator, _cell(s.rear_slip_rms_deg), _cell(s.rear_slip_peak_deg),
            _cell(s.body_slip_rms_deg), _cell(s.body_slip_peak_deg), _cell(s.bias_rms),
            f"{100.0 * s.scored_fraction:.0f}%",
        )
        for s in scores
    ]
    if markdown:
        lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(row) + " |" for row in rows]
        return "\n".join(lines)
    widths = [max(len(str(c)) for c in column) for column in zip(header, *rows, strict=True)]
    fmt = "  ".join(f"{{:<{w}}}" if i < 2 else f"{{:>{w}}}" for i, w in enumerate(widths))
    return "\n".join(fmt.format(*row) for row in [tuple(header), *rows])


def add_can_arguments(parser: object) -> None:
    """--config (the CAN mapping TOML) for the CAN verbs."""
    parser.add_argument(  # type: ignore[attr-defined]
        "--config", help="CAN config TOML (default: the bundled dbc/smo_can.toml for "
        "dbc/smo_can.dbc)"
    )


def number_type(name: str, check: Callable[[float], bool], allowed: str
                ) -> Callable[[str], float]:
    """An argparse type: a finite number that passes ``check``, else a message naming the
    text and ``allowed``."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if "_" in text or not math.isfinite(value) or not check(value):
            raise argparse.ArgumentTypeError(f"{text!r}: expected {allowed}")
        return value

    parse.__name__ = name  # argparse names the type in its message
    return parse


rate_type = number_type("rate", lambda v: MIN_RATE <= v <= MAX_RATE,
                         f"a rate from {MIN_RATE:g} to {MAX_RATE:g} Hz")
"""``--rate``: 1 to 1000 Hz."""
start_type = number_type("start", lambda v: abs(v) <= TIME_LIMIT,
                          f"a finite time within +-{TIME_LIMIT:g} s")
"""``--start``: a finite timestamp [s]."""
gap_type = number_type("gap", lambda v: 0.0 < v <= MAX_GAP_LIMIT,
                        f"a positive time up to {MAX_GAP_LIMIT:g} s")
"""``--max-gap``: seconds, at most 60 (a silence is replayed tick by tick)."""


def seed_type(text: str) -> int:
    """``--seed``: a drive's noise seed, a whole number >= 0 (numpy's generators take no
    negative one: -5 was an internal error)."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a whole number >= 0")
    return value


def jobs_type(text: str) -> int:
    """``--jobs``: 1 to 256 processes."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if not 1 <= value <= MAX_JOBS:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a whole number of processes "
                                         f"from 1 to {MAX_JOBS}")
    return value


def config_files(config: CanConfig) -> list[Path]:
    """The files a CAN configuration was read from (never to be overwritten)."""
    return [p for p in (Path(config.source), config.dbc_path, config.output_dbc_path)
            if p is not None]


def load_can(config: str | Path | None, dbc: str | Path | None = None, *,
             warn: bool = True) -> CanConfig:
    """The CAN config (:func:`smo_can.can.config.load_can`); its warnings (what a published
    DBC lacks or gets wrong) on stderr unless ``warn`` is False."""
    loaded = can_config.load_can(config, dbc)
    if warn:
        for warning in loaded.warnings:
            print(f"smo-can: warning: {warning}", file=sys.stderr)
    return loaded


def add_input_channel_argument(parser: argparse.ArgumentParser) -> None:
    """--input-channel: the bus to read in a capture of several (candump -L any)."""
    parser.add_argument(
        "--input-channel", metavar="CHANNEL",
        help="read only this channel of the log (a capture of several buses, candump -L any; "
             "default: any, but a mapped ID on two channels is refused)")


def frames_summary(result: ReplayRun, processor: TickProcessor) -> str:
    """How a log's frames went: read, accepted, rejected by class, left out by ID and
    channel (the look-alikes among them)."""
    d = processor.decoder.counters
    frames = result.log_frames
    other_ids = d.ignored + (frames.other_ids if frames is not None else 0)
    lookalikes = d.lookalikes + (frames.lookalikes if frames is not None else 0)
    classes = ", ".join(f"{k} {v}" for k, v in d.rejects.items() if v)
    text = (f"frames in {result.frames_in_log} (accepted {d.accepted}, rejected {d.rejected}"
            + (f": {classes}" if classes else "")
            + f"; ignored {other_ids}, of which {lookalikes} 11/29-bit look-alikes")
    if frames is not None and frames.other_channels:
        text += f"; {frames.other_channels} on channels other than {frames.channel}"
    return text + ")"


def decoding_lines(log: str, result: ReplayRun, processor: TickProcessor) -> list[str]:
    """What a log's decoding found worth a line: each kind of reject with its message,
    signal and first value, the periods measured, the frames dropped for their timestamp,
    the jumps."""
    lines = describe_discontinuities(log, result.discontinuities)
    if result.dropped.total:
        lines.append(f"{log}: {result.dropped.describe()}")
    lines += [f"{log}: rejected {line}" for line in
              processor.decoder.counters.describe_rejects()]
    lines += [f"{log}: {measured.describe(roles)}"
              for measured, roles in by_message(result.measured.values())
              if measured.expected is None or measured.mismatch]
    lines += [f"{log}: {role}: no period: the log has too few of its frames to measure one "
              "(never fresh; give period in its [messages] table)"
              for role in processor.decoder.unmeasured_roles()]
    if processor.counters.mapping_fault_ticks:
        lines.append(f"{log}: {processor.counters.mapping_fault_ticks} ticks flagged invalid: the "
                     "inputs contradict each other (run smo-can inspect on this log)")
    for finding in processor.mapping_findings:
        fix = _scale_fix(finding.role, finding.kind, finding.factor,
                         _offset(processor, finding.role))
        what = ("the data contradict themselves" if finding.kind == "contradiction" else
                f"{finding.kind} contradicted by the data")
        lines.append(f"{log}: mapping: {finding.role}: {what} ({finding.evidence}); {fix}"
                     f"{_unless(processor, finding)}")
    return lines


def _unless(processor: TickProcessor, finding: Finding) -> str:
    """inspect's caveat on one sign of three flipped, which reads as the other two flipped
    together unless the rear wheels settle it (a newcomer followed replay's 'multiply its
    scale by -1' on a yaw rate whose steering and a_y were the flipped ones)."""
    consistency = processor.consistency  # (None from a cluster's worker: the caveat stands)
    if finding.kind != "sign" or finding.role not in OTHER_TWO or (
            consistency is not None and wheels_settle(consistency.checks(), finding.role)):
        return ""
    first, second = OTHER_TWO[finding.role]
    return (f"; unless {first} and {second} are both flipped instead: check one sign on a "
            "known left turn (the steering wheel turned left reads positive)")


def _offset(processor: TickProcessor, role: str) -> float:
    """The mapping's offset of ``role`` [SI unit] (0 where it maps none)."""
    mapping = processor.config.inputs.get(role)
    return 0.0 if mapping is None else mapping.offset


def _scale_fix(role: str, kind: str, factor: float, offset: float = 0.0) -> str:
    """What to do of a mapping finding's factor: a gain near a unit conversion is that
    conversion (as inspect snaps it: a steering in degrees read as radians measured 1/60,
    which left 4.5% if followed); the role's nonzero ``offset`` is multiplied with it (SI =
    DBC value x scale + offset)."""
    if kind == "contradiction":  # (the fast check: inspect's pairs need 10 s of corners)
        return ("a sign flipped, or a unit: smo-can inspect on a capture with corners both "
                "ways (10 s of them) names which")
    if kind not in ("sign", "gain"):  # stuck, unrelated: no factor fixes it
        return "find which signal is wrong: smo-can inspect on this log names it"
    unit = unit_factor(role, abs(factor)) if kind == "gain" else None
    what = "its scale" if offset == 0.0 else "its scale and its offset"
    # (a gain's offset may have been right, a scale typo: the median tells, which inspect has)
    which = "" if offset == 0.0 or kind != "gain" else (
        " (its offset too unless it was right: smo-can inspect on this log says which)")
    if unit is None:
        return f"multiply {what} by {factor:.3g}{which}"
    known, (source, read_as) = unit
    sign = -1.0 if factor < 0.0 else 1.0
    return (f"multiply {what} by {known * sign:.6g} (the signal is in {source}, read as "
            f"{read_as}; smo-can inspect names the scale){which}")


def check_csv_output(path: str | Path | None, option: str) -> None:
    """Refuse a CSV output named ``.gz``: it would be written plain under a gzip name (no
    verb reads a compressed CSV back; compress it afterwards)."""
    if path is not None and str(path) != STDOUT and str(path).lower().endswith(".gz"):
        raise ConfigError(f"{option} {path}: CSV outputs are written plain, not gzip-compressed; "
                          "name it .csv (and compress it afterwards if you want)")


def check_outputs(outputs: Iterable[str | Path | None],
                  inputs: Iterable[str | Path | None]) -> None:
    """Before any work: refuse an output that is an input, that another output also names,
    that is a directory, or whose directory does not exist."""
    sources = [Path(p) for p in inputs if p is not None]
    taken: list[Path] = []
    for output in outputs:
        if output is None or str(output) == STDOUT:
            continue
        path = Path(output)
        for source in sources:
            if same_file(path, source):
                raise ConfigError(f"{path}: output file is also an input ({source}); "
                                  "refusing to overwrite it, choose another output path")
        for other in taken:
            if same_file(path, other):
                raise ConfigError(f"{path}: two outputs would be written to this file")
        taken.append(path)
        try:
            is_directory = path.is_dir()
        except OSError as exc:  # (e.g. a name longer than the file system allows)
            raise ConfigError(f"{path}: not a usable output path: {exc.strerror}") from None
        if is_directory:
            raise ConfigError(f"{path}: is a directory, expected an output file path")
        directory = path.parent if str(path.parent) else Path(".")
        if not directory.is_dir():
            raise ConfigError(f"{path}: output directory {directory} does not exist")


def check_replaceable(path: str | Path, text: str, what: str, otherwise: str,
                      written_before: Callable[[str], bool] | None = None) -> None:
    """Before any work: refuse to replace a file at ``path`` unless it holds ``text``, what
    would be written there (``what``: a re-run's own output), or a content
    ``written_before`` says is this verb's own, untouched (a draft an older version wrote);
    another content is a user's (an edited mapping, their vehicle TOML). ``otherwise``: what
    to do instead. A FIFO or a device is not read (reading one hung; :func:`atomic_output`
    writes through it)."""
    path = Path(path)
    try:
        if not path.is_file():  # (missing, a FIFO, a device: nothing of the user's replaced)
            return
        existing = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: {what} would replace it, and it cannot be read to tell "
                          f"whether it is one written before ({exc})") from None
    if existing != text and not (written_before is not None and written_before(existing)):
        raise ConfigError(f"{path}: exists and is not {what} (edited, or a file of your own?): "
                          f"refusing to replace it; {otherwise}")


@contextmanager
def atomic_output(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` (same name ending, so the same log format) that
    replaces ``path`` when the block succeeds and is removed when it fails; a FIFO or a
    character device is written through, never replaced
    (:func:`smo_can.io.files.output_path`)."""
    with output_path(path) as temporary:
        yield temporary


def plain(text: str | None) -> str:
    """A module docstring as --help text: no reStructuredText markup (``x``, :func:`x`)."""
    text = re.sub(r":[a-z]+:`~?([^`]+)`", r"\1", text or "")
    return text.replace("``", "")


def add_verb(subparsers: Any, name: str, summary: str, doc: str | None,
             exits: Collection[int] = COMMON_EXITS) -> argparse.ArgumentParser:
    """A sub-command's parser: the module docstring as its description (plain text), every
    option's default shown (:class:`HelpFormatter`), the exit codes it returns (``exits``,
    :mod:`smo_can.exit_codes`) in the epilog (:func:`set_exits`)."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        name, help=summary, description=plain(doc), formatter_class=HelpFormatter,
    )
    set_exits(parser, exits)
    return parser


def set_exits(parser: argparse.ArgumentParser, exits: Collection[int]) -> None:
    """A verb's exit codes: its epilog (:func:`exit_codes_epilog`), and ``exit_codes`` among
    its defaults (the top-level help names the verbs of each code from them)."""
    exits = {*exits, EXIT_INTERNAL}  # (any verb may meet a bug)
    if EXIT_BUS not in exits:  # Ctrl-C: the daemon's verbs stop cleanly on it (0)
        exits.add(EXIT_INTERRUPTED)
    parser.epilog = exit_codes_epilog(exits)
    parser.set_defaults(exit_codes=tuple(sorted(exits)))


@contextmanager
def output_file(path: str | Path, stdout_suffix: str = ".csv") -> Iterator[Path]:
    """Like :func:`atomic_output`, but ``-`` writes to standard output: a temporary file
    (named ``*stdout_suffix``: ``.log`` gives a candump -L log) is filled by the block and
    copied to stdout when it succeeds."""
    if str(path) != STDOUT:
        with atomic_output(path) as temporary:
            yield temporary
        return
    with tempfile.TemporaryDirectory(prefix="smo-can-") as directory:
        temporary = Path(directory) / f"stdout{stdout_suffix}"
        yield temporary
        sys.stdout.flush()
        with temporary.open("rb") as handle:
            shutil.copyfileobj(handle, sys.stdout.buffer)
        sys.stdout.buffer.flush()


__all__ = [
    "STDOUT",
    "HelpFormatter",
    "add_can_arguments",
    "add_input_channel_argument",
    "add_verb",
    "atomic_output",
    "check_csv_output",
    "check_outputs",
    "config_files",
    "decoding_lines",
    "every_exit_code",
    "exit_codes_epilog",
    "exit_meaning",
    "frames_summary",
    "gap_type",
    "jobs_type",
    "load_can",
    "load_vehicle",
    "number_type",
    "output_file",
    "plain",
    "rate_type",
    "score_table",
    "set_exits",
    "start_type",
]
