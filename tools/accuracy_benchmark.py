"""Accuracy benchmark: every estimator over every drive (not a timed test).

Prints one table (rear and body slip RMS/peak error [deg], bias RMS error
[m/s^2]) per drive and estimator, writes it as Markdown and JSON, and draws
the paper-style figures (measured vs estimated rear slip, SMO and F&W side
by side, like Figs. 5.2/5.3) as PNG.

  python tools/accuracy_benchmark.py                 # the simulated library
  python tools/accuracy_benchmark.py --drives DIR    # logged-drive CSVs (+ .toml beside each)
"""

from __future__ import annotations

import argparse
import dataclasses
import json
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
from smo_can.scoring.evaluate import DriveScore, run_estimator, score_trace
from smo_can.sim.maneuvers import MANEUVERS, make_drive, vehicle_config_for

FIGURE_ESTIMATORS = ("smo", "fw")


def load(source: str) -> tuple[Drive, VehicleConfig]:
    """A library maneuver by name, or a CSV path (vehicle TOML beside it, else the default)."""
    if source in MANEUVERS:
        return make_drive(source), vehicle_config_for(source)
    path = Path(source)
    toml = path.with_suffix(".toml")
    return read_drive_csv(path), load_vehicle(toml if toml.exists() else None)


def evaluate(source: str, figures: Path | None) -> list[DriveScore]:
    """Score every estimator on one drive; draw its figure when asked."""
    drive, config = load(source)
    traces: dict[str, EstimateTrace] = {
        name: run_estimator(make_estimator(name, config), drive) for name in ESTIMATORS
    }
    if figures is not None and "rear_slip_angle" in drive.reference:
        draw(drive, traces, figures / f"rear_slip_{drive.name}.png")
    return [score_trace(drive, trace, name) for name, trace in traces.items()]


def draw(drive: Drive, traces: dict[str, EstimateTrace], path: Path) -> None:
    """Measured vs estimated rear slip, one panel per estimator (paper Figs. 5.2/5.3)."""
    fig, axes = plt.subplots(1, len(FIGURE_ESTIMATORS), figsize=(11, 3.4), sharey=True)
    measured = np.degrees(drive.reference["rear_slip_angle"])
    for ax, name in zip(axes, FIGURE_ESTIMATORS, strict=True):
        trace = traces[name]
        estimate = np.where(trace.valid > 0.5, np.degrees(trace.columns["rear_slip_angle"]), np.nan)
        ax.plot(drive.time, measured, "k", lw=2, label="measured (reference)")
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
