"""Daemon performance: per-tick cost, loop jitter, input-to-output latency, memory.

1. Per-tick cost (drain + decode + estimate + encode + send) p50/p99 [us]: the loop on an
   in-memory bus (a deque standing in for the kernel socket, so the figure is the daemon's
   own code), fed with a drive's frames at their recorded times, 100 Hz.
2. Loop period jitter p50/p99 [us] at 100 Hz and 500 Hz on python-can's virtual bus with a
   real-time player thread (the virtual bus deep-copies every frame per receiver: this is
   the pessimistic in-process case).
3. Latency from the last input frame before an output frame to that output frame [ms].
4. RSS after start and after 1,000,000 ticks (the in-memory bus, no sleeping).

Usage: python tools/bench_daemon.py [--million-ticks 1000000] [--skip-rss]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import can
import numpy as np

from smo_can.can.config import load_default_can_config
from smo_can.can.drive_log import frames_from_drive
from smo_can.daemon.events import EventLog
from smo_can.daemon.harness import run_virtual, virtual_channel
from smo_can.daemon.loop import Daemon, DaemonSettings
from smo_can.sim.maneuvers import make_drive, vehicle_config_for
from smo_can.vehicle import vehicle_config_to_toml

MANEUVER = "continuous_lane_changes_snow"


class MemoryBus(can.BusABC):
    """Frames arrive at their scheduled time (or cyclically, ``cyclic``); sends are counted."""

    def __init__(self, frames: list[tuple[float, int, bytes]], *, cyclic: bool = False,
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
            t, i, data = frames[self._next % len(frames)]
            self._next += 1
            return can.Message(arbitration_id=i, data=data, is_extended_id=False), True
        now = time.monotonic() - self._start
        if self._next < len(frames) and frames[self._next][0] <= now:
            t, i, data = frames[self._next]
            self._next += 1
            return can.Message(timestamp=t, arbitration_id=i, data=data,
                               is_extended_id=False), True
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--million-ticks", type=int, default=1_000_000)
    parser.add_argument("--skip-rss", action="store_true")
    args = parser.parse_args()
    config = load_default_can_config()
    drive = make_drive(MANEUVER)
    frames = list(frames_from_drive(drive, config))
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
        messages = [can.Message(timestamp=t, arbitration_id=i, data=d, is_extended_id=False)
                    for t, i, d in frames if t < 8.0]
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


if __name__ == "__main__":
    main()
