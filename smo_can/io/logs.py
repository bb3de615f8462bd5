"""CAN log files through python-can's readers and writers (format by file suffix).

Every format python-can reads (``can.LogReader``) and writes (``can.Logger``) is
accepted, with the set of suffixes taken from python-can itself (plugins
included), each also gzip-compressed (``drive.asc.gz``): candump -L ``.log``,
Vector ``.asc`` / ``.blf``, python-can ``.csv``, PCAN ``.trc``, SQLite ``.db``
and ASAM ``.mf4`` (python-can needs asammdf for it: ``pip install
'smo-can[mf4]'``). candump ``.log`` is read in bulk by :mod:`smo_can.io.candump`
(stricter than python-can's reader, faster, and an error names the line); the other text
formats go through python-can's readers fed line by line, so that an error
names the line too; the binary formats through ``can.LogReader``.

Reading never raises anything but :class:`ConfigError` for a bad file: any
parse error of python-can's readers (a malformed candump line, a bad ASC, a
random or truncated BLF) names the file, the line where known, and the format
expected.
"""

from __future__ import annotations

import gzip
import importlib.util
import time
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any, cast

import can

from smo_can.errors import ConfigError
from smo_can.io.candump import CANDUMP_FORMAT, read_candump
from smo_can.io.drive_csv import SENSOR_COLUMNS
from smo_can.io.estimate_csv import ESTIMATE_COLUMNS
from smo_can.io.frame_filter import FrameFilter

__all__ = ["COMPRESSED", "READ_SUFFIXES", "WRITE_SUFFIXES", "FrameFilter", "check_log_writable",
           "frame", "log_format", "open_log_writer", "read_log"]

COMPRESSED = ".gz"
"""A log's suffix after its format's for a gzip-compressed log (``drive.blf.gz``)."""


def _python_can_suffixes(kind: str) -> tuple[str, ...]:
    """The suffixes python-can's LogReader (``"reader"``) or Logger (``"writer"``) knows."""
    from can.io import logger, player

    if kind == "reader":
        player._update_reader_plugins()
        return tuple(sorted(player.MESSAGE_READERS))
    logger._update_writer_plugins()
    return tuple(sorted(s for s in logger.MESSAGE_WRITERS if s != ".txt"))  # .txt: a printout


READ_SUFFIXES = _python_can_suffixes("reader")
"""Formats python-can reads (candump -L, Vector ASC/BLF, CSV, PCAN TRC, ASAM MDF, SQLite
and any plugin's), each also as ``SUFFIX.gz``."""
WRITE_SUFFIXES = _python_can_suffixes("writer")
"""Formats python-can writes, each also as ``SUFFIX.gz``."""
_FORMATS = {
    ".log": CANDUMP_FORMAT,
    ".asc": "a Vector ASC log",
    ".blf": "a Vector BLF log",
    ".csv": "python-can CSV 'timestamp,arbitration_id,extended,remote,error,dlc,data'",
    ".trc": "a PCAN TRC log",
    ".mf4": "an ASAM MDF4 log",
    ".db": "a python-can SQLite log",
}
_TEXT_READERS: dict[str, Any] = {
    ".asc": can.ASCReader,
    ".csv": can.CSVReader,
    ".trc": can.TRCReader,
}


def _filtered(path: Path, reader: Iterator[can.Message], frames: FrameFilter
              ) -> Iterator[can.Message]:
    """The messages of a python-can reader that ``frames`` keeps (the others counted)."""
    decide = frames.decide
    counts = [0, 0, 0, 0]
    try:
        for message in reader:
            decision = decide(path, message.arbitration_id, message.is_extended_id,
                              message.channel, message.is_error_frame)
            counts[decision] += 1
            if not decision:
                yield message
    finally:
        frames.count(counts)


def _lines(handle: IO[bytes], line: list[int]) -> Iterator[str]:
    """The UTF-8 lines of a binary file; ``line[0]`` is the number of the latest one."""
    for line[0], raw in enumerate(handle, start=1):
        yield raw.decode("utf-8")


def _line_text(path: Path, number: int, compressed: bool = False) -> str:
    """Line ``number`` of the log, quoted and shortened (``''`` where it cannot be read)."""
    try:
        with _open(path, compressed) as handle:
            for k, raw in enumerate(handle, start=1):
                if k == number:
                    text = raw.decode("utf-8", errors="backslashreplace").rstrip("\r\n")
                    return repr(text if len(text) <= 80 else text[:77] + "...")
    except (OSError, EOFError, zlib.error):  # a broken gzip stream: said by the caller
        pass
    return "''"


def log_format(path: str | Path) -> tuple[str, bool]:
    """(format suffix, gzip-compressed) of a log path: ``a.asc.gz`` -> (".asc", True)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == COMPRESSED:
        return Path(path.stem).suffix.lower(), True
    return suffix, False


def beside(path: str | Path, suffix: str) -> Path:
    """The file beside a log or drive with its format's suffix replaced by ``suffix``:
    ``drive.log`` and ``drive.log.gz`` -> ``drive.toml``."""
    path = Path(path)
    return (path.with_suffix("") if path.suffix.lower() == COMPRESSED else path).with_suffix(suffix)


def _open(path: Path, compressed: bool) -> IO[bytes]:
    return cast(IO[bytes], gzip.open(path, "rb")) if compressed else path.open("rb")


_OWN_CSVS = {
    f"{','.join(SENSOR_COLUMNS[:2])},".encode():
        "a drive CSV (smo-can's inputs and truth), not a CAN log: smo-can estimate and score "
        "read it, smo-can csv2log --config CAN.toml writes the CAN log of it",
    f"{','.join(ESTIMATE_COLUMNS[:2])},".encode():
        "an estimate CSV (smo-can's estimates), not a CAN log: smo-can score reads it",
}
"""The starts of the headers of smo-can's own CSVs (their first two columns), which are no
CAN logs (python-can's CSV has frames)."""


def _check_not_own_csv(path: Path, compressed: bool) -> None:
    """Refuse one of smo-can's own CSVs named as a CAN log, saying which verb reads it (its
    rows read as python-can's said 'too many values to unpack'). A FIFO is not sniffed: what
    this read took, the reader would miss."""
    try:
        if not path.is_file():
            return
        with _open(path, compressed) as handle:
            head = handle.readline(256)
    except (OSError, EOFError, zlib.error):
        return  # (the reader names what is wrong with the file)
    what = next((w for start, w in _OWN_CSVS.items() if head.startswith(start)), None)
    if what is not None:
        raise ConfigError(f"{path}: {what}")


def read_log(path: str | Path, frames: FrameFilter | None = None) -> Iterator[can.Message]:
    """Every message of a log file, in file order (those ``frames`` keeps, counting the
    others)."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{path}: log file not found")
    if path.is_dir():
        raise ConfigError(f"{path}: is a directory, expected a log file")
    suffix, compressed = log_format(path)
    if suffix not in READ_SUFFIXES:
        shown = suffix + COMPRESSED if compressed else suffix
        raise ConfigError(f"{path}: unknown log format {shown or path.name!r}; expected one of "
                          f"{', '.join(READ_SUFFIXES)} (python-can's readers), each also "
                          f"gzip-compressed as SUFFIX{COMPRESSED}")
    if suffix == ".csv":
        _check_not_own_csv(path, compressed)
    expected = _FORMATS.get(suffix, f"a {suffix} log python-can reads")
    if compressed:
        expected = f"gzip-compressed {expected}"
    line = [0]
    text = suffix in _TEXT_READERS or suffix == ".log"
    handle: IO[bytes] | None = None
    reader: Any
    try:
        if suffix == ".log":
            handle = _open(path, compressed)
            reader = read_candump(path, handle, frames)
        elif text:
            handle = _open(path, compressed)
            reader = _TEXT_READERS[suffix](_lines(handle, line))
        else:
            reader = can.LogReader(str(path))
            expected_size = getattr(reader, "file_size", 0)  # BLF: the header's file size
            if (not compressed and isinstance(expected_size, int)
                    and 0 < path.stat().st_size < expected_size):
                reader.stop()
                raise ConfigError(f"{path}: truncated: {path.stat().st_size} of the "
                                  f"{expected_size} bytes its header announces; expected "
                                  f"{expected}")
    except ConfigError:
        raise
    except UnicodeDecodeError as exc:
        if handle is not None:
            handle.close()
        raise ConfigError(f"{path}: line {line[0]}: not UTF-8 ({exc.reason}); expected "
                          f"{expected}") from None
    except ImportError as exc:  # MF4 without asammdf
        raise ConfigError(f"{path}: cannot read {suffix} logs: {exc}; install python-can's "
                          "optional dependency (for .mf4: pip install 'smo-can[mf4]')") from None
    except Exception as exc:  # python-can raises anything at all on a bad header
        if handle is not None:
            handle.close()
        raise ConfigError(f"{path}: cannot read log: {type(exc).__name__}: {exc}; expected "
                          f"{expected}") from None
    try:
        if frames is None or suffix == ".log":
            yield from reader
        else:
            yield from _filtered(path, reader, frames)
        if frames is not None:
            frames.check_channel(path)
    except ConfigError:
        raise
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: line {line[0]}: byte {exc.object[exc.start]:#04x} is not "
                          f"UTF-8; expected {expected}") from None
    except (OSError, EOFError, zlib.error) as exc:  # (gzip.BadGzipFile is an OSError)
        what = "not a complete gzip stream" if compressed else "cannot read"
        after = f" after line {line[0]}" if text and line[0] else ""
        raise ConfigError(f"{path}: {what}{after}: {type(exc).__name__}: {exc}; expected "
                          f"{expected}") from None
    except Exception as exc:  # python-can's parsers: ValueError, IndexError, struct.error ...
        where = (f"line {line[0]}: {_line_text(path, line[0], compressed)}" if text
                 else "cannot read")
        raise ConfigError(f"{path}: {where}: {type(exc).__name__}: {exc}; expected "
                          f"{expected}") from None
    finally:
        stop = getattr(reader, "stop", None)
        if callable(stop) and not text:
            stop()
        if handle is not None:
            handle.close()


def check_log_writable(path: str | Path) -> str:
    """The log format (suffix) python-can writes ``path`` in; a ConfigError naming ``path``
    when it has none (checked on the user's path before any work: the temporary file written
    in its place would name itself in the error)."""
    suffix, compressed = log_format(path)
    if suffix not in WRITE_SUFFIXES:
        shown = suffix + COMPRESSED if compressed else suffix
        raise ConfigError(f"{path}: unknown log format {shown or Path(path).name!r}; expected "
                          f"one of {', '.join(WRITE_SUFFIXES)} (python-can's writers), each also "
                          f"gzip-compressed as SUFFIX{COMPRESSED}")
    if suffix == ".mf4" and importlib.util.find_spec("asammdf") is None:
        raise ConfigError(f"{path}: cannot write .mf4 logs without the asammdf package: pip "
                          "install 'smo-can[mf4]'")
    return suffix


FD_DROPPING_SUFFIXES = (".trc",)
"""Formats whose python-can writer drops CAN FD frames (TRCWriter: "Logging CAN FD is not
implemented", once per frame, and an empty file). ``.csv`` and ``.db`` keep them but lose
the FD flag (replay still reads them: a classic frame of an FD message is accepted)."""


def check_fd_log(path: str | Path, messages: str) -> None:
    """ConfigError naming ``path`` when its format would drop the CAN FD frames of
    ``messages`` (their names, in words); checked before any work."""
    suffix, _ = log_format(path)
    if suffix in FD_DROPPING_SUFFIXES:
        raise ConfigError(f"{path}: python-can's {suffix} writer drops CAN FD frames, and "
                          f"{messages} are CAN FD; write .log (candump -L), .asc or .blf")


class _DrainedSqliteWriter(can.Listener):
    """python-can's SqliteWriter, stopped only once its queue is empty: its ``stop`` ends the
    writer thread after the batch in hand, and what was still queued is lost (python-can
    4.6: 501 of 5000 frames written at once)."""

    def __init__(self, writer: can.SqliteWriter) -> None:
        self._writer = writer

    def on_message_received(self, msg: can.Message) -> None:
        self._writer.on_message_received(msg)

    def stop(self) -> None:
        writer = self._writer
        thread = getattr(writer, "_writer_thread", None)
        while not writer.buffer.empty() and (thread is None or thread.is_alive()):
            time.sleep(0.005)  # the writer thread drains it in batches
        writer.stop()


def open_log_writer(path: str | Path) -> can.Listener:
    """A python-can writer for ``path`` (can.Logger: ``.log`` is candump -L, ``.asc``,
    ``.blf``, ``.csv``, ``.trc``, ``.db``, ``.mf4``, each also ``SUFFIX.gz``)."""
    suffix = check_log_writable(path)
    try:
        writer = can.Logger(str(path))
        return _DrainedSqliteWriter(writer) if isinstance(writer, can.SqliteWriter) else writer
    except (ImportError, NotImplementedError) as exc:  # (.mf4 without asammdf: the latter)
        raise ConfigError(f"{path}: cannot write {suffix} logs: {exc}; install python-can's "
                          "optional dependency (for .mf4: pip install 'smo-can[mf4]')") from None
    except (ValueError, OSError, TypeError) as exc:
        raise ConfigError(f"{path}: cannot write log: {exc}") from None


def frame(arbitration_id: int, data: bytes, timestamp: float, channel: str,
          *, is_extended_id: bool = False, is_fd: bool = False) -> can.Message:
    """A python-can message for a frame we send (transmitted; ``is_fd``: a CAN FD one)."""
    return can.Message(timestamp=timestamp, arbitration_id=arbitration_id, data=data,
                       is_extended_id=is_extended_id, is_fd=is_fd, channel=channel, is_rx=False)
