"""Vertical gust velocity sources: the paper's '1-cosine' gust, CS-25 tuned gusts, von Kármán.

Every source yields the vertical gust velocity ``w_g`` (m/s, positive up, true airspeed) at the
gust reference point and its time derivative ``w_g_dot`` (m/s^2), the two fields of
``/gra/plant/gust``.  Scenarios describe a gust with a small mapping and build it with
:func:`make_gust`; the plant then asks :meth:`GustSource.at` once per step.

Only numpy is used (plus the pure-Python unit parser of :mod:`gra_contract.units`, so scenario
values such as ``"25 m"`` are accepted where the field is a length, and refused elsewhere).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from gra_contract.units import UnitError, parse_quantity

#: ISA sea-level density (kg/m^3), the reference of equivalent airspeed.
RHO0 = 1.225
#: CS-25.341(a)(5) reference gust velocities (m/s EAS) at the break-point altitudes (m):
#: 56 ft/s at sea level, 44 ft/s at 15 000 ft, 20.86 ft/s at 60 000 ft, linear in between.
_UREF_ALT = (0.0, 4572.0, 18288.0)
_UREF_EAS = (17.07, 13.41, 6.36)
#: CS-25.341(a) gust-gradient range (m): 30 ft to 350 ft.
H_MIN, H_MAX = 9.0, 107.0
#: Altitude (m) in the flight-profile alleviation factor F_gz = 1 - Z_mo / 76 200 m (250 000 ft).
_FGZ_ALT = 76200.0

#: Rational approximation of the von Kármán vertical spectrum (MIL-HDBK-1797 form), in the
#: normalised Laplace variable s' = s L / V: numerator and denominator, highest power first.
_VK_NUM = (0.3398, 2.7478, 1.0)
_VK_DEN = (0.1539, 1.9754, 2.9958, 1.0)
#: Roots of the denominator in s': real and distinct (-11.14, -1.215, -0.480), which is what
#: makes the modal realisation below possible.
_VK_ROOTS = np.roots(_VK_DEN).real
#: Default turbulence scale length above 2000 ft: 2500 ft.
VK_DEFAULT_L = 762.0


class GustError(ValueError):
    """A gust argument or gust spec is invalid; the message names the field."""


# -- small validators ---------------------------------------------------------------------------
def _finite(name: str, value: Any, dim: str | None) -> float:
    try:
        x = parse_quantity(value, name, dim)
    except UnitError as exc:
        raise GustError(str(exc)) from None
    return x


def _positive(name: str, value: Any, dim: str | None) -> float:
    x = _finite(name, value, dim)
    if x <= 0.0:
        raise GustError(f"{name} must be > 0, got {value!r}")
    return x


def _times(t: Any) -> tuple[np.ndarray, bool]:
    arr = np.asarray(t, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise GustError("t must be finite")
    return arr, arr.ndim == 0


def _out(w: np.ndarray, wd: np.ndarray, scalar: bool) -> tuple[Any, Any]:
    return (float(w), float(wd)) if scalar else (w, wd)


# -- discrete gusts -----------------------------------------------------------------------------
def one_minus_cosine(
    t: float | np.ndarray,
    w0: float = 12.845,
    V: float = 241.4,
    L: float = 47.9,
    t_start: float = 0.0,
) -> tuple[Any, Any]:
    """Discrete '1-cosine' gust of the paper's Eq. (2) and its analytic time derivative.

    .. math::

        w_g = \\frac{w_0}{2}\\left(1 - \\cos\\frac{2\\pi V (t - t_s)}{L}\\right),\\qquad
        \\dot w_g = \\frac{\\pi V w_0}{L} \\sin\\frac{2\\pi V (t - t_s)}{L}

    over one wavelength, ``0 <= t - t_s <= L / V``, and zero elsewhere (a single discrete gust,
    peak ``w0`` at the half wavelength).  The defaults are Table 2's values.

    Table 2 also lists a "gust frequency 3.41 Hz", which does not match ``V / L = 5.04 Hz``;
    this function follows Eq. (2) with V and L as printed.

    Parameters
    ----------
    t : float or ndarray
        Time (s).
    w0 : float
        Design gust velocity (m/s TAS); negative for a downward gust.
    V : float
        True airspeed (m/s), > 0.
    L : float
        Gust wavelength (m), > 0.
    t_start : float
        Time the aircraft enters the gust (s).

    Returns
    -------
    w, w_dot : float or ndarray
        Same shape as ``t``.

    Raises
    ------
    GustError
        On a non-positive ``V`` or ``L`` or any non-finite argument.
    """
    w0 = _finite("w0", w0, "speed")
    V = _positive("V", V, "speed")
    L = _positive("L", L, "length")
    t_start = _finite("t_start", t_start, "time")
    tt, scalar = _times(t)
    if scalar:
        return _pulse(w0, V, L, t_start)(0, float(tt))
    tau = tt - t_start
    inside = (tau >= 0.0) & (tau <= L / V)
    phase = 2.0 * np.pi * V * tau / L
    w = np.where(inside, 0.5 * w0 * (1.0 - np.cos(phase)), 0.0)
    wd = np.where(inside, np.pi * V * w0 / L * np.sin(phase), 0.0)
    return _out(w, wd, False)


def _pulse(w0: float, V: float, L: float, t_start: float) -> Callable[[int, float],
                                                                      tuple[float, float]]:
    """Eq. (2) as a per-step function ``(k, t) -> (w_g, w_g_dot)`` of validated SI values.

    The plant asks for the gust once per step, so the arguments are checked once, by the
    caller, and each call does only the arithmetic of :func:`one_minus_cosine` (in the same
    order, so the values are the same to the last bit).
    """
    span = L / V

    def at(k: int, t: float) -> tuple[float, float]:
        tau = t - t_start
        if not 0.0 <= tau <= span:
            return 0.0, 0.0
        phase = 2.0 * np.pi * V * tau / L
        return (float(0.5 * w0 * (1.0 - np.cos(phase))),
                float(np.pi * V * w0 / L * np.sin(phase)))

    return at


def cs25_reference_gust_velocity(altitude_m: float) -> float:
    """CS-25.341(a)(5) reference gust velocity U_ref (m/s EAS) at an altitude (m).

    Piecewise linear: 17.07 m/s at sea level, 13.41 m/s at 4572 m (15 000 ft), 6.36 m/s at
    18 288 m (60 000 ft).

    Raises
    ------
    GustError
        If the altitude is outside [0, 18288] m, where CS-25 defines no value.
    """
    h = _finite("altitude_m", altitude_m, "length")
    if not _UREF_ALT[0] <= h <= _UREF_ALT[-1]:
        raise GustError(
            f"altitude_m must be within [0, {_UREF_ALT[-1]:.0f}] m for CS-25 gusts, got {h!r}"
        )
    return float(np.interp(h, _UREF_ALT, _UREF_EAS))


def _check_gradient(H: Any) -> float:
    h = _finite("H", H, "length")
    if not H_MIN <= h <= H_MAX:
        raise GustError(
            f"H (gust gradient) must be within [{H_MIN:g}, {H_MAX:g}] m (CS-25.341), got {H!r}"
        )
    return h


def cs25_design_gust_velocity(H: float, altitude_m: float, F_g: float) -> float:
    """Design gust velocity of CS-25.341(a)(5): ``U_ds = U_ref F_g (H / 107 m)^(1/6)``.

    Parameters
    ----------
    H : float
        Gust gradient (m), half the gust length, in [9, 107].
    altitude_m : float
        Altitude (m) for U_ref, see :func:`cs25_reference_gust_velocity`.
    F_g : float
        Flight-profile alleviation factor in (0, 1], see
        :func:`cs25_flight_profile_alleviation`.

    Returns
    -------
    float
        U_ds in m/s **EAS**; convert with :func:`eas_to_tas` before driving Eq. (1).
    """
    h = _check_gradient(H)
    fg = _positive("F_g", F_g, "fraction")
    if fg > 1.0:
        raise GustError(f"F_g must be within (0, 1], got {F_g!r}")
    return cs25_reference_gust_velocity(altitude_m) * fg * (h / H_MAX) ** (1.0 / 6.0)


def cs25_flight_profile_alleviation(
    mlw: float, mtow: float, mzfw: float, zmo_m: float, altitude_m: float = 0.0
) -> float:
    """Flight-profile alleviation factor F_g of CS-25.341(a)(6).

    At sea level ``F_g = (F_gz + F_gm) / 2`` with ``F_gz = 1 - Z_mo / 76 200 m`` and
    ``F_gm = sqrt(R2 tan(pi R1 / 4))``, ``R1 = MLW / MTOW``, ``R2 = MZFW / MTOW``; CS-25 then
    raises F_g linearly to 1 at the maximum operating altitude Z_mo, which ``altitude_m``
    (default sea level) applies.

    Parameters
    ----------
    mlw, mtow, mzfw : float
        Maximum landing, take-off and zero-fuel masses (kg); MLW and MZFW may not exceed MTOW.
    zmo_m : float
        Maximum operating altitude (m), in (0, 76200).
    altitude_m : float
        Altitude (m) in [0, Z_mo].

    Raises
    ------
    GustError
        Naming the bad mass, ratio or altitude.
    """
    mtow = _positive("mtow", mtow, None)
    r1 = _positive("mlw", mlw, None) / mtow
    r2 = _positive("mzfw", mzfw, None) / mtow
    for name, r in (("mlw", r1), ("mzfw", r2)):
        if r > 1.0:
            raise GustError(f"{name} must not exceed mtow ({name}/mtow = {r:.4g})")
    zmo = _positive("zmo_m", zmo_m, "length")
    if zmo >= _FGZ_ALT:
        raise GustError(f"zmo_m must be below {_FGZ_ALT:.0f} m, got {zmo_m!r}")
    h = _finite("altitude_m", altitude_m, "length")
    if not 0.0 <= h <= zmo:
        raise GustError(f"altitude_m must be within [0, zmo_m = {zmo:g}] m, got {altitude_m!r}")
    f_sl = 0.5 * ((1.0 - zmo / _FGZ_ALT) + math.sqrt(r2 * math.tan(math.pi * r1 / 4.0)))
    return f_sl + (1.0 - f_sl) * h / zmo


def isa_density(altitude_m: float) -> float:
    """ISA air density (kg/m^3): troposphere (lapse 6.5 K/km) to 11 km, isothermal to 20 km.

    Raises
    ------
    GustError
        Outside [0, 20000] m.
    """
    h = _finite("altitude_m", altitude_m, "length")
    if not 0.0 <= h <= 20000.0:
        raise GustError(f"altitude_m must be within [0, 20000] m for the ISA model, got {h!r}")
    g0, R, T0, p0, lapse = 9.80665, 287.05287, 288.15, 101325.0, 0.0065
    if h <= 11000.0:
        T = T0 - lapse * h
        p = p0 * (T / T0) ** (g0 / (R * lapse))
    else:
        T = T0 - lapse * 11000.0
        p11 = p0 * (T / T0) ** (g0 / (R * lapse))
        p = p11 * math.exp(-g0 * (h - 11000.0) / (R * T))
    return p / (R * T)


def eas_to_tas(u_eas: float, rho: float) -> float:
    """True from equivalent airspeed: ``U_tas = U_eas sqrt(rho0 / rho)``, rho0 = 1.225 kg/m^3."""
    return _finite("u_eas", u_eas, "speed") * math.sqrt(RHO0 / _positive("rho", rho, None))


def cs25_gust(
    t: float | np.ndarray, H: float, U_ds_tas: float, V: float, t_start: float = 0.0
) -> tuple[Any, Any]:
    """CS-25.341(a) tuned discrete gust ``U = (U_ds / 2)(1 - cos(pi s / H))``, 0 <= s <= 2H.

    ``s = V (t - t_start)`` is the distance penetrated into the gust.  This is Eq. (2) with
    wavelength ``2 H`` and peak ``U_ds``, so it is evaluated by :func:`one_minus_cosine`.

    Parameters
    ----------
    t : float or ndarray
        Time (s).
    H : float
        Gust gradient (m) in [9, 107].
    U_ds_tas : float
        Design gust velocity in m/s **TAS** (see :func:`eas_to_tas`).
    V : float
        True airspeed (m/s).
    t_start : float
        Time the gust starts (s).

    Returns
    -------
    w, w_dot : float or ndarray
    """
    return one_minus_cosine(t, w0=U_ds_tas, V=V, L=2.0 * _check_gradient(H), t_start=t_start)


# -- continuous turbulence ----------------------------------------------------------------------
def von_karman_psd(omega: float | np.ndarray, sigma: float, L: float = VK_DEFAULT_L) -> Any:
    """Von Kármán vertical-turbulence PSD over spatial frequency Omega (rad/m).

    .. math::

        \\Phi(\\Omega) = \\sigma^2 \\frac{L}{\\pi}
        \\frac{1 + \\tfrac{8}{3}(1.339 L \\Omega)^2}{\\left(1 + (1.339 L \\Omega)^2\\right)^{11/6}}

    one-sided, so that the integral over ``Omega`` in [0, inf) is ``sigma**2``.  In time at
    airspeed V the one-sided PSD per Hz is ``2 pi Phi(2 pi f / V) / V``.
    """
    sigma = _finite("sigma", sigma, "speed")
    L = _positive("L", L, "length")
    x = (1.339 * L * np.asarray(omega, dtype=float)) ** 2
    return sigma**2 * L / np.pi * (1.0 + 8.0 / 3.0 * x) / (1.0 + x) ** (11.0 / 6.0)


class VonKarmanTurbulence:
    """Seeded von Kármán vertical turbulence, sampled at a fixed step.

    A rational shaping filter approximates the spectrum of :func:`von_karman_psd` (the
    third-order form of the MIL-HDBK-1797 rational approximation), with ``T = L / V``::

        H(s) = sigma sqrt(T) (1 + 2.7478 T s + 0.3398 (T s)^2)
                           / (1 + 2.9958 T s + 1.9754 (T s)^2 + 0.1539 (T s)^3)

    driven by unit-intensity continuous white noise, so that ``|H(j w)|^2 = pi Phi(w / V) / V``
    at low frequency (the plateau is matched exactly).  Its three poles are real and distinct,
    so the filter is realised in modal form, where the exact discretisation is closed-form:
    per step ``x <- exp(p dt) x + e`` with ``e ~ N(0, Q)``,
    ``Q_ij = (exp((p_i + p_j) dt) - 1) / (p_i + p_j)`` (the integral of the continuous noise
    over the step), and ``x_0`` is drawn from the stationary covariance ``-1 / (p_i + p_j)``,
    so there is no start-up transient.  The samples therefore have exactly the continuous
    process's autocorrelation at the sample instants.

    The rational fit rolls off as ``f^-2`` instead of ``f^-5/3``, so its stationary variance
    (:attr:`variance`) is 0.962 sigma^2 rather than sigma^2.

    The von Kármán process is not differentiable (its derivative spectrum grows as
    ``f^(1/3)``), so ``w_g_dot`` is defined as the mean slope over the step,
    ``(w_{k+1} - w_k) / dt``, consistent with the zero-order hold of the plant.

    Parameters
    ----------
    sigma : float
        RMS turbulence intensity (m/s), >= 0.
    V : float
        True airspeed (m/s), > 0.
    L : float
        Scale length (m), > 0; default 762 m (2500 ft).
    dt : float
        Sample step (s), > 0 (keyword-only).
    seed : int
        Seed of the ``numpy.random.default_rng`` white sequence; non-negative (keyword-only,
        required: every random source of a run is seeded explicitly).

    Notes
    -----
    Samples are a deterministic function of ``(sigma, V, L, dt, seed)`` and the index k: the
    white sequence is drawn in fixed blocks, so asking for ``sample(k)`` out of order (which
    replays from the start when going backwards) gives the same numbers as stepping.
    """

    _BLOCK = 1024

    def __init__(
        self, sigma: float, V: float, L: float = VK_DEFAULT_L, *, dt: float, seed: int
    ) -> None:
        self.sigma = _finite("sigma", sigma, "speed")
        if self.sigma < 0.0:
            raise GustError(f"sigma must be >= 0, got {sigma!r}")
        self.V = _positive("V", V, "speed")
        self.L = _positive("L", L, "length")
        self.dt = _positive("dt", dt, "time")
        self.seed = _seed(seed)
        T = self.L / self.V
        r = _VK_ROOTS
        self._poles = r / T
        # Residues of H(s) at its poles: K N(r) / (T D'(r)), with K = sigma sqrt(T).
        gain = self.sigma * math.sqrt(T)
        self._c = gain * np.polyval(_VK_NUM, r) / (T * np.polyval(np.polyder(_VK_DEN), r))
        psum = np.add.outer(self._poles, self._poles)
        self._a = np.exp(self._poles * self.dt)
        self._stationary = _psd_sqrt(-1.0 / psum)
        self._noise = _psd_sqrt(np.expm1(psum * self.dt) / psum)
        self.variance = float(self._c @ (-1.0 / psum) @ self._c)
        self.reset()

    def reset(self) -> None:
        """Restart the sequence at k = 0 (same seed, same samples)."""
        self._rng = np.random.default_rng(self.seed)
        self._x = self._stationary @ self._rng.standard_normal(3)
        self._block = np.empty((0, 3))
        self._pos = 0
        self._k = 0
        self._w = float(self._c @ self._x)
        self._w_next = self._advance()

    def _advance(self) -> float:
        if self._pos == len(self._block):
            z = self._rng.standard_normal((self._BLOCK, 3))
            self._block = z @ self._noise.T
            self._pos = 0
        self._x = self._a * self._x + self._block[self._pos]
        self._pos += 1
        return float(self._c @ self._x)

    def sample(self, k: int) -> tuple[float, float]:
        """``(w_g, w_g_dot)`` at step k (time k dt).

        Raises
        ------
        GustError
            If k is not a non-negative integer.
        """
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 0:
            raise GustError(f"k must be a non-negative integer step index, got {k!r}")
        if k < self._k:
            self.reset()
        while self._k < k:
            self._w, self._w_next = self._w_next, self._advance()
            self._k += 1
        return self._w, (self._w_next - self._w) / self.dt

    def next(self) -> tuple[float, float]:
        """Sample of the cursor index, then advance the cursor.

        From a fresh (or reset) generator, repeated calls give ``sample(0), sample(1), ...``;
        :meth:`sample` moves the cursor to its k.
        """
        out = self._w, (self._w_next - self._w) / self.dt
        self._w, self._w_next = self._w_next, self._advance()
        self._k += 1
        return out


def _psd_sqrt(M: np.ndarray) -> np.ndarray:
    """A factor S with S S^T = M for a symmetric positive semi-definite M.

    The step covariance of three modes driven by one noise is nearly rank one at small dt, where
    Cholesky can fail; the eigen-factor with negative round-off clipped always exists.
    """
    vals, vecs = np.linalg.eigh(0.5 * (M + M.T))
    return vecs * np.sqrt(np.clip(vals, 0.0, None))


def _seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise GustError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


# -- factory ------------------------------------------------------------------------------------
class GustSource:
    """A gust ready for the plant loop: ``at(k, t) -> (w_g, w_g_dot)``.

    Deterministic gusts are functions of time t; turbulence is a function of the step index k
    (time k dt).  ``kind`` and ``params`` (the validated, SI spec) describe it for bags.
    """

    def __init__(
        self, kind: str, params: dict[str, Any], fn: Callable[[int, float], tuple[float, float]]
    ) -> None:
        self.kind = kind
        self.params = params
        self._fn = fn

    def at(self, k: int, t: float) -> tuple[float, float]:
        """Gust velocity (m/s) and its derivative (m/s^2) at step k, time t (s)."""
        return self._fn(k, t)

    def __repr__(self) -> str:
        return f"GustSource({self.kind!r}, {self.params!r})"


#: Per kind: required fields and optional fields with their defaults (None: no default).
_SPEC_FIELDS: dict[str, tuple[tuple[str, ...], dict[str, Any]]] = {
    "none": ((), {}),
    "one_minus_cosine": (("w0", "L"), {"t_start": 0.0}),
    "cs25": (
        ("H", "altitude"),
        {"t_start": 0.0, "F_g": None, "mlw": None, "mtow": None, "mzfw": None, "zmo": None,
         "rho": None},
    ),
    "von_karman": (("sigma", "seed"), {"L": VK_DEFAULT_L}),
}
_MASS_FIELDS = ("mlw", "mtow", "mzfw", "zmo")
#: Dimension of each spec field (:mod:`gra_contract.units`); masses (kg) and rho (kg/m^3)
#: have no unit in the table, so they are plain SI numbers.
_SPEC_DIMS: dict[str, str | None] = {
    "w0": "speed", "L": "length", "t_start": "time", "H": "length", "altitude": "length",
    "F_g": "fraction", "mlw": None, "mtow": None, "mzfw": None, "zmo": "length", "rho": None,
    "sigma": "speed",
}


def make_gust(spec: Mapping[str, Any], V: float, dt: float) -> GustSource:
    """Build the gust a scenario asks for.

    Spec kinds and fields (SI numbers, or strings with units such as ``"25 m"``):

    ``{kind: none}``
        No gust.
    ``{kind: one_minus_cosine, w0, L, t_start=0}``
        Eq. (2), see :func:`one_minus_cosine`.
    ``{kind: cs25, H, altitude, t_start=0, F_g | (mlw, mtow, mzfw, zmo), rho}``
        CS-25 tuned gust of gradient H at ``altitude``.  ``F_g`` is given directly, or computed
        from the four mass/altitude fields (all four, at ``altitude``), or defaults to 1 (its
        upper bound: the most severe gust).  U_ds (EAS) is converted to TAS with ``rho``
        (default: ISA density at ``altitude``).
    ``{kind: von_karman, sigma, seed, L=762}``
        :class:`VonKarmanTurbulence` at airspeed V and step dt.

    Parameters
    ----------
    spec : mapping
        The gust section of a scenario.
    V : float
        True airspeed (m/s).
    dt : float
        Step (s).

    Raises
    ------
    GustError
        On an unknown kind, a missing, unknown or bad field (named in the message).
    """
    if not isinstance(spec, Mapping):
        raise GustError(f"gust spec must be a mapping with a 'kind', got {spec!r}")
    kind = spec.get("kind")
    if not isinstance(kind, str) or kind not in _SPEC_FIELDS:
        raise GustError(f"gust kind must be one of {sorted(_SPEC_FIELDS)}, got {kind!r}")
    V = _positive("V", V, "speed")
    dt = _positive("dt", dt, "time")
    required, optional = _SPEC_FIELDS[kind]
    given = {key: val for key, val in spec.items() if key != "kind"}
    unknown = sorted(set(given) - set(required) - set(optional))
    if unknown:
        raise GustError(f"gust kind {kind!r}: unknown field(s) {unknown}")
    missing = [key for key in required if key not in given]
    if missing:
        raise GustError(f"gust kind {kind!r}: missing field(s) {missing}")
    p: dict[str, Any] = {**optional, **given}
    for key, val in p.items():
        if val is not None and key != "seed":
            p[key] = _finite(f"gust.{key}", val, _SPEC_DIMS[key])

    if kind == "none":
        return GustSource(kind, {}, lambda k, t: (0.0, 0.0))
    if kind == "one_minus_cosine":
        one_minus_cosine(0.0, p["w0"], V, p["L"], p["t_start"])  # validates now, not mid-run
        return GustSource(kind, p, _pulse(p["w0"], V, p["L"], p["t_start"]))
    if kind == "cs25":
        return _make_cs25(p, V)
    p["seed"] = _seed(p["seed"])
    turb = VonKarmanTurbulence(p["sigma"], V, p["L"], dt=dt, seed=p["seed"])
    return GustSource(kind, p, lambda k, t: turb.sample(k))


def _make_cs25(p: dict[str, Any], V: float) -> GustSource:
    mass = [key for key in _MASS_FIELDS if p[key] is not None]
    if mass and p["F_g"] is not None:
        raise GustError("gust kind 'cs25': give either F_g or the mass fields, not both")
    if mass and len(mass) != len(_MASS_FIELDS):
        missing = [key for key in _MASS_FIELDS if p[key] is None]
        raise GustError(f"gust kind 'cs25': mass fields incomplete, missing {missing}")
    if mass:
        fg = cs25_flight_profile_alleviation(p["mlw"], p["mtow"], p["mzfw"], p["zmo"],
                                             p["altitude"])
    else:
        fg = 1.0 if p["F_g"] is None else p["F_g"]
    rho = (isa_density(p["altitude"]) if p["rho"] is None
           else _positive("gust.rho", p["rho"], None))
    u_tas = eas_to_tas(cs25_design_gust_velocity(p["H"], p["altitude"], fg), rho)
    params = {**p, "F_g": fg, "rho": rho, "U_ds_tas": u_tas}
    cs25_gust(0.0, p["H"], u_tas, V, p["t_start"])  # validates now, not mid-run
    return GustSource("cs25", params, _pulse(u_tas, V, 2.0 * p["H"], p["t_start"]))
