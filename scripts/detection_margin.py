"""The fault diagnosis's detection statistic on healthy runs and on small liquid OFCs.

The statistic is the penalised log-likelihood ratio of the best fault hypothesis against the
healthy model, :attr:`gra_observer.diagnosis.Diagnoser.ratio`, taken after every evaluation of
the bank; a fault is declared after ``confirm`` evaluations in a row over ``detect`` (60).
This prints, on the monolithic FTC loop of ``gra-sil identify``'s cases:

* ``healthy FIRST COUNT``: the largest value of each healthy run of seeds FIRST..FIRST+COUNT-1
  (pick seeds the study does not use): the false-alarm margin;
* ``small``: for every OFC below 1 deg of the study's seed-1 draw, the median and largest value
  in the 2 s after its onset, and when it was declared.

Usage: ``python scripts/detection_margin.py healthy 30000 50 [--probe]`` or
``python scripts/detection_margin.py small [--probe]`` (``--probe``: the 1 deg probing signal).
A measurement behind the README's "Fault diagnosis" section, not a test.
"""

from __future__ import annotations

import math
import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import gra_observer.diagnosis as diagnosis  # noqa: E402
from gra_contract.scenario import load_scenario  # noqa: E402
from gra_plant.runtime import plant_models  # noqa: E402
from gra_sil import identify  # noqa: E402
from gra_sil.loop import run  # noqa: E402

#: (time, statistic, declared surface) after every evaluation of the current run.
TRACE: list[tuple[float, float, int | None]] = []
_evaluate = diagnosis.Diagnoser._evaluate


def _traced(self: diagnosis.Diagnoser, t_now: float) -> None:
    _evaluate(self, t_now)
    TRACE.append((t_now, self.ratio, self.surface))


def _run(case: identify.Case, base, models, probe: float) -> None:
    TRACE.clear()
    run(identify.case_scenario(base, case, probe), "ftc", models=models)


def main(argv: list[str]) -> int:
    diagnosis.Diagnoser._evaluate = _traced
    base = load_scenario("normal")
    models = plant_models(base)
    probe = math.radians(1.0) if "--probe" in argv else 0.0
    args = [a for a in argv if a != "--probe"]
    if args[:1] == ["healthy"] and len(args) == 3:
        first, count = int(args[1]), int(args[2])
        largest = []
        for seed in range(first, first + count):
            _run(identify.Case(0, seed, "", "none"), base, models, probe)
            largest.append(max(r for _, r, _ in TRACE))
            if any(s is not None for _, _, s in TRACE):
                print(f"seed {seed}: a fault was declared")
        top = np.array(largest)
        print(f"healthy seeds {first}..{first + count - 1}: largest {top.max():.1f}, p99 "
              f"{np.percentile(top, 99):.1f}, median {np.median(top):.1f}")
        return 0
    if args == ["small"]:
        for case in identify.draw_cases(204, 100, 1):
            if not case.kind.startswith("ofc") or case.amplitude >= math.radians(1.0):
                continue
            _run(case, base, models, probe)
            after = [x for x in TRACE if case.onset <= x[0] < case.onset + 2.0]
            ratios = np.array([r for _, r, _ in after])
            declared = next((t - case.onset for t, _, s in TRACE
                             if t >= case.onset and s is not None), None)
            print(f"case {case.index:3d} {case.surface:3s} {case.kind:10s} "
                  f"{math.degrees(case.amplitude):.2f} deg {case.frequency:.2f} Hz: median "
                  f"{np.median(ratios):7.1f}, largest {ratios.max():7.1f}; declared after "
                  + ("never" if declared is None else f"{declared:.2f} s"))
        return 0
    print(__doc__, file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
