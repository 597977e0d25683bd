"""Flutter (and divergence) boundary by a speed sweep of the state-space model at fixed density.

For each true airspeed ``V`` the model is reassembled with ``q = rho V^2 / 2`` from the same
reduced-frequency Roger approximation (the usual non-matched sweep: Mach and the RFA stay those
of the design point).  The flutter speed is the lowest ``V`` at which an eigenvalue of ``A``
other than the two kinematic integrators (``x_a``, ``z_a``: exactly zero) and the rigid-body
roots acquires a positive real part (flutter, or divergence for a real root); it is refined
by bisection and the unstable mode is named after the elastic mode with the largest share of
the eigenvector.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gra_plant.assembly import assemble
from gra_plant.plant_data import PlantData
from gra_plant.preparation import prepare


class FlutterError(ValueError):
    """Invalid sweep arguments; the message names the value."""


@dataclass(frozen=True)
class FlutterResult:
    """Outcome of a sweep; ``speed`` is ``inf`` when nothing went unstable up to ``v_max``."""

    speed: float
    frequency_hz: float
    mode: str
    margin: float                # speed / design speed
    v_max: float
    speeds: np.ndarray
    max_real: np.ndarray         # largest real part (excluding the integrators) per speed


def _elastic_share(data: PlantData, names: list[str], v: np.ndarray, V: float) -> float:
    """Fraction of an eigenvector's modal velocity magnitude carried by elastic modes."""
    ne = data.modes.omega.size
    el = sum(abs(v[names.index(f"eta_dot_{j + 1}")]) for j in range(ne))
    rigid = abs(v[names.index("q")]) * math.sqrt(data.modes.pitch_inertia) + abs(
        v[names.index("z_a_dot")]) * math.sqrt(data.modes.mass)
    return el / max(el + rigid, 1e-300)


def _unstable(data: PlantData, V: float, rho: float, tol: float) -> tuple[float, complex, int]:
    """Largest real part among aeroelastic eigenvalues and the index if it exceeds ``tol``.

    Kinematic integrators (exact zeros) and rigid-body-dominated roots (the phugoid and short
    period, whose off-design behaviour depends on the unmodelled re-trim) are excluded.
    """
    mats = assemble(data, V, 0.5 * rho * V * V)
    lam, vec = np.linalg.eig(mats["A"])
    names = mats["state_names"]
    keep = np.abs(lam) > 1e-9
    for i in np.flatnonzero(keep & (lam.real > tol)):
        if _elastic_share(data, names, vec[:, i], V) < 0.5:
            keep[i] = False
    lam_f = np.where(keep, lam.real, -np.inf)
    i = int(np.argmax(lam_f))
    return float(lam_f[i]), complex(lam[i]), i if lam_f[i] > tol else -1


def _mode_name(data: PlantData, V: float, rho: float, lam: complex) -> str:
    mats = assemble(data, V, 0.5 * rho * V * V)
    w, vec = np.linalg.eig(mats["A"])
    v = vec[:, int(np.argmin(np.abs(w - lam)))]
    names = mats["state_names"]
    ne = data.modes.omega.size
    share = np.array([abs(v[names.index(f"eta_dot_{j + 1}")]) for j in range(ne)])
    j = int(np.argmax(share))
    return f"mode {j + 1} ({data.modes.descriptions[j]})"


def flutter_speed(config: dict[str, Any] | None = None, v_max_factor: float = 2.0,
                  n_speeds: int = 40, perturb: dict[str, Any] | None = None,
                  data: PlantData | None = None, tol: float = 1e-7) -> FlutterResult:
    """Sweep ``V`` from 0.5 to ``v_max_factor`` times the design speed at the design density.

    Parameters
    ----------
    config, perturb : dict, optional
        Aircraft configuration and parameter perturbation (as for ``build_model``).
    v_max_factor : float
        Upper end of the sweep relative to the design speed (> 1).
    n_speeds : int
        Speeds in the coarse sweep (>= 5); the crossing is then bisected.
    data : PlantData, optional
        Pre-built plant data (skips the preparation).
    """
    if not (math.isfinite(v_max_factor) and v_max_factor > 1.0):
        raise FlutterError(f"v_max_factor must be > 1, got {v_max_factor!r}")
    if int(n_speeds) < 5:
        raise FlutterError(f"n_speeds must be >= 5, got {n_speeds!r}")
    data = data if data is not None else prepare(config, perturb)
    fl = data.cfg["flight"]
    V0 = fl["speed"]
    rho = 2 * fl["dynamic_pressure"] / V0**2
    speeds = np.linspace(0.5 * V0, v_max_factor * V0, int(n_speeds))
    max_real = np.zeros(speeds.size)
    first = -1
    for i, V in enumerate(speeds):
        max_real[i], _, idx = _unstable(data, float(V), rho, tol)
        if idx >= 0 and first < 0:
            first = i
            break
    if first < 0:
        return FlutterResult(math.inf, math.nan, "none up to the sweep limit", math.inf,
                             float(speeds[-1]), speeds, max_real)
    if first == 0:
        _, lam, _ = _unstable(data, float(speeds[0]), rho, tol)
        return FlutterResult(float(speeds[0]), abs(lam.imag) / (2 * math.pi),
                             _mode_name(data, float(speeds[0]), rho, lam),
                             float(speeds[0] / V0), float(speeds[-1]), speeds[:1], max_real[:1])
    lo, hi = float(speeds[first - 1]), float(speeds[first])
    for _ in range(14):
        mid = 0.5 * (lo + hi)
        if _unstable(data, mid, rho, tol)[2] >= 0:
            hi = mid
        else:
            lo = mid
    _, lam, _ = _unstable(data, hi, rho, tol)
    return FlutterResult(hi, abs(lam.imag) / (2 * math.pi), _mode_name(data, hi, rho, lam),
                         hi / V0, float(speeds[-1]), speeds[: first + 1], max_real[: first + 1])
