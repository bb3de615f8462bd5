"""A Hyundai / Kia on classic CAN end to end: opendbc's hyundai_kia_generic DBC unmodified and
the mapping ``smo-can draft`` writes of it, on a simulated capture written as the car sends
it: valid, WHL_SPD11's checksum (opendbc's safety's bit count, split over two signals) checked
on every frame, a corrupted one refused, and inspect naming the family for a mapping without
it."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import can
import pytest

from conftest import first_minute
from smo_can.can.config import load_can_config
from smo_can.can.replay import replay_log
from smo_can.can.tick import TickProcessor
from smo_can.cli.main import main
from smo_can.estimation.registry import make_estimator
from smo_can.io.logs import read_log
from smo_can.sim.maneuvers import vehicle_config_for
from smo_can.testing.capture import Traffic, bus_frames, with_periods, write_capture

pytest.importorskip("opendbc")

PERIODS = {"ESP12": 0.02, "SAS11": 0.01, "WHL_SPD11": 0.02}
WHEELS = 0x386
UNCOVERED_BITS = {14, 15, 30, 31}
"""WHL_SPD11's alive counter, which its checksum leaves out (as opendbc's does)."""
MANEUVER = "track_laps_dry"


@pytest.fixture(scope="module")
def drafted(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``smo-can draft opendbc:hyundai_kia_generic``, as written."""
    path = tmp_path_factory.mktemp("kia") / "kia.toml"
    assert main(["draft", "opendbc:hyundai_kia_generic", "-o", str(path)]) == 0
    return path


@pytest.fixture(scope="module")
def capture(drafted: Path) -> Path:
    """60 s of the dry track laps as the car sends them, beside 12 other messages."""
    path = drafted.parent / "kia.log"
    write_capture(bus_frames(first_minute(MANEUVER), with_periods(drafted, PERIODS),
                             Traffic(filler_messages=12, filler_period=0.02)), path)
    return path


def _replay(mapping: Path, log: Path):  # type: ignore[no-untyped-def]
    processor = TickProcessor(load_can_config(mapping),
                              make_estimator("smo", vehicle_config_for(MANEUVER)), rate=100.0,
                              minimum_speed=1.0, encode_frames=False)
    return replay_log(log, processor), processor


def test_the_draft_checks_the_wheel_speeds_checksum(drafted: Path, capture: Path) -> None:
    """The draft maps WHL_SPD11's checksum to the hyundai family and its alive counter's low
    half as the counter; every frame passes both and the estimate is valid."""
    table = tomllib.loads(drafted.read_text())["messages"]["WHL_SPD11"]
    assert table == {"crc": "WHL_SPD_Checksum_LSB", "crc_algorithm": "hyundai",
                     "counter": "WHL_SPD_AliveCounter_LSB"}
    assert "a repeated frame is refused" in drafted.read_text()
    config = load_can_config(drafted)
    assert config.messages["WHL_SPD11"].checksum.algorithm == "hyundai"  # type: ignore[union-attr]
    result, processor = _replay(drafted, capture)
    counters = processor.decoder.counters
    assert counters.rejected == 0, counters.describe_rejects()
    assert counters.accepted > 0.99 * 60 * (50 + 100 + 50)
    assert (result.trace.valid > 0.5).mean() >= 0.95


def test_each_corrupted_wheel_speed_frame_fails_the_checksum(drafted: Path, capture: Path,
                                                             tmp_path: Path) -> None:
    """One bit flipped in each WHL_SPD11 frame, anywhere but the counter's four: every one is
    a crc reject naming the family and the signal."""
    corrupted, expected, bits = [], 0, [b for b in range(64) if b not in UNCOVERED_BITS]
    for k, message in enumerate(read_log(capture)):
        if message.arbitration_id == WHEELS:
            data = bytearray(message.data)
            bit = bits[k % len(bits)]
            data[bit // 8] ^= 1 << (bit % 8)
            message = can.Message(timestamp=message.timestamp, arbitration_id=WHEELS,
                                  is_extended_id=False, data=data, channel=message.channel)
            expected += 1
        corrupted.append(message)
    write_capture(corrupted, tmp_path / "corrupted.log")
    _, processor = _replay(drafted, tmp_path / "corrupted.log")
    counters = processor.decoder.counters
    assert counters.rejects["crc"] == expected == counters.rejected > 2900
    assert "fails its hyundai checksum (WHL_SPD_Checksum_LSB)" in counters.details[
        ("crc", "WHL_SPD11")].example


def test_a_repeated_wheel_speed_frame_is_refused_by_the_counters_low_half(
        drafted: Path, capture: Path, tmp_path: Path) -> None:
    """Every 10th WHL_SPD11 frame sent twice (a sender that repeats itself; the copy 1 ms
    later, its checksum still good): each copy is a counter reject, nothing else is."""
    repeated, copies = [], 0
    for k, message in enumerate(read_log(capture)):
        repeated.append(message)
        if message.arbitration_id == WHEELS and k % 10 == 0:
            repeated.append(can.Message(timestamp=message.timestamp + 0.001,
                                        arbitration_id=WHEELS, is_extended_id=False,
                                        data=message.data, channel=message.channel))
            copies += 1
    write_capture(repeated, tmp_path / "repeated.log")
    _, processor = _replay(drafted, tmp_path / "repeated.log")
    counters = processor.decoder.counters
    assert counters.rejects["counter"] == copies == counters.rejected > 250


def test_inspect_names_the_family_a_mapping_without_it_leaves_unchecked(
        drafted: Path, capture: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The draft without its WHL_SPD11 table: inspect finds the checksum (once, though both of
    its halves pass) and names the lines that check it."""
    text = drafted.read_text()
    bare = tmp_path / "bare.toml"
    bare.write_text(re.sub(r"\[messages.WHL_SPD11\]\n(.*\n)*?\n", "", text))
    assert "WHL_SPD11" not in tomllib.loads(bare.read_text())["messages"]
    assert main(["simulate", MANEUVER, "-d", str(tmp_path)]) == 0
    capsys.readouterr()
    main(["inspect", str(capture), "--config", str(bare), "--vehicle",
          str(tmp_path / f"{MANEUVER}.toml")])
    out = capsys.readouterr().out
    found = re.findall(r"WHL_SPD11.WHL_SPD_Checksum_\w+ passes the (\S+) checksum on all \d+ "
                       r'frames tried; check it: \[messages.WHL_SPD11\] crc = '
                       r'"WHL_SPD_Checksum_LSB", crc_algorithm = "hyundai"', out)
    assert found == ["hyundai"], out
