"""Checksum families (smo_can.can.checksums) against published vectors.

Where the vectors come from:

- j1850: smo_can.can.e2e.frame_checksum (the project's own, itself pinned to the AUTOSAR
  CRC library's check values in tests/test_can_e2e.py).
- toyota, honda: frames made by opendbc's own CANPacker (opendbc 0.3.1,
  opendbc/can/packer.py, which calls toyota_checksum / honda_checksum of
  opendbc/car/toyota/toyotacan.py and opendbc/car/honda/hondacan.py), and opendbc's
  published Honda vectors (opendbc/can/tests/test_checksums.py, test_honda_checksum).
- hyundai: frames of opendbc's hyundai_kia_generic DBC made by its CANPacker, their checksum
  written by the reference function opendbc's safety tests use (``checksum`` in
  opendbc/safety/tests/test_hyundai.py, read from the installed file; the Python twin of
  ``hyundai_compute_checksum`` in opendbc/safety/modes/hyundai.h, which its safety checks).
- autosar-p2: opendbc's published VW MQB frames (opendbc/can/tests/test_checksums.py,
  the verify_volkswagen_mqb_crc cases, read from the installed file) with
  VOLKSWAGEN_MQB_MEB_CONSTANTS (opendbc/car/volkswagen/mqbcan.py) as the data ID lists;
  the autosar-e2e package's own Profile 2 vectors (github.com/zariiii9003/autosar-e2e,
  test/test_p02.py); an independent CRC-8H2F written here. No Profile 2 example was found
  in the AUTOSAR PRS E2E Protocol.
- autosar-p1: the PRS E2E Protocol's Profile 1 examples (AUTOSAR_PRS_E2EProtocol R20-11,
  6.3.5 "E2E Profile 1 Protocol Examples", as transcribed in github.com/torsko/autosar-e2e,
  e2e/test/P01/E2E_P01Protect_tests.cpp, and in the package's test/test_p01.py); an
  independent CRC-8 SAE J1850 (smo_can.can.e2e) for other offsets and modes.
- autosar-p5: the PRS E2E Protocol's Profile 5 examples (AUTOSAR_PRS_E2EProtocol R20-11,
  6.6.5, Table 6.47 "short" and Table 6.48 "long", as transcribed in
  github.com/torsko/autosar-e2e, e2e/test/P05/E2E_P05Protect_tests.cpp); an independent
  CRC-16 CCITT-FALSE written here.
"""

from __future__ import annotations

import ast
import dataclasses
import random
import re
import sys
from collections.abc import Iterator
from functools import cache
from pathlib import Path
from typing import Any

import cantools
import pytest
from cantools.database.can import Database, Message

from smo_can.can.checksums import (
    ALGORITHMS,
    DEFAULT_ALGORITHM,
    Checksum,
    FcaGiorgioChecksum,
    HondaChecksum,
    HyundaiCanFdChecksum,
    HyundaiChecksum,
    J1850Checksum,
    ToyotaChecksum,
    XorChecksum,
    make_checksum,
    signal_bits,
)
from smo_can.can.e2e import crc8_j1850, frame_checksum
from smo_can.errors import ConfigError, toml_literal

opendbc = pytest.importorskip("opendbc")
e2e = pytest.importorskip("e2e")
from opendbc import get_generated_dbcs  # noqa: E402
from opendbc.can import CANPacker  # noqa: E402
from opendbc.car.volkswagen.mqbcan import VOLKSWAGEN_MQB_MEB_CONSTANTS  # noqa: E402

OPENDBC = Path(opendbc.__file__).resolve().parent
TOYOTA = "toyota_new_mc_pt_generated"
HONDA = "honda_civic_touring_2016_can_generated"
HONDA_EXTENDED = "honda_civic_hatchback_ex_2017_can_generated"  # LKAS_HUD_A/B: 29-bit IDs
HYUNDAI_CANFD = "hyundai_canfd_generated"  # Ioniq 5, EV6, ...: 8 to 64-byte CAN FD frames
FCA_GIORGIO = "fca_giorgio"  # Alfa Romeo Giulia / Stelvio (a plain file, not generated)
HYUNDAI = "hyundai_kia_generic"  # Hyundai / Kia on classic CAN (a plain file, not generated)
VW_PQ = "vw_pq"  # VW PQ35/46 (Passat B6/B7, Golf 6, ...): opendbc's xor_checksum


# ----------------------------------------------------------------------------- helpers


def dbc(body: str, strict: bool = True) -> Database:
    """A database from message definitions (BO_ / SG_ lines) written here (``strict``:
    cantools refuses overlapping signals)."""
    text = f'VERSION ""\n\nNS_ :\n\nBS_:\n\nBU_: ECU\n\n{body.strip()}\n'
    database = cantools.database.load_string(text, "dbc", strict=strict)
    assert isinstance(database, Database)
    return database


def message(signals: str, length: int = 8, frame_id: int = 0x123, extended: bool = False,
            strict: bool = True) -> Message:
    """One message M of ``length`` bytes with the given SG_ lines."""
    raw_id = frame_id | (0x80000000 if extended else 0)
    lines = "\n".join(f" SG_ {line.strip()} \"\" ECU" for line in signals.strip().splitlines())
    return dbc(f"BO_ {raw_id} M: {length} ECU\n{lines}", strict).get_message_by_name("M")


@cache
def opendbc_database(name: str) -> Database:
    """A generated opendbc DBC as cantools reads it: comments without a signal name
    (``CM_ SG_ 304 "..."``) or a BO_ (``CM_ 145 "..."``, hyundai_kia_generic) dropped, and
    the 29-bit IDs that opendbc writes without the DBC extended flag (opendbc's rule: an
    address above 0x7FF is extended) flagged."""
    generated = get_generated_dbcs()
    text = generated[name] if name in generated else (OPENDBC / "dbc" / f"{name}.dbc").read_text()
    lines = [line for line in text.splitlines() if not re.match(r'CM_ (SG_ )?\d+ "', line)]

    def flag(match: re.Match[str]) -> str:
        frame_id = int(match.group(2))
        return match.group(1) + str(frame_id | 0x80000000 if frame_id > 0x7FF else frame_id)

    statement = re.compile(r'^((?:BO_|VAL_|CM_ SG_|CM_ BO_|BA_ "\w+" BO_|BA_ "\w+" SG_|BO_TX_BU_|'
                           r'SIG_VALTYPE_) )(\d+)\b')
    fixed = "\n".join(statement.sub(flag, line) for line in lines)
    database = cantools.database.load_string(fixed, "dbc", strict=False)
    assert isinstance(database, Database)
    return database


def vw_mqb() -> Database:
    database = cantools.database.load_file(str(OPENDBC / "dbc" / "vw_mqb.dbc"), strict=False)
    assert isinstance(database, Database)
    return database


def random_values(msg: Message, rng: random.Random) -> dict[str, float]:
    """Random physical values of every signal but CHECKSUM (any raw value of its width)."""
    values = {}
    for signal in msg.signals:
        if signal.name == "CHECKSUM":
            continue
        if signal.is_signed:
            raw = rng.randrange(-(1 << (signal.length - 1)), 1 << (signal.length - 1))
        else:
            raw = rng.randrange(1 << signal.length)
        values[signal.name] = raw * float(signal.scale) + float(signal.offset)
    return values


def packer_frames(dbc_name: str, names: list[str], count: int, seed: int
                  ) -> Iterator[tuple[Message, bytes]]:
    """``count`` frames of each message made by opendbc's CANPacker, random values."""
    packer = CANPacker(dbc_name)
    database = opendbc_database(dbc_name)
    rng = random.Random(seed)
    for name in names:
        msg = database.get_message_by_name(name)
        for _ in range(count):
            address, data, _bus = packer.make_can_msg(name, 0, random_values(msg, rng))
            assert address == msg.frame_id and len(data) == msg.length
            yield msg, data


def checksum_messages(database: Database) -> list[str]:
    return [m.name for m in database.messages if "CHECKSUM" in [s.name for s in m.signals]]


def flips(data: bytes) -> Iterator[bytes]:
    """Every single-bit corruption of a frame."""
    for bit in range(8 * len(data)):
        corrupted = bytearray(data)
        corrupted[bit // 8] ^= 1 << (bit % 8)
        yield bytes(corrupted)


def check_packer_frame(algorithm: str, kind: type, msg: Message, data: bytes,
                       checksum_bits: tuple[int, int]) -> Checksum:
    """The checksum of ``msg`` passes a frame of opendbc's packer, fails every single-bit
    corruption of it, and ``fill`` writes the packer's own checksum back after
    ``checksum_bits`` = (byte, mask) of it were spoiled."""
    checksum = make_checksum(algorithm=algorithm, message=msg, crc_signal="CHECKSUM",
                             where=f"[messages.{msg.name}]")
    assert isinstance(checksum, kind)
    assert checksum.valid(data), msg.name
    assert not any(checksum.valid(corrupted) for corrupted in flips(data)), msg.name
    refilled = bytearray(data)
    byte, mask = checksum_bits
    refilled[byte] ^= mask
    checksum.fill(refilled)
    assert refilled == data, msg.name  # fill reproduces the packer's checksum
    return checksum


def check_packer_frames(dbc_name: str, names: list[str], algorithm: str, kind: type,
                        checksum_bits: tuple[int, int], *, count: int, seed: int) -> None:
    """:func:`check_packer_frame` on ``count`` packer frames of each of ``names``."""
    frames = 0
    for msg, data in packer_frames(dbc_name, names, count=count, seed=seed):
        check_packer_frame(algorithm, kind, msg, data, checksum_bits)
        frames += 1
    assert frames == count * len(names)


def crc8h2f(data: bytes) -> int:
    """CRC-8H2F (AUTOSAR Crc_CalculateCRC8H2F: poly 0x2F, init 0xFF, final XOR 0xFF),
    bit by bit, independent of the package."""
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x2F) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def crc16_xmodem(data: bytes) -> int:
    """CRC-16 XMODEM (poly 0x1021, init 0, no final XOR), bit by bit, independent of
    binascii."""
    return crc16_ccitt_false(data, initial=0)


def crc16_ccitt_false(data: bytes, initial: int = 0xFFFF) -> int:
    """CRC-16 CCITT-FALSE (AUTOSAR Crc_CalculateCRC16: poly 0x1021, init 0xFFFF, no final
    XOR), bit by bit, independent of the package (``initial`` 0: XMODEM)."""
    crc = initial
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def test_the_algorithms() -> None:
    assert ALGORITHMS == ("j1850", "toyota", "honda", "hyundai", "hyundai-canfd", "fca-giorgio",
                          "xor", "autosar-p1", "autosar-p2", "autosar-p5")
    assert DEFAULT_ALGORITHM == "j1850"


def test_signal_bits_follow_the_dbc_numbering() -> None:
    msg = message("""
        A : 0|8@1+ (1,0) [0|255]
        D : 15|16@0+ (1,0) [0|65535]
        E : 24|16@1+ (1,0) [0|65535]
        B : 55|8@0+ (1,0) [0|255]
        C : 59|4@0+ (1,0) [0|15]
    """)
    bits = {s.name: signal_bits(s) for s in msg.signals}
    assert bits["A"] == tuple(range(0, 8))
    assert bits["D"] == tuple(range(16, 24)) + tuple(range(8, 16))  # Motorola: byte 1 the MSB
    assert bits["E"] == tuple(range(24, 40))
    assert bits["B"] == tuple(range(48, 56))
    assert bits["C"] == tuple(range(56, 60))


# ----------------------------------------------------------------------------- j1850


def test_j1850_is_the_e2e_frame_checksum_on_random_frames() -> None:
    rng = random.Random(7)
    for checksum_byte in range(8):
        crc = f"CRC : {8 * checksum_byte}|8@1+ (1,0) [0|255]"
        for extended, frame_id in ((False, 0x123), (True, 0xABCD)):
            msg = message(crc, frame_id=frame_id, extended=extended)
            default = make_checksum(algorithm="j1850", message=msg, crc_signal="CRC", where="[m]")
            assert isinstance(default, J1850Checksum) and default.data_id == frame_id
            data_id = rng.randrange(1 << 16)
            given = make_checksum(algorithm="j1850", message=msg, crc_signal="CRC",
                                  data_id=data_id, where="[m]")
            for _ in range(50):
                data = bytearray(rng.randbytes(8))
                for checksum, key in ((default, frame_id), (given, data_id)):
                    checksum.fill(data)
                    assert data[checksum_byte] == frame_checksum(key, data, checksum_byte)
                    assert checksum.valid(data) and checksum.valid(bytes(data))
                    assert not checksum.valid(data[:-1])
                    data[rng.randrange(8)] ^= 1 << rng.randrange(8)
                    assert not checksum.valid(data)


def test_j1850_accepts_a_motorola_byte_like_today() -> None:
    msg = message("CRC : 31|8@0+ (1,0) [0|255]")  # byte 3, big-endian start bit
    checksum = make_checksum(algorithm="j1850", message=msg, crc_signal="CRC", where="[m]")
    assert isinstance(checksum, J1850Checksum) and checksum.checksum_byte == 3


# ----------------------------------------------------------------------------- toyota, honda


def test_toyota_packer_frames_are_valid_and_every_single_bit_corruption_is_not() -> None:
    names = checksum_messages(opendbc_database(TOYOTA))
    assert len(names) >= 10 and "SPEED" in names
    check_packer_frames(TOYOTA, names, "toyota", ToyotaChecksum, (-1, 0x5A), count=4, seed=1)


def test_toyota_speed_frame_of_the_packer() -> None:
    msg = opendbc_database(TOYOTA).get_message_by_name("SPEED")
    address, data, _ = CANPacker(TOYOTA).make_can_msg("SPEED", 0, {"SPEED": 50.0})
    assert address == 0xB4 == msg.frame_id
    checksum = make_checksum(algorithm="toyota", message=msg, crc_signal="CHECKSUM", where="[s]")
    assert checksum.valid(data)
    assert data[-1] == (len(data) + 0xB4 + sum(data[:-1])) & 0xFF  # the formula, by hand


def test_toyota_blind_spots_of_an_8_bit_sum() -> None:
    """What an 8-bit sum cannot see: two payload bytes swapped, or the top bits of two
    payload bytes both flipped (+-128 +-128 = 0 mod 256)."""
    msg = opendbc_database(TOYOTA).get_message_by_name("SPEED")
    checksum = make_checksum(algorithm="toyota", message=msg, crc_signal="CHECKSUM", where="[s]")
    _, data, _ = CANPacker(TOYOTA).make_can_msg("SPEED", 0, {"SPEED": 77.7})
    swapped = bytearray(data)
    swapped[0], swapped[5] = swapped[5], swapped[0]
    assert swapped != data and checksum.valid(swapped)
    top_bits = bytearray(data)
    top_bits[1] ^= 0x80
    top_bits[4] ^= 0x80
    assert checksum.valid(top_bits)
    one_lower = bytearray(data)
    one_lower[1] ^= 0x40
    one_lower[4] ^= 0x80
    assert not checksum.valid(one_lower)


def honda_names() -> list[tuple[str, str]]:
    touring = [(HONDA, name) for name in checksum_messages(opendbc_database(HONDA))]
    extended = [(HONDA_EXTENDED, m.name) for m in opendbc_database(HONDA_EXTENDED).messages
                if m.is_extended_frame and "CHECKSUM" in [s.name for s in m.signals]]
    assert len(touring) >= 20 and len(extended) == 2  # LKAS_HUD_A, LKAS_HUD_B
    return touring + extended


def test_honda_packer_frames_are_valid_and_every_single_bit_corruption_is_not() -> None:
    """A 4-bit sum of nibbles sees every single-bit error: one flipped bit changes one
    nibble by 1, 2, 4 or 8, never by 0 mod 16. (Its blind spots are below.)"""
    frames = extended = 0
    for dbc_name, name in honda_names():
        for msg, data in packer_frames(dbc_name, [name], count=4, seed=2):
            checksum = check_packer_frame("honda", HondaChecksum, msg, data,
                                          (-1, 0x0F))  # only the checksum nibble
            assert isinstance(checksum, HondaChecksum)
            assert checksum.extended == msg.is_extended_frame
            frames += 1
            extended += msg.is_extended_frame
    assert extended == 8 and frames > 80


def test_honda_blind_spots_of_a_4_bit_sum() -> None:
    """What a 4-bit sum cannot see: two nibbles' top bits both flipped (+-8 +-8 = 0 mod 16),
    or two nibbles swapped, whatever the frame."""
    database = opendbc_database(HONDA)
    for msg, data in packer_frames(HONDA, checksum_messages(database)[:5], count=3, seed=3):
        checksum = make_checksum(algorithm="honda", message=msg, crc_signal="CHECKSUM", where="[h]")
        top_bits = bytearray(data)
        top_bits[0] ^= 0x80  # bit 3 of byte 0's high nibble
        top_bits[1] ^= 0x08  # bit 3 of byte 1's low nibble
        assert checksum.valid(top_bits)
        swapped = bytearray(data)
        swapped[2] = ((data[2] & 0x0F) << 4) | (data[2] >> 4)
        assert checksum.valid(swapped)
        not_blind = bytearray(data)
        not_blind[0] ^= 0x80
        not_blind[1] ^= 0x04
        assert not checksum.valid(not_blind)


def test_honda_published_vectors_standard_and_extended() -> None:
    """opendbc/can/tests/test_checksums.py test_honda_checksum: LKAS_HUD (0xE5, 11-bit)
    checksums 11, 10, 9, 8 and LKAS_HUD_A (0x33DA, 29-bit) 4, 3, 2, 1 for counters 0..3."""
    database = opendbc_database(HONDA_EXTENDED)
    packer = CANPacker(HONDA_EXTENDED)
    values = {"LKAS_READY": 1, "LKAS_STATE_CHANGE": 1, "STEERING_REQUIRED": 1,
              "SOLID_LANES": 1, "BEEP": 0}
    for name, expected in (("LKAS_HUD", [11, 10, 9, 8]), ("LKAS_HUD_A", [4, 3, 2, 1])):
        msg = database.get_message_by_name(name)
        assert msg.is_extended_frame == (name == "LKAS_HUD_A")
        checksum = make_checksum(algorithm="honda", message=msg, crc_signal="CHECKSUM",
                                 where=f"[messages.{name}]")
        for value in expected:
            _, data, _ = packer.make_can_msg(name, 0, values)
            assert data[-1] & 0x0F == value
            assert checksum.valid(data)
            ours = bytearray(data)
            ours[-1] &= 0xF0
            checksum.fill(ours)
            assert ours[-1] & 0x0F == value


@cache
def opendbc_hyundai_checksum() -> Any:
    """``checksum((address, data, bus))`` of opendbc/safety/tests/test_hyundai.py, read from
    the installed file (the module itself imports opendbc's compiled safety library)."""
    path = OPENDBC / "safety" / "tests" / "test_hyundai.py"
    tree = ast.parse(path.read_text())
    function = next(node for node in tree.body
                    if isinstance(node, ast.FunctionDef) and node.name == "checksum")
    namespace: dict[str, Any] = {}
    exec(compile(ast.Module([function], []), str(path), "exec"), namespace)
    return namespace["checksum"]


HYUNDAI_CHECKED = {"WHL_SPD11": ("WHL_SPD_Checksum_LSB", "WHL_SPD_Checksum_MSB"),
                   "TCS13": ("CheckSum_TCS3",), "EMS16": ("Checksum",), "SCC12": ("CR_VSM_ChkSum",)}
"""The messages of hyundai_kia_generic whose checksum opendbc's safety checks, by the names
of the checksum's signals (WHL_SPD11's is split in two)."""
HYUNDAI_UNCOVERED = {"WHL_SPD11": {14, 15, 30, 31}, "TCS13": set(range(56, 64))}
"""Frame bits the checksum leaves out: WHL_SPD11's split alive counter, TCS13's byte 7."""


def test_hyundai_packer_frames_match_opendbc_and_every_covered_corruption_fails() -> None:
    """Frames of the four messages from opendbc's CANPacker, random values and the checksum
    bits 0, their checksum written by opendbc's reference: valid, fill writes the same bits,
    and every single-bit corruption fails but of the bits opendbc leaves out too (the same
    corruption passes opendbc's function)."""
    reference = opendbc_hyundai_checksum()
    database = opendbc_database(HYUNDAI)
    packer = CANPacker(HYUNDAI)
    rng = random.Random(23)
    for name, crc_signals in HYUNDAI_CHECKED.items():
        msg = database.get_message_by_name(name)
        # (either half of WHL_SPD11's checksum names the same one)
        checksum, *others = {make_checksum(algorithm="hyundai", message=msg, crc_signal=crc,
                                           where=f"[messages.{name}]") for crc in crc_signals}
        assert isinstance(checksum, HyundaiChecksum) and not others
        uncovered = HYUNDAI_UNCOVERED.get(name, set())
        for _ in range(40):
            values = {k: v for k, v in random_values(msg, rng).items() if k not in crc_signals}
            address, data, _bus = packer.make_can_msg(name, 0, values)
            _, signed, _ = reference((address, data, 0))
            signed = bytes(signed)
            assert checksum.valid(signed), (name, signed.hex())
            refilled = bytearray(data)
            checksum.fill(refilled)
            assert refilled == signed, name
            for bit, corrupted in enumerate(flips(signed)):
                assert checksum.valid(corrupted) == (bit in uncovered), (name, bit)


def test_hyundai_wheel_speed_frame_by_hand() -> None:
    """WHL_SPD11 all zeros but a front-left speed of raw 1 (one set bit): 1 XOR 9 = 8, binary
    10, 00: 0 in the top of byte 5, 2 in the top of byte 7."""
    msg = opendbc_database(HYUNDAI).get_message_by_name("WHL_SPD11")
    checksum = make_checksum(algorithm="hyundai", message=msg, crc_signal="WHL_SPD_Checksum_LSB",
                             where="[w]")
    frame = bytearray(8)
    frame[0] = 1
    frame[1] = 0xC0  # the counter's low half: not counted
    checksum.fill(frame)
    assert frame == bytearray((1, 0xC0, 0, 0, 0, 0, 0, 0x80))
    assert bytes(reference_frame := opendbc_hyundai_checksum()(
        (0x386, bytes((1, 0xC0, 0, 0, 0, 0, 0, 0)), 0))[1]) == frame, reference_frame


def test_hyundai_layouts_it_cannot_check_are_refused() -> None:
    wheels = opendbc_database(HYUNDAI).get_message_by_name("WHL_SPD11")
    text = refusal(algorithm="hyundai", message=wheels, crc_signal="WHL_SPD_AliveCounter_LSB")
    assert "on frame 0x386 (WHL_SPD11) hyundai needs an 8-byte frame" in text
    assert "top 2 bits of bytes 5 and 7" in text
    overlapped = message("CRC : 46|2@1+ (1,0) [0|3]\nOTHER : 60|4@1+ (1,0) [0|15]", frame_id=0x386)
    text = refusal(algorithm="hyundai", message=overlapped, crc_signal="CRC")
    assert "signal OTHER (the high nibble of byte 7) overlaps the checksum" in text
    whole_byte = message("CRC : 56|8@1+ (1,0) [0|255]")
    text = refusal(algorithm="hyundai", message=whole_byte, crc_signal="CRC")
    assert "is at byte 7; hyundai needs it 4 bits in one nibble of a byte" in text
    skipped = message("CRC : 56|4@1+ (1,0) [0|15]", frame_id=0x394)
    text = refusal(algorithm="hyundai", message=skipped, crc_signal="CRC")
    assert "one nibble of a byte other than byte 7" in text


def test_hyundai_canfd_packer_frames_are_valid_and_every_single_bit_corruption_is_not() -> None:
    """Every message of opendbc's Hyundai CAN FD DBC with a CHECKSUM (its CANPacker calls
    hkg_can_fd_checksum on it), of each length it has, random values."""
    names = checksum_messages(opendbc_database(HYUNDAI_CANFD))
    lengths = {opendbc_database(HYUNDAI_CANFD).get_message_by_name(n).length for n in names}
    assert len(names) >= 10 and {"STEERING_SENSORS", "WHEEL_SPEEDS"} <= set(names)
    assert {8, 16, 24, 32} <= lengths  # every XOR constant (no other length here: below)
    check_packer_frames(HYUNDAI_CANFD, names, "hyundai-canfd", HyundaiCanFdChecksum, (0, 0x5A),
                        count=2, seed=3)


def test_hyundai_canfd_steering_frame_by_hand() -> None:
    """STEERING_SENSORS (0x125, 16 bytes) at -12.3 deg, counter 5, as opendbc's packer writes
    it; the CRC worked out with an independent bitwise CRC-16 XMODEM."""
    msg = opendbc_database(HYUNDAI_CANFD).get_message_by_name("STEERING_SENSORS")
    address, data, _ = CANPacker(HYUNDAI_CANFD).make_can_msg(
        "STEERING_SENSORS", 0, {"STEERING_ANGLE": -12.3, "COUNTER": 5})
    assert address == 0x125 == msg.frame_id
    assert data.hex() == "11180585ff0000000000000000000000"
    crc = crc16_xmodem(bytes(data[2:]) + bytes((0x25, 0x01))) ^ 0x041D  # the 16-byte constant
    assert crc == data[0] | data[1] << 8
    checksum = make_checksum(algorithm="hyundai-canfd", message=msg, crc_signal="CHECKSUM",
                             where="[s]")
    assert checksum.valid(data) and checksum.valid(bytearray(data))
    assert not checksum.valid(data[:8])


@pytest.mark.parametrize("length", [12, 20, 48, 64])
def test_hyundai_canfd_other_lengths_have_no_xor_as_in_opendbc(length: int) -> None:
    """A length without a constant (none in the DBC today): opendbc's function itself."""
    from opendbc.car.hyundai.hyundaicanfd import hkg_can_fd_checksum
    rng = random.Random(length)
    checksum = make_checksum(algorithm="hyundai-canfd", crc_signal="CHECKSUM", where="[k]",
                             message=message("CHECKSUM : 0|16@1+ (1,0) [0|65535]", length=length,
                                             frame_id=0x3A5))
    for _ in range(50):
        frame = bytearray(rng.randbytes(length))
        checksum.fill(frame)
        assert frame[0] | frame[1] << 8 == hkg_can_fd_checksum(0x3A5, None, frame)
        assert frame[0] | frame[1] << 8 == crc16_xmodem(bytes(frame[2:]) + b"\xa5\x03")


def test_fca_giorgio_packer_frames_are_valid_and_every_single_bit_corruption_is_not() -> None:
    """Every message of opendbc's fca_giorgio DBC with a CHECKSUM (its CANPacker calls
    fca_giorgio_checksum on them), the three frame IDs with their own XOR among them. One
    message has its CHECKSUM short of the last byte (NEW_MSG_120: 6 bytes, the CRC in byte
    3, over bytes 0-4 by opendbc's function, its own CRC among them): refused, not guessed."""
    database = opendbc_database(FCA_GIORGIO)
    names = [n for n in checksum_messages(database) if n != "NEW_MSG_120"]
    text = refusal(algorithm="fca-giorgio", message=database.get_message_by_name("NEW_MSG_120"),
                   crc_signal="CHECKSUM")
    assert "is at byte 3" in text and "in the last byte (byte 5)" in text
    ids = {database.get_message_by_name(n).frame_id for n in names}
    assert len(names) >= 10 and {"EPS_1", "ABS_1", "ABS_2", "ABS_6"} <= set(names)
    assert {0xDE, 0x106, 0x122} <= ids
    check_packer_frames(FCA_GIORGIO, names, "fca-giorgio", FcaGiorgioChecksum, (-1, 0x5A),
                        count=4, seed=5)


def test_xor_packer_frames_of_vw_pq_are_valid_and_every_single_bit_corruption_is_not() -> None:
    """Every message of opendbc's vw_pq DBC with a CHECKSUM (its CANPacker calls
    xor_checksum on them): 4- to 8-byte frames, the checksum in byte 0, 3 or 7."""
    database = opendbc_database(VW_PQ)
    names = checksum_messages(database)
    places = {signal_bits(database.get_message_by_name(n).get_signal_by_name("CHECKSUM"))[0] // 8
              for n in names}
    assert len(names) >= 10 and {"Bremse_5", "Lenkhilfe_3"} <= set(names)
    assert places == {0, 3, 7}
    for msg, data in packer_frames(VW_PQ, names, count=4, seed=7):
        byte = signal_bits(msg.get_signal_by_name("CHECKSUM"))[0] // 8
        check_packer_frame("xor", XorChecksum, msg, data, (byte, 0x81))


def test_xor_by_hand_and_its_refusals() -> None:
    """Bremse_5 (the yaw rate, 0x4A8) as opendbc's packer writes it: bytes 0-6 XORed, in
    byte 7. A checksum that is not one whole byte, or that another signal overlaps, is
    refused with where it is."""
    msg = opendbc_database(VW_PQ).get_message_by_name("Bremse_5")
    address, data, _ = CANPacker(VW_PQ).make_can_msg("Bremse_5", 0, {"BR5_Giergeschw": 12.34,
                                                                     "COUNTER": 5})
    assert address == 0x4A8 and len(data) == 8
    total = 0
    for byte in data[:7]:
        total ^= byte
    assert data[7] == total and total != 0
    checksum = make_checksum(algorithm="xor", message=msg, crc_signal="CHECKSUM", where="[x]")
    assert checksum.valid(data) and not checksum.valid(data[:7] + bytes((total ^ 1,)))
    assert not checksum.valid(data[:7])
    nibble = refusal(algorithm="xor", message=message("CHECKSUM : 56|4@1+ (1,0) [0|15]"),
                     crc_signal="CHECKSUM")
    assert "is at the low nibble of byte 7; xor needs it one whole byte" in nibble
    overlapped = refusal(algorithm="xor", crc_signal="CHECKSUM", message=message(
        "CHECKSUM : 56|8@1+ (1,0) [0|255]\n A : 60|4@1+ (1,0) [0|15]", strict=False))
    assert "signal A" in overlapped and "overlaps the checksum (byte 7)" in overlapped


def test_fca_giorgio_steering_frame_by_hand() -> None:
    """EPS_1 (0xDE, 6 bytes) as opendbc's packer writes it: CRC-8 (0x1D from 0, bitwise
    here) of the first 5 bytes, XOR 0x10 (0xDE's own constant, not the default 0x0A)."""
    msg = opendbc_database(FCA_GIORGIO).get_message_by_name("EPS_1")
    address, data, _ = CANPacker(FCA_GIORGIO).make_can_msg("EPS_1", 0, {"COUNTER": 3})
    assert address == 0xDE and len(data) == 6
    crc = 0
    for byte in data[:-1]:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    assert data[-1] == crc ^ 0x10
    checksum = make_checksum(algorithm="fca-giorgio", message=msg, crc_signal="CHECKSUM",
                             where="[e]")
    assert checksum.valid(data) and not checksum.valid(data[:-1] + bytes((crc ^ 0x0A,)))


def test_honda_extended_case_follows_the_29_bit_flag() -> None:
    """+3 for a 29-bit frame, from the frame's flag: the same ID and bytes in 11-bit and
    29-bit format differ by 3 (opendbc decides by address > 0x7FF, the same for every
    frame it packs)."""
    checksum_signal = "CHECKSUM : 59|4@0+ (1,0) [0|15]"
    standard = make_checksum(algorithm="honda", message=message(checksum_signal, frame_id=0x1A4),
                             crc_signal="CHECKSUM", where="[h]")
    extended = make_checksum(algorithm="honda", crc_signal="CHECKSUM", where="[h]",
                             message=message(checksum_signal, frame_id=0x1A4, extended=True))
    a, b = bytearray(b"\x12\x34\x56\x78\x9a\xbc\xde\xf0"), bytearray(b"\x12\x34\x56\x78\x9a\xbc\xde\xf0")
    standard.fill(a)
    extended.fill(b)
    assert (b[-1] - a[-1]) & 0x0F == 3
    assert standard.valid(a) and not standard.valid(b) and extended.valid(b)


# ----------------------------------------------------------------------------- autosar-p2


def vw_mqb_vectors() -> list[tuple[str, int, list[bytes]]]:
    """The verify_volkswagen_mqb_crc cases of opendbc/can/tests/test_checksums.py."""
    tree = ast.parse((OPENDBC / "can" / "tests" / "test_checksums.py").read_text(encoding="utf-8"))
    cases = []
    for node in ast.walk(tree):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                and node.func.attr == "verify_volkswagen_mqb_crc" and len(node.args) == 3):
            name, address, frames = (ast.literal_eval(arg) for arg in node.args)
            cases.append((name, address, frames))
    return cases


LWI_01 = [  # opendbc/can/tests/test_checksums.py test_volkswagen_mqb_crc_lwi_01, transcribed
    b"\x6b\x00\xbd\x00\x00\x00\x00\x00", b"\xee\x01\x0a\x00\x00\x00\x00\x00",
    b"\xd8\x02\xa9\x00\x00\x00\x00\x00", b"\x03\x03\xbe\xa2\x12\x00\x00\x00",
    b"\x7b\x04\x31\x20\x03\x00\x00\x00", b"\x8b\x05\xe2\x85\x09\x00\x00\x00",
    b"\x63\x06\x13\x21\x00\x00\x00\x00", b"\x66\x07\x05\x00\x00\x00\x00\x00",
    b"\x49\x08\x0d\x00\x00\x00\x00\x00", b"\x5f\x09\x7e\x60\x01\x00\x00\x00",
    b"\xaf\x0a\x72\x20\x00\x00\x00\x00", b"\x59\x0b\x1b\x00\x00\x00\x00\x00",
    b"\xa8\x0c\x06\x00\x00\x00\x00\x00", b"\xbc\x0d\x72\x20\x00\x00\x00\x00",
    b"\xf9\x0e\x0f\x00\x00\x00\x00\x00", b"\x60\x0f\x62\xc0\x00\x00\x00\x00",
]


def test_vw_mqb_published_frames_are_profile_2() -> None:
    cases = vw_mqb_vectors()
    assert ("LWI_01", 0x86, LWI_01) in cases and len(cases) >= 20
    database = vw_mqb()
    for name, address, frames in cases:
        msg = database.get_message_by_name(name)
        assert msg.frame_id == address and len(frames) == 16
        checksum = make_checksum(algorithm="autosar-p2", message=msg, crc_signal="CHECKSUM",
                                 data_id_list=VOLKSWAGEN_MQB_MEB_CONSTANTS[address],
                                 where=f"[messages.{name}]")
        assert {frame[1] & 0x0F for frame in frames} == set(range(16))  # every counter value
        for frame in frames:
            assert checksum.valid(frame), (name, frame.hex())
            assert not any(checksum.valid(bytes([crc]) + frame[1:])
                           for crc in range(256) if crc != frame[0])
            refilled = bytearray(frame)
            refilled[0] = 0
            checksum.fill(refilled)  # the counter in the frame, as it is
            assert refilled == frame
            assert frame[0] == crc8h2f(frame[1:] + bytes([VOLKSWAGEN_MQB_MEB_CONSTANTS[address][
                frame[1] & 0x0F]]))


def test_profile_2_package_vectors_and_an_independent_crc() -> None:
    """autosar-e2e's test/test_p02.py: data ID list 1..16, zero frames, counters 1, 2, 3,
    15, 0 -> CRC 0x1b, 0x98, 0x31, 0xcd, 0x0e; data ID list 0..15, frame 0..7 with counter 2
    -> CRC 0xbc. The same frames from the CRC-8H2F written here."""
    msg = message("""
        CRC : 0|8@1+ (1,0) [0|255]
        Counter : 8|4@1+ (1,0) [0|15]
    """)
    ones = make_checksum(algorithm="autosar-p2", message=msg, crc_signal="CRC",
                         data_id_list=list(range(1, 17)), where="[m]")
    for counter, crc in ((1, 0x1B), (2, 0x98), (3, 0x31), (15, 0xCD), (0, 0x0E)):
        frame = bytearray(8)
        frame[1] = counter
        ones.fill(frame)
        assert frame[0] == crc and frame[1] == counter  # the counter is not incremented
        assert crc == crc8h2f(bytes(frame[1:]) + bytes([counter + 1]))
    zeros = make_checksum(algorithm="autosar-p2", message=msg, crc_signal="CRC",
                          data_id_list=list(range(16)), where="[m]")
    assert zeros.valid(b"\xbc\x02\x02\x03\x04\x05\x06\x07")
    assert not zeros.valid(b"\xbc\x01\x02\x03\x04\x05\x06\x07")
    rng = random.Random(5)
    ids = [rng.randrange(256) for _ in range(16)]
    independent = make_checksum(algorithm="autosar-p2", message=msg, crc_signal="CRC",
                                data_id_list=ids, where="[m]")
    for _ in range(200):
        frame = bytearray(rng.randbytes(8))
        independent.fill(frame)
        assert frame[0] == crc8h2f(bytes(frame[1:]) + bytes([ids[frame[1] & 0x0F]]))


# ----------------------------------------------------------------------------- autosar-p1


P1_SIGNALS = """
    CRC : 0|8@1+ (1,0) [0|255]
    Counter : 8|4@1+ (1,0) [0|15]
    DataIDNibble : 12|4@1+ (1,0) [0|15]
"""

PRS_PROFILE_1 = {  # PRS E2E Protocol 6.3.5: data ID 0x123, 8 bytes, counters 0 and 1
    "both": ("cc00000000000000", "9101000000000000"),
    "alt": ("ce00000000000000", "0201000000000000"),
    "low": ("ce00000000000000", "9301000000000000"),
    "nibble": ("2a10000000000000", "7711000000000000"),
}


@pytest.mark.parametrize("mode", sorted(PRS_PROFILE_1))
def test_profile_1_prs_examples(mode: str) -> None:
    checksum = make_checksum(algorithm="autosar-p1", message=message(P1_SIGNALS), crc_signal="CRC",
                             data_id=0x123, data_id_mode=mode, where="[m]")
    for counter, expected in enumerate(PRS_PROFILE_1[mode]):
        vector = bytes.fromhex(expected)
        assert checksum.valid(vector)
        frame = bytearray(8)
        frame[1] = counter
        checksum.fill(frame)  # writes the CRC (and, in nibble mode, the data ID nibble)
        assert bytes(frame) == vector
        assert not any(checksum.valid(corrupted) for corrupted in flips(vector))


def test_profile_1_against_an_independent_crc_at_every_offset() -> None:
    """Profile 1's CRC is the SAE J1850 polynomial started at 0x00 without a final XOR (as
    the PRS examples above have it: the package chains Crc_CalculateCRC8 from 0xFF with
    IsFirstCall = FALSE and XORs the result with 0xFF) over the data ID (both bytes, the
    low byte, the low or the high byte by counter parity, or the low byte and a zero) then
    the frame without its CRC byte."""
    rng = random.Random(11)
    for offset in range(7):
        msg = message(f"""
            CRC : {8 * offset}|8@1+ (1,0) [0|255]
            Counter : {8 * offset + 8}|4@1+ (1,0) [0|15]
        """)
        for mode in ("both", "alt", "low", "nibble"):
            checksum = make_checksum(algorithm="autosar-p1", message=msg, crc_signal="CRC",
                                     data_id=0x2BC, data_id_mode=mode, where="[m]")
            for _ in range(30):
                frame = bytearray(rng.randbytes(8))
                counter = rng.randrange(15)
                frame[offset + 1] = (frame[offset + 1] & 0xF0) | counter
                checksum.fill(frame)
                ids = {"both": [0xBC, 0x02], "low": [0xBC], "nibble": [0xBC, 0x00],
                       "alt": [0xBC] if counter % 2 == 0 else [0x02]}[mode]
                rest = bytes(frame[:offset] + frame[offset + 1:])
                assert frame[offset] == crc8_j1850(bytes(ids) + rest, initial=0x00) ^ 0xFF
                if mode == "nibble":
                    assert frame[offset + 1] >> 4 == 0x2  # bits 8..11 of the data ID
                assert checksum.valid(frame)


def test_the_j1850_family_is_not_profile_1() -> None:
    """Same polynomial and data ID bytes, another start value and final XOR: the PRS
    Profile 1 frame (data ID 0x123, zeros, counter 0: CRC 0xCC) is not a j1850 frame."""
    msg = message(P1_SIGNALS)
    j1850 = make_checksum(algorithm="j1850", message=msg, crc_signal="CRC", data_id=0x123, where="[m]")
    p1 = make_checksum(algorithm="autosar-p1", message=msg, crc_signal="CRC", data_id=0x123,
                       where="[m]")
    vector = bytes.fromhex("cc00000000000000")
    assert p1.valid(vector) and not j1850.valid(vector)
    assert frame_checksum(0x123, vector, 0) == 0xB0


def test_profile_1_counter_15_never_passes() -> None:
    checksum = make_checksum(algorithm="autosar-p1", message=message(P1_SIGNALS), crc_signal="CRC",
                             data_id=0x123, where="[m]")
    frame = bytearray(8)
    frame[1] = 0x0F
    frame[0] = crc8_j1850(bytes([0x23, 0x01]) + bytes(frame[1:]))  # a correct CRC
    assert not checksum.valid(frame)
    with pytest.raises(ValueError, match="counter 15"):
        checksum.fill(frame)


# ----------------------------------------------------------------------------- autosar-p5


P5_SIGNALS = """
    CRC : 0|16@1+ (1,0) [0|65535]
    Counter : 16|8@1+ (1,0) [0|255]
"""


def test_profile_5_prs_examples() -> None:
    """PRS E2E Protocol 6.6.5, data ID 0x1234, counter 0: Table 6.47 (8 bytes, offset 0)
    CRC 0xCA1C -> 1c ca; Table 6.48 (16 bytes, offset 64 bits = byte 8) CRC 0x9128 ->
    bytes 8, 9 = 28 91. The package's offset is in bytes."""
    short = make_checksum(algorithm="autosar-p5", message=message(P5_SIGNALS), crc_signal="CRC",
                          data_id=0x1234, where="[m]")
    vector = bytes.fromhex("1cca000000000000")
    assert short.valid(vector)
    frame = bytearray(8)
    short.fill(frame)
    assert bytes(frame) == vector
    assert not any(short.valid(corrupted) for corrupted in flips(vector))
    long = make_checksum(algorithm="autosar-p5", crc_signal="CRC", data_id=0x1234, where="[m]",
                         message=message("""
                             CRC : 64|16@1+ (1,0) [0|65535]
                             Counter : 80|8@1+ (1,0) [0|255]
                         """, length=16))
    vector = bytes.fromhex("0000000000000000" "2891000000000000")
    assert long.valid(vector)
    frame = bytearray(16)
    long.fill(frame)
    assert bytes(frame) == vector
    assert not long.valid(bytes.fromhex("2891000000000000" "0000000000000000"))  # offset 0


def test_profile_5_against_an_independent_crc() -> None:
    rng = random.Random(13)
    for offset in range(6):
        msg = message(f"""
            CRC : {8 * offset}|16@1+ (1,0) [0|65535]
            Counter : {8 * offset + 16}|8@1+ (1,0) [0|255]
        """)
        data_id = rng.randrange(1 << 16)
        checksum = make_checksum(algorithm="autosar-p5", message=msg, crc_signal="CRC",
                                 data_id=data_id, where="[m]")
        for _ in range(30):
            frame = bytearray(rng.randbytes(8))
            counter = frame[offset + 2]
            checksum.fill(frame)
            assert frame[offset + 2] == counter
            rest = bytes(frame[:offset] + frame[offset + 2:])
            crc = crc16_ccitt_false(rest + data_id.to_bytes(2, "little"))
            assert frame[offset:offset + 2] == crc.to_bytes(2, "little")
            assert checksum.valid(frame)


# ----------------------------------------------------------------------------- all families


def all_families() -> list[tuple[Checksum, bytes]]:
    """One checksum of every family and a valid frame of it."""
    rng = random.Random(17)
    j1850 = make_checksum(algorithm="j1850", message=message("CRC : 56|8@1+ (1,0) [0|255]"),
                          crc_signal="CRC", where="[m]")
    toyota_msg = opendbc_database(TOYOTA).get_message_by_name("SPEED")
    honda_msg = opendbc_database(HONDA).get_message_by_name("POWERTRAIN_DATA")
    toyota = make_checksum(algorithm="toyota", message=toyota_msg, crc_signal="CHECKSUM", where="[t]")
    honda = make_checksum(algorithm="honda", message=honda_msg, crc_signal="CHECKSUM", where="[h]")
    hyundai = make_checksum(algorithm="hyundai-canfd", crc_signal="CHECKSUM", where="[k]",
                            message=message("CHECKSUM : 0|16@1+ (1,0) [0|65535]"))
    wheels = make_checksum(algorithm="hyundai", crc_signal="WHL_SPD_Checksum_MSB", where="[w]",
                           message=opendbc_database(HYUNDAI).get_message_by_name("WHL_SPD11"))
    fca = make_checksum(algorithm="fca-giorgio", crc_signal="CHECKSUM", where="[f]",
                        message=message("CHECKSUM : 63|8@0+ (1,0) [0|255]"))
    xor = make_checksum(algorithm="xor", crc_signal="CHECKSUM", where="[x]",
                        message=message("CHECKSUM : 0|8@1+ (1,0) [0|255]"))
    p1 = make_checksum(algorithm="autosar-p1", message=message(P1_SIGNALS), crc_signal="CRC",
                       data_id=0x123, data_id_mode="nibble", where="[m]")
    p2 = make_checksum(algorithm="autosar-p2", message=vw_mqb().get_message_by_name("LWI_01"),
                       crc_signal="CHECKSUM", data_id_list=VOLKSWAGEN_MQB_MEB_CONSTANTS[0x86],
                       where="[m]")
    p5 = make_checksum(algorithm="autosar-p5", message=message(P5_SIGNALS), crc_signal="CRC",
                       data_id=0x1234, where="[m]")
    out = []
    for checksum in (j1850, toyota, honda, wheels, hyundai, fca, xor, p1, p2, p5):
        frame = bytearray(rng.randbytes(8))
        frame[1] &= 0xFE  # a Profile 1 counter below 15
        checksum.fill(frame)
        assert checksum.valid(frame)
        out.append((checksum, bytes(frame)))
    assert [c.algorithm for c, _ in out] == list(ALGORITHMS)
    return out


def test_the_package_checks_do_not_write_to_their_argument() -> None:
    """Measured on the package itself: e2e_p0{1,2,5}_check leave a bytearray as it was,
    valid or not (p01 refuses read-only bytes: ours passes it a copy)."""
    rng = random.Random(19)
    for _ in range(300):
        frame = bytearray(rng.randbytes(8))
        before = bytes(frame)
        for mode in (e2e.p01.E2E_P01_DATAID_BOTH, e2e.p01.E2E_P01_DATAID_ALT,
                     e2e.p01.E2E_P01_DATAID_LOW, e2e.p01.E2E_P01_DATAID_NIBBLE):
            e2e.p01.e2e_p01_check(frame, 0x123, data_id_mode=mode, offset=rng.randrange(7))
        e2e.p02.e2e_p02_check(frame, bytes(range(16)))
        e2e.p05.e2e_p05_check(frame, 0x1234, offset=rng.randrange(6))
        assert frame == before
    with pytest.raises(ValueError, match="mutable"):
        e2e.p01.e2e_p01_check(bytes(8), 0x123)


def test_valid_never_modifies_the_frame_and_takes_bytes_or_bytearray() -> None:
    for checksum, frame in all_families():
        for data in (frame, bytearray(frame)):
            before = bytes(data)
            assert checksum.valid(data)
            assert bytes(data) == before
        corrupted = bytearray(frame)
        corrupted[3] ^= 0x10
        assert not checksum.valid(corrupted) and corrupted[3] == frame[3] ^ 0x10
        assert not checksum.valid(frame + b"\x00") and not checksum.valid(frame[:-1])
        longer = dataclasses.replace(checksum, length=9)  # type: ignore[type-var]
        frame_9 = bytearray(frame + b"\x00")
        frame_9[1] &= 0xFE
        longer.fill(frame_9)  # right for a 9-byte frame, but the message has 8
        assert longer.valid(frame_9) and not checksum.valid(frame_9), checksum.algorithm
        with pytest.raises(ValueError, match="expected 8"):
            checksum.fill(bytearray(7))


def test_records_are_frozen() -> None:
    checksum, _ = all_families()[0]
    assert isinstance(checksum, J1850Checksum)
    with pytest.raises(dataclasses.FrozenInstanceError):
        checksum.length = 7  # type: ignore[misc]


# ----------------------------------------------------------------------------- refusals


def refusal(**kwargs: Any) -> str:
    kwargs.setdefault("where", "[messages.SPEED]")
    with pytest.raises(ConfigError) as error:
        make_checksum(**kwargs)
    text = str(error.value)
    assert text.startswith(kwargs["where"] + ":"), text
    return text


def test_unknown_algorithm_lists_the_known_ones() -> None:
    msg = message("CRC : 0|8@1+ (1,0) [0|255]")
    for algorithm in ("crc16", "J1850", 3):
        text = refusal(algorithm=algorithm, message=msg, crc_signal="CRC")
        assert f"crc_algorithm = {toml_literal(algorithm)}" in text and ", ".join(ALGORITHMS) in text


def test_unknown_crc_signal_lists_the_message_signals() -> None:
    msg = message("CRC : 0|8@1+ (1,0) [0|255]\nSpeed : 8|16@1+ (1,0) [0|65535]")
    text = refusal(algorithm="toyota", message=msg, crc_signal="Checksum")
    assert "no CRC signal 'Checksum'" in text and "CRC, Speed" in text


def test_crc_in_the_wrong_place_says_where_it_is_and_where_it_must_be() -> None:
    first_byte = message("CHECKSUM : 7|8@0+ (1,0) [0|255]")
    text = refusal(algorithm="toyota", message=first_byte, crc_signal="CHECKSUM")
    assert 'crc_algorithm = "toyota"' in text and "is at byte 0" in text
    assert "one whole byte in the last byte (byte 7)" in text
    whole_byte = message("CHECKSUM : 63|8@0+ (1,0) [0|255]")
    text = refusal(algorithm="honda", message=whole_byte, crc_signal="CHECKSUM")
    assert "is at byte 7" in text and "4 bits in the low nibble of the last byte (byte 7)" in text
    high_nibble = message("CHECKSUM : 63|4@0+ (1,0) [0|15]")
    text = refusal(algorithm="honda", message=high_nibble, crc_signal="CHECKSUM")
    assert "the high nibble of byte 7" in text
    text = refusal(algorithm="hyundai-canfd", crc_signal="CRC",
                   message=message("CRC : 7|16@0+ (1,0) [0|65535]", length=16))
    assert "bytes 0, 1 (16 bits big-endian)" in text
    assert 'hyundai-canfd needs it 16 bits little-endian in bytes 0, 1' in text
    text = refusal(algorithm="hyundai-canfd", message=first_byte, crc_signal="CHECKSUM")
    assert "is at byte 0" in text
    text = refusal(algorithm="fca-giorgio", message=first_byte, crc_signal="CHECKSUM")
    assert "is at byte 0" in text and "one whole byte in the last byte (byte 7)" in text
    nibble = message("CRC : 0|4@1+ (1,0) [0|15]")
    text = refusal(algorithm="j1850", message=nibble, crc_signal="CRC")
    assert "must be one whole byte" in text and "the low nibble of byte 0" in text
    text = refusal(algorithm="autosar-p2", message=message("CRC : 8|8@1+ (1,0) [0|255]"),
                   crc_signal="CRC", data_id_list=[0] * 16)
    assert "is at byte 1" in text and "at byte 0" in text
    big_endian = message("CRC : 7|16@0+ (1,0) [0|65535]\nCounter : 16|8@1+ (1,0) [0|255]")
    text = refusal(algorithm="autosar-p5", message=big_endian, crc_signal="CRC", data_id=1)
    assert "bytes 0, 1 (16 bits big-endian)" in text and "16 bits little-endian" in text
    eight_bits = message("CRC : 0|8@1+ (1,0) [0|255]\nCounter : 16|8@1+ (1,0) [0|255]")
    text = refusal(algorithm="autosar-p5", message=eight_bits, crc_signal="CRC", data_id=1)
    assert "is at byte 0" in text
    last_bytes = message("CRC : 48|16@1+ (1,0) [0|65535]")
    text = refusal(algorithm="autosar-p5", message=last_bytes, crc_signal="CRC", data_id=1)
    assert "8-bit counter in the byte after the CRC" in text
    last_byte = message("CRC : 56|8@1+ (1,0) [0|255]\nCounter : 0|4@1+ (1,0) [0|15]")
    text = refusal(algorithm="autosar-p1", message=last_byte, crc_signal="CRC", data_id=1)
    assert "the last byte" in text and "byte after the CRC" in text
    split = message("CRC : 4|8@1+ (1,0) [0|255]\nCounter : 12|4@1+ (1,0) [0|15]")
    text = refusal(algorithm="autosar-p1", message=split, crc_signal="CRC", data_id=1)
    assert "DBC start bit 4" in text and "one whole byte at byte o" in text


def test_counter_in_the_wrong_place_or_missing() -> None:
    high = message("CRC : 0|8@1+ (1,0) [0|255]\nCounter : 12|4@1+ (1,0) [0|15]")
    text = refusal(algorithm="autosar-p1", message=high, crc_signal="CRC", counter_signal="Counter")
    assert "counter signal Counter is at the high nibble of byte 1" in text
    assert "in the low nibble of byte 1 (the CRC is at byte 0)" in text
    text = refusal(algorithm="autosar-p1", message=high, crc_signal="CRC")
    assert "has no counter signal in the low nibble of byte 1" in text
    text = refusal(algorithm="autosar-p2", message=high, crc_signal="CRC", data_id_list=[0] * 16)
    assert "has no counter signal in the low nibble of byte 1" in text
    p5 = message("CRC : 0|16@1+ (1,0) [0|65535]\nCounter : 24|8@1+ (1,0) [0|255]")
    text = refusal(algorithm="autosar-p5", message=p5, crc_signal="CRC", counter_signal="Counter")
    assert "is at byte 3" in text and "one whole byte at byte 2 (the CRC is at bytes 0, 1)" in text
    text = refusal(algorithm="autosar-p5", message=p5, crc_signal="CRC", counter_signal="Nope")
    assert "no counter signal 'Nope'" in text


def test_a_signal_overlapping_the_header_or_the_checksum() -> None:
    overlapping = message("""
        CRC : 0|8@1+ (1,0) [0|255]
        Counter : 8|4@1+ (1,0) [0|15]
        Flags : 10|4@1+ (1,0) [0|15]
    """, strict=False)
    text = refusal(algorithm="autosar-p2", message=overlapping, crc_signal="CRC",
                   data_id_list=[0] * 16)
    assert "signal Flags" in text and "overlaps the E2E header" in text
    nibble = message("CRC : 0|8@1+ (1,0) [0|255]\nCounter : 8|4@1+ (1,0) [0|15]\n"
                     "Flag : 12|1@1+ (1,0) [0|1]")
    make_checksum(algorithm="autosar-p1", message=nibble, crc_signal="CRC", data_id=1, where="[m]")
    text = refusal(algorithm="autosar-p1", message=nibble, crc_signal="CRC", data_id=1,
                   data_id_mode="nibble")
    assert "signal Flag" in text and "overlaps the E2E header" in text
    toyota = message("CHECKSUM : 63|8@0+ (1,0) [0|255]\nValue : 56|2@1+ (1,0) [0|3]",
                     strict=False)
    text = refusal(algorithm="toyota", message=toyota, crc_signal="CHECKSUM")
    assert "signal Value" in text and "overlaps the checksum (byte 7)" in text


def test_data_id_options_that_do_not_belong() -> None:
    msg = message("CHECKSUM : 63|8@0+ (1,0) [0|255]")
    for algorithm in ("toyota", "honda", "hyundai", "hyundai-canfd", "fca-giorgio", "xor"):
        text = refusal(algorithm=algorithm, message=msg, crc_signal="CHECKSUM", data_id=0x123)
        assert f'crc_algorithm = "{algorithm}" has no data ID' in text and "meaningless" in text
    text = refusal(algorithm="j1850", message=msg, crc_signal="CHECKSUM", data_id_list=[0] * 16)
    assert 'data_id_list is only for crc_algorithm = "autosar-p2"' in text
    text = refusal(algorithm="autosar-p5", message=msg, crc_signal="CHECKSUM", data_id_mode="both")
    assert 'data_id_mode is only for crc_algorithm = "autosar-p1"' in text
    text = refusal(algorithm="autosar-p2", message=msg, crc_signal="CHECKSUM", data_id=5)
    assert "takes data_id_list" in text and "not data_id" in text


def test_bad_data_id_list() -> None:
    msg = message("CRC : 0|8@1+ (1,0) [0|255]\nCounter : 8|4@1+ (1,0) [0|15]")
    text = refusal(algorithm="autosar-p2", message=msg, crc_signal="CRC", data_id_list=[1] * 15)
    assert "data_id_list has 15 entries; expected 16 integers 0..255" in text
    text = refusal(algorithm="autosar-p2", message=msg, crc_signal="CRC", data_id_list=[1] * 17)
    assert "has 17 entries" in text
    text = refusal(algorithm="autosar-p2", message=msg, crc_signal="CRC",
                   data_id_list=[1, 2, 3, 256] + [0] * 12)
    assert "data_id_list[3] = 256: expected an integer 0..255" in text
    text = refusal(algorithm="autosar-p2", message=msg, crc_signal="CRC",
                   data_id_list=[True] + [0] * 15)
    assert "data_id_list[0] = true" in text
    text = refusal(algorithm="autosar-p2", message=msg, crc_signal="CRC", data_id_list="0" * 16)
    assert "expected a list of 16 integers" in text
    text = refusal(algorithm="autosar-p2", message=msg, crc_signal="CRC")
    assert "data_id_list is missing" in text


def test_bad_data_id_and_data_id_mode() -> None:
    msg = message("CRC : 0|8@1+ (1,0) [0|255]\nCounter : 8|4@1+ (1,0) [0|15]")
    for algorithm in ("j1850", "autosar-p1"):
        text = refusal(algorithm=algorithm, message=msg, crc_signal="CRC", data_id=0x10000)
        assert f'crc_algorithm = "{algorithm}": data_id = 65536: expected an integer 0..65535' in text
        text = refusal(algorithm=algorithm, message=msg, crc_signal="CRC", data_id=True)
        assert "data_id = true" in text
    wide = message("CRC : 0|8@1+ (1,0) [0|255]\nCounter : 8|4@1+ (1,0) [0|15]",
                   frame_id=0x18FF0001, extended=True)
    text = refusal(algorithm="j1850", message=wide, crc_signal="CRC")
    assert "data_id (the frame ID, by default) = 419364865: expected an integer 0..65535" in text
    text = refusal(algorithm="autosar-p1", message=msg, crc_signal="CRC", data_id=1,
                   data_id_mode="high")
    assert "data_id_mode = \"high\": expected one of both, alt, low, nibble" in text
    text = refusal(algorithm="autosar-p1", message=msg, crc_signal="CRC", data_id=0x1123,
                   data_id_mode="nibble")
    assert '"nibble" carries 12 bits' in text and "0..4095" in text


def test_multiplexed_or_outside_crc() -> None:
    mux = dbc("""
BO_ 291 M: 8 ECU
 SG_ Page M : 0|8@1+ (1,0) [0|255] "" ECU
 SG_ CHECKSUM m1 : 63|8@0+ (1,0) [0|255] "" ECU
""").get_message_by_name("M")
    text = refusal(algorithm="toyota", message=mux, crc_signal="CHECKSUM")
    assert "is multiplexed" in text


def test_missing_package(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ("e2e", "e2e.p01", "e2e.p02", "e2e.p05"):
        monkeypatch.setitem(sys.modules, name, None)
    msg = message(P1_SIGNALS)
    for algorithm, extra in (("autosar-p1", {"data_id": 1}), ("autosar-p2", {"data_id_list": [0] * 16}),
                             ("autosar-p5", {"data_id": 1})):
        if algorithm == "autosar-p5":
            msg = message(P5_SIGNALS)
        text = refusal(algorithm=algorithm, message=msg, crc_signal="CRC", **extra)
        assert text == (f'[messages.SPEED]: crc_algorithm = "{algorithm}" needs the autosar-e2e '
                        "package: pip install 'smo-can[autosar]'")
    # the other families never import it
    make_checksum(algorithm="j1850", message=message("CRC : 0|8@1+ (1,0) [0|255]"),
                  crc_signal="CRC", where="[m]")
