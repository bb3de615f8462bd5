"""A fast path for messages whose signals are all little-endian integers (no multiplexing).

cantools builds a dict per decode and walks every signal per encode; on the
per-tick path that costs several microseconds a frame. For such messages this
module extracts and packs the signals with one big integer and precomputed
shifts and masks, with cantools' own rounding (Python ``round``). The tests
check it bit-for-bit against cantools over random values.
"""

from __future__ import annotations

from dataclasses import dataclass

from cantools.database.can import Message


@dataclass(frozen=True, slots=True)
class BitField:
    """One signal's bits: value = raw * scale + offset."""

    start: int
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


class LittleEndianLayout:
    """Bit fields of a plain little-endian integer message, by signal name."""

    def __init__(self, message: Message) -> None:
        self.length = message.length
        self.fields: dict[str, BitField] = {}
        for signal in message.signals:
            self.fields[signal.name] = BitField(
                signal.start, (1 << signal.length) - 1,
                1 << (signal.length - 1) if signal.is_signed else 0,
                float(signal.scale), float(signal.offset),
            )

    @staticmethod
    def supports(message: Message) -> bool:
        """True when every signal is a little-endian integer and the message is not multiplexed."""
        return not message.is_multiplexed() and all(
            s.byte_order == "little_endian" and not s.is_float and s.scale != 0
            for s in message.signals
        )

    def pack(self, values: dict[str, float]) -> bytearray:
        """Frame data from physical values (missing signals are 0)."""
        word = 0
        fields = self.fields
        for name, value in values.items():
            word |= fields[name].insert(value)
        return bytearray(word.to_bytes(self.length, "little"))
