"""candump -L logs read in bulk: what python-can's reader gives, stricter and faster.

The file is read in blocks of :data:`BLOCK_BYTES`; one regular expression splits a block
into its lines and takes apart each plain line ``(stamp) channel ID#DATA [R|T]`` (single
spaces, hex data). Every other line (a remote, CAN FD or error frame, other spacing, a
malformed line) goes through :meth:`CandumpReader.line`, the parser of one line, which
decides it as the plain lines are decided: the messages, their order, the frames left out
and the errors are those of a line-by-line read. A frame a :class:`FrameFilter` leaves out
is counted from its channel and ID alone (the decision remembered per distinct text of
both), never parsed into a message.
"""

from __future__ import annotations

import re
import shlex
from collections.abc import Generator, Iterator
from pathlib import Path
from typing import IO

import can

from smo_can.errors import ConfigError
from smo_can.io.frame_filter import KEEP, FrameFilter

CANDUMP_FORMAT = "candump -L lines '(timestamp) channel ID#DATA' (hex ID, hex data)"
"""What a candump -L log holds, in words (for errors)."""
BLOCK_BYTES = 1 << 16
"""Bytes read at a time (a block is cut after its last newline): the reader holds one
block and its lines taken apart, about five times its size."""

_CANDUMP = re.compile(
    rb"\(([^()\s]+)\)[ \t]+(\S+)[ \t]+([0-9A-Fa-f]{1,8})#"
    rb"(?:(#[0-9A-Fa-f])?((?:[0-9A-Fa-f]{2}){0,64})|[Rr]([0-9]?))"
    rb"(?:[ \t]+([RrTt]))?\s*\Z"
)
"""One candump -L line: (timestamp) channel ID#DATA, ID##F DATA (CAN FD), ID#R[dlc], [R|T]."""
_LINES = re.compile(
    rb"\(([-.0-9]+)\)( [!$-'*-~]+ [0-9A-Fa-f]+)#([0-9A-Fa-f]*)(?: ([RrTt]))?\r?\n|([^\n]*\n)")
"""A block's lines, one match each: a line shaped like a plain data frame as (stamp, head
``" channel ID"``, hex data, direction or empty, empty), any other line as (empty x 4, the
line). The channel is printable ASCII without ``#``, ``(`` or ``)``; a stamp that is no
number, data of an odd or zero length or beyond 64 bytes, an ID beyond 8 digits: the line
parser judges them."""
_DIRECTIONS = (b"R", b"T", b"r", b"t")
_CAN_ERR_FLAG = 0x20000000
_CAN_ERR_BUSERROR = 0x00000080


def candump_error(path: Path, number: int, raw: bytes) -> ConfigError:
    """The error for a line that is no candump -L line, naming the file and the line."""
    try:
        text = raw.decode("utf-8").rstrip("\r\n")
    except UnicodeDecodeError as exc:
        return ConfigError(f"{path}: line {number}: byte {raw[exc.start]:#04x} is not UTF-8; "
                           f"expected {CANDUMP_FORMAT}")
    shown = repr(text if len(text) <= 80 else text[:77] + "...")
    return ConfigError(f"{path}: line {number}: {shown} is not a candump -L line; expected "
                       f"{CANDUMP_FORMAT}, e.g. '(1.000000) can0 0C5#0011223344556677'")


def cut_off(error: ConfigError, path: Path) -> ConfigError:
    """``error`` of a log's last line, which has no newline: said so, with how to read the
    rest (a capture stopped as it was written ends in half a line)."""
    quoted = shlex.quote(str(path))
    if path.name.endswith(".gz"):  # (sed -i would edit the compressed bytes)
        fixed = shlex.quote(str(path.with_name(f"fixed-{path.name}")))
        drop = f"zcat {quoted} | sed '$d' | gzip > {fixed}"
    else:
        drop = f"sed -i '$d' {quoted}"
    return ConfigError(f"{error} (the last line, without its newline: a capture cut off as it "
                       f"was written? Drop it to read the rest: {drop})")


def _decision(frames: FrameFilter, path: Path, head: bytes) -> int | None:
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
    judges it)."""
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


def _rebuilt(stamp: bytes, head: bytes, data: bytes, direction: bytes) -> bytes:
    """A plain line from its parts (all but a carriage return, which changes nothing)."""
    return b"(%s)%s#%s%s\n" % (stamp, head, data, b" " + direction if direction else b"")


class CandumpReader:
    """The messages of one candump -L log, with what ``frames`` leaves out counted in
    :attr:`counts` (per :meth:`FrameFilter.decide` answer; the caller hands them on)."""

    def __init__(self, path: Path, frames: FrameFilter | None) -> None:
        self.path = path
        self.frames = frames
        self.counts = [0, 0, 0, 0]
        self._channels: dict[bytes, str | int] = {}
        self._decisions: dict[bytes, int] = {}
        """Per head text: the filter's answer (one call per distinct channel and ID)."""
        self._heads: dict[bytes, tuple[int, bool, str | int] | None] = {}
        """Per head text: (ID, 29-bit, channel) of a data frame's head, None for others."""

    def messages(self, handle: IO[bytes]) -> Iterator[can.Message]:
        """Every message of the log on ``handle``, in file order (a ConfigError names the
        first line that is no candump -L line)."""
        number = 0
        rest = b""
        while True:
            chunk = handle.read(BLOCK_BYTES)
            if not chunk:
                break
            block = rest + chunk
            end = block.rfind(b"\n") + 1
            rest = block[end:]
            number = yield from self._block(block[:end], number)
        if rest:
            try:
                message = self.line(number + 1, rest)
            except ConfigError as exc:
                raise cut_off(exc, self.path) from None
            if message is not None:
                yield message

    def _block(self, block: bytes, before: int) -> Generator[can.Message, None, int]:
        """The messages of ``block``'s whole lines, the first of them line ``before`` + 1;
        returns the number of its last line."""
        message_type = can.Message
        frames = self.frames
        decisions = self._decisions
        heads = self._heads
        counts = self.counts
        lines = _LINES.findall(block)
        for number, (stamp, head, data, direction, other) in enumerate(lines, start=before + 1):
            if other:
                message = self.line(number, other)
                if message is not None:
                    yield message
                continue
            if frames is not None:
                decision = decisions.get(head)
                if decision is None:
                    decision = self._decide(frames, head)
                    if decision is None:  # an error frame, a head no number
                        message = self.line(number, _rebuilt(stamp, head, data, direction))
                        if message is not None:
                            yield message
                        continue
                counts[decision] += 1
                if decision:
                    continue
            known = heads.get(head) or self._head(head)  # (a head's tuple is never empty)
            if known is not None and 0 < len(data) <= 128 and not len(data) & 1:
                try:
                    timestamp = float(stamp)
                except ValueError:
                    pass
                else:
                    can_id, extended, channel = known
                    # (positional: timestamp, arbitration_id, is_extended_id, is_remote_frame,
                    # is_error_frame, channel, dlc, data, is_fd, is_rx; faster than keywords)
                    yield message_type(timestamp, can_id, extended, False, False, channel, None,
                                       bytearray.fromhex(data.decode()), False,
                                       not direction or direction in b"Rr")
                    continue
            message = self.line(number, _rebuilt(stamp, head, data, direction),
                                None if frames is None else KEEP)
            if message is not None:
                yield message
        return before + len(lines)

    def _decide(self, frames: FrameFilter, head: bytes) -> int | None:
        """The filter's answer for a plain line's ``channel ID`` head, remembered per head
        text (None, not remembered: an error frame or a head the full parser must judge)."""
        decision = self._decisions.get(head)
        if decision is None:
            decision = _decision(frames, self.path, head)
            if decision is not None:
                self._decisions[head] = decision
        return decision

    def _head(self, head: bytes) -> tuple[int, bool, str | int] | None:
        """:func:`_plain_head` of ``head``, remembered per head text (a None too)."""
        heads = self._heads
        if head not in heads:
            heads[head] = _plain_head(head)
        return heads[head]

    def line(self, number: int, raw: bytes, decided: int | None = None) -> can.Message | None:
        """The message of line ``number`` (None: a blank line or a frame left out);
        ``decided``: the filter's answer for it, already counted."""
        frames = self.frames
        counts = self.counts
        path = self.path
        close = raw.find(b")")
        mark = raw.find(b"#", close)
        head = raw[close + 1:mark]
        # a plain line: "(stamp) channel ID#..." with single spaces (else the regex judges)
        plain = raw[:1] == b"(" and close > 1 and head[:1] == b" " and head.count(b" ") == 2
        decision = decided
        if frames is not None and plain and decision is None:
            decision = self._decide(frames, head)
            if decision is not None:
                counts[decision] += 1
                if decision:
                    return None
        # the common line "(stamp) channel ID#DATA [R|T]" without the regex
        known = self._head(head)
        rest = raw[mark + 1:].split()
        if (plain and known is not None and 1 <= len(rest) <= 2
                and (len(rest) == 1 or rest[1] in _DIRECTIONS)
                and len(rest[0]) % 2 == 0):
            try:
                timestamp = float(raw[1:close])
                data_bytes = bytes.fromhex(rest[0].decode())
            except ValueError:  # not hex (a remote or FD frame), not a number: the regex
                pass
            else:
                if len(data_bytes) <= 64:
                    can_id, extended, named = known
                    return can.Message(timestamp=timestamp, arbitration_id=can_id,
                                       is_extended_id=extended, channel=named,
                                       data=bytearray(data_bytes),
                                       is_rx=len(rest) == 1 or rest[1] in b"Rr")
        found = _CANDUMP.match(raw)
        if found is None:
            if not raw.strip():
                return None
            raise candump_error(path, number, raw)
        stamp, channel_bytes, ident, fd, data, remote_dlc, direction = found.groups()
        channel = self._channels.get(channel_bytes)
        if channel is None:
            try:
                text = channel_bytes.decode("utf-8")
            except UnicodeDecodeError:
                raise candump_error(path, number, raw) from None
            channel = self._channels[channel_bytes] = int(text) if text.isdecimal() else text
        try:
            timestamp = float(stamp)
        except ValueError:
            raise candump_error(path, number, raw) from None
        can_id = int(ident, 16)
        is_rx = direction is None or direction in b"Rr"
        if frames is not None and decision is None:  # decided only now (an error frame)
            decision = frames.decide(path, can_id & 0x1FFFFFFF, len(ident) > 3, channel,
                                     error=bool(can_id & _CAN_ERR_FLAG))
            counts[decision] += 1
            if decision:
                return None
        if can_id & _CAN_ERR_FLAG and can_id & _CAN_ERR_BUSERROR:
            return can.Message(timestamp=timestamp, is_error_frame=True, channel=channel)
        if data is None:  # a remote frame
            return can.Message(timestamp=timestamp, arbitration_id=can_id & 0x1FFFFFFF,
                               is_extended_id=len(ident) > 3, is_remote_frame=True,
                               dlc=int(remote_dlc) if remote_dlc else 0, channel=channel,
                               is_rx=is_rx)
        if fd is None:
            return can.Message(timestamp=timestamp, arbitration_id=can_id & 0x1FFFFFFF,
                               is_extended_id=len(ident) > 3, channel=channel,
                               data=bytearray(bytes.fromhex(data.decode())), is_rx=is_rx)
        flags = int(fd[1:], 16)
        return can.Message(timestamp=timestamp, arbitration_id=can_id & 0x1FFFFFFF,
                           is_extended_id=len(ident) > 3, channel=channel,
                           data=bytearray(bytes.fromhex(data.decode())), is_rx=is_rx,
                           is_fd=True, bitrate_switch=bool(flags & 1),
                           error_state_indicator=bool(flags & 2))


def read_candump(path: Path, handle: IO[bytes], frames: FrameFilter | None
                 ) -> Iterator[can.Message]:
    """The messages of the candump -L log on ``handle`` that ``frames`` keeps (the others
    counted into ``frames`` when the read ends, also by an error)."""
    reader = CandumpReader(path, frames)
    try:
        yield from reader.messages(handle)
    finally:
        if frames is not None:
            frames.count(reader.counts)
