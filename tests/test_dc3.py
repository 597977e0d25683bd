"""The Nastran/DLM builder on the DLR DC-3 model (models/dc3, facts from its README).

The full build is done once per module (``dc3`` fixture).  Its slow step, the DLM AIC matrices
(1056 boxes, k = 0 and 8 reduced frequencies, 50-120 s on this machine), is cached on disk by
``gra_plant.fe_cache`` (in the design cache's folder); with a warm cache the fixture takes ~5 s.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import h5py
import numpy as np
import pytest
from scipy import signal

from gra_contract.config import ConfigError
from gra_design.statespace import StateSpaceModel
from gra_plant import dlm
from gra_plant.fe_builder import model_from_fe_data, prepare_fe
from gra_plant.fe_model import FeModel, free_free_modes, mass_properties
from gra_plant.nastran import read_bulk, read_h5_matrices
from gra_sil import gustcli

# The first test pays the DLM build when the design cache is cold (27 s here when quiet, up to
# 2 min on a loaded machine): more than the suite's default limit per test.
pytestmark = pytest.mark.timeout(600)

ROOT = Path(__file__).resolve().parents[1]
DC3 = ROOT / "models" / "dc3.yaml"
FEM = ROOT / "models" / "dc3" / "fem"


@pytest.fixture(scope="module")
def dc3():
    data = prepare_fe(DC3)
    return data, model_from_fe_data(data)


@pytest.fixture(scope="module")
def fe():
    return FeModel.from_matrices(read_bulk([FEM / "structure_only.bdf"]),
                                 read_h5_matrices(FEM / "SOL103_M3.mtx.h5"), "M3")


def test_matrices_grids_and_panels_have_the_readme_sizes(fe):
    assert fe.K.shape == fe.M.shape == (1668, 1668)
    assert fe.grid_ids.size == 278 and np.all(np.diff(fe.grid_ids) > 0)
    assert fe.T.shape == (1668, 498)
    aero = sorted((ROOT / "models/dc3/aero").glob("*/*.CAERO1"))
    panels = dlm.panels_from_caero1(read_bulk(aero))
    eid = panels.caero
    counts = {"wing": int(np.sum(eid // 100000 == 64)), "ht": int(np.sum(eid // 10000 == 334)),
              "fin": int(np.sum(eid // 10000 == 332))}
    assert panels.n == 1056 and counts == {"wing": 424, "ht": 74, "fin": 60}


def _raw_mass_and_cg(path: Path) -> tuple[float, np.ndarray]:
    """Mass and CG straight from the HDF5 triplets: sums of translational entries."""
    with h5py.File(path) as f:
        base = f["NASTRAN/RESULT/MATRIX/GENERAL"]
        rec = [r for r in base["IDENTITY"][:] if r["NAME"].strip() == b"MGG"][0]
        pos = base["COLUMN"]["POSITION"][rec["COLUMN_POS"]:rec["COLUMN_POS"] + rec["COLUMN"]]
        data = base["DATA"][rec["DATA_POS"]:rec["DATA_POS"] + rec["NON_ZERO"]]
    cols = np.searchsorted(pos, np.arange(len(data)) + rec["DATA_POS"], side="right") - 1
    rows, vals = data["ROW"], data["VALUE"]
    grids = read_bulk([FEM / "structure_only.bdf"]).grids()
    xyz = np.array([grids[g] for g in sorted(grids)])
    def quad(a: np.ndarray, b: np.ndarray) -> float:
        return float(np.sum(a[rows] * vals * b[cols]))

    x, z = np.repeat(xyz[:, 0], 6), np.repeat(xyz[:, 2], 6)
    comp = np.tile(np.arange(6), len(xyz))
    tz = (comp == 2).astype(float)
    tx = (comp == 0).astype(float)
    # a nose-down pitch about the origin lifts each point by x; a nose-up one moves it aft by z
    nose_down = np.where(comp == 2, x, 0.0) - np.where(comp == 0, z, 0.0) - (comp == 4)
    nose_up = np.where(comp == 0, z, 0.0) - np.where(comp == 2, x, 0.0) + (comp == 4)
    m = quad(tz, tz)
    mx, mz = quad(tz, nose_down), quad(tx, nose_up)
    return m, np.array([mx / m, 0.0, mz / m])


def test_mass_and_cg_equal_those_of_the_matrices(dc3):
    _, model = dc3
    m_raw, cg_raw = _raw_mass_and_cg(FEM / "SOL103_M3.mtx.h5")
    meta = model.meta["mass"]
    assert meta["aircraft"] == pytest.approx(m_raw, rel=1e-6)
    assert meta["cg"][0] == pytest.approx(cg_raw[0], rel=1e-6)
    assert meta["cg"][2] == pytest.approx(cg_raw[2], rel=1e-6)
    assert abs(meta["cg"][1]) < 1e-6
    # the README's facts
    assert meta["aircraft"] == pytest.approx(11883.98, abs=0.01)
    assert np.allclose(meta["cg"], [8.6228, 0.0, 0.3117], atol=5e-5)


def test_structure_only_mass_matches_the_readme():
    fe0 = FeModel.from_matrices(read_bulk([FEM / "structure_only.bdf"]),
                                read_h5_matrices(FEM / "SOL103_structure_only.mtx.h5"), "s")
    assert mass_properties(fe0)["mass"] == pytest.approx(5174.30, abs=0.01)


def test_free_free_modes_equal_the_readme(fe):
    w, phi, _ = free_free_modes(fe, 13)
    f = w / (2 * math.pi)
    assert np.all(f[:6] < 1e-3)
    assert f[6:13] == pytest.approx([3.137, 4.683, 7.208, 7.882, 8.337, 8.491, 9.885], abs=6e-4)
    gen_mass = phi.T @ (fe.M @ phi)
    assert np.allclose(gen_mass[6:, 6:], np.eye(7), atol=1e-8)


def test_dlm_steady_lift_slope_of_the_wing_equals_the_vortex_lattice_value():
    wing = dlm.panels_from_caero1(read_bulk(sorted((ROOT / "models/dc3/aero").glob(
        "*-wing/*.CAERO1"))))
    w = wing.N[:, 2]                      # unit angle of attack on every box
    lift = wing.A * wing.N[:, 2]
    q_vlm = dlm.vlm_matrix(wing, 0.27)                      # panelaero.VLM (cached)
    q_dlm = dlm.aic_matrices(wing, 0.27, [0.001], 3.508)[0][0]  # panelaero.DLM (cached)
    cla_vlm = lift @ (q_vlm @ w) / wing.A.sum()
    cla_dlm = (lift @ (q_dlm @ w)).real / wing.A.sum()
    assert cla_dlm == pytest.approx(cla_vlm, rel=1e-3)
    # and both near Helmbold's formula for this aspect ratio (straight-tapered, AR ~ 8.7)
    span = np.ptp(wing.P1[:, 1].tolist() + wing.P3[:, 1].tolist())
    ar = span**2 / wing.A.sum()
    beta = math.sqrt(1 - 0.27**2)
    helmbold = 2 * math.pi * ar / (2 + math.sqrt(4 + (ar * beta / 0.95) ** 2))
    assert cla_vlm == pytest.approx(helmbold, rel=0.1)


def test_trim_root_bending_equals_lift_minus_weight_over_the_station_grids(dc3):
    data, model = dc3
    st = [s for s in data.stations if s.name == "WR01"][0]
    fl = data.cfg["flight"]
    q, g = data.q_dyn, fl["gravity"]
    cp = data.trim["cp"]
    p = data.panels
    ids = data.fe.grid_ids
    in_set = np.isin(ids[data.spline.grid_of_box], st.grids)
    force = q * (cp * p.A)[:, None] * p.N
    arm = p.k - st.point
    mx_aero = np.sum(arm[in_set, 1] * force[in_set, 2] - arm[in_set, 2] * force[in_set, 1])
    # the weight on each grid of the set: its rows of MGG times a uniform unit z field (the
    # force row, and the moment row of masses held off the grid)
    M = data.fe.M.toarray()
    z_cols = np.arange(2, M.shape[0], 6)
    idx = np.flatnonzero(np.isin(ids, st.grids))
    weight = -fl["load_factor"] * g * M[np.ix_(6 * idx + 2, z_cols)].sum(axis=1)
    couple = -fl["load_factor"] * g * M[np.ix_(6 * idx + 3, z_cols)].sum(axis=1)
    mx_weight = np.sum((data.fe.xyz[idx, 1] - st.point[1]) * weight + couple)
    assert model.meta["trim"]["rbm_1g"] == pytest.approx(mx_aero + mx_weight, rel=1e-6)
    # the trim itself: lift = weight, no pitching moment about the CG
    assert data.trim["lift"] == pytest.approx(data.mass["mass"] * g, rel=1e-9)
    assert 0.0 < model.meta["trim"]["alpha"] < math.radians(5)


def test_rfa_error_is_reported_and_bounded(dc3):
    data, model = dc3
    r = model.meta["rfa"]
    assert r["lags_reduced"] == [0.1, 0.3, 0.8, 2.0]
    assert r["error_modal_structural"] < 0.2 and r["error_modal_inputs"] < 0.35
    assert r["error_stations_structural"] < 0.1 and r["error_stations_inputs"] < 0.4
    fit = data.fits["modal_structural"]
    # the steady forces are exact: A0 is the VLM matrix's generalised force
    assert fit.evaluate(np.array([0.0]))[0] == pytest.approx(fit.A0)


def test_every_eigenvalue_is_stable_and_the_heave_column_is_zero(dc3):
    _, model = dc3
    assert np.linalg.eigvals(model.A).real.max() < 1e-9
    assert not model.A[:, model.state_index("h_heave")].any()


def _cs25_gust(t: np.ndarray, H: float) -> np.ndarray:
    """CS-25.341(a) at sea level, F_g from the job's masses, 70 m/s (written out here)."""
    r1, r2 = 11793.40 / 11883.98, 10594.47 / 11883.98
    fg = 0.5 * ((1 - 8046.72 / 76200) + math.sqrt(r2 * math.tan(math.pi * r1 / 4)))
    u = 17.07 * fg * (H / 107) ** (1 / 6)
    s = 70.0 * t
    return np.where(s <= 2 * H, 0.5 * u * (1 - np.cos(np.pi * s / H)), 0.0)


def test_lsim_of_the_exported_model_equals_the_gust_command(dc3, tmp_path):
    _, model = dc3
    path = model.save(tmp_path / "dc3.npz")
    out = tmp_path / "h23.csv"
    res = gustcli.gust_command(str(path), "23", str(out))
    assert res["results"][0][0]["U_ds_tas"] == pytest.approx(
        _cs25_gust(np.array([23 / 70]), 23.0)[0], rel=1e-7)
    with open(out) as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], np.array(rows[1:], dtype=float)
    assert header[:4] == ["t", "WR01.Fx", "WR01.Fy", "WR01.Fz"] and len(header) == 1 + 32 * 6
    assert body.shape == (201, len(header)) and body[-1, 0] == 2.0
    exported = StateSpaceModel.load(path)
    t = np.arange(2001) * 1e-3
    rows_out = exported.output_rows(header[1:])
    sys = signal.StateSpace(exported.A, exported.Bg, exported.C[rows_out],
                            exported.Dg[rows_out])
    _, y, _ = signal.lsim(sys, _cs25_gust(t, 23.0), t)
    expected = y[::10] + np.asarray(model.meta["station_loads_1g"])
    # the command's TAS uses the ISA density of the model (1.2250000 vs 1.225: 7e-9 apart)
    assert np.abs(body[:, 1:] - expected).max() < 1e-7 * np.abs(expected).max()


def test_gust_front_reaches_each_box_at_its_own_time(dc3, tmp_path):
    data, model = dc3
    t, names, loads, _ = gustcli.gust_response(model, 23.0)
    fz = loads[:, names.index("WR01.Fz")]
    dfz = fz - fz[0]
    first = data.panels.j[:, 0][data.panels.N[:, 2] > 0.5].min() / 70.0
    assert np.abs(dfz[t < first - 0.01]).max() < 1e-3 * dfz.max()
    assert dfz[(t > first + 0.05) & (t < first + 0.1)].min() > 0.0


def test_model_description_errors_name_the_key(tmp_path):
    from gra_plant.fe_config import load_model_description

    text = DC3.read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("n_lags: 4", "n_lagz: 4"))
    with pytest.raises(ConfigError, match=r"aero.n_lagz: unknown key"):
        load_model_description(bad)
    bad.write_text(text.replace("dc3/fem/SOL103_M3.mtx.h5", "missing.h5"))
    with pytest.raises(ConfigError, match=r"structure.matrices: no such file 'missing.h5'"):
        load_model_description(bad)
    bad.write_text(text.replace("kind: alpha_vane", "kind: vane"))
    with pytest.raises(ConfigError, match=r"sensors.alpha_nose.kind"):
        load_model_description(bad)


def test_gust_command_refuses_bad_gradients_and_models(tmp_path):
    with pytest.raises(gustcli.GustCliError, match="--H"):
        gustcli.parse_gradients("107:9:3")
    with pytest.raises(gustcli.GustCliError, match="MODEL: no such file"):
        gustcli.gust_command(str(tmp_path / "none.yaml"), "23", str(tmp_path / "x.csv"))
    assert gustcli.parse_gradients("9:107:3") == [9.0, 58.0, 107.0]


def test_regional_jet_accepts_the_gust_command(tmp_path, capsys):
    from gra_sil.cli import main

    out = tmp_path / "rj.csv"
    assert main(["gust", "regional_jet", "--H", "9:107:2", "--out", str(out)]) == 0
    rows = list(csv.reader(open(out)))
    assert rows[0] == ["H", "U_ds_tas", "root.Mx.max", "root.Mx.min", "root.My.max",
                       "root.My.min"]
    assert [r[0] for r in rows[1:]] == ["9", "107", "envelope"]
    assert "root.Mx 1g" in capsys.readouterr().out


def test_a_scenario_plant_may_be_a_model_description_but_not_perturbed(dc3, tmp_path):
    from gra_contract.scenario import ScenarioError, load_scenario
    from gra_plant.runtime import plant_models

    scen = ROOT / "models" / "scenarios" / "dc3_gust.yaml"
    nominal, plant = plant_models(load_scenario(scen))
    assert nominal is plant and nominal.meta["name"].startswith("DC-3")
    assert nominal.airspeed == 70.0
    bad = tmp_path / "perturbed.yaml"
    bad.write_text(scen.read_text().replace("plant: {config: ../dc3.yaml}",
                                            f"plant: {{config: {DC3}, perturb: {{mass: 0.05}}}}"))
    with pytest.raises(ScenarioError, match="plant.perturb: the Nastran/DLM builder"):
        plant_models(load_scenario(bad))
