"""The speed-independent data the aeroelastic model is assembled from, and its perturbations.

:func:`gra_plant.preparation.prepare` fills a :class:`PlantData` once per configuration; the
state-space matrices at any speed (:func:`gra_plant.assembly.assemble`), the trim and the
rigid-body derivatives are all computed from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gra_plant import aero, rfa
from gra_plant.beam import BeamModel
from gra_plant.config import ConfigError
from gra_plant.structure import Modes

#: Parameters an off-design plant may change, as fractions (``+0.05`` is 5 % more).
PERTURB_KEYS = ("stiffness", "mass", "aero")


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


def check_perturb(perturb: dict[str, Any] | None) -> dict[str, float]:
    """All :data:`PERTURB_KEYS` as floats (0 where not given).

    Raises
    ------
    ConfigError
        If a key is unknown or a value is not a finite fraction above -0.9.
    """
    out = {k: 0.0 for k in PERTURB_KEYS}
    for key, val in (perturb or {}).items():
        if key not in PERTURB_KEYS:
            raise ConfigError(f"perturb.{key}: unknown key (use {list(PERTURB_KEYS)})")
        if isinstance(val, bool) or not isinstance(val, int | float) or not math.isfinite(val) \
                or not val > -0.9:
            raise ConfigError(f"perturb.{key}: must be a finite fraction > -0.9, got {val!r}")
        out[key] = float(val)
    return out
