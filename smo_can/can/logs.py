"""CAN log files through python-can's readers and writers (format by file suffix)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import can

from smo_can.errors import ConfigError

READ_SUFFIXES = (".log", ".asc", ".blf", ".csv", ".trc", ".mf4", ".db")
"""Formats python-can reads (candump -L, Vector ASC/BLF, CSV, PCAN TRC, ASAM MDF, SQLite)."""


def read_log(path: str | Path) -> Iterator[can.Message]:
    """Every message of a log file, in file order."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{path}: log file not found")
    suffix = path.suffix.lower()
    if suffix not in READ_SUFFIXES:
        raise ConfigError(f"{path}: unknown log format {suffix!r}; expected one of "
                          f"{', '.join(READ_SUFFIXES)}")
    try:
        reader = can.LogReader(str(path))
    except (ValueError, ImportError, OSError) as exc:
        raise ConfigError(f"{path}: cannot read log: {exc}") from None
    try:
        yield from reader
    finally:
        stop = getattr(reader, "stop", None)
        if callable(stop):
            stop()


def open_log_writer(path: str | Path) -> can.Listener:
    """A python-can writer for ``path`` (``.log`` is candump -L, ``.asc``, ``.blf`` ...)."""
    try:
        return can.Logger(str(path))
    except (ValueError, ImportError, OSError) as exc:
        raise ConfigError(f"{path}: cannot write log: {exc}") from None


def frame(arbitration_id: int, data: bytes, timestamp: float, channel: str,
          *, is_extended_id: bool = False) -> can.Message:
    """A python-can message for a frame we send (classic CAN, transmitted)."""
    return can.Message(timestamp=timestamp, arbitration_id=arbitration_id, data=data,
                       is_extended_id=is_extended_id, channel=channel, is_rx=False)
