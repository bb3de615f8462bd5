"""Files read and written without surprises: what every input and output of smo-can goes through.

- Inputs (:func:`read_regular`): a regular file only, opened non-blocking (a FIFO never
  hangs a start or a reload worker), read up to a cap (a symlink to ``/dev/zero`` or a
  sparse 1 TB file is refused, never read to the end). A FIFO, a device, a directory or a
  file above the cap is a :class:`~smo_can.errors.ConfigError` naming the file.
- Outputs (:func:`output_path`): a new or regular file is written to a unique temporary
  file beside it (``O_EXCL``, no symlink followed, created with mode 0o666 and the umask
  applied by the kernel) and renamed over it, so a reader sees the old file or the new one;
  an existing FIFO or character device is written through, never replaced (``--csv
  /dev/null`` keeps the system's /dev/null). Errors name the user's path, not the
  temporary file.
- :func:`same_file`: two paths naming one file (resolved paths or the same inode), for
  refusing an output that is an input.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
import stat
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from smo_can.errors import (
    ConfigError,
    InputFileMissing,
    InputFileTooLarge,
    OutputError,
    SmoCanError,
)

MAX_TOML_BYTES = 16 * 1024 * 1024
"""The largest vehicle or CAN config TOML read [bytes] (the bundled ones are a few KiB)."""

_READ_FLAGS = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
_CHUNK = 1 << 20


def file_kind(mode: int) -> str:
    """What a file of ``mode`` is, for messages ("a FIFO", "a directory", ...)."""
    if stat.S_ISREG(mode):
        return "a regular file"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISLNK(mode):
        return "a symbolic link"
    return "a device or socket"


def _size_text(size: int) -> str:
    return f"{size // 2**20} MiB" if size >= 2**20 and size % 2**20 == 0 else f"{size} bytes"


def _check_regular(path: Path, status: os.stat_result, what: str, limit: int,
                   size: int | None = None) -> None:
    """Refuse what is not a regular file, or one above ``limit`` bytes."""
    if not stat.S_ISREG(status.st_mode):
        raise ConfigError(f"{path}: not a regular file ({file_kind(status.st_mode)}); "
                          f"expected a {what}")
    size = status.st_size if size is None else size
    if size > limit:
        raise InputFileTooLarge(f"{path}: {size} bytes ({size / 2**20:.1f} MiB); a {what} of "
                                f"at most {_size_text(limit)} is read")


def read_regular(path: str | Path, what: str, limit: int) -> bytes:
    """The bytes of the regular file ``path`` of at most ``limit`` bytes; ``what`` names it
    in errors ("vehicle file"). Never blocks: checked before opening (a symlink followed),
    opened ``O_NONBLOCK``, checked again once open, read to ``limit`` + 1 at most.

    Raises :class:`InputFileMissing` when there is no such file, :class:`InputFileTooLarge`
    above ``limit``, else :class:`ConfigError`.
    """
    path = Path(path)
    try:
        _check_regular(path, os.stat(path), what, limit)
        descriptor = os.open(path, _READ_FLAGS)
    except FileNotFoundError:
        raise InputFileMissing(f"{path}: {what} not found") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read {what}: {exc.strerror or exc}") from None
    try:
        _check_regular(path, os.fstat(descriptor), what, limit)  # swapped since the stat
        chunks: list[bytes] = []
        size = 0
        while chunk := os.read(descriptor, min(_CHUNK, limit + 1 - size)):
            chunks.append(chunk)
            size += len(chunk)
            if size > limit:  # grew while read
                _check_regular(path, os.fstat(descriptor), what, limit, size)
        return b"".join(chunks)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read {what}: {exc.strerror or exc}") from None
    finally:
        os.close(descriptor)


def same_file(a: str | Path, b: str | Path) -> bool:
    """``a`` and ``b`` name one file: the same resolved path, or the same inode (a hard link,
    a symlink, another spelling)."""
    a, b = Path(a), Path(b)
    try:
        return a.resolve() == b.resolve() or (a.exists() and b.exists() and a.samefile(b))
    except (OSError, RuntimeError):  # RuntimeError: a symlink loop (Python < 3.13)
        return False


def written_through(path: str | Path) -> bool:
    """``path`` is an existing FIFO or character device: written into, never replaced."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False
    return stat.S_ISFIFO(mode) or stat.S_ISCHR(mode)


def create_exclusive(directory: str | Path, prefix: str, suffix: str, mode: int = 0o666
                     ) -> tuple[int, Path]:
    """A new file ``directory/prefix<random>suffix`` open for writing: ``O_EXCL`` (never an
    existing file or a planted symlink), ``O_NOFOLLOW``, created with ``mode`` less the
    umask (the kernel applies it). Raises OSError."""
    flags = (os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
             | getattr(os, "O_CLOEXEC", 0))
    for _ in range(100):
        name = Path(directory) / f"{prefix}{secrets.token_hex(6)}{suffix}"
        try:
            return os.open(name, flags, mode), name
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary name in {directory}")


def _ending(path: Path) -> str:
    """The file's own last suffixes (".log.gz": two): python-can takes a log's format from
    them, so the temporary file keeps exactly these."""
    suffixes = path.suffixes[-2:] if path.suffix.lower() == ".gz" else path.suffixes[-1:]
    return "".join(suffixes)


def _named(exc: BaseException, temporary: Path, path: Path) -> OutputError:
    """``exc`` as an OutputError naming ``path`` where it named ``temporary``."""
    text = (exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc))
    return OutputError(f"{path}: cannot write: {text.replace(str(temporary), str(path))}")


@contextmanager
def output_path(path: str | Path) -> Iterator[Path]:
    """A temporary path (the same name ending, so the same log format) for the block to
    write; when the block succeeds it replaces ``path`` (renamed), or is copied into it when
    ``path`` is a FIFO or a character device; when the block fails it is removed and
    ``path`` left as it was. An OSError is an :class:`OutputError` naming ``path``."""
    path = Path(path)
    through = written_through(path)
    ending = _ending(path)
    base = path.name[:len(path.name) - len(ending)].replace(".", "_")
    with contextlib.ExitStack() as stack:
        directory = (stack.enter_context(tempfile.TemporaryDirectory(prefix="smo-can-"))
                     if through else path.parent if str(path.parent) else Path("."))
        try:
            descriptor, temporary = create_exclusive(directory, f".{base}-tmp-", ending)
            os.close(descriptor)
        except OSError as exc:
            raise OutputError(f"{path}: cannot write: {exc.strerror or exc}") from None
        try:
            yield temporary
            if through:
                _copy_into(temporary, path)
            else:
                os.replace(temporary, path)
        except OutputError:
            raise
        except OSError as exc:
            raise _named(exc, temporary, path) from None
        except Exception as exc:
            if str(temporary) not in str(exc):
                raise
            if isinstance(exc, SmoCanError):  # a message of ours: the same kind, our path
                raise type(exc)(str(exc).replace(str(temporary), str(path))) from None
            raise _named(exc, temporary, path) from None
        finally:
            with contextlib.suppress(OSError):
                temporary.unlink(missing_ok=True)


def _copy_into(source: Path, target: Path) -> None:
    """Write ``source``'s bytes into the existing FIFO or device ``target`` (not created, not
    truncated, not replaced)."""
    flags = os.O_WRONLY | getattr(os, "O_CLOEXEC", 0)
    with source.open("rb") as handle, open(os.open(target, flags), "wb") as sink:
        shutil.copyfileobj(handle, sink)


__all__ = [
    "MAX_TOML_BYTES",
    "create_exclusive",
    "file_kind",
    "output_path",
    "read_regular",
    "same_file",
    "written_through",
]
