"""sd_notify: READY / WATCHDOG / STATUS / STOPPING to ``$NOTIFY_SOCKET`` (a datagram socket).

A few lines of socket code instead of a dependency; an ``@`` address is the
Linux abstract namespace. Without ``$NOTIFY_SOCKET`` every call is a no-op.
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Mapping


class SystemdNotifier:
    """Sends sd_notify messages; knows the watchdog interval systemd asked for."""

    def __init__(self, environ: Mapping[str, str] | None = None) -> None:
        env = os.environ if environ is None else environ
        address = env.get("NOTIFY_SOCKET", "")
        self._address: str | None = None
        if address.startswith("@"):
            self._address = "\0" + address[1:]
        elif address.startswith("/"):
            self._address = address
        self._socket: socket.socket | None = None
        self.failures = 0
        """sendto() calls that failed (the daemon keeps running)."""
        self.watchdog_interval: float | None = None
        """WATCHDOG_USEC in seconds, when the watchdog is meant for this process."""
        usec = env.get("WATCHDOG_USEC")
        pid = env.get("WATCHDOG_PID")
        if usec and usec.isdigit() and int(usec) > 0 and (pid is None or pid == str(os.getpid())):
            self.watchdog_interval = int(usec) / 1e6

    @property
    def enabled(self) -> bool:
        """True when there is a socket to notify."""
        return self._address is not None

    def notify(self, *fields: str) -> bool:
        """Send ``KEY=value`` fields in one datagram; False when not sent."""
        if self._address is None:
            return False
        try:
            if self._socket is None:
                self._socket = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            self._socket.sendto("\n".join(fields).encode("utf-8", "replace"), self._address)
        except OSError:
            self.failures += 1
            return False
        return True

    def ready(self, status: str) -> bool:
        """READY=1 with a status line."""
        return self.notify("READY=1", f"STATUS={status}")

    def watchdog(self) -> bool:
        """WATCHDOG=1: the loop is alive and keeping its deadlines."""
        return self.notify("WATCHDOG=1")

    def status(self, text: str) -> bool:
        """STATUS=..."""
        return self.notify(f"STATUS={text}")

    def reloading(self) -> bool:
        """RELOADING=1 (with MONOTONIC_USEC, as systemd asks) until the next READY=1."""
        return self.notify("RELOADING=1",
                           f"MONOTONIC_USEC={time.clock_gettime_ns(time.CLOCK_MONOTONIC) // 1000}")

    def stopping(self) -> bool:
        """STOPPING=1 on the way out."""
        return self.notify("STOPPING=1")

    def close(self) -> None:
        """Close the socket."""
        if self._socket is not None:
            self._socket.close()
            self._socket = None
