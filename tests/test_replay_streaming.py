"""A replay streams its outputs (issue 31): blocks to sinks as the ticks run, so the memory
of ``smo-can replay --csv/-o`` stays bounded whatever its log spans; what it writes and
scores is what a replay kept whole gives."""

from __future__ import annotations

import csv
import tracemalloc
from pathlib import Path

import can
import numpy as np
import pytest

import smo_can.can.replay as replay_module
from conftest import drive as library_drive
from smo_can.can.config import load_default_can_config
from smo_can.can.drive_log import frames_from_drive
from smo_can.can.replay import (
    BLOCK_TICKS,
    Collector,
    ReplayBlock,
    emit,
    reference_roles,
    replay,
    replay_into,
)
from smo_can.can.replay_sinks import EstimateCsvSink
from smo_can.can.tick import TickProcessor
from smo_can.cli.main import main
from smo_can.estimation.registry import make_estimator
from smo_can.io.drive_csv import Drive
from smo_can.io.estimate_csv import EstimateTrace, write_estimate_csv
from smo_can.io.logs import frame, read_log
from smo_can.io.vehicle_toml import vehicle_config_to_toml
from smo_can.scoring.evaluate import RunningScore, score_trace
from smo_can.sim.maneuvers import vehicle_config_for
from smo_can.testing.capture import write_capture

CONFIG = load_default_can_config()
NAME = "wide_lane_change_low_mu"
VEHICLE = vehicle_config_for(NAME)
STREAMED_PEAK = 3e6
"""Bound on the peak traced memory [bytes] of ``smo-can replay --csv -o`` over 4,803 ticks
in blocks of 256: measured 1.4 MB streamed (the same at 1,601 and 6,404 ticks); 5.8 MB
when the replay kept every tick and wrote the outputs at the end (7.8 MB at 6,404)."""


def laps(copies: int) -> Drive:
    """The library drive ``copies`` times back to back."""
    drive = library_drive(NAME)
    span = float(drive.time[-1] - drive.time[0]) + 0.01

    def tile(column: np.ndarray) -> np.ndarray:
        return np.tile(column, copies)

    return Drive(np.concatenate([drive.time + k * span for k in range(copies)]),
                 tile(drive.steering_wheel_angle), tile(drive.yaw_rate),
                 tile(drive.lateral_acceleration), tile(drive.longitudinal_acceleration),
                 tile(drive.vehicle_speed),
                 reference={k: tile(v) for k, v in drive.reference.items()}, name="laps")


def write_laps(path: Path, copies: int) -> None:
    """A candump -L log of :func:`laps`, with the drive's vehicle TOML beside it."""
    write_capture([frame(i, data, t, "can0") for t, i, data in
                   frames_from_drive(laps(copies), CONFIG)], path)
    path.with_suffix(".toml").write_text(vehicle_config_to_toml(VEHICLE))


def messages(copies: int) -> list[can.Message]:
    return [can.Message(timestamp=t, arbitration_id=i, data=data, is_extended_id=False)
            for t, i, data in frames_from_drive(laps(copies), CONFIG)]


def processor() -> TickProcessor:
    return TickProcessor(CONFIG, make_estimator("smo", VEHICLE), rate=100.0,
                         minimum_speed=VEHICLE.observer.minimum_speed)


def traced_peak(arguments: list[str]) -> int:
    """Peak traced memory [bytes] of ``smo-can ARGUMENTS``."""
    tracemalloc.start()
    try:
        assert main(arguments) == 0
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_a_long_replay_to_files_keeps_its_memory_bounded(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(replay_module, "BLOCK_TICKS", 256)  # (fewer ticks show the bound)
    write_laps(tmp_path / "short.log", 1)
    write_laps(tmp_path / "long.log", 3)
    outputs = ["--csv", str(tmp_path / "est.csv"), "-o", str(tmp_path / "out.log")]
    assert main(["replay", str(tmp_path / "short.log"), *outputs]) == 0  # (imports, caches)
    peak = traced_peak(["replay", str(tmp_path / "long.log"), *outputs])
    out = capsys.readouterr().out
    ticks = len(laps(3))  # (a tick per row: the first half a period after the first frame)
    assert f"; {ticks} ticks in" in out and "rear slip RMS [deg]" in out
    assert peak < STREAMED_PEAK, f"peak traced memory {peak / 1e6:.2f} MB"
    with (tmp_path / "est.csv").open() as handle:
        assert sum(1 for _ in csv.reader(handle)) == ticks + 1
    assert len(list(read_log(tmp_path / "out.log"))) > 2 * ticks


def test_blocks_are_the_whole_replay_cut_in_order(tmp_path: Path) -> None:
    items = messages(1)
    whole = replay(items, processor())
    collector = Collector(NAME, reference_roles(processor()))
    sizes: list[int] = []

    class Sizes:
        def block(self, block: ReplayBlock) -> None:
            sizes.append(len(block.drive))

    replay_into(items, processor(), [collector, Sizes()], block_ticks=300)
    n = len(whole.drive)
    assert sizes == [300] * (n // 300) + [n % 300] and n % 300 and n < BLOCK_TICKS
    cut = collector.result(whole)
    assert np.array_equal(cut.trace.time, whole.trace.time)
    for column, values in whole.trace.columns.items():
        assert np.array_equal(cut.trace.columns[column], values, equal_nan=True), column
    assert np.array_equal(cut.trace.valid, whole.trace.valid)
    for role in ("steering_wheel_angle", "yaw_rate", "vehicle_speed"):
        assert np.array_equal(cut.drive.column(role), whole.drive.column(role), equal_nan=True)
    assert cut.drive.reference.keys() == whole.drive.reference.keys() >= {"rear_slip_angle"}
    assert cut.output_frames == whole.output_frames
    # the CSV written block by block, or from a replay kept whole, is one CSV byte for byte
    write_estimate_csv(whole.trace, tmp_path / "whole.csv")
    with (tmp_path / "cut.csv").open("w", newline="", encoding="utf-8") as handle:
        replay_into(items, processor(), [EstimateCsvSink(handle)], block_ticks=300)
    with (tmp_path / "emitted.csv").open("w", newline="", encoding="utf-8") as handle:
        emit(whole, [EstimateCsvSink(handle)])
    assert (tmp_path / "cut.csv").read_bytes() == (tmp_path / "whole.csv").read_bytes()
    assert (tmp_path / "emitted.csv").read_bytes() == (tmp_path / "whole.csv").read_bytes()


def _trace_rows(trace: EstimateTrace, rows: slice) -> EstimateTrace:
    return EstimateTrace(trace.time[rows], {k: v[rows] for k, v in trace.columns.items()},
                         trace.valid[rows])


def test_the_running_score_is_the_score_of_the_whole() -> None:
    whole = replay(messages(2), processor())
    expected = score_trace(whole.drive, whole.trace, "smo")
    for size in (len(whole.drive), 250):
        running = RunningScore(whole.drive.name, "smo")
        for start in range(0, len(whole.drive), size):
            rows = slice(start, start + size)
            running.add(whole.drive.rows(rows), _trace_rows(whole.trace, rows))
        score = running.score()
        if size == len(whole.drive):
            assert score == expected  # one block: bit for bit
        assert score.rear_slip_peak_deg == expected.rear_slip_peak_deg
        assert score.rear_slip_rms_deg == pytest.approx(expected.rear_slip_rms_deg, rel=1e-12)
        assert score.body_slip_rms_deg == pytest.approx(expected.body_slip_rms_deg, rel=1e-12)
        assert (score.scored_fraction, score.finite) == (expected.scored_fraction,
                                                         expected.finite)
        assert running.valid_rows == int(whole.trace.valid.sum())
        assert "rear_slip_angle" in running.received


def test_the_estimate_csv_sink_writes_no_partial_file_for_a_bad_log(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    write_capture([frame(0x7FF, b"\x00" * 8, 0.01 * k, "can0") for k in range(100)],
                  tmp_path / "other.log")
    assert main(["replay", str(tmp_path / "other.log"), "--csv", str(tmp_path / "est.csv"),
                 "-o", str(tmp_path / "out.log")]) == 3
    assert "no usable frame" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other.log"]
