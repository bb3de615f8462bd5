"""The mapping's new keys one by one: decorative ranges, min / max, composite signals,
measured periods, rejects named by signal, the log reader's filter."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import can
import cantools
import pytest

from smo_can.can.config import parse_can_config
from smo_can.can.decoder import InputDecoder
from smo_can.can.input_encoder import InputEncoder
from smo_can.can.periods import MEASURED_INTERVALS, period_of
from smo_can.can.ranges import decorative_reason, raw_span
from smo_can.errors import ConfigError
from smo_can.io.logs import FrameFilter, read_log
from smo_can.testing.capture import write_capture

ROOT = Path(__file__).resolve().parents[1]

DBC = """VERSION ""
BS_:
BU_: ECU
BO_ 16 STEER: 8 ECU
 SG_ ANGLE : 0|12@1- (1.5,0) [-500|500] "deg" ECU
 SG_ FRACTION : 12|4@1- (0.1,0) [-0.7|0.7] "deg" ECU
 SG_ DECOR : 16|10@1+ (0.03589,-18.375) [0|65535] "m/s^2" ECU
 SG_ FLAT : 26|8@1+ (1,0) [5|5] "" ECU
BO_ 17 SENSORS: 8 ECU
 SG_ YAW : 0|16@1- (0.01,0) [-100|100] "deg/s" ECU
 SG_ AY : 16|16@1- (0.001,0) [-20|20] "m/s^2" ECU
 SG_ AX : 32|16@1- (0.001,0) [-20|20] "m/s^2" ECU
 SG_ SPEED : 48|16@1+ (0.01,0) [0|300] "km/h" ECU
BO_ 18 BIG_ENDIAN: 8 ECU
 SG_ ANGLE : 7|12@0- (1.5,0) [-500|500] "deg" ECU
 SG_ FRACTION : 39|4@0- (0.1,0) [-0.7|0.7] "deg" ECU
"""


def mapping(steering: str = "", messages: str = "", dbc_name: str = "t.dbc") -> str:
    return f"""
[can]
dbc = "{dbc_name}"
{messages}
[signals.steering_wheel_angle]
message = "STEER"
{steering or 'signal = ["ANGLE", "FRACTION"]'}
scale = 0.017453292519943295
[signals.yaw_rate]
message = "SENSORS"
signal = "YAW"
scale = 0.017453292519943295
[signals.lateral_acceleration]
message = "SENSORS"
signal = "AY"
[signals.longitudinal_acceleration]
message = "SENSORS"
signal = "AX"
[signals.vehicle_speed]
message = "SENSORS"
signal = "SPEED"
scale = 0.2777777777777778
"""


def config(tmp_path: Path, text: str):
    (tmp_path / "t.dbc").write_text(DBC)
    return parse_can_config(tomllib.loads(text), "t.toml", tmp_path)


def frame(message: str, **values: float) -> bytes:
    database = cantools.database.load_string(DBC, "dbc")
    spec = database.get_message_by_name(message)
    full = {s.name: 0.0 for s in spec.signals} | values
    return bytes(spec.encode(full, strict=False))


def test_decorative_ranges_are_told_apart_from_real_ones() -> None:
    database = cantools.database.load_string(DBC, "dbc")
    steer = database.get_message_by_name("STEER")
    assert decorative_reason(steer.get_signal_by_name("FLAT")) == "its min equals its max"
    reason = decorative_reason(steer.get_signal_by_name("DECOR"))
    assert reason == "its bits carry -18.375..18.3405 m/s^2"
    assert decorative_reason(steer.get_signal_by_name("ANGLE")) is None  # inside its span
    assert decorative_reason(steer.get_signal_by_name("FRACTION")) is None
    span = raw_span(steer.get_signal_by_name("ANGLE"))
    assert span is not None and (span.low, span.high) == (-3072.0, 3070.5)


def test_a_signed_signal_whose_range_has_no_negative_value_is_decoration() -> None:
    """The Hyundai CAN FD STEERING_ANGLE (16 bits signed, 0.1 deg, [0|255]): taken as the
    signal's own it rejected every right turn; the same range on an unsigned signal, and a
    signed one reaching below 0, stay real."""
    database = cantools.database.load_string(
        'VERSION ""\nNS_ :\nBS_:\nBU_: ECU\nBO_ 293 M: 16 ECU\n'
        ' SG_ STEERING_ANGLE : 24|16@1- (0.1,0) [0|255] "deg" ECU\n'
        ' SG_ UNSIGNED : 40|16@1+ (0.1,0) [0|255] "deg" ECU\n'
        ' SG_ REACHING : 56|16@1- (0.1,0) [-0.1|255] "deg" ECU\n', "dbc")
    message = database.get_message_by_name("M")
    reason = decorative_reason(message.get_signal_by_name("STEERING_ANGLE"))
    assert reason == ("it has no negative value, yet the signal is signed: its bits carry "
                      "-3276.8..3276.7 deg")
    assert decorative_reason(message.get_signal_by_name("UNSIGNED")) is None
    assert decorative_reason(message.get_signal_by_name("REACHING")) is None


def test_a_decorative_range_rejects_nothing_and_is_warned(tmp_path: Path) -> None:
    text = mapping().replace('signal = "AY"', 'signal = "AY"\n').replace(
        '[signals.lateral_acceleration]\nmessage = "SENSORS"\nsignal = "AY"\n',
        '[signals.lateral_acceleration]\nmessage = "STEER"\nsignal = "DECOR"\n')
    loaded = config(tmp_path, text)
    assert any(w.startswith("STEER.DECOR: DBC range [0, 65535] m/s^2 not used for rejection")
               for w in loaded.warnings)
    decoder = InputDecoder(loaded)
    assert decoder.decode(16, frame("STEER", DECOR=-5.0), 0.0)
    assert decoder.value("lateral_acceleration") == pytest.approx(-5.0, abs=0.04)


def test_a_composite_is_the_sum_of_its_signals_on_both_paths(tmp_path: Path) -> None:
    for name, frame_id in (("STEER", 16), ("BIG_ENDIAN", 18)):
        text = mapping().replace('message = "STEER"', f'message = "{name}"')
        decoder = InputDecoder(config(tmp_path, text))
        for angle, fraction in ((-12.0, -0.3), (10.5, 0.6), (0.0, -0.7)):
            assert decoder.decode(frame_id, frame(name, ANGLE=angle, FRACTION=fraction), 0.0)
            assert decoder.value("steering_wheel_angle") == pytest.approx(
                math.radians(angle + fraction), abs=1e-9)
        # a part outside its own DBC range rejects the frame, naming the part
        assert not decoder.decode(frame_id, frame(name, ANGLE=3.0, FRACTION=-0.8), 0.0)
        detail = decoder.counters.details[("range", f"{name}.FRACTION")]
        assert detail.example == (f"{name}.FRACTION = -0.8 outside the accepted range "
                                  "[-0.7, 0.7] (steering_wheel_angle)")


def test_composite_weights_and_its_min_max(tmp_path: Path) -> None:
    text = mapping('signal = ["ANGLE", "FRACTION"]\nsignal_scales = [1.0, 10.0]\n'
                   "min = -20.0\nmax = 20.0")
    decoder = InputDecoder(config(tmp_path, text))
    assert decoder.decode(16, frame("STEER", ANGLE=3.0, FRACTION=0.7), 0.0)
    assert decoder.value("steering_wheel_angle") == pytest.approx(math.radians(10.0))
    assert not decoder.decode(16, frame("STEER", ANGLE=19.5, FRACTION=0.7), 0.0)  # 26.5 > 20
    assert ("range", "STEER.ANGLE+FRACTION") in decoder.counters.details
    # the parts' own DBC ranges are replaced by min / max: FRACTION -0.8 is taken
    assert decoder.decode(16, frame("STEER", ANGLE=15.0, FRACTION=-0.8), 0.0)


def test_min_max_replace_a_single_signals_range(tmp_path: Path) -> None:
    text = mapping().replace('signal = "AY"', 'signal = "AY"\nmin = -2.0\nmax = 2.0')
    decoder = InputDecoder(config(tmp_path, text))
    assert decoder.decode(17, frame("SENSORS", AY=1.9), 0.0)
    assert not decoder.decode(17, frame("SENSORS", AY=2.5), 0.0)
    detail = decoder.counters.details[("range", "SENSORS.AY")]
    assert "SENSORS.AY = 2.5 outside the accepted range [-2, 2]" in detail.example
    assert decoder.counters.describe_rejects() == [f"range 1 at SENSORS.AY: first {detail.example}"]


@pytest.mark.parametrize(("text", "pattern"), [
    ('signal = ["ANGLE", "ANGLE"]', r"expected a signal name or a non-empty list of distinct"),
    ('signal = ["ANGLE", "NOPE"]', r"no signal 'NOPE' in message STEER"),
    ('signal = ["ANGLE", "FRACTION"]\nsignal_scales = [1.0]', r"a list of 2 factors of magnitude"),
    ('signal = "ANGLE"\nsignal_scales = [1.0]', r"signal_scales needs signal = \[a list"),
    ('signal = ["ANGLE", "FRACTION"]\nsignal_scales = [1e308, 1e308]', r"magnitude 1e-9 to 1e9"),
    ('signal = "ANGLE"\nmin = 1.0', r"min and max go together"),
    ('signal = "ANGLE"\nmin = 1.0\nmax = 1.0', r"expected min < max"),
])
def test_bad_composite_and_range_keys_are_refused(tmp_path: Path, text: str, pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern):
        config(tmp_path, mapping(text))


@pytest.mark.parametrize(("text", "pattern"), [
    ('crc_algorithm = "toyota"', r"crc_algorithm needs crc"),
    ("data_id = 5", r"data_id needs crc"),
    ('crc = "FRACTION"\ncrc_algorithm = "sum"',
     r"j1850, toyota, honda, hyundai, hyundai-canfd, fca-giorgio, xor, autosar-p1"),
])
def test_bad_checksum_keys_are_refused(tmp_path: Path, text: str, pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern):
        config(tmp_path, mapping(messages=f"[messages.STEER]\n{text}\n"))


def test_a_role_without_a_period_is_stale_until_its_period_is_measured(tmp_path: Path) -> None:
    decoder = InputDecoder(config(tmp_path, mapping()))
    steer, sensors = frame("STEER", ANGLE=3.0), frame("SENSORS", SPEED=50.0)
    t = 0.0
    for k in range(MEASURED_INTERVALS):
        t = 0.01 * k
        decoder.decode(16, steer, t)
        decoder.decode(17, sensors, t + 0.001)
        assert not decoder.inputs_fresh(t + 0.002)  # received, but no period yet
    assert set(decoder.unmeasured_roles()) == set(decoder.roles)
    t += 0.01
    decoder.decode(16, steer, t)
    decoder.decode(17, sensors, t + 0.001)
    assert decoder.inputs_fresh(t + 0.002)
    assert decoder.stale_limit("yaw_rate") == pytest.approx(4 * 0.01)  # stale_periods x period
    reported = {m.role: m for m in decoder.new_periods}
    assert set(reported) == set(decoder.roles) and reported["yaw_rate"].expected is None
    assert reported["yaw_rate"].describe(["yaw_rate"]).endswith(
        "pin it: period = 0.01 in [messages.SENSORS]")
    decoder.reset()  # a bridged clock: values go, the periods stay
    assert decoder.unmeasured_roles() == []


def test_a_measured_period_far_from_the_mapped_one_is_a_mismatch(tmp_path: Path) -> None:
    loaded = config(tmp_path, mapping(messages="[messages.SENSORS]\nperiod = 0.05\n"))
    decoder = InputDecoder(loaded)
    for k in range(MEASURED_INTERVALS + 1):
        decoder.decode(17, frame("SENSORS"), 0.01 * k)
    measured = decoder.measured["yaw_rate"]
    assert measured.mismatch and measured.expected == 0.05
    assert decoder.stale_limit("yaw_rate") == pytest.approx(4 * 0.05)  # the mapping wins
    assert "but 50 ms expected" in measured.describe()


def test_period_of_is_robust_to_a_lost_frame_and_batched_stamps() -> None:
    period, jitter = period_of([0.01] * 10 + [0.02] + [0.01] * 5)
    assert period == pytest.approx(0.01, rel=0.07) and jitter < 0.003
    period, _ = period_of([0.01] * 10 + [0.5] + [0.01] * 5)  # a silence is not the period
    assert period == pytest.approx(0.01)
    period, _ = period_of([0.01, 0.01, 0.01, 0.02] * 4)  # 12.5 ms sent from a 10 ms task
    assert period == pytest.approx(0.0125)
    period, _ = period_of([0.0, 0.0, 0.0, 0.04] * 4)  # four frames stamped at once
    assert period == pytest.approx(0.01)


def test_the_encoder_splits_a_composite_into_its_steps(tmp_path: Path) -> None:
    text = mapping(messages="[messages.STEER]\nperiod = 0.01\n[messages.SENSORS]\nperiod = 0.01\n")
    loaded = config(tmp_path, text)
    decoder = InputDecoder(loaded)
    encoder = InputEncoder(loaded)
    for degrees in (-12.3, 10.5, 0.35, -0.7):
        data = encoder.encode((16, False), {"steering_wheel_angle": math.radians(degrees)})
        assert decoder.decode(16, data, 0.0)
        assert math.degrees(decoder.value("steering_wheel_angle")) == pytest.approx(degrees,
                                                                                    abs=0.051)


def test_the_reader_filters_ids_and_channels_before_any_message(tmp_path: Path) -> None:
    frames = [can.Message(timestamp=0.01 * k, arbitration_id=i, is_extended_id=x,
                          data=b"\x00" * 8, channel=c)
              for k, (i, x, c) in enumerate([(0x10, False, "can0"), (0x99, False, "can0"),
                                             (0x10, True, "can0"), (0x10, False, "can1"),
                                             (0x11, False, "can0")])]
    write_capture(frames, tmp_path / "f.log")
    kept = FrameFilter(ids={(0x10, False), (0x11, False)}, channel="can0")
    assert [(m.arbitration_id, m.channel) for m in read_log(tmp_path / "f.log", kept)] == [
        (0x10, "can0"), (0x11, "can0")]
    assert (kept.frames, kept.other_ids, kept.lookalikes, kept.other_channels) == (5, 2, 1, 1)
    with pytest.raises(ConfigError, match=r"frame ID 0x10 comes on channels can0 and can1"):
        list(read_log(tmp_path / "f.log", FrameFilter(ids={(0x10, False)})))


def test_a_period_measured_at_a_slow_start_is_measured_again(tmp_path: Path) -> None:
    """An ECU that sends at 2 Hz while it starts, then at its rate: the later windows are
    taken (a staleness limit of 2 s would hold a lost speed for seconds)."""
    decoder = InputDecoder(config(tmp_path, mapping()))
    t = 0.0
    while t < 9.0:
        decoder.decode(17, frame("SENSORS"), t)
        t += 0.5
    assert decoder.stale_limit("yaw_rate") == pytest.approx(2.0)
    while t < 10.0:
        decoder.decode(17, frame("SENSORS"), t)
        t += 0.025
    assert decoder.stale_limit("yaw_rate") == pytest.approx(0.1)
    assert [round(m.period, 3) for m in decoder.new_periods if m.role == "yaw_rate"] == [
        0.5, 0.025]
    for _ in range(100):  # steady: no further report
        decoder.decode(17, frame("SENSORS"), t)
        t += 0.026
    assert len([m for m in decoder.new_periods if m.role == "yaw_rate"]) == 2


def test_a_window_that_measures_nothing_is_not_taken(tmp_path: Path) -> None:
    """17 frames stamped at once (a logger's batch) give no period: the next window does."""
    decoder = InputDecoder(config(tmp_path, mapping()))
    for _ in range(MEASURED_INTERVALS + 1):
        decoder.decode(17, frame("SENSORS"), 1.0)
    assert "yaw_rate" in decoder.unmeasured_roles() and decoder.new_periods == []
    for k in range(MEASURED_INTERVALS + 1):
        decoder.decode(17, frame("SENSORS"), 1.0 + 0.01 * k)
    assert decoder.stale_limit("yaw_rate") == pytest.approx(0.04)


@pytest.mark.parametrize(("old", "new", "pattern"), [
    ('scale = -0.017453292519943295   # deg/s clockwise -> rad/s, positive to the left',
     'scale = -0.017453292519943295\nreverse_signal = "SENSOR_TEMP"\nreverse_value = 100',
     r"SENSOR_TEMP is on another multiplexer page of CHASSIS_SENSORS than YAW_RATE_CW"),
    ('counter = "SENSOR_CNT"', 'counter = "LONG_ACCEL_G"',
     r"counter signal LONG_ACCEL_G is multiplexed"),
])
def test_what_a_multiplexed_page_cannot_carry_is_refused(tmp_path: Path, old: str, new: str,
                                                         pattern: str) -> None:
    """A sign signal on another page, a counter on one page only: refused at load (they
    were KeyErrors in the decoder)."""
    examples = ROOT / "dbc" / "examples"
    text = (examples / "other_layout.toml").read_text()
    assert old in text
    (tmp_path / "other_layout.dbc").write_text((examples / "other_layout.dbc").read_text())
    with pytest.raises(ConfigError, match=pattern):
        parse_can_config(tomllib.loads(text.replace(old, new, 1)), "o.toml", tmp_path)
