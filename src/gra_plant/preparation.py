"""From a configuration to :class:`~gra_plant.plant_data.PlantData`: structure, modes, strip
aerodynamics, Roger fits, load-recovery and sensor rows, and the 1-g trim.

Everything here is speed-independent (the aerodynamics in reduced-frequency form), so a
flutter sweep prepares once and reassembles at each speed.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gra_plant import aero, rfa
from gra_plant.beam import BeamModel
from gra_plant.config import load_aircraft_config, validate_aircraft_config
from gra_plant.plant_data import PlantData, check_perturb
from gra_plant.structure import (
    Modes,
    build_half_model,
    modal_analysis,
    planform_from,
    root_arms,
)
from gra_plant.trim import solve_trim


def prepare(config: dict[str, Any] | None = None,
            perturb: dict[str, Any] | None = None) -> PlantData:
    """Structure, modes, strip aerodynamics, RFA fits and trim for a config.

    Parameters
    ----------
    config : dict or None
        An aircraft configuration (validated here); ``None`` uses the packaged regional jet.
    perturb : dict, optional
        Fractional changes ``{'stiffness', 'mass', 'aero'}`` of an off-design plant.

    Raises
    ------
    ConfigError
        If the configuration or ``perturb`` is invalid (message names the key).
    """
    cfg = load_aircraft_config(None) if config is None else validate_aircraft_config(config)
    pert = check_perturb(perturb)
    V = cfg["flight"]["speed"]
    beam = build_half_model(cfg, 1.0 + pert["stiffness"], 1.0 + pert["mass"])
    modes = modal_analysis(beam, cfg["structure"]["n_modes"])
    b_ref = 0.5 * planform_from(cfg["wing"]).mac
    strips = aero.build_strips(cfg, beam, 1.0 + pert["aero"])
    ops = aero.make_operators(strips, modes.phi, beam, cfg, b_ref, 1.0 + pert["aero"])
    rate_cols = np.zeros(modes.phi.shape[1], dtype=bool)
    rate_cols[0] = True                   # the plunge enters through its rate only
    fit_s, fit_c, fit_g, delays, comparison = _fit_aerodynamics(cfg, ops, rate_cols, b_ref)
    aw_pos, aw_rate, f_dw = aero.downwash_operators(ops, V)
    out_m, bend_arm, torsion_arm = _outboard_wing_masses(beam)
    rows_imu, rows_nose, rows_tip = _sensor_rows(cfg, beam, modes)
    data = PlantData(
        cfg=cfg, perturb=pert, beam=beam, modes=modes, ops=ops, fit_s=fit_s, fit_c=fit_c,
        fit_g=fit_g, rate_cols=rate_cols, gust_x=delays * V,
        wing_tail_distance=_wing_tail_distance(strips), f_dw=f_dw, aw_pos=aw_pos,
        aw_rate_v=aw_rate * V, b_ref=b_ref,
        load_inertia=_inertial_load_rows(beam, modes, out_m, bend_arm, torsion_arm),
        rows_imu=rows_imu, rows_nose=rows_nose, rows_tip=rows_tip, trim={},
        lag_comparison=comparison,
    )
    data.trim = solve_trim(data, out_m, bend_arm, torsion_arm)
    return data


def _fit_aerodynamics(cfg: dict[str, Any], ops: aero.AeroOperators, rate_cols: np.ndarray,
                      b_ref: float) -> tuple[rfa.RogerFit, rfa.RogerFit, rfa.RogerFit,
                                             np.ndarray, dict[str, float]]:
    """Roger fits of the structural, control and gust columns at the design speed.

    Returns ``(fit_s, fit_c, fit_g, gust-group delays (s), lag comparison)``.
    """
    ac = cfg["aero"]
    V = cfg["flight"]["speed"]
    k = rfa.reduced_frequencies(ac["k_max"], ac["n_k"])
    lag = rfa.reduced_lag(ac["rfa_lag"], ac["rfa_lag_kind"], V, b_ref)
    Qs = aero.structural_gaf(ops, k, V, rate_cols)
    Qc = aero.control_gaf(ops, k, V)
    delays = aero.gust_group_delays(ops.strips, V)
    Qg = aero.gust_gaf(ops, k, V, delays)
    use_a1 = np.ones(rate_cols.size, dtype=bool)
    use_a2 = ~rate_cols
    fit_s = rfa.fit_roger(k, Qs, lag, use_a1, use_a2)
    fit_c = rfa.fit_roger(k, Qc, lag, np.zeros(3, bool), np.zeros(3, bool))
    fit_g = rfa.fit_roger(k, Qg, ac["gust_lag_reduced"], np.zeros(delays.size, bool),
                          np.zeros(delays.size, bool))
    comparison = _lag_comparison(k, Qs, 8.0 * b_ref / V, use_a1, use_a2)
    return fit_s, fit_c, fit_g, delays, comparison


def _lag_comparison(k: np.ndarray, Qs: np.ndarray, b_8: float, use_a1: np.ndarray,
                    use_a2: np.ndarray) -> dict[str, float]:
    """Fit errors of the structural columns with a few other lag roots (``b_8``: 8 rad/s)."""
    comparison = {}
    for label, b in ((f"8 rad/s (b = 8 b_ref/V = {b_8:.4f})", b_8),
                     ("reduced b = 8", 8.0), ("Jones slow root 0.0455", 0.0455),
                     ("reduced b = 0.3", 0.3)):
        comparison[label] = rfa.compare_lags(k, Qs, {label: b}, use_a1, use_a2)[label]
    return comparison


def _wing_tail_distance(strips: aero.Strips) -> float:
    """Convection distance (m) from the wing's to the tail's lift-weighted quarter chord."""
    wgt = strips.slope * strips.chord * strips.width
    x_qc = strips.x_le + 0.25 * strips.chord
    wing, tail = strips.surface == 0, strips.surface == 1
    return float(np.average(x_qc[tail], weights=wgt[tail])
                 - np.average(x_qc[wing], weights=wgt[wing]))


def _outboard_wing_masses(beam: BeamModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mask of the wing mass points outboard of the root, and their bending/torsion arms."""
    info = beam.info
    out_m = np.array([g.startswith("wing") for g in beam.mass_group]) & (
        beam.mass_xy[:, 1] > info["y_root"] + 1e-9)
    bend, _, torsion, _ = root_arms(beam.mass_xy[:, 0], beam.mass_xy[:, 1], info["x_ea_root"],
                                    info["y_root"], info["tan_sweep_ea"])
    return out_m, bend, torsion


def _inertial_load_rows(beam: BeamModel, modes: Modes, out_m: np.ndarray,
                        bend_arm: np.ndarray, torsion_arm: np.ndarray) -> np.ndarray:
    """Root RBM and RTM per unit ``xi''``: ``-sum m a arm`` (and the rotary-inertia couples)
    outboard of the root station."""
    info = beam.info
    acc_rows = beam.mass_rows @ modes.phi
    load_inertia = -np.vstack([(out_m * beam.mass_m * bend_arm) @ acc_rows,
                               (out_m * beam.mass_m * torsion_arm) @ acc_rows])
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
    return load_inertia


def _sensor_rows(cfg: dict[str, Any], beam: BeamModel, modes: Modes
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Modal (heave, pitch) rows at the IMU, the nose and the wing tip's front spar."""
    pw = planform_from(cfg["wing"])
    r_imu = beam.rows_at("fuselage", cfg["sensors"]["imu_x"], 0)
    r_nose = beam.rows_at("fuselage", 0.0, 0)
    y_tip = pw.semispan
    r_tip = beam.rows_at("wing", y_tip, 1)
    dx_fs = float(pw.x_at(y_tip, cfg["wing"]["front_spar"])) - beam.beam_x("wing", y_tip)
    rows_tip = np.vstack([(r_tip[0] - dx_fs * r_tip[2]) @ modes.phi, r_tip[2] @ modes.phi])
    return (np.vstack([r_imu[0] @ modes.phi, r_imu[2] @ modes.phi]),
            np.vstack([r_nose[0] @ modes.phi, r_nose[2] @ modes.phi]), rows_tip)
