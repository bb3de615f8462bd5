"""CAN log files through python-can's readers and writers (format by file suffix).

Reading never raises anything but :class:`ConfigError` for a bad file: text
formats are read as UTF-8 line by line (an error names the line), and any
parse error of python-can's readers (a malformed candump line, a bad ASC, a
random or truncated BLF) names the file, the line where known, and the format
expected.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import can

from smo_can.errors import ConfigError

READ_SUFFIXES = (".log", ".asc", ".blf", ".csv", ".trc", ".mf4", ".db")
"""Formats python-can reads (candump -L, Vector ASC/BLF, CSV, PCAN TRC, ASAM MDF, SQLite)."""
_FORMATS = {
    ".log": "candump -L lines '(timestamp) channel ID#DATA' (hex ID, hex data)",
    ".asc": "a Vector ASC log",
    ".blf": "a Vector BLF log",
    ".csv": "python-can CSV 'timestamp,arbitration_id,extended,remote,error,dlc,data'",
    ".trc": "a PCAN TRC log",
    ".mf4": "an ASAM MDF4 log",
    ".db": "a python-can SQLite log",
}
_TEXT_READERS: dict[str, Any] = {
    ".log": can.CanutilsLogReader,
    ".asc": can.ASCReader,
    ".csv": can.CSVReader,
    ".trc": can.TRCReader,
}


def _lines(handle: IO[bytes], line: list[int]) -> Iterator[str]:
    """The UTF-8 lines of a binary file; ``line[0]`` is the number of the latest one."""
    for line[0], raw in enumerate(handle, start=1):
        yield raw.decode("utf-8")


def _line_text(path: Path, number: int) -> str:
    with path.open("rb") as handle:
        for k, raw in enumerate(handle, start=1):
            if k == number:
                text = raw.decode("utf-8", errors="backslashreplace").rstrip("\r\n")
                return repr(text if len(text) <= 80 else text[:77] + "...")
    return "''"


def read_log(path: str | Path) -> Iterator[can.Message]:
    """Every message of a log file, in file order."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{path}: log file not found")
    if path.is_dir():
        raise ConfigError(f"{path}: is a directory, expected a log file")
    suffix = path.suffix.lower()
    if suffix not in READ_SUFFIXES:
        raise ConfigError(f"{path}: unknown log format {suffix!r}; expected one of "
                          f"{', '.join(READ_SUFFIXES)}")
    expected = _FORMATS[suffix]
    line = [0]
    text = suffix in _TEXT_READERS
    handle: IO[bytes] | None = None
    try:
        if text:
            handle = path.open("rb")
            reader = _TEXT_READERS[suffix](_lines(handle, line))
        else:
            reader = can.LogReader(str(path))
            expected_size = getattr(reader, "file_size", 0)  # BLF: the header's file size
            if isinstance(expected_size, int) and 0 < path.stat().st_size < expected_size:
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
    except Exception as exc:  # python-can raises anything at all on a bad header
        if handle is not None:
            handle.close()
        raise ConfigError(f"{path}: cannot read log: {type(exc).__name__}: {exc}; expected "
                          f"{expected}") from None
    try:
        yield from reader
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: line {line[0]}: byte {exc.object[exc.start]:#04x} is not "
                          f"UTF-8; expected {expected}") from None
    except Exception as exc:  # python-can's parsers: ValueError, IndexError, struct.error ...
        where = f"line {line[0]}: {_line_text(path, line[0])}" if text else "cannot read"
        raise ConfigError(f"{path}: {where}: {type(exc).__name__}: {exc}; expected "
                          f"{expected}") from None
    finally:
        stop = getattr(reader, "stop", None)
        if callable(stop) and not text:
            stop()
        if handle is not None:
            handle.close()


def open_log_writer(path: str | Path) -> can.Listener:
    """A python-can writer for ``path`` (``.log`` is candump -L, ``.asc``, ``.blf`` ...)."""
    try:
        return can.Logger(str(path))
    except (ValueError, ImportError, OSError, TypeError) as exc:
        raise ConfigError(f"{path}: cannot write log: {exc}") from None


def frame(arbitration_id: int, data: bytes, timestamp: float, channel: str,
          *, is_extended_id: bool = False) -> can.Message:
    """A python-can message for a frame we send (classic CAN, transmitted)."""
    return can.Message(timestamp=timestamp, arbitration_id=arbitration_id, data=data,
                       is_extended_id=is_extended_id, channel=channel, is_rx=False)
