"""Trust benchmark: the SMO's slip angle bounds and road friction against the simulator's truth
(not a timed test).

Runs the SMO on the library's drives (every maneuver with a rear slip reference, or
``--drives NAME...``) with the noise of ``--seed``, prints per drive the coverage of the rear
and body slip bounds, the mean bound against the RMS error and their non-vacuity ratio
``mean bound / (2.5 RMS + 0.15 deg)``, road friction's given share and median error where
|true rear slip| > 4 deg, then the pooled coverage and the issue's goals, each PASS / FAIL
(``n/a``: no drive it speaks of). Draws one figure per drive (rear slip with its band,
road friction and friction utilization against the truth) into ``--figures``.

  python tools/trust_benchmark.py                          # every drive, seed 1
  python tools/trust_benchmark.py --seed 2 --figures out/trust --json out/trust.json
  python tools/trust_benchmark.py --drives slow_j_turn_snow lane_change_ice --no-figures

Exit status 0 when no goal fails, 1 when one does.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from smo_can.cli.progress import progress_bar
from smo_can.estimation.registry import make_estimator
from smo_can.io.drive_csv import Drive
from smo_can.io.estimate_csv import EstimateTrace
from smo_can.scoring.evaluate import run_estimator
from smo_can.scoring.trust import (
    FRICTION_SLIP,
    GoalResult,
    TrustScore,
    check_goals,
    pooled_coverage,
    score_trust,
)
from smo_can.sim.maneuvers import MANEUVERS, make_drive, vehicle_config_for

ESTIMATOR = "smo"


def evaluate(name: str, seed: int, figures: Path | None) -> TrustScore | None:
    """The SMO's trust score on one library drive (None without a rear slip reference)."""
    drive = make_drive(name, seed)
    if "rear_slip_angle" not in drive.reference:
        return None
    trace = run_estimator(make_estimator(ESTIMATOR, vehicle_config_for(name)), drive)
    if figures is not None:
        draw(drive, trace, figures / f"trust_{drive.name}.png")
    return score_trust(drive, trace)


def draw(drive: Drive, trace: EstimateTrace, path: Path) -> None:
    """Rear slip with its band against the reference; road friction and friction
    utilization against the truth (invalid samples blanked)."""
    valid = trace.valid > 0.5
    time = drive.time

    def shown(name: str, scale: float = 1.0) -> Any:
        return np.where(valid, scale * trace.columns[name], np.nan)

    deg = math.degrees(1.0)
    estimate, bound = shown("rear_slip_angle", deg), shown("rear_slip_angle_bound", deg)
    reference = np.degrees(drive.reference["rear_slip_angle"])
    sliding = np.abs(np.nan_to_num(drive.reference["rear_slip_angle"])) > FRICTION_SLIP
    fig, axes = plt.subplots(3, 1, figsize=(8.0, 6.6), sharex=True,
                             gridspec_kw={"height_ratios": [2.0, 1.0, 1.0]})
    ax = axes[0]
    ax.fill_between(time, estimate - bound, estimate + bound, color="C3", alpha=0.25, lw=0,
                    label="estimate +- bound")
    ax.plot(time, reference, "k", lw=1.5, label="reference")
    ax.plot(time, estimate, "C3", lw=1.0, label="SMO estimate")
    no_bound = "" if np.any(np.isfinite(bound)) else " (no bound given)"
    ax.set(ylabel="rear slip [deg]", title=f"{drive.name}: rear slip angle{no_bound}")
    for ax, name, truth, label in (
        (axes[1], "road_friction", "true_road_friction", "road friction [-]"),
        (axes[2], "friction_utilization", "true_friction_utilization", "utilization [-]"),
    ):
        ax.fill_between(time, 0.0, 1.0, where=sliding, transform=ax.get_xaxis_transform(),
                        color="0.9", lw=0, label="|true slip| > 4 deg")
        if truth in drive.extra:
            ax.plot(time, drive.extra[truth], "k", lw=1.5, label="truth")
        if name == "friction_utilization" and "true_lateral_friction_utilization" in drive.extra:
            ax.plot(time, drive.extra["true_lateral_friction_utilization"], color="0.5", lw=1.0,
                    ls="--", label="truth, lateral force only")
        values = shown(name)
        ax.plot(time, values, "C0", lw=1.0, label="SMO estimate")
        top = max(1.1, 1.3 * float(np.nanmax(np.append(values, drive.extra.get(truth, 0.0)))))
        ax.set(ylabel=label, ylim=(0.0, top))
    axes[2].set_xlabel("time [s]")
    for ax, columns in zip(axes, (1, 3, 4), strict=True):
        ax.grid(True)
        ax.legend(loc="upper left" if columns > 1 else "best", fontsize=7, ncol=columns)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _pct(value: float) -> str:
    return "-" if math.isnan(value) else f"{100.0 * value:.1f}"


def _num(value: float, digits: int = 2) -> str:
    return "-" if math.isnan(value) else f"{value:.{digits}f}"


def table(scores: list[TrustScore]) -> str:
    """One line per drive: coverage, bound vs RMS [deg], non-vacuity, friction."""
    header = (f"{'drive':34} {'n':>6} {'rear%':>6} {'body%':>6} {'nobnd':>6} "
              f"{'rbound':>6} {'rrms':>6} {'ratio':>6} {'bbound':>6} {'brms':>6} {'ratio':>6} "
              f"{'mu':>5} {'n>4':>5} {'given%':>6} {'mu err':>6} {'all%':>5} {'u err':>6}")
    lines = [header, "-" * len(header)]
    for s in scores:
        r, b, f = s.rear, s.body, s.friction
        lines.append(
            f"{s.drive:34} {r.samples:6d} {_pct(r.coverage):>6} {_pct(b.coverage):>6} "
            f"{r.unbounded:6d} {_num(math.degrees(r.mean_bound)):>6} "
            f"{_num(math.degrees(r.rms_error)):>6} {_num(r.non_vacuity):>6} "
            f"{_num(math.degrees(b.mean_bound)):>6} {_num(math.degrees(b.rms_error)):>6} "
            f"{_num(b.non_vacuity):>6} {_num(f.median_true):>5} {f.samples:5d} "
            f"{_pct(f.given_share):>6} {_num(f.median_error, 3):>6} "
            f"{_pct(f.overall_given_share):>5} {_num(f.utilization_median_error, 3):>6}")
    lines += [
        "n: scored samples (valid, at speed, reference); rear%/body%: |error| <= bound (a "
        "missing bound is not covered);",
        "nobnd: scored without a rear bound; r/b bound, rms [deg]; ratio: mean bound / "
        "(2.5 rms + 0.15 deg), <= 1 passes;",
        "mu: median true road friction; n>4: samples with |true rear slip| > 4 deg; given%, "
        "mu err: road_friction given there",
        "and its median |error|; all%: given on all samples; u err: median |friction "
        "utilization error|",
    ]
    return "\n".join(lines)


def goal_lines(goals: list[GoalResult]) -> list[str]:
    """Each goal as PASS / FAIL / n/a with its detail."""
    mark = {True: "PASS", False: "FAIL", None: "n/a "}
    return [f"  {mark[g.passed]}  {g.goal}: {g.detail}" for g in goals]


def _json_safe(value: Any) -> Any:
    """NaN as null, so that the JSON is strict."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_json_safe(v) for v in value]
    return value


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--drives", nargs="+", metavar="NAME", choices=list(MANEUVERS),
                        help="library maneuvers (default: every one with a rear slip "
                             "reference)")
    parser.add_argument("--seed", type=int, default=1, help="the drives' noise seed")
    parser.add_argument("--figures", default="docs/figures", metavar="DIR",
                        help="where trust_<drive>.png go (default docs/figures)")
    parser.add_argument("--no-figures", action="store_true", help="draw no figures")
    parser.add_argument("--json", metavar="PATH", help="write the scores and goals as JSON")
    parser.add_argument("--jobs", type=int, default=2, help="parallel processes")
    args = parser.parse_args(argv)
    names = args.drives or list(MANEUVERS)
    figures = None if args.no_figures else Path(args.figures)
    if figures is not None:
        figures.mkdir(parents=True, exist_ok=True)
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool, \
            progress_bar(total=len(names), desc="drives", unit=" drive") as bar:
        futures = [pool.submit(evaluate, name, args.seed, figures) for name in names]
        for future in as_completed(futures):
            future.result()
            bar.update(1)
        results = [future.result() for future in futures]
    scores = [score for score in results if score is not None]
    skipped = [name for name, score in zip(names, results, strict=True) if score is None]
    print(f"trust of the {ESTIMATOR} on {len(scores)} drives, seed {args.seed}"
          + (f" (no rear slip reference: {', '.join(skipped)})" if skipped else ""))
    print(table(scores))
    rear, body = pooled_coverage(scores, "rear"), pooled_coverage(scores, "body")
    print(f"pooled coverage: rear {_pct(rear.coverage)}% of {rear.samples} samples "
          f"({rear.unbounded} without a bound), body {_pct(body.coverage)}% of {body.samples} "
          f"({body.unbounded} without a bound)")
    goals = check_goals(scores)
    print("goals:")
    print("\n".join(goal_lines(goals)))
    if figures is not None:
        print(f"figures: {figures}/trust_<drive>.png")
    if args.json:
        report = {
            "estimator": ESTIMATOR, "seed": args.seed,
            "drives": [dict(dataclasses.asdict(s), low_mu=s.low_mu) for s in scores],
            "pooled": {"rear": dataclasses.asdict(rear), "body": dataclasses.asdict(body)},
            "goals": [dataclasses.asdict(g) for g in goals],
        }
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(_json_safe(report), indent=1) + "\n", encoding="utf-8")
        print(f"wrote {path}")
    return 1 if any(g.passed is False for g in goals) else 0


if __name__ == "__main__":
    sys.exit(main())
