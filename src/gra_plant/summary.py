"""Human-readable summary of a :class:`~gra_design.statespace.StateSpaceModel`.

Works for models from :func:`gra_plant.builder.build_model` (rich ``meta``: mode table,
short period, flutter check) and for a user's own matrices (no meta: the eigen-frequencies of
``A`` and the open-loop gust peaks are still computed).  The gust is the paper's Eq. (2)
'1-cosine' with Table 2's values (w_g0 = 12.845 m/s, V = 241.4 m/s, L_g = 47.9 m).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gra_design.statespace import StateSpaceModel
from gra_plant.gust import one_minus_cosine

GUST_W0, GUST_V, GUST_L = 12.845, 241.4, 47.9


def gust_peaks(model: StateSpaceModel, w0: float = GUST_W0, V: float | None = None,
               L: float = GUST_L, duration: float = 2.0, dt: float = 1e-3) -> dict[str, float]:
    """Peak absolute output increments in an open-loop 1-cosine gust (exact ZOH simulation).

    Returns a dict output name -> max |y| over ``duration`` seconds (controls fixed at zero).
    """
    if not (duration > 0 and dt > 0 and duration / dt < 1e7):
        raise ValueError(f"need duration > 0 and 0 < dt with a sane step count, got "
                         f"{duration}, {dt}")
    V = float(model.meta.get("flight_condition", {}).get("V", GUST_V)) if V is None else V
    disc = model.discretise(dt)
    t = np.arange(0.0, duration, dt)
    w, _ = one_minus_cosine(t, w0, V, L)
    x = np.zeros(model.n_states)
    u = np.zeros(model.n_inputs)
    peak = np.zeros(model.n_outputs)
    for wk in np.asarray(w, dtype=float):
        peak = np.maximum(peak, np.abs(disc.output(x, wk)))
        x = disc.step(x, u, wk)
    return dict(zip(model.output_names, peak.tolist(), strict=True))


def _eigen_modes(A: np.ndarray) -> list[tuple[float, float]]:
    lam = np.linalg.eigvals(A)
    osc = lam[lam.imag > 1e-6]
    return sorted((abs(z) / (2 * math.pi), -z.real / abs(z)) for z in osc)


def _flutter_line(meta: dict[str, Any]) -> str:
    cfg = meta.get("config")
    if not isinstance(cfg, dict):
        return "flutter check: not available (no aircraft configuration in meta)"
    try:
        from gra_plant.flutter import flutter_speed

        res = flutter_speed(cfg, perturb=meta.get("perturb"))
    except ValueError as exc:
        return f"flutter check: not available ({exc})"
    V0 = float(cfg["flight"]["speed"])
    if math.isinf(res.speed):
        return (f"flutter check: no flutter or divergence up to {res.v_max:.0f} m/s "
                f"({res.v_max / V0:.2f} V) -> OK (> 1.15 V = {1.15 * V0:.1f} m/s)")
    ok = "OK" if res.speed > 1.15 * V0 else "FAILS the 1.15 V margin"
    return (f"flutter check: {res.speed:.1f} m/s ({res.margin:.2f} V), {res.frequency_hz:.2f} Hz, "
            f"{res.mode} -> {ok}")


def summarise(model: StateSpaceModel, flutter: bool = True) -> str:
    """Multi-line text summary: sizes, modes, rigid-body roots, flutter and gust peaks."""
    meta = model.meta or {}
    lines = [f"states {model.n_states}, inputs {model.n_inputs} ({', '.join(model.input_names)}),"
             f" outputs {model.n_outputs}"]
    if "mass" in meta and "aircraft" in meta:
        m, a = meta["mass"], meta["aircraft"]
        lines.append(f"aircraft mass {m['aircraft'] / 1000:.1f} t, CG "
                     f"{100 * m['cg_mac_fraction']:.1f} % MAC, span {a['span']:.2f} m, "
                     f"S {a['wing_area']:.1f} m^2, "
                     f"CL_alpha {a['CL_alpha_aircraft']:.2f} /rad, static margin "
                     f"{100 * a['static_margin_mac']:.1f} % MAC")
    modes = meta.get("modes")
    if modes:
        lines.append("elastic modes:  #   f (Hz)  zeta (%)  description")
        for md in modes:
            lines.append(f"              {md['index']:3d} {md['frequency_hz']:8.2f} "
                         f"{100 * md['damping']:8.1f}   {md['description']}")
    else:
        lines.append("oscillatory eigenvalues of A (no mode table in meta):  f (Hz)  zeta (%)")
        for f, z in _eigen_modes(model.A):
            lines.append(f"              {f:10.3f} {100 * z:8.2f}")
    sp = meta.get("short_period")
    if sp:
        lines.append(f"short period: {sp['frequency_rad_s']:.3f} rad/s "
                     f"({sp['frequency_rad_s'] / (2 * math.pi):.3f} Hz), zeta {sp['damping']:.3f}")
    ph = meta.get("phugoid")
    if ph:
        lines.append(f"phugoid: period {ph['period_s']:.1f} s, zeta {ph['damping']:.3f}")
    if "rfa" in meta:
        r = meta["rfa"]
        lines.append(f"RFA: lag {r['lag_rad_s']:.2f} rad/s (reduced {r['lag_reduced']:.4f}); "
                     f"fit error structural {100 * r['error_structural']:.1f} %, controls "
                     f"{100 * r['error_controls']:.1f} %, gust {100 * r['error_gust']:.1f} % "
                     f"(gust lag {r['gust_lag_reduced']:.3f})")
    if flutter:
        lines.append(_flutter_line(meta))
    peaks = gust_peaks(model)
    lines.append(f"open-loop 1-cosine gust (w0 {GUST_W0} m/s, L {GUST_L} m): |RBM| "
                 f"{peaks['rbm'] / 1e3:.1f} kN m, |RTM| {peaks['rtm'] / 1e3:.1f} kN m, |n_z| "
                 f"{peaks['n_z']:.3f} g, |a_z,wing| {peaks['a_z_wing']:.2f} m/s^2")
    if "trim" in meta:
        t = meta["trim"]
        lines.append(f"1-g trim: alpha {math.degrees(t['alpha']):.2f} deg, elevator "
                     f"{math.degrees(t['elevator']):.2f} deg, RBM {t['rbm_1g'] / 1e3:.1f} kN m, "
                     f"RTM {t['rtm_1g'] / 1e3:.1f} kN m")
    return "\n".join(lines)
