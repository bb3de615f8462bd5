"""A fast path for messages whose signals are integers of one byte order (no multiplexing).

cantools builds a dict per decode and walks every signal per encode; on the per-tick path
that costs several microseconds a frame. For such messages this module reads the frame as
one integer (little-endian for Intel signals, big-endian for Motorola ones: the order
opendbc's Toyota, Honda and most OEM DBCs use) and extracts and packs each signal with
precomputed shifts and masks, with cantools' own rounding (Python ``round``). The tests
check it bit for bit against cantools over random values.
"""

from __future__ import annotations

from dataclasses import dataclass

from cantools.database.can import Message, Signal


@dataclass(frozen=True, slots=True)
class BitField:
    """One signal's bits in the frame's integer: value = raw * scale + offset."""

    start: int
    """Shift of the signal's least significant bit in the frame's integer."""
    mask: int
    sign_bit: int
    """0 for unsigned signals, else 1 << (length - 1)."""
    scale: float
    offset: float

    def extract(self, word: int) -> float:
        """Physical value of this field in the payload integer ``word``."""
        raw = (word >> self.start) & self.mask
        sign = self.sign_bit
        if sign and raw & sign:
            raw -= sign << 1
        return raw * self.scale + self.offset

    def insert(self, value: float) -> int:
        """The payload bits of a physical value (already within range)."""
        return (round((value - self.offset) / self.scale) & self.mask) << self.start


def _shift(signal: Signal, length: int) -> int:
    """The shift of a signal's least significant bit in the frame read as one integer of
    ``length`` bytes in the signal's byte order."""
    if signal.byte_order == "little_endian":
        return int(signal.start)
    # Motorola: the DBC start bit is the MSB, numbered bit 7..0 of byte 0, 15..8 of byte 1 ...
    msb_from_top = (signal.start // 8) * 8 + (7 - signal.start % 8)
    return 8 * length - msb_from_top - signal.length


def bit_field(signal: Signal, length: int) -> BitField:
    """The bits of an integer ``signal`` in a frame of ``length`` bytes read as one integer
    in the signal's own byte order (:attr:`IntegerLayout.byte_order`'s convention)."""
    return BitField(_shift(signal, length), (1 << signal.length) - 1,
                    1 << (signal.length - 1) if signal.is_signed else 0,
                    float(signal.scale), float(signal.offset))


class IntegerLayout:
    """Bit fields of a plain integer message of one byte order, by signal name."""

    def __init__(self, message: Message) -> None:
        self.length = message.length
        self.byte_order = ("big" if message.signals
                           and message.signals[0].byte_order == "big_endian" else "little")
        """How the frame is read as one integer (``int.from_bytes(data, byte_order)``)."""
        self.fields: dict[str, BitField] = {
            signal.name: bit_field(signal, message.length) for signal in message.signals}

    @staticmethod
    def supports(message: Message) -> bool:
        """True when every signal is an integer of one byte order inside the frame and the
        message is not multiplexed."""
        orders = {s.byte_order for s in message.signals}
        return (not message.is_multiplexed() and len(orders) <= 1
                and all(not s.is_float and s.scale != 0
                        and 0 <= _shift(s, message.length) <= 8 * message.length - s.length
                        for s in message.signals))

    def word(self, data: bytes | bytearray) -> int:
        """The frame as one integer in this layout's byte order."""
        return int.from_bytes(data, self.byte_order)  # type: ignore[arg-type]

    def pack_word(self, values: dict[str, float]) -> int:
        """The frame of physical values as one integer in :attr:`byte_order` (missing
        signals are 0)."""
        word = 0
        fields = self.fields
        for name, value in values.items():
            word |= fields[name].insert(value)
        return word

    def pack(self, values: dict[str, float]) -> bytearray:
        """Frame data from physical values (missing signals are 0)."""
        return bytearray(self.pack_word(values).to_bytes(
            self.length, self.byte_order))  # type: ignore[arg-type]
