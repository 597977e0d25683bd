"""The paper's Section 5 statements as a table of checks on run metrics.

Each :class:`ClaimSpec` of :data:`CLAIMS` is one statement of the paper for one case (normal,
loe, lip, ofc): our wording of it, where the paper makes it (section and figure), the runs it
compares and a :class:`Measure` (the numbers it reads from the metrics, the criterion on them,
and the sentence reporting them).  :func:`evaluate_claims` runs the table for one case and
gives a :class:`Claim` per statement that holds, does not hold, or is not evaluated because
its runs are missing; :func:`cross_case_claims` does the same for :data:`CROSS_CLAIMS`, the
statements that compare two cases.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from gra_analysis.metrics import MetricOptions, Metrics
from gra_contract.topics import SURFACES

_NEARLY_SAME = 0.10  # "nearly the same" peaks: within 10 % of each other
#: Metric-key stems of the attitude and their symbols, in the order they are reported.
_ATTITUDE: tuple[tuple[str, str], ...] = (("theta", "θ"), ("q", "q"), ("alpha", "α"))

_FTC_SOF = ("FTC", "SOF")

Values = dict[str, float]


@dataclass(frozen=True)
class Claim:
    """One statement of the paper evaluated on the data.

    ``holds`` is ``None`` when the runs needed (e.g. an SOF run) are not there.
    """

    case: str
    statement: str
    measured: str
    holds: bool | None

    @property
    def verdict(self) -> str:
        return {True: "holds", False: "does not hold", None: "not evaluated"}[self.holds]

    def line(self) -> str:
        return f"{self.case}: {self.measured} — paper: {self.statement} — **{self.verdict}**"


@dataclass(frozen=True)
class Evidence:
    """What claims are judged on: metrics by run label, reductions vs OL (%), thresholds."""

    metrics: Mapping[str, Metrics]
    red: Mapping[str, Mapping[str, float]]
    options: MetricOptions


@dataclass(frozen=True)
class Measure:
    """How a claim is judged: the numbers it looks at, the criterion on them, their text.

    ``values`` reads the numbers from the evidence (only called when the claim's runs are
    there), ``holds`` is the predicate and ``text`` the ``measured`` sentence of the report.
    """

    values: Callable[[Evidence], Values]
    holds: Callable[[Values], bool]
    text: Callable[[Values], str]


@dataclass(frozen=True)
class ClaimSpec:
    """One Section 5 statement of the paper as a check.

    ``statement`` is our wording of it (as shown in the reports), ``source`` where the paper
    says it, ``needs`` the run labels (controllers) it compares, for the scenarios of ``case``.
    """

    case: str
    statement: str
    source: str
    needs: tuple[str, ...]
    measure: Measure

    def ready(self, evidence: Evidence) -> bool:
        """Whether every run the claim compares is in ``evidence``."""
        return all(label in evidence.metrics for label in self.needs)

    def evaluate(self, evidence: Evidence) -> Claim:
        """The claim on ``evidence``: holds, does not hold, or not evaluated (runs missing)."""
        if not self.ready(evidence):
            return Claim(self.case, self.statement, f"needs runs {', '.join(self.needs)}", None)
        values = self.measure.values(evidence)
        return Claim(self.case, self.statement, self.measure.text(values),
                     bool(self.measure.holds(values)))


def percent(value: float) -> str:
    """A percentage with one decimal, ``n/a`` when not finite."""
    return f"{value:.1f} %" if math.isfinite(value) else "n/a"


def _knm(value: float) -> str:
    return f"{value / 1e3:.1f}"


def _load_cut(label: str) -> Measure:
    """Peak RBM and RTM both lower than OL's: positive reductions."""
    return Measure(
        values=lambda ev: {"rbm": ev.red[label]["rbm_peak"], "rtm": ev.red[label]["rtm_peak"]},
        holds=lambda v: v["rbm"] > 0 and v["rtm"] > 0,
        text=lambda v: f"{label} cuts peak RBM by {percent(v['rbm'])} and peak RTM by "
                       f"{percent(v['rtm'])} vs OL",
    )


def _settle_text(label: str, v: Values) -> str:
    parts = []
    for x, symbol in _ATTITUDE:
        value = v[f"{label} {x}"]
        if not math.isfinite(value):
            parts.append(f"{symbol} not settled")
        elif value <= 0.0:
            parts.append(f"{symbol} never left its band")
        else:
            parts.append(f"{symbol} after {value:.2f} s")
    return f"{label} settles: " + ", ".join(parts)


#: θ, q and α of FTC and SOF all settle in their bands (a finite settling time).
_BOTH_SETTLE = Measure(
    values=lambda ev: {f"{lab} {x}": ev.metrics[lab].get(f"{x}_settle", math.nan)
                       for lab in _FTC_SOF for x, _ in _ATTITUDE},
    holds=lambda v: all(math.isfinite(t) for t in v.values()),
    text=lambda v: "; ".join(_settle_text(lab, v) for lab in _FTC_SOF),
)


def _lower_peak(key: str, what: str) -> Measure:
    """FTC's peak ``key`` below SOF's."""
    return Measure(
        values=lambda ev: {"FTC": ev.metrics["FTC"][key], "SOF": ev.metrics["SOF"][key]},
        holds=lambda v: v["FTC"] < v["SOF"],
        text=lambda v: f"{what}: FTC {_knm(v['FTC'])} kN·m vs SOF {_knm(v['SOF'])} kN·m",
    )


def _peak_difference(ev: Evidence) -> Values:
    f, s = ev.metrics["FTC"], ev.metrics["SOF"]
    return {k: abs(f[k] - s[k]) / max(f[k], s[k], 1e-12) for k in ("rbm_peak", "rtm_peak")}


#: FTC and SOF peak moments within ``_NEARLY_SAME`` of each other (relative to the larger).
_NEARLY_SAME_PEAKS = Measure(
    values=_peak_difference,
    holds=lambda v: max(v.values()) <= _NEARLY_SAME,
    text=lambda v: f"peak RBM differs by {percent(100 * v['rbm_peak'])}, peak RTM by "
                   f"{percent(100 * v['rtm_peak'])} (criterion: within {100 * _NEARLY_SAME:.0f} %)",
)

#: No time at the position limit for any FTC surface.
_BELOW_SATURATION = Measure(
    values=lambda ev: {
        "sat": sum(ev.metrics["FTC"][f"{s}_sat_time"] for s in SURFACES),
        "peak": max(math.degrees(ev.metrics["FTC"][f"{s}_peak"]) for s in SURFACES)},
    holds=lambda v: v["sat"] == 0,
    text=lambda v: f"FTC peak |δ| {v['peak']:.2f}°, {v['sat']:.3f} s at saturation",
)

#: Some time at the rate limit for every SOF surface.
_AT_RATE_LIMIT = Measure(
    values=lambda ev: {s: ev.metrics["SOF"][f"{s}_ratelim_time"] for s in SURFACES},
    holds=lambda v: all(t > 0 for t in v.values()),
    text=lambda v: "SOF time at the rate limit: "
                   + ", ".join(f"{s} {t:.3f} s" for s, t in v.items()),
)

#: SOF's reductions vs OL below FTC's, for both moments.
_SMALLER_CUT = Measure(
    values=lambda ev: {f"{lab} {k}": ev.red[lab][f"{k}_peak"]
                       for lab in _FTC_SOF for k in ("rbm", "rtm")},
    holds=lambda v: v["SOF rbm"] < v["FTC rbm"] and v["SOF rtm"] < v["FTC rtm"],
    text=lambda v: f"reductions vs OL: RBM FTC {percent(v['FTC rbm'])} / SOF "
                   f"{percent(v['SOF rbm'])}, RTM FTC {percent(v['FTC rtm'])} / SOF "
                   f"{percent(v['SOF rtm'])}",
)

#: FTC's final θ inside the settling band (and settled), SOF's outside it.
_PITCH_BACK_TO_ZERO = Measure(
    values=lambda ev: {"FTC": ev.metrics["FTC"]["theta_final"],
                       "FTC settle": ev.metrics["FTC"]["theta_settle"],
                       "SOF": ev.metrics["SOF"]["theta_final"], "band": ev.options.theta_band},
    holds=lambda v: abs(v["FTC"]) <= v["band"] and math.isfinite(v["FTC settle"])
    and abs(v["SOF"]) > v["band"],
    text=lambda v: f"final θ: FTC {math.degrees(v['FTC']):.3f}°, SOF "
                   f"{math.degrees(v['SOF']):.3f}° (band ±{math.degrees(v['band']):g}°)",
)


def _against_lock(v: Values, label: str) -> float:
    """Final δ_ria of ``label`` times the sign of the locked δ_roa (> 0: same sign)."""
    return v[label] * math.copysign(1.0, v["roa"])


#: Final δ_ria of FTC opposite to the locked δ_roa, SOF's with the same sign.
_RIA_COMPENSATES = Measure(
    values=lambda ev: {"roa": ev.metrics["FTC"]["roa_final"],
                       "FTC": ev.metrics["FTC"]["ria_final"],
                       "SOF": ev.metrics["SOF"]["ria_final"]},
    holds=lambda v: _against_lock(v, "FTC") < 0 < _against_lock(v, "SOF"),
    text=lambda v: f"final δ_roa {math.degrees(v['roa']):.2f}°; final δ_ria FTC "
                   f"{math.degrees(v['FTC']):.2f}°, SOF {math.degrees(v['SOF']):.2f}°",
)

#: FTC's late half peak-to-peak of both moments below SOF's.
_SMALLER_LATE_OSCILLATION = Measure(
    values=lambda ev: {"window": ev.options.late_window,
                       **{f"{lab} {k}": ev.metrics[lab][f"{k}_late_amp"]
                          for lab in _FTC_SOF for k in ("rbm", "rtm")}},
    holds=lambda v: v["FTC rbm"] < v["SOF rbm"] and v["FTC rtm"] < v["SOF rtm"],
    text=lambda v: f"half peak-to-peak over the last {v['window']:g} s: RBM FTC "
                   f"{_knm(v['FTC rbm'])} vs SOF {_knm(v['SOF rbm'])} kN·m, RTM FTC "
                   f"{_knm(v['FTC rtm'])} vs SOF {_knm(v['SOF rtm'])} kN·m",
)

_BOTH_CUT = "both FTC and SOF reduce the bending and torsional moments vs OL"
_BOTH_CONTROL = "both FTC and SOF control the attitude effectively"

#: The paper's Section 5 statements, per case, in the order the reports list them.
CLAIMS: tuple[ClaimSpec, ...] = (
    ClaimSpec("normal", _BOTH_CUT, "Section 5.1, Fig. 2", ("FTC", "OL"), _load_cut("FTC")),
    ClaimSpec("normal", _BOTH_CUT, "Section 5.1, Fig. 2", ("SOF", "OL"), _load_cut("SOF")),
    ClaimSpec("normal", "the peak moments of FTC and SOF are nearly the same",
              "Section 5.1, Fig. 2", _FTC_SOF, _NEARLY_SAME_PEAKS),
    ClaimSpec("normal", _BOTH_CONTROL, "Section 5.1, Fig. 3", _FTC_SOF, _BOTH_SETTLE),
    ClaimSpec("normal", "FTC deflections stay below the actuator saturation",
              "Section 5.1, Fig. 4", ("FTC",), _BELOW_SATURATION),
    ClaimSpec("normal", "with SOF the deflection rates of the three surfaces reach the rate "
              "limit", "Section 5.1, Fig. 4", ("SOF",), _AT_RATE_LIMIT),
    ClaimSpec("loe", "FTC reduces the moments slightly better than SOF (RBM)",
              "Section 5.2, Fig. 5", _FTC_SOF, _lower_peak("rbm_peak", "peak RBM")),
    ClaimSpec("loe", "FTC reduces the moments slightly better than SOF (RTM)",
              "Section 5.2, Fig. 5", _FTC_SOF, _lower_peak("rtm_peak", "peak RTM")),
    ClaimSpec("loe", "the LOE does not create additional structural loads (FTC still below OL)",
              "Section 5.2, Figs. 5 and 7", ("FTC", "OL"), _load_cut("FTC")),
    ClaimSpec("loe", _BOTH_CONTROL, "Section 5.2, Fig. 6", _FTC_SOF, _BOTH_SETTLE),
    ClaimSpec("lip", "load alleviation is achieved with FTC despite the locked surface",
              "Section 5.3, Fig. 8", ("FTC", "OL"), _load_cut("FTC")),
    ClaimSpec("lip", "SOF cannot reduce the moments effectively (less than FTC)",
              "Section 5.3, Fig. 8", ("FTC", "SOF", "OL"), _SMALLER_CUT),
    ClaimSpec("lip", "FTC re-stabilises the pitch angle to zero, SOF does not",
              "Section 5.3, Fig. 9", _FTC_SOF, _PITCH_BACK_TO_ZERO),
    ClaimSpec("lip", "FTC's δ_ria compensates the locked δ_roa (opposite sign); SOF's δ_ria "
              "has the same sign as δ_roa", "Section 5.3, Fig. 10", _FTC_SOF, _RIA_COMPENSATES),
    ClaimSpec("ofc", "FTC gives a higher bending-moment reduction than SOF",
              "Section 5.4, Fig. 11", _FTC_SOF, _lower_peak("rbm_peak", "peak RBM")),
    ClaimSpec("ofc", "FTC gives a higher torsional-moment reduction than SOF",
              "Section 5.4, Fig. 12", _FTC_SOF, _lower_peak("rtm_peak", "peak RTM")),
    ClaimSpec("ofc", "once re-stabilised, FTC reduces the amplitude of the remaining moment "
              "oscillation", "Section 5.4, Figs. 11 and 12", _FTC_SOF,
              _SMALLER_LATE_OSCILLATION),
    ClaimSpec("ofc", "both FTC and SOF regulate the attitude effectively", "Section 5.4, Fig. 13",
              _FTC_SOF, _BOTH_SETTLE),
)


def evaluate_claims(
    case: str,
    metrics: Mapping[str, Metrics],
    red: Mapping[str, Mapping[str, float]],
    options: MetricOptions | None = None,
) -> list[Claim]:
    """The Section 5 statements of :data:`CLAIMS` for ``case`` evaluated on the data.

    Each statement is checked with a stated, simple criterion (see the ``measured`` text):
    "reduces" means a positive reduction of the peak against OL; "nearly the same" within
    10 %; "controls the attitude" that θ, q and α all settle in their bands; "reaches the rate
    limit" a non-zero time at it.  A statement whose runs are missing is "not evaluated".
    """
    evidence = Evidence(metrics, red, options or MetricOptions())
    return [spec.evaluate(evidence) for spec in CLAIMS if spec.case == case]


def _exceeds_normal(label: str) -> Measure:
    """``label``'s peak RBM in the LOE case above the normal case's."""
    return Measure(
        values=lambda ev: {"loe": ev.metrics[f"loe {label}"]["rbm_peak"],
                           "normal": ev.metrics[f"normal {label}"]["rbm_peak"]},
        holds=lambda v: v["loe"] > v["normal"],
        text=lambda v: f"{label} peak RBM {_knm(v['loe'])} kN·m (LOE) vs "
                       f"{_knm(v['normal'])} kN·m (normal)",
    )


_LOE_COSTS = ("the LOE reduces the control performance: its peak moment exceeds the normal "
              "case's")

#: Statements across cases; their runs are labelled ``"<case> <label>"``.
CROSS_CLAIMS: tuple[ClaimSpec, ...] = tuple(
    ClaimSpec("loe vs normal", _LOE_COSTS, "Section 5.2, Fig. 2 against Fig. 5",
              (f"loe {label}", f"normal {label}"), _exceeds_normal(label))
    for label in ("FTC", "SOF")
)


def cross_case_claims(by_case: Mapping[str, Mapping[str, Metrics]]) -> list[Claim]:
    """The :data:`CROSS_CLAIMS` on the metrics by case and run label.

    Unlike :func:`evaluate_claims`, a statement whose runs are missing is left out: most
    replays hold one case only.
    """
    metrics = {f"{case} {label}": m for case, by_label in by_case.items()
               for label, m in by_label.items()}
    evidence = Evidence(metrics, {}, MetricOptions())
    return [spec.evaluate(evidence) for spec in CROSS_CLAIMS if spec.ready(evidence)]
