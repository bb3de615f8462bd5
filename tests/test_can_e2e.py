"""CRC-8 SAE J1850 and alive-counter continuity."""

from smo_can.can.e2e import (
    CounterCheck,
    checksum_seed,
    checksum_with_seed,
    crc8_j1850,
    frame_checksum,
)


def test_crc8_sae_j1850_check_values() -> None:
    # AUTOSAR CRC library specification, Crc_CalculateCRC8 test vectors
    assert crc8_j1850(b"123456789") == 0x4B
    assert crc8_j1850(bytes([0x00, 0x00, 0x00, 0x00])) == 0x59
    assert crc8_j1850(bytes([0xF2, 0x01, 0x83])) == 0x37
    assert crc8_j1850(bytes([0x0F, 0xAA, 0x00, 0x55])) == 0x79


def test_frame_checksum_covers_data_id_and_skips_its_own_byte() -> None:
    payload = bytearray(range(8))
    expected = crc8_j1850(bytes([0x30, 0x01]) + bytes(payload[:7]))
    assert frame_checksum(0x130, payload, 7) == expected
    payload[7] = 0xAB  # the checksum byte itself does not count
    assert frame_checksum(0x130, payload, 7) == expected
    assert frame_checksum(0x131, payload, 7) != expected
    assert checksum_with_seed(checksum_seed(0x130), payload, 7) == expected
    middle = bytearray(range(8))
    assert checksum_with_seed(checksum_seed(5), middle, 3) == frame_checksum(5, middle, 3)


def test_counter_accepts_steps_within_the_tolerance_and_resynchronizes() -> None:
    check = CounterCheck(16, max_skips=2)
    assert check.accept(14)
    assert check.accept(15)
    assert check.accept(0)  # wraps
    assert check.accept(3)  # two frames missed: tolerated
    assert not check.accept(3)  # repeated: rejected
    assert check.accept(4)
    assert not check.accept(9)  # four missed: rejected, re-synchronized
    assert check.accept(10)
    check.reset()
    assert check.accept(7)
