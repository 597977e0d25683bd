"""Run every ``benchmarks/bench_*.py`` in turn, each in its own interpreter, and print one table.

One process per benchmark keeps their imports, caches and memory apart; they run one after
the other because the machine's cores are shared.  Each benchmark prints its figures as rows
(:mod:`table`); this script gathers them into one Markdown table, prints it, and writes it as
JSON to ``benchmarks/results/bench-<UTC time>.json`` (with the machine's load and core count).
Arguments after ``--`` go to every benchmark.  Exit status: 0 if every benchmark exited 0.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path

from table import Row, format_table, parse_rows

HERE = Path(__file__).resolve().parent
#: Benchmarks left out of a plain ``run_all.py`` (``make bench``): run them by name.
ON_DEMAND = ("bench_endings",)
RESULTS = HERE / "results"


def run_one(bench: Path, extra: list[str]) -> tuple[int, float, list[Row]]:
    """Run one benchmark, echoing its output, and return its status, wall time and rows."""
    print(f"=== {bench.name}", flush=True)
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, str(bench), *extra], cwd=HERE.parent,
                          stdout=subprocess.PIPE, text=True)
    wall = time.perf_counter() - start
    print("\n".join(line for line in proc.stdout.splitlines()
                    if not line.startswith("BENCH-ROW ")), flush=True)
    return proc.returncode, wall, parse_rows(proc.stdout)


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    extra = args[args.index("--") + 1 :] if "--" in args else []
    only = args[: args.index("--")] if "--" in args else args
    benches = sorted(HERE.glob("bench_*.py"))
    if only:
        benches = [b for b in benches if any(name in b.stem for name in only)]
    else:  # the long stress runs only when named (``make bench-stress``)
        benches = [b for b in benches if b.stem not in ON_DEMAND]
    if not benches:
        print("no benchmarks found", file=sys.stderr)
        return 1
    load_before = os.getloadavg()
    statuses, rows = {}, []
    for bench in benches:
        code, wall, got = run_one(bench, extra)
        statuses[bench.name] = {"exit": code, "wall_s": round(wall, 1)}
        rows.extend(got)
    print("=== summary\n" + format_table(rows))
    RESULTS.mkdir(exist_ok=True)
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    out = RESULTS / f"bench-{stamp}.json"
    out.write_text(json.dumps({
        "when_utc": stamp, "cores": os.cpu_count(), "loadavg_before": load_before,
        "loadavg_after": os.getloadavg(), "benchmarks": statuses,
        "rows": [asdict(r) | {"ratio": r.ratio} for r in rows],
    }, indent=2))
    print(f"wrote {out.relative_to(HERE.parent)}")
    for name, st in statuses.items():
        if st["exit"]:
            print(f"{name}: exit {st['exit']}", file=sys.stderr)
    return 0 if all(st["exit"] == 0 for st in statuses.values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
