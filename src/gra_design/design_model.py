"""The design model shared by the observer and the controllers: the augmented plant of Eq. 6.

From the full aircraft model of Eq. 1 this module

* drops the states that feed nothing back -- the kinematic positions ``x_a``, ``z_a`` (zero
  columns of ``A``) and any state that only fed dropped states while no sensor sees it (rule in
  :func:`_feeding`) -- and the sensors that read a dropped state (``z``, typically
  ``z_wing``);
* keeps the *measured* outputs: Table 3 sensors only, plus combinations of the excluded ones in
  which the dropped states cancel (``z_wing - z``).  Loads (``rbm``, ``rtm``) and the true
  state are never measured; loads are available to *design* (cost weighting) only;
* optionally appends the healthy servo of each surface (first-order lag, the bench's
  actuator), because the loop feeds the servo's command, not a deflection;
* appends the integral states ``x_c`` of the tracking error of ``C_r x`` = (theta, alpha)
  against ``r = [theta_r, alpha_r]`` (Section 5.1), giving Eq. 6::

      x_p = [x; delta_h; x_c]
      A_p = [[A, B, 0], [0, -w_a I, 0], [-C_r, 0, 0]],  B_p = [0; w_a I; 0]   (servo appended)
      A_p = [[A, 0], [-C_r, 0]],                         B_p = [B; 0]         (no servo)
      B_w = [Bg; 0; -Dg_r],  B_r = [0; 0; I],  C_p = [C_s, 0, 0]

  Faults act where the servo output meets the airframe, ``B_f = [B; 0; 0]`` (equal to ``B_p``
  without a servo, as in the paper).

Deviation (documented for the README): ``x_c`` and the servo output are computed by the
controller itself and hence known.  An observer on ``(A_p, C_p)`` with ``C_p = [C_s, 0, 0]``
could not estimate ``x_c`` (it is unobservable: eigenvalue 0, ``F_o`` cannot be Hurwitz), so
the observer's measurement is ``C_o = [[C_s, 0, 0], [0, I, 0], [0, 0, I]]``.

The bench runs at a fixed step, so :meth:`DesignModel.sampled` also builds the exact
discrete-time model of the loop as it runs: plant ZOH over each step; the servo position at the
end of the step held over it (``gra_faults.bank``); ``x_c`` integrated by forward Euler of the
*measured* (theta, alpha).  With ``xi_k = [x_k; delta_{k-1}; x_c,k]``::

      delta_k   = a delta_{k-1} + (1 - a) u_k,     a = exp(-w_a dt)
      x_{k+1}   = Ad x_k + Bd delta_k + Bgd w_k
      x_c,{k+1} = x_c,k + dt (r_k - C_r x_k - Dg_r w_k)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from gra_contract.scenario import DEFAULT_NOISE_STD, Scenario
from gra_contract.topics import LOAD_FIELDS, SENSOR_FIELDS, SURFACES
from gra_design.actuator import ActuatorParams
from gra_design.linear import DesignError, check_dt, complement_rows, weighted_pinv, zoh
from gra_design.statespace import StateSpaceModel

#: Outputs regulated by the integral states (Section 5.1: r = [theta_r, alpha_r]).
TRACKED: tuple[str, ...] = ("theta", "alpha")
SERVO_STATES: tuple[str, ...] = tuple(f"servo_{s}" for s in SURFACES)
INTEGRAL_STATES: tuple[str, ...] = ("xc_theta", "xc_alpha")


class DesignModelError(DesignError):
    """The aircraft model cannot serve as a design model; the message names the cause."""


def _feeding(A: np.ndarray, C_reg: np.ndarray, C_sens: np.ndarray) -> np.ndarray:
    """Mask of the states kept for design.

    A state is dropped when it influences no other kept state (its off-diagonal ``A`` column
    is zero on the kept rows), no regulated output reads it, and it is either a pure integrator
    (zero diagonal: an undamped drift such as ``x_a``, ``z_a``) or invisible to every sensor
    (e.g. a surge speed whose only effect is ``x_a``).  Repeated until nothing changes, so a
    state that only fed dropped states goes too.  Sensor filter states stay (damped, read).
    """
    n = A.shape[0]
    keep = np.ones(n, dtype=bool)
    off = A != 0.0
    np.fill_diagonal(off, False)
    read_reg = np.any(C_reg != 0.0, axis=0)
    read_sens = np.any(C_sens != 0.0, axis=0)
    integrator = np.diag(A) == 0.0
    while True:
        feeds = np.any(off[keep], axis=0)
        drop = keep & ~feeds & ~read_reg & (integrator | ~read_sens)
        if not drop.any():
            return keep
        keep &= ~drop


def _measurement_options(sens_drop: np.ndarray) -> dict[str, np.ndarray]:
    """Rows over the 10-sensor vector of every usable measurement, in a fixed order.

    First the sensors reading no dropped state (unit selectors), then one combination per
    direction of the left null space of the excluded sensors' dropped-state columns.  A
    difference of two sensors is named ``'a-b'``; any other combination ``'derived_i'``.
    """
    p = sens_drop.shape[0]
    eye = np.eye(p)
    reads = np.any(sens_drop != 0.0, axis=1)
    out = {SENSOR_FIELDS[i]: eye[i] for i in range(p) if not reads[i]}
    bad = np.flatnonzero(reads)
    if bad.size < 2:
        return out
    Cb = sens_drop[bad]
    _, sv, Vt = np.linalg.svd(Cb.T, full_matrices=True)
    rank = int(np.sum(sv > 1e-12 * max(1.0, sv.max(initial=0.0))))
    for i, vec in enumerate(Vt[rank:]):
        big = np.flatnonzero(np.abs(vec) > 1e-9 * np.abs(vec).max())
        vec = vec / vec[big[-1]]  # unit weight on the later sensor of Table 3
        vec[np.abs(vec) < 1e-12] = 0.0
        row = np.zeros(p)
        row[bad] = vec
        nz = np.flatnonzero(row)
        if nz.size == 2 and abs(row[nz].sum()) < 1e-12:
            a, b = (nz if row[nz[0]] > 0 else nz[::-1])
            out[f"{SENSOR_FIELDS[a]}-{SENSOR_FIELDS[b]}"] = row
        else:
            out[f"derived_{i}"] = row
    return out


@dataclass(frozen=True)
class Servo:
    """Linear part of the healthy surface servo used in design (``gra_design.actuator``).

    Parameters
    ----------
    omega : float
        Lag ``w_a`` (rad/s), > 0.
    max_deflection, max_rate : float
        Stops (rad) and rate limit (rad/s), > 0: used by the replicas, not by the linear design.
    """

    omega: float
    max_deflection: float = math.radians(30.0)
    max_rate: float = math.radians(80.0)

    def __post_init__(self) -> None:
        for name in ("omega", "max_deflection", "max_rate"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
                raise DesignModelError(
                    f"servo {name} must be a positive finite number, got "
                    f"{format(value, 'g') if isinstance(value, float) else repr(value)}")

    @classmethod
    def from_params(cls, params: Any) -> Servo:
        """From ``gra_design.actuator.ActuatorParams`` (or anything with the same fields)."""
        return cls(float(params.omega), float(params.max_deflection), float(params.max_rate))


@dataclass(frozen=True)
class SampledDesign:
    """The exact discrete-time loop model at step ``dt`` (module docstring).

    Attributes
    ----------
    Ad, Bd, Bgd : ndarray
        ZOH physical plant (kept states).
    a : float
        Servo step factor ``exp(-w_a dt)``; 0 without a servo (``delta_k = u_k``).
    Phi, Gam_u, Gam_f, Gam_w, Gam_r : ndarray
        Augmented ``xi_{k+1} = Phi xi_k + Gam_u u_k + Gam_f (applied - healthy) + Gam_w w_k
        + Gam_r r_k``; ``Gam_f`` is the fault direction (the deflection error acts through
        ``Bd``).
    """

    dt: float
    Ad: np.ndarray
    Bd: np.ndarray
    Bgd: np.ndarray
    a: float
    Phi: np.ndarray
    Gam_u: np.ndarray
    Gam_f: np.ndarray
    Gam_w: np.ndarray
    Gam_r: np.ndarray


@dataclass(frozen=True)
class DesignModel:
    """Augmented post-fault design plant (Eq. 6); build it with :meth:`from_model`.

    Attributes
    ----------
    source : StateSpaceModel
        The full model it was derived from.
    kept : ndarray of int
        Indices of the kept states in ``source``.
    dropped : tuple of str
        Names of the dropped (non-feeding) states.
    measured : tuple of str
        Measurements the observer and controllers may use: Table 3 sensors and derived
        combinations (e.g. ``'z_wing-z'``).
    unmeasurable : tuple of str
        Sensors excluded (alone) because they read a dropped state.
    S_meas : ndarray, shape (n_y, 10)
        Measurement rows over the Table 3 sensor vector.
    servo : Servo or None
        Appended servo lag, or ``None`` (the command is the deflection).
    A, B, Bg : ndarray
        Kept physical dynamics of Eq. 1.
    C_s, Dg_s : ndarray
        Measured sensor rows (over the kept states) and their gust feedthrough.
    C_r, Dg_r : ndarray
        Tracked outputs (theta, alpha) rows.
    """

    source: StateSpaceModel
    kept: np.ndarray
    dropped: tuple[str, ...]
    measured: tuple[str, ...]
    unmeasurable: tuple[str, ...]
    S_meas: np.ndarray
    servo: Servo | None
    A: np.ndarray
    B: np.ndarray
    Bg: np.ndarray
    C_s: np.ndarray
    Dg_s: np.ndarray
    C_r: np.ndarray
    Dg_r: np.ndarray
    _cache: dict[float, SampledDesign] = field(default_factory=dict, repr=False, compare=False)
    #: Values derived once per design model (e.g. its cache fingerprint, gra_design.cache).
    memo: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def from_model(
        cls,
        model: StateSpaceModel,
        *,
        measured: tuple[str, ...] | list[str] | None = None,
        servo: Servo | None = None,
        derived: bool = True,
    ) -> DesignModel:
        """Derive the design model from a full aircraft model.

        Parameters
        ----------
        model : StateSpaceModel
            Eq. 1 with the required outputs.
        measured : sequence of str, optional
            Measurements to use: Table 3 sensors and derived combinations (names as listed in
            :meth:`derived_measurements`, e.g. ``'z_wing-z'``).  Default: every sensor that
            reads no dropped state, plus the derived combinations when ``derived``.
        servo : Servo, optional
            Append the surface servo lag (recommended whenever the loop has the bench's
            actuators); ``None`` models the command as the applied deflection.
        derived : bool
            Add combinations of the excluded sensors in which the dropped states cancel (with
            both ``z`` and ``z_wing`` reading ``z_a`` with unit weight, ``z_wing - z`` is the
            wing-tip deflection relative to the IMU: static wing-bending information that
            separates the two ailerons).

        Raises
        ------
        DesignModelError
            If ``model`` is not a StateSpaceModel, a tracked output or a load reads a dropped
            state, or an explicitly measured name is unknown or reads a dropped state.
        """
        if not isinstance(model, StateSpaceModel):
            raise DesignModelError(f"model must be a StateSpaceModel, got {type(model).__name__}")
        if servo is not None and not isinstance(servo, Servo):
            raise DesignModelError(f"servo must be a Servo or None, got {type(servo).__name__}")
        A, C = model.A, model.C
        r_rows = model.output_rows(TRACKED)
        sens = C[model.output_rows(SENSOR_FIELDS)]
        feeds = _feeding(A, C[model.output_rows(TRACKED + LOAD_FIELDS)], sens)
        kept = np.flatnonzero(feeds)
        drop = np.flatnonzero(~feeds)
        dropped = tuple(model.state_names[j] for j in drop)
        for name in TRACKED + LOAD_FIELDS:
            row = C[model.output_index(name)]
            if np.any(row[drop] != 0.0):
                bad = [model.state_names[j] for j in drop if row[j] != 0.0]
                raise DesignModelError(f"output {name!r} reads dropped state(s) {bad}")
        options = _measurement_options(sens[:, drop])
        readable = tuple(k for k in options if k in SENSOR_FIELDS)
        unmeasurable = tuple(s for s in SENSOR_FIELDS if s not in readable)
        if measured is None:
            chosen = tuple(k for k in options if derived or k in SENSOR_FIELDS)
        else:
            chosen = tuple(str(s) for s in measured)
            for s in chosen:
                if s not in options:
                    why = ("reads a dropped state" if s in SENSOR_FIELDS else "is not a Table 3 "
                           "sensor nor a derived combination")
                    raise DesignModelError(f"measured {s!r} {why} (available: {list(options)})")
            if len(set(chosen)) != len(chosen):
                raise DesignModelError(f"measured repeats a name: {list(chosen)}")
            chosen = tuple(k for k in options if k in chosen)
        if not chosen:
            raise DesignModelError("no measured sensor left")
        S = np.vstack([options[k] for k in chosen])
        S.setflags(write=False)
        ix = np.ix_
        return cls(
            source=model, kept=kept, dropped=dropped, measured=chosen,
            unmeasurable=unmeasurable, S_meas=S, servo=servo,
            A=A[ix(kept, kept)].copy(), B=model.B[kept].copy(), Bg=model.Bg[kept].copy(),
            C_s=(S @ sens)[:, kept], Dg_s=S @ model.Dg[model.output_rows(SENSOR_FIELDS)],
            C_r=C[ix(r_rows, kept)].copy(), Dg_r=model.Dg[r_rows].copy(),
        )

    # -- sizes and layout ---------------------------------------------------------------------
    @property
    def n_x(self) -> int:
        """Kept physical states."""
        return self.kept.size

    @property
    def n_a(self) -> int:
        """Servo states (3 or 0)."""
        return 0 if self.servo is None else len(SURFACES)

    @property
    def n_c(self) -> int:
        """Integral states (2)."""
        return len(TRACKED)

    @property
    def n_p(self) -> int:
        """Augmented state size ``n_x + n_a + n_c``."""
        return self.n_x + self.n_a + self.n_c

    @property
    def n_u(self) -> int:
        return len(SURFACES)

    @property
    def n_y(self) -> int:
        """Measured sensors."""
        return len(self.measured)

    @property
    def sx(self) -> slice:
        return slice(0, self.n_x)

    @property
    def sa(self) -> slice:
        return slice(self.n_x, self.n_x + self.n_a)

    @property
    def sc(self) -> slice:
        return slice(self.n_x + self.n_a, self.n_p)

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the augmented state ``x_p``."""
        phys = tuple(self.source.state_names[j] for j in self.kept)
        return phys + (SERVO_STATES if self.servo else ()) + INTEGRAL_STATES

    # -- Eq. 6 matrices ---------------------------------------------------------------------
    @property
    def A_p(self) -> np.ndarray:
        n, na = self.n_x, self.n_a
        Ap = np.zeros((self.n_p, self.n_p))
        Ap[:n, :n] = self.A
        if self.servo is not None:
            Ap[:n, n : n + na] = self.B
            Ap[n : n + na, n : n + na] = -self.servo.omega * np.eye(na)
        Ap[n + na :, :n] = -self.C_r
        return Ap

    @property
    def B_p(self) -> np.ndarray:
        """Command input of Eq. 6."""
        Bp = np.zeros((self.n_p, self.n_u))
        if self.servo is None:
            Bp[self.sx] = self.B
        else:
            Bp[self.sa] = self.servo.omega * np.eye(self.n_a)
        return Bp

    @property
    def B_f(self) -> np.ndarray:
        """Fault direction (applied minus healthy deflection)."""
        Bf = np.zeros((self.n_p, self.n_u))
        Bf[self.sx] = self.B
        return Bf

    @property
    def B_w(self) -> np.ndarray:
        Bw = np.zeros((self.n_p, 1))
        Bw[self.sx] = self.Bg
        Bw[self.sc] = -self.Dg_r
        return Bw

    @property
    def B_r(self) -> np.ndarray:
        Br = np.zeros((self.n_p, self.n_c))
        Br[self.sc] = np.eye(self.n_c)
        return Br

    @property
    def C_p(self) -> np.ndarray:
        """Sensor rows over ``x_p`` (the paper's ``C_p = [C, 0]``)."""
        Cp = np.zeros((self.n_y, self.n_p))
        Cp[:, self.sx] = self.C_s
        return Cp

    @property
    def C_o(self) -> np.ndarray:
        """Observer measurement ``[[C_s, 0, 0], [0, I, 0], [0, 0, I]]`` (known blocks appended)."""
        known = self.n_a + self.n_c
        Co = np.zeros((self.n_y + known, self.n_p))
        Co[: self.n_y, self.sx] = self.C_s
        Co[self.n_y :, self.n_x :] = np.eye(known)
        return Co

    @property
    def D_o(self) -> np.ndarray:
        """Gust feedthrough of the observer measurement ``[Dg_s; 0]``."""
        return np.vstack([self.Dg_s, np.zeros((self.n_a + self.n_c, 1))])

    # -- any output over x_p ------------------------------------------------------------------
    def output_map(self, name: str) -> tuple[np.ndarray, float]:
        """Row ``c`` over ``x_p`` and gust feedthrough ``d`` of a model output (``c x_p + d w``).

        Raises
        ------
        DesignModelError
            If the output is unknown or reads a dropped state.
        """
        try:
            i = self.source.output_index(name)
        except KeyError as exc:
            raise DesignModelError(str(exc.args[0])) from None
        row = self.source.C[i]
        drop = np.setdiff1d(np.arange(self.source.n_states), self.kept)
        if np.any(row[drop] != 0.0):
            raise DesignModelError(f"output {name!r} reads a dropped state")
        c = np.zeros(self.n_p)
        c[self.sx] = row[self.kept]
        return c, float(self.source.Dg[i, 0])

    def noise_cov(self, sensor_std: Mapping[str, float] | None = None) -> np.ndarray:
        """Noise covariance of the measurement ``S_meas y``, from per-sensor standard deviations.

        ``sensor_std`` overrides the scenario defaults; a zero (noise switched off) keeps the
        default, because the design weights need every measurement noisy.

        Raises
        ------
        DesignModelError
            On an unknown sensor name or a negative or non-finite value.
        """
        table = dict(DEFAULT_NOISE_STD)
        for key, val in (sensor_std or {}).items():
            if key not in table:
                raise DesignModelError(f"sensor_std: unknown sensor {key!r}")
            v = float(val)
            if not (math.isfinite(v) and v >= 0.0):
                raise DesignModelError(f"sensor_std[{key!r}] must be finite and >= 0, got {v:g}")
            # A noise-free run still needs design weights: zero keeps the default.
            if v > 0.0:
                table[key] = v
        std = np.array([table[s] for s in SENSOR_FIELDS])
        return self.S_meas @ np.diag(std**2) @ self.S_meas.T

    def gust_reconstruction(
        self, sensor_std: Mapping[str, float] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Gust estimate row ``Dp`` and gust-free, whitened rows ``T`` of the measurement.

        ``w_hat = Dp (y_s - C_s x_hat)`` with ``Dp = (Dg' W Dg)^-1 Dg' W`` the noise-weighted
        left inverse of the gust feedthrough (``W`` = inverse noise covariance; in practice the
        nose vane: ``w_hat ~ V (alpha_nose - inertial estimate)``), and ``T Dg = 0`` with
        ``T R T' = I``.  Without any gust feedthrough, ``Dp = 0`` and ``T`` is the plain
        whitening.
        """
        R = self.noise_cov(sensor_std)
        W = np.linalg.inv(R)
        if not np.any(self.Dg_s != 0.0):
            return np.zeros((1, self.n_y)), np.linalg.cholesky(W).T
        return weighted_pinv(self.Dg_s, W), complement_rows(self.Dg_s, W)

    def reduce_state(self, x_full: np.ndarray) -> np.ndarray:
        """Kept physical part of a full model state vector.

        Raises
        ------
        DesignModelError
            If ``x_full`` does not have the source model's state size.
        """
        x_full = np.asarray(x_full, dtype=float).reshape(-1)
        if x_full.size != self.source.n_states:
            raise DesignModelError(f"x_full must have {self.source.n_states} entries, got "
                                   f"{x_full.size}")
        return x_full[self.kept]

    def measured_from_sensors(self, y_sensors: np.ndarray) -> np.ndarray:
        """The measurement ``S_meas y`` from a Table 3 sensor vector (10 entries, contract order).

        Raises
        ------
        DesignModelError
            If the vector does not have 10 finite entries.
        """
        y = np.asarray(y_sensors, dtype=float).reshape(-1)
        if y.size != len(SENSOR_FIELDS):
            raise DesignModelError(f"sensor vector must have {len(SENSOR_FIELDS)} entries "
                                   f"(Table 3 order), got {y.size}")
        if not np.all(np.isfinite(y)):
            raise DesignModelError(f"sensor vector has a non-finite entry: {y.tolist()}")
        return self.S_meas @ y

    # -- sampled loop model -----------------------------------------------------------------
    def sampled(self, dt: float) -> SampledDesign:
        """Exact discrete-time model of the loop at step ``dt`` (cached per ``dt``)."""
        dt = check_dt(dt)
        hit = self._cache.get(dt)
        if hit is not None:
            return hit
        n, na, nc, nu = self.n_x, self.n_a, self.n_c, self.n_u
        Ad, BB = zoh(self.A, np.hstack([self.B, self.Bg]), dt)
        Bd, Bgd = BB[:, :nu], BB[:, nu:]
        a = 0.0 if self.servo is None else math.exp(-self.servo.omega * dt)
        npp = self.n_p
        Phi = np.zeros((npp, npp))
        Gu = np.zeros((npp, nu))
        Gf = np.zeros((npp, nu))
        Gw = np.zeros((npp, 1))
        Gr = np.zeros((npp, nc))
        Phi[:n, :n] = Ad
        if self.servo is not None:
            Phi[:n, n : n + na] = a * Bd
            Phi[n : n + na, n : n + na] = a * np.eye(na)
            Gu[n : n + na] = (1.0 - a) * np.eye(na)
        Gu[:n] = (1.0 - a) * Bd
        Phi[n + na :, :n] = -dt * self.C_r
        Phi[n + na :, n + na :] = np.eye(nc)
        Gf[:n] = Bd
        Gw[:n] = Bgd
        Gw[n + na :] = -dt * self.Dg_r
        Gr[n + na :] = dt * np.eye(nc)
        out = SampledDesign(dt, Ad, Bd, Bgd, a, Phi, Gu, Gf, Gw, Gr)
        self._cache[dt] = out
        return out

    def summary(self) -> dict[str, Any]:
        """Plain-data description for reports and logs."""
        return {
            "n_states_source": self.source.n_states, "n_x": self.n_x, "n_servo": self.n_a,
            "n_integral": self.n_c, "dropped_states": list(self.dropped),
            "measured": list(self.measured), "unmeasurable": list(self.unmeasurable),
            "servo_omega": None if self.servo is None else self.servo.omega,
        }


def design_model_for(scenario: Scenario, nominal: StateSpaceModel) -> DesignModel:
    """The design model of a run: the nominal plant with the scenario's healthy servo."""
    servo = Servo.from_params(ActuatorParams.from_mapping(scenario.actuator))
    return DesignModel.from_model(nominal, servo=servo)


def sensor_std(scenario: Scenario) -> dict[str, float]:
    """The scenario's sensor-noise standard deviations by sensor name (design weights)."""
    return dict(zip(SENSOR_FIELDS, scenario.noise_std, strict=True))


_P = TypeVar("_P")


def checked_design_args(design_model: object, dt: object, params: _P | None,
                        params_type: type[_P],
                        error: type[DesignError]) -> tuple[DesignModel, float, _P]:
    """The arguments every controller design starts from: the design model, the step and the
    parameters (``params_type()`` when ``None``).

    Raises
    ------
    error
        If ``design_model`` is not a :class:`DesignModel` or ``params`` not a ``params_type``.
    DesignError
        If ``dt`` is not a positive finite step (:func:`gra_design.linear.check_dt`).
    """
    if not isinstance(design_model, DesignModel):
        raise error(f"design_model must be a DesignModel, got {type(design_model).__name__}")
    params = params_type() if params is None else params
    if not isinstance(params, params_type):
        raise error(f"params must be {params_type.__name__}, got {type(params).__name__}")
    return design_model, check_dt(dt), params
