"""Gust sources: Eq. 2 '1-cosine', CS-25 tuned gusts, von Kármán turbulence and the factory."""

import math

import numpy as np
import pytest
from scipy.integrate import trapezoid
from scipy.signal import welch

from gra_plant.gust import (
    RHO0,
    GustError,
    VonKarmanTurbulence,
    cs25_design_gust_velocity,
    cs25_flight_profile_alleviation,
    cs25_gust,
    cs25_reference_gust_velocity,
    eas_to_tas,
    isa_density,
    make_gust,
    one_minus_cosine,
    von_karman_psd,
)

W0, V, L = 12.845, 241.4, 47.9  # Table 2


# -- Eq. 2 --------------------------------------------------------------------------------------
def test_one_minus_cosine_peak_and_ends():
    ts = 1.0
    w_mid, wd_mid = one_minus_cosine(ts + 0.5 * L / V, W0, V, L, ts)
    assert w_mid == pytest.approx(W0, rel=1e-12)
    assert wd_mid == pytest.approx(0.0, abs=1e-9)
    for t in (ts, ts + L / V):
        w, _ = one_minus_cosine(t, W0, V, L, ts)
        assert w == pytest.approx(0.0, abs=1e-12)
    w, wd = one_minus_cosine(np.array([0.0, ts - 1e-6, ts + L / V + 1e-6, 5.0]), W0, V, L, ts)
    assert np.all(w == 0.0) and np.all(wd == 0.0)


def test_one_minus_cosine_is_one_wavelength_and_never_negative():
    t = np.linspace(0.0, 1.0, 5001)
    w, _ = one_minus_cosine(t, W0, V, L, 0.2)
    nonzero = t[w > 1e-12]
    assert nonzero.min() >= 0.2 and nonzero.max() <= 0.2 + L / V
    assert w.min() >= 0.0 and w.max() == pytest.approx(W0, rel=1e-4)


def test_one_minus_cosine_derivative_matches_finite_difference():
    h = 1e-6
    t = np.linspace(0.001, L / V - 0.001, 57)
    _, wd = one_minus_cosine(t, W0, V, L)
    fd = (one_minus_cosine(t + h, W0, V, L)[0] - one_minus_cosine(t - h, W0, V, L)[0]) / (2 * h)
    np.testing.assert_allclose(wd, fd, rtol=1e-6, atol=1e-6 * np.abs(wd).max())


def test_one_minus_cosine_scalar_and_array_types():
    w, wd = one_minus_cosine(0.05)
    assert isinstance(w, float) and isinstance(wd, float)
    w, wd = one_minus_cosine(np.zeros((2, 3)))
    assert w.shape == (2, 3) and wd.shape == (2, 3)


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"L": 0.0}, "L"), ({"V": -1.0}, "V"), ({"w0": math.nan}, "w0"),
        ({"t_start": "x"}, "t_start"),
    ],
)
def test_one_minus_cosine_bad_arguments(kwargs, needle):
    with pytest.raises(GustError, match=needle):
        one_minus_cosine(0.1, **kwargs)


# -- CS-25 --------------------------------------------------------------------------------------
def test_cs25_reference_velocity_breakpoints_and_8000m():
    assert cs25_reference_gust_velocity(0.0) == pytest.approx(17.07)
    assert cs25_reference_gust_velocity(4572.0) == pytest.approx(13.41)
    assert cs25_reference_gust_velocity(18288.0) == pytest.approx(6.36)
    expected = 13.41 + (6.36 - 13.41) * (8000.0 - 4572.0) / (18288.0 - 4572.0)
    assert cs25_reference_gust_velocity(8000.0) == pytest.approx(expected, rel=1e-12)
    assert 11.6 < expected < 11.7
    with pytest.raises(GustError, match="altitude"):
        cs25_reference_gust_velocity(20000.0)


def test_cs25_design_velocity_follows_sixth_root_law():
    fg = 0.8
    u_ref = cs25_reference_gust_velocity(8000.0)
    assert cs25_design_gust_velocity(107.0, 8000.0, fg) == pytest.approx(u_ref * fg)
    for h1, h2 in ((9.0, 107.0), (25.0, 50.0), (30.0, 90.0)):
        ratio = cs25_design_gust_velocity(h1, 8000.0, fg) / cs25_design_gust_velocity(
            h2, 8000.0, fg
        )
        assert ratio == pytest.approx((h1 / h2) ** (1 / 6), rel=1e-12)


@pytest.mark.parametrize("H", [8.99, 107.01, -5.0, math.inf])
def test_cs25_gradient_outside_range_refused(H):
    with pytest.raises(GustError, match="H"):
        cs25_design_gust_velocity(H, 8000.0, 1.0)
    with pytest.raises(GustError, match="H"):
        cs25_gust(0.1, H, 10.0, V)


def test_cs25_flight_profile_alleviation():
    mlw, mtow, mzfw, zmo = 60000.0, 70000.0, 55000.0, 11000.0
    r1, r2 = mlw / mtow, mzfw / mtow
    f_sl = 0.5 * ((1 - zmo / 76200.0) + math.sqrt(r2 * math.tan(math.pi * r1 / 4)))
    assert cs25_flight_profile_alleviation(mlw, mtow, mzfw, zmo) == pytest.approx(f_sl)
    assert cs25_flight_profile_alleviation(mlw, mtow, mzfw, zmo, zmo) == pytest.approx(1.0)
    half = cs25_flight_profile_alleviation(mlw, mtow, mzfw, zmo, zmo / 2)
    assert half == pytest.approx(0.5 * (f_sl + 1.0))
    with pytest.raises(GustError, match="mlw"):
        cs25_flight_profile_alleviation(80000.0, mtow, mzfw, zmo)
    with pytest.raises(GustError, match="zmo_m"):
        cs25_flight_profile_alleviation(mlw, mtow, mzfw, -1.0)


def test_cs25_gust_shape_and_duration():
    H, U, ts = 40.0, 15.0, 0.5
    w_peak, _ = cs25_gust(ts + H / V, H, U, V, ts)
    assert w_peak == pytest.approx(U)
    assert cs25_gust(ts + 2 * H / V + 1e-6, H, U, V, ts)[0] == 0.0
    s = np.linspace(0.0, 2 * H, 33)
    w, _ = cs25_gust(ts + s / V, H, U, V, ts)
    np.testing.assert_allclose(w, U / 2 * (1 - np.cos(np.pi * s / H)), atol=1e-9)


def test_eas_to_tas_and_isa_density():
    assert eas_to_tas(10.0, RHO0) == pytest.approx(10.0)
    assert isa_density(0.0) == pytest.approx(1.225, rel=1e-4)
    rho = isa_density(8000.0)
    assert 0.52 < rho < 0.53  # ISA tables: 0.5252 kg/m^3
    assert eas_to_tas(10.0, rho) == pytest.approx(10.0 * math.sqrt(1.225 / rho))
    assert isa_density(11000.0) > isa_density(12000.0)
    with pytest.raises(GustError, match="rho"):
        eas_to_tas(10.0, 0.0)


# -- von Kármán ---------------------------------------------------------------------------------
SIG, VV, LL, DT = 1.5, 200.0, 100.0, 0.02


@pytest.fixture(scope="module")
def long_run():
    turb = VonKarmanTurbulence(SIG, VV, LL, dt=DT, seed=7)
    n = 200_000  # 4000 s, about 8000 scale-length transits
    return turb, np.array([turb.sample(k)[0] for k in range(n)])


def test_von_karman_variance(long_run):
    turb, w = long_run
    assert abs(w.mean()) < 0.1 * SIG
    assert w.var() == pytest.approx(SIG**2, rel=0.10)
    assert w.var() == pytest.approx(turb.variance, rel=0.06)
    # The rational fit's plateau is matched; its f^-2 tail loses ~4 % of the variance.
    assert turb.variance == pytest.approx(0.962 * SIG**2, rel=0.01)


def test_von_karman_psd_shape(long_run):
    _, w = long_run
    f, pxx = welch(w, fs=1 / DT, nperseg=4096)
    theory = 2 * np.pi * von_karman_psd(2 * np.pi * f / VV, SIG, LL) / VV
    bands = ((0.012, 0.05), (0.12, 0.5), (1.2, 5.0))  # plateau, one and two decades up
    measured, expected = [], []
    for lo, hi in bands:
        band = (f >= lo) & (f <= hi)
        measured.append(pxx[band].mean())
        expected.append(theory[band].mean())
        assert measured[-1] == pytest.approx(expected[-1], rel=0.25), (lo, hi)
    for i in (0, 1):
        ratio = measured[i] / measured[i + 1]
        assert ratio == pytest.approx(expected[i] / expected[i + 1], rel=0.25), bands[i]
    # A plateau (the vertical spectrum bumps up slightly toward the corner
    # V / (2 pi 1.339 L) = 0.24 Hz), then a steep fall: ~18x over the next decade.
    assert 0.7 < measured[0] / measured[1] < 1.4
    assert measured[1] / measured[2] > 10


def test_von_karman_psd_integrates_to_variance():
    omega = np.logspace(-8, 4, 200_001)
    total = trapezoid(von_karman_psd(omega, 2.0, 300.0), omega)
    assert total == pytest.approx(4.0, rel=2e-3)


def test_von_karman_deterministic_and_order_independent():
    a = VonKarmanTurbulence(1.0, VV, LL, dt=DT, seed=3)
    seq = [a.sample(k) for k in range(2500)]
    b = VonKarmanTurbulence(1.0, VV, LL, dt=DT, seed=3)
    for k in (2400, 5, 1999, 0, 2499, 1024, 1023):
        assert b.sample(k) == seq[k]
    c = VonKarmanTurbulence(1.0, VV, LL, dt=DT, seed=3)
    assert [c.next() for _ in range(50)] == seq[:50]
    d = VonKarmanTurbulence(1.0, VV, LL, dt=DT, seed=4)
    assert [d.sample(k)[0] for k in range(50)] != [s[0] for s in seq[:50]]


def test_von_karman_derivative_is_step_slope():
    turb = VonKarmanTurbulence(1.0, VV, LL, dt=DT, seed=11)
    seq = [turb.sample(k) for k in range(200)]
    w = np.array([s[0] for s in seq])
    wd = np.array([s[1] for s in seq])
    np.testing.assert_allclose(wd[:-1], np.diff(w) / DT, rtol=1e-12, atol=1e-12)


def test_von_karman_bad_arguments():
    with pytest.raises(GustError, match="sigma"):
        VonKarmanTurbulence(-1.0, VV, LL, dt=DT, seed=1)
    with pytest.raises(GustError, match="seed"):
        VonKarmanTurbulence(1.0, VV, LL, dt=DT, seed=1.5)
    with pytest.raises(GustError, match="k must"):
        VonKarmanTurbulence(1.0, VV, LL, dt=DT, seed=1).sample(-1)
    zero = VonKarmanTurbulence(0.0, VV, LL, dt=DT, seed=1)
    assert all(zero.sample(k) == (0.0, 0.0) for k in range(10))


# -- factory ------------------------------------------------------------------------------------
def test_make_gust_one_minus_cosine_matches_function():
    g = make_gust({"kind": "one_minus_cosine", "w0": W0, "L": L, "t_start": 1.0}, V=V, dt=0.005)
    for k in range(180, 260):
        t = k * 0.005
        assert g.at(k, t) == one_minus_cosine(t, W0, V, L, 1.0)
    assert g.kind == "one_minus_cosine"


def test_make_gust_cs25_chains_the_cs25_formulas():
    spec = {"kind": "cs25", "H": 50, "altitude": 8000, "F_g": 0.9, "t_start": 0.5}
    g = make_gust(spec, V=V, dt=0.005)
    u = eas_to_tas(cs25_design_gust_velocity(50, 8000, 0.9), isa_density(8000))
    assert g.params["U_ds_tas"] == pytest.approx(u)
    assert g.at(0, 0.5 + 50 / V)[0] == pytest.approx(u)
    masses = {"mlw": 60000, "mtow": 70000, "mzfw": 55000, "zmo": 11000}
    g2 = make_gust({"kind": "cs25", "H": 50, "altitude": 8000, **masses}, V=V, dt=0.005)
    fg = cs25_flight_profile_alleviation(60000, 70000, 55000, 11000, 8000)
    assert g2.params["F_g"] == pytest.approx(fg)
    g3 = make_gust({"kind": "cs25", "H": 50, "altitude": 8000, "rho": 0.44}, V=V, dt=0.005)
    assert g3.params["U_ds_tas"] == pytest.approx(eas_to_tas(
        cs25_design_gust_velocity(50, 8000, 1.0), 0.44))


def test_make_gust_von_karman_and_none():
    g = make_gust({"kind": "von_karman", "sigma": 1.0, "L": 762, "seed": 1}, V=V, dt=0.005)
    ref = VonKarmanTurbulence(1.0, V, 762.0, dt=0.005, seed=1)
    assert [g.at(k, 99.0) for k in range(20)] == [ref.sample(k) for k in range(20)]
    none = make_gust({"kind": "none"}, V=V, dt=0.005)
    assert none.at(3, 0.015) == (0.0, 0.0)


def test_make_gust_accepts_unit_strings():
    g = make_gust({"kind": "one_minus_cosine", "w0": "12.845 m/s", "L": "47.9m"}, V=V, dt=0.005)
    assert g.at(0, 0.5 * L / V)[0] == pytest.approx(W0)
    ft = make_gust({"kind": "cs25", "H": "200 ft", "altitude": "8 km", "t_start": "500ms",
                    "F_g": "90%"}, V=V, dt=0.005)
    assert (ft.params["H"], ft.params["altitude"], ft.params["t_start"], ft.params["F_g"]) == (
        pytest.approx((60.96, 8000.0, 0.5, 0.9)))


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ({"kind": "one_minus_cosine", "w0": "12 kN", "L": 47.9},
         "gust.w0: '12 kN' is a force; expected a speed (m/s, kn, km/h)"),
        ({"kind": "one_minus_cosine", "w0": 12.0, "L": "47.9 s"}, "gust.L: '47.9 s' is a time"),
        ({"kind": "one_minus_cosine", "w0": 12.0, "L": 47.9, "t_start": "1deg"},
         "gust.t_start: '1deg' is an angle; expected a time"),
        ({"kind": "cs25", "H": 50.0, "altitude": 8000.0, "F_g": "0.5 m"},
         "gust.F_g: '0.5 m' is a length; expected a fraction (%)"),
        ({"kind": "cs25", "H": 50.0, "altitude": 8000.0, "rho": "1 kg"},
         "gust.rho: unknown unit 'kg' in '1 kg'; expected a plain number"),
    ],
)
def test_make_gust_refuses_units_of_the_wrong_dimension(spec, needle):
    with pytest.raises(GustError) as err:
        make_gust(spec, V=V, dt=0.005)
    assert needle in str(err.value)


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ({"kind": "sine"}, "sine"),
        ({"w0": 1.0}, "kind"),
        ({"kind": "one_minus_cosine", "w0": 1.0}, "L"),
        ({"kind": "one_minus_cosine", "w0": 1.0, "L": -3.0}, "L"),
        ({"kind": "one_minus_cosine", "w0": "fast", "L": 3.0}, "w0"),
        ({"kind": "one_minus_cosine", "w0": 1.0, "L": 3.0, "wo": 2}, "wo"),
        ({"kind": "cs25", "altitude": 8000}, "H"),
        ({"kind": "cs25", "H": 120, "altitude": 8000}, "H"),
        ({"kind": "cs25", "H": 50, "altitude": 30000}, "altitude"),
        ({"kind": "cs25", "H": 50, "altitude": 8000, "F_g": 1.5}, "F_g"),
        ({"kind": "cs25", "H": 50, "altitude": 8000, "mlw": 1.0}, "mtow"),
        ({"kind": "von_karman", "sigma": 1.0}, "seed"),
        ({"kind": "von_karman", "sigma": 1.0, "seed": -2}, "seed"),
        ({"kind": "von_karman", "sigma": math.nan, "seed": 1}, "sigma"),
        ({"kind": "none", "w0": 3}, "w0"),
        ({"kind": ["none"]}, "kind"),
    ],
)
def test_make_gust_refuses_bad_specs(spec, needle):
    with pytest.raises(GustError, match=needle):
        make_gust(spec, V=V, dt=0.005)


def test_make_gust_refuses_bad_speed_and_step():
    with pytest.raises(GustError, match="V"):
        make_gust({"kind": "none"}, V=0.0, dt=0.005)
    with pytest.raises(GustError, match="dt"):
        make_gust({"kind": "none"}, V=V, dt=-1.0)
