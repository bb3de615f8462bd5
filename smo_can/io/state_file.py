"""The state file: an estimator's :class:`LearnedState` as a small JSON file, written atomically.

What ``smo-can run --state FILE`` keeps across restarts; read back with every check of
:func:`load_state_file` (format, version, estimator, vehicle, age, values in bounds).
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from smo_can.estimation.state import (
    STATE_VERSION,
    LearnedState,
    StateFileMissing,
    StateRejected,
    check_identity,
    check_values,
    finite_number,
    normalized_values,
)

STATE_FORMAT = "smo-can estimator state"
"""The state file's ``format`` value."""

DEFAULT_MAX_AGE = 7 * 86400.0
"""A state file saved longer ago than this [s] is stale (tires, load, season change)."""

CLOCK_TOLERANCE = 3600.0
"""A state file saved up to this long [s] in the future (a clock set back) is still taken."""

MAXIMUM_FILE_SIZE = 65536
"""A state file is a few hundred bytes; anything above this [bytes] is not one."""


def state_file_text(state: LearnedState, saved_at: float) -> str:
    """The state file's JSON text: ``saved_at`` is the Unix time [s] of writing."""
    stamp = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(saved_at))
    document = {
        "format": STATE_FORMAT,
        "version": state.version,
        "estimator": state.estimator,
        "vehicle": state.vehicle_name,
        "vehicle_fingerprint": state.vehicle,
        "tuning_fingerprint": state.tuning,
        "saved_at": saved_at,
        "saved_at_utc": stamp,
        "learned": state.as_dict(),
    }
    return json.dumps(document, indent=2, allow_nan=False) + "\n"


def write_state_file(path: str | Path, state: LearnedState, saved_at: float, *,
                     durable: bool = False) -> None:
    """Write the state atomically: a temporary file beside ``path``, then ``os.replace``.

    A reader sees the old file or the new one, never a part. ``durable`` also fsyncs the
    file and its directory (at stop); without it a power cut may lose the last write or
    two, which the next start takes as an older or unreadable state, never as a wrong one.
    Raises OSError (or ValueError on a non-finite value) and leaves the old file in place.
    """
    text = state_file_text(state, saved_at).encode("utf-8")
    target = os.fspath(path)
    temporary = f"{target}.tmp"
    descriptor = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_CLOEXEC, 0o600)
    try:
        try:
            view = memoryview(text)
            while view:
                view = view[os.write(descriptor, view):]
            if durable:
                os.fsync(descriptor)
        finally:
            os.close(descriptor)
        os.replace(temporary, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        raise
    if durable:
        directory = os.open(os.path.dirname(os.path.abspath(target)), os.O_RDONLY)
        try:
            os.fsync(directory)
        except OSError:  # some filesystems do not sync directories
            pass
        finally:
            os.close(directory)


def sync_state_file(path: str | Path) -> None:
    """fsync a state file written without ``durable`` (at stop, when nothing changed since)."""
    descriptor = os.open(os.fspath(path), os.O_RDONLY | os.O_CLOEXEC)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


def _document(path: str | Path) -> dict[str, Any]:
    try:
        with open(path, "rb") as file:
            raw = file.read(MAXIMUM_FILE_SIZE + 1)
    except FileNotFoundError:
        raise StateFileMissing("no state file yet") from None
    except OSError as exc:
        raise StateRejected(f"unreadable ({exc.strerror or exc})") from None
    if len(raw) > MAXIMUM_FILE_SIZE:
        raise StateRejected(f"larger than {MAXIMUM_FILE_SIZE} bytes")
    try:
        document = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise StateRejected("not UTF-8 text") from None
    except ValueError as exc:
        raise StateRejected(f"not JSON ({exc})") from None
    except RecursionError:
        raise StateRejected("not JSON (nested too deeply)") from None
    if not isinstance(document, dict) or document.get("format") != STATE_FORMAT:
        raise StateRejected(f"not a {STATE_FORMAT} file")
    return document


def _shown(value: object) -> str:
    """``value`` for a message: an integer too large for a float by its size, not its digits."""
    if isinstance(value, int) and not isinstance(value, bool) and finite_number(value) is None:
        return f"an integer of {value.bit_length()} bits"
    return repr(value)


def load_state_file(
    path: str | Path, expected: LearnedState, bounds: Mapping[str, tuple[float, float]], *,
    now: float, max_age: float = DEFAULT_MAX_AGE,
) -> tuple[LearnedState, float]:
    """The learned state in ``path`` and its age [s], checked against the running estimator.

    ``expected`` is the running estimator's own :class:`LearnedState` (its name, vehicle
    and the names of its values), ``bounds`` its tuning's bounds of each value, ``now``
    the Unix time [s]. The checks, in order: readable JSON of the state format, the same
    version, estimator and vehicle fingerprint, saved at most ``max_age`` seconds ago (and
    at most :data:`CLOCK_TOLERANCE` in the future), exactly the expected values, each a
    finite number within its bounds. Any failure raises :class:`StateRejected` naming the
    reason (:class:`StateFileMissing` when there is no file).
    """
    document = _document(path)
    check_identity(document.get("version"), document.get("estimator"),
                   document.get("vehicle_fingerprint"), expected)
    saved_at = finite_number(document.get("saved_at"))
    if saved_at is None:
        raise StateRejected(f"saved_at = {_shown(document.get('saved_at'))} is not a time")
    age = now - saved_at
    if age > max_age:
        raise StateRejected(f"stale: saved {age / 86400.0:.1f} days ago "
                            f"(limit {max_age / 86400.0:g} days)")
    if age < -CLOCK_TOLERANCE:
        raise StateRejected(f"saved {-age / 3600.0:.1f} h in the future (the clock went back?)")
    saved = document.get("learned")
    if not isinstance(saved, dict):
        raise StateRejected("no learned values")
    learned: dict[str, Any] = normalized_values(saved, bounds)  # older file, narrower tuning
    check_values(learned, bounds)
    values = tuple((name, float(learned[name])) for name in bounds)
    vehicle_name = document.get("vehicle")
    tuning = document.get("tuning_fingerprint")
    return LearnedState(STATE_VERSION, expected.estimator, expected.vehicle,
                        vehicle_name if isinstance(vehicle_name, str) else expected.vehicle_name,
                        tuning if isinstance(tuning, str) else "", values), age
