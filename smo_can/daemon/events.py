"""Structured, rate-limited event logging: one ``event=name key=value ...`` line per event.

Under systemd (``$JOURNAL_STREAM`` set) lines carry a ``<N>`` syslog priority
prefix and no timestamp, so the journal files them at the right level.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from collections.abc import Callable

LOGGER = logging.getLogger("smo_can")

_PRIORITY = {logging.DEBUG: 7, logging.INFO: 6, logging.WARNING: 4, logging.ERROR: 3,
             logging.CRITICAL: 2}


class _JournalFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        return f"<{_PRIORITY.get(record.levelno, 6)}>{record.getMessage()}"


def setup_logging(level: int = logging.INFO) -> None:
    """Log to stderr: journal-style priority prefixes under systemd, timestamps otherwise."""
    handler = logging.StreamHandler(sys.stderr)
    if os.environ.get("JOURNAL_STREAM"):
        handler.setFormatter(_JournalFormatter())
    else:
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    LOGGER.handlers[:] = [handler]
    LOGGER.setLevel(level)
    LOGGER.propagate = False


def _format(value: object) -> str:
    text = f"{value:.4g}" if isinstance(value, float) else str(value)
    return f'"{text}"' if (" " in text or not text) else text


def format_event(event: str, fields: dict[str, object]) -> str:
    """``event=name key=value ...``"""
    return " ".join([f"event={event}", *(f"{k}={_format(v)}" for k, v in fields.items())])


class EventLog:
    """Logs events, each name at most once per ``interval`` seconds (the rest are counted)."""

    def __init__(self, interval: float = 5.0, clock: Callable[[], float] = time.monotonic) -> None:
        self.interval = interval
        self._clock = clock
        self._last: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def log(self, level: int, event: str, limited: bool, fields: dict[str, object]) -> bool:
        """Log an event; False when rate-limited away."""
        now = self._clock()
        if limited:
            last = self._last.get(event)
            if last is not None and now - last < self.interval:
                self._suppressed[event] = self._suppressed.get(event, 0) + 1
                return False
            self._last[event] = now
            suppressed = self._suppressed.pop(event, 0)
            if suppressed:
                fields["suppressed"] = suppressed
        LOGGER.log(level, format_event(event, fields))
        return True

    def info(self, event: str, **fields: object) -> bool:
        """An INFO event, never rate-limited (state changes, health)."""
        return self.log(logging.INFO, event, False, fields)

    def warning(self, event: str, **fields: object) -> bool:
        """A rate-limited WARNING event."""
        return self.log(logging.WARNING, event, True, fields)

    def error(self, event: str, **fields: object) -> bool:
        """A rate-limited ERROR event."""
        return self.log(logging.ERROR, event, True, fields)
