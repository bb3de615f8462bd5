"""Frame codecs: every bad-frame class rejected and counted, fuzzing, outputs, mapping equivalence."""

import collections
import dataclasses
import math
import struct
from pathlib import Path

import cantools
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from smo_can.can.checksums import make_checksum
from smo_can.can.codec import FrameEncoder, OutputEncoder
from smo_can.can.config import (
    CanConfig,
    MessageSettings,
    load_can_config,
    load_default_can_config,
    parse_can_config,
)
from smo_can.can.dbc import opendbc_dbc_text, parse_dbc_text
from smo_can.can.decoder import REJECT_CLASSES, InputDecoder
from smo_can.can.drive_log import drive_frames
from smo_can.can.e2e import frame_checksum
from smo_can.can.input_encoder import InputEncoder, role_values
from smo_can.can.layout import IntegerLayout
from smo_can.errors import ConfigError
from smo_can.estimation.records import Estimate, SensorSample
from smo_can.io.drive_csv import Drive
from smo_can.io.logs import frame, open_log_writer, read_log

ROOT = Path(__file__).resolve().parents[1]
CONFIG = load_default_can_config()
OTHER = load_can_config(ROOT / "dbc" / "examples" / "other_layout.toml")
SAMPLE = SensorSample(0.52, -0.21, 3.4, -1.2, 17.5)
REFERENCE = {"lateral_velocity": -0.4, "body_slip_angle": -0.02, "rear_slip_angle": -0.05,
             "bank_angle": 0.03}
ID = {name: m.frame_id for name, m in CONFIG.messages.items()}


def fed(config=CONFIG, rounds: int = 2) -> tuple[InputDecoder, InputEncoder]:
    decoder, encoder = InputDecoder(config), InputEncoder(config)
    values = role_values(SAMPLE, REFERENCE)
    for k in range(rounds):
        for frame_id, extended in encoder.frame_keys(references=True):
            assert decoder.decode(frame_id, encoder.encode((frame_id, extended), values),
                                  0.01 * k, extended)
    return decoder, encoder


def test_decoded_values_are_si_within_quantization() -> None:
    decoder, _ = fed()
    s = decoder.sample()
    assert s.steering_wheel_angle == pytest.approx(SAMPLE.steering_wheel_angle, abs=math.radians(0.05))
    assert s.yaw_rate == pytest.approx(SAMPLE.yaw_rate, abs=math.radians(0.0025))
    assert s.lateral_acceleration == pytest.approx(SAMPLE.lateral_acceleration, abs=0.0005)
    assert s.vehicle_speed == pytest.approx(SAMPLE.vehicle_speed, abs=0.01 / 3.6)
    for role, value in decoder.reference().items():
        assert value == pytest.approx(REFERENCE[role], abs=math.radians(0.005) + 0.0005)
    assert decoder.counters.rejected == 0


def test_the_second_mapping_decodes_the_same_physical_values() -> None:
    default, _ = fed(CONFIG)
    other, _ = fed(OTHER, rounds=4)  # two pages of the multiplexed message, twice
    a, b = default.sample(), other.sample()
    assert b.steering_wheel_angle == pytest.approx(a.steering_wheel_angle, abs=math.radians(0.1))
    assert b.yaw_rate == pytest.approx(a.yaw_rate, abs=math.radians(0.01))
    assert b.lateral_acceleration == pytest.approx(a.lateral_acceleration, abs=0.002)
    assert b.longitudinal_acceleration == pytest.approx(a.longitudinal_acceleration, abs=0.002)
    assert b.vehicle_speed == pytest.approx(a.vehicle_speed, abs=0.01)
    # the raw signals really use the other conventions
    message = OTHER.database.get_message_by_name("STEER_ANGLE")
    raw = message.decode(InputEncoder(OTHER).encode((message.frame_id, False),
                                                    role_values(SAMPLE)))
    assert raw["STEER_ANGLE_CW"] == pytest.approx(-math.degrees(SAMPLE.steering_wheel_angle), abs=0.07)


def good_frame(name: str, counter: int = 2) -> bytearray:
    message = CONFIG.database.get_message_by_name(name)
    values = {s.name: 0.0 for s in message.signals}
    values["AliveCounter"] = counter
    data = bytearray(message.encode(values))
    data[7] = frame_checksum(message.frame_id, data, 7)
    return data


def corrupt(kind: str) -> tuple[int, bytes]:
    """A YRS_Inertial frame that is wrong in exactly one way (the counter continues from 1)."""
    message = CONFIG.database.get_message_by_name("YRS_Inertial")
    if kind == "dlc":
        return message.frame_id, bytes(good_frame("YRS_Inertial")[:6])
    if kind == "crc":
        data = good_frame("YRS_Inertial")
        data[7] ^= 0x01
        return message.frame_id, bytes(data)
    if kind == "counter":
        return message.frame_id, bytes(good_frame("YRS_Inertial", counter=9))
    if kind == "range":
        word = int.from_bytes(good_frame("YRS_Inertial"), "little") | (0x7FFF << 16)  # +32.767 m/s^2
        data = bytearray(word.to_bytes(8, "little"))
        data[7] = frame_checksum(message.frame_id, data, 7)
        return message.frame_id, bytes(data)
    raise AssertionError(kind)


@pytest.mark.parametrize("kind", ["dlc", "crc", "counter", "range"])
def test_each_bad_frame_class_is_rejected_counted_and_changes_nothing(kind: str) -> None:
    decoder = InputDecoder(CONFIG)
    assert decoder.decode(ID["YRS_Inertial"], bytes(good_frame("YRS_Inertial", counter=1)), 1.0)
    before = (list(decoder.values), list(decoder.updated))
    frame_id, data = corrupt(kind)
    assert not decoder.decode(frame_id, data, 2.0)
    assert (decoder.values, decoder.updated) == before
    assert decoder.counters.rejects[kind] == 1
    assert decoder.counters.rejected == 1


FLOAT_DBC = """VERSION ""
NS_ :
BS_:
BU_: A
BO_ 16 FLOATS: 8 A
 SG_ Value : 0|32@1- (1,0) [-100|100] "m/s^2" A
 SG_ Other : 32|32@1- (1,0) [-100|100] "" A
BA_DEF_ BO_ "GenMsgCycleTime" INT 0 65535;
BA_ "GenMsgCycleTime" BO_ 16 10;
SIG_VALTYPE_ 16 Value : 1;
SIG_VALTYPE_ 16 Other : 1;
"""


def test_nan_in_a_float_signal_and_a_bad_multiplexer_are_rejected(tmp_path: Path) -> None:
    (tmp_path / "f.dbc").write_text(FLOAT_DBC)
    mapping = "".join(
        f'[signals.{role}]\nmessage = "FLOATS"\nsignal = "Value"\n'
        for role in ("steering_wheel_angle", "yaw_rate", "lateral_acceleration",
                     "longitudinal_acceleration", "vehicle_speed")
    )
    (tmp_path / "f.toml").write_text('[can]\ndbc = "f.dbc"\n' + mapping)
    decoder = InputDecoder(load_can_config(tmp_path / "f.toml"))
    assert decoder.decode(16, struct.pack("<ff", 1.5, 0.0), 0.0)
    assert not decoder.decode(16, struct.pack("<ff", math.nan, 0.0), 0.1)
    assert not decoder.decode(16, struct.pack("<ff", math.inf, 0.0), 0.1)
    assert decoder.counters.rejects["nan"] == 2
    assert decoder.sample().yaw_rate == 1.5
    other = InputDecoder(OTHER)
    page3 = bytearray([0xC0, 0, 0, 0, 0, 0, 0, 0])  # multiplexer value 3 does not exist
    page3[7] = frame_checksum(0x91, page3, 7)
    assert not other.decode(0x91, bytes(page3), 0.0)
    assert other.counters.rejects["decode"] == 1


def test_unknown_ids_are_ignored_not_rejected() -> None:
    decoder = InputDecoder(CONFIG)
    assert not decoder.decode(0x7FF, b"\x00" * 8, 0.0)
    assert decoder.counters.ignored == 1
    assert decoder.counters.rejected == 0


def test_staleness_follows_each_message_period() -> None:
    decoder, _ = fed()
    last = 0.01
    assert decoder.inputs_fresh(last + 0.039)  # 4 periods of 10 ms
    assert decoder.stale_roles(last + 0.05) == [
        "steering_wheel_angle", "yaw_rate", "lateral_acceleration", "longitudinal_acceleration"
    ]
    assert not decoder.inputs_fresh(last + 0.05)
    assert decoder.stale_roles(last + 0.079) == decoder.stale_roles(last + 0.05)  # speed: 20 ms
    assert "vehicle_speed" in decoder.stale_roles(last + 0.081)


@settings(max_examples=400, deadline=None)
@given(
    frame_id=st.one_of(st.sampled_from([*sorted(ID.values()), 0x91, 0x25, 0x1D0]),
                       st.integers(0, 0x7FF)),
    data=st.binary(min_size=0, max_size=8),
    use_other=st.booleans(),
)
def test_fuzzed_frames_never_raise_and_never_store_non_finite_values(
    frame_id: int, data: bytes, use_other: bool
) -> None:
    decoder = InputDecoder(OTHER if use_other else CONFIG)
    decoder.decode(frame_id, data, 0.0)
    assert all(math.isnan(v) or math.isfinite(v) for v in decoder.values)
    counters = decoder.counters
    assert counters.accepted + counters.rejected + counters.ignored == 1
    assert set(counters.rejects) == set(REJECT_CLASSES)


def estimate(**changes: float) -> Estimate:
    base = dict(lateral_velocity=-0.8, yaw_rate=0.3, body_slip_angle=-0.05, rear_slip_angle=-0.08,
                front_slip_angle=0.02, front_cornering_stiffness=90000.0,
                rear_cornering_stiffness=120000.0, virtual_lateral_velocity=-0.8,
                lateral_acceleration_bias=0.12, bank_angle=0.012, valid=True)
    base.update(changes)
    return Estimate(**base)  # type: ignore[arg-type]


def decode_output(frame_id: int, data: bytes) -> dict[str, float]:
    database = cantools.database.load_file(str(ROOT / "dbc" / "smo_can.dbc"))
    message = database.get_message_by_frame_id(frame_id)
    assert data[7] == frame_checksum(frame_id, data, 7)
    return message.decode(data, decode_choices=False)


def test_output_frames_carry_values_counter_and_checksum() -> None:
    encoder = OutputEncoder(CONFIG)
    counters = []
    for _ in range(18):
        frame_id, data = encoder.estimate_frame(estimate(), False, False)
        decoded = decode_output(frame_id, data)
        counters.append(decoded["AliveCounter"])
    assert counters == [*range(16), 0, 1]
    assert decoded["LateralVelocity"] == pytest.approx(-0.8)
    assert decoded["RearSlipAngle"] == pytest.approx(math.degrees(-0.08), abs=0.005)
    assert (decoded["EstimateValid"], decoded["OutputClamped"], decoded["InputFault"]) == (1, 0, 0)
    frame_id, data = encoder.parameters_frame(estimate(), True)
    decoded = decode_output(frame_id, data)
    assert decoded["FrontCorneringStiffness"] == 90000
    assert decoded["LateralAccelerationBias"] == pytest.approx(0.12, abs=0.001)
    assert decoded["BankAngle"] == pytest.approx(math.degrees(0.012), abs=0.05)


def test_out_of_range_is_clamped_and_flagged_and_nan_never_reaches_the_bus() -> None:
    encoder = OutputEncoder(CONFIG)
    decoded = decode_output(*encoder.estimate_frame(estimate(lateral_velocity=55.0), False, False))
    assert decoded["LateralVelocity"] == pytest.approx(30.0, abs=0.002)
    assert decoded["OutputClamped"] == 1
    assert decoded["EstimateValid"] == 0  # a value pinned at the range end is not an estimate
    decoded = decode_output(*encoder.estimate_frame(
        estimate(lateral_velocity=math.nan, rear_slip_angle=math.inf), False, False))
    assert decoded["LateralVelocity"] == 0.0
    assert decoded["EstimateValid"] == 0
    assert decoded["OutputClamped"] == 1
    decoded = decode_output(*encoder.parameters_frame(
        estimate(front_cornering_stiffness=math.nan, lateral_acceleration_bias=-9.0), True))
    assert decoded["FrontCorneringStiffness"] == 0
    assert decoded["LateralAccelerationBias"] == pytest.approx(-2.0, abs=0.002)
    assert decoded["ParametersValid"] == 0
    decoded = decode_output(*encoder.estimate_frame(estimate(), True, True))
    assert (decoded["EstimateValid"], decoded["InputFault"], decoded["BelowMinimumSpeed"]) == (0, 1, 1)


def test_fast_layout_matches_cantools_bit_for_bit() -> None:
    rng = np.random.default_rng(3)
    for message in CONFIG.database.messages:
        layout = IntegerLayout(message)
        for _ in range(300):
            values = {s.name: float(rng.uniform(s.minimum, s.maximum)) for s in message.signals}
            assert bytes(layout.pack(values)) == message.encode(values, strict=False)
            data = message.encode(values, strict=False)
            word = layout.word(data)
            for name, value in message.decode(data, decode_choices=False).items():
                assert layout.fields[name].extract(word) == pytest.approx(value, abs=1e-9)
    assert not IntegerLayout.supports(OTHER.database.get_message_by_name("CHASSIS_SENSORS"))


@pytest.mark.parametrize("name", ["toyota_new_mc_pt_generated",
                                  "honda_civic_touring_2016_can_generated"])
def test_fast_layout_reads_motorola_signals_as_cantools(name: str) -> None:
    """opendbc's Toyota and Honda messages are big-endian: the fast path reads them as one
    big-endian integer, bit for bit with cantools (and packs them back)."""
    database = parse_dbc_text(opendbc_dbc_text(name), source=name, used=()).database
    rng = np.random.default_rng(5)
    supported = [m for m in database.messages if IntegerLayout.supports(m)]
    assert sum(1 for m in supported if IntegerLayout(m).byte_order == "big") > 20
    for message in supported:
        layout = IntegerLayout(message)
        for _ in range(40):
            data = bytes(rng.integers(0, 256, size=message.length, dtype=np.uint8))
            word = layout.word(data)
            for signal_name, value in message.decode(data, decode_choices=False,
                                                     scaling=True).items():
                assert layout.fields[signal_name].extract(word) == pytest.approx(
                    value, abs=1e-9), (message.name, signal_name)
            decoded = message.decode(data, decode_choices=False)
            assert message.decode(bytes(layout.pack(dict(decoded))),  # type: ignore[arg-type]
                                  decode_choices=False) == decoded


FINISH_DBC = """VERSION ""
BS_:
BU_: A
BO_ 32 INTEL: 8 A
 SG_ Value : 0|16@1- (0.01,0) [-300|300] "" A
 SG_ AliveCounter : 52|4@1+ (1,0) [0|15] "" A
 SG_ Checksum : 56|8@1+ (1,0) [0|255] "" A
BO_ 33 MOTOROLA: 8 A
 SG_ Value : 7|16@0- (0.01,0) [-300|300] "" A
 SG_ AliveCounter : 51|4@0+ (1,0) [0|15] "" A
 SG_ Checksum : 63|8@0+ (1,0) [0|255] "" A
BO_ 34 MIXED: 8 A
 SG_ Value : 0|32@1- (1,0) [-100|100] "" A
 SG_ Flag : 39|1@0+ (1,0) [0|1] "" A
 SG_ AliveCounter : 48|8@1+ (1,0) [0|255] "" A
 SG_ Checksum : 56|8@1+ (1,0) [0|255] "" A
BO_ 35 FLOAT_COUNTER: 8 A
 SG_ AliveCounter : 0|32@1- (1,0) [0|15] "" A
 SG_ Checksum : 56|8@1+ (1,0) [0|255] "" A
SIG_VALTYPE_ 34 Value : 1;
SIG_VALTYPE_ 35 AliveCounter : 1;
"""


def _finishing(message: cantools.database.can.Message) -> FrameEncoder:
    checksum = make_checksum(algorithm="j1850", message=message, crc_signal="Checksum",
                             where=message.name)
    return FrameEncoder(message, MessageSettings(
        message.name, message.frame_id, 0.01, "AliveCounter", "Checksum", message.frame_id,
        checksum=checksum))


@pytest.mark.parametrize("name", ["INTEL", "MOTOROLA", "MIXED"])
def test_every_packing_path_finishes_the_frame_as_cantools_encodes_it(name: str) -> None:
    """The alive counter and the checksum come from FrameEncoder.finish on the fast path of
    either byte order and on cantools' (a float signal, mixed orders): each frame is what
    cantools packs of the count, with the J1850 checksum; a counter value the caller gave
    is overwritten, the count wraps at its bits."""
    message = cantools.database.load_string(FINISH_DBC).get_message_by_name(name)
    encoder = _finishing(message)
    assert (encoder.layout is None) == (name == "MIXED")
    modulo = 1 << message.get_signal_by_name("AliveCounter").length
    for k in range(modulo + 3):
        values = {s.name: 0.0 for s in message.signals} | {"Value": -12.34 + k,
                                                           "AliveCounter": 9.0}
        data = encoder.pack(dict(values))
        expected = bytearray(message.encode(
            values | {"AliveCounter": k % modulo, "Checksum": 0}, strict=False))
        expected[7] = frame_checksum(message.frame_id, expected, 7)
        assert data == bytes(expected), k
    assert encoder.counter_value == 3


def test_a_float_alive_counter_is_refused() -> None:
    message = cantools.database.load_string(FINISH_DBC).get_message_by_name("FLOAT_COUNTER")
    with pytest.raises(ConfigError, match=r"FLOAT_COUNTER\.AliveCounter: an alive counter is an "
                                           r"integer signal"):
        _finishing(message)


TWINS_DBC = """VERSION ""
BS_:
BU_: ECU
BO_ 16 STD: 8 ECU
 SG_ YAW : 0|16@1- (0.01,0) [-100|100] "deg/s" ECU
 SG_ AY : 16|16@1- (0.001,0) [-20|20] "m/s^2" ECU
 SG_ AliveCounter : 52|4@1+ (1,0) [0|15] "" ECU
 SG_ Checksum : 56|8@1+ (1,0) [0|255] "" ECU
BO_ 2147483664 EXT: 8 ECU
 SG_ AX : 0|16@1- (0.001,0) [-20|20] "m/s^2" ECU
 SG_ SPEED : 16|16@1+ (0.01,0) [0|300] "km/h" ECU
 SG_ AliveCounter : 52|4@1+ (1,0) [0|15] "" ECU
 SG_ Checksum : 56|8@1+ (1,0) [0|255] "" ECU
BO_ 32 ALL: 8 ECU
 SG_ ANGLE : 0|16@1- (0.1,0) [-3000|3000] "deg" ECU
 SG_ YAW : 16|16@1- (0.01,0) [-100|100] "deg/s" ECU
 SG_ AY : 32|16@1- (0.001,0) [-20|20] "m/s^2" ECU
 SG_ AX : 48|8@1- (0.1,0) [-12|12] "m/s^2" ECU
 SG_ SPEED : 56|8@1+ (1,0) [0|250] "km/h" ECU
BA_DEF_ BO_ "GenMsgCycleTime" INT 0 65535;
BA_ "GenMsgCycleTime" BO_ 16 10;
BA_ "GenMsgCycleTime" BO_ 2147483664 20;
BA_ "GenMsgCycleTime" BO_ 32 10;
"""
"""0x10 twice: STD as an 11-bit frame, EXT as a 29-bit one (bit 31 of the DBC's ID)."""

DEG = math.pi / 180.0
TWIN_ROLES = {"yaw_rate": ("STD", "YAW", DEG), "lateral_acceleration": ("STD", "AY", 1.0),
              "longitudinal_acceleration": ("EXT", "AX", 1.0),
              "vehicle_speed": ("EXT", "SPEED", 1.0 / 3.6)}
"""Role -> (twin, signal, scale) of the roles on STD and EXT."""


def _twins_mapping(tmp_path: Path, twins: set[str]) -> dict[str, object]:
    """The TOML document mapping the roles of the ``twins`` to them (with counter and CRC),
    the other roles to the same signals of ALL."""
    signals: dict[str, object] = {
        "steering_wheel_angle": {"message": "ALL", "signal": "ANGLE", "scale": DEG}}
    for role, (twin, signal, scale) in TWIN_ROLES.items():
        signals[role] = {"message": twin if twin in twins else "ALL", "signal": signal,
                         "scale": scale}
    e2e = {"counter": "AliveCounter", "crc": "Checksum"}
    return {"can": {"dbc": str(tmp_path / "twins.dbc")}, "signals": signals,
            "messages": {name: e2e for name in sorted(twins)}}


def twins_config(tmp_path: Path) -> CanConfig:
    """Yaw rate and a_y on STD (0x10, 11-bit), a_x and speed on EXT (0x10, 29-bit).

    The loader refuses two mapped messages of one ID number (checked here); the encoder and
    the decoder key by frame identity all the same, so the config is put together from two
    halves the loader takes, each mapping one twin."""
    (tmp_path / "twins.dbc").write_text(TWINS_DBC)
    with pytest.raises(ConfigError, match="share the ID number 0x10"):
        parse_can_config(_twins_mapping(tmp_path, {"STD", "EXT"}), "twins.toml", tmp_path)
    standard, extended = (parse_can_config(_twins_mapping(tmp_path, {twin}), "twins.toml",
                                           tmp_path) for twin in ("STD", "EXT"))
    inputs = dict(standard.inputs)
    for role in ("longitudinal_acceleration", "vehicle_speed"):
        inputs[role] = extended.inputs[role]
    return dataclasses.replace(standard, inputs=inputs,
                               messages={**standard.messages, "EXT": extended.messages["EXT"]})


def test_one_id_as_an_11_and_a_29_bit_message_is_two_input_messages(tmp_path: Path) -> None:
    """Both twins of 0x10 are encoded, each with its own layout, counter and format: in the
    frames of a drive, in a log written and read back, and decoded back to the drive's
    values (no frame taken for its twin: no reject, no look-alike)."""
    database = cantools.database.load_string(TWINS_DBC, "dbc")
    assert [(m.name, m.frame_id, m.is_extended_frame) for m in database.messages] == [
        ("STD", 0x10, False), ("EXT", 0x10, True), ("ALL", 0x20, False)]
    config = twins_config(tmp_path)
    encoder = InputEncoder(config)
    assert sorted(encoder.frame_keys(references=False)) == [(0x10, False), (0x10, True),
                                                            (0x20, False)]
    assert encoder.periods() == {(0x10, False): 0.01, (0x10, True): 0.02, (0x20, False): 0.01}
    values = role_values(SAMPLE)
    std = database.get_message_by_name("STD").decode(encoder.encode((0x10, False), values))
    ext = database.get_message_by_name("EXT").decode(encoder.encode((0x10, True), values))
    assert std["YAW"] == pytest.approx(math.degrees(SAMPLE.yaw_rate), abs=0.005)
    assert ext["SPEED"] == pytest.approx(SAMPLE.vehicle_speed * 3.6, abs=0.005)

    t = np.arange(0.0, 1.0, 0.01)
    drive = Drive(t, np.full_like(t, 0.3), 0.2 + 0.1 * t, np.full_like(t, 2.5),
                  np.full_like(t, -1.25), 12.0 + t, name="twins")
    frames = list(drive_frames(drive, config))
    counts = collections.Counter((i, x) for _, i, _, x in frames)
    assert counts == {(0x10, False): 100, (0x10, True): 50, (0x20, False): 100}
    path = tmp_path / "twins.log"
    writer = open_log_writer(path)
    for time, frame_id, data, extended in frames:
        writer.on_message_received(frame(frame_id, data, time, "can0", is_extended_id=extended))
    writer.stop()
    read = list(read_log(path))
    assert [(m.arbitration_id, m.is_extended_id, bytes(m.data)) for m in read] == [
        (i, x, d) for _, i, d, x in frames]
    decoder = InputDecoder(config)
    for message in read:
        assert decoder.decode(message.arbitration_id, message.data, message.timestamp,
                              message.is_extended_id)
    assert (decoder.counters.rejected, decoder.counters.lookalikes) == (0, 0)
    sample = decoder.sample()
    assert sample.yaw_rate == pytest.approx(0.2 + 0.1 * t[-1], abs=math.radians(0.005))
    assert sample.lateral_acceleration == pytest.approx(2.5, abs=0.0005)
    assert sample.longitudinal_acceleration == pytest.approx(-1.25, abs=0.0005)
    assert sample.vehicle_speed == pytest.approx(12.0 + t[-2], abs=0.005 / 3.6)
