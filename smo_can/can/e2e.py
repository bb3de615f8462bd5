"""End-to-end protection: CRC-8 SAE J1850 and alive-counter continuity.

CRC-8 SAE J1850 (as AUTOSAR's Crc_CalculateCRC8): polynomial 0x1D, initial
value 0xFF, final XOR 0xFF, no reflection; check value 0x4B for b"123456789".
A frame's checksum covers its 16-bit data ID (low byte, then high byte)
followed by every payload byte except the checksum byte itself.
"""

from __future__ import annotations


def _table(polynomial: int) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ polynomial) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_J1850 = _table(0x1D)


def crc8_j1850(data: bytes | bytearray, initial: int = 0xFF) -> int:
    """CRC-8 SAE J1850 of ``data`` (final XOR 0xFF applied)."""
    crc = initial
    table = _J1850
    for byte in data:
        crc = table[crc ^ byte]
    return crc ^ 0xFF


def frame_checksum(data_id: int, payload: bytes | bytearray, checksum_byte: int) -> int:
    """The checksum of a frame: CRC over the data ID and the payload without its CRC byte."""
    crc = 0xFF
    table = _J1850
    crc = table[crc ^ (data_id & 0xFF)]
    crc = table[crc ^ ((data_id >> 8) & 0xFF)]
    for index, byte in enumerate(payload):
        if index != checksum_byte:
            crc = table[crc ^ byte]
    return crc ^ 0xFF


def checksum_seed(data_id: int) -> int:
    """The CRC state after the data ID bytes (precomputed once per message)."""
    table = _J1850
    crc = table[0xFF ^ (data_id & 0xFF)]
    return table[crc ^ ((data_id >> 8) & 0xFF)]


def checksum_with_seed(seed: int, payload: bytes | bytearray, checksum_byte: int) -> int:
    """:func:`frame_checksum` from a :func:`checksum_seed` (the hot path)."""
    crc = seed
    table = _J1850
    for byte in payload[:checksum_byte]:
        crc = table[crc ^ byte]
    for byte in payload[checksum_byte + 1:]:
        crc = table[crc ^ byte]
    return crc ^ 0xFF


class CounterCheck:
    """Alive-counter continuity with a tolerance of missed frames (like opendbc's CANParser).

    ``accept(value)`` is True when the counter advanced by 1 to ``1 + max_skips``
    (modulo its range). A repeated counter or a larger jump is rejected and the
    check re-synchronizes on the new value, so the following frame is accepted.
    """

    __slots__ = ("_last", "_max_skips", "_modulo")

    def __init__(self, modulo: int, max_skips: int) -> None:
        self._modulo = modulo
        self._max_skips = max_skips
        self._last: int | None = None

    def reset(self) -> None:
        """Forget the last counter (the next frame is accepted)."""
        self._last = None

    def accept(self, value: int) -> bool:
        """Check a received counter value and remember it."""
        last = self._last
        self._last = value
        if last is None:
            return True
        step = (value - last) % self._modulo
        return 1 <= step <= 1 + self._max_skips
