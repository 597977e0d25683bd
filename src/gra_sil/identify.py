"""The randomised fault-identification study on the monolithic loop (``gra-sil identify``).

Each case is one run of the FTC loop (8 s, sensor noise, the Table 2 gust at 1 s) with at most
one fault, drawn from a seeded generator: a surface, a kind, its size and an onset time in
1-6 s.  The diagnosis (``/gra/observer/diagnosis``, :mod:`gra_observer.diagnosis`) is read
``horizon`` seconds after the onset and compared with the truth; healthy cases, one per noise
seed, count false alarms.  The report gives the confusion matrix, the detection delays and the
estimation errors per kind and surface against the issue's targets.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from gra_contract.scenario import FaultEvent, Scenario, load_scenario
from gra_contract.topics import DIAGNOSIS_FIELDS, FAULT_KINDS, SURFACES

KIND_CODES = {v: k for k, v in FAULT_KINDS.items()}
KIND_CODES[-1] = "undetermined"
FAULTY_KINDS = ("loe", "lip", "ofc_liquid", "ofc_solid")
DURATION = 8.0
HORIZON = 2.0
_PER = len(DIAGNOSIS_FIELDS) // len(SURFACES)


class StudyError(ValueError):
    """A study argument is invalid; the message names it."""


@dataclass
class Case:
    """One drawn case: the truth."""

    index: int
    seed: int
    surface: str  # "" for a healthy case
    kind: str  # "none" for a healthy case
    value: float = 0.0  # LOE l or LIP lock (rad)
    amplitude: float = 0.0  # rad
    frequency: float = 0.0  # Hz
    onset: float = 0.0  # s

    def event(self) -> FaultEvent | None:
        if self.kind == "none":
            return None
        return FaultEvent(surface=self.surface, kind=self.kind, value=self.value,
                          amplitude=self.amplitude, frequency=self.frequency,
                          start_time=self.onset)


def draw_cases(n_faulty: int, n_healthy: int, seed: int) -> list[Case]:
    """``n_healthy`` healthy cases (seeds ``seed .. seed + n_healthy - 1``) and ``n_faulty``
    faulty ones cycling over the 12 (surface, kind) pairs, sizes drawn uniformly: LOE l in
    [0.2, 0.8], LIP lock in [-29, 29] deg, OFC amplitude in [0.5, 3] deg and frequency in
    [1, 10] Hz, onset in [1, 6] s.

    Raises
    ------
    StudyError
        If a count is negative or both are zero.
    """
    if n_faulty < 0 or n_healthy < 0 or n_faulty + n_healthy == 0:
        raise StudyError(f"cases: need n_faulty >= 0, n_healthy >= 0 and at least one case, "
                         f"got {n_faulty} and {n_healthy}")
    cases = []
    pairs = [(s, k) for k in FAULTY_KINDS for s in SURFACES]
    for j in range(n_faulty):
        rng = np.random.default_rng([seed, 7919, j])
        surface, kind = pairs[j % len(pairs)]
        c = Case(j, seed + j, surface, kind,
                 onset=float(rng.uniform(1.0, 6.0)))
        if kind == "loe":
            c.value = float(rng.uniform(0.2, 0.8))
        elif kind == "lip":
            c.value = math.radians(float(rng.uniform(-29.0, 29.0)))
        else:
            c.amplitude = math.radians(float(rng.uniform(0.5, 3.0)))
            c.frequency = float(rng.uniform(1.0, 10.0))
        cases.append(c)
    # healthy cases interleaved, so that a study stopped early still has both
    for i in range(n_healthy):
        cases.insert(min(2 * i + 1, len(cases)),
                     Case(n_faulty + i, seed + n_faulty + i, "", "none"))
    return cases


def case_scenario(base: Scenario, case: Case, probe: float = 0.0) -> Scenario:
    """The scenario of one case: ``base`` with the case's seed, fault and probing amplitude."""
    ev = case.event()
    ctrl = {**base.controller}
    if probe > 0.0:
        ctrl["ftc"] = {**(ctrl.get("ftc") or {}), "probe_amplitude": probe}
    return base.with_overrides(name=f"identify-{case.index}", seed=case.seed, duration=DURATION,
                               faults=() if ev is None else (ev,), controller=ctrl)


def _realised_amplitude(t: np.ndarray, d: np.ndarray, f: float, lo: float, hi: float) -> float:
    """Amplitude of the ``f`` component of the true deflection error ``d`` over ``[lo, hi)``:
    what the surface really did (the rate limit clips a large, fast OFC)."""
    sel = (t >= lo) & (t < hi)
    w = 2.0 * math.pi * f * t[sel]
    R = np.column_stack([np.ones_like(w), np.sin(w), np.cos(w)])
    c = np.linalg.lstsq(R, d[sel], rcond=None)[0]
    return float(math.hypot(c[1], c[2]))


def evaluate_case(case: Case, result: Any, horizon: float = HORIZON,
                  max_rate: float = math.radians(80.0)) -> dict[str, Any]:
    """The diagnosis of one run against its truth (JSON-ready).  An OFC's surface is
    ``rate_limited`` when its rate reached ``max_rate`` (rad/s, the actuator's limit, to
    0.5 %) while its amplitude was measured: its motion then no longer follows the
    commanded amplitude."""
    diag = result.arrays["observer/diagnosis"]
    t = diag[:, 1]
    q = min(int(np.searchsorted(t, case.onset + horizon - 1e-9)), t.size - 1)
    if case.kind == "none":
        q = t.size - 1
    rows = diag[q, 2:].reshape(len(SURFACES), _PER)
    declared = [i for i in range(len(SURFACES)) if rows[i, 7] >= 0.0]
    out: dict[str, Any] = {**asdict(case), "declared_surface": "", "declared_kind": "none",
                           "t_detect": -1.0}
    if declared:
        i = declared[0]
        r = rows[i]
        out.update(declared_surface=SURFACES[i], declared_kind=KIND_CODES[int(r[0])],
                   confidence=float(r[1]), l_hat=float(r[2]), lock_hat=float(r[3]),
                   amplitude_hat=float(r[4]), frequency_hat=float(r[5]), t_detect=float(r[7]),
                   amplitude_fault_hat=float(r[8]))
    kinds_after = set()
    if case.kind != "none":
        j = SURFACES.index(case.surface)
        later = diag[t >= case.onset, 2 + _PER * j]
        kinds_after = {KIND_CODES[int(v)] for v in later if int(v) != 0}
        if case.kind.startswith("ofc"):
            truth = result.arrays["faults/truth"]
            fa = truth[:, 2 + 3 * j + 2]
            out["amplitude_realised"] = _realised_amplitude(
                truth[:, 1], fa, case.frequency, case.onset + 0.5, case.onset + horizon)
            defl = result.arrays["actuators/deflection"]
            sel = (defl[:, 1] >= case.onset + 0.5) & (defl[:, 1] < case.onset + horizon)
            rate = defl[sel, 2 + len(SURFACES) + j]
            out["rate_limited"] = bool(np.max(np.abs(rate), initial=0.0) >= 0.995 * max_rate)
    # any other (surface, kind) declared at any time after the onset is a mistake
    first = diag[:, 2 + 7 :: _PER]
    out["ever_declared"] = [SURFACES[i] for i in range(len(SURFACES)) if np.any(first[:, i] >= 0)]
    out["kinds_after_onset"] = sorted(kinds_after)
    return out


def run_study(cases: Sequence[Case], probe: float = 0.0, horizon: float = HORIZON,
              base: Scenario | None = None, progress=None) -> list[dict[str, Any]]:
    """Run every case on the monolithic FTC loop and evaluate it."""
    from gra_design.actuator import ActuatorParams
    from gra_plant.runtime import plant_models
    from gra_sil.loop import run

    base = base if base is not None else load_scenario("normal")
    models = plant_models(base)
    max_rate = ActuatorParams.from_mapping(base.actuator).max_rate
    out = []
    for n, case in enumerate(cases):
        result = run(case_scenario(base, case, probe), "ftc", models=models)
        out.append(evaluate_case(case, result, horizon, max_rate))
        if progress is not None:
            progress(n + 1, len(cases), out[-1])
    return out
