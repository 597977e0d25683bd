"""``gra-sil model MODEL`` and ``gra-sil gust MODEL --H ...``: any aircraft model, CS-25 gusts.

A MODEL is a model description file (``builder: nastran_dlm``, e.g. ``models/dc3.yaml``), the
built-in regional jet (``regional_jet``, or an aircraft YAML of the beam builder), or a saved
model (``.npz``/``.mat``).  ``gust`` runs the CS-25.341(a) tuned discrete gust of gradient H at
the model's flight condition: ``U_ds = U_ref F_g (H / 107)^(1/6)`` (EAS, converted to TAS with
the model's density), F_g from the masses and Z_mo (the DC-3: its job's; the regional jet:
:data:`gra_sil.sweep.CLASS_MASSES`).  The gust front passes x = 0 at t = 0.  The response is
``scipy.signal.lsim`` of the exported model on a 1 ms grid, written at 0.01 s from 0 to 2 s:
``t`` then every station's Fx..Mz (N, N m, the 1-g level included; the regional jet has only
its root's Mx = RBM and My = RTM).
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np

from gra_design.statespace import StateSpaceModel
from gra_plant.fe_loads import LOAD_COMPONENTS
from gra_plant.gust import (
    H_MAX,
    H_MIN,
    cs25_design_gust_velocity,
    cs25_flight_profile_alleviation,
    cs25_gust,
    eas_to_tas,
)

__all__ = ["load_any_model", "gust_velocity", "gust_response", "write_gust_csv",
           "parse_gradients", "GustCliError", "gust_command", "write_envelope_csv",
           "gust_report", "model_command"]

#: Output grid of the gust file and the finer simulation grid under it.
DT_OUT, FINE, T_END = 0.01, 10, 2.0


class GustCliError(ValueError):
    """A bad MODEL or --H; one line naming it."""


def load_any_model(spec: str | None) -> StateSpaceModel:
    """The model a MODEL argument names (module docstring)."""
    from gra_plant.fe_config import is_model_description

    if spec in (None, "regional_jet", "default"):
        from gra_plant.builder import build_model

        return build_model()
    p = Path(spec)
    if p.suffix.lower() in (".npz", ".mat"):
        return StateSpaceModel.load(p)
    if not p.exists():
        raise GustCliError(f"MODEL: no such file {spec!r} (give a model description .yaml, an "
                           "aircraft .yaml, a .npz/.mat model or 'regional_jet')")
    if is_model_description(p):
        from gra_plant.fe_builder import build_fe_model

        return build_fe_model(p)
    from gra_plant.builder import build_model, load_aircraft_config

    return build_model(load_aircraft_config(p))


def _gust_parameters(model: StateSpaceModel) -> dict[str, float]:
    meta = model.meta or {}
    cs = (meta.get("gust") or {}).get("cs25")
    if cs is None:
        from gra_sil.sweep import CLASS_MASSES

        cs = CLASS_MASSES
    return cs


def gust_velocity(model: StateSpaceModel, H: float) -> dict[str, float]:
    """``U_ds`` (EAS and TAS, m/s) and ``F_g`` at the model's flight condition."""
    fc = (model.meta or {}).get("flight_condition")
    if not fc:
        raise GustCliError("MODEL: has no flight condition in its metadata (V, altitude, rho); "
                           "the CS-25 gust needs them")
    cs = _gust_parameters(model)
    fg = cs25_flight_profile_alleviation(cs["mlw"], cs["mtow"], cs["mzfw"], cs["zmo"],
                                         fc["altitude"])
    if "dive_mach" in cs:
        # ISA temperature (troposphere, isothermal above 11 km) for the speed of sound
        temp = 288.15 - 0.0065 * min(fc["altitude"], 11000.0)
        vd = cs["dive_mach"] * (1.4 * 287.05287 * temp) ** 0.5
        if fc["V"] > vd + 1e-9:
            raise GustCliError(f"V = {fc['V']:g} m/s is above V_D = {vd:.1f} m/s")
    u_eas = cs25_design_gust_velocity(H, fc["altitude"], fg)
    return {"H": H, "F_g": fg, "U_ds_eas": u_eas, "U_ds_tas": eas_to_tas(u_eas, fc["rho"]),
            "V": fc["V"]}


def _columns(model: StateSpaceModel) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Column names, output rows and 1-g levels of the station loads of a model."""
    meta = model.meta or {}
    if "stations" in meta:
        names = [f"{s}.{c}" for s in meta["stations"] for c in LOAD_COMPONENTS]
        return names, model.output_rows(names), np.asarray(meta["station_loads_1g"])
    trim = meta.get("trim", {})
    level = np.array([trim.get("rbm_1g", 0.0), trim.get("rtm_1g", 0.0)])
    return ["root.Mx", "root.My"], model.output_rows(["rbm", "rtm"]), level


def gust_response(model: StateSpaceModel, H: float) -> tuple[np.ndarray, list[str],
                                                               np.ndarray, dict[str, float]]:
    """``(t, names, loads (n_t, n_col), gust)`` of the CS-25 gust of gradient ``H``."""
    from scipy import signal

    g = gust_velocity(model, H)
    t_fine = np.arange(int(round(T_END / DT_OUT)) * FINE + 1) * (DT_OUT / FINE)
    w, _ = cs25_gust(t_fine, H, g["U_ds_tas"], g["V"])
    names, rows, level = _columns(model)
    sys = signal.StateSpace(model.A, model.Bg, model.C[rows], model.Dg[rows])
    _, y, _ = signal.lsim(sys, np.asarray(w, dtype=float), t_fine)
    y = np.atleast_2d(y.T).T
    return t_fine[::FINE], names, y[::FINE] + level, g


def write_gust_csv(path: Path, t: np.ndarray, names: list[str], loads: np.ndarray) -> None:
    """``t`` and the loads, one row per output time, full precision."""
    with open(path, "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["t"] + names)
        for ti, row in zip(t, loads, strict=True):
            wr.writerow([f"{ti:.2f}"] + [repr(float(v)) for v in row])


def write_envelope_csv(path: Path, results: list[tuple[dict[str, float], list[str],
                                                       np.ndarray]]) -> None:
    """One row per gradient (max and min over time of every column), then the envelope."""
    names = results[0][1]
    hdr = ["H", "U_ds_tas"] + [f"{n}.{s}" for n in names for s in ("max", "min")]
    with open(path, "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(hdr)
        mx = np.full(len(names), -np.inf)
        mn = np.full(len(names), np.inf)
        for g, _, loads in results:
            hi, lo = loads.max(axis=0), loads.min(axis=0)
            mx, mn = np.maximum(mx, hi), np.minimum(mn, lo)
            wr.writerow([f"{g['H']:g}", repr(g["U_ds_tas"])] + [
                repr(float(v)) for pair in zip(hi, lo, strict=True) for v in pair])
        wr.writerow(["envelope", ""] + [repr(float(v)) for pair in zip(mx, mn, strict=True)
                                         for v in pair])


def parse_gradients(text: str) -> list[float]:
    """``23`` or ``9:107:N`` (N gradients from 9 to 107 m, evenly spaced)."""
    try:
        parts = [float(p) for p in str(text).split(":")]
    except ValueError:
        raise GustCliError(f"--H: must be a gradient (m) or LO:HI:N, got {text!r}") from None
    if len(parts) not in (1, 3) or (len(parts) == 3 and (
            parts[2] < 1 or parts[2] != int(parts[2]) or parts[0] > parts[1])):
        raise GustCliError(f"--H: LO:HI:N needs LO <= HI and an integer N >= 1, got {text!r}")
    if not all(H_MIN <= h <= H_MAX for h in parts[:2]):
        raise GustCliError(f"--H: gradients must lie within [{H_MIN:g}, {H_MAX:g}] m "
                           f"(CS-25.341), got {text!r}")
    if len(parts) == 1:
        return parts
    return np.linspace(parts[0], parts[1], int(parts[2])).tolist()


def gust_command(model_spec: str, H: str, out: str) -> dict[str, Any]:
    """The ``gust`` command: write the file, return what to print."""
    gradients = parse_gradients(H)
    dest = Path(out)
    if not dest.parent.is_dir():
        raise GustCliError(f"--out: folder '{dest.parent}' of '{out}' does not exist")
    model = load_any_model(model_spec)
    results = []
    for h in gradients:
        t, names, loads, g = gust_response(model, h)
        results.append((g, names, loads))
    if len(gradients) == 1:
        write_gust_csv(dest, t, names, results[0][2])
    else:
        write_envelope_csv(dest, results)
    return {"model": model, "results": results, "path": dest}


def gust_report(res: dict[str, Any]) -> str:
    """What ``gust`` prints: the gust, and the root station's peaks per gradient."""
    names = res["results"][0][1]
    root = (res["model"].meta or {}).get("root_station")
    cols = [f"{root}.{c}" for c in ("Fz", "Mx", "My")] if root else ["root.Mx", "root.My"]
    idx = [names.index(c) for c in cols]
    lines = []
    for g, _, loads in res["results"]:
        t = np.arange(loads.shape[0]) * DT_OUT
        parts = []
        for c, j in zip(cols, idx, strict=True):
            y = loads[:, j]
            parts.append(f"{c} 1g {y[0]:.4g}, max {y.max():.4g} at {t[y.argmax()]:.2f} s, "
                         f"min {y.min():.4g} at {t[y.argmin()]:.2f} s")
        lines.append(f"H {g['H']:g} m: F_g {g['F_g']:.4f}, U_ds {g['U_ds_eas']:.3f} m/s EAS "
                     f"({g['U_ds_tas']:.3f} TAS), V {g['V']:g} m/s; " + "; ".join(parts))
    lines.append(f"wrote {res['path']}")
    return "\n".join(lines)


def model_command(spec: str, export: str | None) -> int:
    """``gra-sil model MODEL [--export FILE]``: build, print the summary, export."""
    model = load_any_model(spec)
    if "stations" in (model.meta or {}):
        from gra_plant.fe_summary import summarise_fe

        print(summarise_fe(model))
    else:
        from gra_plant.summary import summarise

        print(summarise(model))
    if export:
        print(f"wrote continuous-time model to {model.save(export)}")
    return 0

