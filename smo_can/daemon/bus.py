"""The bus side of the daemon: open with kernel filters, drain, send, recover.

Every failure is handled here so the loop never blocks or crashes on it:
``ENOBUFS`` / "Transmit buffer full" drops this tick's remaining frames and
backs off; ``ENETDOWN`` / ``ENODEV`` (interface down or gone) closes the bus
and reopens it with exponential backoff. Error frames are read and classified
(python-can reports no bus state for SocketCAN).

After a loss the old bus is shut down and the new one opened in threads of their
own: closing and binding a CAN_RAW socket take the kernel's RTNL lock, which the
removal of an interface can hold for seconds, past the watchdog under emulation
(docs/decisions/0004, 'bus reopen'). Only the first open, at start-up, is inline.
python-can also sets CAN_RAW_ERR_FILTER / CAN_RAW_FILTER with ``setsockopt``, which
waits for that lock *holding the GIL*: a SocketCAN reopen is therefore only tried once
the interface exists again (``if_nametoindex``, no lock), which is when it can succeed.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import math
import os
import socket
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import can

from smo_can.daemon.events import EventLog
from smo_can.daemon.health import BusCounters, CostWindow

BusFactory = Callable[..., can.BusABC]

CAN_ERR_CRTL = 0x00000004
CAN_ERR_PROT = 0x00000008
CAN_ERR_BUSOFF = 0x00000040
CAN_ERR_BUSERROR = 0x00000080
CAN_ERR_RESTARTED = 0x00000100
CAN_ERR_CRTL_RX_WARNING = 0x04
CAN_ERR_CRTL_TX_WARNING = 0x08
CAN_ERR_CRTL_RX_PASSIVE = 0x10
CAN_ERR_CRTL_TX_PASSIVE = 0x20
CAN_ERR_CRTL_ACTIVE = 0x40

_DOWN = {errno.ENETDOWN, errno.ENODEV, errno.ENXIO, errno.EBADF, errno.ENETUNREACH}


def classify_error_frame(arbitration_id: int, data: bytes | bytearray) -> tuple[str, str | None]:
    """(class, bus state or None) of a SocketCAN error frame (linux/can/error.h)."""
    if arbitration_id & CAN_ERR_BUSOFF:
        return "bus-off", "bus-off"
    if arbitration_id & CAN_ERR_RESTARTED:
        return "restarted", "error-active"
    if arbitration_id & CAN_ERR_CRTL and len(data) > 1:
        status = data[1]
        if status & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE):
            return "error-passive", "error-passive"
        if status & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING):
            return "error-warning", "error-warning"
        if status & CAN_ERR_CRTL_ACTIVE:
            return "error-active", "error-active"
        return "controller", None
    if arbitration_id & (CAN_ERR_PROT | CAN_ERR_BUSERROR):
        return "protocol", None
    return "other", None


def _shutdown_quietly(bus: can.BusABC) -> None:
    with contextlib.suppress(Exception):
        bus.shutdown()


def _interface_present(channel: str) -> bool:
    """True unless the network interface is surely gone (RCU lookups: no RTNL lock).

    ``if_nametoindex`` fails for a missing interface but also when a sandbox refuses its
    socket; then sysfs decides, so that a policy never stops the reopen for good.
    """
    try:
        socket.if_nametoindex(channel)
    except OSError:
        return os.path.exists(f"/sys/class/net/{channel}")
    return True


CANFD_MTU = 72
"""The MTU of a SocketCAN interface that carries CAN FD frames (a classic one has 16)."""


def _mtu(channel: str) -> int | None:
    """The interface's MTU from sysfs (None: unknown)."""
    try:
        return int(Path(f"/sys/class/net/{channel}/mtu").read_text())
    except (OSError, ValueError):
        return None


def _filters_of(receive_ids: Sequence[int | tuple[int, bool]]) -> list[dict[str, Any]]:
    """Kernel receive filters of the frames to read: an ID (11-bit) or (ID, 29-bit flag);
    a 29-bit ID gets a 29-bit mask (an 11-bit filter never passes an extended frame)."""
    keys = sorted({key if isinstance(key, tuple) else (key, False) for key in receive_ids})
    return [{"can_id": i, "can_mask": 0x1FFFFFFF if extended else 0x7FF, "extended": extended}
            for i, extended in keys]


class _Opener:
    """One attempt to open a bus, in a thread of its own."""

    def __init__(self, factory: BusFactory, options: dict[str, Any]) -> None:
        self.bus: can.BusABC | None = None
        self.error: BaseException | None = None
        self.filters = options.get("can_filters")
        """The kernel filters it was opened with."""
        self._lock = threading.Lock()
        self._abandoned = False
        self._thread = threading.Thread(target=self._run, args=(factory, options),
                                        name="smo-can-bus-open", daemon=True)
        self._thread.start()

    def _run(self, factory: BusFactory, options: dict[str, Any]) -> None:
        try:
            bus = factory(**options)
        except BaseException as exc:  # reported by the loop
            with self._lock:
                self.error = exc
            return
        with self._lock:
            if not self._abandoned:
                self.bus = bus
                return
        _shutdown_quietly(bus)

    @property
    def done(self) -> bool:
        return not self._thread.is_alive()

    def join(self, timeout: float | None) -> bool:
        self._thread.join(timeout)
        return self.done

    def abandon(self) -> None:
        """Nobody wants the bus any more: shut it down if it opens after all."""
        with self._lock:
            self._abandoned = True
            bus, self.bus = self.bus, None
        if bus is not None:
            _shutdown_quietly(bus)


def _errno_of(exc: BaseException) -> int | None:
    code = getattr(exc, "error_code", None)
    if isinstance(code, int):
        return code
    cause = exc.__cause__
    return cause.errno if isinstance(cause, OSError) else None


class BusManager:
    """Owns the python-can bus; the loop calls :meth:`drain`, :meth:`send`, :meth:`maintain`."""

    MAX_FRAMES_PER_DRAIN = 2000
    """Frames read per tick at most, so a flood cannot stall the loop."""
    DRAIN_CLOCK_EVERY = 8
    """Frames read between two looks at the clock against the drain's time budget."""

    def __init__(
        self,
        interface: str,
        channel: str,
        receive_ids: Sequence[int | tuple[int, bool]],
        events: EventLog,
        *,
        factory: BusFactory = can.Bus,
        clock: Callable[[], float] = time.monotonic,
        bus_options: dict[str, Any] | None = None,
        background_reopen: bool = True,
        drain_budget: float | None = None,
        wall_clock: Callable[[], float] = time.time,
        fd: bool = False,
    ) -> None:
        self.interface = interface
        self.channel = channel
        self.events = events
        self.counters = BusCounters()
        self.state = "unknown"
        """Bus state from error frames: error-active, error-warning, error-passive, bus-off."""
        self._factory = factory
        self._clock = clock
        self._options = bus_options or {}
        self._fd = fd
        """The mapping reads CAN FD frames: a SocketCAN socket is opened with python-can's
        ``fd=True`` (CAN_RAW_FD_FRAMES), without which the kernel never hands it one."""
        self._warn_fd()
        self._wall_clock = wall_clock
        self.input_lag = CostWindow()
        """Age [s] of the newest frame read when a drain ends, by its kernel receive
        timestamp (SocketCAN's SO_TIMESTAMPNS, Unix time; a step of the wall clock gives
        a wrong sample): 0 to a period while the loop keeps up (a frame waits for the next
        tick), the backlog's depth when it does not."""
        self.drain_budget = drain_budget
        """Time one drain may read for [s] (None: no limit but the frame count). Frames
        arriving as fast as they are read (a backlog, a machine slower than the bus) would
        otherwise keep one drain going for as long as they come; the rest wait in the
        kernel's socket buffer for the next tick."""
        self._filters = _filters_of(receive_ids)
        self.bus: can.BusABC | None = None
        self._background = background_reopen
        self._opener: _Opener | None = None
        self._attempt_at = 0.0
        self._retry_at = 0.0
        self._retry_delay = 0.1
        self._send_resume_at = 0.0
        self._send_backoff = 0.0

    @property
    def is_open(self) -> bool:
        """True while the bus is open."""
        return self.bus is not None

    def set_receive_ids(self, receive_ids: Sequence[int | tuple[int, bool]], *,
                        fd: bool | None = None) -> None:
        """New kernel filters (on a config reload); ``fd``: whether the new mapping reads CAN
        FD frames (None: as before). A SocketCAN socket that must change that is reopened."""
        self._filters = _filters_of(receive_ids)
        if fd is not None and fd != self._fd:
            asked = self._asks_fd
            self._fd = fd
            self._warn_fd()
            if self._asks_fd != asked:  # the socket's option changes: open it anew
                if self._opener is not None:  # opening the old way
                    self._opener.abandon()
                    self._opener = None
                    self._retry_at = self._clock()
                if self.bus is not None:
                    self._reopen_now(f"CAN FD frames {'read' if fd else 'no longer read'}")
                    return
        if self.bus is not None and self._kernel_filters:
            self.bus.set_filters(self._filters)  # type: ignore[arg-type]

    def _warn_fd(self) -> None:
        """Say where FD frames cannot be asked for here: an interface whose FD options are
        bit timings that only its user knows (python-can's configuration file sets them)."""
        if self._fd and not self._fd_socket_option and self.interface != "virtual":
            self.events.warning(
                "fd_not_requested", interface=self.interface, channel=self.channel,
                reason="the mapping reads CAN FD frames; set this interface's FD options (fd, "
                       "data_bitrate, ...) in python-can's configuration file "
                       "(/etc/can.conf or ~/can.conf)")

    def _warn_mtu(self) -> None:
        """A SocketCAN interface with a classic MTU never carries an FD frame."""
        mtu = _mtu(self.channel) if self._fd and self._asks_fd else None
        if mtu is not None and mtu < CANFD_MTU:
            self.events.warning(
                "fd_mtu", channel=self.channel, mtu=mtu,
                reason=f"the mapping reads CAN FD frames and {self.channel} is a classic CAN "
                       f"interface (mtu {mtu}); set it up for FD: ip link set {self.channel} "
                       "type can bitrate B dbitrate D fd on (vcan: mtu 72)")

    @property
    def _asks_fd(self) -> bool:
        """Opened with python-can's fd=True: asked for here, or given in the bus options."""
        return bool(self._options.get("fd", self._fd and self._fd_socket_option))

    @property
    def _fd_socket_option(self) -> bool:
        # python-can's fd option on the interface whose socket without it drops FD frames
        return self.interface == "socketcan"

    def _reopen_now(self, reason: str) -> None:
        self.events.info("bus_reopen", interface=self.interface, channel=self.channel,
                         reason=reason)
        self._drop_bus()
        self._retry_at = self._clock()

    @property
    def _kernel_filters(self) -> bool:
        # Only SocketCAN filters in the kernel. python-can filters other interfaces in
        # software inside recv(), and recv(timeout=0) then returns None on a filtered
        # frame, which would end the drain early: there the decoder ignores unused IDs.
        return self.interface == "socketcan"

    def _open_options(self) -> dict[str, Any]:
        filters = self._filters if self._kernel_filters else None
        asked = {"fd": True} if self._asks_fd else {}  # (a caller's fd option below wins)
        return dict(interface=self.interface, channel=self.channel, can_filters=filters,
                    **{**asked, **self._options})

    def open(self) -> bool:
        """Try to open the bus once, now; on failure schedule the next try (backoff up to 5 s)."""
        self._attempt_at = self._clock()
        options = self._open_options()
        try:
            bus = self._factory(**options)
        except Exception as exc:
            self._open_failed(exc)
            return False
        self._adopt(bus, options["can_filters"])
        return True

    def _open_failed(self, exc: BaseException) -> None:
        self.bus = None
        self._retry_at = self._attempt_at + self._retry_delay
        hint = open_hint(exc, self.interface, self.channel)
        self.events.error("bus_open_failed", interface=self.interface, channel=self.channel,
                          error=str(exc), retry_in_s=self._retry_delay,
                          **({"hint": hint} if hint else {}))
        self._retry_delay = min(5.0, self._retry_delay * 2.0)

    def _adopt(self, bus: can.BusABC, filters: object) -> None:
        self.bus = bus
        self._retry_delay = 0.1
        if self._kernel_filters and filters != self._filters:  # a reload while it opened
            bus.set_filters(self._filters)  # type: ignore[arg-type]
        self.events.info("bus_open", interface=self.interface, channel=self.channel,
                         filters=",".join(f"{f['can_id']:#x}" for f in self._filters),
                         **({"fd": 1} if self._asks_fd else {}))
        if self._kernel_filters:
            self._warn_mtu()

    def maintain(self) -> None:
        """Reopen a closed bus when its backoff has passed (called every tick, never blocks)."""
        if self.bus is not None:
            return
        opener = self._opener
        if opener is not None:
            if opener.done:
                self._opener = None
                if opener.bus is not None:
                    self._adopt(opener.bus, opener.filters)
                else:
                    self._open_failed(opener.error or RuntimeError("the bus did not open"))
            return
        if self._clock() >= self._retry_at:
            self.counters.reopens += 1
            if self.interface == "socketcan" and not _interface_present(self.channel):
                self._attempt_at = self._clock()
                self._open_failed(OSError(errno.ENODEV, f"no interface {self.channel}"))
            elif self._background:
                self._attempt_at = self._clock()
                self._opener = _Opener(self._factory, self._open_options())
            else:
                self.open()

    @property
    def reopening(self) -> bool:
        """True while a reopen attempt runs in the background."""
        return self._opener is not None and not self._opener.done

    def wait_for_open(self, timeout: float | None = None) -> bool:
        """Wait for a background reopen attempt to finish (tests); True when none runs."""
        opener = self._opener
        return opener is None or opener.join(timeout)

    def _drop_bus(self) -> None:
        bus, self.bus = self.bus, None
        if bus is not None:  # may wait for the kernel's RTNL lock: not in the loop's thread
            threading.Thread(target=_shutdown_quietly, args=(bus,), name="smo-can-bus-close",
                             daemon=True).start()

    def _lost(self, where: str, exc: BaseException) -> None:
        # not rate-limited: the reopen backoff bounds how often this can happen
        self.events.log(logging.ERROR, "bus_down", False, {
            "interface": self.interface, "channel": self.channel, "where": where,
            "error": str(exc)})
        self._drop_bus()
        self._retry_at = self._clock() + self._retry_delay

    def drain(
        self, receive: Callable[[int, bytes | bytearray, bool, bool, bool, float, bool], object],
    ) -> int:
        """Read the pending frames without blocking; returns how many were read.

        ``receive(arbitration_id, data, is_error_frame, is_remote_frame, is_extended_id,
        arrival, is_fd)`` per frame: a frame's identity is its ID *and* format (a 29-bit frame with
        an input's number is not that input; SocketCAN's kernel filters drop it already).
        ``arrival`` is when the kernel received it [s, this manager's clock] on SocketCAN
        (its SO_TIMESTAMPNS stamp moved onto the monotonic clock), NaN elsewhere.
        A drain stops at ``MAX_FRAMES_PER_DRAIN`` frames or when it has read for
        ``drain_budget`` (the clock looked at after every ``DRAIN_CLOCK_EVERY`` frames); the
        rest stay in the socket's buffer for the next tick.
        """
        bus = self.bus
        if bus is None:
            return 0
        count = 0
        counters = self.counters
        budget = self.drain_budget
        clock = self._clock
        start = clock()
        until = math.inf if budget is None else start + budget
        every = self.DRAIN_CLOCK_EVERY
        limit = ""
        stamp = math.nan
        kernel_stamps = self._kernel_filters  # SocketCAN stamps frames in the kernel
        to_clock = start - self._wall_clock() if kernel_stamps else math.nan
        try:
            while True:
                if count >= self.MAX_FRAMES_PER_DRAIN:
                    limit = "frames"
                    break
                if count and count % every == 0 and clock() >= until:
                    limit = "time"
                    break
                message = bus.recv(timeout=0.0)
                if message is None:
                    break
                count += 1
                stamp = message.timestamp
                if message.is_error_frame:
                    kind, state = classify_error_frame(message.arbitration_id, message.data)
                    counters.error_frames[kind] = counters.error_frames.get(kind, 0) + 1
                    if state is not None and state != self.state:
                        self.events.info("bus_state", channel=self.channel, state=state,
                                         previous=self.state)
                        self.state = state
                    self.events.warning("error_frame", channel=self.channel, kind=kind,
                                        id=f"{message.arbitration_id:#x}")
                receive(message.arbitration_id, message.data, message.is_error_frame,
                        message.is_remote_frame, message.is_extended_id, stamp + to_clock,
                        message.is_fd)
            if count and kernel_stamps:
                self.input_lag.add(self._wall_clock() - stamp)
            if limit:
                counters.drain_limited += 1
                self.events.warning("drain_limited", channel=self.channel, limit=limit,
                                    frames=count)
        except (can.CanError, OSError) as exc:  # ENETDOWN, ENODEV, ...: reopen with backoff
            counters.receive_errors += 1
            self._lost("receive", exc)
        counters.frames_in += count
        return count

    def send(self, frames: Sequence[can.Message]) -> int:
        """Send without blocking; returns how many were sent (the rest are dropped, counted)."""
        bus = self.bus
        counters = self.counters
        if bus is None:
            counters.send_dropped += len(frames)
            return 0
        if self._send_backoff and self._clock() < self._send_resume_at:
            counters.send_dropped += len(frames)
            return 0
        sent = 0
        for message in frames:
            try:
                bus.send(message, timeout=0.0)
            except (can.CanError, OSError) as exc:
                code = _errno_of(exc)
                counters.send_dropped += len(frames) - sent
                if code in _DOWN:
                    self._lost("send", exc)
                else:  # ENOBUFS / "Transmit buffer full": back off, never block
                    counters.send_errors += 1
                    self._send_backoff = min(0.5, max(0.01, self._send_backoff * 2.0))
                    self._send_resume_at = self._clock() + self._send_backoff
                    self.events.warning("send_failed", channel=self.channel, error=str(exc),
                                        errno=code, backoff_s=self._send_backoff)
                return sent
            sent += 1
        self._send_backoff = 0.0
        counters.frames_out += sent
        return sent

    def close(self) -> None:
        """Shut the bus down, inline (idempotent); a reopen still running is abandoned."""
        if self._opener is not None:
            self._opener.abandon()
            self._opener = None
        if self.bus is not None:
            with contextlib.suppress(can.CanError, OSError):
                self.bus.shutdown()
            self.bus = None


def open_hint(exc: BaseException, interface: str, channel: str) -> str:
    """What to do of a bus that did not open, where the error says it (empty else): the
    kernel's errno text alone ("Address family not supported") names neither the module nor
    the interface to create."""
    if interface != "socketcan" or not isinstance(exc, OSError):
        return ""
    if exc.errno == errno.EAFNOSUPPORT:
        return ("this kernel has no SocketCAN (AF_CAN): modprobe can_raw (and vcan for a "
                "bench), or pick another python-can interface with --interface")
    if exc.errno == errno.ENODEV:
        return (f"no network interface {channel}: ip link add dev {channel} type vcan && ip "
                f"link set up {channel} for a bench, or name the car's with --channel")
    if exc.errno == errno.ENETDOWN:
        return f"{channel} is down: ip link set up {channel}"
    return ""
