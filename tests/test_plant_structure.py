"""Structural FE model: element accuracy against beam theory, modes and mesh bookkeeping."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gra_plant.config import load_aircraft_config
from gra_plant.structure import (
    StructureError,
    available_elastic_modes,
    build_half_model,
    cantilever_frequencies,
    modal_analysis,
)


@pytest.mark.parametrize(
    ("ei", "gj", "m", "ip", "length"),
    [(1.0e7, 5.0e6, 100.0, 10.0, 10.0), (2.0e8, 1.5e8, 160.0, 60.0, 13.0)],
)
def test_uniform_cantilever_matches_analytic(ei, gj, m, ip, length):
    f_b, f_t = cantilever_frequencies(ei, gj, m, ip, length, n_elements=20)
    f_b_exact = 1.8751**2 * math.sqrt(ei / (m * length**4)) / (2 * math.pi)
    f_t_exact = (math.pi / 2) * math.sqrt(gj / (ip * length**2)) / (2 * math.pi)
    assert f_b == pytest.approx(f_b_exact, rel=0.01)
    assert f_t == pytest.approx(f_t_exact, rel=0.01)


def test_cantilever_rejects_bad_input():
    with pytest.raises(StructureError, match="ei"):
        cantilever_frequencies(-1.0, 1.0, 1.0, 1.0, 1.0)


@pytest.fixture(scope="module")
def half_model():
    cfg = load_aircraft_config(None)
    beam = build_half_model(cfg)
    return cfg, beam, modal_analysis(beam, cfg["structure"]["n_modes"])


def test_mass_and_mesh_bookkeeping(half_model):
    cfg, beam, modes = half_model
    assert available_elastic_modes(cfg) == beam.n_dof - 2
    f, w, h = cfg["fuselage"], cfg["wing"], cfg["horizontal_tail"]
    lumped = sum(item["mass"] for item in f["lumped"].values())
    expected = 0.5 * (f["structure_mass"] + f["payload_mass"] + lumped + w["structure_mass"]
                      + h["structure_mass"]) + w["engine"]["mass"]
    assert modes.mass == pytest.approx(expected, rel=1e-9)
    # the plunge generalised mass of the consistent mass matrix is the total mass
    assert modes.phi[:, 0] @ beam.M @ modes.phi[:, 0] == pytest.approx(expected, rel=1e-9)


def test_modes_are_mass_normalised_and_mean_axis(half_model):
    _, beam, modes = half_model
    gen = modes.phi.T @ beam.M @ modes.phi
    ne = modes.omega.size
    assert ne == 22
    np.testing.assert_allclose(gen[2:, 2:], np.eye(ne), atol=1e-8)
    scale = np.sqrt(np.abs(np.diag(gen)))
    # rigid modes orthogonal to each other (pitch about the CG) and to every elastic mode
    assert abs(gen[0, 1]) / (scale[0] * scale[1]) < 1e-9
    assert np.max(np.abs(gen[:2, 2:]) / np.outer(scale[:2], scale[2:])) < 1e-8
    # rigid modes are strain free
    assert np.max(np.abs(beam.K @ modes.phi[:, :2])) < 1e-6 * np.max(np.abs(beam.K))
    assert np.all(np.diff(modes.omega) > 0)
    assert modes.omega[0] / (2 * np.pi) > 1.0


def test_zero_and_too_many_modes(half_model):
    _, beam, _ = half_model
    assert modal_analysis(beam, 0).phi.shape == (beam.n_dof, 2)
    with pytest.raises(StructureError, match="n_modes"):
        modal_analysis(beam, beam.n_dof)


def test_stiffness_scale_raises_frequencies(half_model):
    cfg, _, modes = half_model
    stiff = modal_analysis(build_half_model(cfg, stiffness_scale=1.21), 5)
    np.testing.assert_allclose(stiff.omega, 1.1 * modes.omega[:5], rtol=1e-6)
