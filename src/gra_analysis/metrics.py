"""Figures of merit of one run and comparisons across controllers (paper, Section 5).

Every value is SI (N·m, rad, rad/s, g, s; ratios are dimensionless) and :func:`metric_units`
gives the unit of each key.  The definitions:

* **Incremental wing-root loads** ``ΔM(t) = M(t) - M(t_0)`` for ``M`` in RBM, RTM: the change
  from the first recorded sample (the trimmed flight the run starts from).  Peak
  ``max |ΔM|`` and RMS ``sqrt(mean(ΔM²))`` over the run; also the time of the peak.
* **Load factor**: peak ``|n_z|`` as sensed (the model's ``n_z`` is already the increment on 1 g).
* **Flight manoeuvre** (sensed θ, q, α against the references θ_r, q_r = 0, α_r of the
  scenario): peak ``|x - x_r|``, the final value (mean over the last ``final_window`` s) and
  the settling time ``T_s`` = the time of the last sample with ``|x - x_r| > band`` (the start
  time if no sample leaves the band, NaN if the last one is outside: not settled).
* **Surfaces** (applied deflection δ and rate of roa, ria, re): peak ``|δ|``, peak ``|δ'|``,
  time at saturation ``dt · #{k : |δ_k| >= δ_max - tol}`` and at the rate limit
  ``dt · #{k : |δ'_k| >= δ'_max - tol}``; the limits come from the scenario's ``actuator``
  section (defaults of :class:`gra_design.actuator.ActuatorParams`: 30°, 80°/s).
* **Fault estimation** (per faulted surface, l̂ vs l and f̂_a vs f_a of ``/gra/faults/truth``,
  Eq. 3): the error ``e_k = ẑ_k - z_{k-lag}`` (the observer's estimate at step k can only
  reflect the deflection applied over step k-1: it sees ``command_{k-1}`` and the sensors that
  deflection produced); final error = RMS of ``e`` over the last ``final_window`` s; time to
  converge = time after the fault onset of the first sample from which ``|e| <= tol`` holds to
  the end, with ``tol = max(rel · max|z|, floor)`` (``max|z|`` over the faulted interval), NaN if
  it never holds at the end.
* **Observer**: per state of the observer that the plant also has (the integral states
  ``x_c_*`` are the controller's own), the RMS of ``x̂ - x``; and the relative error
  ``||X̂ - X||_F / ||X||_F`` over all of them.
* **Health** (bags only): lost/repeated/skipped steps and overruns of each node's final
  ``/diagnostics`` status, and their sums.

Comparisons (:func:`reductions`): for each peak or RMS, ``100 (1 - m / m_OL)`` per cent, the
reduction against the open loop as the paper reports it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from gra_analysis.runs import Run, RunError, Signal
from gra_contract.topics import (
    DEFLECTION,
    FAULT_TRUTH,
    LOADS,
    OBSERVER_FAULTS,
    OBSERVER_STATE,
    SENSORS,
    STATE,
    SURFACES,
)

Metrics = dict[str, float]

#: Keys compared against the open loop by :func:`reductions`.
REDUCTION_KEYS: tuple[str, ...] = (
    "rbm_peak", "rbm_rms", "rtm_peak", "rtm_rms", "nz_peak", "theta_peak", "q_peak", "alpha_peak",
)
_MANOEUVRE_UNITS = {"theta": "rad", "q": "rad/s", "alpha": "rad"}
# Units of the rigid-body states when the run carries no model (monolithic .npz files).
_RIGID_STATE_UNITS = {"x_a": "m", "z_a": "m", "theta": "rad", "x_a_dot": "m/s", "z_a_dot": "m/s",
                      "q": "rad/s"}
_HEALTH_KEYS = ("lost_steps", "repeated_steps", "skipped_steps", "overruns")
#: Timing figures of a node's final report, as ``/diagnostics`` gives them in ms: recorded here
#: in s (``diag_<node>_<figure>_<q>``), not summed over the nodes.
_TIMING_FIGURES = ("latency", "jitter", "compute")


class MetricError(ValueError):
    """A metric option or input is invalid; the message names it."""


@dataclass(frozen=True)
class MetricOptions:
    """Thresholds of the metrics (SI).  Defaults follow the brief; all are configurable.

    Parameters
    ----------
    theta_band, alpha_band : float
        Settling bands (rad), default 0.1°.
    q_band : float
        Settling band of q (rad/s), default 0.1°/s.
    saturation_tol : float
        ``|δ| >= δ_max - tol`` counts as saturated (rad), default 0.05°.
    rate_tol : float
        ``|δ'| >= δ'_max - tol`` counts as rate-limited (rad/s), default 0.5°/s.
    max_deflection, max_rate : float or None
        Override the limits otherwise read from the run's scenario.
    fe_rel : float
        Relative convergence tolerance of fault estimates, default 0.10.
    l_floor : float
        Absolute floor of the l̂ tolerance, default 0.02.
    fa_floor : float
        Absolute floor of the f̂_a tolerance (rad), default 0.05°.
    fe_lag_steps : int
        Steps by which the estimate trails the truth it is compared with, default 1.
    final_window : float
        Length (s) of the end window of final values and final errors, default 1 s.
    late_window : float
        Length (s) of the end window of the late load-oscillation amplitude, default 3 s.
    """

    theta_band: float = math.radians(0.1)
    alpha_band: float = math.radians(0.1)
    q_band: float = math.radians(0.1)
    saturation_tol: float = math.radians(0.05)
    rate_tol: float = math.radians(0.5)
    max_deflection: float | None = None
    max_rate: float | None = None
    fe_rel: float = 0.10
    l_floor: float = 0.02
    fa_floor: float = math.radians(0.05)
    fe_lag_steps: int = 1
    final_window: float = 1.0
    late_window: float = 3.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None:
                continue
            if f.name == "fe_lag_steps":
                if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                    raise MetricError(f"fe_lag_steps must be an integer >= 0, got {value!r}")
                continue
            if not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
                raise MetricError(
                    f"{f.name} must be a finite number >= 0, got "
                    f"{format(value, 'g') if isinstance(value, float) else repr(value)}")
        for name in ("max_deflection", "max_rate", "final_window", "late_window"):
            value = getattr(self, name)
            if value is not None and value <= 0:
                raise MetricError(f"{name} must be > 0, got {value:g}")

    def with_changes(self, **changes: Any) -> MetricOptions:
        return replace(self, **changes)


# ---------------------------------------------------------------------------------------------
# Elementary measures on arrays
# ---------------------------------------------------------------------------------------------


def _vector(x: np.ndarray, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim != 1 or arr.size == 0:
        raise MetricError(f"{name} must be a non-empty 1-D array, got shape {arr.shape}")
    return arr


def peak_abs(x: np.ndarray) -> float:
    """``max_k |x_k|``."""
    return float(np.max(np.abs(_vector(x, "x"))))


def rms(x: np.ndarray) -> float:
    """``sqrt(mean(x_k²))``."""
    v = _vector(x, "x")
    return float(np.sqrt(np.mean(v * v)))


def _pair(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    tt, xx = _vector(t, "t"), _vector(x, "x")
    if tt.shape != xx.shape:
        raise MetricError(f"t and x differ in length: {tt.size} vs {xx.size}")
    return tt, xx


def settling_time(t: np.ndarray, x: np.ndarray, band: float, ref: float = 0.0) -> float:
    """Time of the last sample with ``|x - ref| > band``.

    Returns ``t[0]`` if no sample leaves the band and NaN if the last one is outside.
    """
    tt, xx = _pair(t, x)
    if not band > 0:
        raise MetricError(f"band must be > 0, got {band:g}")
    outside = np.flatnonzero(np.abs(xx - ref) > band)
    if outside.size == 0:
        return float(tt[0])
    if outside[-1] == xx.size - 1:
        return math.nan
    return float(tt[outside[-1]])


def time_at_limit(x: np.ndarray, limit: float, tol: float, dt: float) -> float:
    """``dt · #{k : |x_k| >= limit - tol}``: how long a signal sits at a limit."""
    if not (limit > 0 and tol >= 0 and dt > 0):
        raise MetricError(f"need limit > 0, tol >= 0, dt > 0; got {limit:g}, {tol:g}, {dt:g}")
    return float(dt * np.count_nonzero(np.abs(_vector(x, "x")) >= limit - tol))


def convergence_time(t: np.ndarray, err: np.ndarray, tol: float, onset: float) -> float:
    """Time after ``onset`` from which ``|err| <= tol`` holds at every later sample.

    Returns 0 if it holds from the onset on, NaN if the last sample is outside (never converged)
    or no sample lies at or after the onset.
    """
    tt, ee = _pair(t, err)
    if not tol > 0:
        raise MetricError(f"tol must be > 0, got {tol:g}")
    after = tt >= onset - 1e-9
    if not after.any():
        return math.nan
    ta, ea = tt[after], np.abs(ee[after])
    outside = np.flatnonzero(ea > tol)
    if outside.size == 0:
        return 0.0
    if outside[-1] == ea.size - 1:
        return math.nan
    return float(ta[outside[-1] + 1] - onset)


def end_window(t: np.ndarray, window: float) -> np.ndarray:
    """Mask of the samples within the last ``window`` seconds (at least the last sample)."""
    tt = _vector(t, "t")
    mask = tt >= tt[-1] - window + 1e-12
    mask[-1] = True
    return mask


def join_steps(a: Signal, b: Signal, lag: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Row indices ``(ia, ib)`` pairing step ``k`` of ``a`` with step ``k - lag`` of ``b``.

    Rows are matched on their step index, so truncated or repeated rows pair up correctly (the
    first row of a repeated step is used).
    """
    ka = np.rint(a.k).astype(np.int64)
    kb = np.rint(b.k).astype(np.int64) + lag
    _, ia, ib = np.intersect1d(ka, kb, assume_unique=False, return_indices=True)
    return ia, ib


# ---------------------------------------------------------------------------------------------
# Per-run metrics
# ---------------------------------------------------------------------------------------------


def actuator_limits(run: Run, options: MetricOptions | None = None) -> tuple[float, float]:
    """(max deflection rad, max rate rad/s): options, else the scenario, else the defaults."""
    from gra_design.actuator import ActuatorError, ActuatorParams

    opts = options or MetricOptions()
    section = run.scenario_value("actuator") or {}
    try:
        params = ActuatorParams.from_mapping(dict(section) if isinstance(section, Mapping) else {})
    except (ActuatorError, TypeError):
        params = ActuatorParams()
    return (
        opts.max_deflection if opts.max_deflection is not None else params.max_deflection,
        opts.max_rate if opts.max_rate is not None else params.max_rate,
    )


def _load_metrics(run: Run, opts: MetricOptions) -> Metrics:
    loads = run.topic(LOADS.key)
    t = loads.t
    late = end_window(t, opts.late_window)
    out: Metrics = {}
    for name in ("rbm", "rtm"):
        delta = loads.column(name) - loads.column(name)[0]
        j = int(np.argmax(np.abs(delta)))
        out[f"{name}_peak"] = float(abs(delta[j]))
        out[f"{name}_peak_t"] = float(t[j])
        out[f"{name}_rms"] = rms(delta)
        out[f"{name}_late_amp"] = 0.5 * float(np.ptp(delta[late]))
    return out


def _manoeuvre_metrics(run: Run, opts: MetricOptions) -> Metrics:
    sensors = run.topic(SENSORS.key)
    t = sensors.t
    final = end_window(t, opts.final_window)
    refs = {
        "theta": float(run.scenario_value("theta_r", 0.0) or 0.0),
        "q": 0.0,
        "alpha": float(run.scenario_value("alpha_r", 0.0) or 0.0),
    }
    bands = {"theta": opts.theta_band, "q": opts.q_band, "alpha": opts.alpha_band}
    out: Metrics = {"nz_peak": peak_abs(sensors.column("n_z"))}
    for name, ref in refs.items():
        x = sensors.column(name)
        out[f"{name}_peak"] = peak_abs(x - ref)
        out[f"{name}_final"] = float(np.mean(x[final]))
        out[f"{name}_settle"] = settling_time(t, x, bands[name], ref)
    return out


def _surface_metrics(run: Run, opts: MetricOptions) -> Metrics:
    defl = run.topic(DEFLECTION.key)
    max_defl, max_rate = actuator_limits(run, opts)
    final = end_window(defl.t, opts.final_window)
    out: Metrics = {"max_deflection": max_defl, "max_rate": max_rate}
    for s in SURFACES:
        d, r = defl.column(s), defl.column(f"{s}_rate")
        out[f"{s}_peak"] = peak_abs(d)
        out[f"{s}_rate_peak"] = peak_abs(r)
        out[f"{s}_final"] = float(np.mean(d[final]))
        out[f"{s}_sat_time"] = time_at_limit(d, max_defl, opts.saturation_tol, run.dt)
        out[f"{s}_ratelim_time"] = time_at_limit(r, max_rate, opts.rate_tol, run.dt)
    return out


def _fault_estimation_metrics(run: Run, opts: MetricOptions) -> Metrics:
    truth, est = run.topic(FAULT_TRUTH.key), run.topic(OBSERVER_FAULTS.key)
    ie, it = join_steps(est, truth, lag=opts.fe_lag_steps)
    if ie.size == 0:
        return {}
    t, t_truth = est.t[ie], truth.t[it]
    final = end_window(t, opts.final_window)
    out: Metrics = {}
    for surface, onset in run.fault_onsets.items():
        after = t_truth >= onset - 1e-9  # the magnitude of the fault itself, not of before
        for quantity, hat, floor in (("l", "l_hat", opts.l_floor), ("fa", "fa_hat", opts.fa_floor)):
            z = truth.column(f"{surface}_{quantity}")[it]
            err = est.column(f"{hat}_{surface}")[ie] - z
            scale = float(np.max(np.abs(z[after]))) if after.any() else 0.0
            tol = max(opts.fe_rel * scale, floor)
            out[f"fe_{quantity}_final_{surface}"] = rms(err[final])
            out[f"fe_{quantity}_conv_{surface}"] = convergence_time(t, err, tol, onset)
            out[f"fe_{quantity}_tol_{surface}"] = tol
    return out


def observer_states(run: Run) -> tuple[str, ...]:
    """Observer state names that the plant state has too (``x_c_*`` integral states excluded)."""
    obs, plant = run.topic(OBSERVER_STATE.key), run.topic(STATE.key)
    common = set(plant.fields[2:])
    return tuple(n for n in obs.fields[2:] if n in common and not n.startswith("x_c_"))


def _observer_metrics(run: Run, opts: MetricOptions) -> Metrics:
    obs, plant = run.topic(OBSERVER_STATE.key), run.topic(STATE.key)
    names = observer_states(run)
    if not names:
        return {}
    io, ip = join_steps(obs, plant)
    if io.size == 0:
        return {}
    xo = obs.data[np.ix_(io, [obs.fields.index(n) for n in names])]
    xp = plant.data[np.ix_(ip, [plant.fields.index(n) for n in names])]
    err = xo - xp
    out: Metrics = {}
    norm = float(np.linalg.norm(xp))
    out["obs_err_rel"] = float(np.linalg.norm(err)) / norm if norm > 0 else math.nan
    out["obs_states"] = float(len(names))
    for j, name in enumerate(names):
        out[f"obs_rms_{name}"] = rms(err[:, j])
    return out


def _health_metrics(run: Run) -> Metrics:
    out: Metrics = {}
    totals = dict.fromkeys(_HEALTH_KEYS, 0.0)
    for name, status in sorted(run.diagnostics.items()):
        node = name.rsplit("/", 1)[-1]
        for key in _HEALTH_KEYS:
            try:
                value = float(status[key])
            except (KeyError, ValueError):
                continue
            out[f"diag_{node}_{key}"] = value
            totals[key] += value
        for figure in _TIMING_FIGURES:
            for q in ("p50", "p99", "max"):
                try:
                    out[f"diag_{node}_{figure}_{q}"] = float(status[f"{figure}_{q}_ms"]) / 1e3
                except (KeyError, ValueError):
                    continue
        if "periods_skipped" in status:
            out[f"diag_{node}_periods_skipped"] = float(status["periods_skipped"])
    if out:
        out.update({f"diag_{key}": value for key, value in totals.items()})
    return out


def run_metrics(run: Run, options: MetricOptions | None = None) -> Metrics:
    """All metrics of one run as a flat ``{name: SI value}`` dict (see the module docstring).

    Groups whose topics the run lacks (e.g. no observer output) are left out; the loads,
    manoeuvre and surface groups need ``plant/loads``, ``plant/sensors`` and
    ``actuators/deflection``.

    Raises
    ------
    RunError
        If one of those three topics is missing.
    MetricError
        If a topic lacks a contract column or the options are invalid.
    """
    opts = options or MetricOptions()
    out: Metrics = {"dt": run.dt, "duration": float(run.topic(LOADS.key).t[-1]) + run.dt}
    out.update(_load_metrics(run, opts))
    out.update(_manoeuvre_metrics(run, opts))
    out.update(_surface_metrics(run, opts))
    if run.has(FAULT_TRUTH.key) and run.has(OBSERVER_FAULTS.key):
        out.update(_fault_estimation_metrics(run, opts))
    for surface, onset in run.fault_onsets.items():
        out[f"fault_onset_{surface}"] = onset
    if run.has(OBSERVER_STATE.key) and run.has(STATE.key):
        out.update(_observer_metrics(run, opts))
    out.update(_health_metrics(run))
    return out


def metric_units(
    names: Sequence[str] | Mapping[str, Any], state_units: Mapping[str, str] | None = None
) -> dict[str, str]:
    """SI unit of every metric name (``''`` for dimensionless, counts and ratios).

    ``state_units`` (state name -> unit, from the bag's model attachment) gives the units of the
    per-state observer errors; without it they read ``'SI'``.
    """
    known = state_units or {}
    return {name: _unit(name, known) for name in names}


def _unit(name: str, state_units: Mapping[str, str]) -> str:
    timing = name.startswith("diag_") and name.rsplit("_", 1)[-1] in ("p50", "p99", "max")
    if name in ("dt", "duration") or name.endswith(("_time", "_settle", "_peak_t")) \
            or name.startswith(("fault_onset_", "fe_l_conv_", "fe_fa_conv_")) or timing:
        return "s"
    if name.startswith(("rbm_", "rtm_")):
        return "N*m"
    if name == "nz_peak":
        return "g"
    base = name.split("_", 1)[0]
    if base in _MANOEUVRE_UNITS:
        return _MANOEUVRE_UNITS[base]
    if name == "max_deflection":
        return "rad"
    if name == "max_rate":
        return "rad/s"
    if base in SURFACES:
        return "rad/s" if "_rate" in name else "rad"
    if name.startswith("fe_fa_"):
        return "rad"
    if name.startswith("obs_rms_"):
        state = name[len("obs_rms_"):]
        return state_units.get(state) or _RIGID_STATE_UNITS.get(state, "SI")
    return ""


# ---------------------------------------------------------------------------------------------
# Comparison across controllers
# ---------------------------------------------------------------------------------------------


def reduction_pct(value: float, baseline: float) -> float:
    """``100 (1 - value / baseline)``; NaN when the baseline is zero or either is NaN."""
    if not (math.isfinite(value) and math.isfinite(baseline)) or baseline == 0:
        return math.nan
    return 100.0 * (1.0 - value / baseline)


def reductions(
    by_label: Mapping[str, Mapping[str, float]],
    baseline: str = "OL",
    keys: Sequence[str] = REDUCTION_KEYS,
) -> dict[str, dict[str, float]]:
    """Per run label (other than the baseline), the reduction of each key against it (%).

    Raises
    ------
    MetricError
        If ``baseline`` is not one of the labels.
    """
    if baseline not in by_label:
        raise MetricError(f"baseline {baseline!r} not among the runs {sorted(by_label)}")
    base = by_label[baseline]
    return {
        label: {
            key: reduction_pct(float(m.get(key, math.nan)), float(base.get(key, math.nan)))
            for key in keys
        }
        for label, m in by_label.items()
        if label != baseline
    }


__all__ = [
    "REDUCTION_KEYS", "MetricError", "MetricOptions", "Metrics", "RunError", "actuator_limits",
    "convergence_time", "end_window", "join_steps", "metric_units",
    "observer_states", "peak_abs", "reduction_pct", "reductions", "rms", "run_metrics",
    "settling_time", "time_at_limit",
]
