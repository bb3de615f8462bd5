"""sha256 of every output of ``smo-can replay`` over a set of logs (a check, not a test).

A change meant to leave the replay's outputs as they were (streaming them, a faster hot
path) must leave every line of this output as it was: run it on both trees and diff.

The logs are made once in DIR (kept, so both trees replay the very same files): the
bundled ``slow_j_turn_snow.log`` (with its vehicle TOML), the timestamp cases of
``tools/timestamp_cases.py``, the two logs ``tools/bench_replay.py`` times (our DBC, and
the RAV4 bus with 3/4 of its frames unmapped), the one-second drive of
``tests/test_can_logs.py`` in every format python-can writes, and three library maneuvers
(with reference frames: the score table). Each is replayed by the CLI in a process of its
own with ``--csv`` and ``-o`` (and variants: another estimator, rate, output format,
stdout, several logs at once); each line is the run, an output and its digest, the
summary printed (the timing in it masked) counting as an output. What differs from run to
run on the same tree is masked: a gzip header's mtime (the digest is of the content), the
TRC header's temporary file name.

  python tools/replay_hashes.py DIR > new.txt   # the same on the old tree, then diff
"""

from __future__ import annotations

import argparse
import gzip
import hashlib
import importlib.util
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

from smo_can.can.config import load_default_can_config
from smo_can.can.drive_log import drive_frames
from smo_can.io.drive_csv import Drive
from smo_can.io.logs import frame
from smo_can.io.vehicle_toml import vehicle_config_to_toml
from smo_can.sim.maneuvers import make_drive, vehicle_config_for
from smo_can.testing.capture import bus_frames, with_periods, write_capture
from smo_can.testing.scripts import load_script

TOOLS = Path(__file__).resolve().parent
BUNDLED = TOOLS.parent / "smo_can" / "data" / "drives" / "slow_j_turn_snow.log"
FORMATS = (".log", ".asc", ".blf", ".csv", ".trc", ".db", ".log.gz", ".csv.gz", ".trc.gz",
           ".asc.gz") + ((".mf4",) if importlib.util.find_spec("asammdf") else ())
MANEUVERS = ("wide_lane_change_low_mu", "slalom_bank_high_mu", "standstill_drive_off_stop")
TIMING = re.compile(r"in \d+\.\d+ s \([\d,]+ ticks/s\)")
"""The wall-clock part of a summary line (masked)."""
TEMPORARY = re.compile(rb";   \S*-tmp-[0-9a-f]+\.trc")
"""The TRC header's line naming the file written: the output's random temporary name."""


def _tool(name: str) -> object:
    return load_script(TOOLS / f"{name}.py")


def _small_drive() -> Drive:
    t = np.arange(0.0, 1.0, 0.01)
    return Drive(t, 0.1 * np.sin(t), 0.05 * np.sin(t), 2.0 * np.sin(t), -0.5 + 0 * t,
                 12.0 + t, reference={"rear_slip_angle": 0.01 * np.sin(t)}, name="d")


def make_logs(directory: Path) -> None:
    """Write every log (and vehicle TOML) into ``directory``."""
    config = load_default_can_config()
    shutil.copy(BUNDLED, directory / BUNDLED.name)
    shutil.copy(BUNDLED.with_suffix(".toml"), directory / BUNDLED.with_suffix(".toml").name)
    cases = _tool("timestamp_cases")
    for case in cases.CASES[1:]:  # type: ignore[attr-defined]
        (directory / f"ts_{case}.log").write_text(
            "\n".join(cases.case_lines(case)) + "\n")  # type: ignore[attr-defined]
    bench = _tool("bench_replay")
    name = "continuous_lane_changes_snow"
    drive = bench.repeat_drive(make_drive(name), 2.0)  # type: ignore[attr-defined]
    write_capture([frame(i, d, t, "can0", is_extended_id=x)
                   for t, i, d, x in drive_frames(drive, config)], directory / "bench_drive.log")
    (directory / "bench_drive.toml").write_text(vehicle_config_to_toml(vehicle_config_for(name)))
    toyota = with_periods(bench.TOYOTA, bench.TOYOTA_PERIODS)  # type: ignore[attr-defined]
    write_capture(bus_frames(drive, toyota, bench.BUSY),  # type: ignore[attr-defined]
                  directory / "bench_toyota.log")
    small = list(drive_frames(_small_drive(), config))
    for suffix in FORMATS:
        write_capture([frame(i, d, 1_700_000_000.0 + t, "can0", is_extended_id=x)
                       for t, i, d, x in small],
                      directory / f"format{suffix}")
    for name in MANEUVERS:
        write_capture([frame(i, d, t, "can0", is_extended_id=x)
                       for t, i, d, x in drive_frames(make_drive(name), config)],
                      directory / f"{name}.log")
        (directory / f"{name}.toml").write_text(vehicle_config_to_toml(vehicle_config_for(name)))


def runs(directory: Path) -> list[tuple[str, list[str]]]:
    """(label, replay arguments with OUT/ for the output directory) of every run."""
    out: list[tuple[str, list[str]]] = []
    logs = sorted(p.name for p in directory.iterdir() if not p.name.endswith(".toml"))
    for log in logs:
        out.append((log, [log, "--csv", "OUT/est.csv", "-o", "OUT/frames.log"]))
    toyota = str(_tool("bench_replay").TOYOTA)  # type: ignore[attr-defined]
    out += [
        ("toyota config", ["bench_toyota.log", "--config", toyota, "--csv", "OUT/est.csv",
                           "-o", "OUT/frames.log"]),
        ("linear", ["wide_lane_change_low_mu.log", "--estimator", "linear", "--csv",
                    "OUT/est.csv", "-o", "OUT/frames.log"]),
        ("rate 80", ["slow_j_turn_snow.log", "--rate", "80", "--csv", "OUT/est.csv"]),
        ("max-gap 60", ["ts_sparse.log", "--max-gap", "60", "--csv", "OUT/est.csv"]),
        ("csv stdout", ["slow_j_turn_snow.log", "--csv", "-", "-o", "OUT/frames.log"]),
        ("frames stdout", ["slow_j_turn_snow.log", "--csv", "OUT/est.csv", "-o", "-"]),
        ("no outputs", ["slow_j_turn_snow.log"]),
        ("several logs", ["slow_j_turn_snow.log", "wide_lane_change_low_mu.log",
                          "format.blf", "--csv", "OUT/csv", "-o", "OUT/frames", "--jobs", "2"]),
    ]
    out += [(f"-o {suffix}", ["slow_j_turn_snow.log", "-o", f"OUT/frames{suffix}"])
            for suffix in (".blf", ".csv", ".trc", ".log.gz", ".db")]
    return out


def digest(data: bytes) -> str:
    """The first 16 hex digits of the sha256."""
    return hashlib.sha256(data).hexdigest()[:16]


def content(path: Path) -> bytes:
    """An output's bytes but what differs from run to run: gzip's header (its mtime) and
    the TRC header's file name (a temporary one)."""
    data = path.read_bytes()
    if path.suffix == ".gz":
        data = gzip.decompress(data)
    if path.name.removesuffix(".gz").endswith(".trc"):
        data = TEMPORARY.sub(b";   <temporary>", data, count=1)
    return data


def run(directory: Path, label: str, arguments: list[str], scratch: Path
        ) -> tuple[list[str], str]:
    """One replay in a process of its own: (a line per output, the masked summary)."""
    shutil.rmtree(scratch, ignore_errors=True)
    scratch.mkdir()
    argv = [a.replace("OUT/", f"{scratch}/") for a in arguments]
    done = subprocess.run([sys.executable, "-m", "smo_can.cli.main", "replay", *argv],
                          cwd=directory, capture_output=True, env=dict(os.environ), check=False)
    lines = [f"{label:28} exit {done.returncode}"]
    summary = TIMING.sub("in <t>", done.stdout.decode() + "\n--stderr--\n"
                         + done.stderr.decode())
    lines.append(f"{label:28} {'summary':24} {digest(summary.encode())}")
    if "-" in argv:
        lines.append(f"{label:28} {'stdout':24} {digest(done.stdout)}")
    for path in sorted(p for p in scratch.rglob("*") if p.is_file()):
        lines.append(f"{label:28} {path.relative_to(scratch)!s:24} "
                     f"{digest(content(path))}")
    return lines, summary


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("directory", type=Path, help="where the logs are (made if empty)")
    parser.add_argument("--summaries", type=Path, help="also write the masked summaries here")
    args = parser.parse_args()
    args.directory = args.directory.resolve()  # the replays run in it: OUT/ must be absolute
    args.directory.mkdir(parents=True, exist_ok=True)
    if not any(args.directory.iterdir()):
        make_logs(args.directory)
    scratch = args.directory.parent / (args.directory.name + ".out")
    summaries = []
    for label, arguments in runs(args.directory):
        lines, summary = run(args.directory, label, arguments, scratch)
        print("\n".join(lines), flush=True)
        summaries.append(f"=== {label}\n{summary}")
    shutil.rmtree(scratch, ignore_errors=True)
    if args.summaries is not None:
        args.summaries.write_text("\n".join(summaries))


if __name__ == "__main__":
    main()
