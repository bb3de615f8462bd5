"""The state file: an estimator's :class:`LearnedState` as a small JSON file, written atomically.

What ``smo-can run --state FILE`` keeps across restarts; read back with every check of
:func:`load_state_file` (format, version, estimator, vehicle, age, values in bounds);
written through a unique temporary file renamed over it (:func:`write_state_file`); held
by one daemon at a time (:class:`StateFileLock`, ``FILE.lock``).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import stat
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any, BinaryIO

from smo_can.errors import ConfigError, InputFileMissing, InputFileTooLarge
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
from smo_can.io.files import create_exclusive, file_kind, read_regular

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
    """Write the state atomically: a unique temporary file beside ``path``, then ``os.replace``.

    The temporary file is new (``O_EXCL``, ``O_NOFOLLOW``, mode 0600: a planted
    ``FILE.tmp`` symlink is never followed, two writers never share one), so a reader sees
    the old file or a whole new one, never a part. ``durable`` also fsyncs the file and its
    directory (at stop); without it a power cut may lose the last write or two, which the
    next start takes as an older or unreadable state, never as a wrong one. Raises OSError
    (or ValueError on a non-finite value) and leaves the old file in place.
    """
    text = state_file_text(state, saved_at).encode("utf-8")
    target = os.path.abspath(os.fspath(path))
    directory = os.path.dirname(target)
    descriptor, temporary = create_exclusive(directory, f".{os.path.basename(target)}.",
                                             ".tmp", 0o600)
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
        directory_descriptor = os.open(directory, os.O_RDONLY | os.O_CLOEXEC)
        try:
            os.fsync(directory_descriptor)
        except OSError:  # some filesystems do not sync directories
            pass
        finally:
            os.close(directory_descriptor)


def sync_state_file(path: str | Path) -> None:
    """fsync a state file written without ``durable`` (at stop, when nothing changed since)."""
    descriptor = os.open(os.fspath(path), os.O_RDONLY | os.O_CLOEXEC | os.O_NOFOLLOW
                         | os.O_NONBLOCK)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


class StateFileLock:
    """The exclusive lock of one state file, held while a daemon runs: ``FILE.lock`` beside
    it, locked with ``fcntl.flock``.

    The lock is on a file of its own because the state file is replaced at every write (a
    lock on it would lock the old inode) and several daemons share one state directory
    (``/var/lib/smo-can/%i.json``). The lock file is never removed (removing it would let a
    third daemon lock a new one while the second still holds the old); the kernel releases
    the lock when the process dies, so a crash never leaves it held.
    """

    def __init__(self, path: str | Path) -> None:
        """Lock ``path``'s lock file. Raises :class:`ConfigError` when another process holds
        it or ``path`` is not a regular file; a lock file that cannot be created (a missing
        or read-only directory, where the state cannot be written either) leaves the lock
        not held, :attr:`error` saying why (a state file never stops the daemon)."""
        self.path = Path(path)
        self.lock_path = Path(f"{os.fspath(path)}.lock")
        self.error: str | None = None
        """Why the lock could not be taken (None: held)."""
        self._handle: BinaryIO | None = None
        _check_state_path(self.path)
        flags = (os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
        try:
            descriptor = os.open(self.lock_path, flags, 0o600)
        except OSError as exc:
            if exc.errno == errno.ELOOP:  # a planted symlink: never followed, never ignored
                raise ConfigError(f"{self.lock_path}: a symbolic link; expected the state "
                                  "file's lock (remove it)") from None
            self.error = f"{exc.strerror or exc} ({self.lock_path})"
            return
        # held while the daemon runs: closed by release(), or on GC
        self._handle = open(descriptor, "rb", buffering=0)  # noqa: SIM115
        try:
            if not stat.S_ISREG(os.fstat(descriptor).st_mode):
                raise ConfigError(f"{self.lock_path}: not a regular file; expected the state "
                                  f"file's lock")
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self.release()
            raise ConfigError(f"{self.path}: state file in use by another smo-can (its lock "
                              f"{self.lock_path} is held); give each daemon its own --state"
                              ) from None
        except BaseException:
            self.release()
            raise

    def release(self) -> None:
        """Unlock (closing the lock file); idempotent."""
        handle, self._handle = self._handle, None
        if handle is not None:
            handle.close()


def _check_state_path(path: Path) -> None:
    """Refuse a state path that exists and is not a regular file (a symlink, a FIFO, a
    device, a directory): it is replaced at every write, never written through."""
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return
    except OSError as exc:
        raise ConfigError(f"{path}: cannot use as state file: {exc.strerror or exc}") from None
    if not stat.S_ISREG(mode):
        raise ConfigError(f"{path}: not a regular file ({file_kind(mode)}); a state file is "
                          "replaced at every write: give a path of its own")


def _document(path: str | Path) -> dict[str, Any]:
    try:
        raw = read_regular(path, "state file", MAXIMUM_FILE_SIZE)  # never blocks on a FIFO
    except InputFileMissing:
        raise StateFileMissing("no state file yet") from None
    except InputFileTooLarge:
        raise StateRejected(f"larger than {MAXIMUM_FILE_SIZE} bytes") from None
    except ConfigError as exc:
        raise StateRejected(f"unreadable ({str(exc).removeprefix(f'{path}: ')})") from None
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
