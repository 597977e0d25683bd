"""Summary of a model from the Nastran/DLM builder: mass, CG, modes, RFA error, trim, timings."""

from __future__ import annotations

import math

import numpy as np

from gra_design.statespace import StateSpaceModel

__all__ = ["summarise_fe"]


def summarise_fe(model: StateSpaceModel) -> str:
    """Multi-line text summary of a :func:`gra_plant.fe_builder.build_fe_model` model."""
    meta = model.meta
    fc, m = meta["flight_condition"], meta["mass"]
    cg = m["cg"]
    lines = [
        f"{meta['name']}",
        f"  from {meta['model_description']}",
        f"states {model.n_states}, inputs {model.n_inputs} ({', '.join(model.input_names)}), "
        f"outputs {model.n_outputs} (Table 3 sensors, RBM, RTM, {len(meta['stations'])} "
        f"stations x 6 loads); {meta['panels']} aero boxes",
        f"flight: V {fc['V']:.2f} m/s TAS, altitude {fc['altitude']:.0f} m, rho "
        f"{fc['rho']:.4f} kg/m^3, q {fc['q']:.1f} Pa, aero Mach {fc['mach']:.3f}",
        f"mass {m['aircraft']:.2f} kg, CG ({cg[0]:.4f}, {cg[1]:.4f}, {cg[2]:.4f}) m (basic)",
    ]
    ff = np.asarray(meta["free_free_hz"])
    n_rigid = int(np.sum(ff < 1e-3 * ff.max()))
    lines.append(f"free-free modes: {n_rigid} rigid, then " +
                 ", ".join(f"{f:.3f}" for f in ff[n_rigid:n_rigid + 7]) + " Hz, ...")
    kept = meta["modes"]
    lines.append(f"kept: modes {kept[0]['index']}-{kept[-1]['index']} ({len(kept)} elastic, "
                 f"{100 * kept[0]['damping']:.0f} % damping), "
                 f"{kept[0]['frequency_hz']:.3f}-{kept[-1]['frequency_hz']:.3f} Hz")
    lam = np.linalg.eigvals(model.A)
    unstable = lam[lam.real > 1e-9]
    lines.append("aeroelastic eigenvalues: " + (
        "all in the closed left half-plane" if unstable.size == 0 else
        f"{unstable.size} unstable, largest real part {unstable.real.max():.4g} 1/s"))
    r = meta["rfa"]
    lines.append(f"RFA: {len(r['lags_reduced'])} lags (reduced "
                 f"{', '.join(f'{b:g}' for b in r['lags_reduced'])}), k = 0 and "
                 f"{', '.join(f'{k:g}' for k in r['reduced_frequencies'][1:])}; weighted RMS "
                 f"fit error: modal {100 * r['error_modal_structural']:.1f} % (worst column "
                 f"{100 * r['max_column_error_modal_structural']:.1f} %), surfaces+gust "
                 f"{100 * r['error_modal_inputs']:.1f} %, station loads "
                 f"{100 * r['error_stations_structural']:.1f} % / "
                 f"{100 * r['error_stations_inputs']:.1f} %")
    t = meta["trim"]
    root = meta["root_station"]
    lines.append(f"1-g trim: alpha {math.degrees(t['alpha']):.3f} deg, {t['surface']} "
                 f"{math.degrees(t['deflection']):.3f} deg, lift {t['lift'] / 1e3:.2f} kN; "
                 f"{root} Mx {t['rbm_1g'] / 1e3:.2f} kN m, My {t['rtm_1g'] / 1e3:.2f} kN m")
    lines.append("build steps (s): " + ", ".join(
        f"{k} {v:.2f}" for k, v in meta["build_seconds"].items()))
    return "\n".join(lines)
