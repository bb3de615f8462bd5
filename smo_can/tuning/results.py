"""The results of a sweep: one row per drive and combination, the ranking, the CSV."""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from smo_can.errors import ConfigError
from smo_can.tuning.grid import Combination, GridAxis
from smo_can.tuning.tasks import SCORE_COLUMNS, SCORED_QUANTITIES, STATISTICS


@dataclass(frozen=True)
class Metric:
    """What the combinations are ranked by: ``QUANTITY:rms|peak``, its mean over the drives."""

    quantity: str = "rear_slip_angle"
    statistic: str = "rms"

    @property
    def column(self) -> str:
        """The results column, e.g. ``rear_slip_angle_rms``."""
        return f"{self.quantity}_{self.statistic}"

    def __str__(self) -> str:
        return f"{self.quantity}:{self.statistic}"


def parse_metric(text: str) -> Metric:
    """``QUANTITY:rms|peak`` (e.g. ``body_slip_angle:peak``)."""
    quantity, _, statistic = text.partition(":")
    if quantity not in SCORED_QUANTITIES or statistic not in STATISTICS:
        raise ConfigError(f"{text!r}: expected QUANTITY:STATISTIC with QUANTITY one of "
                          f"{', '.join(SCORED_QUANTITIES)} and STATISTIC one of "
                          f"{', '.join(STATISTICS)} (e.g. rear_slip_angle:rms)")
    return Metric(quantity, statistic)


@dataclass(frozen=True)
class ResultRow:
    """One task's outcome: a drive scored with a combination, or why it failed."""

    drive: str
    combination: Combination
    scores: dict[str, float] = field(default_factory=dict)
    """:data:`~smo_can.tuning.tasks.SCORE_COLUMNS` in degrees (NaN: not scored)."""
    error: str = ""

    def value(self, column: str) -> float:
        """A score column (NaN for a failed row)."""
        return self.scores.get(column, math.nan)


@dataclass(frozen=True)
class Ranked:
    """One combination's standing."""

    combination: Combination
    mean: float
    """Mean of the metric over the drives that scored it (NaN: none did) [deg]."""
    scored: int
    """Drives with a finite metric."""
    worst_drive: str
    worst: float
    failed: int


def rank(rows: Sequence[ResultRow], combinations: Sequence[Combination], metric: Metric
         ) -> list[Ranked]:
    """The combinations from best to worst: most drives scored first, then the lowest mean
    of the metric; a tie keeps the grid order."""
    by_combination: dict[int, list[ResultRow]] = {c.index: [] for c in combinations}
    for row in rows:
        by_combination[row.combination.index].append(row)
    ranked = []
    for combination in combinations:
        own = by_combination[combination.index]
        values = [(row.value(metric.column), row.drive) for row in own]
        finite = [(v, d) for v, d in values if math.isfinite(v)]
        mean = math.fsum(v for v, _ in finite) / len(finite) if finite else math.nan
        worst, worst_drive = max(finite, key=lambda item: item[0]) if finite else (math.nan, "-")
        ranked.append(Ranked(combination, mean, len(finite), worst_drive, worst,
                             sum(1 for row in own if row.error)))
    return sorted(ranked, key=lambda r: (-r.scored, r.mean if r.scored else math.inf,
                                         r.combination.index))


def results_header(axes: Sequence[GridAxis]) -> list[str]:
    """``drive``, the grid keys as given, the score columns, ``error``."""
    return ["drive", *(axis.key for axis in axes), *SCORE_COLUMNS, "error"]


def _cell(value: float) -> str:
    return repr(value) if math.isfinite(value) else ""


def write_results_csv(rows: Sequence[ResultRow], axes: Sequence[GridAxis], path: str | Path) -> None:
    """The results CSV: one row per drive and combination (empty cell: not scored)."""
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(results_header(axes))
        for row in rows:
            writer.writerow([row.drive, *row.combination.texts(axes),
                             *(_cell(row.value(c)) for c in SCORE_COLUMNS), row.error])


def ranking_table(ranked: Sequence[Ranked], axes: Sequence[GridAxis], metric: Metric, drives: int,
                  top: int = 0) -> str:
    """The ranking as text, best first (``top`` > 0: only that many)."""
    shown = ranked[:top] if top > 0 else ranked
    header = ["rank", *(axis.key for axis in axes), f"mean {metric.column} [deg]", "scored",
              "worst drive", "worst [deg]"]
    rows = [
        [str(i), *r.combination.texts(axes), f"{r.mean:.4f}" if r.scored else "-",
         f"{r.scored}/{drives}" + (f" ({r.failed} failed)" if r.failed else ""),
         r.worst_drive, f"{r.worst:.4f}" if r.scored else "-"]
        for i, r in enumerate(shown, start=1)
    ]
    widths = [max(len(row[k]) for row in [header, *rows]) for k in range(len(header))]
    left = {len(header) - 2}
    lines = ["  ".join(cell.ljust(w) if k in left else cell.rjust(w)
                       for k, (cell, w) in enumerate(zip(row, widths, strict=True))).rstrip()
             for row in [header, *rows]]
    if len(shown) < len(ranked):
        lines.append(f"... {len(ranked) - len(shown)} more combinations in the results CSV")
    return "\n".join(lines)
