"""Replays of the bundled drive with broken timestamps (issue 31): ticks, rows, memory.

Each case is the bundled ``slow_j_turn_snow.log`` (or two of its frames) with its stamps
changed; it is replayed through ``smo-can replay``'s code in a process of its own, which
prints its ticks, valid ticks, dropped frames, bridges and peak memory (``ru_maxrss``):

  python tools/timestamp_cases.py                 # every case, one process each
  python tools/timestamp_cases.py two_frames --max-gap 60

  two_frames   two frames of one input message 5e5 s apart
  sparse       200 frames 9.9 s apart (under the default --max-gap)
  back_3s      frame 3000 stamped 3 s back
  ahead_3s     frame 3000 stamped 3 s ahead
  four_bad     every 500 frames, four stamped NaN, -5, inf, -inf
  clean        the log as it is
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

from smo_can.can.config import load_default_can_config
from smo_can.can.replay import MAX_GAP, replay_log
from smo_can.can.tick import TickProcessor
from smo_can.estimation.registry import make_estimator
from smo_can.io.vehicle_toml import load_default_vehicle_config

LOG = Path(__file__).resolve().parents[1] / "smo_can" / "data" / "drives" / "slow_j_turn_snow.log"
CASES = ("clean", "two_frames", "sparse", "back_3s", "ahead_3s", "four_bad")


def _stamped(line: str, stamp: float) -> str:
    return f"({stamp:.6f})" + line[line.index(")") + 1:]


def _stamp(line: str) -> float:
    return float(line[1:line.index(")")])


def case_lines(case: str) -> list[str]:
    """The candump lines of one case."""
    lines = LOG.read_text().splitlines()
    if case == "two_frames":
        first = lines[0]
        again = next(line for line in lines[1:] if line.split()[2][:3] == first.split()[2][:3])
        return [first, _stamped(again, _stamp(first) + 5e5)]
    if case == "sparse":
        return [_stamped(line, 9.9 * k) for k, line in enumerate(lines[:200])]
    if case in ("back_3s", "ahead_3s"):
        shift = -3.0 if case == "back_3s" else 3.0
        lines[2999] = _stamped(lines[2999], _stamp(lines[2999]) + shift)
    if case == "four_bad":
        bad = ("nan", "-5.000000", "inf", "-inf")
        for k in range(499, len(lines) - 4, 500):
            for j, stamp in enumerate(bad):
                lines[k + j] = f"({stamp})" + lines[k + j][lines[k + j].index(")") + 1:]
    return lines


def run_case(case: str, max_gap: float) -> str:
    """Replay one case here; its line of numbers."""
    vehicle = load_default_vehicle_config()
    processor = TickProcessor(load_default_can_config(), make_estimator("smo", vehicle),
                              rate=100.0, minimum_speed=vehicle.observer.minimum_speed)
    with tempfile.TemporaryDirectory() as directory:
        path = Path(directory) / f"{case}.log"
        path.write_text("\n".join(case_lines(case)) + "\n")
        result = replay_log(path, processor, max_gap=max_gap)
    dropped = getattr(result, "dropped", None)
    drops = (dict(dropped.counts) if dropped is not None
             else {"bad_timestamps": result.bad_timestamps})
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return (f"{case}: ticks {processor.counters.ticks}, rows {len(result.trace.time)}, "
            f"valid {int(result.trace.valid.sum())}, input-fault ticks "
            f"{processor.counters.input_fault_ticks}, bridges {len(result.discontinuities)}, "
            f"dropped {drops}, decoder rejects "
            f"{ {k: v for k, v in processor.decoder.counters.rejects.items() if v} }, "
            f"max RSS {rss:.0f} MB")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("case", nargs="?", choices=CASES)
    parser.add_argument("--max-gap", type=float, default=MAX_GAP)
    args = parser.parse_args()
    if args.case is not None:
        print(run_case(args.case, args.max_gap), flush=True)
        return
    for case in CASES:  # one process each: its own peak memory
        subprocess.run([sys.executable, __file__, case, "--max-gap", str(args.max_gap)],
                       check=False)


if __name__ == "__main__":
    main()
