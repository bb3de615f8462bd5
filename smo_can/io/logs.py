"""CAN log files through python-can's readers and writers (format by file suffix).

Every format python-can reads (``can.LogReader``) and writes (``can.Logger``) is
accepted, with the set of suffixes taken from python-can itself (plugins
included), each also gzip-compressed (``drive.asc.gz``): candump -L ``.log``,
Vector ``.asc`` / ``.blf``, python-can ``.csv``, PCAN ``.trc``, SQLite ``.db``
and ASAM ``.mf4`` (python-can needs asammdf for it: ``pip install
'smo-can[mf4]'``). candump ``.log`` is parsed here (stricter than python-can's
reader, about twice as fast, and an error names the line); the other text
formats go through python-can's readers fed line by line, so that an error
names the line too; the binary formats through ``can.LogReader``.

Reading never raises anything but :class:`ConfigError` for a bad file: any
parse error of python-can's readers (a malformed candump line, a bad ASC, a
random or truncated BLF) names the file, the line where known, and the format
expected.
"""

from __future__ import annotations

import gzip
import re
from collections.abc import Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, cast

import can

from smo_can.errors import ConfigError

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
    ".log": "candump -L lines '(timestamp) channel ID#DATA' (hex ID, hex data)",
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


_CANDUMP = re.compile(
    rb"\(([^()\s]+)\)[ \t]+(\S+)[ \t]+([0-9A-Fa-f]{1,8})#"
    rb"(?:(#[0-9A-Fa-f])?((?:[0-9A-Fa-f]{2}){0,64})|[Rr]([0-9]?))"
    rb"(?:[ \t]+([RrTt]))?\s*\Z"
)
"""One candump -L line: (timestamp) channel ID#DATA, ID##F DATA (CAN FD), ID#R[dlc], [R|T]."""
_DIRECTIONS = (b"R", b"T", b"r", b"t")
_CAN_ERR_FLAG = 0x20000000
_CAN_ERR_BUSERROR = 0x00000080


KEEP, OTHER_ID, LOOKALIKE, OTHER_CHANNEL = range(4)
"""What :meth:`FrameFilter.decide` says of a frame: read it, or why not."""


@dataclass
class FrameFilter:
    """Which frames of a log are read, and what was left out.

    A real bus carries mostly frames no mapping uses (three quarters on a Toyota's
    powertrain bus): they are counted, not parsed into messages. A capture of several
    buses (``candump -L any``) is read on one ``channel``; without one, a kept ID seen on
    two channels is refused, naming them (which bus is the car's cannot be guessed).
    """

    ids: Collection[tuple[int, bool]] | None = None
    """(ID, 29-bit flag) of the frames to keep (None: every frame); error frames are kept."""
    channel: str | None = None
    """Keep only the frames of this channel (None: any, but one per kept ID)."""
    frames: int = 0
    """Frames in the log, kept or not."""
    other_ids: int = 0
    """Frames left out for their ID."""
    lookalikes: int = 0
    """Of ``other_ids``: a kept ID number in the other format (11/29-bit)."""
    other_channels: int = 0
    """Frames left out for their channel."""
    seen_channels: set[str] = field(default_factory=set)
    _channel_of: dict[tuple[int, bool], str] = field(default_factory=dict)

    def decide(self, path: Path, can_id: int, extended: bool, channel: object,
               error: bool = False) -> int:
        """KEEP, or why the frame is left out (nothing counted: see :meth:`count`); the
        same arguments always give the same answer (a reader may remember it)."""
        name = str(channel)
        self.seen_channels.add(name)
        if self.channel is not None and name != self.channel:
            return OTHER_CHANNEL
        ids = self.ids
        if error or ids is None:
            return KEEP
        key = (can_id, extended)
        if key not in ids:
            return LOOKALIKE if (can_id, not extended) in ids else OTHER_ID
        if self.channel is None:
            first = self._channel_of.setdefault(key, name)
            if first != name:
                raise ConfigError(
                    f"{path}: frame ID {can_id:#x} comes on channels {first} and {name}: a "
                    f"capture of several buses; pick the car's with --input-channel (channels "
                    f"seen: {', '.join(sorted(self.seen_channels))})")
        return KEEP

    def count(self, counts: list[int]) -> None:
        """Add a reader's counts per :meth:`decide` answer."""
        kept, other, lookalike, channel = counts
        self.frames += kept + other + lookalike + channel
        self.other_ids += other + lookalike
        self.lookalikes += lookalike
        self.other_channels += channel

    def keep(self, path: Path, can_id: int, extended: bool, channel: object,
             error: bool = False) -> bool:
        """Decide and count one frame; True when it is to be read."""
        decision = self.decide(path, can_id, extended, channel, error)
        counts = [0, 0, 0, 0]
        counts[decision] = 1
        self.count(counts)
        return decision == KEEP

    def check_channel(self, path: Path) -> None:
        """Refuse a ``channel`` the log never had (nothing would be read)."""
        if self.channel is not None and self.frames and self.channel not in self.seen_channels:
            raise ConfigError(f"{path}: no frame on channel {self.channel!r}; the log has "
                              f"channel(s) {', '.join(sorted(self.seen_channels))}")


def _candump_decision(frames: FrameFilter, path: Path, head: bytes) -> int | None:
    """:meth:`FrameFilter.decide` from a line's ``channel ID`` head (None: an error frame or
    a line the full parser must judge)."""
    parts = head.split()
    if len(parts) != 2:
        return None
    ident = parts[1]
    try:
        can_id = int(ident, 16)
    except ValueError:
        return None
    if can_id & _CAN_ERR_FLAG and len(ident) > 3:
        return None  # an error frame: parsed, then decided
    return frames.decide(path, can_id & 0x1FFFFFFF, len(ident) > 3,
                         parts[0].decode("utf-8", "replace"))


def _plain_head(head: bytes) -> tuple[int, bool, str | int] | None:
    """(ID, 29-bit, channel) of a data frame's head, None for anything else (the regex
    judges it): a head seen once is remembered."""
    parts = head.split()
    if len(parts) != 2 or not 1 <= len(parts[1]) <= 8:
        return None
    try:
        can_id = int(parts[1], 16)
        text = parts[0].decode("utf-8")
    except (ValueError, UnicodeDecodeError):
        return None
    if can_id & _CAN_ERR_FLAG and len(parts[1]) > 3:
        return None
    return can_id & 0x1FFFFFFF, len(parts[1]) > 3, int(text) if text.isdecimal() else text


def _candump(path: Path, handle: IO[bytes], frames: FrameFilter | None
             ) -> Iterator[can.Message]:
    """The frames of a candump -L log (python-can's reader, stricter and faster); a frame
    ``frames`` leaves out is counted from its channel and ID alone (its decision
    remembered per distinct channel and ID text: a busy bus costs a dictionary lookup per
    frame it does not need)."""
    message_type = can.Message
    match = _CANDUMP.match
    fromhex = bytes.fromhex
    channels: dict[bytes, str | int] = {}
    decisions: dict[bytes, int] = {}
    heads: dict[bytes, tuple[int, bool, str | int] | None] = {}
    counts = [0, 0, 0, 0]
    try:
        for number, raw in enumerate(handle, start=1):
            close = raw.find(b")")
            mark = raw.find(b"#", close)
            head = raw[close + 1:mark]
            # a plain line: "(stamp) channel ID#..." with single spaces (else the regex judges)
            plain = raw[:1] == b"(" and close > 1 and head[:1] == b" " and head.count(b" ") == 2
            decision = None
            if frames is not None and plain:
                decision = decisions.get(head)
                if decision is None:
                    decision = _candump_decision(frames, path, head)
                    if decision is not None:
                        decisions[head] = decision
                if decision is not None:
                    counts[decision] += 1
                    if decision:
                        continue
            # the common line "(stamp) channel ID#DATA [R|T]" without the regex
            if head in heads:
                known = heads[head]
            else:
                known = heads[head] = _plain_head(head)
            rest = raw[mark + 1:].split()
            if (plain and known is not None and 1 <= len(rest) <= 2
                    and (len(rest) == 1 or rest[1] in _DIRECTIONS)
                    and len(rest[0]) % 2 == 0):
                try:
                    timestamp = float(raw[1:close])
                    data_bytes = fromhex(rest[0].decode())
                except ValueError:  # not hex (a remote or FD frame), not a number: the regex
                    pass
                else:
                    if len(data_bytes) <= 64:
                        can_id, extended, named = known
                        yield message_type(timestamp=timestamp, arbitration_id=can_id,
                                           is_extended_id=extended, channel=named,
                                           data=bytearray(data_bytes),
                                           is_rx=len(rest) == 1 or rest[1] in b"Rr")
                        continue
            found = match(raw)
            if found is None:
                if not raw.strip():
                    continue
                raise _candump_error(path, number, raw)
            stamp, channel_bytes, ident, fd, data, remote_dlc, direction = found.groups()
            channel = channels.get(channel_bytes)
            if channel is None:
                try:
                    text = channel_bytes.decode("utf-8")
                except UnicodeDecodeError:
                    raise _candump_error(path, number, raw) from None
                channel = channels[channel_bytes] = int(text) if text.isdecimal() else text
            try:
                timestamp = float(stamp)
            except ValueError:
                raise _candump_error(path, number, raw) from None
            can_id = int(ident, 16)
            is_rx = direction is None or direction in b"Rr"
            if frames is not None and decision is None:  # decided only now (an error frame)
                decision = frames.decide(path, can_id & 0x1FFFFFFF, len(ident) > 3, channel,
                                         error=bool(can_id & _CAN_ERR_FLAG))
                counts[decision] += 1
                if decision:
                    continue
            if can_id & _CAN_ERR_FLAG and can_id & _CAN_ERR_BUSERROR:
                yield message_type(timestamp=timestamp, is_error_frame=True, channel=channel)
            elif data is None:  # a remote frame
                yield message_type(timestamp=timestamp, arbitration_id=can_id & 0x1FFFFFFF,
                                   is_extended_id=len(ident) > 3, is_remote_frame=True,
                                   dlc=int(remote_dlc) if remote_dlc else 0, channel=channel,
                                   is_rx=is_rx)
            elif fd is None:
                yield message_type(timestamp=timestamp, arbitration_id=can_id & 0x1FFFFFFF,
                                   is_extended_id=len(ident) > 3, channel=channel,
                                   data=bytearray(fromhex(data.decode())), is_rx=is_rx)
            else:
                flags = int(fd[1:], 16)
                yield message_type(timestamp=timestamp, arbitration_id=can_id & 0x1FFFFFFF,
                                   is_extended_id=len(ident) > 3, channel=channel,
                                   data=bytearray(fromhex(data.decode())), is_rx=is_rx,
                                   is_fd=True, bitrate_switch=bool(flags & 1),
                                   error_state_indicator=bool(flags & 2))
    finally:
        if frames is not None:
            frames.count(counts)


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


def _candump_error(path: Path, number: int, raw: bytes) -> ConfigError:
    try:
        text = raw.decode("utf-8").rstrip("\r\n")
    except UnicodeDecodeError as exc:
        return ConfigError(f"{path}: line {number}: byte {raw[exc.start]:#04x} is not UTF-8; "
                           f"expected {_FORMATS['.log']}")
    shown = repr(text if len(text) <= 80 else text[:77] + "...")
    return ConfigError(f"{path}: line {number}: {shown} is not a candump -L line; expected "
                       f"{_FORMATS['.log']}, e.g. '(1.000000) can0 0C5#0011223344556677'")


def _lines(handle: IO[bytes], line: list[int]) -> Iterator[str]:
    """The UTF-8 lines of a binary file; ``line[0]`` is the number of the latest one."""
    for line[0], raw in enumerate(handle, start=1):
        yield raw.decode("utf-8")


def _line_text(path: Path, number: int, compressed: bool = False) -> str:
    with _open(path, compressed) as handle:
        for k, raw in enumerate(handle, start=1):
            if k == number:
                text = raw.decode("utf-8", errors="backslashreplace").rstrip("\r\n")
                return repr(text if len(text) <= 80 else text[:77] + "...")
    return "''"


def log_format(path: str | Path) -> tuple[str, bool]:
    """(format suffix, gzip-compressed) of a log path: ``a.asc.gz`` -> (".asc", True)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == COMPRESSED:
        return Path(path.stem).suffix.lower(), True
    return suffix, False


def _open(path: Path, compressed: bool) -> IO[bytes]:
    return cast(IO[bytes], gzip.open(path, "rb")) if compressed else path.open("rb")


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
            reader = _candump(path, handle, frames)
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
    return suffix


def open_log_writer(path: str | Path) -> can.Listener:
    """A python-can writer for ``path`` (can.Logger: ``.log`` is candump -L, ``.asc``,
    ``.blf``, ``.csv``, ``.trc``, ``.db``, ``.mf4``, each also ``SUFFIX.gz``)."""
    suffix = check_log_writable(path)
    try:
        return can.Logger(str(path))
    except ImportError as exc:
        raise ConfigError(f"{path}: cannot write {suffix} logs: {exc}; install python-can's "
                          "optional dependency (for .mf4: pip install 'smo-can[mf4]')") from None
    except (ValueError, OSError, TypeError) as exc:
        raise ConfigError(f"{path}: cannot write log: {exc}") from None


def frame(arbitration_id: int, data: bytes, timestamp: float, channel: str,
          *, is_extended_id: bool = False) -> can.Message:
    """A python-can message for a frame we send (classic CAN, transmitted)."""
    return can.Message(timestamp=timestamp, arbitration_id=arbitration_id, data=data,
                       is_extended_id=is_extended_id, channel=channel, is_rx=False)
