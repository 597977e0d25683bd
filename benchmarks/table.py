"""One row of ``make bench``'s table: a figure, the baseline measured in the same run, the ratio.

Each benchmark prints its rows with :func:`emit` (one JSON object per line behind a marker), and
``run_all.py`` collects them from every benchmark's output into one table, printed and written
as JSON to ``benchmarks/results/``.  A ratio above 1 always means "better than the baseline":
for times (lower is better) it is baseline / value.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass

MARKER = "BENCH-ROW "


@dataclass(frozen=True)
class Row:
    """One measured figure against its baseline."""

    benchmark: str
    figure: str
    value: float
    unit: str
    baseline: str
    baseline_value: float
    higher_is_better: bool = True
    note: str = ""

    @property
    def ratio(self) -> float:
        """How many times better than the baseline (> 1: better)."""
        if not (self.value > 0 and self.baseline_value > 0):
            return math.nan
        if self.higher_is_better:
            return self.value / self.baseline_value
        return self.baseline_value / self.value


def emit(benchmark: str, figure: str, value: float, unit: str, baseline: str,
         baseline_value: float, *, higher_is_better: bool = True, note: str = "") -> Row:
    """Print one row for ``run_all.py`` (and return it)."""
    row = Row(benchmark, figure, float(value), unit, baseline, float(baseline_value),
              higher_is_better, note)
    print(MARKER + json.dumps(asdict(row)), flush=True)
    return row


def parse_rows(text: str) -> list[Row]:
    """The rows a benchmark printed, in order."""
    rows = []
    for line in text.splitlines():
        if line.startswith(MARKER):
            rows.append(Row(**json.loads(line[len(MARKER):])))
    return rows


def _num(x: float) -> str:
    if not math.isfinite(x):
        return "-"
    if abs(x) >= 100:
        return f"{x:,.0f}"
    return f"{x:.3g}"


def format_table(rows: list[Row]) -> str:
    """The rows as one Markdown table (what the README's Speed section shows)."""
    lines = ["| benchmark | figure | value | baseline (same run) | ratio |",
             "|---|---|---|---|---|"]
    for r in rows:
        note = f" ({r.note})" if r.note else ""
        lines.append(f"| {r.benchmark} | {r.figure}{note} | {_num(r.value)} {r.unit} | "
                     f"{r.baseline}: {_num(r.baseline_value)} {r.unit} | {r.ratio:.2f} |")
    return "\n".join(lines)
