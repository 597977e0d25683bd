"""Assembly of the aeroelastic state-space model of Eq. (1) from the physics modules.

Equations of motion in mean-axis modal coordinates ``xi = [z_a, theta, eta_1..n]`` of the
symmetric half-aircraft (``z_a`` CG height change, up; ``theta`` pitch about the CG, nose-up;
``eta`` mass-normalised elastic modes)::

    Mbar xi'' + Cbar xi' + Kbar xi = q [A0 zeta + A1 tau zeta' + A2 tau^2 zeta'' + A3 (zeta - lam)]
                                   + q [(B0 + B3) delta - B3 lam_d]
                                   + q [(G0 + G3) w_taps - G3 lam_g]
                                   + q f_dw eps_tail + f_u x_a_dot

with ``tau = b_ref / V``, Roger lag states ``lam' = beta (zeta - lam)``, ``beta = b V / b_ref``,
and the aerodynamic coordinates ``zeta = [tau z_a', theta, eta]`` (the plunge enters through its
rate, so the columns of ``x_a`` and ``z_a`` in ``A`` are exactly zero).  The gust ``w_g`` is
given at the nose; each wing strip group and the tail see it through a chain of 2nd-order Pade
delays (``gust_delay_*``), the tail also sees the wing's downwash delayed by the wing-tail
convection time (``downwash_delay_*``).  Surge: ``u' = -2 D0 / (m V) u - g z_a' / V`` (constant
thrust; the lift vector tilts with the flight path), and the lift changes by ``2 L0 u / V``.

Outputs: Table 3's sensors, then the right-wing root bending and torsion moments by force
summation (aerodynamic minus inertial forces outboard of the root station, beam axes at the
root).  Accelerations and loads carry direct feedthrough from ``delta`` and ``w_g``; Eq. (1) has
no ``D u`` term, so they are measured through first-order filters (``filt_*`` states,
``sensors.filter_bandwidth_hz``), and ``y = C x + Dg w_g`` holds exactly with ``Dg`` non-zero
only for ``alpha_nose`` (``+ w_g / V``).

Sign conventions: z, accelerations, ``n_z`` and ``w_g`` positive up; angles and moments
nose-up positive; RBM positive tip-up; surface deflections positive trailing-edge down.  All
outputs are increments from the 1-g trim.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gra_contract.topics import SURFACES
from gra_design.statespace import REQUIRED_OUTPUTS, StateSpaceModel
from gra_plant import aero, rfa
from gra_plant.config import ConfigError, load_aircraft_config, validate_aircraft_config
from gra_plant.structure import (
    BeamModel,
    Modes,
    build_half_model,
    modal_analysis,
    planform_from,
    root_arms,
)

__all__ = ["build_model", "trim_1g", "load_aircraft_config", "prepare", "assemble"]

_PERTURB_KEYS = ("stiffness", "mass", "aero")


# --------------------------------------------------------------------------- preparation
@dataclass
class PlantData:
    """Everything speed-independent (in reduced-frequency form) plus the design-point trim."""

    cfg: dict[str, Any]
    perturb: dict[str, float]
    beam: BeamModel
    modes: Modes
    ops: aero.AeroOperators
    fit_s: rfa.RogerFit            # structural columns (rows: gen. coordinates, rbm, rtm)
    fit_c: rfa.RogerFit            # controls
    fit_g: rfa.RogerFit            # gust groups
    rate_cols: np.ndarray
    gust_x: np.ndarray             # gust-group tap distances from the nose (m)
    wing_tail_distance: float      # convection distance for the tail downwash (m)
    f_dw: np.ndarray               # rows per q per rad of delayed wing angle
    aw_pos: np.ndarray
    aw_rate_v: np.ndarray          # aw_rate times V (speed independent)
    b_ref: float
    load_inertia: np.ndarray       # (2, n_xi): rbm, rtm per unit xi''
    rows_imu: np.ndarray           # (2, n_xi) heave, pitch
    rows_nose: np.ndarray
    rows_tip: np.ndarray           # front-spar heave, pitch at the wing tip
    trim: dict[str, Any]
    lag_comparison: dict[str, float]


def _check_perturb(perturb: dict[str, Any] | None) -> dict[str, float]:
    out = {k: 0.0 for k in _PERTURB_KEYS}
    for key, val in (perturb or {}).items():
        if key not in _PERTURB_KEYS:
            raise ConfigError(f"perturb.{key}: unknown key (use {list(_PERTURB_KEYS)})")
        if isinstance(val, bool) or not isinstance(val, int | float) or not math.isfinite(val) \
                or not val > -0.9:
            raise ConfigError(f"perturb.{key}: must be a finite fraction > -0.9, got {val!r}")
        out[key] = float(val)
    return out


def prepare(config: dict[str, Any] | None = None,
            perturb: dict[str, Any] | None = None) -> PlantData:
    """Structure, modes, strip aerodynamics, RFA fits and trim for a config."""
    cfg = load_aircraft_config(None) if config is None else validate_aircraft_config(config)
    pert = _check_perturb(perturb)
    fl = cfg["flight"]
    V = fl["speed"]
    beam = build_half_model(cfg, 1.0 + pert["stiffness"], 1.0 + pert["mass"])
    modes = modal_analysis(beam, cfg["structure"]["n_modes"])
    pw = planform_from(cfg["wing"])
    b_ref = 0.5 * pw.mac
    strips = aero.build_strips(cfg, beam, 1.0 + pert["aero"])
    ops = aero.make_operators(strips, modes.phi, beam, cfg, b_ref, 1.0 + pert["aero"])
    n_xi = modes.phi.shape[1]
    rate_cols = np.zeros(n_xi, dtype=bool)
    rate_cols[0] = True

    ac = cfg["aero"]
    k = rfa.reduced_frequencies(ac["k_max"], ac["n_k"])
    lag = rfa.reduced_lag(ac["rfa_lag"], ac["rfa_lag_kind"], V, b_ref)
    Qs = aero.structural_gaf(ops, k, V, rate_cols)
    Qc = aero.control_gaf(ops, k, V)
    delays = aero.gust_group_delays(strips, V)
    Qg = aero.gust_gaf(ops, k, V, delays)
    use_a1 = np.ones(n_xi, dtype=bool)
    use_a2 = ~rate_cols
    fit_s = rfa.fit_roger(k, Qs, lag, use_a1, use_a2)
    fit_c = rfa.fit_roger(k, Qc, lag, np.zeros(3, bool), np.zeros(3, bool))
    fit_g = rfa.fit_roger(k, Qg, ac["gust_lag_reduced"], np.zeros(delays.size, bool),
                          np.zeros(delays.size, bool))
    comparison = {}
    for label, b in (("8 rad/s (b = 8 b_ref/V = %.4f)" % (8.0 * b_ref / V), 8.0 * b_ref / V),
                     ("reduced b = 8", 8.0), ("Jones slow root 0.0455", 0.0455),
                     ("reduced b = 0.3", 0.3)):
        comparison[label] = rfa.compare_lags(k, Qs, {label: b}, use_a1, use_a2)[label]

    aw_pos, aw_rate, f_dw = aero.downwash_operators(ops, V)
    wgt = strips.slope * strips.chord * strips.width
    x_qc = strips.x_le + 0.25 * strips.chord
    wing, tail = strips.surface == 0, strips.surface == 1
    l_wt = float(np.average(x_qc[tail], weights=wgt[tail]) - np.average(x_qc[wing],
                                                                       weights=wgt[wing]))

    # inertial load recovery: -sum m a arm (- rotary inertia couples) outboard of the root
    info = beam.info
    out_m = np.array([g.startswith("wing") for g in beam.mass_group]) & (
        beam.mass_xy[:, 1] > info["y_root"] + 1e-9)
    bF, _, tF, _ = root_arms(beam.mass_xy[:, 0], beam.mass_xy[:, 1], info["x_ea_root"],
                             info["y_root"], info["tan_sweep_ea"])
    acc_rows = beam.mass_rows @ modes.phi
    load_inertia = -np.vstack([(out_m * beam.mass_m * bF) @ acc_rows,
                               (out_m * beam.mass_m * tF) @ acc_rows])
    if beam.rot_inertia.size:
        out_r = beam.rot_xy[:, 1] > info["y_root"] + 1e-9
        c = 1.0 / math.sqrt(1.0 + info["tan_sweep_ea"] ** 2)
        s = info["tan_sweep_ea"] * c
        rot_rows = beam.rot_rows @ modes.phi
        ax = beam.rot_axis
        bend_c = ax[:, 0] * c - ax[:, 1] * s
        tors_c = ax[:, 0] * s + ax[:, 1] * c
        load_inertia -= np.vstack([(out_r * beam.rot_inertia * bend_c) @ rot_rows,
                                   (out_r * beam.rot_inertia * tors_c) @ rot_rows])

    sens = cfg["sensors"]
    r_imu = beam.rows_at("fuselage", sens["imu_x"], 0)
    r_nose = beam.rows_at("fuselage", 0.0, 0)
    y_tip = pw.semispan
    r_tip = beam.rows_at("wing", y_tip, 1)
    dx_fs = float(pw.x_at(y_tip, cfg["wing"]["front_spar"])) - beam.beam_x("wing", y_tip)
    rows_tip = np.vstack([(r_tip[0] - dx_fs * r_tip[2]) @ modes.phi, r_tip[2] @ modes.phi])

    data = PlantData(
        cfg=cfg, perturb=pert, beam=beam, modes=modes, ops=ops, fit_s=fit_s, fit_c=fit_c,
        fit_g=fit_g, rate_cols=rate_cols, gust_x=delays * V, wing_tail_distance=l_wt,
        f_dw=f_dw, aw_pos=aw_pos, aw_rate_v=aw_rate * V, b_ref=b_ref,
        load_inertia=load_inertia,
        rows_imu=np.vstack([r_imu[0] @ modes.phi, r_imu[2] @ modes.phi]),
        rows_nose=np.vstack([r_nose[0] @ modes.phi, r_nose[2] @ modes.phi]),
        rows_tip=rows_tip, trim={}, lag_comparison=comparison,
    )
    data.trim = _solve_trim(data, out_m, bF)
    return data


# --------------------------------------------------------------------------- 1-g trim
def _steady_strip_loads(data: PlantData, xi: np.ndarray, delta: np.ndarray,
                        offsets: bool) -> tuple[np.ndarray, np.ndarray]:
    """Steady strip lift and moment per q (k = 0) for coordinates xi and deflections delta."""
    ops = data.ops
    s = ops.strips
    alpha = ops.Phi_a @ xi
    area = s.width * s.chord * s.slope
    lift = area * alpha
    ctrl = np.zeros(s.y.size)
    for c in range(3):
        ctrl += np.where(s.control == c, delta[c], 0.0)
    lift_c = area * s.tau * ctrl
    eps = -ops.downwash_gradient * float(data.aw_pos @ xi) * (s.surface == 1)
    lift_dw = area * eps
    mom = (lift + lift_c + lift_dw) * s.b * (s.a + 0.5) + s.width * s.chord**2 * s.cm_flap \
        * s.slope / (2 * np.pi) * ctrl
    lift = lift + lift_c + lift_dw
    if offsets:
        l0, m0, _ = aero.steady_offsets(ops)
        lift, mom = lift + l0, mom + m0
    return lift, mom


def _steady_rows(data: PlantData, xi: np.ndarray, delta: np.ndarray, offsets: bool
                 ) -> np.ndarray:
    ops = data.ops
    lift, mom = _steady_strip_loads(data, xi, delta, offsets)
    rows = ops.proj_lift @ lift + ops.proj_moment @ mom
    n = xi.size
    rows[:n] += ops.munk_rows_a * ops.munk_gain * float(ops.munk_rows_a @ xi)
    return rows


def _solve_trim(data: PlantData, out_m: np.ndarray, arm_m: np.ndarray) -> dict[str, Any]:
    """Steady level 1-g flight: solve body angle, elevator and static elastic deflection.

    ``Kbar xi = q (Q_steady xi + Q_delta delta_e + F_rigging) + G``, ``G = [-W/2, 0, 0 ...]``
    (gravity is orthogonal to the elastic modes in mean axes).
    """
    cfg = data.cfg
    fl = cfg["flight"]
    q, g = fl["dynamic_pressure"], fl["gravity"]
    modes = data.modes
    n = modes.phi.shape[1]
    ne = n - 2
    Kbar = np.diag(np.concatenate([[0.0, 0.0], modes.omega**2]))
    cols = []
    for j in range(1, n):                 # theta and the elastic coordinates
        e = np.zeros(n)
        e[j] = 1.0
        cols.append(Kbar[:, j] - q * _steady_rows(data, e, np.zeros(3), False)[:n])
    cols.insert(1, -q * _steady_rows(data, np.zeros(n), np.array([0.0, 0.0, 1.0]), False)[:n])
    Amat = np.column_stack(cols)          # unknowns: theta, delta_e, eta
    rhs = q * _steady_rows(data, np.zeros(n), np.zeros(3), True)[:n]
    rhs[0] -= modes.mass * g
    sol = np.linalg.solve(Amat, rhs)
    xi = np.concatenate([[0.0, sol[0]], sol[2:2 + ne]])
    delta = np.array([0.0, 0.0, sol[1]])
    lift, mom = _steady_strip_loads(data, xi, delta, True)
    lift, mom = q * lift, q * mom
    rows = q * _steady_rows(data, xi, delta, True)
    weight = data.beam.mass_m * g
    rbm = rows[n] - float((out_m * weight) @ arm_m)
    s = data.ops.strips
    info = data.beam.info
    return {
        "alpha": float(sol[0]), "theta": float(sol[0]), "elevator": float(sol[1]),
        "eta": sol[2:].tolist(), "xi": xi, "delta": delta,
        "rbm": float(rbm),
        "rtm": float(rows[n + 1] - float((out_m * weight) @ root_arms(
            data.beam.mass_xy[:, 0], data.beam.mass_xy[:, 1], info["x_ea_root"],
            info["y_root"], info["tan_sweep_ea"])[2])),
        "strip_lift": lift, "strip_moment": mom, "strip_y": s.y.copy(),
        "strip_x": s.x_beam.copy(), "strip_surface": s.surface.copy(),
        "strip_width": s.width.copy(),
        "mass": data.beam.mass_m.copy(), "mass_x": data.beam.mass_xy[:, 0].copy(),
        "mass_y": data.beam.mass_xy[:, 1].copy(),
        "mass_on_wing": np.array([gname.startswith("wing") for gname in data.beam.mass_group]),
        "root": {"x": info["x_ea_root"], "y": info["y_root"],
                 "sweep": math.atan(info["tan_sweep_ea"])},
        "aero_rows": rows,
        "total_lift": float(lift.sum()), "half_weight": float(modes.mass * g),
    }


def trim_1g(config: dict[str, Any] | None = None,
            perturb: dict[str, Any] | None = None) -> dict[str, Any]:
    """Steady 1-g level-flight trim of the half-aircraft.

    Returns a dict with ``alpha`` (body angle = angle of attack, rad), ``elevator`` (rad),
    ``eta`` (static modal deflections), the spanwise distributions ``strip_y``, ``strip_x``
    (beam point), ``strip_lift`` (N), ``strip_moment`` (nose-up couple about the beam point,
    N m), the mass points ``mass``, ``mass_x``, ``mass_y``, ``mass_on_wing``, the root axes
    ``root`` and the 1-g wing-root ``rbm`` / ``rtm`` (N m) by force summation (lift minus
    weight outboard of the root; arms of :func:`gra_plant.structure.root_arms`).
    """
    return prepare(config, perturb).trim


# --------------------------------------------------------------------------- state space
def _pade_chain(taps: np.ndarray, max_section: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Chain of scaled 2nd-order Pade delays ``(1 - sT/2 + s^2T^2/12)/(1 + sT/2 + s^2T^2/12)``.

    Returns ``(A, B, C)``; the delayed signals at the taps (sorted ascending, seconds) are
    ``C x + u`` (each section passes its input through with unit feedthrough).
    """
    sections: list[float] = []
    tap_end: list[int] = []
    prev = 0.0
    for t in taps:
        d = float(t) - prev
        if d > 1e-9:
            n = max(1, math.ceil(d / max_section - 1e-9))
            sections += [d / n] * n
            prev = float(t)
        tap_end.append(len(sections))
    ns = 2 * len(sections)
    A, B = np.zeros((ns, ns)), np.zeros(ns)
    Cs = np.zeros((len(sections), ns))
    for i, T in enumerate(sections):
        blk = slice(2 * i, 2 * i + 2)
        A[blk, blk] = [[0.0, 2.0 / T], [-6.0 / T, -6.0 / T]]
        b = np.array([0.0, 6.0 / T])
        B[blk] = b
        for j in range(i):
            A[blk, :] += np.outer(b, Cs[j])
        Cs[i, 2 * i + 1] = -2.0
    cum = np.cumsum(Cs, axis=0) if len(sections) else np.zeros((0, ns))
    C = np.array([cum[e - 1] if e > 0 else np.zeros(ns) for e in tap_end]).reshape(-1, ns)
    return A, B, C


def assemble(data: PlantData, V: float, q: float) -> dict[str, Any]:
    """State-space matrices of Eq. (1) at speed ``V`` and dynamic pressure ``q``.

    The reduced-frequency RFA and all geometry are those of ``data``; only the speed-dependent
    scalings change, so flutter sweeps reuse this.
    """
    cfg = data.cfg
    g = cfg["flight"]["gravity"]
    modes = data.modes
    n = modes.phi.shape[1]
    ne = n - 2
    tau = data.b_ref / V
    beta = data.fit_s.lag * V / data.b_ref
    beta_g = data.fit_g.lag * V / data.b_ref
    fs, fc, fg = data.fit_s, data.fit_c, data.fit_g
    ng = data.gust_x.size
    order = np.argsort(data.gust_x)
    Agd, Bgd, Cgd_sorted = _pade_chain(data.gust_x[order] / V, cfg["aero"]["pade_max_delay"])
    Cgd = np.zeros_like(Cgd_sorted)
    Cgd[order] = Cgd_sorted
    Adw, Bdw, Cdw = _pade_chain(np.array([data.wing_tail_distance / V]),
                                cfg["aero"]["pade_max_delay"])
    n_gd, n_dw = Agd.shape[0], Adw.shape[0]

    names: list[str] = ["x_a", "z_a", "theta"] + [f"eta_{i + 1}" for i in range(ne)]
    names += ["x_a_dot", "z_a_dot", "q"] + [f"eta_dot_{i + 1}" for i in range(ne)]
    names += ["lag_z_a_dot", "lag_theta"] + [f"lag_eta_{i + 1}" for i in range(ne)]
    names += [f"lag_{s}" for s in SURFACES]
    names += [f"lag_gust_wing_{i + 1}" for i in range(ng - 1)] + ["lag_gust_tail"]
    names += [f"gust_delay_{i + 1}" for i in range(n_gd)]
    names += [f"downwash_delay_{i + 1}" for i in range(n_dw)]
    names += ["filt_a_z", "filt_a_z_wing", "filt_rbm", "filt_rtm"]
    units = ["m", "m", "rad"] + ["kg^0.5 m"] * ne + ["m/s", "m/s", "rad/s"] \
        + ["kg^0.5 m/s"] * ne + ["m", "rad"] + ["kg^0.5 m"] * ne + ["rad"] * 3 \
        + ["m/s"] * ng + ["m/s"] * n_gd + ["rad"] * n_dw + ["m/s^2", "m/s^2", "N m", "N m"]
    N = len(names)
    i_xa, i_xi = 0, slice(1, 1 + n)
    i_u, i_xd = 1 + n, slice(2 + n, 2 + 2 * n)
    o = 2 + 2 * n
    i_ls = slice(o, o + n)
    i_lc = slice(o + n, o + n + 3)
    i_lg = slice(o + n + 3, o + n + 3 + ng)
    o2 = o + n + 3 + ng
    i_gd = slice(o2, o2 + n_gd)
    i_dw = slice(o2 + n_gd, o2 + n_gd + n_dw)
    i_f = o2 + n_gd + n_dw

    P0 = np.diag((~data.rate_cols).astype(float))
    P1 = np.diag(data.rate_cols.astype(float) * tau)
    Ka = (fs.A0 + fs.A3) @ P0
    Ca = (fs.A0 + fs.A3) @ P1 + tau * fs.A1 @ P0
    Ma = tau * fs.A1 @ P1 + tau**2 * fs.A2 @ P0
    rows = fs.A0.shape[0]                         # n generalised + rbm + rtm

    # trimmed aerodynamic forces change with speed as 2 F0 u / V (F0 incl. the Munk couple)
    tr = data.trim
    f_u = 2.0 / V * tr["aero_rows"]

    # force expressions F = Fx x + Fu u + Fg wg + Fa xi'' for all rows
    Fx = np.zeros((rows, N))
    Fu = np.zeros((rows, 3))
    Fg = np.zeros((rows, 1))
    Fx[:, i_xi] = q * Ka
    Fx[:, i_xd] = q * Ca
    Fx[:, i_ls] = -q * fs.A3
    Fu[:] = q * (fc.A0 + fc.A3)
    Fx[:, i_lc] = -q * fc.A3
    Fx[:, i_gd] += q * (fg.A0 + fg.A3) @ Cgd
    Fg[:, 0] += q * (fg.A0 + fg.A3).sum(axis=1)
    Fx[:, i_lg] = -q * fg.A3
    aw_rate = data.aw_rate_v / V
    Fx[:, i_dw] += q * np.outer(data.f_dw, Cdw[0])
    Fx[:, i_xi] += q * np.outer(data.f_dw, data.aw_pos)
    Fx[:, i_xd] += q * np.outer(data.f_dw, aw_rate)
    Fx[:, i_u] += f_u
    Fa = q * Ma

    Mbar = np.diag(np.concatenate([[modes.mass, modes.pitch_inertia], np.ones(ne)]))
    zeta = cfg["structure"]["damping_ratio"]
    Kbar = np.diag(np.concatenate([[0.0, 0.0], modes.omega**2]))
    Cbar = np.diag(np.concatenate([[0.0, 0.0], 2 * zeta * modes.omega]))
    Minv = np.linalg.inv(Mbar - Fa[:n])
    Gx = Fx[:n].copy()
    Gx[:, i_xi] -= Kbar
    Gx[:, i_xd] -= Cbar
    acc_x, acc_u, acc_g = Minv @ Gx, Minv @ Fu[:n], Minv @ Fg[:n]

    A = np.zeros((N, N))
    B = np.zeros((N, 3))
    Bg = np.zeros((N, 1))
    A[i_xa, i_u] = 1.0
    A[i_xi, i_xd] = np.eye(n)
    D0 = modes.mass * g / cfg["aero"]["lift_to_drag"]
    A[i_u, i_u] = -2.0 * D0 / (modes.mass * V)
    A[i_u, 2 + n] = -g / V                     # column of z_a_dot: flight-path tilt of lift
    A[i_xd] = acc_x
    B[i_xd] = acc_u
    Bg[i_xd] = acc_g
    A[i_ls, i_xi] = beta * P0
    A[i_ls, i_xd] = beta * P1
    A[i_ls, i_ls] = -beta * np.eye(n)
    B[i_lc] = beta * np.eye(3)
    A[i_lc, i_lc] = -beta * np.eye(3)
    A[i_lg, i_gd] = beta_g * Cgd
    Bg[i_lg, 0] = beta_g
    A[i_lg, i_lg] = -beta_g * np.eye(ng)
    A[i_gd, i_gd] = Agd
    Bg[i_gd, 0] = Bgd
    A[i_dw, i_dw] = Adw
    A[i_dw, i_xi] += np.outer(Bdw, data.aw_pos)
    A[i_dw, i_xd] += np.outer(Bdw, aw_rate)

    # raw signals behind the measurement filters (they have feedthrough)
    load_acc = Fa[n:] + data.load_inertia
    raw = [
        (data.rows_imu[0] @ acc_x, data.rows_imu[0] @ acc_u, data.rows_imu[0] @ acc_g),
        (data.rows_tip[0] @ acc_x, data.rows_tip[0] @ acc_u, data.rows_tip[0] @ acc_g),
    ]
    for r in range(2):
        raw.append((Fx[n + r] + load_acc[r] @ acc_x, Fu[n + r] + load_acc[r] @ acc_u,
                    Fg[n + r] + load_acc[r] @ acc_g))
    wf = 2 * math.pi * cfg["sensors"]["filter_bandwidth_hz"]
    for j, (rx, ru, rg) in enumerate(raw):
        A[i_f + j] = wf * rx
        A[i_f + j, i_f + j] -= wf
        B[i_f + j] = wf * ru
        Bg[i_f + j] = wf * rg

    out_names = list(REQUIRED_OUTPUTS)
    out_units = ["m", "rad", "rad/s", "rad", "m/s^2", "g", "m", "rad", "m/s^2", "rad",
                 "N m", "N m"]
    C = np.zeros((len(out_names), N))
    Dg = np.zeros((len(out_names), 1))
    hi, ai = data.rows_imu
    hn, an = data.rows_nose
    C[0, i_xi] = hi
    C[1, i_xi] = ai
    C[2, i_xd] = ai
    C[3, i_xi] = ai
    C[3, i_xd] = -hi / V
    C[4, i_f] = 1.0
    C[5, i_f] = 1.0 / g
    C[6, i_xi] = data.rows_tip[0]
    C[7, i_xi] = data.rows_tip[1]
    C[8, i_f + 1] = 1.0
    C[9, i_xi] = an
    C[9, i_xd] = -hn / V
    Dg[9, 0] = 1.0 / V
    C[10, i_f + 2] = 1.0
    C[11, i_f + 3] = 1.0
    return {"A": A, "B": B, "Bg": Bg, "C": C, "Dg": Dg, "state_names": names,
            "state_units": units, "output_names": out_names, "output_units": out_units,
            "force": (Fx, Fu, Fg, Fa), "acc": (acc_x, acc_u, acc_g)}


# --------------------------------------------------------------------------- derivatives
def _rigid_force_transfer(data: PlantData, s: complex, V: float, q: float) -> np.ndarray:
    """Complex (Z, M) forces per unit ``z_a_dot`` and per unit ``theta`` at Laplace ``s``."""
    fs = data.fit_s
    tau = data.b_ref / V
    p = s * tau
    Qp = fs.A0 + fs.A1 * p + fs.A2 * p**2 + fs.A3 * p / (p + fs.lag)
    delay = np.exp(-s * data.wing_tail_distance / V)
    aw_rate = data.aw_rate_v / V
    F = np.zeros((2, 2), dtype=complex)
    F[:, 0] = q * (tau * Qp[:2, 0] + data.f_dw[:2] * aw_rate[0] * delay)
    F[:, 1] = q * (Qp[:2, 1] + data.f_dw[:2] * (data.aw_pos[1] + aw_rate[1] * s) * delay)
    return F


def rigid_derivatives(data: PlantData, s: complex, V: float, q: float) -> dict[str, float]:
    """Dimensional short-period derivatives matched at the complex frequency ``s``.

    Each force transfer ``F(s)`` is replaced by ``D0 + D1 s`` with real ``D0, D1`` equal at
    ``s`` (``s`` real-axis-free: ``Im s > 0``).  Per unit mass / pitch inertia:
    ``Z_w, Z_wdot`` (per z_a_dot, z_a_ddot), ``Z_theta, Z_thetadot``, likewise ``M_*``; and the
    classic alpha-form ``Z_alpha = Z_theta``, ``Z_alpha_dot = -V Z_wdot``,
    ``Z_q = Z_thetadot - Z_alpha_dot`` (same for M), with ``alpha = theta - z_a_dot / V``:
    ``z'' = Z_a alpha + Z_q q + Z_ad alpha'``, ``q' = M_a alpha + M_q q + M_ad alpha'``.
    """
    F = _rigid_force_transfer(data, s, V, q)
    if abs(s.imag) < 1e-9:
        raise ValueError(f"matching frequency must be complex, got {s}")
    D1 = F.imag / s.imag
    D0 = F.real - D1 * s.real
    m, iy = data.modes.mass, data.modes.pitch_inertia
    d = {"Z_w": D0[0, 0] / m, "Z_wdot": D1[0, 0] / m, "Z_theta": D0[0, 1] / m,
         "Z_thetadot": D1[0, 1] / m, "M_w": D0[1, 0] / iy, "M_wdot": D1[1, 0] / iy,
         "M_theta": D0[1, 1] / iy, "M_thetadot": D1[1, 1] / iy}
    d["Z_alpha"] = d["Z_theta"]
    d["Z_alpha_dot"] = -V * d["Z_wdot"]
    d["Z_q"] = d["Z_thetadot"] - d["Z_alpha_dot"]
    d["M_alpha"] = d["M_theta"]
    d["M_alpha_dot"] = -V * d["M_wdot"]
    d["M_q"] = d["M_thetadot"] - d["M_alpha_dot"]
    return {k: float(v) for k, v in d.items()}


def short_period_2dof(d: dict[str, float], V: float) -> np.ndarray:
    """Eigenvalues of the classic (alpha, q) short-period approximation from ``d``."""
    den = 1.0 + d["Z_alpha_dot"] / V
    a11 = -d["Z_alpha"] / V / den
    a12 = (1.0 - d["Z_q"] / V) / den
    A = np.array([[a11, a12],
                  [d["M_alpha"] + d["M_alpha_dot"] * a11, d["M_q"] + d["M_alpha_dot"] * a12]])
    return np.linalg.eigvals(A)


def _pick(eigs: np.ndarray, target: complex) -> complex:
    cand = eigs[eigs.imag > 1e-6]
    return complex(cand[np.argmin(np.abs(cand - target))])


# --------------------------------------------------------------------------- public builder
def _digest(cfg: dict[str, Any], pert: dict[str, float]) -> str:
    blob = json.dumps({"config": cfg, "perturb": pert}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def build_model(config: dict[str, Any] | None = None,
                perturb: dict[str, Any] | None = None) -> StateSpaceModel:
    """Build the aeroelastic state-space model of Eq. (1) for an aircraft configuration.

    Parameters
    ----------
    config : dict or None
        A configuration as returned by :func:`gra_plant.config.load_aircraft_config`
        (validated again here); ``None`` uses the packaged regional jet.
    perturb : dict, optional
        Fractional parameter changes ``{'stiffness': ds, 'mass': dm, 'aero': da}`` (e.g.
        ``+0.05``) for off-design plants; the state names stay the same.

    Raises
    ------
    ConfigError
        If the configuration or ``perturb`` is invalid (message names the key).
    """
    data = prepare(config, perturb)
    return model_from_data(data)


def model_from_data(data: PlantData) -> StateSpaceModel:
    """The design-point :class:`StateSpaceModel` (with ``meta``) of prepared plant data."""
    cfg = data.cfg
    fl = cfg["flight"]
    V, q, g = fl["speed"], fl["dynamic_pressure"], fl["gravity"]
    mats = assemble(data, V, q)
    eigs = np.linalg.eigvals(mats["A"])

    # short period: quasi-steady start, then match at the model's own eigenvalue
    s_guess = complex(-1.0, 2.5)
    for _ in range(2):
        d = rigid_derivatives(data, s_guess, V, q)
        s_guess = _pick(short_period_2dof(d, V), s_guess)
    s_sp = _pick(eigs, s_guess)
    d = rigid_derivatives(data, s_sp, V, q)
    sp_2dof = _pick(short_period_2dof(d, V), s_sp)
    slow = eigs[(eigs.imag > 1e-4) & (np.abs(eigs) < 0.5)]
    phugoid = complex(slow[np.argmin(np.abs(slow - 1j * math.sqrt(2) * g / V))]) \
        if slow.size else None

    modes = data.modes
    zeta = cfg["structure"]["damping_ratio"]
    mode_list = [{"index": i + 1, "frequency_hz": float(w / (2 * math.pi)), "damping": zeta,
                  "description": modes.descriptions[i]} for i, w in enumerate(modes.omega)]
    pw = planform_from(cfg["wing"])
    ph = planform_from(cfg["horizontal_tail"])
    S = pw.area
    # rigid whole-aircraft lift slope (per rad, on S): plunge row of the theta column + downwash
    cla_ac = (data.fit_s.A0[0, 1] + data.f_dw[0] * data.aw_pos[1]) / (0.5 * S)
    cm_alpha = (data.fit_s.A0[1, 1] + data.f_dw[1] * data.aw_pos[1]) / (0.5 * S * pw.mac)
    x_le_mac = float(pw.x_le(pw.y_mac))
    mach, kappa = fl["mach"], cfg["wing"]["airfoil"]["kappa"]
    rho = 2 * q / V**2
    trim = data.trim
    mass_full = 2 * modes.mass
    meta = {
        "builder": "gra_plant.builder (strip theory + Roger RFA, E190/E195-class half-model)",
        "config_digest": _digest(cfg, data.perturb),
        "config": cfg,
        "perturb": data.perturb,
        "flight_condition": {"V": V, "q": q, "rho": rho, "mach": mach,
                             "altitude": fl["altitude"], "g": g},
        "modes": mode_list,
        "rigid_derivatives": {**d, "convention": (
            "per unit mass/pitch inertia of the half-model; z up, theta nose-up, "
            "alpha = theta - z_a_dot/V; z'' = Z_alpha alpha + Z_q q + Z_alpha_dot alpha', "
            "q' = M_alpha alpha + M_q q + M_alpha_dot alpha'; matched at the model's "
            "short-period eigenvalue (s_match)"),
            "s_match": [s_sp.real, s_sp.imag], "V": V},
        "short_period": {"eigenvalue": [s_sp.real, s_sp.imag],
                         "frequency_rad_s": abs(s_sp), "damping": -s_sp.real / abs(s_sp),
                         "two_dof_eigenvalue": [sp_2dof.real, sp_2dof.imag]},
        "phugoid": None if phugoid is None else {
            "eigenvalue": [phugoid.real, phugoid.imag], "period_s": 2 * math.pi / phugoid.imag,
            "damping": -phugoid.real / abs(phugoid)},
        "rfa": {"lag_reduced": data.fit_s.lag, "lag_rad_s": data.fit_s.lag * V / data.b_ref,
                "lag_input": cfg["aero"]["rfa_lag"], "lag_kind": cfg["aero"]["rfa_lag_kind"],
                "b_ref": data.b_ref,
                "error_structural": data.fit_s.error, "error_controls": data.fit_c.error,
                "error_gust": data.fit_g.error, "gust_lag_reduced": data.fit_g.lag,
                "max_column_error_structural": float(data.fit_s.column_error.max()),
                "lag_comparison_structural": data.lag_comparison,
                "terms": "structural: A0..A3 (plunge-rate column without A2); controls and "
                         "gust: A0 + lag only (no input derivatives); the gust columns use "
                         "their own lag root aero.gust_lag_reduced"},
        "mass": {"half_model": modes.mass, "aircraft": mass_full, "x_cg": modes.x_cg,
                 "cg_mac_fraction": (modes.x_cg - x_le_mac) / pw.mac,
                 "pitch_inertia_aircraft": 2 * modes.pitch_inertia},
        "aircraft": {
            "wing_area": S, "mac": pw.mac, "span": 2 * pw.semispan,
            "wing_loading": mass_full * g / S,
            "CL_alpha_wing": aero.helmbold_lift_slope(pw.aspect_ratio, pw.tan_sweep(0.5),
                                                      mach, kappa),
            "CL_alpha_tail": aero.helmbold_lift_slope(ph.aspect_ratio, ph.tan_sweep(0.5),
                                                      mach, cfg["horizontal_tail"]["kappa"]),
            "CL_alpha_aircraft": float(cla_ac), "Cm_alpha": float(cm_alpha),
            "static_margin_mac": float(-cm_alpha / cla_ac),
            "engine": "two under-wing engines (E-jet layout)",
        },
        "trim": {"alpha": trim["alpha"], "elevator": trim["elevator"], "rbm_1g": trim["rbm"],
                 "rtm_1g": trim["rtm"]},
        "gust": {"tap_delays_s": (data.gust_x / V).tolist(), "reference": "nose, x = 0",
                 "wing_tail_delay_s": data.wing_tail_distance / V},
        "conventions": "x aft, y starboard, z up; w_g up; deflections trailing-edge down; "
                       "RBM tip-up, RTM nose-up about the root elastic axis; outputs are "
                       "increments from the 1-g trim; accelerations and loads are filtered",
    }
    return StateSpaceModel(
        A=mats["A"], B=mats["B"], Bg=mats["Bg"], C=mats["C"], Dg=mats["Dg"],
        state_names=tuple(mats["state_names"]), input_names=SURFACES,
        output_names=tuple(mats["output_names"]), state_units=tuple(mats["state_units"]),
        input_units=("rad", "rad", "rad"), output_units=tuple(mats["output_units"]),
        meta=copy.deepcopy(meta),
    )
