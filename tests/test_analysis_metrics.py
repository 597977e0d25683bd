"""Metrics of gra_analysis against independent computations from the raw arrays.

Synthetic runs (built here with the contract's field names, written both as a monolithic
``.npz`` and as an MCAP bag) exercise every metric with known features: a gust response
scaled per controller, a surface that saturates and rate-limits, a lock-in-place fault at a
known onset with estimates that converge at a known rate, and an observer with a known error.
When the monolithic loop works, the same checks run on a real run.

The helpers ``synthetic_arrays``, ``write_npz`` and ``write_bag`` are imported by the other
analysis tests.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from gra_analysis.metrics import (
    MetricError,
    MetricOptions,
    convergence_time,
    metric_units,
    reductions,
    run_metrics,
    settling_time,
)
from gra_analysis.runs import RunError, load_run
from gra_bag import scenario_metadata
from gra_contract.topics import (
    COMMAND,
    DEFLECTION,
    FAULT_KINDS,
    FAULT_TRUTH,
    GUST,
    LOADS,
    OBSERVER_FAULTS,
    OBSERVER_STATE,
    REFERENCE,
    SENSORS,
    STATE,
    SURFACES,
)

RATE = 200.0
DT = 1.0 / RATE
N = 800  # 4 s
GUST_T = 1.0
FAULT_T = 0.5
LOCK = math.radians(5.0)
GAIN = {"ol": 1.0, "sof": 0.7, "ftc": 0.55}
PLANT_STATES = ("x_a", "z_a", "theta", "q", "eta_1")
OBS_STATES = ("z_a", "theta", "q", "eta_1", "x_c_theta", "x_c_alpha")


def _response(t: np.ndarray, delay: float = 0.0) -> np.ndarray:
    """A decaying 2 Hz oscillation starting at the gust."""
    s = np.clip(t - GUST_T - delay, 0.0, None)
    return np.where(t >= GUST_T + delay, np.exp(-s / 0.4) * np.sin(2 * np.pi * 2.0 * s), 0.0)


def synthetic_arrays(controller: str, scenario: str = "lip", seed: int = 7, n: int = N
                     ) -> dict[str, tuple[tuple[str, ...], np.ndarray]]:
    """Rows of every contract topic for a synthetic run (fields include ``k, t``)."""
    rng = np.random.default_rng(seed + sum(map(ord, controller)))
    k = np.arange(n, dtype=float)
    t = k * DT
    g = GAIN[controller]
    r = _response(t)

    def rows(topic, columns, names=None):
        fields = topic.columns(names)
        return fields, np.column_stack([k, t, *columns])

    sensors = {name: np.zeros(n) for name in SENSORS.fields}
    sensors["theta"] = math.radians(0.8) * g * _response(t, 0.05)
    sensors["q"] = math.radians(2.0) * g * _response(t, 0.02)
    sensors["alpha"] = math.radians(0.6) * g * r
    sensors["n_z"] = 0.4 * g * r + rng.normal(0.0, 0.002, n)
    out = {
        SENSORS.key: rows(SENSORS, [sensors[s] for s in SENSORS.fields]),
        LOADS.key: rows(LOADS, [2.0e5 + 3.0e5 * g * r, -1.0e4 + 8.0e4 * g * _response(t, 0.03)]),
        GUST.key: rows(GUST, [np.where((t >= GUST_T) & (t < GUST_T + 0.2), 5.0, 0.0),
                              np.zeros(n)]),
    }
    # Surfaces: ria swings hard enough to saturate and rate-limit (SOF harder than FTC).
    swing = {"ol": 0.0, "sof": 40.0, "ftc": 25.0}[controller]
    target = math.radians(swing) * np.sin(2 * np.pi * 0.6 * t)
    ria = np.zeros(n)
    for i in range(1, n):  # rate-limited follower, then the stops
        step = np.clip(target[i] - ria[i - 1], -math.radians(80) * DT, math.radians(80) * DT)
        ria[i] = np.clip(ria[i - 1] + step, -math.radians(30), math.radians(30))
    roa_lock = np.where(t >= FAULT_T, LOCK, 0.0) if scenario == "lip" else np.zeros(n)
    re = math.radians(2.0) * g * r
    defl = [roa_lock, ria, re]
    rates = [np.diff(d, prepend=0.0) / DT for d in defl]
    out[DEFLECTION.key] = rows(DEFLECTION, defl + rates)
    out[COMMAND.key] = rows(COMMAND, [ria * 0, ria, re])
    out[REFERENCE.key] = rows(REFERENCE, [np.zeros(n)] * len(REFERENCE.fields))
    # Truth and estimates: roa locked (code 1, l = 0, f_a = lock) from FAULT_T in 'lip'.
    truth_cols, est_l, est_f = [], [], []
    for s in SURFACES:
        faulted = scenario == "lip" and s == "roa"
        on = t >= FAULT_T
        code = np.where(on, FAULT_KINDS["lip"], 0) if faulted else np.zeros(n)
        l_true = np.where(on, 0.0, 1.0) if faulted else np.ones(n)
        fa_true = np.where(on, LOCK, 0.0) if faulted else np.zeros(n)
        truth_cols += [code.astype(float), l_true, fa_true]
        decay = np.where(on, np.exp(-np.clip(t - FAULT_T, 0, None) / 0.25), 1.0)
        # Estimates track the truth one step late (as the observer does), converging at 0.25 s.
        l_prev = np.r_[l_true[0], l_true[:-1]]
        fa_prev = np.r_[fa_true[0], fa_true[:-1]]
        est_l.append(l_prev + (1.0 - l_prev) * decay * faulted)
        est_f.append(fa_prev - fa_prev * decay * faulted + rng.normal(0, 1e-5, n))
    out[FAULT_TRUTH.key] = rows(FAULT_TRUTH, truth_cols)
    out[OBSERVER_FAULTS.key] = rows(OBSERVER_FAULTS, est_l + est_f)
    x = np.column_stack([
        0.1 * t, 0.5 * g * r, sensors["theta"], sensors["q"], 0.02 * g * _response(t, 0.1)
    ])
    out[STATE.key] = rows(STATE, x.T, PLANT_STATES)
    obs = np.column_stack([x[:, 1] + rng.normal(0, 0.01, n), x[:, 2] + 1e-4, x[:, 3],
                           x[:, 4] * 1.1, np.cumsum(x[:, 2]) * DT, np.zeros(n)])
    out[OBSERVER_STATE.key] = rows(OBSERVER_STATE, obs.T, OBS_STATES)
    return out


def scenario_dict(scenario: str = "lip", n: int = N) -> dict:
    faults = ([{"surface": "roa", "kind": "lip", "value": LOCK, "amplitude": 0.0,
                "frequency": 0.0, "start_time": FAULT_T}] if scenario == "lip" else [])
    return {
        "name": scenario, "duration": n * DT, "rate": RATE, "seed": 1, "description": "synthetic",
        "theta_r": 0.0, "alpha_r": 0.0,
        "gust": {"kind": "one_minus_cosine", "w0": 12.845, "L": 47.9, "t_start": GUST_T},
        "faults": faults, "actuator": {},
    }


def write_npz(path, controller: str, scenario: str = "lip", n: int = N):
    arrays = synthetic_arrays(controller, scenario, n=n)
    data = {}
    for key, (fields, values) in arrays.items():
        data[key] = values
        data[f"{key}:fields"] = np.array(fields)
    data["scenario_json"] = np.array(json.dumps(scenario_dict(scenario, n)))
    data["controller"] = np.array(controller)
    np.savez(path, **data)
    return path, arrays


def write_bag(path, controller: str, scenario: str = "lip", n: int = N, diagnostics=True,
              chunk_size: int | None = None):
    """The synthetic run as the recorder would write it (messages in step order)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    from gra_bag import FLOAT64_MULTIARRAY, BagWriter
    from gra_ros.messages import Packer

    arrays = synthetic_arrays(controller, scenario, n=n)
    packers = {key: Packer(fields) for key, (fields, _) in arrays.items()}
    kwargs = {} if chunk_size is None else {"chunk_size": chunk_size}
    with BagWriter(path, **kwargs) as bag:
        bag.add_metadata("gra_sil.scenario", scenario_metadata(scenario_dict(scenario, n)))
        bag.add_metadata("gra_sil.run", {"controller": controller, "rate_hz": str(RATE),
                                         "n_steps": str(n), "seed": "1"})
        for i in range(n):
            ns = int(round(i * DT * 1e9))
            clock = Clock()
            clock.clock.sec, clock.clock.nanosec = divmod(ns, 1_000_000_000)
            bag.write("/clock", "rosgraph_msgs/msg/Clock", serialize_message(clock), ns)
            for key, (_, values) in arrays.items():
                msg = packers[key].pack(values[i])
                bag.write(f"/gra/{key}", FLOAT64_MULTIARRAY, serialize_message(msg), ns)
        if diagnostics:
            for node, lost in (("plant", 0), ("observer", 2), ("controller", 0)):
                status = DiagnosticStatus(name=f"gra/{node}", message="finished", values=[
                    KeyValue(key="final", value="true"), KeyValue(key="lost_steps",
                                                                  value=str(lost)),
                    KeyValue(key="repeated_steps", value="1"),
                    KeyValue(key="overruns", value="3"), KeyValue(key="skipped_steps", value="0"),
                ])
                bag.write("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray",
                          serialize_message(DiagnosticArray(status=[status])), ns)
    return path, arrays


# ---------------------------------------------------------------------------------------------
# Independent reference computations (plain loops over the raw arrays)
# ---------------------------------------------------------------------------------------------


def _col(arrays, key, name):
    fields, values = arrays[key]
    return values[:, fields.index(name)]


def _ref_settle(t, x, band):
    last = None
    for i in range(len(x)):
        if abs(x[i]) > band:
            last = i
    if last is None:
        return t[0]
    return math.nan if last == len(x) - 1 else t[last]


def _ref_count(x, threshold):
    return sum(1 for v in x if abs(v) >= threshold)


def _check_against_raw(m, arrays):
    t = _col(arrays, LOADS.key, "t")
    for name in ("rbm", "rtm"):
        raw = _col(arrays, LOADS.key, name)
        inc = [v - raw[0] for v in raw]
        assert m[f"{name}_peak"] == pytest.approx(max(abs(v) for v in inc), rel=1e-12)
        assert m[f"{name}_rms"] == pytest.approx(math.sqrt(sum(v * v for v in inc) / len(inc)),
                                                 rel=1e-9)
    assert m["nz_peak"] == pytest.approx(max(abs(v) for v in _col(arrays, SENSORS.key, "n_z")))
    for name, band in (("theta", math.radians(0.1)), ("q", math.radians(0.1)),
                       ("alpha", math.radians(0.1))):
        x = _col(arrays, SENSORS.key, name)
        assert m[f"{name}_peak"] == pytest.approx(max(abs(v) for v in x))
        expected = _ref_settle(t, x, band)
        assert (math.isnan(m[f"{name}_settle"]) and math.isnan(expected)) or \
            m[f"{name}_settle"] == pytest.approx(expected)
    for s in SURFACES:
        d = _col(arrays, DEFLECTION.key, s)
        r = _col(arrays, DEFLECTION.key, f"{s}_rate")
        assert m[f"{s}_peak"] == pytest.approx(max(abs(v) for v in d))
        assert m[f"{s}_rate_peak"] == pytest.approx(max(abs(v) for v in r))
        sat = _ref_count(d, math.radians(30.0) - math.radians(0.05)) * DT
        lim = _ref_count(r, math.radians(80.0) - math.radians(0.5)) * DT
        assert m[f"{s}_sat_time"] == pytest.approx(sat)
        assert m[f"{s}_ratelim_time"] == pytest.approx(lim)


@pytest.mark.parametrize("controller", ["ftc", "sof"])
def test_npz_metrics_match_an_independent_computation(tmp_path, controller):
    path, arrays = write_npz(tmp_path / f"lip-{controller}.npz", controller)
    run = load_run(path)
    m = run_metrics(run)
    _check_against_raw(m, arrays)
    # The synthetic SOF surface saturates and rate-limits: the checks above must not be vacuous.
    if controller == "sof":
        assert m["ria_sat_time"] > 0.05 and m["ria_ratelim_time"] > 0.05


def test_bag_and_npz_give_identical_metrics_and_health_from_diagnostics(tmp_path):
    bag_path, arrays = write_bag(tmp_path / "lip-ftc.mcap", "ftc")
    npz_path, _ = write_npz(tmp_path / "lip-ftc.npz", "ftc")
    mb, mn = run_metrics(load_run(bag_path)), run_metrics(load_run(npz_path))
    _check_against_raw(mb, arrays)
    shared = set(mn) & set(mb)
    assert shared >= {"rbm_peak", "fe_l_conv_roa", "obs_err_rel"}
    for key in shared:
        assert (math.isnan(mb[key]) and math.isnan(mn[key])) or mb[key] == pytest.approx(mn[key])
    # /diagnostics only exists in bags: lost 0 + 2 + 0, repeated 1 per node, overruns 3 per node.
    assert "diag_lost_steps" not in mn
    assert mb["diag_lost_steps"] == 2 and mb["diag_repeated_steps"] == 3
    assert mb["diag_overruns"] == 9 and mb["diag_observer_lost_steps"] == 2


def test_fault_estimation_error_and_convergence(tmp_path):
    path, arrays = write_npz(tmp_path / "lip-ftc.npz", "ftc")
    run = load_run(path)
    assert run.fault_onsets == {"roa": pytest.approx(FAULT_T)}
    assert run.fault_kinds == {"roa": "lip"}
    m = run_metrics(run)
    # l: truth 0 after the onset, estimate e^{-(t - t_f)/0.25}; tolerance: the floor 0.02, since
    # the fault's own |l| is 0 (the healthy 1 before the onset does not count).
    t = _col(arrays, OBSERVER_FAULTS.key, "t")
    l_hat = _col(arrays, OBSERVER_FAULTS.key, "l_hat_roa")
    l_true = _col(arrays, FAULT_TRUTH.key, "roa_l")
    err = [l_hat[i] - l_true[i - 1] for i in range(1, len(t))]  # estimate k vs truth k-1
    tt = t[1:]
    tol = max(0.1 * max(abs(v) for v, ti in zip(l_true, t, strict=True) if ti >= FAULT_T), 0.02)
    last_out = max(i for i in range(len(err)) if tt[i] >= FAULT_T and abs(err[i]) > tol)
    assert m["fe_l_tol_roa"] == pytest.approx(tol)
    assert m["fe_l_conv_roa"] == pytest.approx(tt[last_out + 1] - FAULT_T)
    # The designed decay crosses 0.02 at 0.25 ln(50) = 0.98 s after the onset.
    assert m["fe_l_conv_roa"] == pytest.approx(0.25 * math.log(1 / 0.02), abs=2 * DT)
    # f_a: truth 5 deg, tolerance 0.5 deg, decay crosses 10 % at 0.25 ln 10 = 0.58 s.
    assert m["fe_fa_tol_roa"] == pytest.approx(0.1 * LOCK)
    assert m["fe_fa_conv_roa"] == pytest.approx(0.25 * math.log(10), abs=2 * DT)
    final = t >= t[-1] - 1.0 + 1e-12
    ref_final = math.sqrt(np.mean(np.square(l_hat[1:][final[1:]] - l_true[:-1][final[1:]])))
    assert m["fe_l_final_roa"] == pytest.approx(ref_final, rel=1e-9)
    # Healthy surfaces get no fault-estimation entries.
    assert not any(k.endswith(("_ria", "_re")) for k in m if k.startswith("fe_"))


def test_observer_error_uses_shared_states_only(tmp_path):
    path, arrays = write_npz(tmp_path / "lip-ftc.npz", "ftc")
    m = run_metrics(load_run(path))
    ofields, obs = arrays[OBSERVER_STATE.key]
    pfields, x = arrays[STATE.key]
    shared = [n for n in ofields[2:] if n in pfields and not n.startswith("x_c_")]
    assert shared == ["z_a", "theta", "q", "eta_1"]
    assert m["obs_states"] == 4
    total_err = total = 0.0
    for name in shared:
        e = obs[:, ofields.index(name)] - x[:, pfields.index(name)]
        assert m[f"obs_rms_{name}"] == pytest.approx(math.sqrt(np.mean(e * e)), rel=1e-12)
        total_err += float(np.sum(e * e))
        total += float(np.sum(x[:, pfields.index(name)] ** 2))
    assert m["obs_err_rel"] == pytest.approx(math.sqrt(total_err / total), rel=1e-12)
    assert not any("x_c_" in k or k == "obs_rms_x_a" for k in m)


def test_reductions_against_open_loop(tmp_path):
    metrics = {}
    for c in ("ftc", "sof", "ol"):
        path, _ = write_npz(tmp_path / f"lip-{c}.npz", c)
        metrics[c.upper()] = run_metrics(load_run(path))
    red = reductions(metrics)
    assert set(red) == {"FTC", "SOF"}
    for c in ("FTC", "SOF"):
        for key in ("rbm_peak", "rtm_rms", "theta_peak"):
            ref = 100.0 * (metrics["OL"][key] - metrics[c][key]) / metrics["OL"][key]
            assert red[c][key] == pytest.approx(ref)
    # The synthetic loads scale with the controller's gain: 1 - 0.55 = 45 % for FTC.
    assert red["FTC"]["rbm_peak"] == pytest.approx(45.0, abs=1e-6)
    with pytest.raises(MetricError, match="baseline 'XX'"):
        reductions(metrics, baseline="XX")


def test_elementary_measures_and_options():
    t = np.arange(10) * 0.1
    x = np.array([0.0, 2, 0, 0, 3, 0, 0, 0, 0, 0])
    assert settling_time(t, x, band=1.0) == pytest.approx(0.4)
    assert settling_time(t, np.zeros(10), band=1.0) == 0.0
    assert math.isnan(settling_time(t, np.r_[np.zeros(9), 5.0], band=1.0))
    err = np.array([5.0, 4, 3, 0.5, 2, 0.5, 0.1, 0.1, 0.1, 0.1])
    assert convergence_time(t, err, tol=1.0, onset=0.2) == pytest.approx(0.5 - 0.2)
    assert math.isnan(convergence_time(t, np.r_[err[:-1], 9.0], tol=1.0, onset=0.0))
    with pytest.raises(MetricError, match="band"):
        settling_time(t, x, band=0.0)
    with pytest.raises(MetricError, match="fe_lag_steps"):
        MetricOptions(fe_lag_steps=-1)
    with pytest.raises(MetricError, match="theta_band"):
        MetricOptions(theta_band=float("nan"))
    units = metric_units(["rbm_peak", "theta_settle", "q_peak", "roa_rate_peak", "roa_sat_time",
                          "fe_fa_final_roa", "fe_l_final_roa", "nz_peak"])
    assert units == {"rbm_peak": "N*m", "theta_settle": "s", "q_peak": "rad/s",
                     "roa_rate_peak": "rad/s", "roa_sat_time": "s", "fe_fa_final_roa": "rad",
                     "fe_l_final_roa": "", "nz_peak": "g"}


def test_limits_come_from_the_scenario(tmp_path):
    path, arrays = write_npz(tmp_path / "lip-sof.npz", "sof")
    run = load_run(path)
    run.scenario["actuator"] = {"max_deflection": "20deg", "max_rate": "60deg/s"}
    m = run_metrics(run)
    d = _col(arrays, DEFLECTION.key, "ria")
    assert m["max_deflection"] == pytest.approx(math.radians(20))
    assert m["ria_sat_time"] == pytest.approx(_ref_count(d, math.radians(20 - 0.05)) * DT)
    assert m["ria_sat_time"] > run_metrics(load_run(path))["ria_sat_time"]


def test_missing_topics_and_bad_files_raise_run_error(tmp_path):
    arrays = synthetic_arrays("ftc")
    data = {}
    for key, (fields, values) in arrays.items():
        if key != LOADS.key:
            data[key], data[f"{key}:fields"] = values, np.array(fields)
    np.savez(tmp_path / "noloads.npz", **data)
    with pytest.raises(RunError, match="missing topic.*plant/loads"):
        load_run(tmp_path / "noloads.npz")
    (tmp_path / "junk.mcap").write_bytes(b"hello, not a bag")
    with pytest.raises(RunError, match="not an MCAP bag"):
        load_run(tmp_path / "junk.mcap")
    with pytest.raises(RunError, match="no such file"):
        load_run(tmp_path / "absent.mcap")


def test_real_monolithic_run_metrics_match_raw_arrays(tmp_path):
    """The same independent checks on a real run of the monolithic loop (2 s of 'lip')."""
    path = tmp_path / "lip-sof.npz"
    proc = subprocess.run(
        [sys.executable, "-m", "gra_sil.cli", "simulate", "lip", "--controller", "sof",
         "--duration", "2.0", "--out", str(path)],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    run = load_run(path)
    assert run.controller == "sof" and run.scenario_name == "lip" and run.dt == DT
    assert run.fault_onsets == {"roa": 0.0} and run.fault_kinds == {"roa": "lip"}
    with np.load(path) as z:
        arrays = {key: (tuple(z[f"{key}:fields"].tolist()), z[key]) for key in
                  (LOADS.key, SENSORS.key, DEFLECTION.key, FAULT_TRUTH.key)}
    m = run_metrics(run)
    _check_against_raw(m, arrays)
    # The locked aileron sits at +5 deg: its final deflection and the truth say so.
    assert math.degrees(m["roa_final"]) == pytest.approx(5.0, abs=1e-6)
    assert m["fe_fa_tol_roa"] == pytest.approx(0.1 * LOCK, rel=1e-6)
