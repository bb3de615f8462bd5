"""A CAN FD car end to end: opendbc's Hyundai CAN FD DBC unmodified (16 to 32-byte frames,
no VFrameFormat, a signed angle with a [0|255] range, 16-bit CRCs) and the example mapping
dbc/examples/hyundai_canfd.toml, on a simulated capture written as the car sends it (FD
frames, a busy bus): valid and accurate, its checksums checked, inspect's advice, and
csv2log's frames FD as well."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import can
import numpy as np
import pytest

from conftest import first_minute
from smo_can.can.config import load_can_config, parse_can_config
from smo_can.can.replay import replay_log
from smo_can.can.tick import TickProcessor
from smo_can.cli.main import main
from smo_can.estimation.registry import make_estimator
from smo_can.io.drive_csv import Drive
from smo_can.io.logs import read_log
from smo_can.sim.maneuvers import vehicle_config_for
from smo_can.testing.capture import Traffic, bus_frames, with_periods, write_capture

pytest.importorskip("opendbc")

ROOT = Path(__file__).resolve().parents[1]
MAPPING = ROOT / "dbc" / "examples" / "hyundai_canfd.toml"
PERIODS = {"ESC_02_10ms": 0.01, "STEERING_SENSORS": 0.01, "WHEEL_SPEEDS": 0.02}
"""How the car sends them (ESC_02_10ms by its name; the others as opendbc's car ports
read them); the mapping gives none: they are measured."""
IDS = {"STEERING_SENSORS": 0x125, "ESC_02_10ms": 0xE5, "WHEEL_SPEEDS": 0xA0}
TRAFFIC = Traffic(filler_messages=12, filler_period=0.02)
"""12 other messages of the DBC at 50 Hz, most of them CAN FD as well."""
MANEUVER = "track_laps_dry"


@pytest.fixture(scope="module")
def drive() -> Drive:
    """The first 60 s of the library's dry track laps."""
    return first_minute(MANEUVER)


@pytest.fixture(scope="module")
def capture(drive: Drive, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 60 s capture (candump -L) of the car's bus."""
    path = tmp_path_factory.mktemp("ioniq") / "ioniq.log"
    write_capture(bus_frames(drive, with_periods(MAPPING, PERIODS), TRAFFIC), path)
    return path


def _replay(log: Path, document: dict | None = None):
    config = (load_can_config(MAPPING) if document is None
              else parse_can_config(document, "mapping", MAPPING.parent))
    processor = TickProcessor(config, make_estimator("smo", vehicle_config_for(MANEUVER)),
                              rate=100.0, minimum_speed=1.0, encode_frames=False)
    return replay_log(log, processor), processor


def test_the_capture_carries_fd_frames_as_the_car_sends_them(capture: Path) -> None:
    """candump -L's FD form (``ID##F DATA``) read back: every mapped frame is FD, with its
    DBC length."""
    text = capture.read_text()
    assert "125##0" in text and "0E5##0" in text
    frames = [m for m in read_log(capture) if m.arbitration_id in IDS.values()]
    assert frames and all(m.is_fd for m in frames)
    lengths = {m.arbitration_id: len(m.data) for m in frames}
    assert lengths == {0x125: 16, 0xE5: 32, 0xA0: 24}


def test_valid_and_accurate_on_the_published_dbc(drive: Drive, capture: Path) -> None:
    """No frame rejected (the [0|255] range of the signed angle is decoration: right turns
    pass; the FD frames are this DBC's own), the checksums and counters checked on every
    frame, and the estimate as good as on the Toyota (tests/test_real_cars.py)."""
    result, processor = _replay(capture)
    counters = processor.decoder.counters
    assert counters.rejected == 0, counters.describe_rejects()
    assert counters.accepted > 0.99 * 60 * (100 + 100 + 50)
    valid = result.trace.valid > 0.5
    assert valid.mean() >= 0.95
    truth = np.interp(result.trace.time, drive.time, drive.reference["body_slip_angle"])
    error = np.degrees(np.abs(result.trace.columns["body_slip_angle"] - truth))[valid]
    assert np.percentile(error, 99) <= 1.0
    assert min(drive.steering_wheel_angle) < -0.3  # right turns (-24 deg) were among them


def test_each_corrupted_frame_fails_the_hyundai_canfd_checksum(capture: Path, tmp_path: Path
                                                               ) -> None:
    """One payload bit flipped in each WHEEL_SPEEDS and STEERING_SENSORS frame (never the
    CRC's bytes 0-1): every one is a crc reject naming the family."""
    corrupted, expected = [], 0
    for k, message in enumerate(read_log(capture)):
        if message.arbitration_id in (0x125, 0xA0):
            data = bytearray(message.data)
            data[2 + k % (len(data) - 2)] ^= 1 << (k % 8)
            message = can.Message(timestamp=message.timestamp, arbitration_id=message.arbitration_id,
                                  is_extended_id=False, is_fd=True, data=data,
                                  channel=message.channel)
            expected += 1
        corrupted.append(message)
    write_capture(corrupted, tmp_path / "corrupted.log")
    result, processor = _replay(tmp_path / "corrupted.log")
    counters = processor.decoder.counters
    assert counters.rejects["crc"] == expected == counters.rejected
    assert "fails its hyundai-canfd checksum (CHECKSUM)" in counters.details[
        ("crc", "WHEEL_SPEEDS")].example
    assert not (result.trace.valid > 0.5).any()  # no steering, no speed: nothing valid


def test_inspect_names_the_checksum_family_a_bare_mapping_leaves_unchecked(
        capture: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The example without its [messages] tables (a newcomer's first mapping): inspect finds
    both CHECKSUM signals and names the line that checks them."""
    document = tomllib.loads(MAPPING.read_text())
    del document["messages"]
    bare = tmp_path / "bare.toml"
    bare.write_text(MAPPING.read_text().split("[messages.STEERING_SENSORS]")[0]
                    + "[signals" + MAPPING.read_text().split("\n[signals", 1)[1])
    assert tomllib.loads(bare.read_text()) == document
    vehicle = tmp_path / "car.toml"
    assert main(["simulate", MANEUVER, "-d", str(tmp_path)]) == 0
    (tmp_path / f"{MANEUVER}.toml").rename(vehicle)
    capsys.readouterr()
    assert main(["inspect", str(capture), "--config", str(bare), "--vehicle", str(vehicle)]) == 0
    out = capsys.readouterr().out
    for name in ("STEERING_SENSORS", "WHEEL_SPEEDS"):  # (the wheels' frames all kept)
        assert re.search(rf"{name}.CHECKSUM passes the hyundai-canfd checksum on all \d+ distinct "
                         rf'frames tried; check it: \[messages.{name}\] crc = "CHECKSUM", '
                         r'crc_algorithm = "hyundai-canfd"', out), out


def test_csv2log_writes_the_fd_messages_as_fd(tmp_path: Path) -> None:
    """A drive CSV encoded with the mapping (csv2log): its frames are FD, and replay reads
    them all."""
    drive_csv = tmp_path / "drive.csv"
    assert main(["simulate", "step_steer", "-d", str(tmp_path)]) == 0
    (tmp_path / "step_steer.csv").rename(drive_csv)
    config = tmp_path / "with_periods.toml"
    document = tomllib.loads(MAPPING.read_text())
    for name, period in PERIODS.items():
        document.setdefault("messages", {}).setdefault(name, {})["period"] = period
    config.write_text(_toml(document))
    log = tmp_path / "drive.log"
    assert main(["csv2log", str(drive_csv), "--config", str(config), "-o", str(log)]) == 0
    frames = list(read_log(log))
    assert frames and all(m.is_fd for m in frames if m.arbitration_id in IDS.values())
    assert {m.arbitration_id for m in frames} >= set(IDS.values())
    # python-can's .trc writer drops FD frames (once a warning per frame, an empty file)
    assert main(["csv2log", str(drive_csv), "--config", str(config), "-o",
                 str(tmp_path / "drive.trc")]) == 3
    assert not (tmp_path / "drive.trc").exists()


def _toml(document: dict) -> str:
    lines = []
    for section in ("can", "messages", "signals"):
        for name, table in document.get(section, {}).items():
            if section == "can":
                lines.append("[can]")
                lines += [f'{k} = "{v}"' for k, v in document["can"].items()]
                break
            lines.append(f"[{section}.{name}]")
            for key, value in table.items():
                lines.append(f"{key} = " + (f'"{value}"' if isinstance(value, str) else repr(value)))
    return "\n".join(lines) + "\n"


def test_a_speed_gain_of_the_rear_wheels_is_fixed_on_their_scales() -> None:
    """A probe: with the speed the rear wheels' mean (this mapping has no vehicle speed),
    wheel speeds in m/s read as km/h gave 'fix: map vehicle_speed'. The fix is on the two
    wheel speeds' scales."""
    from smo_can.can.inspect import _fix

    config = load_can_config(Path(__file__).resolve().parents[1] / "dbc" / "examples"
                             / "hyundai_canfd.toml")
    fix = _fix(config, "vehicle_speed", "gain", 3.6)
    assert fix == " and ".join(
        f"scale = 1.0 in [signals.{wheel}] (now 0.2777777777777778: the signal is in m/s, "
        "read as km/h)" for wheel in ("wheel_speed_rear_left", "wheel_speed_rear_right")), fix
    assert "(mapped;" in _fix(config, "rear wheel speeds", "sign", -1.0)


def test_a_gain_snaps_to_a_unit_of_its_own_quantity_within_the_fits_bias() -> None:
    """A probe: a yaw rate in rad/s read as deg/s measured 3.6% off 57.3 on race laps, the
    steering's 25% off (through the vehicle model), and the 3% snap gave a scale off by as
    much, which inspect then passed. A factor snaps within 10% (the steering's 40%) to a
    conversion of its own quantity only: never a steering angle to km/h."""
    from smo_can.can.inspect import _fix

    config = load_can_config(Path(__file__).resolve().parents[1] / "dbc" / "examples"
                             / "hyundai_canfd.toml")
    deg = 0.017453292519943295
    assert _fix(config, "yaw_rate", "gain", 57.29577951308232 * 1.04) == (
        f"scale = 1.0 in [signals.yaw_rate] (now {deg!r}: the signal is in radians, read as "
        "degrees)")
    assert _fix(config, "steering_wheel_angle", "gain", 57.29577951308232 * 0.75).startswith(
        "scale = 1.0 in [signals.steering_wheel_angle]")
    assert _fix(config, "lateral_acceleration", "gain", -9.80665 * 1.038) == (
        f"scale = {9.80665 * 9.80665 * -1.0!r} in [signals.lateral_acceleration] (now 9.80665: "
        "the scale is off by the g / m/s^2 factor 9.807, and its sign flipped)")
    # (mapped as g already: the signal is not 'in g, read as m/s^2', a review found)
    assert "read as" not in _fix(config, "steering_wheel_angle", "gain", 3.6)
    assert "read as" not in _fix(config, "yaw_rate", "gain", 57.29577951308232 * 1.15)
