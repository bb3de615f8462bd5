"""Daemon performance: per-tick cost, loop jitter, input-to-output latency, memory.

1. Per-tick cost (drain + decode + estimate + encode + send) p50/p99 [us]: the loop on an
   in-memory bus (a deque standing in for the kernel socket, so the figure is the daemon's
   own code), fed with a drive's frames at their recorded times, 100 Hz.
2. Loop period jitter p50/p99 [us] at 100 Hz and 500 Hz on python-can's virtual bus with a
   real-time player thread (the virtual bus deep-copies every frame per receiver: this is
   the pessimistic in-process case).
3. Latency from the last input frame before an output frame to that output frame [ms].
4. RSS after start and after 1,000,000 ticks (the in-memory bus, no sleeping).
5. SIGHUP with a 10,000-message DBC, 100 Hz on the virtual bus: how long the parse takes
   (what a reload inside the tick would stop the frames for), how long the background
   reload took, the longest gap between SMO_Estimate frames and the overruns meanwhile.

The tests (tests/test_daemon.py) check the loop's behaviour on a fake clock; the figures
of the real clock are here.

Usage: python tools/bench_daemon.py [--million-ticks 1000000] [--skip-rss] [--skip-reload]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import can
import numpy as np

from smo_can.can.config import default_can_config_path, load_can, load_default_can_config
from smo_can.can.drive_log import drive_frames
from smo_can.daemon.events import EventLog
from smo_can.daemon.loop import Daemon, DaemonSettings
from smo_can.daemon.notify import SystemdNotifier
from smo_can.io.vehicle_toml import vehicle_config_to_toml
from smo_can.sim.maneuvers import make_drive, vehicle_config_for
from smo_can.testing.harness import run_virtual, virtual_channel

MANEUVER = "continuous_lane_changes_snow"


class MemoryBus(can.BusABC):
    """Frames arrive at their scheduled time (or cyclically, ``cyclic``); sends are counted."""

    def __init__(self, frames: list[tuple[float, int, bytes, bool]], *, cyclic: bool = False,
                 **kwargs: object) -> None:
        self._frames = frames
        self._cyclic = cyclic
        self._next = 0
        self._start = time.monotonic()
        self._burst = 0
        self.sent = 0
        self.channel_info = "memory"
        super().__init__(channel="memory")

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        frames = self._frames
        if self._cyclic:  # 3-4 frames per tick, like 100 Hz traffic, then "empty"
            if self._burst >= 4:
                self._burst = 0
                return None, True
            self._burst += 1
            t, i, data, extended = frames[self._next % len(frames)]
            self._next += 1
            return can.Message(arbitration_id=i, data=data, is_extended_id=extended), True
        now = time.monotonic() - self._start
        if self._next < len(frames) and frames[self._next][0] <= now:
            t, i, data, extended = frames[self._next]
            self._next += 1
            return can.Message(timestamp=t, arbitration_id=i, data=data,
                               is_extended_id=extended), True
        return None, True

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent += 1


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def percentiles(values: np.ndarray) -> str:
    return f"p50 {np.percentile(values, 50):8.1f}  p99 {np.percentile(values, 99):8.1f}"


class _ReadyTimes(SystemdNotifier):
    """No socket; remembers when READY=1 was sent (after start-up and after each reload)."""

    def __init__(self) -> None:
        super().__init__({})
        self.ready_at: list[float] = []

    def ready(self, status: str) -> bool:
        self.ready_at.append(time.monotonic())
        return False


def _big_dbc(directory: Path, messages: int) -> tuple[Path, Path]:
    """(the bundled DBC with ``messages`` extra 29-bit messages, a CAN config using it)."""
    bundled = default_can_config_path()
    text = (bundled.parent / "smo_can.dbc").read_text()
    extra = "".join(f"BO_ {0x80000000 + 0x100000 + k} FILLER_{k}: 8 Vector__XXX\n"
                    f" SG_ Filler{k} : 0|16@1+ (0.1,0) [0|6553.5] \"\" Vector__XXX\n\n"
                    for k in range(messages))
    cut = text.index("\nCM_")
    dbc = directory / "big.dbc"
    dbc.write_text(text[:cut] + "\n" + extra + text[cut:])
    config = directory / "big.toml"
    config.write_text(bundled.read_text().replace('dbc = "smo_can.dbc"',
                                                  f'dbc = "{dbc.as_posix()}"'))
    return dbc, config


def bench_reload(vehicle: Path, messages: list[can.Message], directory: Path) -> None:
    """5. A SIGHUP reload of a 10,000-message DBC while the loop runs."""
    _, big = _big_dbc(directory, 10_000)
    start = time.perf_counter()
    load_can(big)
    parse = time.perf_counter() - start
    config = directory / "can.toml"  # the bundled mapping first, the big DBC at the reload
    config.write_text(big.read_text().replace(str(directory / "big.dbc"),
                                              str(default_can_config_path().parent
                                                  / "smo_can.dbc")))
    requested: list[float] = []

    def hup(daemon: Daemon) -> None:
        config.write_text(big.read_text())
        requested.append(time.monotonic())
        daemon.reload_requested = True  # what the SIGHUP handler does

    actions: list[tuple[float, Callable[[Daemon], None]]] = [(2.0, hup)]
    notifier = _ReadyTimes()
    settings = DaemonSettings(config=str(config), vehicle=str(vehicle), interface="virtual",
                              channel=virtual_channel(), health_interval=1e9)
    run = run_virtual(messages, settings, notifier=notifier, actions=actions,
                      install_signals=False)
    times = np.array([m.timestamp for m in run.captured if m.arbitration_id == 0x300])
    reloaded = notifier.ready_at[-1] - requested[0] if len(notifier.ready_at) > 1 else float("nan")
    print(f"SIGHUP, 10,000-message DBC: parse {parse:.2f} s (a reload in the tick stops the "
          f"frames that long); in the background: reloaded after {reloaded:.2f} s "
          f"({run.daemon.reloads} reload, {run.daemon.reload_failures} refused), longest gap "
          f"between SMO_Estimate frames {np.diff(times).max() * 1e3:.1f} ms, overruns "
          f"{run.daemon.overruns}/{run.daemon.ticks}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--million-ticks", type=int, default=1_000_000)
    parser.add_argument("--skip-rss", action="store_true")
    parser.add_argument("--skip-reload", action="store_true")
    args = parser.parse_args()
    config = load_default_can_config()
    drive = make_drive(MANEUVER)
    frames = list(drive_frames(drive, config))
    with tempfile.TemporaryDirectory() as directory:
        vehicle = Path(directory) / "v.toml"
        vehicle.write_text(vehicle_config_to_toml(vehicle_config_for(MANEUVER)))
        base = dict(vehicle=str(vehicle), interface="memory", channel="memory",
                    health_interval=1e9)

        # 1. per-tick cost on the in-memory bus
        ticks = int(100 * (drive.time[-1] - drive.time[0]))
        daemon = Daemon(DaemonSettings(**base, max_ticks=ticks),  # type: ignore[arg-type]
                        bus_factory=lambda **kw: MemoryBus(frames), events=EventLog())
        cpu = time.process_time()
        daemon.run()
        cpu = time.process_time() - cpu
        costs = np.array(daemon.costs._values[: min(daemon.ticks, daemon.costs._size)]) * 1e6
        print(f"per-tick cost, in-memory bus, 100 Hz (sleeping between ticks), {len(costs)} "
              f"ticks [us]: {percentiles(costs)}; process CPU {cpu / daemon.ticks * 1e6:.1f} us "
              f"per tick = {cpu / daemon.ticks * 100 * 100:.2f}% of a core at 100 Hz "
              f"(estimator steps {daemon.processor.counters.estimator_steps})")

        # 2 + 3. jitter and latency on the virtual bus, real time
        messages = [can.Message(timestamp=t, arbitration_id=i, data=d, is_extended_id=x)
                    for t, i, d, x in frames if t < 8.0]
        for rate in (100.0, 500.0):
            settings = DaemonSettings(vehicle=str(vehicle), interface="virtual",
                                      channel=virtual_channel(), rate=rate, health_interval=1e9,
                                      record_ticks=int(rate * 10))
            run = run_virtual(messages, settings, install_signals=False)
            starts = np.array(run.daemon.tick_starts[: min(run.daemon.ticks, settings.record_ticks)])
            jitter = np.abs(np.diff(starts) - 1.0 / rate) * 1e6
            costs = np.array(run.daemon.costs._values[: min(run.daemon.ticks, 2048)]) * 1e6
            latency = []
            last_input = None
            end_of_inputs = max(m.timestamp for m in run.captured if m.arbitration_id == 0x130)
            for m in run.captured:
                if m.arbitration_id == 0x300:
                    if last_input is not None and m.timestamp <= end_of_inputs:
                        latency.append((m.timestamp - last_input) * 1e3)
                elif m.arbitration_id in (0x0C5, 0x130, 0x1B0):
                    last_input = m.timestamp
            print(f"virtual bus {rate:5.0f} Hz: period jitter [us] {percentiles(jitter)}; "
                  f"tick cost [us] {percentiles(costs)}; overruns {run.daemon.overruns}/"
                  f"{run.daemon.ticks}; input->output latency [ms] "
                  f"{percentiles(np.array(latency))}")

        # 4. memory after start and after a million ticks
        if not args.skip_rss:
            daemon = Daemon(DaemonSettings(**base, rate=1e6,  # type: ignore[arg-type]
                                           max_ticks=args.million_ticks),
                            bus_factory=lambda **kw: MemoryBus(frames, cyclic=True),
                            events=EventLog(interval=3600.0))
            daemon.bus.open()
            rss_start = rss_mb()
            start = time.perf_counter()
            daemon.bus.close()
            daemon.run()
            seconds = time.perf_counter() - start
            print(f"RSS after start {rss_start:.1f} MB, after {daemon.ticks:,} ticks "
                  f"{rss_mb():.1f} MB ({seconds:.0f} s, {daemon.ticks / seconds:,.0f} ticks/s "
                  f"back to back, p50 cost {statistics.median(daemon.costs._values) * 1e6:.1f} us)")

        # 5. a reload of a big DBC while running (last: it leaves the big DBC's pages behind)
        if not args.skip_reload:
            bench_reload(vehicle, messages, Path(directory))


if __name__ == "__main__":
    main()
