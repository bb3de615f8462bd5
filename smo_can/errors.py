"""Exception types shared across smo-can."""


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
