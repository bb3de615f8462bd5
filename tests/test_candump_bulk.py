"""The candump -L reader in bulk (a block at a time) gives what its one-line parser gives
line by line (the reader before the bulk pass): the messages, the frames left out, the
channels seen and the error, on any mix of good and malformed lines, at any block size."""

from __future__ import annotations

from pathlib import Path

import can
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smo_can.errors import ConfigError
from smo_can.io import candump
from smo_can.io.candump import CandumpReader
from smo_can.io.logs import FrameFilter, read_log

BUNDLED = Path(__file__).resolve().parents[1] / "smo_can" / "data" / "drives"
FUZZ = settings(max_examples=300, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])

STAMP = st.sampled_from(["1.000000", "0.5", "1700000000.123456", "-1.5", "12", "1e3", "nan",
                         "1.2.3", "-", ".", "abc", ""])
CHANNEL = st.sampled_from(["can0", "vcan1", "0", "007", "ca#n", "c(n", "\u00fc", "any", ""])
IDENT = st.sampled_from(["0C5", "130", "1B0", "7FF", "00000123", "18DAF110", "20000080",
                         "2000000F", "123456789", "12G", "", "5"])
DATA = st.one_of(st.binary(max_size=9).map(lambda b: b.hex().upper()),
                 st.binary(min_size=63, max_size=65).map(bytes.hex),
                 st.sampled_from(["R", "r", "R8", "R9", "#1AA", "#3", "ABC", "zz", "aa"]))
DIRECTION = st.sampled_from(["", " R", " T", " r", " t", " x", "  R", "\tT", " "])
SPACE = st.sampled_from([" ", " ", " ", "  ", "\t"])
END = st.sampled_from(["\n", "\n", "\r\n"])
GOOD = st.builds(lambda s, c, i, d, r: f"({s}) {c} {i}#{d}{r}\n".encode(),
                 st.sampled_from(["1.000000", "0.010000", "1700000000.123456"]),
                 st.sampled_from(["can0", "vcan1", "0"]), st.sampled_from(["0C5", "130", "00000123"]),
                 st.binary(min_size=1, max_size=8).map(lambda b: b.hex().upper()),
                 st.sampled_from(["", " R", " T"]))
LINE = st.one_of(
    GOOD, GOOD,
    st.builds(lambda s, a, c, b, i, d, r, e: f"({s}){a}{c}{b}{i}#{d}{r}{e}".encode(),
              STAMP, SPACE, CHANNEL, SPACE, IDENT, DATA, DIRECTION, END),
    st.sampled_from([b"\n", b"   \n", b"garbage\n", b"(1.0) can0 123#\xff\n", b"\xff\xfe\n",
                     b"(1.0) can0\n"]),
)
IDS = st.sets(st.sampled_from([(0xC5, False), (0x130, False), (0x123, True), (0x123, False),
                               (0x18DAF110, True), (0x5, False)]))


def _message(m: can.Message) -> tuple[object, ...]:
    return (repr(m.timestamp), m.arbitration_id, m.is_extended_id, m.channel, bytes(m.data), m.is_rx,
            m.is_fd, m.is_error_frame, m.is_remote_frame, m.dlc, m.bitrate_switch,
            m.error_state_indicator)


def _outcome(messages: list[tuple[object, ...]], error: str | None,
             frames: FrameFilter | None) -> tuple[object, ...]:
    counted = None if frames is None else (frames.frames, frames.other_ids, frames.lookalikes,
                                           frames.other_channels, sorted(frames.seen_channels))
    return messages, error, counted


def _line_by_line(path: Path, frames: FrameFilter | None) -> tuple[object, ...]:
    """The reader's one-line parser over the file's lines, as a line iterator gives them."""
    reader = CandumpReader(path, frames)
    messages, error = [], None
    try:
        with path.open("rb") as handle:
            for number, raw in enumerate(handle, start=1):
                try:
                    message = reader.line(number, raw)
                except ConfigError as exc:  # the last line, cut off: said so
                    raise exc if raw.endswith(b"\n") else candump.cut_off(exc, path) from None
                if message is not None:
                    messages.append(_message(message))
    except ConfigError as exc:
        error = str(exc)
    if frames is not None:
        frames.count(reader.counts)
    return _outcome(messages, error, frames)


def _bulk(path: Path, frames: FrameFilter | None) -> tuple[object, ...]:
    messages, error = [], None
    try:
        for message in read_log(path, frames):
            messages.append(_message(message))
    except ConfigError as exc:
        error = str(exc)
    return _outcome(messages, error, frames)


def _filters(ids: set[tuple[int, bool]], channel: str | None) -> tuple[FrameFilter | None, ...]:
    return None, FrameFilter(ids=ids, channel=channel)


@FUZZ
@given(st.lists(LINE, max_size=14), st.booleans(), IDS,
       st.sampled_from([None, "can0", "0"]), st.sampled_from([1, 7, 40, 1 << 20]))
def test_bulk_reads_what_the_line_parser_reads(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                               lines: list[bytes], last_newline: bool,
                                               ids: set[tuple[int, bool]], channel: str | None,
                                               block: int) -> None:
    text = b"".join(lines)
    if not last_newline:
        text = text.rstrip(b"\n")
    path = tmp_path / "fuzz.log"
    path.write_bytes(text)
    monkeypatch.setattr(candump, "BLOCK_BYTES", block)
    for expected_filter, got_filter in zip(_filters(ids, channel), _filters(ids, channel),
                                           strict=True):
        expected = _line_by_line(path, expected_filter)
        if expected_filter is not None and expected[1] is None:
            try:
                expected_filter.check_channel(path)
            except ConfigError as exc:
                expected = (expected[0], str(exc), expected[2])
        assert _bulk(path, got_filter) == expected


@pytest.mark.parametrize("log", sorted(BUNDLED.glob("*.log")), ids=lambda p: p.name)
def test_a_bundled_log_reads_as_python_can_reads_it(log: Path) -> None:
    ours = list(read_log(log))
    theirs = list(can.CanutilsLogReader(str(log)))
    assert len(ours) == len(theirs) > 0
    for a, b in zip(ours, theirs, strict=True):
        assert a.equals(b, timestamp_delta=None), (a, b)
        assert a.timestamp == b.timestamp and a.is_rx == b.is_rx


def test_a_malformed_line_is_named_after_the_good_lines_before_it(tmp_path: Path) -> None:
    path = tmp_path / "bad.log"
    path.write_bytes(b"(1.000000) can0 0C5#0011223344556677 T\n" * 3
                     + b"(1.000000) can0 0C5#00112\n")
    read: list[can.Message] = []
    with pytest.raises(ConfigError, match=r"line 4: '\(1.000000\) can0 0C5#00112' is not a "
                                          r"candump -L line"):
        read.extend(read_log(path))
    assert len(read) == 3
