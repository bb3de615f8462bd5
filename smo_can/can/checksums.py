"""Checksum families of CAN messages, chosen per message by ``crc_algorithm``.

Each family checks (:meth:`Checksum.valid`, the decoder's hot path) and writes
(:meth:`Checksum.fill`, encoders and test frames) the checksum of one message
of a DBC. :func:`make_checksum` validates the configuration and the DBC layout
the family needs once, at load time, so the hot path only computes.

- ``"j1850"`` (the default): CRC-8 SAE J1850 over the 16-bit data ID (low
  byte, then high byte) and every payload byte but the checksum byte, which is
  one whole byte anywhere in the frame (:mod:`smo_can.can.e2e`).
- ``"toyota"``: opendbc's Toyota checksum (``opendbc/car/toyota/toyotacan.py``,
  ``toyota_checksum``): the frame length plus each byte of the frame ID plus
  every byte but the last, modulo 256, in the last byte.
- ``"honda"``: opendbc's Honda checksum (``opendbc/car/honda/hondacan.py``,
  ``honda_checksum``): 8 minus the sum of the frame ID's nibbles and of every
  nibble of the frame but the checksum, plus 3 for a 29-bit frame, modulo 16, in
  the low nibble of the last byte.
- ``"hyundai-canfd"``: opendbc's Hyundai/Kia/Genesis CAN FD checksum
  (``opendbc/car/hyundai/hyundaicanfd.py``, ``hkg_can_fd_checksum``): CRC-16 XMODEM
  (polynomial 0x1021, start 0; ``binascii.crc_hqx``) over every byte after the first two,
  then the frame ID's low and high byte, XORed with a constant of the frame length (8, 16,
  24 and 32 bytes; none for another length), little-endian in bytes 0 and 1.
- ``"hyundai"``: opendbc's Hyundai/Kia/Genesis checksum of classic CAN frames, the one its
  safety checks (``opendbc/safety/modes/hyundai.h``, ``hyundai_compute_checksum``; the same in
  Python as ``checksum`` in ``opendbc/safety/tests/test_hyundai.py``). On WHL_SPD11 (frame
  0x386, the wheel speeds): the count of the frame's set bits but the top two of bytes 1, 3,
  5 and 7 (its alive counter's and its own), XOR 9, mod 16; its low two bits at the top of
  byte 5 and its high two at the top of byte 7 (the DBC's ``WHL_SPD_Checksum_LSB`` / ``_MSB``:
  ``crc`` names either). On any other frame: 16 minus the sum of every nibble but its own,
  mod 16, in one nibble (TCS13, frame 0x394, leaves byte 7 out of the sum, as opendbc does).
- ``"fca-giorgio"``: opendbc's FCA Giorgio checksum (Alfa Romeo Giulia and Stelvio;
  ``opendbc/car/chrysler/chryslercan.py``, ``fca_giorgio_checksum``): CRC-8 with the SAE
  J1850 polynomial (0x1D) from 0 over every byte but the last, XORed with a constant of the
  frame ID (0x10 for 0xDE, 0xF6 for 0x106, 0xF1 for 0x122, else 0x0A), in the last byte.
- ``"xor"``: opendbc's XOR checksum (VW PQ: Passat B6/B7, Golf 6, Jetta 6, ...;
  ``opendbc/car/volkswagen/mqbcan.py``, ``xor_checksum``, as opendbc/can/dbc.py picks it
  for ``vw_pq``): every byte but the checksum XORed together, in one whole byte anywhere.
- ``"autosar-p1"``, ``"autosar-p2"``, ``"autosar-p5"``: AUTOSAR E2E profiles 1,
  2 and 5 (AUTOSAR_FO_PRS_E2EProtocol, "Specification of E2E Profile 1/2/5")
  through the ``autosar-e2e`` package (import name ``e2e``, imported only when
  such a profile is configured). The CRC covers the whole frame.

Layouts the autosar-e2e package assumes (checked against the DBC signals):

- Profile 1: CRC-8 one whole byte at byte ``o``, the 4-bit counter
  (0..14; 15 never passes a check) in the low nibble of byte ``o + 1``; with
  ``data_id_mode = "nibble"`` the high nibble of byte ``o + 1`` carries bits
  8..11 of the data ID. Its CRC has the SAE J1850 polynomial (0x1D) but starts at
  0x00 without a final XOR (the package chains Crc_CalculateCRC8 from 0xFF with
  IsFirstCall = FALSE, then XORs with 0xFF; the PRS example CRC 0xCC agrees): it is
  not the ``"j1850"`` family (start 0xFF, final XOR 0xFF) even with the CRC at byte 0
  and the same data ID.
- Profile 2: CRC-8H2F at byte 0, the 4-bit counter (0..15) in the low nibble of
  byte 1; the data ID is the entry of ``data_id_list`` the counter selects.
- Profile 5: CRC-16 (CCITT-FALSE) little-endian in bytes ``o`` and ``o + 1``, the
  8-bit counter in byte ``o + 2`` (the package's ``offset`` is in bytes).

The package's ``*_check`` functions do not write to their argument (measured
in tests/test_checksums.py), but ``e2e_p01_check`` refuses a read-only buffer,
so a profile-1 check runs on a copy of the frame; the other profiles get an
immutable ``bytes`` (the frame itself when it is ``bytes``): a check never
changes the caller's frame.
"""

from __future__ import annotations

import re
from binascii import crc_hqx
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

from smo_can.can.e2e import checksum_seed, checksum_with_seed
from smo_can.errors import ConfigError, toml_literal

if TYPE_CHECKING:
    from cantools.database.can import Message, Signal

ALGORITHMS: tuple[str, ...] = ("j1850", "toyota", "honda", "hyundai", "hyundai-canfd",
                               "fca-giorgio", "xor", "autosar-p1", "autosar-p2", "autosar-p5")
"""The values of ``crc_algorithm``."""

CHECKSUM_NAME = re.compile(r"(?i)(checksum|chksum|crc|(^|_)sum$|^.*sum$)")
"""The names DBCs give checksum signals (CHECKSUM, CRC, CheckSum_TCS3, CR_VSM_ChkSum, ...)."""

DEFAULT_ALGORITHM = "j1850"
"""The algorithm of a message whose configuration names none (today's behaviour)."""

WITHOUT_DATA_ID: tuple[str, ...] = ("toyota", "honda", "hyundai", "hyundai-canfd", "fca-giorgio",
                                    "xor")
"""The families whose checksum covers no data ID (``data_id`` is refused for them)."""

DATA_ID_MODES: tuple[str, ...] = ("both", "alt", "low", "nibble")
"""The values of ``data_id_mode`` (AUTOSAR E2E Profile 1 only; default ``"both"``)."""


class Checksum(Protocol):
    """The checksum of one message: check a received frame, write an outgoing one."""

    @property
    def algorithm(self) -> str:
        """One of :data:`ALGORITHMS`."""
        ...

    def valid(self, data: bytes | bytearray) -> bool:
        """True when ``data`` (one whole frame) has the message's length and a correct
        checksum; never raises and never modifies ``data`` (the decoder's hot path)."""
        ...

    def fill(self, data: bytearray) -> None:
        """Write the checksum into ``data`` in place; the AUTOSAR profiles use the counter
        already in the frame as it is (they never increment it). ValueError when ``data``
        does not have the message's length."""
        ...


def _length_error(data: bytearray, length: int, algorithm: str) -> ValueError:
    return ValueError(f"{algorithm}: a frame of {len(data)} bytes; expected {length}")


@dataclass(frozen=True, slots=True, kw_only=True)
class J1850Checksum:
    """CRC-8 SAE J1850 over the data ID then the payload without the checksum byte
    (:mod:`smo_can.can.e2e`; AUTOSAR's Crc_CalculateCRC8)."""

    length: int
    """Frame length [bytes]."""
    checksum_byte: int
    """Index of the checksum byte."""
    data_id: int
    """16-bit data ID (the frame ID unless configured)."""
    seed: int
    """The CRC state after the data ID (:func:`smo_can.can.e2e.checksum_seed`)."""
    algorithm: str = field(default="j1850", init=False)

    def valid(self, data: bytes | bytearray) -> bool:
        checksum_byte = self.checksum_byte
        return len(data) == self.length and checksum_with_seed(
            self.seed, data, checksum_byte) == data[checksum_byte]

    def fill(self, data: bytearray) -> None:
        if len(data) != self.length:
            raise _length_error(data, self.length, self.algorithm)
        data[self.checksum_byte] = checksum_with_seed(self.seed, data, self.checksum_byte)


@dataclass(frozen=True, slots=True, kw_only=True)
class ToyotaChecksum:
    """opendbc's ``toyota_checksum`` (opendbc/car/toyota/toyotacan.py): (length + each
    byte of the frame ID + every byte but the last) mod 256, in the last byte."""

    length: int
    """Frame length [bytes]."""
    frame_id: int
    base: int
    """(length + the frame ID's bytes) mod 256, worked out once."""
    algorithm: str = field(default="toyota", init=False)

    def valid(self, data: bytes | bytearray) -> bool:
        # base + sum(data[:-1]) == data[-1] (mod 256), without slicing
        return len(data) == self.length and (self.base + sum(data) - 2 * data[-1]) & 0xFF == 0

    def fill(self, data: bytearray) -> None:
        if len(data) != self.length:
            raise _length_error(data, self.length, self.algorithm)
        data[-1] = (self.base + sum(data) - data[-1]) & 0xFF


_NIBBLE_SUMS = bytes((byte >> 4) + (byte & 0x0F) for byte in range(256))
"""A byte -> the sum of its two nibbles (a ``bytes.translate`` table)."""


@dataclass(frozen=True, slots=True, kw_only=True)
class HondaChecksum:
    """opendbc's ``honda_checksum`` (opendbc/car/honda/hondacan.py): (8 - the frame ID's
    nibbles - every nibble but the checksum's, + 3 for a 29-bit frame) mod 16, in the low
    nibble of the last byte. The 29-bit case follows the frame's extended flag
    (opendbc: ``address > 0x7FF``, the same for every real Honda frame)."""

    length: int
    """Frame length [bytes]."""
    frame_id: int
    extended: bool
    """True for a 29-bit frame ID (+3)."""
    base: int
    """(8 - the frame ID's nibbles, + 3 when extended) mod 16, worked out once."""
    algorithm: str = field(default="honda", init=False)

    def valid(self, data: bytes | bytearray) -> bool:
        # checksum == base - (nibbles but the checksum) (mod 16) <=> all nibbles == base
        return len(data) == self.length and (sum(data.translate(_NIBBLE_SUMS)) - self.base) & 0x0F == 0

    def fill(self, data: bytearray) -> None:
        if len(data) != self.length:
            raise _length_error(data, self.length, self.algorithm)
        others = sum(data.translate(_NIBBLE_SUMS)) - (data[-1] & 0x0F)
        data[-1] = (data[-1] & 0xF0) | ((self.base - others) & 0x0F)


HYUNDAI_BIT_COUNT_FRAME = 0x386
"""The frame (WHL_SPD11) whose ``"hyundai"`` checksum counts bits; the others sum nibbles."""
HYUNDAI_BIT_COUNT_PLACE = (46, 47, 62, 63)
"""Its checksum's frame bits (``8 * byte + bit``), least significant first."""
HYUNDAI_BIT_COUNT_COUNTER = (14, 15, 30, 31)
"""Its alive counter's frame bits, least significant first (opendbc's ``hyundai_get_counter``):
the low half at the top of byte 1, the high half at the top of byte 3."""
_HYUNDAI_BIT_COUNT_MASK = (1 << 64) - 1 - sum(
    1 << bit for bit in HYUNDAI_BIT_COUNT_COUNTER + HYUNDAI_BIT_COUNT_PLACE)
"""The bits it counts: all but the counter's and its own."""
HYUNDAI_CHECKED_FRAMES = (0x260, 0x386, 0x394, 0x421)
"""The frames whose ``"hyundai"`` checksum opendbc's safety checks (EMS16, WHL_SPD11, TCS13,
SCC12: ``hyundai_get_checksum``); it knows no other Hyundai classic CAN checksum (ESP12's,
SAS11's)."""
HYUNDAI_SKIPPED_BYTE: dict[int, int] = {0x394: 7}
"""A byte the nibble sum leaves out, by frame ID (opendbc: TCS13's byte 7)."""


@dataclass(frozen=True, slots=True, kw_only=True)
class HyundaiChecksum:
    """opendbc's ``hyundai_compute_checksum`` (opendbc/safety/modes/hyundai.h): on WHL_SPD11
    the frame's set bits but the counter's and its own, XOR 9, mod 16, split over the tops of
    bytes 5 and 7; on another frame (16 - the sum of the other nibbles) mod 16 in its nibble.
    """

    length: int
    """Frame length [bytes]."""
    frame_id: int
    nibble: int
    """The checksum's nibble, ``2 * byte`` (+1 for the high one); -1: WHL_SPD11's bit count."""
    skipped: int
    """The byte the nibble sum leaves out (:data:`HYUNDAI_SKIPPED_BYTE`); -1: none."""
    algorithm: str = field(default="hyundai", init=False)

    def _nibbles(self, data: bytes | bytearray) -> int:
        """The sum of the frame's nibbles the checksum covers, its own included."""
        total = sum(data.translate(_NIBBLE_SUMS))
        return total - _NIBBLE_SUMS[data[self.skipped]] if self.skipped >= 0 else total

    @staticmethod
    def _bit_count(data: bytes | bytearray) -> int:
        """WHL_SPD11's checksum of ``data``: its counted bits, XOR 9, mod 16."""
        return ((int.from_bytes(data, "little") & _HYUNDAI_BIT_COUNT_MASK).bit_count() ^ 9) & 0x0F

    def valid(self, data: bytes | bytearray) -> bool:
        if len(data) != self.length:
            return False
        if self.nibble < 0:
            return self._bit_count(data) == (data[7] >> 6) << 2 | data[5] >> 6
        # checksum == (16 - the others) mod 16 <=> all of them sum to 0 mod 16
        return self._nibbles(data) & 0x0F == 0

    def fill(self, data: bytearray) -> None:
        if len(data) != self.length:
            raise _length_error(data, self.length, self.algorithm)
        if self.nibble < 0:
            value = self._bit_count(data)
            data[5] = (data[5] & 0x3F) | (value & 0x03) << 6
            data[7] = (data[7] & 0x3F) | (value >> 2) << 6
            return
        byte, shift = self.nibble >> 1, 4 * (self.nibble & 1)
        data[byte] &= ~(0x0F << shift) & 0xFF
        data[byte] |= (-self._nibbles(data) & 0x0F) << shift


HYUNDAI_CANFD_XOR: dict[int, int] = {8: 0x5F29, 16: 0x041D, 24: 0x819D, 32: 0x9F5B}
"""The final XOR of ``hkg_can_fd_checksum`` by frame length [bytes] (0 for another)."""


@dataclass(frozen=True, slots=True, kw_only=True)
class HyundaiCanFdChecksum:
    """opendbc's ``hkg_can_fd_checksum`` (opendbc/car/hyundai/hyundaicanfd.py): CRC-16
    XMODEM over bytes 2.. then the frame ID's two low bytes, XOR a constant of the length,
    little-endian in bytes 0 and 1."""

    length: int
    """Frame length [bytes]."""
    frame_id: int
    address: bytes = field(repr=False)
    """The frame ID's low byte then its second byte, as the CRC ends on them."""
    final_xor: int
    """:data:`HYUNDAI_CANFD_XOR` of the length."""
    algorithm: str = field(default="hyundai-canfd", init=False)

    def _crc(self, data: bytes | bytearray) -> int:
        return crc_hqx(self.address, crc_hqx(memoryview(data)[2:], 0)) ^ self.final_xor

    def valid(self, data: bytes | bytearray) -> bool:
        return len(data) == self.length and self._crc(data) == data[0] | data[1] << 8

    def fill(self, data: bytearray) -> None:
        if len(data) != self.length:
            raise _length_error(data, self.length, self.algorithm)
        crc = self._crc(data)
        data[0], data[1] = crc & 0xFF, crc >> 8


FCA_GIORGIO_XOR: dict[int, int] = {0xDE: 0x10, 0x106: 0xF6, 0x122: 0xF1}
"""The final XOR of ``fca_giorgio_checksum`` by frame ID (0x0A for another)."""
FCA_GIORGIO_DEFAULT_XOR = 0x0A


@dataclass(frozen=True, slots=True, kw_only=True)
class FcaGiorgioChecksum:
    """opendbc's ``fca_giorgio_checksum`` (opendbc/car/chrysler/chryslercan.py): CRC-8,
    polynomial 0x1D from 0, over every byte but the last, XOR a constant of the frame ID,
    in the last byte."""

    length: int
    """Frame length [bytes]."""
    frame_id: int
    final_xor: int
    """:data:`FCA_GIORGIO_XOR` of the frame ID, XOR 0xFF (what
    :func:`~smo_can.can.e2e.checksum_with_seed` applies, undone)."""
    algorithm: str = field(default="fca-giorgio", init=False)

    def valid(self, data: bytes | bytearray) -> bool:
        last = self.length - 1
        return len(data) == self.length and (
            checksum_with_seed(0, data, last) ^ self.final_xor) == data[last]

    def fill(self, data: bytearray) -> None:
        if len(data) != self.length:
            raise _length_error(data, self.length, self.algorithm)
        last = self.length - 1
        data[last] = checksum_with_seed(0, data, last) ^ self.final_xor


@dataclass(frozen=True, slots=True, kw_only=True)
class XorChecksum:
    """opendbc's ``xor_checksum`` (opendbc/car/volkswagen/mqbcan.py; VW PQ): every byte but
    the checksum XORed together, from 0. A valid frame's bytes, the checksum's among them,
    XOR to 0: that is the check (one pass, no byte skipped)."""

    length: int
    """Frame length [bytes]."""
    checksum_byte: int
    """Index of the checksum byte."""
    algorithm: str = field(default="xor", init=False)

    def valid(self, data: bytes | bytearray) -> bool:
        if len(data) != self.length:
            return False
        total = 0
        for byte in data:
            total ^= byte
        return total == 0

    def fill(self, data: bytearray) -> None:
        if len(data) != self.length:
            raise _length_error(data, self.length, self.algorithm)
        data[self.checksum_byte] = 0
        total = 0
        for byte in data:
            total ^= byte
        data[self.checksum_byte] = total


@dataclass(frozen=True, slots=True, kw_only=True)
class AutosarP1Checksum:
    """AUTOSAR E2E Profile 1 (PRS E2E Protocol, Profile 1; autosar-e2e ``e2e.p01``): CRC-8
    (polynomial 0x1D, start 0x00, no final XOR) over the data ID per ``data_id_mode`` then
    the frame without the CRC, at byte ``offset``; the counter (0..14) in the low nibble of
    the next byte."""

    length: int
    """Frame length [bytes]."""
    offset: int
    """Byte of the CRC (the E2E header's offset, in bytes)."""
    data_id: int
    data_id_mode: str
    """One of :data:`DATA_ID_MODES`."""
    mode: int = field(repr=False)
    """``data_id_mode`` as the package's E2E_P01_DATAID_* constant."""
    check: Callable[..., bool] = field(repr=False, compare=False)
    protect: Callable[..., None] = field(repr=False, compare=False)
    algorithm: str = field(default="autosar-p1", init=False)

    def valid(self, data: bytes | bytearray) -> bool:
        # e2e_p01_check refuses a read-only buffer: it gets a copy, never the caller's frame
        return len(data) == self.length and self.check(
            bytearray(data), self.data_id, data_id_mode=self.mode, offset=self.offset)

    def fill(self, data: bytearray) -> None:
        if len(data) != self.length:
            raise _length_error(data, self.length, self.algorithm)
        if data[self.offset + 1] & 0x0F == 0x0F:
            raise ValueError("autosar-p1: counter 15 in the frame; Profile 1 counts 0..14")
        self.protect(data, self.data_id, data_id_mode=self.mode, offset=self.offset,
                     increment_counter=False)


@dataclass(frozen=True, slots=True, kw_only=True)
class AutosarP2Checksum:
    """AUTOSAR E2E Profile 2 (PRS E2E Protocol, Profile 2; autosar-e2e ``e2e.p02``):
    CRC-8H2F at byte 0 over bytes 1.. then ``data_id_list[counter]``, the counter in the
    low nibble of byte 1 (VW MQB's checksum, opendbc ``volkswagen_mqb_meb_checksum``)."""

    length: int
    """Frame length [bytes]."""
    data_id_list: tuple[int, ...]
    """The 16 data IDs, one per counter value 0..15."""
    data_ids: bytes = field(repr=False)
    """``data_id_list`` as the package takes it."""
    check: Callable[..., bool] = field(repr=False, compare=False)
    protect: Callable[..., None] = field(repr=False, compare=False)
    algorithm: str = field(default="autosar-p2", init=False)

    def valid(self, data: bytes | bytearray) -> bool:
        # bytes(frame) is the frame itself when it is bytes, else an immutable copy
        return len(data) == self.length and self.check(bytes(data), self.data_ids)

    def fill(self, data: bytearray) -> None:
        if len(data) != self.length:
            raise _length_error(data, self.length, self.algorithm)
        self.protect(data, self.data_ids, increment_counter=False)


@dataclass(frozen=True, slots=True, kw_only=True)
class AutosarP5Checksum:
    """AUTOSAR E2E Profile 5 (PRS E2E Protocol, Profile 5; autosar-e2e ``e2e.p05``): CRC-16
    CCITT-FALSE, little-endian in bytes ``offset`` and ``offset + 1``, over the frame without
    them then the data ID (low byte, high byte); the 8-bit counter in byte ``offset + 2``."""

    length: int
    """Frame length [bytes]."""
    offset: int
    """First byte of the CRC (the E2E header's offset, in bytes)."""
    data_id: int
    check: Callable[..., bool] = field(repr=False, compare=False)
    protect: Callable[..., None] = field(repr=False, compare=False)
    algorithm: str = field(default="autosar-p5", init=False)

    def valid(self, data: bytes | bytearray) -> bool:
        return len(data) == self.length and self.check(bytes(data), self.data_id, offset=self.offset)

    def fill(self, data: bytearray) -> None:
        if len(data) != self.length:
            raise _length_error(data, self.length, self.algorithm)
        self.protect(data, self.data_id, offset=self.offset, increment_counter=False)


# ----------------------------------------------------------------------------- layout


def signal_bits(signal: Signal) -> tuple[int, ...]:
    """The frame bits of a signal, least significant first, as ``8 * byte + bit`` (bit 0
    the byte's least significant bit); DBC start bits: Intel LSB, Motorola MSB."""
    start, length = int(signal.start), int(signal.length)
    if signal.byte_order == "little_endian":
        return tuple(range(start, start + length))
    bits = []
    position = start
    for _ in range(length):
        bits.append(position)
        position = position + 15 if position % 8 == 0 else position - 1
    return tuple(reversed(bits))


def _byte(k: int) -> tuple[int, ...]:
    return tuple(range(8 * k, 8 * k + 8))


def _low_nibble(k: int) -> tuple[int, ...]:
    return tuple(range(8 * k, 8 * k + 4))


def _high_nibble(k: int) -> tuple[int, ...]:
    return tuple(range(8 * k + 4, 8 * k + 8))


def _little_endian_16(k: int) -> tuple[int, ...]:
    return tuple(range(8 * k, 8 * k + 16))


def _place(signal: Signal) -> str:
    """Where a signal is, in words ("byte 3", "the low nibble of byte 7", ...)."""
    bits = signal_bits(signal)
    low = min(bits) // 8
    if bits == _byte(low):
        return f"byte {low}"
    if bits == _low_nibble(low):
        return f"the low nibble of byte {low}"
    if bits == _high_nibble(low):
        return f"the high nibble of byte {low}"
    if bits == _little_endian_16(low):
        return f"bytes {low}, {low + 1} (16 bits little-endian)"
    if bits == _byte(low + 1) + _byte(low):
        return f"bytes {low}, {low + 1} (16 bits big-endian)"
    order = "@1, little-endian" if signal.byte_order == "little_endian" else "@0, big-endian"
    return f"{signal.length} bits from DBC start bit {signal.start} ({order})"


def _quoted(algorithm: str) -> str:
    return f'crc_algorithm = "{algorithm}"'


def _signal(message: Message, name: object, where: str, what: str) -> Signal:
    names = [s.name for s in message.signals]
    if not isinstance(name, str) or name not in names:
        raise ConfigError(f"{where}: no {what} signal {name!r} in message {message.name}; "
                          f"it has: {', '.join(names)}")
    return message.get_signal_by_name(name)


def _inside(message: Message, signal: Signal, where: str, algorithm: str, what: str) -> None:
    if max(signal_bits(signal)) >= 8 * int(message.length) or min(signal_bits(signal)) < 0:
        raise ConfigError(f"{where}: {_quoted(algorithm)}: {what} signal {signal.name} "
                          f"({_place(signal)}) lies outside the {message.length}-byte frame")
    if signal.multiplexer_ids:
        raise ConfigError(f"{where}: {_quoted(algorithm)}: {what} signal {signal.name} is "
                          "multiplexed; it must be in every frame")


def _check_place(signal: Signal, expected: tuple[int, ...], needed: str, where: str,
                 algorithm: str, what: str) -> None:
    if signal_bits(signal) != expected:
        raise ConfigError(f"{where}: {_quoted(algorithm)}: {what} signal {signal.name} is at "
                          f"{_place(signal)}; {algorithm} needs it {needed}")


def _no_overlap(message: Message, bits: tuple[int, ...], allowed: set[str], where: str,
                algorithm: str, what: str) -> None:
    wanted = set(bits)
    for other in message.signals:
        if other.name not in allowed and wanted & set(signal_bits(other)):
            raise ConfigError(f"{where}: {_quoted(algorithm)}: signal {other.name} "
                              f"({_place(other)}) overlaps the {what}")


def _counter(message: Message, counter_signal: str | None, expected: tuple[int, ...],
             needed: str, where: str, algorithm: str) -> str:
    """The counter signal at ``expected`` (the named one, else the one found there)."""
    if counter_signal is not None:
        signal = _signal(message, counter_signal, where, "counter")
        _inside(message, signal, where, algorithm, "counter")
        _check_place(signal, expected, needed, where, algorithm, "counter")
        return signal.name
    for signal in message.signals:
        if signal_bits(signal) == expected and not signal.multiplexer_ids:
            return str(signal.name)
    raise ConfigError(f"{where}: {_quoted(algorithm)}: message {message.name} has no counter "
                      f"signal {needed}; {algorithm} needs its counter there")


# ----------------------------------------------------------------------------- values


def _data_id(data_id: object, default: int, where: str, algorithm: str, bits: int = 16) -> int:
    value = default if data_id is None else data_id
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 1 << bits:
        given = "" if data_id is not None else " (the frame ID, by default)"
        raise ConfigError(f"{where}: {_quoted(algorithm)}: data_id{given} = {toml_literal(value)}: expected "
                          f"an integer 0..{(1 << bits) - 1}")
    return value


def _data_id_list(values: object, where: str) -> tuple[int, ...]:
    head = f"{where}: {_quoted('autosar-p2')}: data_id_list"
    if values is None:
        raise ConfigError(f"{head} is missing; expected 16 integers 0..255 (the data ID of "
                          "each counter value 0..15)")
    if isinstance(values, str | bytes) or not isinstance(values, Sequence):
        raise ConfigError(f"{head} = {toml_literal(values)}: expected a list of 16 integers 0..255")
    if len(values) != 16:
        raise ConfigError(f"{head} has {len(values)} entries; expected 16 integers 0..255 "
                          "(one data ID per counter value 0..15)")
    for index, value in enumerate(values):
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 0xFF:
            raise ConfigError(f"{head}[{index}] = {toml_literal(value)}: expected an integer 0..255")
    return tuple(values)


def _refuse_options(algorithm: str, data_id: object, data_id_list: object,
                    data_id_mode: object, where: str) -> None:
    if data_id is not None and algorithm in WITHOUT_DATA_ID:
        raise ConfigError(f"{where}: {_quoted(algorithm)} has no data ID: data_id = {toml_literal(data_id)} "
                          "is meaningless here; remove it")
    if data_id is not None and algorithm == "autosar-p2":
        raise ConfigError(f"{where}: {_quoted(algorithm)} takes data_id_list (16 data IDs, one "
                          "per counter value), not data_id")
    if data_id_list is not None and algorithm != "autosar-p2":
        raise ConfigError(f"{where}: data_id_list is only for {_quoted('autosar-p2')}, not "
                          f"{_quoted(algorithm)}")
    if data_id_mode is not None and algorithm != "autosar-p1":
        raise ConfigError(f"{where}: data_id_mode is only for {_quoted('autosar-p1')}, not "
                          f"{_quoted(algorithm)}")


def _import_profile(algorithm: str, where: str) -> tuple[Callable[..., bool], Callable[..., None],
                                                          dict[str, int]]:
    """(check, protect, data ID modes) of a profile from the autosar-e2e package."""
    try:
        if algorithm == "autosar-p1":
            from e2e import p01
            modes = {"both": p01.E2E_P01_DATAID_BOTH, "alt": p01.E2E_P01_DATAID_ALT,
                     "low": p01.E2E_P01_DATAID_LOW, "nibble": p01.E2E_P01_DATAID_NIBBLE}
            return p01.e2e_p01_check, p01.e2e_p01_protect, modes
        if algorithm == "autosar-p2":
            from e2e import p02
            return p02.e2e_p02_check, p02.e2e_p02_protect, {}
        from e2e import p05
        return p05.e2e_p05_check, p05.e2e_p05_protect, {}
    except ImportError:
        raise ConfigError(f"{where}: {_quoted(algorithm)} needs the autosar-e2e package: "
                          "pip install 'smo-can[autosar]'") from None


# ----------------------------------------------------------------------------- families


def _j1850(message: Message, crc: Signal, data_id: object, where: str) -> Checksum:
    algorithm = "j1850"
    bits = signal_bits(crc)
    if crc.length != 8 or bits != _byte(min(bits) // 8) or max(bits) >= 8 * message.length:
        raise ConfigError(f"{where}: {_quoted(algorithm)}: CRC signal {crc.name} must be one "
                          f"whole byte of the {message.length}-byte frame; it is at {_place(crc)}")
    value = _data_id(data_id, int(message.frame_id), where, algorithm)
    return J1850Checksum(length=int(message.length), checksum_byte=min(bits) // 8,
                         data_id=value, seed=checksum_seed(value))


def _toyota(message: Message, crc: Signal, where: str) -> Checksum:
    last = int(message.length) - 1
    _check_place(crc, _byte(last), f"one whole byte in the last byte (byte {last})", where,
                 "toyota", "CRC")
    _no_overlap(message, _byte(last), {crc.name}, where, "toyota", f"checksum (byte {last})")
    frame_id = int(message.frame_id)
    base = int(message.length)
    address = frame_id
    while address:
        base += address & 0xFF
        address >>= 8
    return ToyotaChecksum(length=last + 1, frame_id=frame_id, base=base & 0xFF)


def _honda(message: Message, crc: Signal, where: str) -> Checksum:
    last = int(message.length) - 1
    _check_place(crc, _low_nibble(last), f"4 bits in the low nibble of the last byte (byte {last})",
                 where, "honda", "CRC")
    _no_overlap(message, _low_nibble(last), {crc.name}, where, "honda",
                f"checksum (the low nibble of byte {last})")
    frame_id = int(message.frame_id)
    extended = bool(message.is_extended_frame)
    base = 8
    address = frame_id
    while address:
        base -= address & 0x0F
        address >>= 4
    if extended:
        base += 3
    return HondaChecksum(length=last + 1, frame_id=frame_id, extended=extended, base=base & 0x0F)


def _hyundai(message: Message, crc: Signal, where: str) -> Checksum:
    algorithm = "hyundai"
    frame_id, length = int(message.frame_id), int(message.length)
    bits = signal_bits(crc)
    if frame_id == HYUNDAI_BIT_COUNT_FRAME:
        place = HYUNDAI_BIT_COUNT_PLACE
        if length != 8 or bits not in (place[:2], place[2:]):
            raise ConfigError(
                f"{where}: {_quoted(algorithm)}: CRC signal {crc.name} is at {_place(crc)} of "
                f"the {length}-byte frame; on frame 0x{frame_id:X} (WHL_SPD11) {algorithm} needs "
                "an 8-byte frame and the checksum's halves at the top 2 bits of bytes 5 and 7")
        halves = {s.name for s in message.signals if set(signal_bits(s)) <= set(place)}
        _no_overlap(message, place, halves, where, algorithm,
                    "checksum (the top 2 bits of bytes 5 and 7)")
        return HyundaiChecksum(length=length, frame_id=frame_id, nibble=-1, skipped=-1)
    low = min(bits) // 8
    skipped = HYUNDAI_SKIPPED_BYTE.get(frame_id, -1)
    if bits not in (_low_nibble(low), _high_nibble(low)) or low == skipped:
        raise ConfigError(f"{where}: {_quoted(algorithm)}: CRC signal {crc.name} is at "
                          f"{_place(crc)}; {algorithm} needs it 4 bits in one nibble of a byte"
                          + (f" other than byte {skipped}" if skipped >= 0 else ""))
    _no_overlap(message, bits, {crc.name}, where, algorithm, f"checksum ({_place(crc)})")
    return HyundaiChecksum(length=length, frame_id=frame_id,
                           nibble=2 * low + (bits == _high_nibble(low)), skipped=skipped)


def _hyundai_canfd(message: Message, crc: Signal, where: str) -> Checksum:
    algorithm = "hyundai-canfd"
    _check_place(crc, _little_endian_16(0), "16 bits little-endian in bytes 0, 1", where,
                 algorithm, "CRC")
    _no_overlap(message, _little_endian_16(0), {crc.name}, where, algorithm,
                "checksum (bytes 0, 1)")
    frame_id = int(message.frame_id)
    length = int(message.length)
    return HyundaiCanFdChecksum(length=length, frame_id=frame_id,
                                address=bytes((frame_id & 0xFF, frame_id >> 8 & 0xFF)),
                                final_xor=HYUNDAI_CANFD_XOR.get(length, 0))


def _fca_giorgio(message: Message, crc: Signal, where: str) -> Checksum:
    algorithm = "fca-giorgio"
    last = int(message.length) - 1
    _check_place(crc, _byte(last), f"one whole byte in the last byte (byte {last})", where,
                 algorithm, "CRC")
    _no_overlap(message, _byte(last), {crc.name}, where, algorithm, f"checksum (byte {last})")
    frame_id = int(message.frame_id)
    return FcaGiorgioChecksum(length=last + 1, frame_id=frame_id, final_xor=0xFF ^ FCA_GIORGIO_XOR.get(
        frame_id, FCA_GIORGIO_DEFAULT_XOR))


def _xor(message: Message, crc: Signal, where: str) -> Checksum:
    bits = signal_bits(crc)
    byte = min(bits) // 8
    _check_place(crc, _byte(byte), "one whole byte", where, "xor", "CRC")
    _no_overlap(message, _byte(byte), {crc.name}, where, "xor", f"checksum (byte {byte})")
    return XorChecksum(length=int(message.length), checksum_byte=byte)


def _autosar_p1(message: Message, crc: Signal, counter_signal: str | None, data_id: object,
                data_id_mode: object, where: str) -> Checksum:
    algorithm = "autosar-p1"
    length = int(message.length)
    bits = signal_bits(crc)
    offset = min(bits) // 8
    if bits != _byte(offset):
        raise ConfigError(f"{where}: {_quoted(algorithm)}: CRC signal {crc.name} is at "
                          f"{_place(crc)}; {algorithm} needs it one whole byte at byte o, its "
                          "4-bit counter in the low nibble of byte o + 1")
    if offset + 1 >= length:
        raise ConfigError(f"{where}: {_quoted(algorithm)}: CRC signal {crc.name} is at "
                          f"{_place(crc)}, the last byte; {algorithm} needs its 4-bit counter "
                          "in the low nibble of the byte after the CRC")
    mode = "both" if data_id_mode is None else data_id_mode
    if mode not in DATA_ID_MODES:
        raise ConfigError(f"{where}: {_quoted(algorithm)}: data_id_mode = {toml_literal(mode)}: expected one "
                          f"of {', '.join(DATA_ID_MODES)}")
    needed = f"in the low nibble of byte {offset + 1} (the CRC is at byte {offset})"
    counter = _counter(message, counter_signal, _low_nibble(offset + 1), needed, where, algorithm)
    header = _byte(offset) + _low_nibble(offset + 1)
    allowed = {crc.name, counter}
    if mode == "nibble":  # the high nibble of the counter's byte carries data ID bits 8..11
        nibble = _high_nibble(offset + 1)
        allowed |= {s.name for s in message.signals if signal_bits(s) == nibble}
        header += nibble
    _no_overlap(message, header, allowed, where, algorithm,
                f"E2E header (bytes {offset}, {offset + 1})")
    value = _data_id(data_id, int(message.frame_id), where, algorithm)
    if mode == "nibble" and value > 0x0FFF:
        raise ConfigError(f"{where}: {_quoted(algorithm)}: data_id = {toml_literal(value)}: data_id_mode = "
                          '"nibble" carries 12 bits of the data ID; expected 0..4095')
    check, protect, modes = _import_profile(algorithm, where)
    return AutosarP1Checksum(length=length, offset=offset, data_id=value, data_id_mode=str(mode),
                             mode=modes[str(mode)], check=check, protect=protect)


def _autosar_p2(message: Message, crc: Signal, counter_signal: str | None,
                data_id_list: object, where: str) -> Checksum:
    algorithm = "autosar-p2"
    length = int(message.length)
    if length < 2:
        raise ConfigError(f"{where}: {_quoted(algorithm)}: message {message.name} has "
                          f"{length} byte(s); {algorithm} needs its CRC at byte 0 and its "
                          "counter in byte 1")
    _check_place(crc, _byte(0), "one whole byte at byte 0 (its counter in the low nibble of "
                 "byte 1)", where, algorithm, "CRC")
    counter = _counter(message, counter_signal, _low_nibble(1), "in the low nibble of byte 1",
                       where, algorithm)
    _no_overlap(message, _byte(0) + _low_nibble(1), {crc.name, counter}, where, algorithm,
                "E2E header (byte 0, the low nibble of byte 1)")
    values = _data_id_list(data_id_list, where)
    check, protect, _ = _import_profile(algorithm, where)
    return AutosarP2Checksum(length=length, data_id_list=values, data_ids=bytes(values),
                             check=check, protect=protect)


def _autosar_p5(message: Message, crc: Signal, counter_signal: str | None, data_id: object,
                where: str) -> Checksum:
    algorithm = "autosar-p5"
    length = int(message.length)
    bits = signal_bits(crc)
    offset = min(bits) // 8
    if bits != _little_endian_16(offset):
        raise ConfigError(f"{where}: {_quoted(algorithm)}: CRC signal {crc.name} is at "
                          f"{_place(crc)}; {algorithm} needs it 16 bits little-endian in bytes "
                          "o, o + 1 (Intel, @1), its 8-bit counter in byte o + 2")
    if offset + 2 >= length:
        raise ConfigError(f"{where}: {_quoted(algorithm)}: CRC signal {crc.name} is at "
                          f"{_place(crc)}; {algorithm} needs its 8-bit counter in the byte "
                          f"after the CRC (byte {offset + 2} of a {length}-byte frame)")
    needed = f"one whole byte at byte {offset + 2} (the CRC is at bytes {offset}, {offset + 1})"
    counter = _counter(message, counter_signal, _byte(offset + 2), needed, where, algorithm)
    _no_overlap(message, _little_endian_16(offset) + _byte(offset + 2), {crc.name, counter},
                where, algorithm, f"E2E header (bytes {offset}..{offset + 2})")
    value = _data_id(data_id, int(message.frame_id), where, algorithm)
    check, protect, _ = _import_profile(algorithm, where)
    return AutosarP5Checksum(length=length, offset=offset, data_id=value, check=check,
                             protect=protect)


def make_checksum(
    *,
    algorithm: str,
    message: Message,
    crc_signal: str,
    data_id: int | None = None,
    data_id_list: Sequence[int] | None = None,
    data_id_mode: str | None = None,
    counter_signal: str | None = None,
    where: str,
) -> Checksum:
    """The checksum of ``message`` by ``algorithm`` (one of :data:`ALGORITHMS`), its CRC
    in ``crc_signal``; ConfigError naming ``where`` (e.g. "[messages.SPEED]") when the
    algorithm, the options or the DBC layout do not fit.

    ``data_id``: 16-bit, for j1850, autosar-p1 and autosar-p5 (default: the frame ID);
    ``data_id_list``: 16 integers 0..255, autosar-p2 only (required);
    ``data_id_mode``: "both" (default), "alt", "low" or "nibble", autosar-p1 only;
    ``counter_signal``: the AUTOSAR profiles' counter, checked to be where the profile
    needs it (default: the signal found there; none there is an error); the other
    families do not cover a counter and ignore it.
    The frame ID, its 29-bit flag and the length are the message's.
    """
    if not isinstance(algorithm, str) or algorithm not in ALGORITHMS:
        raise ConfigError(f"{where}: crc_algorithm = {toml_literal(algorithm)}: expected one of "
                          f"{', '.join(ALGORITHMS)}")
    _refuse_options(algorithm, data_id, data_id_list, data_id_mode, where)
    crc = _signal(message, crc_signal, where, "CRC")
    if algorithm == "j1850":  # exactly today's rule: one whole byte anywhere
        return _j1850(message, crc, data_id, where)
    _inside(message, crc, where, algorithm, "CRC")
    if algorithm == "toyota":
        return _toyota(message, crc, where)
    if algorithm == "honda":
        return _honda(message, crc, where)
    if algorithm == "hyundai":
        return _hyundai(message, crc, where)
    if algorithm == "hyundai-canfd":
        return _hyundai_canfd(message, crc, where)
    if algorithm == "fca-giorgio":
        return _fca_giorgio(message, crc, where)
    if algorithm == "xor":
        return _xor(message, crc, where)
    if algorithm == "autosar-p1":
        return _autosar_p1(message, crc, counter_signal, data_id, data_id_mode, where)
    if algorithm == "autosar-p2":
        return _autosar_p2(message, crc, counter_signal, data_id_list, where)
    return _autosar_p5(message, crc, counter_signal, data_id, where)
