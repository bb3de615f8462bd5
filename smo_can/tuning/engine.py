"""Where the tasks run: in this process, on a local Dask cluster, or on any Dask cluster.

:func:`open_engine` gives a context manager with one method, ``map(function, shared,
calls, progress)``: ``function(shared[i], *args)`` for every call ``(i, args)``, the
results in call order. A call that raises gives a :class:`Failure` with the reason in
its place; the others are unaffected. The shared objects (the drives the client read)
are shipped once each (Dask ``scatter``), not once per call.

Dask (``pip install 'smo-can[cluster]'``) is imported only when a cluster is used:
``workers=0`` runs every call in this process, in order.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import sys
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass
from types import TracebackType
from typing import Any

from smo_can.errors import ConfigError, SmoCanError

CONNECT_TIMEOUT = 10.0
"""Seconds to reach a scheduler given by address."""
CONNECT_GRACE = 5.0
"""Seconds beyond ``CONNECT_TIMEOUT`` after which a connection that was accepted but never
answered (a port that is not a scheduler's) is given up (Dask's own timeout does not end it)."""
WORKER_TIMEOUT = 60.0
"""Seconds to wait for a cluster's first worker."""
MAX_WORKERS = 256


@dataclass(frozen=True)
class Failure:
    """A call that raised: why (a smo-can error's own message, else type and message)."""

    reason: str


Progress = Callable[[int, int, int], None]
"""``progress(done, total, failed)`` after every finished call."""
Call = tuple[int, tuple[Any, ...]]
"""``(index of the shared object, further arguments)``."""


def describe(exc: BaseException) -> str:
    """The reason a call failed, in one line (its line breaks made spaces; the spaces inside
    it kept: a quoted log line reads as a local run prints it)."""
    text = str(exc) if isinstance(exc, SmoCanError) else f"{type(exc).__name__}: {exc}"
    return " ".join(line.strip() for line in text.splitlines() if line.strip())


def terminal_progress(what: str) -> Progress | None:
    """A progress line on stderr, ``None`` (quiet) when stderr is not a terminal."""
    if not sys.stderr.isatty():
        return None
    start = time.monotonic()

    def show(done: int, total: int, failed: int) -> None:
        elapsed = time.monotonic() - start
        left = elapsed / done * (total - done) if done else 0.0
        failures = f", {failed} failed" if failed else ""
        end = "\n" if done == total else ""
        print(f"\r{what}: {done}/{total} tasks{failures}, {elapsed:.1f} s elapsed, "
              f"~{left:.0f} s left   ", end=end, file=sys.stderr, flush=True)

    return show


def guarded(function: Callable[..., Any], *args: Any) -> Any:
    """``function(*args)``, or the :class:`Failure` it raised (a task that fails this way is
    not an error of the cluster: no worker logs a traceback)."""
    try:
        return function(*args)
    except Exception as exc:  # a failing call fails alone
        return Failure(describe(exc))


class SerialEngine(AbstractContextManager["SerialEngine"]):
    """Every call in this process, in order (no Dask)."""

    description = "in this process"

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 traceback: TracebackType | None) -> None:
        return None

    def map(self, function: Callable[..., Any], shared: Sequence[object], calls: Sequence[Call],
            progress: Progress | None = None) -> list[Any]:
        """The results (or :class:`Failure`) of ``function(shared[i], *args)``, in call order."""
        results: list[Any] = []
        failed = 0
        if progress is not None:
            progress(0, len(calls), 0)
        for index, args in calls:
            results.append(guarded(function, shared[index], *args))
            failed += isinstance(results[-1], Failure)
            if progress is not None:
                progress(len(results), len(calls), failed)
        return results


class DaskEngine(AbstractContextManager["DaskEngine"]):
    """A Dask client: on a :class:`distributed.LocalCluster` of ``workers`` processes (one
    thread each), or on the running cluster whose scheduler is at ``scheduler``."""

    def __init__(self, *, workers: int | None = None, scheduler: str | None = None,
                 connect_timeout: float = CONNECT_TIMEOUT,
                 worker_timeout: float = WORKER_TIMEOUT) -> None:
        try:
            import distributed
        except ImportError:
            raise ConfigError(
                "the Dask engine needs the cluster extra: pip install 'smo-can[cluster]' "
                "(or --workers 0: every task in this process)") from None
        self._distributed: Any = distributed  # (untyped calls)
        dask: Any = distributed
        self._cluster: Any = None
        if scheduler is not None:
            self.client: Any = _connect(dask, scheduler, connect_timeout)
            self.description = f"on the cluster at {scheduler}"
        else:
            count = workers if workers is not None else (os.cpu_count() or 1)
            self._cluster = dask.LocalCluster(
                n_workers=count, threads_per_worker=1, processes=True, dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            self.client = dask.Client(self._cluster)
            self.description = f"on a local Dask cluster of {count} worker processes"
        try:
            self.client.wait_for_workers(1, timeout=worker_timeout)
        except (TimeoutError, OSError) as exc:
            self.close()
            raise ConfigError(f"no Dask worker joined {scheduler or 'the local cluster'} within "
                              f"{worker_timeout:g} s: {describe(exc)}") from None

    def workers(self) -> int:
        """The number of workers the scheduler knows now."""
        return len(self.client.scheduler_info()["workers"])

    def close(self) -> None:
        """Close the client (and the local cluster)."""
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.close()

    def map(self, function: Callable[..., Any], shared: Sequence[object], calls: Sequence[Call],
            progress: Progress | None = None) -> list[Any]:
        """The results (or :class:`Failure`) of ``function(shared[i], *args)``, in call order."""
        if not calls:
            return []
        quiet = logging.getLogger("distributed")
        level = quiet.level
        quiet.setLevel(logging.CRITICAL)  # its logged tracebacks on a lost scheduler: ours says it
        try:
            return self._map(function, shared, calls, progress)
        except (OSError, TimeoutError, asyncio.CancelledError) as exc:
            raise ConfigError(f"lost the Dask scheduler {self.description}: "
                              f"{describe(exc)}") from None
        finally:
            quiet.setLevel(level)

    def _map(self, function: Callable[..., Any], shared: Sequence[object], calls: Sequence[Call],
             progress: Progress | None) -> list[Any]:
        used = sorted({index for index, _ in calls})
        scattered = dict(zip(used, self.client.scatter([shared[i] for i in used], hash=False),
                             strict=True))
        token = uuid.uuid4().hex[:12]
        name = getattr(function, "__name__", "call")
        futures: list[Any] = [
            self.client.submit(guarded, function, scattered[index], *args,
                               key=f"smo-can-{name}-{token}-{k}", pure=False)
            for k, (index, args) in enumerate(calls)
        ]
        position = {future.key: k for k, future in enumerate(futures)}
        results: list[Any] = [None] * len(futures)
        done = failed = 0
        if progress is not None:
            progress(0, len(futures), 0)
        try:
            for future in self._distributed.as_completed(list(futures)):
                k = position[future.key]
                try:
                    results[k] = future.result()
                except Exception as exc:  # the task could not run: its worker died, ...
                    results[k] = Failure(describe(exc))
                failed += isinstance(results[k], Failure)
                futures[k] = None  # done: its result leaves the cluster
                future.release()
                done += 1
                if progress is not None:
                    progress(done, len(futures), failed)
        finally:
            with contextlib.suppress(Exception):  # (a lost scheduler cannot cancel)
                self.client.cancel([f for f in futures if f is not None]
                                   + list(scattered.values()))
        return results


def _connect(dask: Any, scheduler: str, timeout: float) -> Any:
    """A Dask client of the scheduler at ``scheduler``, or a ConfigError naming it: nothing
    listens there, or what does is no scheduler (it answers something else, or accepts and
    never answers: given up after ``timeout`` + ``CONNECT_GRACE`` seconds)."""
    outcome: dict[str, Any] = {}

    def connect() -> None:
        try:
            outcome["client"] = dask.Client(scheduler, timeout=f"{timeout}s")
        except BaseException as exc:  # (handed to the caller's thread)
            outcome["error"] = exc

    thread = threading.Thread(target=connect, name="smo-can-dask-connect", daemon=True)
    thread.start()
    thread.join(timeout + CONNECT_GRACE)
    if thread.is_alive():
        raise ConfigError(f"cannot reach the Dask scheduler {scheduler}: no answer within "
                          f"{timeout + CONNECT_GRACE:g} s; is it a Dask scheduler's address?")
    error = outcome.get("error")
    if isinstance(error, (OSError, TimeoutError, ValueError)):
        raise ConfigError(f"cannot reach the Dask scheduler {scheduler}: "
                          f"{describe(error)}") from None
    if isinstance(error, Exception):  # it answered, but not as a scheduler does
        raise ConfigError(f"cannot reach the Dask scheduler {scheduler}: what answers is not "
                          f"a Dask scheduler ({describe(error)})") from None
    if error is not None:
        raise error
    return outcome["client"]


Engine = SerialEngine | DaskEngine


def open_engine(*, workers: int | None = None, scheduler: str | None = None) -> Engine:
    """``workers=0``: this process; ``scheduler``: that cluster; else a local Dask cluster of
    ``workers`` processes (default: one per core)."""
    if scheduler is None and workers == 0:
        return SerialEngine()
    return DaskEngine(workers=workers, scheduler=scheduler)
