"""Accuracy benchmark: every estimator over every drive (not a timed test).

Prints one table (rear and body slip RMS/peak error [deg], bias RMS error
[m/s^2]) per drive and estimator, writes it as Markdown and JSON, and draws
the paper-style figures (measured vs estimated rear slip, SMO and F&W side
by side, like Figs. 5.2/5.3) as PNG.

  python tools/accuracy_benchmark.py                 # the simulated library
  python tools/accuracy_benchmark.py --drives DIR    # logged-drive CSVs (+ .toml beside each)
  python tools/accuracy_benchmark.py --markdown docs/accuracy.md   # also the table, its header
                                                     # naming the command and the commit
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from smo_can.cli.common import load_vehicle, score_table
from smo_can.cli.progress import progress_bar
from smo_can.estimation.registry import ESTIMATORS, make_estimator
from smo_can.estimation.vehicle import VehicleConfig
from smo_can.io.drive_csv import Drive, read_drive_csv
from smo_can.io.estimate_csv import EstimateTrace
from smo_can.io.vehicle_toml import vehicle_beside
from smo_can.scoring.evaluate import DriveScore, run_estimator, score_trace
from smo_can.sim.maneuvers import MANEUVERS, make_drive, vehicle_config_for
from smo_can.testing.scripts import written_by

FIGURE_ESTIMATORS = ("smo", "fw")


def load(source: str) -> tuple[Drive, VehicleConfig]:
    """A library maneuver by name, or a CSV path (vehicle TOML beside it, else the default)."""
    if source in MANEUVERS:
        return make_drive(source), vehicle_config_for(source)
    return read_drive_csv(Path(source)), load_vehicle(vehicle_beside(source))


def evaluate(source: str, figures: Path | None) -> list[DriveScore]:
    """Score every estimator on one drive; draw its figure when asked."""
    drive, config = load(source)
    traces: dict[str, EstimateTrace] = {
        name: run_estimator(make_estimator(name, config), drive) for name in ESTIMATORS
    }
    if figures is not None and "rear_slip_angle" in drive.reference:
        draw(drive, traces, figures / f"rear_slip_{drive.name}.png",
             reference_label(simulated=source in MANEUVERS))
    return [score_trace(drive, trace, name) for name, trace in traces.items()]


def reference_label(*, simulated: bool) -> str:
    """The figures' name for the reference: a library drive's is the simulator's truth,
    a logged drive's what its reference sensor measured."""
    return "reference (simulator truth)" if simulated else "reference (measured)"


def draw(drive: Drive, traces: dict[str, EstimateTrace], path: Path,
         label: str = "reference") -> None:
    """Reference vs estimated rear slip, one panel per estimator (paper Figs. 5.2/5.3)."""
    fig, axes = plt.subplots(1, len(FIGURE_ESTIMATORS), figsize=(11, 3.4), sharey=True)
    measured = np.degrees(drive.reference["rear_slip_angle"])
    for ax, name in zip(axes, FIGURE_ESTIMATORS, strict=True):
        trace = traces[name]
        estimate = np.where(trace.valid > 0.5, np.degrees(trace.columns["rear_slip_angle"]), np.nan)
        ax.plot(drive.time, measured, "k", lw=2, label=label)
        ax.plot(drive.time, estimate, "C3" if name == "smo" else "C0",
                label=f"{'SMO' if name == 'smo' else 'F&W'} estimate")
        ax.set(xlabel="time [s]", title=f"{drive.name}: {'SMO' if name == 'smo' else 'F&W'}")
        ax.grid(True)
        ax.legend(loc="best", fontsize=8)
    axes[0].set_ylabel("rear axle side slip angle [deg]")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--drives", help="directory of logged-drive CSVs instead of the library")
    parser.add_argument("--only", help="comma-separated maneuver names (library only)")
    parser.add_argument("-o", "--output", default="out/accuracy", help="output directory")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument("--jobs", type=int, default=2, help="parallel processes")
    parser.add_argument("--markdown", metavar="FILE",
                        help="also write the table to FILE, headed by the command and the commit")
    args = parser.parse_args(argv)
    if args.drives:
        sources = [str(p) for p in sorted(Path(args.drives).glob("*.csv"))]
        if not sources:
            print(f"no *.csv drives in {args.drives}", file=sys.stderr)
            return 2
    else:
        sources = args.only.split(",") if args.only else list(MANEUVERS)
    out = Path(args.output)
    figures = None if args.no_figures else out / "figures"
    if figures is not None:
        figures.mkdir(parents=True, exist_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    # a progress bar on a terminal's stderr (drives done / all), quiet in a pipe or a CI log
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool, \
            progress_bar(total=len(sources), desc="drives", unit=" drive") as bar:
        futures = [pool.submit(evaluate, source, figures) for source in sources]
        for future in as_completed(futures):
            future.result()
            bar.update(1)
        results = [future.result() for future in futures]
    scores = [s for per_drive in results for s in per_drive]
    print(score_table(scores))
    (out / "accuracy.md").write_text(score_table(scores, markdown=True) + "\n", encoding="utf-8")
    (out / "accuracy.json").write_text(
        json.dumps([dataclasses.asdict(s) for s in scores], indent=1, allow_nan=True) + "\n",
        encoding="utf-8",
    )
    print(f"wrote {out / 'accuracy.md'}, {out / 'accuracy.json'}"
          + ("" if figures is None else f" and figures in {figures}/"))
    if args.markdown:
        given = sys.argv[1:] if argv is None else argv
        command = " ".join(["python tools/accuracy_benchmark.py", *map(shlex.quote, given)])
        title = f"the drives of {args.drives}" if args.drives else "the simulated drives"
        write_page(Path(args.markdown), markdown_page(command, title, scores))
        print(f"wrote {args.markdown}")
    return 0


KEEP_BELOW = "<!-- Written by hand below this line: kept when the table above is rewritten. -->"
"""A line in the page: what follows it (docs/accuracy.md's robustness and trust sections) is
kept when the tool rewrites the table."""


def write_page(path: Path, page: str) -> None:
    """Write ``page`` to ``path``, keeping what an existing file holds from ``KEEP_BELOW``."""
    kept = ""
    if path.exists():
        text = path.read_text(encoding="utf-8")
        at = text.find(KEEP_BELOW)
        if at >= 0:
            kept = "\n" + text[at:]
    path.write_text(page + kept, encoding="utf-8")


def markdown_page(command: str, title: str, scores: list[DriveScore]) -> str:
    """The table as a page of its own, headed by the command that wrote it and the commit."""
    return (f"# Accuracy on {title}\n\n{written_by(command)} Error of each "
            "estimator against the drive's reference: rear and body slip angle RMS / peak "
            "[deg], lateral acceleration bias RMS [m/s^2], and the share of rows scored "
            "(a valid estimate at 5 m/s or more).\n\n"
            + score_table(scores, markdown=True) + "\n")


if __name__ == "__main__":
    sys.exit(main())
