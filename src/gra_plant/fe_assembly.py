"""State-space matrices of the Nastran/DLM plant (Eq. 1) from prepared ``FeData``.

Modal equations with the Roger forces (reduced Laplace variable ``p = s tau``,
``tau = c_ref / (2 V)``, lag rates ``beta_l = b_l / tau``)::

    (M - q tau^2 A2) h'' + D h' + K h = q [(A0 + sum E_l) h + tau A1 h' - sum E_l lam_l]
                                        + q [(C0 + sum C_l) d - sum C_l mu_l]
                                        + q / V [(G0 + sum G_l) g - sum G_l nu_l]
    lam_l' = beta_l (h - lam_l),  mu_l' = beta_l (d - mu_l),  nu_l' = beta_l (g - nu_l)

``E_l (h - lam_l) = E_l p/(p + b_l) h``: the lag states are driven by the coordinates, never
by their derivatives.  ``d`` are the three surfaces and ``g`` the gust at the taps, both behind
a first-order filter (``aero.input_filter_hz``): the accelerations and the loads then depend on
the state (and, through the gust columns' ``A1`` term, on ``w_g``: ``Dg``), never on ``u``, so
Eq. (1) needs no ``D u`` term.  The gust columns add ``tau A1 g'`` to the bracket.  The taps
are the nose gust (at x = 0) through a chain of 2nd-order Pade delays
(:func:`gra_plant.penetration.pade_chain`, shared with the beam builder).

Outputs: Table 3's sensors (grid components of the mode shapes), RBM and RTM (the root
station's Mx and My), then every station's six loads, all increments from the 1-g trim.  The
station loads are the aerodynamic forces (their own Roger fit, same lags and lag states) minus
the inertial forces ``S M Phi h''`` of the station's grids.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gra_contract.topics import SENSOR_FIELDS
from gra_plant.fe_loads import LOAD_COMPONENTS
from gra_plant.outputs import OUTPUT_UNITS
from gra_plant.penetration import pade_chain

__all__ = ["assemble_fe"]


class _Layout:
    """Slices of the state vector."""

    def __init__(self, n_h: int, n_lag: int, n_c: int, n_pade: int, n_tap: int,
                 heave: int | None) -> None:
        self.heave = heave
        sizes = [("h", n_h), ("hd", n_h), ("lam", n_lag * n_h), ("d", n_c),
                 ("mu", n_lag * n_c), ("wf", 1), ("pade", n_pade), ("nu", n_lag * n_tap)]
        self.sl: dict[str, slice] = {}
        i = 0
        for name, n in sizes:
            self.sl[name] = slice(i, i + n)
            i += n
        self.n = i
        self.n_h, self.n_c, self.n_tap = n_h, n_c, n_tap

    def lag(self, block: str, l_idx: int) -> slice:
        width = {"lam": self.n_h, "mu": self.n_c, "nu": self.n_tap}[block]
        start = self.sl[block].start + l_idx * width
        return slice(start, start + width)


def _force_rows(fit_s: Any, fit_i: Any, lay: _Layout, tau: float, V: float, chain: tuple,
                wf: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Roger force rows per unit q: over the state, on ``w_g`` and on ``h''``.

    The rows on ``h''`` are ``tau^2 A2`` (and ``-tau A1 / V`` on the heave column).  The gust
    columns keep ``A1``: the taps' rate is ``C_g (A_g x_p + B_g w_f) + w_f'`` with the
    filter's ``w_f' = wf (w_g - w_f)``, so it needs the gust itself, not its derivative.
    """
    Ag, Bgp, Cg = chain
    n_c = lay.n_c
    F = np.zeros((fit_s.A0.shape[0], lay.n))
    F[:, lay.sl["h"]] = fit_s.A0 + fit_s.lag_terms.sum(axis=0)
    F[:, lay.sl["hd"]] = tau * fit_s.A1
    ctrl0 = fit_i.A0[:, :n_c] + fit_i.lag_terms[:, :, :n_c].sum(axis=0)
    gust0 = (fit_i.A0[:, n_c:] + fit_i.lag_terms[:, :, n_c:].sum(axis=0)) / V
    F[:, lay.sl["d"]] = ctrl0
    F[:, lay.sl["pade"]] = gust0 @ Cg
    F[:, lay.sl["wf"]] = gust0.sum(axis=1, keepdims=True)
    for li in range(len(fit_s.lags)):
        F[:, lay.lag("lam", li)] = -fit_s.lag_terms[li]
        F[:, lay.lag("mu", li)] = -fit_i.lag_terms[li][:, :n_c]
        F[:, lay.lag("nu", li)] = -fit_i.lag_terms[li][:, n_c:] / V
    gust1 = tau * fit_i.A1[:, n_c:] / V
    F[:, lay.sl["pade"]] += gust1 @ (Cg @ Ag)
    F[:, lay.sl["wf"]] += (gust1 @ (Cg @ Bgp - wf))[:, None]
    f_wg = (gust1 @ np.full(lay.n_tap, wf))[:, None]
    acc_terms = tau**2 * fit_s.A2
    if lay.heave is not None:
        # the heave column acts on the plunge angle -z'/V (and its rate), not on z
        j = lay.heave
        F[:, lay.sl["hd"].start + j] = -F[:, lay.sl["h"].start + j] / V
        F[:, lay.sl["h"].start + j] = 0.0
        acc_terms[:, j] = -tau * fit_s.A1[:, j] / V
    return F, f_wg, acc_terms


def _dynamics(data: Any, lay: _Layout, acc: np.ndarray, acc_g: np.ndarray, chain: tuple,
              beta: np.ndarray, wf: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``A, B, Bg``: kinematics, lag, filter and delay rows around the accelerations."""
    Ag, Bgp, Cg = chain
    n_h, n_c = lay.n_h, lay.n_c
    A = np.zeros((lay.n, lay.n))
    B = np.zeros((lay.n, n_c))
    Bg = np.zeros((lay.n, 1))
    s = lay.sl
    A[s["h"], s["hd"]] = np.eye(n_h)
    A[s["hd"]] = acc
    Bg[s["hd"]] = acc_g
    A[s["d"], s["d"]] = -wf * np.eye(n_c)
    B[s["d"]] = wf * np.eye(n_c)
    A[s["wf"], s["wf"]] = -wf
    Bg[s["wf"]] = wf
    A[s["pade"], s["pade"]] = Ag
    A[s["pade"], s["wf"]] = Bgp[:, None]
    for li, b in enumerate(beta):
        for blk, src, n in (("lam", s["h"], n_h), ("mu", s["d"], n_c)):
            A[lay.lag(blk, li), src] = b * np.eye(n)
            A[lay.lag(blk, li), lay.lag(blk, li)] = -b * np.eye(n)
        if lay.heave is not None:
            row = lay.lag("lam", li).start + lay.heave
            A[row, s["h"].start + lay.heave] = 0.0
            A[row, s["hd"].start + lay.heave] = -b / data.cfg["flight"]["speed"]
        nu = lay.lag("nu", li)
        A[nu, s["pade"]] = b * Cg
        A[nu, s["wf"]] = b
        A[nu, nu] = -b * np.eye(lay.n_tap)
    return A, B, Bg


def assemble_fe(data: Any) -> dict[str, Any]:
    """``A, B, Bg, C, Dg`` with state, output names and units (module docstring)."""
    cfg = data.cfg
    V, q = cfg["flight"]["speed"], data.q_dyn
    tau = 0.5 * cfg["reference"]["c_ref"] / V
    fm_s, fm_i = data.fits["modal_structural"], data.fits["modal_inputs"]
    beta = np.array(fm_s.lags) / tau
    chain = pade_chain(data.taps / V, cfg["aero"]["pade_max_delay"])
    n_h = data.phi.shape[1]
    heave = data.coord_names.index("heave") if "heave" in data.coord_names else None
    lay = _Layout(n_h, len(beta), 3, chain[0].shape[0], data.taps.size, heave)
    wf = 2 * math.pi * cfg["aero"]["input_filter_hz"]
    F, F_g, F_acc = _force_rows(fm_s, fm_i, lay, tau, V, chain, wf)
    F[:, lay.sl["h"]] -= data.Khh / q
    F[:, lay.sl["hd"]] -= data.Dhh / q
    acc_all = np.linalg.solve(data.Mhh - q * F_acc, q * np.hstack([F, F_g]))
    acc, acc_g = acc_all[:, :-1], acc_all[:, -1:]
    A, B, Bg = _dynamics(data, lay, acc, acc_g, chain, beta, wf)
    FL, FL_g, FL_acc = _force_rows(data.fits["stations_structural"],
                                   data.fits["stations_inputs"], lay, tau, V, chain, wf)
    inertia = data.S @ (data.fe.M @ data.phi)
    loads = q * (FL + FL_acc @ acc) - inertia @ acc
    loads_g = q * (FL_g + FL_acc @ acc_g) - inertia @ acc_g
    C, Dg, units = _sensor_rows(data, lay, acc, acc_g)
    root = [st.name for st in data.stations].index(cfg["monitoring"]["root"])
    C = np.vstack([C, loads[6 * root + 3], loads[6 * root + 4], loads])
    Dg = np.vstack([Dg, loads_g[6 * root + 3:6 * root + 5], loads_g])
    out_names = list(SENSOR_FIELDS) + ["rbm", "rtm"] + [
        f"{st.name}.{c}" for st in data.stations for c in LOAD_COMPONENTS]
    out_units = units + ["N m", "N m"] + ["N", "N", "N", "N m", "N m", "N m"] * len(
        data.stations)
    return {"A": A, "B": B, "Bg": Bg, "C": C, "Dg": Dg, "state_names": _state_names(data, lay),
            "state_units": _state_units(lay), "output_names": out_names,
            "output_units": out_units}


def _sensor_rows(data: Any, lay: _Layout, acc: np.ndarray, acc_g: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Rows of Table 3's sensors from their grid, component and kind."""
    V, g = data.cfg["flight"]["speed"], data.cfg["flight"]["gravity"]
    C = np.zeros((len(SENSOR_FIELDS), lay.n))
    Dg = np.zeros((len(SENSOR_FIELDS), 1))
    for i, name in enumerate(SENSOR_FIELDS):
        sen = data.cfg["sensors"][name]
        row = data.phi[data.fe.index(sen["grid"], sen["component"])]
        kind = sen["kind"]
        if kind == "displacement":
            C[i, lay.sl["h"]] = row
        elif kind == "velocity":
            C[i, lay.sl["hd"]] = row
        elif kind in ("acceleration", "load_factor"):
            scale = g if kind == "load_factor" else 1.0
            C[i] = row @ acc / scale
            Dg[i] = row @ acc_g / scale
        else:
            C[i, lay.sl["h"]] = row
            C[i, lay.sl["hd"]] = -data.phi[data.fe.index(sen["grid"], 3)] / V
            if kind == "alpha_vane":
                Dg[i, 0] = 1.0 / V
    return C, Dg, list(OUTPUT_UNITS[:len(SENSOR_FIELDS)])


def _state_names(data: Any, lay: _Layout) -> list[str]:
    h = data.coord_names
    n_lag = len(data.fits["modal_structural"].lags)
    names = [f"h_{c}" for c in h] + [f"hd_{c}" for c in h]
    names += [f"lag{li}_{c}" for li in range(n_lag) for c in h]
    names += [f"surf_{c}" for c in ("roa", "ria", "re")]
    names += [f"lag{li}_surf_{c}" for li in range(n_lag) for c in ("roa", "ria", "re")]
    names += ["gust_filter"] + [f"gust_delay_{i}" for i in range(lay.sl["pade"].stop -
                                                                 lay.sl["pade"].start)]
    names += [f"lag{li}_tap{t}" for li in range(n_lag) for t in range(lay.n_tap)]
    return names


def _state_units(lay: _Layout) -> list[str]:
    units = [""] * lay.n
    for i in range(lay.sl["hd"].start, lay.sl["hd"].stop):
        units[i] = "1/s"
    for blk in ("d", "mu"):
        for i in range(lay.sl[blk].start, lay.sl[blk].stop):
            units[i] = "rad"
    for blk in ("wf", "pade", "nu"):
        for i in range(lay.sl[blk].start, lay.sl[blk].stop):
            units[i] = "m/s"
    return units
