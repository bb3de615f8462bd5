"""Every log format python-can reads and writes, plain and gzip-compressed: written by
open_log_writer (can.Logger), read back by read_log, frame for frame."""

from __future__ import annotations

import gzip
import importlib.util
import os
import threading
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from smo_can.can.config import load_default_can_config
from smo_can.can.drive_log import frames_from_drive
from smo_can.cli.common import check_replaceable
from smo_can.cli.main import main
from smo_can.errors import ConfigError
from smo_can.io.drive_csv import Drive
from smo_can.io.logs import READ_SUFFIXES, WRITE_SUFFIXES, frame, open_log_writer, read_log

CONFIG = load_default_can_config()
HAVE_ASAMMDF = importlib.util.find_spec("asammdf") is not None
FORMATS = [".log", ".asc", ".blf", ".csv", ".trc", ".db", ".mf4"]
RESOLUTION = {".trc": 2e-6, ".blf": 2e-6}
"""Timestamp tolerance [s] of formats stored at about a microsecond."""


def _suffixes() -> list[object]:
    out: list[object] = []
    for suffix in FORMATS:
        for name in (suffix, suffix + ".gz"):
            marks = []
            if suffix == ".mf4":
                marks.append(pytest.mark.skipif(not HAVE_ASAMMDF,
                                                reason="asammdf not installed (extra mf4)"))
            if name in (".blf.gz", ".db.gz", ".mf4.gz"):
                continue  # python-can's Logger: "currently incompatible with gzip"
            out.append(pytest.param(name, marks=marks, id=name))
    return out


def _drive() -> Drive:
    t = np.arange(0.0, 1.0, 0.01)
    return Drive(t, 0.1 * np.sin(t), 0.05 * np.sin(t), 2.0 * np.sin(t), -0.5 + 0 * t,
                 12.0 + t, reference={"rear_slip_angle": 0.01 * np.sin(t)}, name="d")


def test_formats_come_from_python_can() -> None:
    assert set(FORMATS) <= set(READ_SUFFIXES)
    assert set(FORMATS) <= set(WRITE_SUFFIXES)


@pytest.mark.parametrize("name", _suffixes())
def test_round_trip_every_format(tmp_path: Path, name: str) -> None:
    frames = list(frames_from_drive(_drive(), CONFIG))
    start = 1_700_000_000.0  # a Unix time, as a capture has
    path = tmp_path / f"drive{name}"
    writer = open_log_writer(path)
    try:
        for t, arbitration_id, data in frames:
            writer.on_message_received(frame(arbitration_id, data, start + t, "can0"))
    finally:
        writer.stop()
    back = [m for m in read_log(path) if not m.is_error_frame]
    assert len(back) == len(frames)
    tolerance = RESOLUTION.get(name.removesuffix(".gz"), 1.5e-6)
    # ASC (python-can's reader) gives times relative to the log's start: compare those
    first = back[0].timestamp - frames[0][0]
    for (t, arbitration_id, data), message in zip(frames, back, strict=True):
        assert message.arbitration_id == arbitration_id
        assert bytes(message.data) == data
        assert not message.is_extended_id
        assert message.timestamp - first == pytest.approx(t, abs=tolerance)
    if not name.startswith(".asc"):
        assert first == pytest.approx(start, abs=tolerance)


def test_a_db_log_keeps_every_frame_written_at_once(tmp_path: Path) -> None:
    """python-can's SqliteWriter ends its thread after the batch in hand when stopped, and
    what was still queued is lost: 501 of 5000 frames written in a burst (python-can 4.6).
    open_log_writer's writer waits for the queue first."""
    path = tmp_path / "burst.db"
    writer = open_log_writer(path)
    for k in range(5000):
        writer.on_message_received(frame(0x123, bytes((k % 256,)) * 8, k * 0.001, "can0"))
    writer.stop()
    back = list(read_log(path))
    assert len(back) == 5000
    assert [m.data[0] for m in back[-3:]] == [4997 % 256, 4998 % 256, 4999 % 256]


def test_a_trc_log_of_fd_frames_is_refused_before_any_work() -> None:
    from smo_can.io.logs import check_fd_log

    with pytest.raises(ConfigError, match=r"x\.trc: python-can's \.trc writer drops CAN FD "
                                          r"frames, and A, B are CAN FD; write \.log"):
        check_fd_log("x.trc", "A, B")
    for name in ("x.log", "x.asc", "x.blf", "x.csv", "x.db", "x.log.gz"):
        check_fd_log(name, "A")  # kept (.csv / .db without the FD flag, which replay reads)


@pytest.mark.parametrize("name", [".trc.gz", ".csv.gz", ".log.gz", ".db"])
def test_replay_and_log2csv_read_compressed_logs(tmp_path: Path, name: str,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    writer = open_log_writer(tmp_path / f"d{name}")
    for t, arbitration_id, data in frames_from_drive(_drive(), CONFIG):
        writer.on_message_received(frame(arbitration_id, data, t, "can0"))
    writer.stop()
    frames = len(list(frames_from_drive(_drive(), CONFIG)))
    assert main(["replay", str(tmp_path / f"d{name}"), "-o", str(tmp_path / f"out{name}")]) == 0
    assert f"(accepted {frames}, rejected 0;" in capsys.readouterr().out
    assert len(list(read_log(tmp_path / f"out{name}"))) > 50
    assert main(["log2csv", str(tmp_path / f"d{name}"), "-o", str(tmp_path / "d.csv")]) == 0


def test_a_last_line_cut_off_says_so_and_how_to_read_the_rest(tmp_path: Path) -> None:
    """A capture stopped as it was written ends in half a line: the error says it is the
    last, without its newline, and how to drop it; the same text inside the file, or with
    its newline, is only the plain error."""
    good = "(1.000000) can0 0C5#0011223344556677\n"
    cut = "(29.990407) can0 086#DD076D010"
    path = tmp_path / "cut.log"
    path.write_text(good + cut)
    with pytest.raises(ConfigError, match=rf"line 2: '.*' is not a candump -L line.*\(the last "
                                          rf"line, without its newline: .*sed -i '\$d' {path}\)$"):
        list(read_log(path))
    for text in (good + cut + "\n", cut + "\n" + good):
        path.write_text(text)
        with pytest.raises(ConfigError) as error:
            list(read_log(path))
        assert "the last line" not in str(error.value)


def test_the_cut_off_hint_is_a_command_that_works_on_the_name(tmp_path: Path) -> None:
    """A review's probe: the hint's ``sed -i '$d' PATH`` left a name with a space unquoted,
    and on a gzip-compressed log would have edited its compressed bytes."""
    cut = "(1.000000) can0 0C5#0011223344556677\n(29.990407) can0 086#DD076D010"
    spaced = tmp_path / "cut off.log"
    spaced.write_text(cut)
    with pytest.raises(ConfigError) as error:
        list(read_log(spaced))
    assert str(error.value).endswith(f"sed -i '$d' '{spaced}')")
    packed = tmp_path / "cut.log.gz"
    packed.write_bytes(gzip.compress(cut.encode()))
    with pytest.raises(ConfigError) as error:
        list(read_log(packed))
    assert str(error.value).endswith(
        f"zcat {packed} | sed '$d' | gzip > {tmp_path / 'fixed-cut.log.gz'})")


def test_smo_cans_own_csvs_are_no_can_logs(tmp_path: Path) -> None:
    """A newcomer's probe: inspect on a drive CSV said 'ValueError: too many values to
    unpack (expected 7)' (python-can's CSV rows). smo-can's own CSVs are named, with the
    verb that reads them."""
    import gzip

    drive = tmp_path / "drive.csv"
    drive.write_text("time,steering_wheel_angle,yaw_rate\n0.0,0.0,0.0\n")
    with pytest.raises(ConfigError, match=r"drive.csv: a drive CSV .*, not a CAN log: smo-can "
                                          "estimate and score read it"):
        list(read_log(drive))
    estimates = tmp_path / "e.csv.gz"
    with gzip.open(estimates, "wt") as handle:
        handle.write("time,lateral_velocity,body_slip_angle\n0.0,0.0,0.0\n")
    with pytest.raises(ConfigError, match=r"e.csv.gz: an estimate CSV .*: smo-can score reads it"):
        list(read_log(estimates))


def test_a_malformed_compressed_candump_line_is_named(tmp_path: Path) -> None:
    import gzip

    path = tmp_path / "bad.log.gz"
    with gzip.open(path, "wt") as handle:
        handle.write("(1.000000) can0 0C5#0011223344556677\nnot a frame\n")
    with pytest.raises(ConfigError, match=r"line 2: 'not a frame' is not a candump -L line"):
        list(read_log(path))


@pytest.mark.parametrize("name", [".log.gz", ".asc.gz", ".csv.gz", ".trc.gz"])
@pytest.mark.parametrize("damage", ["truncated", "not gzip"])
def test_a_broken_gzip_log_is_named_and_exits_3(tmp_path: Path, name: str, damage: str,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """A gzip stream cut short, or a file that is not gzip at all: exit 3 naming the log,
    with or without an output (before: exit 70 from re-reading the stream for the line's
    text, and with --csv the error blamed the output file)."""
    path = tmp_path / f"d{name}"
    writer = open_log_writer(path)
    for _ in range(20):
        for t, arbitration_id, data in frames_from_drive(_drive(), CONFIG):
            writer.on_message_received(frame(arbitration_id, data, t, "can0"))
    writer.stop()
    if damage == "truncated":
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    else:
        path.write_bytes(b"garbage\n")
    for extra in ([], ["--csv", str(tmp_path / "e.csv")]):
        assert main(["replay", str(path), *extra]) == 3
        err = capsys.readouterr().err
        assert f"error: {path}: not a complete gzip stream" in err and "Traceback" not in err
        assert not (tmp_path / "e.csv").exists()


def test_unknown_formats_list_python_cans(tmp_path: Path) -> None:
    (tmp_path / "x.xyz").write_text("")
    with pytest.raises(ConfigError, match=r"unknown log format '\.xyz'.*\.trc.*SUFFIX\.gz"):
        list(read_log(tmp_path / "x.xyz"))
    with pytest.raises(ConfigError, match=r"unknown log format '\.xyz\.gz'"):
        open_log_writer(tmp_path / "y.xyz.gz")


def test_a_compressed_log_finds_the_vehicle_toml_beside_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """drive.log.gz -> drive.toml, as drive.log -> drive.toml (it looked for drive.log.toml,
    so a compressed log ran with the embedded sedan)."""
    import gzip

    bundled = Path(__file__).resolve().parents[1] / "smo_can" / "data" / "drives"
    lines = (bundled / "slow_j_turn_snow.log").read_bytes().splitlines(keepends=True)
    (tmp_path / "drive.log.gz").write_bytes(gzip.compress(b"".join(lines[:700])))
    (tmp_path / "drive.toml").write_text((bundled / "slow_j_turn_snow.toml").read_text())
    assert main(["replay", str(tmp_path / "drive.log.gz")]) == 0
    assert f"vehicle {tmp_path / 'drive.toml'} (slow_j_turn_snow)" in capsys.readouterr().out


@pytest.mark.skipif(HAVE_ASAMMDF, reason="asammdf installed: .mf4 is writable")
def test_writing_mf4_without_asammdf_is_refused_before_any_work(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """-o x.mf4 without asammdf: exit 3 with the install hint, naming the output (it was exit
    70: python-can raises NotImplementedError)."""
    bundled = Path(__file__).resolve().parents[1] / "smo_can" / "data" / "drives"
    assert main(["replay", str(bundled / "slow_j_turn_snow.log"), "-o",
                 str(tmp_path / "x.mf4")]) == 3
    err = capsys.readouterr().err
    assert f"{tmp_path / 'x.mf4'}: cannot write .mf4 logs without the asammdf package" in err
    assert "pip install 'smo-can[mf4]'" in err and not list(tmp_path.iterdir())


def _finishes(work: Callable[[], object], seconds: float = 20.0) -> list[object]:
    """``work``'s result in a list, empty when it had not finished after ``seconds`` (a read
    of a FIFO whose writer is gone blocks for ever: the test fails instead of hanging)."""
    done: list[object] = []
    thread = threading.Thread(target=lambda: done.append(work()), daemon=True)
    thread.start()
    thread.join(seconds)
    return done


def _feed(fifo: Path, data: bytes) -> threading.Thread:
    """A writer that opens ``fifo`` (blocking until a reader does) and writes ``data``."""
    def write() -> None:
        with fifo.open("wb") as handle:
            handle.write(data)
    thread = threading.Thread(target=write, daemon=True)
    thread.start()
    return thread


def test_a_csv_log_through_a_fifo_is_read_whole(tmp_path: Path) -> None:
    """A review's probe: the check that a .csv is not one of smo-can's own CSVs opened the
    file once before the reader did; through a FIFO it took the writer's data, and the
    reader then waited for ever."""
    plain = tmp_path / "plain.csv"
    writer = open_log_writer(plain)
    for k in range(5):
        writer.on_message_received(frame(0x0C5, bytes(8), 0.01 * k, "can0"))
    writer.stop()
    fifo = tmp_path / "f.csv"
    os.mkfifo(fifo)
    _feed(fifo, plain.read_bytes())
    assert _finishes(lambda: len(list(read_log(fifo)))) == [5]


def test_a_fifo_at_an_output_is_not_read_to_tell_whether_it_is_ours(tmp_path: Path) -> None:
    """``check_replaceable`` read any existing path; a FIFO given as ``draft -o`` hung there
    (atomic_output writes through a FIFO, so it is no file of the user's to keep)."""
    fifo = tmp_path / "draft.toml"
    os.mkfifo(fifo)
    assert _finishes(lambda: check_replaceable(fifo, "text", "this draft", "name another")) \
        == [None]
