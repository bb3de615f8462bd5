"""Exception types shared across smo-can, and how their messages show a value."""

import json
import math


class SmoCanError(Exception):
    """Base class of every error smo-can raises on purpose."""


class ConfigError(SmoCanError, ValueError):
    """A configuration file or value is missing, malformed or out of range."""


class DriveFormatError(SmoCanError, ValueError):
    """A logged-drive CSV file does not follow the exchange format."""


class OutputError(SmoCanError, OSError):
    """An output file cannot be written (no permission, disk full, ...)."""


class InputFileMissing(ConfigError):
    """An input file does not exist (a first start's state file is one, not an error)."""


class InputFileTooLarge(ConfigError):
    """An input file is larger than what is read of its kind (a symlink to /dev/zero, a log
    given as a config)."""


def toml_literal(value: object, limit: int = 120) -> str:
    """``value`` as a TOML file spells it (``true``, ``"heavy"``, ``nan``, ``[1, 2]``), cut
    to ``limit`` characters: an error quotes what the user wrote, not Python's repr of it
    (``True``, ``'heavy'``)."""
    text = _literal(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _literal(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_literal(item) for item in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_key(key)} = {_literal(item)}"
                               for key, item in value.items()) + "}"
    return repr(value) if isinstance(value, int | float) else str(value)


def _key(key: object) -> str:
    text = str(key)
    return text if text and all(c.isalnum() or c in "-_" for c in text) else json.dumps(text)
