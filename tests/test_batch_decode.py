"""The batch checks of a replay (smo_can.can.batch_decode) against the decoder frame by frame.

Two decoders of one mapping are fed the same frames: one by ``decode`` frame after frame,
the other as a replay feeds them (a block planned at once, then ``apply`` or ``decode`` per
frame, in order). The frames are a drive's, mutated the ways a real bus and a bad log are
(a byte flipped, a payload replaced, a frame repeated or cut, a CAN FD or error frame, an
unmapped ID): after every block the caches, the reject counters with their first examples,
the status faults and the measured periods must be equal, and each frame's verdict too.
"""

from __future__ import annotations

import math
from pathlib import Path

import can
import numpy as np
import pytest

from smo_can.can.batch_decode import BatchDecoder
from smo_can.can.config import CanConfig, invalid_raw, load_can_config, load_default_can_config
from smo_can.can.decoder import InputDecoder
from smo_can.can.layout import IntegerLayout
from smo_can.sim.maneuvers import make_drive
from smo_can.testing.capture import bus_frames, with_periods

EXAMPLES = Path(__file__).resolve().parents[1] / "dbc" / "examples"
CONFIGS = ["smo_can", "toyota_new_mc_pt", "honda_civic_hatchback_ex_2017_can", "vw_mqb", "vw_pq",
           "other_layout"]
"""Our DBC (J1850, counters, status), and five published or foreign layouts: big-endian
signals, the Toyota, Honda, AUTOSAR profile 2 and VW PQ's XOR checksums, sign bits, a
message off the batch path."""
DRIVE = make_drive("slow_j_turn_snow")


def _config(name: str) -> CanConfig:
    return load_default_can_config() if name == "smo_can" else load_can_config(
        EXAMPLES / f"{name}.toml")


def _frames(name: str, count: int) -> list[can.Message]:
    """The drive's first ``count`` frames as the mapped car sends them (each message every
    20 ms where its DBC has no cycle time: the decoder measures it)."""
    config = _config(name)
    truth = config if name == "smo_can" else with_periods(
        EXAMPLES / f"{name}.toml", dict.fromkeys(config.messages, 0.02))
    return bus_frames(DRIVE, truth)[:count]


def _resealed(config: CanConfig, message: can.Message, rng: np.random.Generator
              ) -> bytearray:
    """The frame with one signal's bits set anew (a random raw value, or the one its DBC
    names absent), its checksum written again: a frame that passes the checksum with a
    bad status, an absent value, an out-of-range value or a counter out of step."""
    data = bytearray(message.data)
    settings = next((m for m in config.messages.values()
                     if (m.frame_id, m.extended) == (message.arbitration_id,
                                                     message.is_extended_id)), None)
    if settings is None:
        return data
    dbc = config.database.get_message_by_name(settings.name)
    if not IntegerLayout.supports(dbc) or len(data) != dbc.length:
        return data
    layout = IntegerLayout(dbc)
    name = str(rng.choice(sorted(layout.fields)))
    bits = layout.fields[name]
    absent = invalid_raw(dbc, name)
    raw = absent if absent is not None and rng.random() < 0.5 else int(
        rng.integers(0, bits.mask + 1))
    word = (layout.word(data) & ~(bits.mask << bits.start)) | ((raw & bits.mask) << bits.start)
    data = bytearray(word.to_bytes(len(data), layout.byte_order))  # type: ignore[arg-type]
    if settings.checksum is not None:
        settings.checksum.fill(data)
    return data


def _mutated(config: CanConfig, frames: list[can.Message], seed: int) -> list[can.Message]:
    """The frames with about one in three mutated (the kinds of the module docstring)."""
    rng = np.random.default_rng(seed)
    out: list[can.Message] = []
    for message in frames:
        data = bytearray(message.data)
        kind = int(rng.integers(0, 24))
        extended, fd, error = message.is_extended_id, False, False
        arbitration_id = message.arbitration_id
        if kind == 0:
            data[int(rng.integers(0, len(data)))] ^= 1 << int(rng.integers(0, 8))
        elif kind == 1:
            data = bytearray(rng.integers(0, 256, len(data), dtype=np.uint8).tobytes())
        elif kind == 2 and out:
            out.append(out[-1])  # a repeated frame: its counter does not advance
        elif kind == 3:
            data = data[: int(rng.integers(0, len(data)))]
        elif kind == 4:
            fd = True
        elif kind == 5:
            error = True
        elif kind == 6:
            arbitration_id = int(rng.integers(0, 0x7FF))
        elif kind == 7:
            extended = not extended
        elif kind <= 10:
            data = _resealed(config, message, rng)
        out.append(can.Message(timestamp=message.timestamp, arbitration_id=arbitration_id,
                               data=data, is_extended_id=extended, is_fd=fd,
                               is_error_frame=error, check=False))
    return out


def _state(decoder: InputDecoder) -> tuple[object, ...]:
    counters = decoder.counters
    return (repr(decoder.values), repr(decoder.updated), list(decoder.status_faulted),
            repr(decoder.limits), counters.accepted, counters.ignored, counters.lookalikes,
            dict(counters.rejects),
            {key: (d.count, d.example) for key, d in counters.details.items()},
            {role: repr(m) for role, m in decoder.measured.items()})


def _fed(decoder: InputDecoder, message: can.Message) -> bool:
    if message.is_error_frame or message.is_remote_frame:
        return False
    return decoder.decode(message.arbitration_id, message.data, message.timestamp,
                          message.is_extended_id, message.is_fd)


@pytest.mark.parametrize("name", CONFIGS)
def test_a_planned_block_decodes_as_frame_by_frame(name: str) -> None:
    config = _config(name)
    frames = _mutated(config, _frames(name, 6000), seed=7)
    one, batched = InputDecoder(config), InputDecoder(config)
    planner = BatchDecoder(batched)
    rng = np.random.default_rng(3)
    position = planned = 0
    while position < len(frames):
        block = frames[position: position + int(rng.integers(1, 400))]
        position += len(block)
        entries = planner.plan(block)
        planned += sum(entry is not None for entry in entries)
        for message, entry in zip(block, entries, strict=True):
            expected = _fed(one, message)
            got = (batched.apply(entry[0], entry[1], entry[2], message.timestamp)
                   if entry is not None else _fed(batched, message))
            assert got == expected, (message, entry)
        assert _state(batched) == _state(one)
    assert one.counters.accepted > 0.4 * len(frames)
    assert sum(one.counters.rejects.values()) > 0.05 * len(frames)
    for reason in ("crc", "dlc", "fd"):
        assert one.counters.rejects[reason] > 0, reason
    if any(handler.counter is not None for _, handler in one.handlers()):
        assert one.counters.rejects["counter"] > 0
    if name == "smo_can":
        assert one.counters.rejects["range"] > 0
    if name in ("smo_can", "vw_mqb"):  # (the others map no sender status)
        assert one.counters.rejects["status"] > 0
    if name != "other_layout":  # (its 3 messages: one is not plain, one has no role batched)
        assert planned > 0.4 * len(frames)


def test_only_plain_messages_of_at_most_8_bytes_are_planned() -> None:
    config = _config("other_layout")
    planner = BatchDecoder(InputDecoder(config))
    planned = {key[0] for key in planner._plans}
    by_name = {config.database.get_message_by_frame_id(i).name for i in planned}
    assert "CHASSIS_SENSORS" not in by_name  # two byte orders: cantools decodes it
    assert by_name


def test_a_planned_frame_carries_finite_si_values() -> None:
    config = _config("smo_can")
    frames = _frames("smo_can", 2000)
    entries = BatchDecoder(InputDecoder(config)).plan(frames)
    found = [value for entry in entries if entry is not None for value in entry[2]]
    assert found and all(math.isfinite(value) and type(value) is float for value in found)


def _restamped(frames: list[can.Message]) -> list[can.Message]:
    """The frames with their clock broken the ways the replay bridges or drops: a jump ahead
    beyond max_gap, a step back (two logs concatenated), single frames stamped off, NaN."""
    out = []
    for k, message in enumerate(frames):
        t = message.timestamp
        t += 30.0 if k >= len(frames) // 3 else 0.0  # a silence beyond max_gap: a bridge
        t -= 50.0 if k >= 2 * len(frames) // 3 else 0.0  # back in time: a bridge
        if k % 997 == 5:
            t += 3.0  # alone ahead: dropped
        if k % 1499 == 7:
            t = math.nan
        out.append(can.Message(timestamp=t, arbitration_id=message.arbitration_id,
                               data=message.data, is_extended_id=message.is_extended_id,
                               is_fd=message.is_fd, is_error_frame=message.is_error_frame,
                               check=False))
    return out


def _replayed(config: CanConfig, frames: list[can.Message]) -> tuple[object, ...]:
    from smo_can.can.replay import replay
    from smo_can.can.tick import TickProcessor
    from smo_can.estimation.registry import make_estimator
    from smo_can.sim.maneuvers import vehicle_config_for

    vehicle = vehicle_config_for("slow_j_turn_snow")
    processor = TickProcessor(config, make_estimator("smo", vehicle), rate=100.0,
                              minimum_speed=vehicle.observer.minimum_speed)
    result = replay(frames, processor)
    return (repr(result.trace.columns), repr(result.trace.valid), repr(result.drive.time),
            repr([result.drive.vehicle_speed, result.drive.yaw_rate]),
            result.output_frames, repr(result.discontinuities), repr(result.dropped),
            _state(processor.decoder), repr(processor.counters))


@pytest.mark.parametrize("name", ["smo_can", "toyota_new_mc_pt"])
def test_a_replay_gives_the_same_whatever_its_blocks_of_frames(
        name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Blocks of 1 (each frame checked alone), 7 and 2048 frames: the same ticks, estimates,
    frames, bridges, drops and counters, on a log whose clock jumps and frames are bad."""
    import smo_can.can.replay as replay_module

    config = _config(name)
    frames = _restamped(_mutated(config, _frames(name, 9000), seed=11))
    runs = []
    for size in (1, 7, 2048):
        monkeypatch.setattr(replay_module, "CHUNK_FRAMES", size)
        runs.append(_replayed(config, frames))
    assert runs[0] == runs[1] == runs[2]
    assert "Discontinuity" in runs[0][5] and runs[0][4]  # bridged twice, frames sent


WIDE_TOML = """
[can]
dbc = "wide.dbc"
output_dbc = "{output}"

[messages.WIDE]
status = "WideStatus"
usable = [{usable}]

[signals.steering_wheel_angle]
message = "SAS_Steering"
signal = "SteeringWheelAngle"

[signals.yaw_rate]
message = "YRS_Inertial"
signal = "YawRate"

[signals.lateral_acceleration]
message = "YRS_Inertial"
signal = "LateralAcceleration"

[signals.longitudinal_acceleration]
message = "YRS_Inertial"
signal = "LongitudinalAcceleration"

[signals.vehicle_speed]
message = "WIDE"
signal = "Speed"
"""


def _wide_config(directory: Path, usable: int, factor: str = "1") -> CanConfig:
    """Our DBC plus a message WIDE: a 56-bit status and an 8-bit speed of DBC factor
    ``factor``, its status usable only at ``usable``."""
    from smo_can.can.config import default_can_config_path

    bundled = default_can_config_path().parent / "smo_can.dbc"
    text = bundled.read_text().replace("\nBO_ 197 ", f"""
BO_ 85 WIDE: 8 ESC
 SG_ WideStatus : 0|56@1+ (1,0) [0|72057594037927935] "" SMO
 SG_ Speed : 56|8@1+ ({factor},0) [0|0] "m/s" SMO

BO_ 197 """, 1).replace('BA_ "GenMsgCycleTime" BO_ 197 10;',
                        'BA_ "GenMsgCycleTime" BO_ 197 10;\nBA_ "GenMsgCycleTime" BO_ 85 10;')
    (directory / "wide.dbc").write_text(text)
    (directory / "can.toml").write_text(WIDE_TOML.format(output=bundled.as_posix(),
                                                         usable=usable))
    return load_can_config(directory / "can.toml")


@pytest.mark.parametrize(("status", "usable"), [(2**53 + 1, 2**53 + 1), (2**53, 2**53 + 1),
                                                (2**53, 2**53), (7, 7), (6, 7)])
def test_a_status_beyond_a_float64_s_integers_is_judged_as_decode_judges_it(
        tmp_path: Path, status: int, usable: int) -> None:
    """decode compares the status as a float with the usable ints: 2**53 + 1 is never met."""
    config = _wide_config(tmp_path, usable)
    frames = [can.Message(timestamp=0.01 * k, arbitration_id=85, is_extended_id=False,
                          data=bytearray((status | (30 << 56)).to_bytes(8, "little")))
              for k in range(5)]
    one, batched = InputDecoder(config), InputDecoder(config)
    for message, entry in zip(frames, BatchDecoder(batched).plan(frames), strict=True):
        assert (_fed(one, message) == (batched.apply(*entry, message.timestamp)
                                       if entry is not None else _fed(batched, message)))
    assert _state(batched) == _state(one)


def test_an_overflowing_dbc_factor_is_a_nan_reject_and_warns_no_more_than_decode(
        tmp_path: Path) -> None:
    """200 x 1e307 is inf: refused (``nan``) even where the DBC range is decoration."""
    import warnings

    config = _wide_config(tmp_path, 7, factor="1e307")
    frames = [can.Message(timestamp=0.0, arbitration_id=85, is_extended_id=False,
                          data=bytearray((7 | (200 << 56)).to_bytes(8, "little")))]
    one, batched = InputDecoder(config), InputDecoder(config)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a numpy RuntimeWarning would raise here
        entries = BatchDecoder(batched).plan(frames)
    for message, entry in zip(frames, entries, strict=True):
        assert (_fed(one, message) == (batched.apply(*entry, message.timestamp)
                                       if entry is not None else _fed(batched, message)))
    assert _state(batched) == _state(one)
    assert one.counters.rejects["nan"] == 1 and math.isnan(one.value("vehicle_speed"))
    assert "WIDE.Speed = inf (vehicle_speed)" in one.counters.describe_rejects()[0]
