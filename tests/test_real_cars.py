"""A real car's bus, end to end: opendbc's Toyota DBC unmodified, a mapping without periods
or ranges, a bus three quarters of whose frames no role uses, checksums, a second bus, the
summaries, log2csv's gaps and inspect's verdicts."""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from pathlib import Path

import can
import numpy as np
import pytest
from opendbc import get_generated_dbcs

from conftest import drive as library_drive
from conftest import first_minute, simulated_vehicle
from smo_can.can.config import load_can_config, parse_can_config
from smo_can.can.drive_log import wheel_speeds
from smo_can.can.input_encoder import role_values
from smo_can.can.replay import replay_log
from smo_can.can.tick import TickProcessor
from smo_can.cli.main import main
from smo_can.errors import ConfigError
from smo_can.estimation.registry import make_estimator
from smo_can.estimation.roles import WHEEL_ROLES
from smo_can.io.drive_csv import Drive, read_drive_csv, write_drive_csv
from smo_can.io.logs import read_log
from smo_can.sim.maneuvers import vehicle_config_for
from smo_can.testing.capture import Traffic, WheelSpeeds, bus_frames, mixed, with_periods, write_capture

ROOT = Path(__file__).resolve().parents[1]
TOYOTA = ROOT / "dbc" / "examples" / "toyota_new_mc_pt.toml"
PERIODS = {"KINEMATICS": 0.0125, "STEER_ANGLE_SENSOR": 0.0125, "SPEED": 0.025}
"""How the car sends them (a RAV4's rates); the mapping gives none: they are measured."""
TRAFFIC = Traffic(WheelSpeeds("WHEEL_SPEEDS", "WHEEL_SPEED_RL", "WHEEL_SPEED_RR"),
                  filler_messages=14, filler_period=0.025)
"""The wheel speeds (unmapped) and 14 other messages at 40 Hz: ~3/4 of the frames unmapped."""
MANEUVER = "track_laps_dry"


@pytest.fixture(scope="module")
def drive() -> Drive:
    """The first 60 s of the library's dry track laps (the RAV4 capture's length)."""
    return first_minute(MANEUVER)


@pytest.fixture(scope="module")
def capture(drive: Drive, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 60 s capture of the car's bus (candump -L), as the Toyota sends it."""
    path = tmp_path_factory.mktemp("toyota") / "rav4.log"
    write_capture(bus_frames(drive, with_periods(TOYOTA, PERIODS), TRAFFIC), path)
    return path


@pytest.fixture(scope="module")
def vehicle_toml(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return simulated_vehicle(tmp_path_factory, MANEUVER)


def _replay(log: Path, config_path: Path | None = None, *, document: dict | None = None,
            channel: str | None = None):
    config = (load_can_config(config_path or TOYOTA) if document is None
              else parse_can_config(document, "mapping", TOYOTA.parent))
    processor = TickProcessor(config, make_estimator("smo", vehicle_config_for(MANEUVER)),
                              rate=100.0, minimum_speed=1.0, encode_frames=False)
    return replay_log(log, processor, input_channel=channel), processor


def _mapping(**changes: dict) -> dict:
    document = tomllib.loads(TOYOTA.read_text())
    for section, tables in changes.items():
        for name, table in tables.items():
            document.setdefault(section, {}).setdefault(name, {}).update(table)
    return document


def test_the_published_dbc_loads_with_its_quirks_named() -> None:
    config = load_can_config(TOYOTA)
    text = "\n".join(config.warnings)
    assert "overlapping signals ignored (PCS_HUD)" in text
    for signal in ("ACCEL_Y", "YAW_RATE", "ACCEL_X"):  # [0|65535] on offset signals
        assert f"KINEMATICS.{signal}: DBC range [0, 65535]" in text
    assert "its bits carry -18.375..18.3405 m/s^2" in text  # the raw span, named
    assert all(config.messages[m].period is None for m in PERIODS)  # no GenMsgCycleTime


def test_the_capture_is_a_busy_bus(capture: Path) -> None:
    frames = list(read_log(capture))
    mapped = sum(1 for m in frames if m.arbitration_id in (0x24, 0x25, 0xB4))
    assert 0.2 < mapped / len(frames) < 0.3  # three quarters of the bus is of other IDs


def test_valid_and_accurate_with_no_period_and_no_range_given(drive: Drive, capture: Path) -> None:
    result, processor = _replay(capture)
    counters = processor.decoder.counters
    assert counters.rejected == 0  # the decorative ranges reject nothing
    assert counters.ignored == 0  # unmapped IDs never reached the decoder ...
    frames = result.log_frames
    assert frames is not None and frames.other_ids > 2 * counters.accepted  # ... but counted
    valid = result.trace.valid > 0.5
    assert valid.mean() >= 0.95
    truth = np.interp(result.trace.time, drive.time, drive.reference["body_slip_angle"])
    error = np.degrees(np.abs(result.trace.columns["body_slip_angle"] - truth))[valid]
    assert np.percentile(error, 99) <= 1.0
    assert {m.message for m in result.measured.values()} == set(PERIODS)
    assert processor.mapping_findings == []


def test_periods_are_measured_and_pinned(capture: Path, capsys: pytest.CaptureFixture[str],
                                         vehicle_toml: Path) -> None:
    assert main(["replay", str(capture), "--config", str(TOYOTA), "--vehicle",
                 str(vehicle_toml)]) == 0
    out = capsys.readouterr().out
    assert "KINEMATICS (yaw_rate, lateral_acceleration, longitudinal_acceleration): period" in out
    assert re.search(r"pin it: period = 0\.01(25|2\d*) in \[messages.KINEMATICS\]", out)
    # a mapped period far from the bus's is a warning (the staleness limits follow it)
    document = _mapping(messages={"SPEED": {"period": 0.1}})
    result, _ = _replay(capture, document=document)
    assert result.measured["vehicle_speed"].mismatch
    assert "but 100 ms expected" in result.measured["vehicle_speed"].describe()


def test_opendbc_name_gives_the_estimates_of_the_same_dbc_as_a_file(
        capture: Path, tmp_path: Path) -> None:
    (tmp_path / "toyota.dbc").write_text(get_generated_dbcs()["toyota_new_mc_pt_generated"])
    document = _mapping()
    document["can"]["dbc"] = str(tmp_path / "toyota.dbc")
    by_file, _ = _replay(capture, document=document)
    by_name, _ = _replay(capture)
    assert np.array_equal(by_file.trace.valid, by_name.trace.valid)
    for column, values in by_name.trace.columns.items():
        assert np.array_equal(values, by_file.trace.columns[column], equal_nan=True), column


def test_toyota_checksum_passes_real_frames_and_rejects_each_corrupted_one(
        capture: Path, tmp_path: Path) -> None:
    frames = list(read_log(capture))
    speed = [m for m in frames if m.arbitration_id == 0xB4]
    _, processor = _replay(capture)
    assert processor.decoder.counters.rejects["crc"] == 0
    corrupted = []
    for k, message in enumerate(frames):
        if message.arbitration_id == 0xB4:
            data = bytearray(message.data)
            data[k % 7] ^= 1 << (k % 8)  # one bit of the payload, never the checksum byte
            message = can.Message(timestamp=message.timestamp, arbitration_id=0xB4,
                                  is_extended_id=False, data=data, channel=message.channel)
        corrupted.append(message)
    write_capture(corrupted, tmp_path / "corrupted.log")
    _, processor = _replay(tmp_path / "corrupted.log")
    counters = processor.decoder.counters
    assert counters.rejects["crc"] == len(speed)
    assert "fails its toyota checksum (CHECKSUM)" in counters.details[("crc", "SPEED")].example


def test_a_second_bus_gives_the_same_estimates_on_its_channel(
        drive: Drive, capture: Path, tmp_path: Path) -> None:
    alone, _ = _replay(capture)
    car = list(read_log(capture))
    # another bus of the same car: the same IDs (a chassis bus repeating KINEMATICS) + others
    other = bus_frames(drive, with_periods(TOYOTA, PERIODS), Traffic(filler_messages=20),
                       channel="can1", seed=7)
    other = [can.Message(timestamp=m.timestamp - 0.0042, arbitration_id=m.arbitration_id,
                         is_extended_id=False, data=bytes(reversed(m.data)), channel="can1")
             for m in other]
    write_capture(mixed(car, other), tmp_path / "any.log")
    picked, processor = _replay(tmp_path / "any.log", channel="can0")
    for column, values in alone.trace.columns.items():
        assert np.array_equal(values, picked.trace.columns[column], equal_nan=True), column
    assert processor.decoder.counters.rejected == 0
    assert picked.log_frames is not None and picked.log_frames.other_channels == len(other)
    with pytest.raises(ConfigError, match=r"frame ID 0x2[45] comes on channels can1 and can0.*"
                                          r"--input-channel"):
        _replay(tmp_path / "any.log")
    with pytest.raises(ConfigError, match=r"no frame on channel 'can7'; the log has channel\(s\) "
                                          r"can0, can1"):
        _replay(tmp_path / "any.log", channel="can7")
    # a second bus of other IDs only needs no channel: the same estimates
    unrelated = [m for m in other if m.arbitration_id not in (0x24, 0x25, 0xB4)]
    write_capture(mixed(car, unrelated), tmp_path / "two.log")
    both, _ = _replay(tmp_path / "two.log")
    for column, values in alone.trace.columns.items():
        assert np.array_equal(values, both.trace.columns[column], equal_nan=True), column


def test_summaries_name_the_message_signal_and_value_of_rejects(
        capture: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        vehicle_toml: Path) -> None:
    document = _mapping(signals={"lateral_acceleration": {"min": -3.0, "max": 3.0}})
    (tmp_path / "narrow.toml").write_text(_toml(document))
    assert main(["replay", str(capture), "--config", str(tmp_path / "narrow.toml"),
                 "--vehicle", str(vehicle_toml)]) == 0
    out = capsys.readouterr().out
    assert "rejected range " in out
    assert "at KINEMATICS.ACCEL_Y: first KINEMATICS.ACCEL_Y = " in out
    assert "outside the accepted range [-3, 3] (lateral_acceleration)" in out
    assert main(["log2csv", str(capture), "--config", str(tmp_path / "narrow.toml"),
                 "-o", str(tmp_path / "d.csv")]) == 0
    assert "at KINEMATICS.ACCEL_Y" in capsys.readouterr().out


def test_log2csv_writes_a_stale_input_as_a_gap_never_a_frozen_value(
        capture: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    frames = [m for m in read_log(capture)
              if not (m.arbitration_id == 0x24 and 20.0 <= m.timestamp < 22.0)]
    write_capture(frames, tmp_path / "dropout.log")
    assert main(["log2csv", str(tmp_path / "dropout.log"), "--config", str(TOYOTA),
                 "-o", str(tmp_path / "d.csv")]) == 0
    assert "ticks with a stale input left out (a gap)" in capsys.readouterr().out
    rows = read_drive_csv(tmp_path / "d.csv")
    inside = (rows.time > 20.1) & (rows.time < 22.0)
    assert not inside.any()  # no row while KINEMATICS was silent ...
    assert ((rows.time > 19.5) & (rows.time < 20.0)).any() and (rows.time > 22.1).any()
    steps = np.diff(rows.yaw_rate[rows.time > 22.1])
    assert np.count_nonzero(steps) > 0.5 * steps.size  # ... and live values after it


def test_inspect_is_clean_on_the_right_mapping(capture: Path, capsys: pytest.CaptureFixture[str],
                                               vehicle_toml: Path) -> None:
    assert main(["inspect", str(capture), "--config", str(TOYOTA), "--vehicle",
                 str(vehicle_toml)]) == 0
    out = capsys.readouterr().out
    assert "findings: none" in out
    assert "WHEEL_SPEEDS.WHEEL_SPEED_RL / WHEEL_SPEED_RR" in out  # found by name, unmapped
    # the wheel-speed pair's slope is 1/track, and says so with the track width it gives
    assert TRAFFIC.wheels is not None and "over the track" not in out
    widths = re.findall(r"yaw rate against the rear wheel-speed difference: .*slope 1/track = "
                        r"\+(\d\.\d+) 1/m \(track width (\d\.\d\d) m\)", out)
    assert len(widths) == 1, out
    assert 1.0 / float(widths[0][0]) == pytest.approx(float(widths[0][1]), abs=0.01)
    assert float(widths[0][1]) == pytest.approx(TRAFFIC.track_width, rel=0.05)
    assert re.search(r"  period = 0\.01(25|2\d*) in \[messages.KINEMATICS\] \(measured", out)


@pytest.mark.parametrize("role", ["lateral_acceleration", "yaw_rate", "steering_wheel_angle"])
def test_inspect_names_the_flipped_role_and_the_scale_to_use(
        capture: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], vehicle_toml: Path,
        role: str) -> None:
    document = _mapping()
    right = document["signals"][role]["scale"]
    document["signals"][role]["scale"] = -right
    (tmp_path / "flipped.toml").write_text(_toml(document))
    assert main(["inspect", str(capture), "--config", str(tmp_path / "flipped.toml"),
                 "--vehicle", str(vehicle_toml)]) == 1
    out = capsys.readouterr().out
    findings = out[out.index("findings ("):]
    assert findings.startswith("findings (1):") and f"{role}: sign: its sign is flipped" in findings
    assert f"fix: scale = {right!r} in [signals.{role}] (now {-right!r})" in findings
    assert "unless" not in findings  # the rear wheel speeds settle which one it is
    # the tick finds it too, within the minute: the estimate does not stay valid
    result, processor = _replay(capture, document=document)
    assert any(role in finding.role.split(" or ") for finding in processor.mapping_findings)
    assert processor.counters.mapping_fault_ticks > 0.4 * len(result.trace.time)
    assert result.trace.valid.mean() < 0.6
    # replay's learned stiffness defers to the mapping (a probe: 'the TOML is off: correct it')
    capsys.readouterr()
    assert main(["replay", str(capture), "--config", str(tmp_path / "flipped.toml"),
                 "--vehicle", str(vehicle_toml), "-o", str(tmp_path / "out.log")]) == 0
    learned = next(line for line in capsys.readouterr().out.splitlines() if "learned" in line)
    assert re.search(r"\(but the inputs contradicted each other on \d+ ticks: fix the mapping "
                     r"first, smo-can inspect;", learned), learned


def test_a_speed_in_km_h_is_named_with_the_conversion(
        capture: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        vehicle_toml: Path) -> None:
    """A gain near a unit conversion is given as that conversion, not the fit's factor."""
    document = _mapping()
    document["signals"]["vehicle_speed"]["scale"] = 1.0  # the DBC's km/h taken as m/s
    (tmp_path / "kmh.toml").write_text(_toml(document))
    assert main(["inspect", str(capture), "--config", str(tmp_path / "kmh.toml"),
                 "--vehicle", str(vehicle_toml)]) == 1
    out = capsys.readouterr().out
    assert (f"scale = {1.0 / 3.6!r} in [signals.vehicle_speed] (now 1.0: the signal is in km/h, "
            "read as m/s)") in out


def _toml(document: dict) -> str:
    """A CAN TOML document as text (the few value types a mapping has)."""
    lines = []
    for section in ("can", "messages", "signals", "reference"):
        tables = document.get(section, {})
        if section == "can":
            lines.append("[can]")
            lines += [f"{k} = {_value(v)}" for k, v in tables.items()]
            continue
        for name, table in tables.items():
            lines.append(f"[{section}.{name}]")
            lines += [f"{k} = {_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def _value(value: object) -> str:
    if isinstance(value, str):
        return '"' + value + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else "nan"
    return str(value)


HYUNDAI = """
[can]
dbc = "opendbc:hyundai_kia_generic"
[messages.ESP12]
counter = "ESP12_AliveCounter"
[signals.steering_wheel_angle]
message = "SAS11"
signal = "SAS_Angle"
scale = 0.017453292519943295
[signals.yaw_rate]
message = "ESP12"
signal = "YAW_RATE"
scale = 0.017453292519943295
[signals.lateral_acceleration]
message = "ESP12"
signal = "LAT_ACCEL"
[signals.longitudinal_acceleration]
message = "ESP12"
signal = "LONG_ACCEL"
[signals.wheel_speed_rear_left]
message = "WHL_SPD11"
signal = "WHL_SPD_RL"
scale = 0.2777777777777778
[signals.wheel_speed_rear_right]
message = "WHL_SPD11"
signal = "WHL_SPD_RR"
scale = 0.2777777777777778
"""
"""A Hyundai Sonata's mapping (opendbc's hyundai_kia_generic as published; the speed from
the rear wheels): a newcomer's, from the README."""


def test_a_wrong_checksum_family_is_fixed_before_the_counter(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A capture without checksums read with a 4-bit one that passes 1 frame in 16: the
    counter's gaps come from the rejected frames, and inspect says to fix the checksum
    first, not to raise max_counter_skips."""
    truth = tmp_path / "sonata.toml"
    truth.write_text(HYUNDAI)
    config = with_periods(truth, {"ESP12": 0.01, "SAS11": 0.01, "WHL_SPD11": 0.01})
    write_capture(bus_frames(library_drive("step_steer"), config), tmp_path / "c.log")
    wrong = tmp_path / "wrong.toml"
    wrong.write_text(HYUNDAI.replace('counter = "ESP12_AliveCounter"',
                                     'counter = "ESP12_AliveCounter"\ncrc = "ESP12_Checksum"\n'
                                     'crc_algorithm = "honda"'))
    (tmp_path / "car.toml").write_text(
        (ROOT / "smo_can" / "data" / "sedan.toml").read_text())
    capsys.readouterr()
    assert main(["inspect", str(tmp_path / "c.log"), "--config", str(wrong),
                 "--vehicle", str(tmp_path / "car.toml")]) == 1
    out = capsys.readouterr().out
    assert "ESP12.ESP12_AliveCounter: counter: " in out
    assert "fix: fix ESP12's checksum first" in out and "raise [can] max_counter_skips" not in out
    assert "fail the honda checksum" in out


def test_an_input_clipped_at_its_range_end_is_noted(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The Hyundai's LAT_ACCEL ends at +-10.23 m/s^2: a drive above it is clipped by the
    sender (here by the encoder, as a sensor would), and inspect says so; the same drive
    within the range has no such note."""
    truth = tmp_path / "sonata.toml"
    truth.write_text(HYUNDAI)
    config = with_periods(truth, {"ESP12": 0.01, "SAS11": 0.01, "WHL_SPD11": 0.01})
    (tmp_path / "car.toml").write_text(
        (ROOT / "smo_can" / "data" / "sedan.toml").read_text())
    lines = {}
    for label, gain in (("within", 1.0), ("beyond", 2.5)):
        drive = library_drive("step_steer")  # a_y up to ~5 m/s^2
        drive = Drive(drive.time, drive.steering_wheel_angle, drive.yaw_rate,
                      gain * drive.lateral_acceleration, drive.longitudinal_acceleration,
                      drive.vehicle_speed)
        write_capture(bus_frames(drive, config), tmp_path / f"{label}.log")
        capsys.readouterr()
        main(["inspect", str(tmp_path / f"{label}.log"), "--config", str(truth),
              "--vehicle", str(tmp_path / "car.toml")])
        lines[label] = [line for line in capsys.readouterr().out.splitlines()
                        if "the sender clips there" in line]
    assert lines["within"] == []
    assert len(lines["beyond"]) == 1
    assert re.search(r"lateral_acceleration: held on an end of ESP12.LAT_ACCEL's range "
                     r"\(-10.23 / 10.24 m/s\^2\) on \d+ ticks, each lost", lines["beyond"][0])


def test_an_input_held_on_its_range_end_is_lost_not_trusted(tmp_path: Path) -> None:
    """The race car at 1.25 g on the Hyundai's LAT_ACCEL (+-10.23 m/s^2): a_y sits on the end
    through every hard corner. Stepped with the clipped value the estimate was valid 1.2 deg
    off in the first 40 s (3.4 over the drive); from the third tick on the end a_y is lost
    (the estimator holds), every such tick an input fault, and no valid tick is 0.7 deg off.
    A touch of the end for a tick or two by noise loses nothing: the dry track's vibrating
    a_y touches it 106 times and stays valid."""
    truth = tmp_path / "sonata.toml"
    truth.write_text(HYUNDAI)
    config = with_periods(truth, {"ESP12": 0.01, "SAS11": 0.01, "WHL_SPD11": 0.01})
    for name, rows, worst, lost, rate in (("race_laps_dry", 4001, 0.7, True, 100.0),
                                          ("track_laps_dry", 6001, 0.5, False, 100.0),
                                          ("track_laps_dry", 6001, 0.5, False, 200.0)):
        drive = library_drive(name).rows(slice(0, rows))
        write_capture(bus_frames(drive, config), tmp_path / f"{name}.log")
        processor = TickProcessor(load_can_config(truth),  # (counted in frames: any rate)
                                  make_estimator("smo", vehicle_config_for(name)),
                                  rate=rate, minimum_speed=1.0, encode_frames=False)
        result = replay_log(tmp_path / f"{name}.log", processor)
        valid = result.trace.valid > 0.5
        truth_slip = np.interp(result.trace.time, drive.time, drive.reference["rear_slip_angle"])
        error = np.degrees(np.abs(result.trace.columns["rear_slip_angle"] - truth_slip))
        at_speed = np.interp(result.trace.time, drive.time, drive.vehicle_speed) > 5.0
        assert error[valid & at_speed].max() < worst, name
        clipped = processor.counters.clipped.get("lateral_acceleration", 0)
        beyond = int(np.count_nonzero(np.abs(drive.lateral_acceleration) > 10.24))
        if lost:  # lost from the third frame on the end: most ticks beyond it, never more
            assert 0.8 * beyond < clipped <= beyond, (clipped, beyond)
        else:
            assert clipped == 0 and valid.mean() > 0.97, name


def test_csv2log_says_which_values_the_layout_cannot_carry(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The race car's a_y beyond the Hyundai's LAT_ACCEL (+-10.23 m/s^2): csv2log writes the
    frames clamped, as the sender would, and says how many values and what the signal
    carries (it wrote them silently, as make_capture did a magnitude without its sign)."""
    (tmp_path / "sonata.toml").write_text(HYUNDAI.replace(
        'counter = "ESP12_AliveCounter"', 'counter = "ESP12_AliveCounter"\nperiod = 0.01')
        + "[messages.SAS11]\nperiod = 0.01\n[messages.WHL_SPD11]\nperiod = 0.02\n")
    drive = library_drive("race_laps_dry").rows(slice(0, 4001))
    write_drive_csv(drive, tmp_path / "race.csv")
    capsys.readouterr()
    assert main(["csv2log", str(tmp_path / "race.csv"), "--config", str(tmp_path / "sonata.toml"),
                 "-o", str(tmp_path / "race.log")]) == 0
    err = capsys.readouterr().err
    beyond = int(np.count_nonzero((drive.lateral_acceleration < -10.23)
                                  | (drive.lateral_acceleration > 10.24)))
    assert beyond > 100
    assert (f"warning: lateral_acceleration: {beyond} of 4001 values (" in err
            and "outside what ESP12.LAT_ACCEL carries through the mapping (-10.23 .. 10.24 "
                "m/s^2): written clamped; the drive goes beyond the signal's range" in err), err
    assert err.count("csv2log: warning") == 1, err  # (a_y only)


@pytest.mark.parametrize("dbc_range", ["[0|51]", "[0|0]"])
def test_csv2log_names_a_missing_sign_bit_under_a_negative_scale(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], dbc_range: str) -> None:
    """A review's probe: a clockwise yaw-rate magnitude (unsigned, mapped with a negative
    scale) carries no positive value; the warning blamed the drive's range, not the missing
    sign bit. Without a DBC range ([0|0]: none) nothing was clamped, and csv2log ended in an
    OverflowError (exit 70): the bits' span is the range then."""
    examples = Path(__file__).resolve().parents[1] / "dbc" / "examples"
    dbc = (examples / "other_layout.dbc").read_text()
    old = 'YAW_RATE_CW m0 : 15|16@0- (0.01,0) [-250|250]'
    assert old in dbc
    (tmp_path / "other_layout.dbc").write_text(
        dbc.replace(old, f"YAW_RATE_CW m0 : 15|8@0+ (0.2,0) {dbc_range}"))
    (tmp_path / "other_layout.toml").write_text((examples / "other_layout.toml").read_text())
    drive = library_drive("step_steer")
    write_drive_csv(drive, tmp_path / "drive.csv")
    capsys.readouterr()
    assert main(["csv2log", str(tmp_path / "drive.csv"), "--config",
                 str(tmp_path / "other_layout.toml"), "-o", str(tmp_path / "drive.log")]) == 0
    err = capsys.readouterr().err
    positive = int(np.count_nonzero(drive.yaw_rate > 0.0))
    assert (f"warning: yaw_rate: {positive} of {drive.time.size} values" in err
            and "it carries no positive value: a sign bit the mapping lacks?" in err), err
    assert len(list(read_log(tmp_path / "drive.log"))) > 1000


def test_csv2log_warns_of_wheel_speeds_the_mapping_cannot_carry(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A review: the warning of values written clamped checked the five sensors only; mapped
    rear wheel speeds whose signal ends at 100 km/h were clamped on the race car's straights
    (to 60 m/s) without a word."""
    examples = Path(__file__).resolve().parents[1] / "dbc" / "examples"
    dbc = (examples / "other_layout.dbc").read_text()
    old = 'WHL_SPD_RL : 39|16@0+ (0.01,0) [0|400]'
    assert old in dbc
    (tmp_path / "other_layout.dbc").write_text(dbc.replace(old, old.replace("400", "100")))
    (tmp_path / "other_layout.toml").write_text((examples / "other_layout.toml").read_text())
    drive = library_drive("race_laps_dry").rows(slice(0, 4001))
    write_drive_csv(drive, tmp_path / "race.csv")
    capsys.readouterr()
    assert main(["csv2log", str(tmp_path / "race.csv"), "--config",
                 str(tmp_path / "other_layout.toml"), "-o", str(tmp_path / "race.log")]) == 0
    err = capsys.readouterr().err
    beyond = int(np.count_nonzero(drive.vehicle_speed > 100.0 / 3.6))
    assert beyond > 100
    assert (f"warning: wheel_speed_rear_left: {beyond} of 4001 values (" in err
            and "outside what WHEEL_SPEED.WHL_SPD_RL carries through the mapping (0 .. 27.78 "
                "m/s): written clamped; the drive goes beyond the signal's range" in err), err
    assert "wheel_speed_rear_right" not in err  # (its signal carries 400 km/h)


def test_the_wheel_speeds_checked_are_those_written() -> None:
    """uncarried_inputs checks the wheel speeds the frames carry, computed for the whole drive
    at once (row by row it took 1 s and 205 MB for an hour): the same values as the tick's
    role_values, NaN and the clamp at 0 included."""
    base = library_drive("standstill_drive_off_stop")  # (the session's: not changed)
    drive = dataclasses.replace(base, yaw_rate=base.yaw_rate.copy(),
                                vehicle_speed=base.vehicle_speed.copy())
    drive.yaw_rate[5] = math.nan
    drive.vehicle_speed[7] = math.nan
    at_once = wheel_speeds(drive, WHEEL_ROLES, 1.5)
    for k, (_, sample) in enumerate(drive.samples()):
        row = role_values(sample, track_width=1.5)
        for role in WHEEL_ROLES:
            assert at_once[role][k] == row[role] or (math.isnan(at_once[role][k])
                                                     and math.isnan(row[role])), (k, role)
    assert np.any(at_once["wheel_speed_rear_left"] == 0.0)  # (a standstill's noise: clamped)


def test_inspect_names_the_alive_counters_a_mapping_leaves_unchecked(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A counter is what tells a frozen sender (its last frame repeated) from one that
    measures; opendbc checks none on this Hyundai, so the draft sets none. On a capture
    whose ESP12 and SAS11 count, inspect names both with the line to add; where they do not
    count (a sender without them), or the mapping checks them, it names none."""
    periods = {"ESP12": 0.02, "SAS11": 0.01, "WHL_SPD11": 0.02}
    counting = tmp_path / "counting.toml"
    counting.write_text(HYUNDAI + '[messages.SAS11]\ncounter = "MsgCount"\n')
    plain = tmp_path / "plain.toml"
    plain.write_text(HYUNDAI.replace('[messages.ESP12]\ncounter = "ESP12_AliveCounter"\n', ""))
    assert main(["simulate", "track_laps_dry", "-d", str(tmp_path)]) == 0
    vehicle = str(tmp_path / "track_laps_dry.toml")
    lines = {}
    for truth in (counting, plain):
        log = tmp_path / f"{truth.stem}.log"
        write_capture(bus_frames(first_minute("track_laps_dry"), with_periods(truth, periods)),
                      log)
        for mapping in (plain, counting):
            capsys.readouterr()
            main(["inspect", str(log), "--config", str(mapping), "--vehicle", vehicle])
            lines[truth.stem, mapping.stem] = [
                line.strip() for line in capsys.readouterr().out.splitlines()
                if "tells a frozen sender" in line]
    assert lines["counting", "plain"] == [
        "ESP12.ESP12_AliveCounter counts by one (modulo 16) on 399 of the 399 steps of the "
        "first 400 frames: check it, it tells a frozen sender: [messages.ESP12] counter = "
        '"ESP12_AliveCounter"',
        "SAS11.MsgCount counts by one (modulo 16) on 399 of the 399 steps of the first 400 "
        'frames: check it, it tells a frozen sender: [messages.SAS11] counter = "MsgCount"']
    assert lines["counting", "counting"] == [] and lines["plain", "plain"] == []


def test_a_stale_input_last_seen_on_its_range_end_is_counted_stale_not_clipped(
        tmp_path: Path) -> None:
    """a_y on the Hyundai's end for 0.5 s, then its message (ESP12) stops while the others
    go on: its clipped count is the ticks it was fresh on the end, not also the second of
    silence after (each such tick counted twice before: stale, and clipped)."""
    truth = tmp_path / "sonata.toml"
    truth.write_text(HYUNDAI)
    config = with_periods(truth, {"ESP12": 0.01, "SAS11": 0.01, "WHL_SPD11": 0.01})
    t = np.arange(0.0, 1.5, 0.01)
    drive = Drive(t, 0.05 + 0 * t, 0.2 + 0 * t, 12.0 + 0 * t, 0 * t, 20.0 + 0 * t, name="end")
    esp12 = config.messages["ESP12"].frame_id
    frames = [m for m in bus_frames(drive, config)
              if m.arbitration_id != esp12 or m.timestamp < 0.5]
    write_capture(frames, tmp_path / "silent.log")
    processor = TickProcessor(load_can_config(truth), make_estimator("smo", vehicle_config_for(
        "step_steer")), rate=100.0, minimum_speed=1.0, encode_frames=False)
    replay_log(tmp_path / "silent.log", processor)
    clipped = processor.counters.clipped.get("lateral_acceleration", 0)
    assert 30 <= clipped <= 50, clipped  # <= 0.5 s on the end (134 when the silence counted)
    assert processor.counters.input_fault_ticks >= 140  # clipped, then stale: all faults


def test_a_log_clipped_throughout_names_the_input_it_lost(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """a_y on the range end from start to end: nothing is estimated, and replay's refusal
    says which input was lost and why, not only that no tick had every input."""
    truth = tmp_path / "sonata.toml"
    truth.write_text(HYUNDAI)
    config = with_periods(truth, {"ESP12": 0.01, "SAS11": 0.01, "WHL_SPD11": 0.01})
    t = np.arange(0.0, 1.0, 0.01)
    drive = Drive(t, 0.05 + 0 * t, 0.2 + 0 * t, 12.0 + 0 * t, 0 * t, 20.0 + 0 * t, name="end")
    write_capture(bus_frames(drive, config), tmp_path / "clipped.log")
    (tmp_path / "car.toml").write_text((ROOT / "smo_can" / "data" / "sedan.toml").read_text())
    capsys.readouterr()
    assert main(["replay", str(tmp_path / "clipped.log"), "--config", str(truth),
                 "--vehicle", str(tmp_path / "car.toml")]) == 3
    err = capsys.readouterr().err
    assert "no tick had every input role" in err
    assert re.search(r"held on an end of its signal's range, so lost: lateral_acceleration "
                     r"\(\d+ ticks\)", err), err


def _signal(length: int, signed: bool, factor: float, offset: float,
            minimum: float | None = None, maximum: float | None = None) -> object:
    from cantools.database.can import Signal
    from cantools.database.conversion import BaseConversion

    return Signal(name="s", start=0, length=length, is_signed=signed, minimum=minimum,
                  maximum=maximum, conversion=BaseConversion.factory(scale=factor, offset=offset))


def test_clip_ends_are_the_raw_values_a_sender_can_hold() -> None:
    """The ends in SI: the DBC's range where it is the signal's own, clamped to its bits and
    to the raw grid; the bits' span where the range is decoration; +-the top for a magnitude
    whose sign another signal carries; none at a zero end."""
    from smo_can.can.ranges import clip_ends

    inf = math.inf
    lateral = _signal(11, False, 0.01, -10.23, -10.23, 10.24)  # the Hyundai's LAT_ACCEL
    ends = clip_ends(lateral, -10.23, 10.24, 1.0, 0.0)
    assert (ends.low, ends.high) == pytest.approx((-10.23, 10.24))
    off_grid = clip_ends(lateral, -10.235, 10.245, 1.0, 0.0)  # ends between raw steps
    assert (off_grid.low, off_grid.high) == pytest.approx((-10.23, 10.24))
    toyota = _signal(10, False, 0.03589, -18.375, 0, 65535)  # decorative: its bits, flipped
    ends = clip_ends(toyota, -inf, inf, -1.0, 0.0)
    assert (ends.low, ends.high) == pytest.approx((-18.34047, 18.375))
    wide = clip_ends(toyota, -20.0, 20.0, 1.0, 0.0)  # a range wider than its bits
    assert (wide.low, wide.high) == pytest.approx((-18.375, 18.34047))
    magnitude = _signal(14, False, 0.01, 0.0, 0.0, 163.83)  # deg/s, its sign elsewhere
    ends = clip_ends(magnitude, 0.0, 163.83, math.pi / 180.0, 0.0, sign_bit=True)
    assert (ends.low, ends.high) == pytest.approx((-2.85937, 2.85937), rel=1e-5)
    speed = clip_ends(_signal(16, False, 0.01, 0.0, 0.0, 655.35), 0.0, 655.35, 1 / 3.6, 0.0)
    assert speed.low == -inf and speed.high == pytest.approx(182.0417, rel=1e-5)
