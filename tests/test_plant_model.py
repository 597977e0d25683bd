"""The assembled aeroelastic model: contract, rigid-body physics, loads, stability, config."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from gra_design.statespace import REQUIRED_OUTPUTS, StateSpaceModel
from gra_plant.builder import build_model, short_period_2dof, trim_1g
from gra_plant.config import ConfigError, load_aircraft_config
from gra_plant.flutter import flutter_speed
from gra_plant.gust import one_minus_cosine
from gra_plant.layout import FILTERED, StateLayout
from gra_plant.summary import summarise

V, G = 241.4, 9.80665


@pytest.fixture(scope="module")
def cfg():
    return load_aircraft_config(None)


@pytest.fixture(scope="module")
def model(cfg):
    return build_model(cfg)


@pytest.fixture(scope="module")
def rigid(cfg):
    c = copy.deepcopy(cfg)
    c["structure"]["n_modes"] = 0
    return build_model(c)


def _simulate_gust(m: StateSpaceModel, duration: float = 2.0, dt: float = 1e-3) -> np.ndarray:
    disc = m.discretise(dt)
    t = np.arange(0.0, duration, dt)
    w, _ = one_minus_cosine(t, 12.845, V, 47.9)
    x = np.zeros(m.n_states)
    ys = []
    for wk in w:
        ys.append(disc.output(x, wk))
        x = disc.step(x, np.zeros(3), wk)
    return np.array(ys)


def test_names_units_and_order(model):
    assert model.output_names[:12] == REQUIRED_OUTPUTS
    assert model.state_names[:3] == ("x_a", "z_a", "theta")
    for name in ("x_a_dot", "z_a_dot", "q", "eta_1", "eta_dot_22", "lag_theta", "lag_roa",
                 "gust_delay_1", "filt_rbm"):
        assert name in model.state_names
    assert len(model.state_units) == model.n_states and all(model.state_units)
    assert model.output_units[model.output_index("n_z")] == "g"
    assert len(model.meta["modes"]) == 22


def test_state_layout_blocks_match_the_state_names(model):
    names = model.state_names
    lay = StateLayout(n=2 + len(model.meta["modes"]),
                      ng=sum(n.startswith("lag_gust") for n in names),
                      n_gd=sum(n.startswith("gust_delay") for n in names),
                      n_dw=sum(n.startswith("downwash_delay") for n in names))
    assert tuple(lay.names()) == names and lay.size == len(names) == len(lay.units())
    assert names[lay.u] == "x_a_dot" and names[lay.xd.start] == "z_a_dot"
    assert names[lay.ls.start] == "lag_z_a_dot" and names[lay.lc.start] == "lag_roa"
    assert names[lay.lg.stop - 1] == "lag_gust_tail"
    assert names[lay.f:] == tuple(f"filt_{s}" for s in FILTERED)


def test_kinematic_integrators_have_zero_columns(model):
    for name in ("x_a", "z_a"):
        assert not np.any(model.A[:, model.state_index(name)])
    # a_z has no feedthrough: only alpha_nose has a gust feedthrough, equal to 1/V
    dg = model.Dg[:, 0]
    assert dg[model.output_index("alpha_nose")] == pytest.approx(1.0 / V)
    assert np.count_nonzero(dg) == 1


def test_deterministic(cfg, model):
    other = build_model(cfg)
    for key in ("A", "B", "Bg", "C", "Dg"):
        np.testing.assert_array_equal(getattr(model, key), getattr(other, key))
    assert other.meta["config_digest"] == model.meta["config_digest"]


def test_short_period_matches_two_dof(rigid):
    lam = complex(*rigid.meta["short_period"]["eigenvalue"])
    assert np.min(np.abs(np.linalg.eigvals(rigid.A) - lam)) < 1e-9
    d = rigid.meta["rigid_derivatives"]
    # build the (alpha, q) approximation here, independently of the builder's helper
    den = 1 + d["Z_alpha_dot"] / V
    a11, a12 = -d["Z_alpha"] / V / den, (1 - d["Z_q"] / V) / den
    A2 = np.array([[a11, a12], [d["M_alpha"] + d["M_alpha_dot"] * a11,
                                d["M_q"] + d["M_alpha_dot"] * a12]])
    ev = np.linalg.eigvals(A2)
    ev = ev[np.argmax(ev.imag)]
    np.testing.assert_allclose(np.sort_complex(short_period_2dof(d, V)),
                               np.sort_complex(np.linalg.eigvals(A2)))
    assert abs(ev) == pytest.approx(abs(lam), rel=0.05)
    assert -ev.real / abs(ev) == pytest.approx(-lam.real / abs(lam), rel=0.05)
    assert 0.5 < abs(lam) < 6.0 and 0.2 < -lam.real / abs(lam) < 0.9


def test_rigid_gust_load_factor_matches_pratt(rigid):
    ac = rigid.meta["aircraft"]
    rho = rigid.meta["flight_condition"]["rho"]
    ws, c, a = ac["wing_loading"], ac["mac"], ac["CL_alpha_aircraft"]
    mu = 2 * ws / (rho * c * a * G)
    kg = 0.88 * mu / (5.3 + mu)
    dn_pratt = kg * rho * V * a * 12.845 / (2 * ws)
    y = _simulate_gust(rigid)
    dn = np.max(np.abs(y[:, rigid.output_index("n_z")]))
    assert dn == pytest.approx(dn_pratt, rel=0.15)
    assert np.max(y[:, rigid.output_index("n_z")]) == pytest.approx(dn)   # upward gust: up


def test_flexible_gust_response_is_plausible(model):
    y = _simulate_gust(model)
    peaks = np.max(np.abs(y), axis=0)
    assert 0.2 < peaks[model.output_index("n_z")] < 1.5
    assert 1e5 < peaks[model.output_index("rbm")] < 5e6
    assert np.max(y[:, model.output_index("rbm")]) > 0        # up-gust bends the tip up


def test_trim_rbm_equals_independent_integral(cfg):
    tr = trim_1g(cfg)
    assert tr["total_lift"] == pytest.approx(tr["half_weight"], rel=1e-9)
    root = tr["root"]
    c, s = math.cos(root["sweep"]), math.sin(root["sweep"])
    out = (tr["strip_surface"] == 0) & (tr["strip_y"] > root["y"])
    dy, dx = tr["strip_y"][out] - root["y"], tr["strip_x"][out] - root["x"]
    lift_part = np.sum(tr["strip_lift"][out] * (dy * c + dx * s) - tr["strip_moment"][out] * s)
    mo = tr["mass_on_wing"] & (tr["mass_y"] > root["y"])
    mdy, mdx = tr["mass_y"][mo] - root["y"], tr["mass_x"][mo] - root["x"]
    weight_part = np.sum(tr["mass"][mo] * G * (mdy * c + mdx * s))
    assert tr["rbm"] == pytest.approx(lift_part - weight_part, rel=1e-9)
    assert 0.0 < tr["rbm"] < lift_part
    assert abs(tr["alpha"]) < math.radians(6) and abs(tr["elevator"]) < math.radians(10)


def test_stability_and_flutter(model, cfg):
    lam = np.linalg.eigvals(model.A)
    assert np.max(lam.real) <= 1e-9
    near_zero = np.abs(lam) < 1e-6
    assert np.count_nonzero(near_zero) == 2          # x_a and z_a only
    res = flutter_speed(cfg, v_max_factor=1.6, n_speeds=12)
    assert res.speed > 1.15 * V


def test_perturbed_plant_keeps_names(cfg, model):
    pert = build_model(cfg, perturb={"stiffness": 0.05, "mass": 0.03, "aero": -0.05})
    assert pert.state_names == model.state_names
    f0 = model.meta["modes"][0]["frequency_hz"]
    f1 = pert.meta["modes"][0]["frequency_hz"]
    assert f1 == pytest.approx(f0 * math.sqrt(1.05 / 1.03), rel=1e-6)
    assert pert.meta["mass"]["aircraft"] == pytest.approx(1.03 * model.meta["mass"]["aircraft"])
    with pytest.raises(ConfigError, match="perturb.wind"):
        build_model(cfg, perturb={"wind": 0.1})


def _write(tmp_path: Path, cfg: dict) -> Path:
    p = tmp_path / "ac.yaml"
    p.write_text(yaml.safe_dump(cfg))
    return p


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (lambda c: c["wing"].__setitem__("span", -3.0), "wing.span"),
        (lambda c: c["wing"].__setitem__("winglet", 1.0), "wing.winglet"),
        (lambda c: c["wing"].__setitem__("ei_root", float("nan")), "wing.ei_root"),
        (lambda c: c["structure"].__setitem__("n_modes", 10_000), "structure.n_modes"),
        (lambda c: c["flight"].__setitem__("speed", "fast"), "flight.speed"),
        (lambda c: c["aero"].pop("rfa_lag"), "aero.rfa_lag"),
    ],
)
def test_bad_configs_are_refused(cfg, tmp_path, edit, key):
    bad = copy.deepcopy(cfg)
    edit(bad)
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        build_model(bad)
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_aircraft_config(_write(tmp_path, bad))


def test_summary_with_and_without_meta(model):
    text = summarise(model, flutter=False)
    assert "1st wing bending" in text and "RBM" in text and "short period" in text
    bare = StateSpaceModel(A=model.A, B=model.B, Bg=model.Bg, C=model.C, Dg=model.Dg,
                           state_names=model.state_names)
    text2 = summarise(bare)
    assert "oscillatory eigenvalues" in text2 and "n_z" in text2 and "flutter check" in text2
    listed = [float(line.split()[0]) for line in text2.splitlines()[2:]
              if line.startswith("       ")]
    assert len(listed) >= 22            # every elastic mode appears as an eigenvalue pair
    f1 = model.meta["modes"][0]["frequency_hz"]
    assert min(abs(f - f1) for f in listed) < 0.25 * f1


# -- the per-step plant (issue 11: fast, and the same numbers) --------------------------------
def test_fast_noise_equals_default_rng_draws():
    """The block-seeded PCG64 states give ``default_rng([seed, k])``'s draws bit for bit, in any
    order and across block boundaries; a seed beyond 32 bits takes the plain path."""
    from gra_plant.noise import SensorNoise

    std = np.array([0.01, 0.2, 0.0, 3.0, 1e-4, 0.5, 0.1, 0.0, 2.0, 1.0])
    for seed in (0, 1, 7, 2**32 - 1, 2**32, 2**40):
        noise = SensorNoise(std, seed=seed)
        assert (noise._states is not None) == (seed < 2**32)
        steps = [0, 1, 255, 256, 257, 1023, 5, 600, 2**32 - 1, 2**32 + 3]
        for k in steps:
            want = np.where(std > 0.0, std * np.random.default_rng([seed, k]).standard_normal(
                std.size), 0.0)
            got = noise.sample(k)
            np.testing.assert_array_equal(got, want)
            assert not np.any(np.signbit(got[std == 0.0]))
    out = np.empty(std.size)
    assert SensorNoise(std, seed=3).sample(9, out=out) is out


def test_one_minus_cosine_per_step_function_is_the_formula_bit_for_bit():
    from gra_plant.gust import _pulse

    w0, L, ts = 12.845, 47.9, 1.0
    t = np.arange(0, 800) * 0.005 + 0.0
    w, wd = one_minus_cosine(t, w0, V, L, ts)
    at = _pulse(w0, V, L, ts)
    got = np.array([at(k, float(tk)) for k, tk in enumerate(t)])
    np.testing.assert_array_equal(got[:, 0], w)
    np.testing.assert_array_equal(got[:, 1], wd)
    assert one_minus_cosine(1.1, w0, V, L, ts) == at(0, 1.1)


def test_plant_runtime_step_is_the_discrete_model_bit_for_bit(model):
    """The buffered step sums ``Ad x + Bd u + Bgd w`` and ``C x + Dg w`` in the order of
    :class:`DiscreteModel`, so its rows are those of the plain formulas."""
    from gra_contract.scenario import load_scenario
    from gra_contract.topics import SENSORS, STATE
    from gra_plant.runtime import OUTPUT_TOPICS, PlantRuntime

    sc = load_scenario("normal")
    rt = PlantRuntime(sc, model)
    disc = model.discretise(sc.dt)
    x = np.zeros(model.n_states)
    rng = np.random.default_rng(4)
    for k in range(260):  # past the gust start at t = 1 s
        rows = rt.outputs()
        assert tuple(rows) == OUTPUT_TOPICS
        wg = rt._wg
        y = disc.output(x, wg)
        np.testing.assert_array_equal(rows[STATE][2:], x)
        np.testing.assert_array_equal(rows[SENSORS][2:], y[:10] + rt.noise.sample(k))
        u = np.radians(2.0) * rng.standard_normal(3)
        rt.advance(np.concatenate([[k, k * sc.dt], u, np.zeros(3)]))
        x = disc.step(x, u, wg)
    rt._wg = 3.7  # a gust held over the step: its term too in DiscreteModel.step's order
    u = np.radians(1.0) * np.ones(3)
    rt.advance_held(u)
    np.testing.assert_array_equal(rt.x, disc.step(x, u, 3.7))
