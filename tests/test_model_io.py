"""StateSpaceModel: exact ZOH discretisation against scipy, file round trips, bad files refused."""

import numpy as np
import pytest
import scipy.io
from scipy.signal import lsim

from gra_contract.topics import SURFACES
from gra_design.statespace import REQUIRED_OUTPUTS, ModelError, StateSpaceModel
from gra_plant.gust import one_minus_cosine

N_STATES = 6
STATES = tuple(f"s{i}" for i in range(N_STATES))


def matrices(seed=0):
    """A stable 6-state model: three damped oscillators (1.2, 3.5, 8 Hz) with random coupling."""
    rng = np.random.default_rng(seed)
    A = np.zeros((N_STATES, N_STATES))
    for i, (f, zeta) in enumerate(((1.2, 0.3), (3.5, 0.05), (8.0, 0.02))):
        w = 2 * np.pi * f
        A[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = [[0.0, 1.0], [-(w**2), -2 * zeta * w]]
    A[0, 3] = 0.4  # some coupling between the modes
    p = len(REQUIRED_OUTPUTS)
    return {
        "A": A,
        "B": rng.normal(size=(N_STATES, 3)),
        "Bg": rng.normal(size=(N_STATES, 1)),
        "C": rng.normal(size=(p, N_STATES)),
        "Dg": rng.normal(size=(p, 1)),
    }


def model(**over):
    kw = {**matrices(), "state_names": STATES, "meta": {"builder": "test", "V": 241.4}, **over}
    return StateSpaceModel(**kw)


def arrays(**over):
    """File contents of a valid model, with some entries replaced (or dropped with None)."""
    out = dict(model().to_arrays())
    out.update(over)
    return {k: v for k, v in out.items() if v is not None}


# -- discretisation -----------------------------------------------------------------------------
def test_discretised_plant_matches_scipy_lsim_on_a_gust_response():
    m = model()
    assert np.all(np.linalg.eigvals(m.A).real < 0)
    dt, n = 0.005, 400
    t = dt * np.arange(n)
    wg, _ = one_minus_cosine(t, w0=12.845, V=241.4, L=47.9, t_start=0.1)
    u = np.column_stack([0.01 * np.sin(2 * np.pi * 2 * t), -0.005 * (t > 0.5), 0.002 * t])
    # Sampled at step starts and held: lsim's zero-order hold is then the exact answer.
    D = np.hstack([np.zeros((m.n_outputs, 3)), m.Dg])
    _, y_ref, x_ref = lsim((m.A, np.hstack([m.B, m.Bg]), m.C, D), np.column_stack([u, wg]), t,
                           interp=False)
    disc = m.discretise(dt)
    x = np.zeros(m.n_states)
    ys, xs = [], []
    for k in range(n):
        xs.append(x)
        ys.append(disc.output(x, wg[k]))
        x = disc.step(x, u[k], wg[k])
    ys, xs = np.array(ys), np.array(xs)
    assert np.abs(y_ref).max() > 1.0  # the gust really excites the model
    scale = np.abs(y_ref).max(axis=0)
    np.testing.assert_allclose(ys, y_ref, rtol=1e-9, atol=1e-9 * scale.max())
    assert np.all(np.abs(ys - y_ref) <= 1e-9 * scale)  # per channel, relative to its range
    np.testing.assert_allclose(xs, x_ref, rtol=1e-9, atol=1e-9 * np.abs(x_ref).max())


def test_discretise_rejects_bad_steps():
    for dt in (0.0, -1.0, np.nan):
        with pytest.raises(ValueError, match="dt"):
            model().discretise(dt)
    # A computed step is quoted with :g, not with its 17 significant digits.
    with pytest.raises(ValueError) as err:
        model().discretise(-(0.1 + 0.2))
    assert str(err.value).endswith("got -0.3"), str(err.value)


# -- round trips --------------------------------------------------------------------------------
def assert_same_model(a, b):
    for key in ("A", "B", "Bg", "C", "Dg"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
    for key in ("state_names", "input_names", "output_names", "state_units", "input_units",
                "output_units"):
        assert getattr(a, key) == getattr(b, key), key


def test_npz_round_trip_is_identical(tmp_path):
    m = model(state_units=("m",) * N_STATES, output_units=("u",) * len(REQUIRED_OUTPUTS))
    path = m.save(tmp_path / "plant.npz")
    assert path.is_file()
    back = StateSpaceModel.load(path)
    assert_same_model(m, back)
    assert back.meta["builder"] == "test" and back.meta["V"] == 241.4
    assert back.meta["source"] == str(path)
    assert StateSpaceModel.load(m.save(tmp_path / "plain")).A.tolist() == m.A.tolist()


def test_extra_outputs_after_the_required_ones_are_allowed(tmp_path):
    mats = matrices()
    mats["C"] = np.vstack([mats["C"], np.ones((1, N_STATES))])
    mats["Dg"] = np.vstack([mats["Dg"], [[0.0]]])
    m = StateSpaceModel(**mats, state_names=STATES, output_names=REQUIRED_OUTPUTS + ("extra",))
    back = StateSpaceModel.load(m.save(tmp_path / "x.npz"))
    assert back.output_index("extra") == len(REQUIRED_OUTPUTS)


@pytest.mark.parametrize("names_as", ["cell", "char"])
def test_mat_file_with_cell_or_char_name_arrays(tmp_path, names_as):
    mats = matrices()

    def names(seq):
        return np.array(seq, dtype=object) if names_as == "cell" else np.array(seq)

    content = {**mats, "state_names": names(STATES), "input_names": names(SURFACES),
               "output_names": names(REQUIRED_OUTPUTS)}
    path = tmp_path / "plant.mat"
    scipy.io.savemat(path, content)
    back = StateSpaceModel.load(path)
    assert_same_model(model(), back)


# -- bad files ----------------------------------------------------------------------------------
def save_npz(tmp_path, content, name="bad.npz"):
    path = tmp_path / name
    np.savez(path, **content)
    return path


M = matrices()
BAD = [
    ("B_rows", {"B": np.zeros((N_STATES + 1, 3))}, "'B' has 7 rows"),
    ("Bg_columns", {"Bg": np.zeros((N_STATES, 2))}, "'Bg' must have shape (6, 1)"),
    ("Dg_rows", {"Dg": np.zeros((5, 1))}, "'Dg' must have shape (12, 1)"),
    ("C_columns", {"C": np.zeros((12, 5))}, "'C' has 5 columns"),
    ("A_square", {"A": np.zeros((6, 5))}, "'A' must be square"),
    ("nan", {"C": np.where(np.eye(12, 6) > 0, np.nan, M["C"])}, "'C' has 6 non-finite"),
    ("inf", {"A": np.where(np.eye(6) > 0, np.inf, M["A"])}, "'A' has 6 non-finite"),
    ("missing_Bg", {"Bg": None}, "missing required entries ['Bg']"),
    ("missing_names", {"state_names": None}, "missing required entries ['state_names']"),
    ("short_names", {"state_names": np.array(STATES[:5])}, "state_names has 5 entries"),
    ("empty_name", {"state_names": np.array(("a", "b", "", "d", "e", "f"))}, "empty name"),
    ("dup_names", {"state_names": np.array(("a", "b", "a", "d", "e", "f"))}, "duplicate names: a"),
    ("inputs", {"input_names": np.array(("roa", "re", "ria"))}, "input_names must be"),
    ("outputs_order", {"output_names": np.array(("theta", "z") + REQUIRED_OUTPUTS[2:])},
     "output_names must start with"),
    ("outputs_missing", {"output_names": np.array(REQUIRED_OUTPUTS[:11] + ("rbm2",))},
     "missing ['rtm']"),
    ("units", {"state_units": np.array(("m", "m"))}, "state_units has 2 entries"),
]


@pytest.mark.parametrize(("case", "over", "needle"), BAD, ids=[b[0] for b in BAD])
def test_bad_npz_refused_naming_the_problem(tmp_path, case, over, needle):
    path = save_npz(tmp_path, arrays(**over))
    with pytest.raises(ModelError) as err:
        StateSpaceModel.load(path)
    assert needle in str(err.value)
    assert str(path) in str(err.value)


def test_text_file_renamed_npz_refused(tmp_path):
    path = tmp_path / "model.npz"
    path.write_text("A = [1 2; 3 4]\n")
    with pytest.raises(ModelError, match="not a readable .npz"):
        StateSpaceModel.load(path)


def test_garbage_mat_refused(tmp_path):
    path = tmp_path / "model.mat"
    path.write_bytes(b"\x00\x01 not matlab at all" * 10)
    with pytest.raises(ModelError, match="MATLAB"):
        StateSpaceModel.load(path)


def test_unsupported_suffix_and_missing_file(tmp_path):
    path = tmp_path / "model.csv"
    path.write_text("1,2,3\n")
    with pytest.raises(ModelError, match="unsupported model file type '.csv'"):
        StateSpaceModel.load(path)
    with pytest.raises(ModelError, match="no such model file"):
        StateSpaceModel.load(tmp_path / "absent.npz")


def _zip_cut_short(path):
    model().save(path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _single_npy(path):
    with path.open("wb") as fh:
        np.save(fh, np.eye(3))


GARBLED = [
    ("folder.npz", lambda p: p.mkdir(), "folder.npz: is a folder, not a model file"),
    ("plain", lambda p: p.mkdir(), "plain: is a folder, not a model file"),
    ("empty.npz", lambda p: p.write_bytes(b""), "empty.npz: not a readable .npz model file: "
     "the file is empty (0 bytes)"),
    ("binary.npz", lambda p: p.write_bytes(b"\x00\x01\xff binary" * 8),
     "binary.npz: not a readable .npz model file: it is not a zip archive, as .npz files are "
     "(it starts with b'\\x00\\x01\\xff binary"),
    ("text.npz", lambda p: p.write_text("A = [1 2; 3 4]\n"),
     "text.npz: not a readable .npz model file: it is not a zip archive, as .npz files are "
     "(it starts with b'A = [1 2; 3 4]"),
    ("one.npz", _single_npy, "one.npz: not a readable .npz model file: it holds a single .npy "
     "array, not the named matrices"),
    ("cut.npz", _zip_cut_short, "cut.npz: not a readable .npz model file: the zip archive is "
     "damaged or cut short"),
    ("empty.mat", lambda p: p.write_bytes(b""), "empty.mat: not a readable MATLAB .mat file: "
     "the file is empty (0 bytes)"),
    ("binary.mat", lambda p: p.write_bytes(b"\x00\x01 not matlab" * 8),
     "binary.mat: not a readable MATLAB .mat file: "),
]


@pytest.mark.parametrize(("name", "make", "needle"), GARBLED, ids=[g[0] for g in GARBLED])
def test_folder_or_garbled_file_is_named_with_what_is_wrong(tmp_path, name, make, needle):
    path = tmp_path / name
    make(path)
    with pytest.raises(ModelError) as err:
        StateSpaceModel.load(path)
    message = str(err.value)
    assert message.startswith(str(path) + ": ") and needle in message, message
    assert "no such model file" not in message and "pickle" not in message, message


def test_direct_construction_validates_too():
    with pytest.raises(ModelError, match="'Bg' must have shape"):
        model(Bg=np.zeros((N_STATES, 2)))
    with pytest.raises(ModelError, match="not numeric"):
        model(A=[["x"] * 6] * 6)


def test_bad_meta_json_and_complex_matrices_are_refused(tmp_path):
    good = arrays()
    bad = dict(good, meta_json=np.array("{not json"))
    path = tmp_path / "m.npz"
    np.savez(path, **bad)
    with pytest.raises(ModelError, match="meta_json"):
        StateSpaceModel.load(path)
    with pytest.raises(ModelError, match="complex"):
        StateSpaceModel.from_arrays(dict(good, A=np.asarray(good["A"]) + 1j))


def test_run_models_file_gives_the_built_models_exactly_and_refuses_a_foreign_scenario(tmp_path):
    from gra_contract.scenario import ScenarioError, load_scenario
    from gra_design.bundle import load_models, write_models
    from gra_plant.runtime import plant_models

    scenario = load_scenario("lip")
    stiffer = scenario.with_overrides(perturb={"stiffness_scale": 1.05})
    built = plant_models(scenario)
    path = write_models(tmp_path / "models.npz", scenario, *built)
    loaded = load_models(path, scenario)
    for b, m in zip(built, loaded, strict=True):
        for key in ("A", "B", "Bg", "C", "Dg"):
            assert np.array_equal(getattr(b, key), getattr(m, key))
        assert b.state_names == m.state_names and b.output_names == m.output_names
        assert m.meta["flight_condition"] == b.meta["flight_condition"]
    with pytest.raises(ScenarioError, match="was written for"):
        load_models(path, stiffer)
    (tmp_path / "junk.npz").write_text("not a zip")
    with pytest.raises(ScenarioError, match="not a gra-sil models file"):
        load_models(tmp_path / "junk.npz", scenario)
    with pytest.raises(ScenarioError, match="not a gra-sil models file"):
        load_models(tmp_path / "missing.npz", scenario)
