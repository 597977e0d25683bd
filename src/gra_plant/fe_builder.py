"""The plant of Eq. (1) from a Nastran model and doublet-lattice aerodynamics.

Steps (each timed into ``meta['build_seconds']``), from a model description file
(:mod:`gra_plant.fe_config`):

1. read KGG, MGG, GM (HDF5) and the bulk data; the DOF table from the RBE2s
   (:mod:`gra_plant.nastran`, :mod:`gra_plant.fe_model`);
2. mass and CG of MGG; free-free modes on the free DOF (cached), the kept elastic modes plus
   exact rigid-body modes about the CG;
3. aero boxes from CAERO1, nearest-neighbour spline (:mod:`gra_plant.fe_aero`), surfaces from
   AESURF/AELIST, gust taps;
4. DLM ``Q_jj`` at k = 0 (VLM) and the reduced frequencies, with panelaero (cached,
   :mod:`gra_plant.dlm`);
5. generalised forces of the modes, surfaces and gust taps on the modal coordinates and on the
   monitoring stations;
6. Roger fits with the chosen lags (:func:`gra_plant.rfa.fit_roger_lags`), errors reported;
7. 1-g trim (:func:`gra_plant.fe_loads.solve_trim`) and the stations' 1-g loads;
8. the state-space matrices (:mod:`gra_plant.fe_assembly`).

The model is the full (not half) aircraft in inertial modal coordinates: the rigid modes are
small rotations and translations about the CG at constant speed, so the lift vector does not
tilt with the flight path and there is no phugoid (the gusts of interest last < 2 s).
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gra_design.statespace import StateSpaceModel
from gra_plant import dlm, fe_aero, fe_loads, rfa
from gra_plant.fe_cache import cached_array
from gra_plant.fe_config import load_model_description
from gra_plant.fe_model import RIGID_DOFS, FeModel, free_free_modes, mass_properties, rigid_modes
from gra_plant.gust import isa_density
from gra_plant.nastran import read_bulk, read_dmi, read_h5_matrices

__all__ = ["FeData", "prepare_fe", "build_fe_model", "model_from_fe_data"]


@dataclass
class FeData:
    """Everything the state-space assembly needs, with the build's provenance."""

    cfg: dict[str, Any]
    fe: FeModel
    mass: dict[str, Any]
    omega_all: np.ndarray           # all computed free-free frequencies (rad/s)
    coord_names: list[str]
    phi: np.ndarray                 # (n_g, n_h)
    Mhh: np.ndarray
    Khh: np.ndarray
    Dhh: np.ndarray
    panels: dlm.Panels
    spline: fe_aero.Spline
    stations: list[fe_loads.Station]
    S: np.ndarray                   # station matrix (6 n_st, n_g)
    w_controls: np.ndarray          # (n_box, 3)
    taps: np.ndarray                # gust tap x (m)
    w_taps: np.ndarray              # (n_box, n_tap) per unit gust angle
    k: np.ndarray                   # reduced frequencies incl. 0
    fits: dict[str, rfa.RogerFitLags]
    trim: dict[str, Any]
    seconds: dict[str, float] = field(default_factory=dict)
    qjj0: np.ndarray | None = None  # steady AIC (for checks)

    @property
    def q_dyn(self) -> float:
        """Dynamic pressure (Pa) at the flight condition."""
        fl = self.cfg["flight"]
        return 0.5 * isa_density(fl["altitude"]) * fl["speed"] ** 2


def _timed(seconds: dict[str, float], name: str, t0: float) -> float:
    t = time.perf_counter()
    seconds[name] = seconds.get(name, 0.0) + t - t0
    return t


def _modes(fe: FeModel, n_modes: int) -> tuple[np.ndarray, np.ndarray]:
    def compute() -> dict[str, np.ndarray]:
        w, phi, _ = free_free_modes(fe, n_modes)
        return {"w": w, "phi": phi}

    value, _ = cached_array("fe-modes", "gra_plant.fe_model",
                            (fe.K.data, fe.K.indices, fe.M.data, fe.M.indices, fe.T.data,
                             fe.T.indices, n_modes), compute)
    return np.asarray(value["w"]), np.asarray(value["phi"])


def prepare_fe(cfg: dict[str, Any] | str | Path) -> FeData:
    """Run steps 1-7 of the module docstring on a model description (dict or file).

    Long because it is the build's one list of steps in order, each timed.

    Raises
    ------
    ConfigError, NastranError
        Naming the bad key, file, card or value.
    """
    if not isinstance(cfg, dict):
        cfg = load_model_description(cfg)
    sec: dict[str, float] = {}
    t = time.perf_counter()
    s, a, fl = cfg["structure"], cfg["aero"], cfg["flight"]
    bulk = read_bulk(s["bulk"])
    fe = FeModel.from_matrices(bulk, read_h5_matrices(s["matrices"]), s["matrices"])
    t = _timed(sec, "read matrices and bulk data", t)
    mass = mass_properties(fe)
    first, last = s["elastic_modes"]
    w_all, phi_all = _modes(fe, last)
    n_rigid = int(np.sum(w_all < 1e-3 * w_all.max()))
    if first <= n_rigid:
        raise ValueError(f"{cfg['source']}: structure.elastic_modes: starts at {first}, but "
                         f"modes 1-{n_rigid} are rigid-body modes")
    rb = rigid_modes(fe.xyz, mass["cg"])[:, [RIGID_DOFS.index(r) for r in s["rigid_body"]]]
    phi = np.hstack([rb, phi_all[:, first - 1:last]])
    names = list(s["rigid_body"]) + [f"mode_{i}" for i in range(first, last + 1)]
    Mhh = phi.T @ (fe.M @ phi)
    omega = np.concatenate([np.zeros(len(s["rigid_body"])), w_all[first - 1:last]])
    t = _timed(sec, "mass, CG and free-free modes", t)
    aero_bulk = read_bulk(a["caero"] + a["aesurf"] + a["aelist"])
    panels = dlm.panels_from_caero1(aero_bulk)
    spline = fe_aero.nearest_spline(panels, fe.xyz)
    coords = aero_bulk.coords()
    w_c = np.column_stack([
        fe_aero.control_downwash(aero_bulk, panels, coords, cfg["controls"][c]["aesurf"],
                                 cfg["controls"][c]["span_fraction"], f"controls.{c}")
        for c in ("roa", "ria", "re")])
    taps, w_taps = fe_aero.gust_taps(panels, a["gust_tap_spacing"])
    stations = fe_loads.read_stations(cfg["monitoring"]["stations"], fe.grid_ids)
    if cfg["monitoring"]["root"] not in [st.name for st in stations]:
        raise ValueError(f"{cfg['source']}: monitoring.root: no station "
                         f"{cfg['monitoring']['root']!r} in {cfg['monitoring']['stations']}")
    S = fe_loads.station_matrix(stations, fe.grid_ids, fe.xyz)
    t = _timed(sec, "panels, spline, surfaces, stations", t)
    k = np.concatenate([[0.0], a["reduced_frequencies"]])
    qjj = np.empty((k.size, panels.n, panels.n), complex)
    qjj[0] = dlm.vlm_matrix(panels, fl["mach"])
    qjj[1:], _ = dlm.aic_matrices(panels, fl["mach"], k[1:], cfg["reference"]["c_ref"])
    t = _timed(sec, "DLM AIC matrices (panelaero)", t)
    data = FeData(cfg, fe, mass, w_all, names, phi, Mhh, np.diag(omega**2),
                  np.diag(2 * s["damping"] * omega), panels, spline, stations, S, w_c, taps,
                  w_taps, k, {}, {}, sec, qjj[0].real)
    heave = names.index("heave") if "heave" in names else None
    gaf = fe_aero.generalised_forces(qjj, k, cfg["reference"]["c_ref"], spline, phi,
                                     np.vstack([phi.T, S]), np.hstack([w_c, w_taps]),
                                     angle_column=heave, w_angle=panels.N[:, 2])
    t = _timed(sec, "generalised aerodynamic forces", t)
    data.fits = _fit_all(gaf, k, phi.shape[1], _lag_roots(a, k), heave)
    t = _timed(sec, "Roger fits", t)
    data.trim = _trim(data, camber=_camber(a, panels))
    _timed(sec, "1-g trim", t)
    return data


def _lag_roots(a: dict[str, Any], k: np.ndarray) -> tuple[float, ...]:
    if a["lag_roots"] is not None:
        return tuple(a["lag_roots"])
    return tuple(np.geomspace(k[-1] / 20.0, k[-1] / 2.0, a["n_lags"]))


def _camber(a: dict[str, Any], panels: dlm.Panels) -> np.ndarray:
    if a["camber_twist"] is None:
        return np.zeros(panels.n)
    w = read_dmi(read_bulk([a["camber_twist"]]), "W2GJ")
    if w.shape[0] != panels.n:
        raise ValueError(f"aero.camber_twist: DMI W2GJ has {w.shape[0]} rows, the aero grid "
                         f"{panels.n} boxes")
    return w[:, 0]


def _fit_all(gaf: np.ndarray, k: np.ndarray, n_h: int, lags: tuple[float, ...],
             heave: int | None) -> dict[str, rfa.RogerFitLags]:
    """Roger fits of the modal rows and of the station rows, structural and input columns.

    The structural columns keep ``A1`` and ``A2`` but for the heave column, which is fitted
    as a function of the plunge angle ``-z'/V`` (``A2`` would need its third derivative);
    the surface columns use ``A0`` and the lags only (their ``A1`` and ``A2`` would need the
    deflection rate), the gust columns ``A0``, ``A1`` and the lags (the taps' rate is known
    from the delay chain; ``A2`` would need the gust's derivative).
    """
    out = {}
    use_a2 = np.ones(n_h, dtype=bool)
    if heave is not None:
        use_a2[heave] = False
    gust_a1 = np.arange(gaf.shape[2] - n_h) >= 3
    for rows, rname in ((slice(0, n_h), "modal"), (slice(n_h, None), "stations")):
        out[f"{rname}_structural"] = rfa.fit_roger_lags(k, gaf[:, rows, :n_h], lags, True,
                                                        use_a2)
        out[f"{rname}_inputs"] = rfa.fit_roger_lags(k, gaf[:, rows, n_h:], lags, gust_a1,
                                                    False)
    return out


def _trim(data: FeData, camber: np.ndarray) -> dict[str, Any]:
    """1-g trim and the stations' 1-g loads (:func:`gra_plant.fe_loads.solve_trim`)."""
    cfg, fl = data.cfg, data.cfg["flight"]
    names = data.coord_names
    if "heave" not in names or "pitch" not in names:
        raise ValueError(f"{cfg['source']}: structure.rigid_body: the 1-g trim needs heave "
                         "and pitch")
    q = data.q_dyn
    G, phi = data.spline.G, data.phi
    qjj0 = data.qjj0
    Q0 = data.fits["modal_structural"].A0
    trim_col = ("roa", "ria", "re").index(cfg["trim_surface"])
    c_trim = data.fits["modal_inputs"].A0[:, trim_col]
    f_camber = phi.T @ (G @ (qjj0 @ camber))
    weight = -fl["load_factor"] * data.mass["mass"] * fl["gravity"]
    qh, surface = fe_loads.solve_trim(q, Q0, c_trim, f_camber, np.diag(data.Khh),
                                      names.index("heave"), names.index("pitch"), weight)
    w = data.spline.D1 @ (phi @ qh) + data.w_controls[:, trim_col] * surface + camber
    cp = qjj0 @ w
    heave_field = rigid_modes(data.fe.xyz, data.mass["cg"])[:, 2]
    grid_loads = q * (G @ cp) - fl["load_factor"] * fl["gravity"] * (data.fe.M @ heave_field)
    loads = data.S @ grid_loads
    return {"q_h": qh, "alpha": float(qh[names.index("pitch")]), "surface": surface,
            "surface_name": cfg["trim_surface"], "cp": cp, "station_loads": loads,
            "lift": float(q * np.sum(cp * data.panels.A * data.panels.N[:, 2]))}


def build_fe_model(cfg: dict[str, Any] | str | Path) -> StateSpaceModel:
    """The :class:`StateSpaceModel` of Eq. (1) for a model description (dict or file).

    Raises
    ------
    ConfigError, NastranError, ValueError
        Naming the bad key, file, card or value.
    """
    return model_from_fe_data(prepare_fe(cfg))


def model_from_fe_data(data: FeData) -> StateSpaceModel:
    """Step 8: assemble the matrices and the ``meta`` of prepared data."""
    from gra_plant.fe_assembly import assemble_fe

    t = time.perf_counter()
    mats = assemble_fe(data)
    _timed(data.seconds, "state-space assembly", t)
    return StateSpaceModel(
        A=mats["A"], B=mats["B"], Bg=mats["Bg"], C=mats["C"], Dg=mats["Dg"],
        state_names=tuple(mats["state_names"]), input_names=("roa", "ria", "re"),
        output_names=tuple(mats["output_names"]), state_units=tuple(mats["state_units"]),
        input_units=("rad", "rad", "rad"), output_units=tuple(mats["output_units"]),
        meta=copy.deepcopy(_meta(data)))


def _meta(data: FeData) -> dict[str, Any]:
    cfg, fl = data.cfg, data.cfg["flight"]
    V, q = fl["speed"], data.q_dyn
    zeta = cfg["structure"]["damping"]
    first = cfg["structure"]["elastic_modes"][0]
    n_rb = len(cfg["structure"]["rigid_body"])
    fits = data.fits
    return {
        "builder": "gra_plant.fe_builder (Nastran matrices + panelaero DLM + Roger RFA)",
        "model_description": cfg["source"], "name": cfg["name"],
        "flight_condition": {"V": V, "q": q, "rho": 2 * q / V**2, "mach": fl["mach"],
                             "altitude": fl["altitude"], "g": fl["gravity"]},
        "mass": {"aircraft": data.mass["mass"], "cg": data.mass["cg"].tolist(),
                 "inertia_cg": np.asarray(data.mass["inertia"]).tolist()},
        "free_free_hz": (data.omega_all / (2 * math.pi)).tolist(),
        "modes": [{"index": first + i, "frequency_hz": float(math.sqrt(data.Khh[j, j]) /
                                                             (2 * math.pi)), "damping": zeta}
                  for i, j in enumerate(range(n_rb, len(data.coord_names)))],
        "rfa": {"lags_reduced": list(fits["modal_structural"].lags),
                "reduced_frequencies": data.k.tolist(),
                **{f"error_{n}": f.error for n, f in fits.items()},
                "max_column_error_modal_structural":
                    float(fits["modal_structural"].column_error.max())},
        "trim": {"alpha": data.trim["alpha"], "surface": data.trim["surface_name"],
                 "deflection": data.trim["surface"], "lift": data.trim["lift"],
                 "rbm_1g": float(_root_1g(data)[3]), "rtm_1g": float(_root_1g(data)[4])},
        "stations": [st.name for st in data.stations],
        "station_loads_1g": data.trim["station_loads"].tolist(),
        "root_station": cfg["monitoring"]["root"],
        "gust": {"reference": "x = 0 (basic)", "taps_x": data.taps.tolist(),
                 "cs25": cfg["gust"]},
        "panels": data.panels.n, "build_seconds": dict(data.seconds),
        "conventions": "basic axes x aft, y right, z up; w_g up; deflections trailing-edge "
                       "down; theta nose-up (+ry); RBM = root Mx (tip-up), RTM = root My "
                       "(nose-up); station loads in the station's axes; outputs are "
                       "increments from the 1-g trim",
    }


def _root_1g(data: FeData) -> np.ndarray:
    i = [st.name for st in data.stations].index(data.cfg["monitoring"]["root"])
    return data.trim["station_loads"][6 * i:6 * i + 6]
