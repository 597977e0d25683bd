"""Unsteady strip-theory aerodynamics of the wing and horizontal tail.

Each lifting surface is cut into streamwise strips.  A strip of semichord ``b`` whose beam
(elastic-axis) point lies ``a b`` aft of mid-chord sees the heave ``h`` (up) and pitch ``alpha``
(nose-up) of that point.  Its lift (up) and nose-up moment about the beam point follow
Theodorsen's theory (Bisplinghoff, Ashley & Halfman, Eq. 5-308/309, written with ``h`` up)::

    L = pi rho b^2 (-h'' + V alpha' - b a alpha'')
        + a_s rho V b C(k) (-h' + V alpha + b (1/2 - a) alpha')
    M = pi rho b^2 (-b a h'' - V b (1/2 - a) alpha' - b^2 (1/8 + a^2) alpha'')
        + a_s rho V b^2 (a + 1/2) C(k) (-h' + V alpha + b (1/2 - a) alpha')

where the thin-aerofoil slope ``2 pi`` of the circulatory part is replaced by the section slope
``a_s(y)``: the DATCOM (Helmbold-Diederich) lift-curve slope of the whole surface, which carries
the Prandtl-Glauert compressibility and finite-span corrections, distributed spanwise by
Schrenk's approximation ``a_s c = CL_a (c + c_elliptic) / 2``.

Controls: a plain flap of chord ratio ``E`` adds the circulatory lift ``a_s tau C(k) delta``
(``tau = 1 - (theta_h - sin theta_h)/pi``, ``cos theta_h = 2E - 1``, thin-aerofoil theory) and the
camber moment ``cm_delta = -sin(theta_h)(1 - cos theta_h)/2`` about the quarter chord; the flap's
apparent-mass terms are dropped.  Gust: the Sears function referred to the strip's leading edge,
``S_LE(k) = S(k) e^{-ik}``, applied to the gust that reaches that leading edge.

Everything is returned divided by the dynamic pressure ``q = rho V^2 / 2`` (so ``rho`` drops out).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.special import hankel2, jv

from gra_plant.beam import BeamModel
from gra_plant.structure import Planform, planform_from, root_arms


class AeroError(ValueError):
    """Aerodynamic data or arguments are invalid; the message names the value."""


# --------------------------------------------------------------------------- 2-D functions
def theodorsen(k: Any) -> np.ndarray:
    """Theodorsen's function ``C(k) = H1(k) / (H1(k) + i H0(k))`` (Hankel functions of the
    second kind), with ``C(0) = 1``."""
    k = np.atleast_1d(np.asarray(k, dtype=float))
    if np.any(k < 0) or not np.all(np.isfinite(k)):
        raise AeroError(f"reduced frequencies must be finite and >= 0, got {k}")
    out = np.ones(k.shape, dtype=complex)
    nz = k > 0
    h1, h0 = hankel2(1, k[nz]), hankel2(0, k[nz])
    out[nz] = h1 / (h1 + 1j * h0)
    return out


def sears_leading_edge(k: Any) -> np.ndarray:
    """Sears function referred to the leading edge: ``[C (J0 - i J1) + i J1] e^{-ik}``."""
    k = np.atleast_1d(np.asarray(k, dtype=float))
    s_mid = theodorsen(k) * (jv(0, k) - 1j * jv(1, k)) + 1j * jv(1, k)
    return s_mid * np.exp(-1j * k)


def helmbold_lift_slope(aspect_ratio: float, tan_sweep_half: float, mach: float,
                        kappa: float = 1.0) -> float:
    """DATCOM lift-curve slope per rad (Helmbold-Diederich with Prandtl-Glauert):

    ``CL_a = 2 pi A / (2 + sqrt(A^2 beta^2 / kappa^2 (1 + tan^2 L_half / beta^2) + 4))``,
    ``beta = sqrt(1 - M^2)``.
    """
    if not (aspect_ratio > 0 and 0 <= mach < 1 and kappa > 0):
        raise AeroError(f"need A > 0, 0 <= M < 1, kappa > 0; got A={aspect_ratio}, M={mach}, "
                        f"kappa={kappa}")
    beta2 = 1.0 - mach * mach
    root = math.sqrt(aspect_ratio**2 * beta2 / kappa**2 * (1 + tan_sweep_half**2 / beta2) + 4)
    return 2 * math.pi * aspect_ratio / (2 + root)


def flap_theory(chord_ratio: float) -> tuple[float, float]:
    """Thin-aerofoil plain-flap effectiveness ``tau = dalpha/ddelta`` and ``dcm_c/4/ddelta``."""
    if not 0.0 < chord_ratio < 1.0:
        raise AeroError(f"flap chord ratio must be in (0, 1), got {chord_ratio}")
    th = math.acos(2 * chord_ratio - 1)
    tau = 1 - (th - math.sin(th)) / math.pi
    cm = -0.5 * math.sin(th) * (1 - math.cos(th))
    return tau, cm


# --------------------------------------------------------------------------- strips
@dataclass
class Strips:
    """Geometry, kinematics and section data of all aerodynamic strips (arrays of length S).

    ``rows_h`` / ``rows_a`` map the FE DOFs to the heave (up) and nose-up pitch of each strip's
    beam point.  ``control`` is the surface index (0 roa, 1 ria, 2 re) or -1.
    """

    surface: np.ndarray          # 0 wing, 1 tail
    y: np.ndarray
    width: np.ndarray
    chord: np.ndarray
    x_le: np.ndarray
    x_beam: np.ndarray
    a: np.ndarray                # beam point aft of mid-chord, in semichords
    slope: np.ndarray            # section lift slope (incl. q_t/q on the tail), per rad
    rows_h: np.ndarray
    rows_a: np.ndarray
    control: np.ndarray
    tau: np.ndarray              # flap effectiveness (incl. empirical efficiency)
    cm_flap: np.ndarray
    outboard: np.ndarray         # wing strips outboard of the root station
    gust_group: np.ndarray
    incidence: np.ndarray        # rigging + twist - zero-lift angle (rad), for trim
    cm0: np.ndarray
    efficiency: np.ndarray       # q_local / q

    @property
    def b(self) -> np.ndarray:
        return 0.5 * self.chord


def _schrenk_slope(pf: Planform, y: np.ndarray, cl_a: float) -> np.ndarray:
    c = pf.chord(y)
    c_ell = 4 * pf.area / (math.pi * 2 * pf.semispan) * np.sqrt(np.clip(1 - (y / pf.semispan)
                                                                         ** 2, 0, 1))
    return cl_a * (c + c_ell) / (2 * c)


def surface_lift_slope(section: dict[str, Any], mach: float, kappa: float) -> float:
    """Helmbold/DATCOM CL_alpha of a config lifting-surface section."""
    pf = planform_from(section)
    return helmbold_lift_slope(pf.aspect_ratio, pf.tan_sweep(0.5), mach, kappa)


def _strip_edges(pf: Planform, n_strips: int, y_root: float | None) -> np.ndarray:
    """Strip edges: two carry-through strips inboard of ``y_root`` (the wing), then even."""
    if y_root is None:
        return np.linspace(0.0, pf.semispan, n_strips + 1)
    return np.concatenate([np.linspace(0.0, y_root, 3),
                           np.linspace(y_root, pf.semispan, n_strips + 1)[1:]])


def _strip_flap(ctl: dict[str, Any], names: tuple[str, ...], eta: float
                ) -> tuple[int, float, float]:
    """``(surface index, tau, cm_delta)`` of the flap covering span fraction ``eta`` (the
    last of ``names`` that does), or ``(-1, 0, 0)``; both include the flap efficiency."""
    ctrl, tau, cmf = -1, 0.0, 0.0
    for name in names:
        s = ctl[name]
        if s["eta_start"] <= eta <= s["eta_end"]:
            ctrl = ("roa", "ria", "re").index(name)
            tau0, cm0 = flap_theory(s["chord_ratio"])
            tau, cmf = tau0 * ctl["flap_efficiency"], cm0 * ctl["flap_efficiency"]
    return ctrl, tau, cmf


def _strip_rigging(wing: dict[str, Any], eta: float) -> tuple[float, float]:
    """Wing incidence (rigging + linear twist - zero-lift angle, rad) and ``cm0`` at ``eta``."""
    af = wing["airfoil"]
    inc = math.radians(wing["incidence_deg"] + wing["twist_tip_deg"] * eta
                       - af["alpha_zero_lift_deg"])
    return inc, af["cm0"]


def build_strips(cfg: dict[str, Any], beam: BeamModel, aero_scale: float = 1.0) -> Strips:
    """Strips of the wing (carry-through + outboard) and tail with their FE kinematics."""
    wing, ht, ctl = cfg["wing"], cfg["horizontal_tail"], cfg["controls"]
    mach = cfg["flight"]["mach"]
    cols: dict[str, list[Any]] = {k: [] for k in Strips.__dataclass_fields__}
    surfaces = (
        (0, "wing", wing, wing["airfoil"]["kappa"], 1.0),
        (1, "htail", ht, ht["kappa"], ht["efficiency"]),
    )
    for sid, group, sec, kappa, eff in surfaces:
        pf = planform_from(sec)
        cl_a = helmbold_lift_slope(pf.aspect_ratio, pf.tan_sweep(0.5), mach, kappa)
        edges = _strip_edges(pf, sec["n_strips"], wing["root_station"] if sid == 0 else None)
        yc = 0.5 * (edges[1:] + edges[:-1])
        slope = _schrenk_slope(pf, yc, cl_a) * eff * aero_scale
        for j, y in enumerate(yc):
            rows = beam.rows_at(group, float(y), 1)
            xb = beam.beam_x(group, float(y))
            c = float(pf.chord(y))
            eta = y / pf.semispan
            cols["surface"].append(sid)
            cols["y"].append(y)
            cols["width"].append(edges[j + 1] - edges[j])
            cols["chord"].append(c)
            cols["x_le"].append(float(pf.x_le(y)))
            cols["x_beam"].append(xb)
            cols["a"].append((xb - (float(pf.x_le(y)) + 0.5 * c)) / (0.5 * c))
            cols["slope"].append(slope[j])
            cols["rows_h"].append(rows[0])
            cols["rows_a"].append(rows[2])
            cols["efficiency"].append(eff * aero_scale)
            ctrl, tau, cmf = _strip_flap(ctl, ("roa", "ria") if sid == 0 else ("re",), eta)
            cols["control"].append(ctrl)
            cols["tau"].append(tau)
            cols["cm_flap"].append(cmf)
            cols["outboard"].append(sid == 0 and y > wing["root_station"])
            inc, cm0 = _strip_rigging(wing, eta) if sid == 0 else (
                math.radians(ht["incidence_deg"]), 0.0)
            cols["incidence"].append(inc)
            cols["cm0"].append(cm0)
            cols["gust_group"].append(0)
    arr = {k: np.array(v) for k, v in cols.items()}
    strips = Strips(**arr)
    _assign_gust_groups(strips, cfg["aero"]["gust_wing_groups"])
    return strips


def _assign_gust_groups(strips: Strips, n_wing: int) -> None:
    wing_idx = np.flatnonzero(strips.surface == 0)
    n_wing = min(n_wing, wing_idx.size)
    for g, chunk in enumerate(np.array_split(wing_idx, n_wing)):
        strips.gust_group[chunk] = g
    strips.gust_group[strips.surface == 1] = n_wing


def gust_group_delays(strips: Strips, V: float, x_nose: float = 0.0) -> np.ndarray:
    """Lift-weighted leading-edge arrival time of the gust (s) for each gust group."""
    n = int(strips.gust_group.max()) + 1
    wgt = strips.slope * strips.chord * strips.width
    t_le = (strips.x_le - x_nose) / V
    return np.array([np.average(t_le[strips.gust_group == g], weights=wgt[strips.gust_group
                                                                          == g])
                     for g in range(n)])


# --------------------------------------------------------------------------- frequency domain
@dataclass
class AeroOperators:
    """Strip-level unit forces and projections used to build generalised aerodynamic forces.

    ``project`` maps strip lift and moment (per q) to the rows of interest: the generalised
    coordinates, then the wing-root bending and torsion moments (beam axes at the root).
    """

    strips: Strips
    Phi_h: np.ndarray            # (S, n_xi) strip heave per generalised coordinate
    Phi_a: np.ndarray            # (S, n_xi) strip pitch per generalised coordinate
    proj_lift: np.ndarray           # (n_rows, S)
    proj_moment: np.ndarray           # (n_rows, S)
    munk_rows_h: np.ndarray      # (n_xi,) fuselage heave at the Munk reference station
    munk_rows_a: np.ndarray
    munk_gain: float             # (k2 - k1) Vol, half-model, per q
    b_ref: float
    downwash_gradient: float


def make_operators(strips: Strips, phi: np.ndarray, beam: BeamModel, cfg: dict[str, Any],
                   b_ref: float, aero_scale: float = 1.0) -> AeroOperators:
    """Kinematic and load-projection operators for modal coordinates ``phi`` (FE x n_xi)."""
    Phi_h = strips.rows_h @ phi
    Phi_a = strips.rows_a @ phi
    info = beam.info
    bm_L, bm_M, tq_L, tq_M = root_arms(strips.x_beam, strips.y, info["x_ea_root"],
                                       info["y_root"], info["tan_sweep_ea"])
    out = strips.outboard.astype(float)
    proj_lift = np.vstack([Phi_h.T, out * bm_L, out * tq_L])
    proj_moment = np.vstack([Phi_a.T, out * bm_M, out * tq_M])
    fus = cfg["fuselage"]
    x_m = 0.45 * fus["length"]      # centroid of a slender nose-heavy body (assumed)
    rows = beam.rows_at("fuselage", x_m, 0)
    return AeroOperators(
        strips=strips, Phi_h=Phi_h, Phi_a=Phi_a, proj_lift=proj_lift, proj_moment=proj_moment,
        munk_rows_h=rows[0] @ phi, munk_rows_a=rows[2] @ phi,
        munk_gain=fus["munk_factor"] * fus["volume"] * aero_scale,  # 2 q kVol / 2 (half)
        b_ref=b_ref, downwash_gradient=cfg["horizontal_tail"]["downwash_gradient"],
    )


def structural_gaf(ops: AeroOperators, k: np.ndarray, V: float, rate_columns: np.ndarray
                   ) -> np.ndarray:
    """GAF matrices Q(ik) (n_k, n_rows, n_xi) for the structural coordinates, per q.

    Column ``j`` with ``rate_columns[j]`` true is expressed per unit of the non-dimensional rate
    ``(b_ref / V) xi_dot_j`` instead of ``xi_j`` (the plunge, whose position exerts no force).
    The tail-downwash effect is not included here (it is a separate delayed input).
    """
    s = ops.strips
    b = s.b[:, None]
    a = s.a[:, None]
    tau_ref = ops.b_ref / V
    out = np.zeros((k.size, ops.proj_lift.shape[0], ops.Phi_h.shape[1]), dtype=complex)
    rate = np.broadcast_to(rate_columns.astype(bool)[None, :], ops.Phi_h.shape)
    for i, kk in enumerate(k):
        w = kk * V / ops.b_ref
        iw = 1j * w
        # rate columns are driven by a unit (b_ref/V) xi_dot, finite even at k = 0
        hd = np.where(rate, ops.Phi_h / tau_ref, iw * ops.Phi_h)
        hdd = np.where(rate, iw * ops.Phi_h / tau_ref, -(w**2) * ops.Phi_h)
        al = np.where(rate, 0.0, ops.Phi_a)
        ald = np.where(rate, 0.0, iw * ops.Phi_a)
        aldd = np.where(rate, 0.0, -(w**2) * ops.Phi_a)
        ck = theodorsen(kk * s.b / ops.b_ref)[:, None]
        circ = -hd + V * al + b * (0.5 - a) * ald
        eff = s.efficiency[:, None]
        fac = 2.0 / V**2 * s.width[:, None]
        L = fac * (eff * np.pi * b**2 * (-hdd + V * ald - b * a * aldd)
                   + s.slope[:, None] * V * b * ck * circ)
        M = fac * (eff * np.pi * b**2 * (-b * a * hdd - V * b * (0.5 - a) * ald
                                          - b**2 * (0.125 + a**2) * aldd)
                   + s.slope[:, None] * V * b**2 * (a + 0.5) * ck * circ)
        Q = ops.proj_lift @ L + ops.proj_moment @ M
        # slender-body (Munk) couple on the fuselage: q (k2-k1) Vol (alpha_f - h_f' / V)
        hm = np.where(rate[0], ops.munk_rows_h / tau_ref, iw * ops.munk_rows_h)
        am = np.where(rate[0], 0.0, ops.munk_rows_a)
        Q[: ops.Phi_h.shape[1]] += np.outer(ops.munk_rows_a, ops.munk_gain * (am - hm / V))
        out[i] = Q
    return out


def control_gaf(ops: AeroOperators, k: np.ndarray, V: float) -> np.ndarray:
    """GAF (n_k, n_rows, 3) of the three surfaces (roa, ria, re), per q and per rad."""
    s = ops.strips
    out = np.zeros((k.size, ops.proj_lift.shape[0], 3), dtype=complex)
    for i, kk in enumerate(k):
        ck = theodorsen(kk * s.b / ops.b_ref)
        lift = s.width * s.chord * s.slope * s.tau * ck
        mom = lift * s.b * (s.a + 0.5) + s.width * s.chord**2 * s.cm_flap * s.slope / (2 * np.pi)
        for c in range(3):
            sel = (s.control == c).astype(float)
            out[i, :, c] = ops.proj_lift @ (lift * sel) + ops.proj_moment @ (mom * sel)
    return out


def gust_gaf(ops: AeroOperators, k: np.ndarray, V: float, group_delays: np.ndarray
             ) -> np.ndarray:
    """GAF (n_k, n_rows, n_groups) per q and per (m/s) of the gust at each group's tap.

    Strips see the Sears lift of the gust reaching their leading edge; the residual delay
    between a strip's leading edge and its group's tap is kept exactly as a phase.  The tail
    sees ``(1 - d eps/d alpha)`` of the gust: the wing's gust-induced downwash is convected with
    the gust itself and reaches the tail at the same time.
    """
    s = ops.strips
    t_le = s.x_le / V
    resid = t_le - group_delays[s.gust_group]
    dw = np.where(s.surface == 1, 1.0 - ops.downwash_gradient, 1.0)
    n_g = group_delays.size
    out = np.zeros((k.size, ops.proj_lift.shape[0], n_g), dtype=complex)
    for i, kk in enumerate(k):
        w = kk * V / ops.b_ref
        sk = sears_leading_edge(kk * s.b / ops.b_ref)
        lift = s.width * s.chord * s.slope * sk * np.exp(-1j * w * resid) * dw / V
        mom = lift * s.b * (s.a + 0.5)
        for g in range(n_g):
            sel = (s.gust_group == g).astype(float)
            out[i, :, g] = ops.proj_lift @ (lift * sel) + ops.proj_moment @ (mom * sel)
    return out


def downwash_operators(ops: AeroOperators, V: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Wing mean angle of attack and the tail force per unit downwash angle.

    Returns ``(aw_pos, aw_rate, f_dw)``: the lift-weighted 3/4-chord angle of attack of the wing
    strips ``alpha_w = aw_pos . xi + aw_rate . xi_dot`` (quasi-steady), and the rows (n_rows,)
    of tail lift and moment per q and per rad of downwash ``eps`` at the tail (quasi-steady).
    The tail sees ``eps(t) = (d eps / d alpha) alpha_w(t - l / V)``; the delay is realised with
    Pade states by the builder.
    """
    s = ops.strips
    wing = s.surface == 0
    wgt = np.where(wing, s.slope * s.chord * s.width, 0.0)
    wgt = wgt / wgt.sum()
    aw_pos = wgt @ ops.Phi_a
    aw_rate = wgt @ ((-ops.Phi_h + (s.b * (0.5 - s.a))[:, None] * ops.Phi_a) / V)
    tail = (s.surface == 1).astype(float)
    lift = -ops.downwash_gradient * tail * s.width * s.chord * s.slope
    mom = lift * s.b * (s.a + 0.5)
    return aw_pos, aw_rate, ops.proj_lift @ lift + ops.proj_moment @ mom


def steady_offsets(ops: AeroOperators) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Strip lift and moment per q of the rigging (incidence, twist, camber) at zero body angle,
    and the rows they produce, for the 1-g trim.  The tail sees ``-eps0`` from the wing's rigging.
    """
    s = ops.strips
    wing = s.surface == 0
    wgt = np.where(wing, s.slope * s.chord * s.width, 0.0)
    eps0 = ops.downwash_gradient * float(wgt @ s.incidence / wgt.sum())
    alpha0 = np.where(wing, s.incidence, s.incidence - eps0)
    lift = s.width * s.chord * s.slope * alpha0
    mom = lift * s.b * (s.a + 0.5) + s.width * s.chord**2 * s.cm0 * s.efficiency
    return lift, mom, ops.proj_lift @ lift + ops.proj_moment @ mom
