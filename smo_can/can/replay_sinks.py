"""Where a streamed replay (:func:`smo_can.can.replay.replay_into`) puts its outputs: the
estimate CSV, the output frames' log and the score, each taking the blocks as they are
made. A replay writing files with these holds one block of ticks at a time, whatever its log
spans; what they write is byte for byte what the same sinks write from a replay kept whole
(:func:`smo_can.can.replay.emit`)."""

from __future__ import annotations

from collections.abc import Collection, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TextIO

import can

from smo_can.can.replay import ReplayBlock
from smo_can.io.estimate_csv import estimate_header_line, estimate_row_chunks
from smo_can.io.logs import frame, open_log_writer
from smo_can.scoring.evaluate import RunningScore


class EstimateCsvSink:
    """The estimate CSV (``smo-can replay --csv``: the estimates and validity, no reference)
    on an open text handle: the header at once, then each block's rows."""

    def __init__(self, handle: TextIO) -> None:
        self.handle = handle
        handle.write(estimate_header_line())

    def block(self, block: ReplayBlock) -> None:
        """Write the block's rows."""
        self.handle.writelines(estimate_row_chunks(block.trace))


class FrameLogSink:
    """The frames the ticks produced, to a python-can writer: stamped with their tick's
    time [s], on ``channel``, an ID in ``extended`` as a 29-bit one."""

    def __init__(self, writer: can.Listener, channel: str, extended: Collection[int]) -> None:
        self.writer = writer
        self.channel = channel
        self.extended = extended

    def block(self, block: ReplayBlock) -> None:
        """Write the block's frames, in order."""
        write = self.writer.on_message_received
        for t, arbitration_id, data in block.frames:
            write(frame(arbitration_id, data, t, self.channel,
                        is_extended_id=arbitration_id in self.extended))


class ScoreSink:
    """The blocks scored as they come (:class:`~smo_can.scoring.evaluate.RunningScore`)."""

    def __init__(self, score: RunningScore) -> None:
        self.score = score

    def block(self, block: ReplayBlock) -> None:
        """Add the block's rows to the score."""
        self.score.add(block.drive, block.trace)


@contextmanager
def estimate_csv_sink(path: str | Path) -> Iterator[EstimateCsvSink]:
    """An :class:`EstimateCsvSink` writing ``path`` (UTF-8), closed after the block."""
    with Path(path).open("w", newline="", encoding="utf-8") as handle:
        yield EstimateCsvSink(handle)


@contextmanager
def frame_log_sink(path: str | Path, channel: str, extended: Collection[int]
                   ) -> Iterator[FrameLogSink]:
    """A :class:`FrameLogSink` writing ``path`` (any format python-can writes), its writer
    stopped after the block (also when it fails)."""
    writer = open_log_writer(path)
    try:
        yield FrameLogSink(writer, channel, extended)
    finally:
        writer.stop()
