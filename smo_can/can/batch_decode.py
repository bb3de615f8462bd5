"""The decoder's checks of a block of frames at once, per message, with numpy (offline replay).

A replay knows its frames ahead of the ticks. What a frame's checks and values depend on
alone (its checksum, its sender status, each signal's range and value) is worked out here
for a block of frames, one numpy pass per message: the same operations on the same float64
values as :meth:`InputDecoder.decode`'s fast path, so the same bits. What depends on the
frames before it stays per frame, in order, in :meth:`InputDecoder.apply`: the alive
counter's continuity and the end of a status fault. A frame any of whose checks fails, or
with a value marked absent, is left to :meth:`InputDecoder.decode` (None in the plan), which
counts and words the reject as ever: the counters, the cache and the estimates are those of
a replay frame by frame.

Messages on the fast path (plain integers of one byte order) of at most 8 bytes, without
composite roles, are batched; every other frame goes through ``decode``. Checksums: the
J1850, Toyota and XOR families are computed here, the others by their own ``valid``.

Pure: no bus, no loop, no clock.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from smo_can.can.checksums import J1850Checksum, ToyotaChecksum, XorChecksum
from smo_can.can.decoder import _NO_RAW, InputDecoder, _Handler
from smo_can.can.e2e import _J1850
from smo_can.can.layout import BitField

Entry = tuple[_Handler, int | None, tuple[float, ...]] | None
"""A frame's plan: (handler, alive counter or None, its roles' SI values) to hand to
:meth:`InputDecoder.apply`, or None: a frame for :meth:`InputDecoder.decode`."""

_TABLE = np.array(_J1850, dtype=np.uint8)
_WORD_BYTES = 8
_MAX_FIELD_BITS = 62
"""Longer fields stay on the frame-by-frame path (int64 arithmetic)."""


class Frame(Protocol):
    """What a block's frame needs (a python-can Message has it)."""

    arbitration_id: int
    is_extended_id: bool
    is_error_frame: bool
    is_remote_frame: bool
    is_fd: bool
    data: bytearray


@dataclass(frozen=True, slots=True)
class _Plan:
    """One batched message, worked out once."""

    handler: _Handler
    byte_order: str
    """">" or "<": how a frame, padded to 8 bytes, reads as one uint64."""
    usable: np.ndarray
    """The usable status values a float64 can equal (a usable int no float64 equals is
    never met, as in decode; empty without a status)."""


def _plan_of(handler: _Handler) -> _Plan:
    """The message's plan, made once: its byte order and its usable status values."""
    return _Plan(handler, ">" if handler.byte_order == "big" else "<",
                 np.array([u for u in sorted(handler.usable) if float(u) == u], dtype=np.float64))


def _fits(field: BitField | None) -> bool:
    return field is None or field.mask < (1 << _MAX_FIELD_BITS)


def _batchable(handler: _Handler) -> bool:
    """A fast-path message of at most 8 bytes whose fields fit int64, without composites."""
    if handler.layout is None or handler.fd or not 0 < handler.length <= _WORD_BYTES:
        return False
    fields = [handler.counter_field, handler.status_field,
              *(role.reverse for role in handler.fast_roles)]
    return (all(_fits(f) for f in fields)
            and all(not role.extra and role.mask < (1 << _MAX_FIELD_BITS)
                    for role in handler.fast_roles))


def _raw(words: np.ndarray, start: int, mask: int, sign: int) -> np.ndarray:
    """The signed raw values of a bit field (int64)."""
    raw = ((words >> np.uint64(start)) & np.uint64(mask)).astype(np.int64)
    if sign:
        raw = np.where(raw & sign, raw - (sign << 1), raw)
    return np.asarray(raw, dtype=np.int64)


def _physical(words: np.ndarray, field: BitField) -> np.ndarray:
    """:meth:`BitField.extract` of every word (float64, the same operations)."""
    raw = _raw(words, field.start, field.mask, field.sign_bit)
    return np.asarray(raw * field.scale + field.offset, dtype=np.float64)


def _checksums_ok(handler: _Handler, rows: np.ndarray, datas: list[bytearray]) -> np.ndarray:
    """Per frame: its checksum holds (all True without one)."""
    checksum = handler.checksum
    if checksum is None:
        return np.ones(len(rows), dtype=bool)
    if isinstance(checksum, J1850Checksum) and checksum.length == handler.length:
        crc = np.full(len(rows), checksum.seed, dtype=np.uint8)
        for column in range(handler.length):
            if column != checksum.checksum_byte:
                crc = _TABLE[crc ^ rows[:, column]]
        return _bools((crc ^ 0xFF) == rows[:, checksum.checksum_byte])
    if isinstance(checksum, ToyotaChecksum) and checksum.length == handler.length:
        total = checksum.base + rows.sum(axis=1, dtype=np.int64) - 2 * rows[:, -1].astype(np.int64)
        return _bools(total & 0xFF == 0)
    if isinstance(checksum, XorChecksum) and checksum.length == handler.length:
        return _bools(np.bitwise_xor.reduce(rows[:, :handler.length], axis=1) == 0)
    return np.fromiter((checksum.valid(d) for d in datas), dtype=bool, count=len(datas))


def _bools(values: np.ndarray) -> np.ndarray:
    """``values`` as a boolean array (for mypy's sake: numpy's comparisons are untyped)."""
    return np.asarray(values, dtype=bool)


class BatchDecoder:
    """Plans a block of frames for one :class:`InputDecoder` (see the module docstring)."""

    def __init__(self, decoder: InputDecoder) -> None:
        self._plans: dict[tuple[int, bool], _Plan] = {
            key: _plan_of(handler) for key, handler in decoder.handlers() if _batchable(handler)}

    def plan(self, frames: Sequence[Frame]) -> list[Entry]:
        """Per frame of ``frames``, in order: its :data:`Entry`."""
        entries: list[Entry] = [None] * len(frames)
        groups: dict[tuple[int, bool], list[int]] = {}
        plans = self._plans
        for position, message in enumerate(frames):
            key = (message.arbitration_id, message.is_extended_id)
            if key in plans and not (message.is_error_frame or message.is_remote_frame
                                     or message.is_fd):
                groups.setdefault(key, []).append(position)
        for key, positions in groups.items():
            self._plan_message(plans[key], frames, positions, entries)
        return entries

    @staticmethod
    @np.errstate(all="ignore")  # overflow to inf as silent as Python's (the range check sees it)
    def _plan_message(plan: _Plan, frames: Sequence[Frame], positions: list[int],
                      entries: list[Entry]) -> None:
        """The entries of one message's frames (a wrong length stays None: a DLC reject)."""
        handler = plan.handler
        length = handler.length
        positions = [p for p in positions if len(frames[p].data) == length]
        if not positions:
            return
        datas = [frames[p].data for p in positions]
        rows = np.frombuffer(b"".join(datas), dtype=np.uint8).reshape(len(positions), length)
        padded = np.zeros((len(positions), _WORD_BYTES), dtype=np.uint8)
        if plan.byte_order == "<":
            padded[:, :length] = rows
        else:
            padded[:, _WORD_BYTES - length:] = rows
        words = padded.view(f"{plan.byte_order}u8").ravel()
        clean = _checksums_ok(handler, rows, datas)
        status = handler.status_field
        if status is not None:
            clean &= np.isin(_physical(words, status), plan.usable)
        columns = []
        for role in handler.fast_roles:
            raw = _raw(words, role.start, role.mask, role.sign)
            physical = raw * role.dbc_scale + role.dbc_offset
            clean &= (role.low <= physical) & (physical <= role.high)
            if role.absent != _NO_RAW:
                clean &= raw != role.absent
            si = physical * role.scale + role.offset
            if role.reverse is not None:
                si = np.where(_physical(words, role.reverse) == role.reverse_value, -si, si)
            columns.append(si.tolist())
        counter = handler.counter_field  # (read unsigned, as decode reads it)
        counts: list[int | None] = ([None] * len(positions) if counter is None
                                    else _raw(words, counter.start, counter.mask, 0).tolist())
        for position, ok, count, found in zip(positions, clean.tolist(), counts,
                                              zip(*columns, strict=True), strict=True):
            if ok:
                entries[position] = (handler, count, found)
