"""Hostile and broken input (issue 10): the ESC's own status, look-alike frames, impossible
values, logger glitches, bad files. Each case ends in a clear refusal (exit 3, 2 for usage)
naming its cause, or in an estimate flagged invalid; nothing valid is lost or overwritten."""

from __future__ import annotations

import contextlib
import math
import os
import re
import shutil
from pathlib import Path

import can
import cantools
import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from smo_can.can.codec import OutputEncoder
from smo_can.can.config import load_can_config, load_default_can_config, parse_can_config
from smo_can.can.decoder import InputDecoder
from smo_can.can.drive_log import frames_from_drive
from smo_can.can.e2e import frame_checksum
from smo_can.can.input_encoder import InputEncoder, role_values
from smo_can.can.replay import replay
from smo_can.can.tick import TickProcessor
from smo_can.cli.common import atomic_output
from smo_can.cli.main import main
from smo_can.errors import ConfigError, DriveFormatError
from smo_can.estimation.records import Estimate, SensorSample
from smo_can.estimation.registry import make_estimator
from smo_can.io.drive_csv import Drive, read_drive_csv, write_drive_csv
from smo_can.io.logs import FrameFilter, frame, open_log_writer, read_log
from smo_can.io.toml_files import read_toml
from smo_can.io.vehicle_toml import load_default_vehicle_config

ROOT = Path(__file__).resolve().parents[1]
CONFIG = load_default_can_config()
DEFAULT_TOML = (ROOT / "dbc" / "smo_can.toml").read_text()
DEFAULT_DBC = (ROOT / "dbc" / "smo_can.dbc").read_text()
VEHICLE = load_default_vehicle_config()
ID = {name: m.frame_id for name, m in CONFIG.messages.items()}
HEADER = "time,steering_wheel_angle,yaw_rate,lateral_acceleration,longitudinal_acceleration," \
         "vehicle_speed"


def smooth_drive(seconds: float = 10.0) -> Drive:
    t = np.arange(0.0, seconds, 0.01)
    w = 2 * math.pi * 0.3
    return Drive(t, 0.6 * np.sin(w * t), 0.2 * np.sin(w * t - 0.3), 3.0 * np.sin(w * t - 0.4),
                 -0.5 + 0.2 * np.cos(w * t), 15.0 + 2.0 * np.sin(0.5 * t), name="smooth")


def processor(config=CONFIG) -> TickProcessor:
    return TickProcessor(config, make_estimator("smo", VEHICLE), rate=100.0,
                         minimum_speed=VEHICLE.observer.minimum_speed)


def messages(frames, extended: bool = False) -> list[can.Message]:
    return [can.Message(timestamp=t, arbitration_id=i, data=d, is_extended_id=extended)
            for t, i, d in frames]


def with_signal(frame_id: int, data: bytes, **signals: float) -> bytes:
    """The frame with some signals changed and its checksum recomputed."""
    message = CONFIG.database.get_message_by_frame_id(frame_id)
    values = message.decode(data, decode_choices=False, scaling=True)
    values.update(signals)
    out = bytearray(message.encode(values, strict=False))
    out[7] = frame_checksum(frame_id, out, 7)
    return bytes(out)


def decode_output(frame_id: int, data: bytes) -> dict[str, float]:
    message = CONFIG.output_database.get_message_by_frame_id(frame_id)
    return message.decode(data, decode_choices=False)


def write_log(path: Path, items: list[can.Message]) -> Path:
    writer = open_log_writer(path)
    for message in items:
        writer.on_message_received(message)
    writer.stop()
    return path


# 1. the ESC's own status ------------------------------------------------------------------
STATUS = [("SAS_Steering", "SAS_Status"), ("YRS_Inertial", "YRS_Status"),
          ("ESC_VehicleSpeed", "SpeedStatus")]


@pytest.mark.parametrize(("message", "signal"), STATUS)
def test_a_status_fault_invalidates_every_output_frame_of_its_window(message: str,
                                                                     signal: str) -> None:
    """Status = Fault (2) for 4 s, CRC and counter valid: every SMO_Estimate frame of that
    window has EstimateValid = 0, InputFault = 1, and SMO_Parameters ParametersValid = 0."""
    frames = []
    faulted = 0
    for t, i, data in frames_from_drive(smooth_drive(10.0), CONFIG, references=False):
        if i == ID[message] and 3.0 <= t < 7.0:
            data = with_signal(i, data, **{signal: 2})
            faulted += 1
        frames.append((t, i, data))
    p = processor()
    result = replay(messages(frames), p)
    assert p.decoder.counters.rejects["status"] == faulted
    window = [(t, decode_output(i, d)) for t, i, d in result.output_frames if 3.015 < t < 7.0]
    estimates = [v for _, v in window if "EstimateValid" in v]
    parameters = [v for _, v in window if "ParametersValid" in v]
    assert len(estimates) > 390 and len(parameters) > 35  # 10 ms, 100 ms
    assert all(v["EstimateValid"] == 0 and v["InputFault"] == 1 for v in estimates)
    assert all(v["ParametersValid"] == 0 for v in parameters)
    t, valid = result.trace.time, result.trace.valid
    assert valid[(t > 2.0) & (t < 3.0)].all()  # valid before and again after
    # valid again after the observer's dropout rule: 0.5 s of uninterrupted linear handling
    # on the fresh inputs (measured: from 8.75 s on this turning drive)
    assert valid[(t > 9.0)].all()
    assert not valid[(t > 3.015) & (t < 7.0)].any()


@given(st.integers(0, 15))
@example(0)
@example(1)
@example(2)
def test_only_usable_status_values_are_accepted(status: int) -> None:
    decoder, encoder = InputDecoder(CONFIG), InputEncoder(CONFIG)
    values = role_values(SensorSample(0.1, 0.1, 1.0, 0.0, 15.0))
    for key in encoder.frame_keys(references=False):
        assert decoder.decode(key[0], encoder.encode(key, values), 0.0, key[1])
    assert decoder.inputs_fresh(0.001)
    data = with_signal(ID["YRS_Inertial"], encoder.encode((ID["YRS_Inertial"], False), values),
                       YRS_Status=status)
    accepted = decoder.decode(ID["YRS_Inertial"], data, 0.01)
    assert accepted == (status == 0)
    assert decoder.inputs_fresh(0.011) == (status == 0)  # at once, not after 40 ms
    assert decoder.counters.rejects["status"] == (status != 0)
    if status:
        assert "yaw_rate" in decoder.stale_roles(0.011) and decoder.status_faulted[1]


def test_a_degraded_speed_can_be_declared_usable(tmp_path: Path) -> None:
    text = DEFAULT_TOML.replace('status = "SpeedStatus"\nusable = [0]', 'status = "SpeedStatus"\n'
                                'usable = [0, 1]')
    config = load_can_config(config_dir(tmp_path, text))
    assert config.messages["ESC_VehicleSpeed"].usable == {0, 1}
    assert config.messages["SAS_Steering"].usable == {0}


@pytest.mark.parametrize(
    ("old", "new", "pattern"),
    [
        ("usable = [0]              # OK; N", "usable = [16]  # N", r"usable = \[16\]: .*0\.\.15"),
        ("usable = [0]              # OK; N", "usable = []  # N", "non-empty list"),
        ('status = "SAS_Status"', 'status = "Nope"', "no signal 'Nope' in message SAS_Steering"),
        ('status = "SAS_Status"', "", "usable needs status"),
        ('status = "SAS_Status"', 'status = "SteeringWheelAngle"', "must be a plain integer"),
    ],
)
def test_status_mapping_errors(tmp_path: Path, old: str, new: str, pattern: str) -> None:
    assert old in DEFAULT_TOML
    with pytest.raises(ConfigError, match=pattern):
        load_can_config(config_dir(tmp_path, DEFAULT_TOML.replace(old, new, 1)))


# 2. frame identity is (ID, extended flag) -------------------------------------------------
def test_29_bit_look_alikes_of_input_ids_are_ignored_and_counted(tmp_path: Path,
                                                                  capsys) -> None:
    """29-bit 0x000000C5 frames with steering 90 deg and the next counter take no role."""
    frames = list(frames_from_drive(smooth_drive(4.0), CONFIG, references=False))
    items = messages(frames)
    fakes = []
    for t, i, data in frames:
        if i == ID["SAS_Steering"] and t > 1.0:
            counter = CONFIG.database.get_message_by_frame_id(i).decode(data)["AliveCounter"]
            fake = with_signal(i, data, SteeringWheelAngle=90.0,
                               AliveCounter=(int(counter) + 1) % 16)
            fakes.append(can.Message(timestamp=t + 0.001, arbitration_id=i, data=fake,
                                     is_extended_id=True))
    mixed = sorted(items + fakes, key=lambda m: m.timestamp)
    p = processor()
    result = replay(mixed, p)
    assert p.decoder.counters.lookalikes == len(fakes) > 250
    assert p.decoder.counters.rejects["counter"] == 0
    assert np.max(np.abs(result.drive.steering_wheel_angle[100:])) < 0.61  # never 90 deg
    # the same through a candump log and log2csv (29-bit IDs are 8 hex digits there)
    log = write_log(tmp_path / "mixed.log", mixed)
    assert "000000C5#" in log.read_text() and " 0C5#" in log.read_text()
    assert main(["log2csv", str(log), "-o", str(tmp_path / "back.csv")]) == 0
    assert f"of which {len(fakes)} 11/29-bit look-alikes" in capsys.readouterr().out
    back = read_drive_csv(tmp_path / "back.csv")
    assert np.max(np.abs(back.steering_wheel_angle)) < 0.61


def test_csv2log_writes_each_message_in_its_own_id_format(tmp_path: Path) -> None:
    """A DBC whose steering message is 29-bit: csv2log writes it 29-bit, replay decodes it,
    and the 11-bit look-alike is ignored."""
    dbc = DEFAULT_DBC.replace("BO_ 197 SAS_Steering", f"BO_ {0x80000000 | 0x1C5} SAS_Steering")
    dbc = dbc.replace(" 197 ", f" {0x80000000 | 0x1C5} ")
    config_path = config_dir(tmp_path, DEFAULT_TOML, dbc)
    config = load_can_config(config_path)
    assert config.messages["SAS_Steering"].extended
    write_drive_csv(smooth_drive(3.0), tmp_path / "d.csv")
    assert main(["csv2log", str(tmp_path / "d.csv"), "-o", str(tmp_path / "d.log"),
                 "--config", str(config_path)]) == 0
    lines = (tmp_path / "d.log").read_text().splitlines()
    assert any(" 000001C5#" in line for line in lines)
    assert not any(" 1C5#" in line for line in lines)
    result = replay(read_log(tmp_path / "d.log"), processor(config))
    assert result.trace.valid[50:].all()
    p = processor(config)
    standard = [m for m in read_log(tmp_path / "d.log")]
    for m in standard:
        m.is_extended_id = m.arbitration_id != 0x1C5 and m.is_extended_id
    replay(standard, p)
    assert p.decoder.counters.lookalikes > 250 and p.counters.estimator_steps == 0


# 3. every output checked before encoding --------------------------------------------------
def estimate(**changes: float) -> Estimate:
    base = dict(lateral_velocity=-0.8, yaw_rate=0.3, body_slip_angle=-0.05, rear_slip_angle=-0.08,
                front_slip_angle=0.02, front_cornering_stiffness=90000.0,
                rear_cornering_stiffness=120000.0, virtual_lateral_velocity=-0.8,
                lateral_acceleration_bias=0.12, bank_angle=0.012, valid=True)
    base.update(changes)
    return Estimate(**base)  # type: ignore[arg-type]


class _Fixed:
    """An estimator that always returns one estimate (an observer gone wrong)."""

    def __init__(self, value: Estimate) -> None:
        self.value = value

    def step(self, sample: SensorSample, dt: float) -> Estimate:
        return self.value

    def reset(self) -> None:
        pass


@pytest.mark.parametrize(
    ("changes", "estimate_valid", "parameters_valid"),
    [
        ({}, 1, 1),
        ({"front_cornering_stiffness": math.nan}, 0, 0),  # mass 1e-300, adaptation 1e300
        ({"rear_cornering_stiffness": math.inf}, 0, 0),
        ({"lateral_velocity": 30.5}, 0, 0),  # steering_ratio 1e-300: pinned at +-30 m/s
        ({"lateral_velocity": -1e300}, 0, 0),
        ({"body_slip_angle": math.nan}, 0, 0),
        ({"front_cornering_stiffness": 0.0}, 1, 0),
        ({"front_cornering_stiffness": 1e12}, 1, 0),
        ({"bank_angle": math.radians(20.0)}, 1, 0),
        ({"lateral_acceleration_bias": -5.0}, 1, 0),
    ],
)
def test_absurd_outputs_never_go_out_valid(changes: dict[str, float], estimate_valid: int,
                                           parameters_valid: int) -> None:
    p = TickProcessor(CONFIG, _Fixed(estimate(**changes)), rate=100.0, minimum_speed=4.0)
    values = role_values(SensorSample(0.1, 0.1, 1.0, 0.0, 15.0))
    encoder = InputEncoder(CONFIG)
    for key in encoder.frame_keys(references=False):
        p.receive(key[0], encoder.encode(key, values), 0.0, is_extended_id=key[1])
    output = p.tick(0.005)
    assert output.valid == bool(estimate_valid)
    decoded = {i: decode_output(i, d) for i, d in output.frames}
    assert decoded[0x300]["EstimateValid"] == estimate_valid
    assert decoded[0x301]["ParametersValid"] == parameters_valid
    for values_of_frame in decoded.values():
        assert all(math.isfinite(v) for v in values_of_frame.values())


FLOATS = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(
    [0.0, 29.999, 30.0, 30.001, -90.0, 1e300, -1e-300])


@settings(max_examples=300, deadline=None)
@given(st.lists(FLOATS, min_size=6, max_size=6), st.booleans())
def test_no_output_frame_carries_a_nan_or_an_invalid_value_flagged_valid(
        values: list[float], valid: bool) -> None:
    encoder = OutputEncoder(CONFIG)
    e = estimate(lateral_velocity=values[0], body_slip_angle=values[1],
                 rear_slip_angle=values[2], front_cornering_stiffness=abs(values[3]),
                 lateral_acceleration_bias=values[4], bank_angle=values[5], valid=valid)
    ok = valid and encoder.estimate_ok(e)
    est = decode_output(*encoder.estimate_frame(e, False, False, ok))
    par = decode_output(*encoder.parameters_frame(e, ok))
    assert all(math.isfinite(v) for v in [*est.values(), *par.values()])
    if est["EstimateValid"]:
        assert est["OutputClamped"] == 0
        assert est["LateralVelocity"] == pytest.approx(e.lateral_velocity, abs=0.0006)
        assert math.isfinite(e.front_cornering_stiffness) and math.isfinite(e.bank_angle)
    if par["ParametersValid"]:
        assert est["EstimateValid"] == 1
        assert par["FrontCorneringStiffness"] == pytest.approx(e.front_cornering_stiffness, abs=5.1)
        assert par["BankAngle"] == pytest.approx(math.degrees(e.bank_angle), abs=0.051)


# 4. logger glitches: no hang, no silent loss ----------------------------------------------
def drive_messages(seconds: float = 10.0) -> list[can.Message]:
    return messages(frames_from_drive(smooth_drive(seconds), CONFIG, references=False))


def test_one_frame_stamped_1e6_s_late_is_dropped(tmp_path: Path, capsys) -> None:
    """Alone: the frames after it go on from the clock before it (issue 31: not a bridge)."""
    items = drive_messages()
    normal = processor()
    replay(items, normal)
    late = len(items) // 2
    items[late].timestamp += 1e6
    p = processor()
    result = replay(items, p)  # (not 1e8 ticks to fill the jump, nor two bridges)
    assert not result.discontinuities and result.dropped.counts["ahead"] == 1
    assert result.dropped.first["ahead"][0] == late + 1
    assert result.dropped.first["ahead"][2] == pytest.approx(1e6, rel=1e-6)
    assert p.counters.ticks == normal.counters.ticks  # memory follows the frames
    assert np.all(np.diff(result.trace.time) > 0)
    assert result.trace.valid[-300:].all()  # estimated after it
    log = write_log(tmp_path / "late.log", items)
    assert main(["replay", str(log), "--csv", str(tmp_path / "est.csv")]) == 0
    out = capsys.readouterr().out
    assert f"ahead 1 (first frame {late + 1}," in out and "+1e+06 s off the clock" in out
    assert "bridged" not in out
    read = read_drive_csv  # the estimate CSV's time is monotonic: it reads as a drive column
    assert main(["log2csv", str(log), "-o", str(tmp_path / "back.csv")]) == 0
    assert len(read(tmp_path / "back.csv")) > 990


def test_a_clock_reset_loses_no_tick(tmp_path: Path, capsys) -> None:
    """Timestamps 5 s back in the second half: all ticks estimated, the reset reported."""
    items = drive_messages()
    normal = processor()
    replay(items, normal)
    half = len(items) // 2
    for message in items[half:]:
        message.timestamp -= 5.0
    p = processor()
    result = replay(items, p)
    assert [d.frame for d in result.discontinuities] == [half + 1]
    assert result.discontinuities[0].jump == pytest.approx(-5.0, abs=0.01)
    assert abs(p.counters.ticks - normal.counters.ticks) <= 2
    assert result.trace.valid.sum() >= normal_valid(normal) - 5
    log = write_log(tmp_path / "reset.log", items)
    assert main(["replay", str(log)]) == 0
    assert "jumps -4.99" in capsys.readouterr().out


def normal_valid(p: TickProcessor) -> int:
    return p.counters.estimator_steps


def test_non_finite_and_absurd_timestamps_are_skipped_and_counted() -> None:
    items = drive_messages(3.0)
    items[100].timestamp = math.nan
    items[200].timestamp = 1e300
    items[300].timestamp = -math.inf
    normal = processor()
    replay(drive_messages(3.0), normal)
    p = processor()
    result = replay(items, p)
    assert result.bad_timestamps == 3 and not result.discontinuities
    assert abs(p.counters.ticks - normal.counters.ticks) <= 2  # no tick towards 1e300 s


def test_csv2log_of_a_drive_ending_at_1e9_s_ends(tmp_path: Path, capsys) -> None:
    text = HEADER + "\n" + "".join(f"{0.01 * k},0.1,0.05,1.0,0,15\n" for k in range(200))
    (tmp_path / "d.csv").write_text(text + "1e9,0.1,0.05,1.0,0,15\n")
    assert main(["csv2log", str(tmp_path / "d.csv"), "-o", str(tmp_path / "d.log")]) == 0
    out = capsys.readouterr().out
    assert "rows 201-202: time jumps +1e+09 s" in out
    assert len((tmp_path / "d.log").read_text().splitlines()) < 800
    assert main(["replay", str(tmp_path / "d.log")]) == 0


@pytest.mark.parametrize(
    "argv",
    [
        ["replay", "a.log", "--rate", "0"],
        ["replay", "a.log", "--rate", "-5"],
        ["replay", "a.log", "--rate", "1e7"],
        ["replay", "a.log", "--rate", "nan"],
        ["replay", "a.log", "--jobs", "0"],
        ["log2csv", "a.log", "-o", "b.csv", "--rate", "0"],
        ["csv2log", "d.csv", "-o", "d.log", "--start", "nan"],
        ["csv2log", "d.csv", "-o", "d.log", "--start", "inf"],
        ["replay", "a.log", "--max-gap", "0"],
        ["simulate", "race_laps_dry", "--duration", "0"],
        ["simulate", "race_laps_dry", "--duration", "0.005"],
        ["simulate", "race_laps_dry", "--duration", "-60"],
        ["simulate", "race_laps_dry", "--duration", "nan"],
        ["simulate", "race_laps_dry", "--duration", "3601"],
    ],
)
def test_bad_numeric_arguments_are_usage_errors(argv: list[str], capsys) -> None:
    assert main(argv) == 2
    assert "expected" in capsys.readouterr().err


def drive_files(tmp_path: Path) -> tuple[Path, Path]:
    tmp_path.mkdir(parents=True, exist_ok=True)
    write_drive_csv(smooth_drive(3.0), tmp_path / "d.csv")
    assert main(["csv2log", str(tmp_path / "d.csv"), "-o", str(tmp_path / "a.log")]) == 0
    return tmp_path / "d.csv", tmp_path / "a.log"


def test_an_output_that_is_an_input_is_refused(tmp_path: Path, capsys) -> None:
    drive, log = drive_files(tmp_path)
    config = config_dir(tmp_path / "cfg", DEFAULT_TOML)
    dbc = config.parent / "smo_can.dbc"
    before = {p: p.read_bytes() for p in (drive, log, dbc)}
    capsys.readouterr()
    for argv in (
        ["csv2log", str(drive), "-o", str(drive)],
        ["estimate", str(drive), "--csv", str(drive)],
        ["replay", str(log), "-o", str(log)],
        ["replay", str(log), "--csv", str(tmp_path / "." / "a.log")],
        ["log2csv", str(log), "-o", str(dbc), "--config", str(config)],
        ["csv2log", str(drive), "-o", str(dbc), "--config", str(config)],
    ):
        assert main(argv) == 3, argv
        assert "output file is also an input" in capsys.readouterr().err
    assert {p: p.read_bytes() for p in before} == before


def test_a_missing_output_directory_is_refused_before_the_work(tmp_path: Path, capsys) -> None:
    drive, log = drive_files(tmp_path)
    capsys.readouterr()
    for argv in (
        ["replay", str(log), "--csv", str(tmp_path / "none" / "est.csv")],
        ["log2csv", str(log), "-o", str(tmp_path / "none" / "b.csv")],
        ["csv2log", str(drive), "-o", str(tmp_path / "none" / "b.log")],
        ["estimate", str(drive), "--csv", str(tmp_path / "none" / "e.csv")],
    ):
        assert main(argv) == 3
        err = capsys.readouterr().err
        assert "output directory" in err and "does not exist" in err
        assert "ticks" not in err


def test_several_logs_with_csv_naming_an_existing_file(tmp_path: Path, capsys) -> None:
    _, log = drive_files(tmp_path)
    shutil.copy(log, tmp_path / "b.log")
    (tmp_path / "est.csv").write_text("keep\n")
    assert main(["replay", str(log), str(tmp_path / "b.log"), "--csv",
                 str(tmp_path / "est.csv"), "--jobs", "1"]) == 3
    assert "names a directory (one file per log), but this is an existing file" in \
        capsys.readouterr().err
    assert (tmp_path / "est.csv").read_text() == "keep\n"
    (tmp_path / "x").mkdir()
    shutil.copy(log, tmp_path / "x" / "a.log")
    assert main(["replay", str(log), str(tmp_path / "x" / "a.log"), "--csv",
                 str(tmp_path / "out"), "--jobs", "1"]) == 0  # same name: numbered, no collision
    assert sorted(os.listdir(tmp_path / "out")) == ["a.log-1.csv", "a.log-2.csv"]


def test_outputs_are_written_atomically(tmp_path: Path) -> None:
    target = tmp_path / "est.csv"
    target.write_text("old\n")
    with pytest.raises(RuntimeError), atomic_output(target) as temporary:
        temporary.write_text("half")
        raise RuntimeError("crash")
    assert target.read_text() == "old\n"
    assert sorted(os.listdir(tmp_path)) == ["est.csv"]
    with atomic_output(target) as temporary:
        temporary.write_text("new\n")
    assert target.read_text() == "new\n" and sorted(os.listdir(tmp_path)) == ["est.csv"]


# 5. bad files: exit 3 naming file, line or key, and what is allowed ----------------------
def config_dir(directory: Path, toml: str, dbc: str = DEFAULT_DBC) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "smo_can.dbc").write_text(dbc)
    (directory / "smo_can.toml").write_text(toml)
    return directory / "smo_can.toml"


def test_non_utf8_bytes_in_a_drive_csv_even_in_an_ignored_column(tmp_path: Path, capsys) -> None:
    path = tmp_path / "d.csv"
    path.write_bytes((HEADER + ",label\n0,0,0,0,0,10,ok\n0.01,0,0,0,0,10,").encode()
                     + b"caf\xe9\n")
    assert main(["estimate", str(path)]) == 3
    err = capsys.readouterr().err
    assert str(path) in err and "line 3" in err and "byte 0xe9 is not UTF-8" in err


@pytest.mark.parametrize("what", ["vehicle", "can"])
def test_non_utf8_bytes_in_a_toml(tmp_path: Path, capsys, what: str) -> None:
    drive, log = drive_files(tmp_path)
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b"[vehicle]\nname = \"s\xffdan\"\n")
    argv = (["estimate", str(drive), "--vehicle", str(bad)] if what == "vehicle"
            else ["replay", str(log), "--config", str(bad)])
    capsys.readouterr()
    assert main(argv) == 3
    err = capsys.readouterr().err
    assert "bad.toml: line 2, column 10: byte 0xff is not UTF-8" in err
    with pytest.raises(ConfigError, match="line 2"):
        read_toml(bad, "vehicle file")


@pytest.mark.parametrize(
    ("content", "pattern"),
    [
        (b"(1.0) can0 0C5#0011223344556677\n(1.01) can0 0C5#00\xff1\n",
         r"line 2: byte 0xff is not UTF-8; expected candump -L"),
        (b"(1.0) can0 0C5#0011223344556677\n(1.01) can0\n",
         r"line 2: '\(1.01\) can0' is not a candump -L line; expected candump -L"),
        (b"(1.0) can0 0C5#0011223344556677\n(abc) can0 0C5#00\n", r"line 2: .*not a candump"),
        (b"(1.0) can0 XYZ#00\n", r"line 1: .*not a candump -L line"),
        (b"(1.0) can0 0C5#001\n", r"line 1: .*not a candump -L line"),
        (b"(1.0) can0 123456789#00\n", r"line 1: .*not a candump -L line"),
    ],
)
def test_bad_candump_lines(tmp_path: Path, capsys, content: bytes, pattern: str) -> None:
    (tmp_path / "bad.log").write_bytes(content)
    assert main(["replay", str(tmp_path / "bad.log")]) == 3
    err = capsys.readouterr().err
    assert "bad.log: " in err
    assert __import__("re").search(pattern, err), err


def test_bad_asc_and_random_or_truncated_blf(tmp_path: Path, capsys) -> None:
    (tmp_path / "bad.asc").write_text("date Mon Jan 1 00:00:00 2024\nbase hex  timestamps "
                                      "absolute\n   1.000000 1  0C5             Rx   d 8 00 zz\n")
    assert main(["log2csv", str(tmp_path / "bad.asc"), "-o", str(tmp_path / "x.csv")]) == 3
    assert "bad.asc: " in capsys.readouterr().err  # no usable frame: the reader skips the line
    (tmp_path / "bad2.asc").write_text("date x\nbase hex timestamps absolute\n"
                                       "  1.0 1 C5 Rx d 8 00 zz\n")
    assert main(["log2csv", str(tmp_path / "bad2.asc"), "-o", str(tmp_path / "x.csv")]) == 3
    assert "bad2.asc: line 3: '  1.0 1 C5 Rx d 8 00 zz': ValueError" in capsys.readouterr().err
    rng = np.random.default_rng(1)
    (tmp_path / "random.blf").write_bytes(rng.bytes(5000))
    assert main(["replay", str(tmp_path / "random.blf")]) == 3
    assert "random.blf: cannot read log: BLFParseError" in capsys.readouterr().err
    good = write_log(tmp_path / "good.blf", drive_messages(3.0))
    data = good.read_bytes()
    for cut in (60, len(data) // 2, len(data) - 10):
        (tmp_path / "cut.blf").write_bytes(data[:cut])
        assert main(["replay", str(tmp_path / "cut.blf")]) == 3
        err = capsys.readouterr().err
        assert "cut.blf:" in err and ("truncated" in err or "cannot read" in err), err
    assert not (tmp_path / "x.csv").exists()


def test_an_all_garbage_log_is_an_error(tmp_path: Path, capsys) -> None:
    rng = np.random.default_rng(2)
    lines = [f"({k * 0.01:.6f}) can0 {int(rng.integers(0, 0x7FF)):03X}#"
             + bytes(rng.integers(0, 256, 8).astype(np.uint8)).hex().upper() for k in range(500)]
    (tmp_path / "junk.log").write_text("\n".join(lines) + "\n")
    assert main(["replay", str(tmp_path / "junk.log"), "--csv", str(tmp_path / "e.csv")]) == 3
    err = capsys.readouterr().err
    assert "junk.log: no usable frame: 500 frames read, 0 accepted" in err
    assert main(["log2csv", str(tmp_path / "junk.log"), "-o", str(tmp_path / "b.csv")]) == 3
    assert "no usable frame" in capsys.readouterr().err
    (tmp_path / "empty.log").write_text("")
    assert main(["replay", str(tmp_path / "empty.log")]) == 3
    assert "0 frames read" in capsys.readouterr().err
    assert main(["log2csv", str(tmp_path / "empty.log"), "-o", str(tmp_path / "c.csv"),
                 "--estimates"]) == 3
    assert "no intact SMO_Estimate frame" in capsys.readouterr().err
    assert not any(p.suffix == ".csv" for p in tmp_path.iterdir())


def without_table(text: str, name: str) -> str:
    """The TOML text without the table ``[name]`` (up to the next table header)."""
    start = text.index(f"[{name}]\n")
    end = text.find("\n[", start + 1)
    return text[:start] + (text[end + 1:] if end >= 0 else "")


@pytest.mark.parametrize(
    ("table", "new", "pattern"),
    [
        ("can", "can = 5\n", r"can = 5: expected a table"),
        ("messages.SAS_Steering", "[messages]\nSAS_Steering = 5\n",
         r"\[messages.SAS_Steering\] = 5: expected a table"),
        ("signals.yaw_rate", "[signals]\nyaw_rate = 5\n", r"\[signals.yaw_rate\] must be a table"),
        ("can", '[can]\ndbc = 5\n', r"\[can\] dbc = 5: expected a file name"),
    ],
)
def test_wrong_types_in_the_can_config(tmp_path: Path, capsys, table: str, new: str,
                                       pattern: str) -> None:
    text = new + without_table(DEFAULT_TOML, table)
    path = config_dir(tmp_path, text)
    with pytest.raises(ConfigError, match=pattern):
        load_can_config(path)
    drive, _ = drive_files(tmp_path / "d")
    capsys.readouterr()
    assert main(["csv2log", str(drive), "-o", str(tmp_path / "o.log"), "--config",
                 str(path)]) == 3
    assert "error:" in capsys.readouterr().err


def test_bad_dbcs(tmp_path: Path, capsys) -> None:
    drive, log = drive_files(tmp_path / "d")
    shared = DEFAULT_DBC.replace("BO_ 1280 REF_Correvit", "BO_ 304 REF_Correvit")
    shared = shared.replace('CM_ BO_ 1280 "Reference', 'CM_ BO_ 304 "Reference')
    shared = "".join(line for line in shared.splitlines(keepends=True)
                     if not line.startswith("VAL_ 1280 "))
    path = config_dir(tmp_path / "shared", DEFAULT_TOML, shared)
    capsys.readouterr()
    assert main(["replay", str(log), "--config", str(path)]) == 3
    assert "messages YRS_Inertial and REF_Correvit share the 11-bit frame ID 0x130" in \
        capsys.readouterr().err
    zero = DEFAULT_DBC.replace("SG_ YawRate : 0|16@1- (0.005,0)", "SG_ YawRate : 0|16@1- (0,0)")
    path = config_dir(tmp_path / "zero", DEFAULT_TOML, zero)
    for argv in (["csv2log", str(drive), "-o", str(tmp_path / "z.log"), "--config", str(path)],
                 ["replay", str(log), "--config", str(path)]):
        assert main(argv) == 3
        assert "signal YRS_Inertial.YawRate has factor 0" in capsys.readouterr().err


def csv_file(tmp_path: Path, text: str | bytes) -> Path:
    path = tmp_path / "d.csv"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


def test_a_utf8_bom_is_accepted(tmp_path: Path) -> None:
    drive = read_drive_csv(csv_file(tmp_path, b"\xef\xbb\xbf" + (HEADER + "\n0,0,0,0,0,10\n")
                                    .encode()))
    assert list(drive.time) == [0.0]


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        (HEADER + ",yaw_rate\n0,0,0,0,0,10,1\n",
         r"column 'yaw_rate' is given twice \(columns 3 and 7\)"),
        (HEADER + "\n0,0,0,0,0,1_000\n", r"row 2, column vehicle_speed: '1_000' is not a number"),
        (HEADER + "\n0,0,0,0,0,10\n0.01,0,0,0,0,1e308\n",
         r"row 3, column vehicle_speed: 1e\+308 is outside the physical range -150 to 150 m/s"),
        (HEADER + "\n0,0,0,0,0,10\n\n0.01,0,0,0,0,-inf\n",
         r"row 4, column vehicle_speed: -inf is outside"),
        (HEADER + ",lateral_velocity\n0,0,0,0,0,10,inf\n", r"lateral_velocity: inf is outside"),
        (HEADER + "\n0,0,0,99,0,10\n", r"lateral_acceleration: 99.0 is outside .* -50 to 50"),
        (HEADER + "\n2e10,0,0,0,0,10\n", r"column time: 2.*0 is outside the physical range"),
        (HEADER + "\n0,0,\"0\n", r"not CSV|cells"),
        ("time,a\x00b\n", r"not CSV|missing"),
    ],
)
def test_drive_csv_cells_that_are_refused(tmp_path: Path, text: str, pattern: str) -> None:
    with pytest.raises(DriveFormatError, match=pattern):
        read_drive_csv(csv_file(tmp_path, text))


def test_refusals_through_the_cli_exit_3(tmp_path: Path, capsys) -> None:
    path = csv_file(tmp_path, HEADER + "\n0,0,0,0,0,1e308\n")
    assert main(["estimate", str(path)]) == 3
    assert "physical range" in capsys.readouterr().err
    assert main(["csv2log", str(path), "-o", str(tmp_path / "x.log")]) == 3
    assert not (tmp_path / "x.log").exists()


# fuzzing: nothing but the documented error, whatever the bytes ------------------------------
FUZZ = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])
CELL = st.sampled_from(["0", "1.5", "-3", "", "nan", "inf", "1_000", "1e308", "abc", "\ufeff",
                        "0x10", " 2 ", "\"", "é", "1e-400"])


@FUZZ
@given(st.binary(max_size=300))
@example(b"\xef\xbb\xbf" + HEADER.encode() + b"\n0,0,0,0,0,1\n")
@example(HEADER.encode() + b"\n0,0,0,0,0,1\r\n\x00")
def test_fuzz_drive_csv_bytes(tmp_path: Path, data: bytes) -> None:
    with contextlib.suppress(DriveFormatError):
        read_drive_csv(csv_file(tmp_path, data))


@FUZZ
@given(st.lists(st.lists(CELL, min_size=5, max_size=8), min_size=1, max_size=6))
def test_fuzz_drive_csv_cells(tmp_path: Path, rows: list[list[str]]) -> None:
    text = HEADER + ",rear_slip_angle,label\n" + "\n".join(",".join(r) for r in rows) + "\n"
    try:
        drive = read_drive_csv(csv_file(tmp_path, text))
    except DriveFormatError:
        return
    assert np.all(np.isfinite(drive.vehicle_speed)) and np.all(np.abs(drive.vehicle_speed) <= 150)


TOML_VALUE = st.recursive(
    st.none().map(lambda _: 5) | st.booleans() | st.integers(-3, 2**40) | st.floats()
    | st.text(max_size=12) | st.sampled_from(["smo_can.dbc", "SAS_Steering", "AliveCounter",
                                              "Checksum", "YawRate", "SAS_Status"]),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(
        st.sampled_from(["message", "signal", "scale", "counter", "crc", "status", "usable",
                         "period", "data_id", "dbc", "x"]), inner, max_size=3),
    max_leaves=6,
)


@FUZZ
@given(st.sampled_from(["can", "messages", "signals", "reference", "x"]),
       st.one_of(st.none(), st.sampled_from(["dbc", "SAS_Steering", "yaw_rate", "stale_periods",
                                             "vehicle_speed", "bank_angle", "max_counter_skips"])),
       TOML_VALUE)
@example("can", None, 5)
@example("messages", "SAS_Steering", 5)
@example("can", "dbc", "a\x00b")
@example("can", "dbc", "")
@example("can", "stale_periods", 1e300)
@example("can", "max_counter_skips", 2**40)
def test_fuzz_can_config_documents(table: str, key: str | None, value: object) -> None:
    import tomllib

    document = tomllib.loads(DEFAULT_TOML)
    if key is None:
        document[table] = value
    else:
        target = document.setdefault(table, {})
        if isinstance(target, dict):
            target[key] = value
    with contextlib.suppress(ConfigError):
        parse_can_config(document, "fuzz.toml", ROOT / "dbc")


LINE = st.one_of(
    st.binary(max_size=40),
    st.builds(lambda t, i, d: f"({t}) can0 {i}#{d}\n".encode(),
              st.sampled_from(["1.0", "nan", "inf", "-1", "1e300", "x", ""]),
              st.sampled_from(["0C5", "000000C5", "130", "1B0", "ZZ", "", "7FFFFFFFF"]),
              st.sampled_from(["", "00", "0", "R", "R8", "#1", "00112233445566778899", "zz"])),
)


@FUZZ
@given(st.lists(LINE, max_size=8))
@example([b"(1.0) can0 0C5#0011223344556677\n", b"(1.01) can0 0C5#00\xff1\n"])
@example([b"(1.0) can0 0C5#0011223344556677\n", b"(1000001.0) can0 0C5#0011223344556677\n"])
@example([b"(5.0) can0 0C5#0011223344556677\n", b"(0.0) can0 0C5#0011223344556677\n"])
@example([b"(nan) can0 000000C5#0011223344556677\n", b"(1.0) can0\n"])
def test_fuzz_candump_logs(tmp_path: Path, lines: list[bytes]) -> None:
    path = tmp_path / "f.log"
    path.write_bytes(b"".join(lines))
    try:
        items = list(read_log(path))
    except ConfigError:
        return
    replay(items, processor())  # whatever parsed replays without an exception


@FUZZ
@given(st.sampled_from(sorted(ID.values())), st.binary(min_size=0, max_size=12),
       st.booleans())
@example(0xC5, bytes(8), True)
@example(0xC5, b"\xff" * 8, False)
def test_fuzz_frames_never_raise_and_never_cache_non_finite_values(frame_id: int, data: bytes,
                                                                  extended: bool) -> None:
    decoder = InputDecoder(CONFIG)
    decoder.decode(frame_id, data, 0.0, extended)
    assert all(math.isnan(v) or math.isfinite(v) for v in decoder.values)
    if extended:
        assert decoder.counters.lookalikes == 1


def test_fuzz_log_suffixes_of_random_bytes(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    for suffix in (".log", ".asc", ".blf", ".csv", ".trc"):
        for k in range(20):
            path = tmp_path / f"r{k}{suffix}"
            path.write_bytes(rng.bytes(int(rng.integers(0, 400))))
            try:
                list(read_log(path))
            except ConfigError as exc:
                assert str(path) in str(exc)


def test_frame_helper_keeps_the_id_format() -> None:
    assert frame(0xC5, bytes(8), 0.0, "can0", is_extended_id=True).is_extended_id
    assert cantools.database.load_file(str(ROOT / "dbc" / "smo_can.dbc"))


def test_an_output_that_cannot_be_written_is_exit_3(tmp_path: Path, capsys,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    drive, _ = drive_files(tmp_path)

    def full(*_: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", full)
    assert main(["estimate", str(drive), "--csv", str(tmp_path / "est.csv")]) == 3
    assert "est.csv: cannot write: No space left on device" in capsys.readouterr().err
    with pytest.raises(OSError, match=r"d2\.csv: cannot write"):
        write_drive_csv(smooth_drive(1.0), tmp_path / "d2.csv")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.log", "d.csv"]  # no temporaries


def test_simulate_into_a_file_is_refused(tmp_path: Path, capsys) -> None:
    (tmp_path / "f").write_text("")
    assert main(["simulate", "lti_step_steer", "-d", str(tmp_path / "f")]) == 3
    assert "-d names an existing file" in capsys.readouterr().err


VALID_LINE = st.builds(
    lambda t, channel, ident, body, direction: f"({t:.6f}) {channel} {ident}#{body}{direction}\n",
    st.floats(0, 2e9, allow_nan=False),
    st.sampled_from(["can0", "vcan1", "0", "12"]),
    st.one_of(st.integers(0, 0x7FF).map(lambda i: f"{i:03X}"),
              st.integers(0, 0x1FFFFFFF).map(lambda i: f"{i:08X}"),
              st.just("20000080")),
    st.one_of(st.binary(max_size=8).map(lambda b: b.hex().upper()),
              st.sampled_from(["R", "R0", "R8"]),
              st.builds(lambda f, b: f"#{f}{b.hex()}", st.sampled_from("0123"),
                        st.binary(max_size=64))),
    st.sampled_from(["", " R", " T", " r"]),
)


@FUZZ
@given(st.lists(VALID_LINE, min_size=1, max_size=10))
def test_the_candump_reader_reads_what_python_can_reads(tmp_path: Path, lines: list[str]) -> None:
    path = tmp_path / "v.log"
    path.write_text("".join(lines) + "\n")
    ours = list(read_log(path))
    theirs = list(can.CanutilsLogReader(str(path)))
    assert len(ours) == len(theirs) == len(lines)
    for a, b in zip(ours, theirs, strict=True):
        if b.is_error_frame:  # python-can drops an error frame's channel; we keep it
            assert a.is_error_frame and a.timestamp == b.timestamp
            continue
        assert a.equals(b, timestamp_delta=None), (a, b)
        assert a.timestamp == b.timestamp and a.is_rx == b.is_rx and a.is_fd == b.is_fd


@FUZZ
@given(st.lists(VALID_LINE, min_size=1, max_size=12), st.integers(0, 2**16))
def test_a_filtered_candump_read_keeps_what_python_can_reads_of_those_ids(
        tmp_path: Path, lines: list[str], pick: int) -> None:
    """The reader's own fast line parse and its filter of IDs agree with python-can's
    reader: the frames of the kept IDs (and every error frame), the rest only counted."""
    path = tmp_path / "v.log"
    path.write_text("".join(lines) + "\n")
    theirs = list(can.CanutilsLogReader(str(path)))
    data_frames = sorted({(m.arbitration_id, m.is_extended_id) for m in theirs
                          if not m.is_error_frame})
    ids = {key for k, key in enumerate(data_frames) if pick >> (k % 16) & 1}
    frames = FrameFilter(ids=ids)
    try:
        ours = list(read_log(path, frames))
    except ConfigError as exc:  # one ID on two channels: refused, naming them
        assert "comes on channels" in str(exc)
        return
    kept = [m for m in theirs if m.is_error_frame or (m.arbitration_id, m.is_extended_id) in ids]
    assert len(ours) == len(kept) and frames.frames == len(theirs)
    assert frames.other_ids == len(theirs) - len(kept)
    for a, b in zip(ours, kept, strict=True):
        if b.is_error_frame:
            assert a.is_error_frame and a.timestamp == b.timestamp
            continue
        assert a.equals(b, timestamp_delta=None), (a, b)
        assert a.timestamp == b.timestamp and a.is_rx == b.is_rx and a.is_fd == b.is_fd


def test_a_log_of_jumps_everywhere_ends_and_says_so_briefly(tmp_path: Path, capsys) -> None:
    items = drive_messages(3.0)
    for k, message in enumerate(items):
        message.timestamp += 1000.0 * (k % 2)  # every frame a jump of +-1000 s
    log = write_log(tmp_path / "jumpy.log", items)
    assert main(["replay", str(log)]) in (0, 3)  # (it ends: no tick to fill a jump)
    out = capsys.readouterr()
    text = out.out + out.err
    assert text.count("bridged") <= 10
    # every other frame alone off the clock: dropped, on one line (issue 31: not bridges)
    found = re.findall(r"(\d+) frames dropped for their timestamp.*: ahead (\d+) \(first frame 2,",
                       text)
    assert found and found[0][0] == found[0][1] == str(len(items) // 2)


def test_status_on_a_big_endian_message_uses_the_general_decoder(tmp_path: Path) -> None:
    examples = ROOT / "dbc" / "examples"
    dbc = (examples / "other_layout.dbc").read_text().replace(
        ' SG_ STEER_CRC : 63|8@0+', ' SG_ STEER_STATUS : 55|4@0+ (1,0) [0|15] "" SMO\n'
        ' SG_ STEER_CRC : 63|8@0+')
    toml = (examples / "other_layout.toml").read_text().replace(
        'data_id = 0x1234\n', 'data_id = 0x1234\nstatus = "STEER_STATUS"\nusable = [0, 3]\n')
    (tmp_path / "other_layout.dbc").write_text(dbc)
    (tmp_path / "c.toml").write_text(toml)
    config = load_can_config(tmp_path / "c.toml")
    decoder, encoder = InputDecoder(config), InputEncoder(config)
    values = role_values(SensorSample(0.1, 0.1, 1.0, 0.0, 15.0))
    for _ in range(2):
        for key in encoder.frame_keys(references=False):
            assert decoder.decode(key[0], encoder.encode(key, values), 0.0, key[1])
    message = config.database.get_message_by_name("STEER_ANGLE")
    for status, accepted in ((3, True), (2, False), (0, True)):
        data = encoder.encode((message.frame_id, False), values)
        fields = message.decode(data, decode_choices=False)
        fields["STEER_STATUS"] = status
        data = bytearray(message.encode(fields))
        data[7] = frame_checksum(0x1234, data, 7)
        assert decoder.decode(message.frame_id, bytes(data), 0.01) == accepted
        assert decoder.inputs_fresh(0.011) == accepted
        assert decoder.faulted_roles() == ([] if accepted else ["steering_wheel_angle"])
    assert decoder.counters.rejects["status"] == 1


def test_a_log_with_only_reference_frames_is_an_error(tmp_path: Path, capsys) -> None:
    d = smooth_drive(2.0)
    d.reference = {"lateral_velocity": np.zeros(len(d)), "body_slip_angle": np.zeros(len(d)),
                   "rear_slip_angle": np.zeros(len(d)), "bank_angle": np.zeros(len(d))}
    items = [m for m in messages(frames_from_drive(d, CONFIG)) if m.arbitration_id == 0x500]
    log = write_log(tmp_path / "ref.log", items)
    assert main(["replay", str(log)]) == 3
    err = capsys.readouterr().err
    assert "no tick had every input role" in err and "steering_wheel_angle" in err


def test_random_values_that_pass_e2e_are_rejected_and_leave_no_trace() -> None:
    """A 4 s flood of yaw-rate frames with random values inside the DBC range, CRC and
    counter valid (as about one random frame in 1,400 is): each value fails the physical
    plausibility, the estimate of those ticks is invalid, and after the flood the estimate
    is the clean run's again (it read -5.5 deg against -1.8, valid, and stayed wrong)."""
    drive = smooth_drive(10.0)
    rng = np.random.default_rng(11)
    yrs = CONFIG.database.get_message_by_frame_id(ID["YRS_Inertial"])
    yaw = next(s for s in yrs.signals if "Yaw" in s.name)
    low, high = float(yaw.minimum), float(yaw.maximum)
    clean_frames = list(frames_from_drive(drive, CONFIG, references=False))
    flooded = [(t, i, with_signal(i, d, **{yaw.name: float(rng.uniform(low, high))})
                if i == ID["YRS_Inertial"] and 3.0 <= t < 7.0 else d)
               for t, i, d in clean_frames]
    clean = replay(messages(clean_frames), processor())
    p = processor()
    result = replay(messages(flooded), p)
    t, valid = result.trace.time, result.trace.valid
    flood = (t > 3.02) & (t < 7.0)
    assert not valid[flood].any()  # a random value lands in the band rarely, twice never
    assert p.estimator.plausibility.counts["yaw_rate"] > 350  # type: ignore[attr-defined]
    # the yaw rate faulted: the estimator held, and restarts once the real frames are back
    # and it has settled (0.5 s of linear handling; measured: valid again from 8.76 s)
    assert valid[t > 9.0].all()
    settled = (t > 7.0) & (valid > 0.5)
    difference = np.degrees(result.trace.columns["rear_slip_angle"][settled]
                            - clean.trace.columns["rear_slip_angle"][settled])
    assert np.max(np.abs(difference)) < 0.1  # measured 0.02
