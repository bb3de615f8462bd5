"""Which frames of a log are read (:class:`FrameFilter`): the IDs a mapping uses, on one
channel; the others counted, never parsed into messages."""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass, field
from pathlib import Path

from smo_can.errors import ConfigError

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
    lookalike_ids: set[tuple[int, bool]] = field(default_factory=set)
    """(ID, 29-bit flag), as the log has them, of the frames left out as look-alikes (a kept
    ID number in the other format: all of a message's frames so, a DBC whose extended flag is
    not the car's)."""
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
            if (can_id, not extended) in ids:
                self.lookalike_ids.add(key)
                return LOOKALIKE
            return OTHER_ID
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
