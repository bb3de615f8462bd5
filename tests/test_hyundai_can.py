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


@pytest.fixture(scope="module")
def repeated(capture: Path) -> tuple[Path, int]:
    """The capture with every 10th WHL_SPD11 frame sent twice (a sender that repeats itself;
    the copy 1 ms later, its checksum still good), and the number of copies."""
    frames, copies = [], 0
    for k, message in enumerate(read_log(capture)):
        frames.append(message)
        if message.arbitration_id == WHEELS and k % 10 == 0:
            frames.append(can.Message(timestamp=message.timestamp + 0.001,
                                      arbitration_id=WHEELS, is_extended_id=False,
                                      data=message.data, channel=message.channel))
            copies += 1
    path = capture.parent / "repeated.log"
    write_capture(frames, path)
    return path, copies


def test_a_repeated_wheel_speed_frame_is_refused_by_the_counters_low_half(
        drafted: Path, repeated: tuple[Path, int]) -> None:
    """Each copy is a counter reject, nothing else is."""
    log, copies = repeated
    _, processor = _replay(drafted, log)
    counters = processor.decoder.counters
    assert counters.rejects["counter"] == copies == counters.rejected > 250


@pytest.fixture(scope="module")
def bare(drafted: Path) -> Path:
    """The draft without its WHL_SPD11 table (a newcomer's own first mapping)."""
    path = drafted.parent / "bare.toml"
    path.write_text(re.sub(r"\[messages.WHL_SPD11\]\n(.*\n)*?\n", "", drafted.read_text()))
    assert "WHL_SPD11" not in tomllib.loads(path.read_text())["messages"]
    return path


@pytest.fixture(scope="module")
def vehicle(drafted: Path) -> Path:
    """The simulated car's vehicle TOML."""
    assert main(["simulate", MANEUVER, "-d", str(drafted.parent)]) == 0
    return drafted.parent / f"{MANEUVER}.toml"


def _inspect(log: Path, mapping: Path, vehicle: Path, capsys: pytest.CaptureFixture[str]) -> str:
    capsys.readouterr()
    main(["inspect", str(log), "--config", str(mapping), "--vehicle", str(vehicle)])
    return capsys.readouterr().out


def test_inspect_names_the_family_a_mapping_without_it_leaves_unchecked(
        bare: Path, capture: Path, vehicle: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Inspect finds WHL_SPD11's checksum (once, though both of its halves pass) and names
    the lines that check it; the wheel speeds' values are shown, and the speed, their mean,
    is not held against them."""
    out = _inspect(capture, bare, vehicle, capsys)
    found = re.findall(r"WHL_SPD11\.\S+ passes the (\S+) checksum on all \d+ distinct frames "
                       r"tried; check it: \[messages.WHL_SPD11\] crc = \"(\w+)\", "
                       r'crc_algorithm = "hyundai"', out)
    assert found == [("hyundai", "WHL_SPD_Checksum_LSB")], out
    # SAS11's first frames on the straight are all alike (all zero): they pass a nibble sum
    # and say nothing of its CheckSum (which the capture leaves 0: it is not a checksum)
    assert "SAS11.CheckSum passes" not in out, out
    assert re.search(r"wheel_speed_rear_left: WHL_SPD11.WHL_SPD_RL: \d+ frames, .*, "
                     r"min/p1/p50/p99/max [\d.]+/.* m/s\n", out), out
    assert "not judged (the speed is the rear wheels' mean" in out, out


def test_inspect_tells_a_car_that_sends_no_checksum_to_drop_it(
        drafted: Path, bare: Path, vehicle: Path, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """A legacy Hyundai (opendbc checks neither there) leaves WHL_SPD11's checksum and
    counter 0, as a capture made with the bare mapping does: the drafted checksum fails on
    every frame, and inspect says to remove it, not to look for another family."""
    write_capture(bus_frames(first_minute(MANEUVER), with_periods(bare, PERIODS)),
                  tmp_path / "legacy.log")
    out = _inspect(tmp_path / "legacy.log", drafted, vehicle, capsys)
    assert re.search(r"WHL_SPD11: \d+ of \d+ distinct frames fail the hyundai checksum", out), out
    assert ("remove crc (and a counter that stands still too) from [messages.WHL_SPD11]: "
            "WHL_SPD_Checksum_LSB is 0 in all") in out, out


def test_inspect_says_a_repeated_count_is_no_skip_to_allow(
        drafted: Path, repeated: tuple[Path, int], vehicle: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """Every 10th WHL_SPD11 frame sent twice: the counter's finding names the repeats, and
    does not advise raising max_counter_skips (no tolerance forgives a repeat)."""
    out = _inspect(repeated[0], drafted, vehicle, capsys)
    assert "WHL_SPD_AliveCounter_LSB repeats its count (" in out, out
    assert "raise [can] max_counter_skips" not in out, out


def test_inspect_names_a_message_that_came_with_the_other_id_format(
        drafted: Path, capture: Path, vehicle: Path, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """Every WHL_SPD11 frame as a 29-bit ID: inspect's finding says so, with the DBC's
    format, and so does replay's error (nothing estimated without the speed)."""
    frames = [can.Message(timestamp=m.timestamp, arbitration_id=m.arbitration_id,
                          is_extended_id=m.arbitration_id == WHEELS, data=m.data,
                          channel=m.channel) for m in read_log(capture)]
    write_capture(frames, tmp_path / "extended.log")
    out = _inspect(tmp_path / "extended.log", drafted, vehicle, capsys)
    assert re.search(r"no frame of WHL_SPD11 \(0x386, 11-bit in the DBC\) in the log, but "
                     r"0x386 as a 29-bit ID \(of the log's 3001 look-alike frames\)", out), out
    assert main(["replay", str(tmp_path / "extended.log"), "--config", str(drafted),
                 "--vehicle", str(vehicle)]) == 3
    error = capsys.readouterr().err
    assert "; WHL_SPD11 (0x386) came as a 29-bit ID: check its extended flag in the DBC" in (
        error), error


def test_replay_names_the_implausible_values_it_held(drafted: Path, capture: Path,
                                                     vehicle: Path, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    """Every 50th SAS11 frame with an angle of 2867 deg (SAS11 has no checksum opendbc knows;
    the DBC's range passes it): the frames are accepted, the plausibility gate holds the
    values, and replay's summary says how many (a newcomer saw valid ticks fall with no
    reason given)."""
    spiked, spikes = [], 0
    for k, message in enumerate(read_log(capture)):
        if message.arbitration_id == 0x2B0 and k % 50 == 0:
            data = bytearray(message.data)
            data[0], data[1] = 0x00, 0x70  # raw 0x7000 x 0.1 deg
            message = can.Message(timestamp=message.timestamp, arbitration_id=0x2B0,
                                  is_extended_id=False, data=data, channel=message.channel)
            spikes += 1
        spiked.append(message)
    write_capture(spiked, tmp_path / "spiked.log")
    capsys.readouterr()
    assert main(["replay", str(tmp_path / "spiked.log"), "--config", str(drafted),
                 "--vehicle", str(vehicle)]) == 0
    out = capsys.readouterr().out
    found = re.search(r"rejected 0;.*\(implausible: steering_wheel_angle (\d+)\)", out)
    assert found is not None, out
    assert 0.9 * spikes <= int(found[1]) <= spikes, (spikes, out)  # (one before the start)


def test_a_wrong_period_is_one_finding_for_the_message(
        drafted: Path, capture: Path, vehicle: Path, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """ESP12 pinned at 10 ms, sent every 20: one finding naming its three roles, with the
    fix (a newcomer saw it three times, once per role)."""
    wrong = tmp_path / "wrong.toml"
    wrong.write_text(drafted.read_text().replace("[messages.ESP12]\n",
                                                 "[messages.ESP12]\nperiod = 0.01\n"))
    out = _inspect(capture, wrong, vehicle, capsys)
    found = re.findall(r"ESP12 \((.*)\): period 20 ms measured .*, but 10 ms expected", out)
    assert found == ["yaw_rate, lateral_acceleration, longitudinal_acceleration"], out
    assert "fix: [messages.ESP12] period = 0.02" in out, out


def test_inspect_takes_the_vehicle_toml_beside_the_log_as_replay_does(
        drafted: Path, capture: Path, vehicle: Path, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """Without --vehicle, car.log's car.toml (a newcomer saw inspect take the sedan where
    replay took the TOML beside the log)."""
    log = tmp_path / "car.log"
    log.write_bytes(capture.read_bytes())
    (tmp_path / "car.toml").write_text(vehicle.read_text())
    capsys.readouterr()
    main(["inspect", str(log), "--config", str(drafted)])
    assert f"vehicle {tmp_path / 'car.toml'};" in capsys.readouterr().out


def test_replay_names_a_unit_as_inspect_does(drafted: Path, capture: Path, vehicle: Path,
                                             tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    """The steering's scale to SI left out (degrees read as radians): replay's mapping line
    gives the degree's factor, as inspect does, not the 1/60 it measured (a newcomer)."""
    text = drafted.read_text()
    assert "scale = 0.017453292519943295   # [Deg]" in text
    raw = tmp_path / "raw.toml"
    raw.write_text(text.replace("scale = 0.017453292519943295   # [Deg]", "# [Deg]", 1))
    capsys.readouterr()
    main(["replay", str(capture), "--config", str(raw), "--vehicle", str(vehicle)])
    out = capsys.readouterr().out
    assert ("steering_wheel_angle: gain contradicted by the data" in out
            and "multiply its scale by 0.0174533 (the signal is in degrees, read as radians" in
            out), out
