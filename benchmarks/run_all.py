"""Run every ``benchmarks/bench_*.py`` in turn, each in its own interpreter, and summarise.

One process per benchmark keeps their imports, caches and memory apart; they run one after
the other because the machine's cores are shared.  Arguments after ``--`` go to every
benchmark.  Exit status: 0 if every benchmark exited 0, else 1.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    extra = args[args.index("--") + 1 :] if "--" in args else []
    only = args[: args.index("--")] if "--" in args else args
    benches = sorted(HERE.glob("bench_*.py"))
    if only:
        benches = [b for b in benches if any(name in b.stem for name in only)]
    if not benches:
        print("no benchmarks found", file=sys.stderr)
        return 1
    results: list[tuple[str, int, float]] = []
    for bench in benches:
        print(f"=== {bench.name}", flush=True)
        start = time.perf_counter()
        code = subprocess.call([sys.executable, str(bench), *extra], cwd=HERE.parent)
        results.append((bench.name, code, time.perf_counter() - start))
        print(flush=True)
    print("=== summary")
    for name, code, wall in results:
        print(f"{name:40s} {'ok' if code == 0 else f'exit {code}':>8s} {wall:8.1f} s")
    return 0 if all(code == 0 for _, code, _ in results) else 1


if __name__ == "__main__":
    raise SystemExit(main())
