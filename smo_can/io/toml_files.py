"""Reading TOML files with errors that name the file and what it was for."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from smo_can.errors import ConfigError
from smo_can.io.files import MAX_TOML_BYTES, read_regular


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """The parsed TOML document at ``path``; ``what`` names it in errors ("vehicle file").

    A regular file of at most :data:`~smo_can.io.files.MAX_TOML_BYTES` only
    (:func:`~smo_can.io.files.read_regular`): a FIFO would hang a start or a reload."""
    path = Path(path)
    data = read_regular(path, what, MAX_TOML_BYTES)  # never blocks: a FIFO, a device refused
    try:
        text = data.decode("utf-8-sig")  # a byte order mark is accepted
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        column = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise ConfigError(
            f"{path}: line {line}, column {column}: byte {data[exc.start]:#04x} is not UTF-8; "
            f"a {what} must be UTF-8 text (TOML)"
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
