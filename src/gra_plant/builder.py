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

The parts: :mod:`gra_plant.preparation` (structure, modes, aerodynamics, fits: the
speed-independent :class:`~gra_plant.plant_data.PlantData`), :mod:`gra_plant.trim`,
:mod:`gra_plant.assembly` with :mod:`gra_plant.forces`, :mod:`gra_plant.penetration` and
:mod:`gra_plant.outputs` (the matrices at a speed), :mod:`gra_plant.rigid` (short-period
derivatives); this module turns them into the model with its ``meta``.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
from typing import Any

import numpy as np

from gra_contract.topics import SURFACES
from gra_design.statespace import StateSpaceModel
from gra_plant import aero
from gra_plant.assembly import assemble
from gra_plant.config import load_aircraft_config
from gra_plant.plant_data import PlantData
from gra_plant.preparation import prepare
from gra_plant.rigid import rigid_derivatives, short_period, short_period_2dof
from gra_plant.structure import planform_from

__all__ = ["build_model", "model_from_data", "trim_1g", "load_aircraft_config", "prepare",
           "assemble", "PlantData", "rigid_derivatives", "short_period_2dof"]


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
    fl = data.cfg["flight"]
    mats = assemble(data, fl["speed"], fl["dynamic_pressure"])
    meta = _meta(data, np.linalg.eigvals(mats["A"]))
    return StateSpaceModel(
        A=mats["A"], B=mats["B"], Bg=mats["Bg"], C=mats["C"], Dg=mats["Dg"],
        state_names=tuple(mats["state_names"]), input_names=SURFACES,
        output_names=tuple(mats["output_names"]), state_units=tuple(mats["state_units"]),
        input_units=("rad", "rad", "rad"), output_units=tuple(mats["output_units"]),
        meta=copy.deepcopy(meta),
    )


def _digest(cfg: dict[str, Any], pert: dict[str, float]) -> str:
    blob = json.dumps({"config": cfg, "perturb": pert}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def _meta(data: PlantData, eigs: np.ndarray) -> dict[str, Any]:
    """The model's provenance: configuration, flight condition, modes, rigid-body dynamics,
    RFA quality, mass and geometry, trim and gust delays."""
    cfg = data.cfg
    fl = cfg["flight"]
    V, q, g = fl["speed"], fl["dynamic_pressure"], fl["gravity"]
    zeta = cfg["structure"]["damping_ratio"]
    modes = data.modes
    trim = data.trim
    return {
        "builder": "gra_plant.builder (strip theory + Roger RFA, E190/E195-class half-model)",
        "config_digest": _digest(cfg, data.perturb),
        "config": cfg,
        "perturb": data.perturb,
        "flight_condition": {"V": V, "q": q, "rho": 2 * q / V**2, "mach": fl["mach"],
                             "altitude": fl["altitude"], "g": g},
        "modes": [{"index": i + 1, "frequency_hz": float(w / (2 * math.pi)), "damping": zeta,
                   "description": modes.descriptions[i]} for i, w in enumerate(modes.omega)],
        **_rigid_body_meta(data, eigs),
        "rfa": _rfa_meta(data),
        **_mass_and_geometry_meta(data),
        "trim": {"alpha": trim["alpha"], "elevator": trim["elevator"], "rbm_1g": trim["rbm"],
                 "rtm_1g": trim["rtm"]},
        "gust": {"tap_delays_s": (data.gust_x / V).tolist(), "reference": "nose, x = 0",
                 "wing_tail_delay_s": data.wing_tail_distance / V},
        "conventions": "x aft, y starboard, z up; w_g up; deflections trailing-edge down; "
                       "RBM tip-up, RTM nose-up about the root elastic axis; outputs are "
                       "increments from the 1-g trim; accelerations and loads are filtered",
    }


def _rigid_body_meta(data: PlantData, eigs: np.ndarray) -> dict[str, Any]:
    """``rigid_derivatives``, ``short_period`` and ``phugoid`` entries of the meta."""
    fl = data.cfg["flight"]
    V, q, g = fl["speed"], fl["dynamic_pressure"], fl["gravity"]
    s_sp, d, sp_2dof = short_period(data, eigs, V, q)
    slow = eigs[(eigs.imag > 1e-4) & (np.abs(eigs) < 0.5)]
    phugoid = complex(slow[np.argmin(np.abs(slow - 1j * math.sqrt(2) * g / V))]) \
        if slow.size else None
    return {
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
    }


def _rfa_meta(data: PlantData) -> dict[str, Any]:
    """Lag roots and fit errors of the Roger approximations."""
    ac = data.cfg["aero"]
    V = data.cfg["flight"]["speed"]
    return {"lag_reduced": data.fit_s.lag, "lag_rad_s": data.fit_s.lag * V / data.b_ref,
            "lag_input": ac["rfa_lag"], "lag_kind": ac["rfa_lag_kind"], "b_ref": data.b_ref,
            "error_structural": data.fit_s.error, "error_controls": data.fit_c.error,
            "error_gust": data.fit_g.error, "gust_lag_reduced": data.fit_g.lag,
            "max_column_error_structural": float(data.fit_s.column_error.max()),
            "lag_comparison_structural": data.lag_comparison,
            "terms": "structural: A0..A3 (plunge-rate column without A2); controls and "
                     "gust: A0 + lag only (no input derivatives); the gust columns use "
                     "their own lag root aero.gust_lag_reduced"}


def _mass_and_geometry_meta(data: PlantData) -> dict[str, Any]:
    """``mass`` and ``aircraft`` entries: mass, CG, reference geometry and lift slopes."""
    cfg = data.cfg
    modes = data.modes
    pw = planform_from(cfg["wing"])
    ph = planform_from(cfg["horizontal_tail"])
    S = pw.area
    mach = cfg["flight"]["mach"]
    # rigid whole-aircraft lift slope (per rad, on S): plunge row of the theta column + downwash
    cla_ac = (data.fit_s.A0[0, 1] + data.f_dw[0] * data.aw_pos[1]) / (0.5 * S)
    cm_alpha = (data.fit_s.A0[1, 1] + data.f_dw[1] * data.aw_pos[1]) / (0.5 * S * pw.mac)
    mass_full = 2 * modes.mass
    return {
        "mass": {"half_model": modes.mass, "aircraft": mass_full, "x_cg": modes.x_cg,
                 "cg_mac_fraction": (modes.x_cg - float(pw.x_le(pw.y_mac))) / pw.mac,
                 "pitch_inertia_aircraft": 2 * modes.pitch_inertia},
        "aircraft": {
            "wing_area": S, "mac": pw.mac, "span": 2 * pw.semispan,
            "wing_loading": mass_full * cfg["flight"]["gravity"] / S,
            "CL_alpha_wing": aero.helmbold_lift_slope(pw.aspect_ratio, pw.tan_sweep(0.5), mach,
                                                      cfg["wing"]["airfoil"]["kappa"]),
            "CL_alpha_tail": aero.helmbold_lift_slope(ph.aspect_ratio, ph.tan_sweep(0.5), mach,
                                                      cfg["horizontal_tail"]["kappa"]),
            "CL_alpha_aircraft": float(cla_ac), "Cm_alpha": float(cm_alpha),
            "static_margin_mac": float(-cm_alpha / cla_ac),
            "engine": "two under-wing engines (E-jet layout)",
        },
    }
