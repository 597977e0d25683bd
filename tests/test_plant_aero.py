"""Strip aerodynamics and the Roger approximation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gra_plant import aero, rfa
from gra_plant.builder import prepare


def test_theodorsen_and_sears_reference_values():
    c = aero.theodorsen([0.0, 0.1, 1.0])
    assert c[0] == 1.0
    # tabulated values (Bisplinghoff, Ashley & Halfman, Table 5-1)
    assert c[1] == pytest.approx(0.8319 - 0.1723j, abs=2e-3)
    assert c[2] == pytest.approx(0.5394 - 0.1003j, abs=2e-3)
    s = aero.sears_leading_edge(np.array([0.0, 0.1, 0.5, 1.0]))
    assert s[0] == pytest.approx(1.0)
    assert np.all(np.diff(np.abs(s)) < 0)
    assert np.all(s[1:].imag < 0)          # a lag


def test_lift_slope_limits():
    # very large aspect ratio, unswept, incompressible -> thin-aerofoil 2 pi kappa
    assert aero.helmbold_lift_slope(1e5, 0.0, 0.0, 0.95) == pytest.approx(2 * math.pi * 0.95,
                                                                          rel=1e-3)
    # Prandtl-Glauert at large aspect ratio
    assert aero.helmbold_lift_slope(1e5, 0.0, 0.6, 1.0) == pytest.approx(2 * math.pi / 0.8,
                                                                         rel=1e-3)
    # finite span reduces it
    assert aero.helmbold_lift_slope(8.9, 0.4, 0.78, 0.95) < 2 * math.pi / math.sqrt(1 - 0.78**2)
    with pytest.raises(aero.AeroError):
        aero.helmbold_lift_slope(8.0, 0.0, 1.2)


def test_flap_theory():
    tau, cm = aero.flap_theory(0.25)
    assert tau == pytest.approx(0.609, abs=2e-3)      # thin-aerofoil value for E = 0.25
    assert cm < 0
    assert aero.flap_theory(0.999)[0] == pytest.approx(1.0, abs=1e-2)


@pytest.fixture(scope="module")
def plant():
    return prepare()


def test_strips_carry_the_datcom_lift(plant):
    s = plant.ops.strips
    cfg = plant.cfg
    wing = s.surface == 0
    cla = aero.surface_lift_slope(cfg["wing"], cfg["flight"]["mach"],
                                  cfg["wing"]["airfoil"]["kappa"])
    half_area_lift = np.sum((s.slope * s.chord * s.width)[wing])
    assert half_area_lift == pytest.approx(cla * cfg["wing"]["area"] / 2, rel=2e-3)
    assert set(np.unique(s.control)) == {-1, 0, 1, 2}


def test_steady_gaf_is_quasi_steady_lift(plant):
    """At k = 0 the plunge row of the pitch column is the rigid lift slope (per q)."""
    s = plant.ops.strips
    q0 = aero.structural_gaf(plant.ops, np.array([0.0]), 241.4, plant.rate_cols)[0]
    assert q0[0, 1] == pytest.approx(np.sum(s.slope * s.chord * s.width), rel=1e-9)
    # plunge-rate column (per unit tau z_a_dot, tau = b_ref / V): a climb rate w is an
    # angle of attack -w / V
    tau = plant.b_ref / 241.4
    assert tau * q0[0, 0] == pytest.approx(-q0[0, 1] / 241.4, rel=1e-9)


def test_roger_fit_recovers_exact_rational_function():
    k = rfa.reduced_frequencies(1.5, 25)
    A = [np.array([[1.0, -2.0]]), np.array([[0.3, 0.1]]), np.array([[-0.2, 0.05]]),
         np.array([[-0.4, 0.7]])]
    p = 1j * k[:, None, None]
    Q = A[0] + A[1] * p + A[2] * p**2 + A[3] * p / (p + 0.2)
    fit = rfa.fit_roger(k, Q, 0.2, np.array([True, True]), np.array([True, True]))
    assert fit.error < 1e-10
    np.testing.assert_allclose(fit.A3, A[3], atol=1e-8)
    np.testing.assert_allclose(fit.evaluate(k), Q, atol=1e-8)


def test_lag_interpretation_and_fit_quality(plant):
    assert rfa.reduced_lag(8.0, "dimensional", 241.4, plant.b_ref) == pytest.approx(
        8.0 * plant.b_ref / 241.4)
    assert plant.fit_s.lag == pytest.approx(0.059, abs=1e-3)
    assert plant.fit_s.error < 0.10
    assert plant.fit_g.error < 0.15
    with pytest.raises(rfa.RfaError):
        rfa.reduced_lag(8.0, "furlongs", 241.4, 1.0)
